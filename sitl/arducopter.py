"""The built-in ArduCopter-like flight stack (family "arducopter").

Design (after ArduCopter 4.x, re-derived from its documented behaviour and parameters; see
sitl/README.md for every default and its source):

* Navigation: AUTO waypoints are jerk-limited S-curve legs (WPNAV_SPEED/ACCEL/JERK/SPEED_UP/DN) with
  ArduPilot's corner blending (WPNAV_RADIUS, WPNAV_ACCEL_C) for waypoints without a hold time, a
  track-progress scaler that waits for a lagging vehicle, and a shaped speed offset for
  DO_CHANGE_SPEED. Takeoff, landing, loiter, brake and guided holds use ArduPilot-style kinematic
  input shaping (PSC_JERK_XY/Z). Yaw faces along the S-curve velocity (WP_YAW_BEHAVIOR 2).
* Position control (100 Hz): square-root position controller (PSC_POSXY_P, PSC_POSZ_P), velocity
  PID (PSC_VELXY_*), vertical velocity P (PSC_VELZ_P) and vertical acceleration PID (PSC_ACCZ_*)
  around the learned hover throttle (MOT_THST_HOVER, MOT_HOVER_LEARN), lean angles from the
  acceleration target (ANGLE_MAX), angle boost.
* Attitude control (400 Hz): Euler input shaping (ATC_INPUT_TC, ATC_ACCEL_*_MAX, ATC_SLEW_YAW),
  quaternion attitude error through square-root angle controllers (ATC_ANG_*_P) with rate
  feed-forward, PID rate loops (ATC_RAT_*), ArduPilot's motor mixing with yaw headroom and
  throttle/attitude priority, thrust linearisation (MOT_THST_EXPO) between MOT_SPIN_MIN and
  MOT_SPIN_MAX, spool states with MOT_SPIN_ARM idle and MOT_SPOOL_TIME.
* Land detector as ArduCopter's (throttle at its lower limit, throttle mix at minimum, low
  acceleration and climb rate, for 1 s); LAND disarms on touchdown unless a TAKEOFF follows and
  MIS_OPTIONS bit 2 allows continuing.

No RC is modelled: pilot sticks are neutral (centred in the air, throttle down on the ground).
"""
from __future__ import annotations

import math
from types import MappingProxyType
from typing import Mapping, Sequence

from aircraft import native
from sitl.control.mathutil import (GRAVITY, constrain, sqrt_controller,
                                   sqrt_controller_2d)
from sitl.control.mixer import ardupilot_mix
from sitl.control.pid import PID
from sitl.control.scurve import SCurve, advance_legs
from sitl.control.shaping import shape_pos_vel_accel, shape_pos_vel_accel_2d, shape_vel_accel
from sitl.arducopter_params import DEFAULTS, RENAMED   # names, defaults and ranges: data, read by the harness too
from sitl.core import Estimate, LandedState, MissionState, NavItem, Renamed, StackEvents

CMD_WAYPOINT = 16
CMD_LOITER_TIME = 19
CMD_RTL = 20
CMD_LAND = 21
CMD_TAKEOFF = 22
CMD_CHANGE_SPEED = 178
NAV_CMDS = (CMD_WAYPOINT, CMD_LOITER_TIME, CMD_RTL, CMD_LAND, CMD_TAKEOFF)

MODES = ("STABILIZE", "ALT_HOLD", "AUTO", "GUIDED", "LOITER", "RTL", "LAND", "BRAKE")
ARMABLE = ("STABILIZE", "ALT_HOLD", "GUIDED", "LOITER")

# spool states (AP_Motors::SpoolState)
SHUT_DOWN, GROUND_IDLE, SPOOLING_UP, THROTTLE_UNLIMITED, SPOOLING_DOWN = range(5)

LAND_DETECTOR_TRIGGER_S = 1.0
LAND_DETECTOR_MAYBE_S = 0.2
LAND_DETECTOR_ACCEL_MAX = 1.0
BRAKE_DECEL = 7.5            # BRAKE_MODE_DECEL_RATE 750 cm/s/s
NAV_HZ = 100.0

_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_atan = math.atan
_cos = math.cos
_sin = math.sin
_sqrt = math.sqrt
_atan2 = math.atan2
_pi = math.pi
_tau = 2.0 * math.pi
_acatt = native.load("sitl._acatt")           # the attitude controller and motor output in C (setup.py; optional)
_pid = native.load("sitl.control._pid")       # the PID in C (setup.py; optional)


class ArduCopterStack:
    """ArduCopter-like modes, arming, mission execution, navigation and control (see module doc)."""

    family = "arducopter"
    defaults: Mapping[str, float] = MappingProxyType(DEFAULTS)   # what param.pck?withdefaults=1 reports
    renamed: Mapping[str, Renamed] = RENAMED                      # accepted on PARAM_SET / READ and in SPECs

    def __init__(self, params: dict[str, float] | None = None, *, rate_hz: float = 400.0,
                 compiled: bool | None = None):
        # the 400 Hz attitude controller, motor output and PIDs in C where built (None: unless CPSDIFF_PURE_PYTHON=1)
        c = native.use(_acatt, compiled)
        self._c_att = _acatt.attitude if c else None
        self._c_motors = _acatt.motors if c else None
        self._pid_cls = _pid.PID if native.use(_pid, compiled) else PID
        self.params: dict[str, float] = dict(DEFAULTS)
        if params:
            self.params.update(params)
        self.events = StackEvents()
        self.nav_ticks = 0              # runs of the navigation loop (see update)
        self.rate_hz = rate_hz
        self._nav_div = max(1, int(round(rate_hz / NAV_HZ)))
        self._items: list[NavItem] = []
        self._pids()
        self._apply_params()
        self._armed = False
        self._mode = "STABILIZE"
        self._mstate = MissionState.NO_MISSION
        self._idx = -1                  # index into _items of the running nav command
        self._cmd_state = ""
        self._cmd_t0 = 0.0
        self._cur_seq = 0
        self._t = 0.0
        self._step = 0
        self._landed = True
        self._land_count = 0.0
        self._land_maybe = False
        self._spool = SHUT_DOWN
        self._spool_ratio = 0.0
        self._thr_hover = self.params["MOT_THST_HOVER"]
        self._thr_mix = self._p_mix_min
        self._est: Estimate | None = None
        self._acc_up_f = 0.0
        self._acc_ef_f = 0.0
        self._limits = (False, False, True, False)
        self._out = [0.0, 0.0, 0.0, 0.0]
        self._reset_targets()
        self._wp = _WpNav(self)
        self._rtl_state = ""
        self._land_xy: tuple[float, float] | None = None
        self._takeoff_alt = 0.0
        self._guided_takeoff = False
        self._disarm_timer = 0.0
        self._mission_disarmed = False

    # ------------------------------------------------------------------ parameters
    def _pids(self) -> None:
        pid = self._pid_cls
        self._pid_rll = pid(0, 0, 0, 0)
        self._pid_pit = pid(0, 0, 0, 0)
        self._pid_yaw = pid(0, 0, 0, 0)
        self._pid_vn = pid(0, 0, 0, 0)
        self._pid_ve = pid(0, 0, 0, 0)
        self._pid_accz = pid(0, 0, 0, 0)

    def _apply_params(self) -> None:
        p = self.params
        for pid, ax in ((self._pid_rll, "RLL"), (self._pid_pit, "PIT"), (self._pid_yaw, "YAW")):
            pid.kp = p[f"ATC_RAT_{ax}_P"]
            pid.ki = p[f"ATC_RAT_{ax}_I"]
            pid.kd = p[f"ATC_RAT_{ax}_D"]
            pid.imax = p[f"ATC_RAT_{ax}_IMAX"]
            pid.ff = p[f"ATC_RAT_{ax}_FF"]
            pid.set_filters(p[f"ATC_RAT_{ax}_FLTT"], p[f"ATC_RAT_{ax}_FLTE"], p[f"ATC_RAT_{ax}_FLTD"])
        for pid in (self._pid_vn, self._pid_ve):
            pid.kp = p["PSC_VELXY_P"]
            pid.ki = p["PSC_VELXY_I"]
            pid.kd = p["PSC_VELXY_D"]
            pid.imax = p["PSC_VELXY_IMAX"] * 0.01
            pid.set_filters(0.0, p["PSC_VELXY_FLTE"], p["PSC_VELXY_FLTD"])
        # AC_PosControl's accel-z PID works in cm/s/s and scales its output by 0.001
        a = self._pid_accz
        a.kp = p["PSC_ACCZ_P"] * 0.1
        a.ki = p["PSC_ACCZ_I"] * 0.1
        a.kd = p["PSC_ACCZ_D"] * 0.1
        a.imax = p["PSC_ACCZ_IMAX"] * 0.001
        a.set_filters(0.0, p["PSC_ACCZ_FLTE"], 0.0)
        self._p_wp_speed = max(0.2, p["WPNAV_SPEED"] * 0.01)
        self._p_wp_radius = max(0.05, p["WPNAV_RADIUS"] * 0.01)
        self._p_speed_up = max(0.1, p["WPNAV_SPEED_UP"] * 0.01)
        self._p_speed_dn = max(0.1, p["WPNAV_SPEED_DN"] * 0.01)
        self._p_accel = max(0.5, p["WPNAV_ACCEL"] * 0.01)
        self._p_accel_z = max(0.5, p["WPNAV_ACCEL_Z"] * 0.01)
        self._p_accel_c = p["WPNAV_ACCEL_C"] * 0.01 if p["WPNAV_ACCEL_C"] > 0 else 2.0 * self._p_accel
        self._p_jerk = max(0.1, p["WPNAV_JERK"]) if p["WPNAV_JERK"] > 0 else self._p_accel
        self._p_jerk_xy = p["PSC_JERK_XY"]
        self._p_jerk_z = p["PSC_JERK_Z"]
        self._p_angle_max = math.radians(p["ANGLE_MAX"] * 0.01)
        self._p_accel_lean = GRAVITY * math.tan(self._p_angle_max)
        self._p_ang_p = (p["ATC_ANG_RLL_P"], p["ATC_ANG_PIT_P"], p["ATC_ANG_YAW_P"])
        self._p_acc_max = (math.radians(p["ATC_ACCEL_R_MAX"] * 0.01), math.radians(p["ATC_ACCEL_P_MAX"] * 0.01),
                           math.radians(p["ATC_ACCEL_Y_MAX"] * 0.01))
        self._p_input_tc = max(0.01, p["ATC_INPUT_TC"])
        # the six square-root controllers of the attitude controller, written out in _attitude_rate when
        # every gain and limit is positive: (linear range, half of it, 2 x limit) for the input shaping
        # (gain 1 / ATC_INPUT_TC) and for the angle P (ATC_ANG_*_P) of roll, pitch and yaw
        tc_p = 1.0 / self._p_input_tc
        self._p_tc_p = tc_p
        if all(a > 0.0 for a in self._p_acc_max) and all(k > 0.0 for k in self._p_ang_p):
            sq = []
            for gain in (tc_p, tc_p, tc_p) + self._p_ang_p:
                lim = self._p_acc_max[len(sq) % 3]
                lin = lim / (gain * gain)
                sq.append((lin, 0.5 * lin, 2.0 * lim))
            self._p_att_sq = tuple(sq)
        else:
            self._p_att_sq = None
        self._p_slew_yaw = math.radians(p["ATC_SLEW_YAW"] * 0.01)
        self._p_mix_min = p["ATC_THR_MIX_MIN"]
        self._p_mix_max = p["ATC_THR_MIX_MAX"]
        self._p_spin_arm = p["MOT_SPIN_ARM"]
        self._p_spin_min = p["MOT_SPIN_MIN"]
        self._p_spin_max = p["MOT_SPIN_MAX"]
        self._p_expo = p["MOT_THST_EXPO"]
        e = self._p_expo
        # thrust linearisation constants: actuator = spin_min + (a + sqrt(b + c * thrust)) * k
        self._p_expo_k = ((e - 1.0, (1.0 - e) * (1.0 - e), 4.0 * e, 0.5 * (p["MOT_SPIN_MAX"] - p["MOT_SPIN_MIN"]) / e)
                          if e > 0.0 else None)
        self._p_headroom = p["MOT_YAW_HEADROOM"] * 0.001
        self._p_spool_time = max(0.05, p["MOT_SPOOL_TIME"])
        self._p_land_speed = abs(p["LAND_SPEED"]) * 0.01
        self._p_land_speed_high = p["LAND_SPEED_HIGH"] * 0.01 if p["LAND_SPEED_HIGH"] > 0 else self._p_speed_dn
        self._p_land_alt_low = max(1.0, p["LAND_ALT_LOW"] * 0.01)
        # read in the 100 Hz loop
        self._p_posxy_p = p["PSC_POSXY_P"]
        self._p_posz_p = p["PSC_POSZ_P"]
        self._p_velz_p = p["PSC_VELZ_P"]
        self._p_angle_boost = p["ATC_ANGLE_BOOST"] > 0
        self._p_hover_learn = p["MOT_HOVER_LEARN"]
        self._p_yaw_along = int(p["WP_YAW_BEHAVIOR"]) in (1, 2, 3)

    def set_param(self, name: str, value: float) -> bool:
        if name not in self.params:
            return False
        self.params[name] = float(value)
        if name == "MOT_THST_HOVER":
            self._thr_hover = constrain(float(value), 0.125, 0.6875)
        self._apply_params()
        return True

    # ------------------------------------------------------------------ reported state
    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def landed_state(self) -> LandedState:
        if not self._armed or self._landed:
            return LandedState.ON_GROUND
        if self._is_landing():
            return LandedState.LANDING
        if self._is_taking_off():
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    @property
    def mission_seq(self) -> int:
        return self._cur_seq

    @property
    def mission_state(self) -> MissionState:
        return self._mstate

    @property
    def active(self) -> bool:
        if not self._armed:
            return False
        if not self._landed:
            return True
        # armed on the ground: active only when something is about to lift off or spool
        if self._spool in (SPOOLING_UP, SPOOLING_DOWN):
            return True
        if self._mode == "AUTO" and self._mstate == MissionState.ACTIVE:
            return True
        return self._guided_takeoff

    # ------------------------------------------------------------------ commands
    def set_mode(self, mode: str) -> tuple[bool, str]:
        if mode not in MODES:
            return False, f"mode {mode} not supported"
        if mode == "AUTO":
            if not self._items:
                return False, "Auto: no mission"
            if self._armed and self._landed and not self._starts_with_takeoff():
                return False, "Auto: Missing Takeoff Cmd"
        self._enter_mode(mode)
        return True, ""

    def _enter_mode(self, mode: str) -> None:
        prev = self._mode
        self._mode = mode
        if prev == "AUTO" and mode != "AUTO" and self._mstate == MissionState.ACTIVE:
            self._mstate = MissionState.PAUSED
        est = self._est
        self._guided_takeoff = False
        self._hold_here()
        if mode == "AUTO" and self._armed:
            self._mission_start_or_resume()
        elif mode == "RTL":
            self._rtl_start()
        elif mode == "LAND":
            self._land_start(None)
        elif mode == "BRAKE":
            self._brake_start()
        if est is not None:
            self._yaw_d = est.euler[2] if mode != prev else self._yaw_d
        self._text(6, f"Mode {mode}")

    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self._armed:
            return True, ""
        if not force:
            if self._mode == "AUTO" and not (int(self.params["AUTO_OPTIONS"]) & 1):
                return False, "Arm: Mode not armable"
            if self._mode not in ARMABLE and self._mode != "AUTO":
                return False, "Arm: Mode not armable"
        self._armed = True
        self._landed = True
        self._spool = GROUND_IDLE
        self._spool_ratio = 0.0
        self._disarm_timer = 0.0
        self._mission_disarmed = False
        self._reset_controllers()
        self._hold_here()
        self._text(6, "Arming motors")
        if self._mode == "AUTO":
            self._mission_start_or_resume()
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self._armed:
            return True, ""
        if not force and not self._landed:
            return False, "Disarm: vehicle is flying"
        self._do_disarm("Disarming motors")
        return True, ""

    def _do_disarm(self, why: str) -> None:
        self._armed = False
        self._spool = SHUT_DOWN
        self._spool_ratio = 0.0
        self._guided_takeoff = False
        self._text(6, why)

    def set_mission(self, items: Sequence[NavItem]) -> None:
        self._items = sorted(items, key=lambda it: it.seq)
        self._idx = -1
        self._cur_seq = 0
        self._mstate = MissionState.NOT_STARTED if self._items else MissionState.NO_MISSION

    def set_current(self, seq: int) -> bool:
        for i, it in enumerate(self._items):
            if it.seq == seq:
                if self._mode == "AUTO" and self._mstate == MissionState.ACTIVE:
                    self._start_cmd(i)
                else:
                    self._idx = i
                    self._cur_seq = seq
                    if self._mstate == MissionState.COMPLETE:
                        self._mstate = MissionState.NOT_STARTED
                return True
        return False

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        if not self._items:
            return False, "no mission"
        if not self._armed:
            return False, "Arm first"
        if self._mode != "AUTO":
            ok, why = self.set_mode("AUTO")
            if not ok:
                return False, why
        elif self._mstate != MissionState.ACTIVE:
            self._mission_start_or_resume()
        return True, ""

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        if self._mode != "GUIDED":
            return False, "Takeoff only in GUIDED"
        if not self._armed:
            return False, "Arm first"
        if not self._landed:
            return False, "Already flying"
        self._takeoff_start(alt_m)
        self._guided_takeoff = True
        return True, ""

    def land(self) -> tuple[bool, str]:
        return self.set_mode("LAND")

    def rtl(self) -> tuple[bool, str]:
        return self.set_mode("RTL")

    # ------------------------------------------------------------------ helpers
    def _text(self, sev: int, txt: str) -> None:
        self.events.texts.append((sev, txt))

    def _starts_with_takeoff(self) -> bool:
        i = self._idx if self._idx >= 0 and self._mstate == MissionState.PAUSED else 0
        for it in self._items[i:]:
            if it.command in NAV_CMDS:
                return it.command == CMD_TAKEOFF
        return False

    def _is_landing(self) -> bool:
        if self._mode == "LAND":
            return True
        if self._mode == "RTL" or (self._mode == "AUTO" and self._cmd_state.startswith("rtl")):
            return self._rtl_state == "land"
        return self._mode == "AUTO" and self._cmd_state == "land_descend"

    def _is_taking_off(self) -> bool:
        return (self._mode == "AUTO" and self._cmd_state == "takeoff") or self._guided_takeoff

    def _reset_targets(self) -> None:
        self._pd = [0.0, 0.0, 0.0]      # desired position NED
        self._vd = [0.0, 0.0, 0.0]
        self._ad = [0.0, 0.0, 0.0]
        self._yaw_d = 0.0
        self._yaw_rate_d = 0.0
        self._roll_t = 0.0
        self._pitch_t = 0.0
        self._thr_out = 0.0
        self._hold_xy = (0.0, 0.0)
        self._hold_z = 0.0
        self._xy_lim = False
        self._xy_active = True
        self._z_active = True
        # attitude controller state (Euler target and its rate)
        self._att_e = [0.0, 0.0, 0.0]
        self._att_r = [0.0, 0.0, 0.0]
        self._rate_out = (0.0, 0.0, 0.0)

    def _reset_controllers(self) -> None:
        for pid in (self._pid_rll, self._pid_pit, self._pid_yaw, self._pid_vn, self._pid_ve):
            pid.reset()
        self._pid_accz.reset()
        est = self._est
        if est is not None:
            self._att_e = list(est.euler)
            self._yaw_d = est.euler[2]
        self._att_r = [0.0, 0.0, 0.0]

    def _hold_here(self) -> None:
        """Desired state from the current estimate; hold at the stopping point (loiter init)."""
        est = self._est
        if est is None:
            return
        pn, pe, pdn = est.pos_ned
        vn, ve, vdn = est.vel_ned
        if self._landed:
            vn = ve = vdn = 0.0
        self._pd = [pn, pe, pdn]
        self._vd = [vn, ve, vdn]
        self._ad = [0.0, 0.0, 0.0]
        a = self.params["LOIT_BRK_ACCEL"] * 0.01
        sp = _sqrt(vn * vn + ve * ve)
        k = sp / (2.0 * a) if a > 0 else 0.0
        self._hold_xy = (pn + vn * k, pe + ve * k)
        self._hold_z = pdn + vdn * abs(vdn) / (2.0 * self._p_accel_z)
        self._yaw_d = est.euler[2]

    # ------------------------------------------------------------------ mission
    def _mission_start_or_resume(self) -> None:
        if not self._items:
            return
        if self._mstate in (MissionState.PAUSED,) and self._idx >= 0:
            i = self._idx
        elif self._mstate == MissionState.NOT_STARTED and self._idx >= 0:
            i = self._idx
        else:
            i = 0
        self._mstate = MissionState.ACTIVE
        self._wp.reset()
        self._wp.speed = self._p_wp_speed
        self._start_cmd(i)

    def _next_nav_index(self, i: int) -> int:
        while i < len(self._items):
            if self._items[i].command in NAV_CMDS:
                return i
            i += 1
        return -1

    def _start_cmd(self, i: int) -> None:
        """Start the nav command at or after index i, running the DO commands that follow it."""
        items = self._items
        # DO commands before the first nav command run immediately
        while i < len(items) and items[i].command not in NAV_CMDS:
            self._do_cmd(items[i])
            i += 1
        if i >= len(items):
            self._mission_complete()
            return
        self._idx = i
        it = items[i]
        self._cur_seq = it.seq
        self._cmd_t0 = self._t
        name = {CMD_TAKEOFF: "Takeoff", CMD_WAYPOINT: "WP", CMD_LOITER_TIME: "LoitTime", CMD_LAND: "Land",
                CMD_RTL: "RTL"}[it.command]
        self._text(6, f"Mission: {it.seq} {name}")
        # DO commands between this nav command and the next run while this one executes
        j = i + 1
        while j < len(items) and items[j].command not in NAV_CMDS:
            self._do_cmd(items[j])
            j += 1
        c = it.command
        if c == CMD_TAKEOFF:
            est = self._est
            alt = max(it.up_m, 0.0)
            cur_alt = -est.pos_ned[2] if est else 0.0
            if not self._landed and alt <= cur_alt:
                self._cmd_state = "done"
            else:
                self._takeoff_start(alt)
                self._cmd_state = "takeoff"
        elif c in (CMD_WAYPOINT, CMD_LOITER_TIME):
            dest = self._item_dest(it)
            self._wp.set_destination(dest)
            nxt = self._fast_next(i) if (c == CMD_WAYPOINT and it.param1 <= 0.0) else None
            if nxt is not None:
                self._wp.set_destination_next(nxt)
            self._cmd_state = "wp"
            self._yaw_mode_auto = True
        elif c == CMD_LAND:
            if it.has_position:
                est = self._est
                self._wp.set_destination((it.north_m, it.east_m, est.pos_ned[2] if est else self._pd[2]))
                self._cmd_state = "land_fly"
            else:
                self._land_start(None)
                self._cmd_state = "land_descend"
        elif c == CMD_RTL:
            self._rtl_start()
            self._cmd_state = "rtl"

    def _do_cmd(self, it: NavItem) -> None:
        if it.command == CMD_CHANGE_SPEED and it.param2 > 0.0:
            self._wp.set_speed_xy(it.param2)
        self.events.reached.append(it.seq)

    def _item_dest(self, it: NavItem) -> tuple[float, float, float]:
        if it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        est = self._est
        n, e = (est.pos_ned[0], est.pos_ned[1]) if est else (self._pd[0], self._pd[1])
        return (n, e, -it.up_m)

    def _fast_next(self, i: int):
        """Destination of the next nav command if the vehicle may pass through waypoint i."""
        j = self._next_nav_index(i + 1)
        if j < 0:
            return None
        it = self._items[j]
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        return None          # ArduCopter stops before LAND, RTL and TAKEOFF (ModeAuto::set_next_wp)

    def _cmd_done(self) -> None:
        it = self._items[self._idx]
        self.events.reached.append(it.seq)
        self._text(6, f"Reached command #{it.seq}")
        self._start_cmd(self._idx + 1)

    def _mission_complete(self) -> None:
        self._mstate = MissionState.COMPLETE
        self._cmd_state = "complete"
        self._text(6, "Mission complete")
        if self._landed and self._armed:
            self._do_disarm("Disarming motors")
        else:
            self._hold_here_smooth()

    def _hold_here_smooth(self) -> None:
        # keep the desired state, stop moving (used at mission end in the air)
        self._hold_xy = (self._pd[0], self._pd[1])
        self._hold_z = self._pd[2]

    def _run_auto(self, est: Estimate, dt: float) -> None:
        st = self._cmd_state
        if self._mstate != MissionState.ACTIVE:
            self._run_hold(est, dt)
            return
        it = self._items[self._idx]
        if st == "takeoff":
            if self._run_takeoff(est, dt):
                self._cmd_state = "done"
                self._cmd_done()
        elif st == "wp":
            self._wp.update(est, dt)
            if self._wp.reached:
                hold = it.param1 if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) else 0.0
                self._cmd_state = "wp_hold"
                self._cmd_t0 = self._t
                if hold <= 0.0:
                    self._cmd_done()
        elif st == "wp_hold":
            self._wp.update(est, dt)
            if self._t - self._cmd_t0 >= it.param1:
                self._cmd_done()
        elif st == "land_fly":
            self._wp.update(est, dt)
            if self._wp.reached:
                self._land_start((it.north_m, it.east_m))
                self._cmd_state = "land_descend"
        elif st == "land_descend":
            self._run_land(est, dt)
            if self._landed and self._spool == GROUND_IDLE:
                nxt = self._next_nav_index(self._idx + 1)
                cont = (int(self.params["MIS_OPTIONS"]) & 4) and nxt >= 0 and self._items[nxt].command == CMD_TAKEOFF
                if cont:
                    self._cmd_done()
                else:
                    self._mstate = MissionState.COMPLETE
                    self._cmd_state = "complete"
                    self._do_disarm("Disarming motors (landed)")
        elif st == "rtl":
            self._run_rtl(est, dt)
            if self._rtl_state == "land" and self._landed and self._spool == GROUND_IDLE:
                self._cmd_done()
        elif st == "done":
            self._cmd_done()
        else:  # complete
            self._run_hold(est, dt)

    # ------------------------------------------------------------------ takeoff / land / rtl / holds
    def _takeoff_start(self, alt_m: float) -> None:
        est = self._est
        self._takeoff_alt = alt_m
        self._landed = False
        self._land_count = 0.0
        if self._spool in (SHUT_DOWN, GROUND_IDLE):
            self._spool = SPOOLING_UP
            self._spool_ratio = 0.0
        if est is not None:
            self._pd = [est.pos_ned[0], est.pos_ned[1], est.pos_ned[2]]
            self._hold_xy = (est.pos_ned[0], est.pos_ned[1])
        self._vd = [0.0, 0.0, 0.0]
        self._ad = [0.0, 0.0, 0.0]
        self._pid_accz.reset(0.0)
        self._pid_vn.reset()
        self._pid_ve.reset()
        self._wp.reset()

    def _run_takeoff(self, est: Estimate, dt: float) -> bool:
        """Vertical climb to the takeoff altitude (shaped z, xy held). True when complete."""
        target_d = -self._takeoff_alt
        if self._spool != THROTTLE_UNLIMITED:
            self._pd[2] = est.pos_ned[2]
            self._vd[2] = 0.0
            self._ad[2] = 0.0
            self._hold_xy_run(est, dt, shaped=False)
            return False
        self._shape_z(target_d, dt)
        self._hold_xy_run(est, dt, shaped=False)
        if abs(self._pd[2] - target_d) < 0.01 and abs(self._vd[2]) < 0.05:
            self._pd[2] = target_d
            self._vd[2] = 0.0
            self._ad[2] = 0.0
            self._guided_takeoff = False
            self._hold_z = target_d
            self._hold_xy = (self._pd[0], self._pd[1])
            return True
        return False

    def _shape_z(self, target_d: float, dt: float) -> None:
        """Jerk-limited vertical move of the desired state toward a down position."""
        pd, vd, ad = self._pd, self._vd, self._ad
        # ArduPilot works in up coordinates: vel_min is -speed_down
        pu, vu, au = -pd[2], -vd[2], -ad[2]
        au = shape_pos_vel_accel(-target_d, 0.0, 0.0, pu, vu, au, -self._p_speed_dn, self._p_speed_up,
                                 -self._p_accel_z, self._p_accel_z, self._p_jerk_z, dt)
        pu += vu * dt + 0.5 * au * dt * dt
        vu += au * dt
        pd[2], vd[2], ad[2] = -pu, -vu, -au

    def _hold_xy_run(self, est: Estimate, dt: float, shaped: bool = True) -> None:
        hx, hy = self._hold_xy
        pd, vd, ad = self._pd, self._vd, self._ad
        if shaped:
            ax, ay = shape_pos_vel_accel_2d(hx, hy, pd[0], pd[1], vd[0], vd[1], ad[0], ad[1],
                                            self.params["LOIT_SPEED"] * 0.01, self.params["LOIT_BRK_ACCEL"] * 0.01,
                                            self._p_jerk_xy, dt)
            pd[0] += vd[0] * dt + 0.5 * ax * dt * dt
            pd[1] += vd[1] * dt + 0.5 * ay * dt * dt
            vd[0] += ax * dt
            vd[1] += ay * dt
            ad[0], ad[1] = ax, ay
        else:
            pd[0], pd[1] = hx, hy
            vd[0] = vd[1] = ad[0] = ad[1] = 0.0

    def _run_hold(self, est: Estimate, dt: float) -> None:
        self._hold_xy_run(est, dt)
        self._shape_z(self._hold_z, dt)

    def _land_start(self, xy) -> None:
        est = self._est
        if xy is None:
            xy = (self._pd[0], self._pd[1]) if est is None else (est.pos_ned[0], est.pos_ned[1])
            if est is not None and abs(self._vd[0]) + abs(self._vd[1]) < 0.5:
                xy = (self._pd[0], self._pd[1])
        self._hold_xy = (xy[0], xy[1])
        self._land_xy = xy
        self._wp.reset()

    def _land_climb_rate(self, est: Estimate, dt: float) -> float:
        """Descent demand (up positive) as ArduCopter's land_run_vertical_control."""
        alt = -est.pos_ned[2]
        vmax = max(self._p_land_speed_high, self._p_land_speed)
        rate = sqrt_controller(max(self._p_land_alt_low, 1.0) - alt, self.params["PSC_POSZ_P"],
                               self._p_accel_z, dt)
        return constrain(rate, -vmax, -self._p_land_speed)

    def _run_land(self, est: Estimate, dt: float) -> None:
        if self._landed:
            if self._spool == THROTTLE_UNLIMITED:
                self._spool = SPOOLING_DOWN
            self._hold_xy_run(est, dt, shaped=False)
            return
        self._hold_xy_run(est, dt, shaped=not self._land_maybe)
        rate_up = self._land_climb_rate(est, dt)
        vd, ad, pd = self._vd, self._ad, self._pd
        au = shape_vel_accel(rate_up, 0.0, -vd[2], -ad[2], -self._p_accel_z, self._p_accel_z, self._p_jerk_z, dt)
        vu = -vd[2] + au * dt
        pd[2] -= (-vd[2]) * dt + 0.5 * au * dt * dt
        # do not let the target run far below the vehicle (it keeps the throttle at its minimum)
        pd[2] = min(pd[2], est.pos_ned[2] + 1.5)
        vd[2] = -vu
        ad[2] = -au

    def _rtl_start(self) -> None:
        est = self._est
        if est is None:
            self._rtl_state = "land"
            return
        cur_alt = -est.pos_ned[2]
        dist = math.hypot(est.pos_ned[0], est.pos_ned[1])
        p = self.params
        ret = max(p["RTL_ALT"] * 0.01, cur_alt + p["RTL_CLIMB_MIN"] * 0.01)
        if p["RTL_CONE_SLOPE"] > 0.0:
            ret = max(cur_alt, min(ret, max(dist * p["RTL_CONE_SLOPE"], 2.0, cur_alt + p["RTL_CLIMB_MIN"] * 0.01)))
        self._rtl_alt = max(ret, cur_alt)
        if self._landed:
            self._rtl_state = "land"
            self._land_start(None)
            return
        self._wp.reset()
        self._wp.set_destination((self._pd[0], self._pd[1], -self._rtl_alt))
        self._rtl_state = "climb"
        self._yaw_d = est.euler[2]

    def _run_rtl(self, est: Estimate, dt: float) -> None:
        s = self._rtl_state
        if s == "climb":
            self._wp.update(est, dt, yaw=False)
            if self._wp.reached:
                spd = self.params["RTL_SPEED"] * 0.01
                if spd > 0:
                    self._wp.set_speed_xy(spd)
                self._wp.set_destination((0.0, 0.0, -self._rtl_alt))
                self._rtl_state = "return"
        elif s == "return":
            self._wp.update(est, dt, yaw=False)
            if self._wp.reached:
                self._rtl_state = "loiter"
                self._rtl_t0 = self._t
        elif s == "loiter":
            self._wp.update(est, dt, yaw=False)
            if self._t - self._rtl_t0 >= self.params["RTL_LOIT_TIME"] * 0.001:
                self._rtl_state = "land"
                self._land_start((0.0, 0.0))
        else:
            self._run_land(est, dt)

    def _brake_start(self) -> None:
        est = self._est
        if est is None:
            return
        self._pd = list(est.pos_ned)
        self._vd = [est.vel_ned[0], est.vel_ned[1], 0.0]
        self._ad = [0.0, 0.0, 0.0]
        self._hold_z = est.pos_ned[2]

    def _run_brake(self, est: Estimate, dt: float) -> None:
        pd, vd, ad = self._pd, self._vd, self._ad
        for i in (0, 1):
            a = shape_vel_accel(0.0, 0.0, vd[i], ad[i], -BRAKE_DECEL, BRAKE_DECEL, self._p_jerk_xy * 2.0, dt)
            pd[i] += vd[i] * dt + 0.5 * a * dt * dt
            vd[i] += a * dt
            ad[i] = a
        self._hold_xy = (pd[0], pd[1])
        self._shape_z(self._hold_z, dt)

    # ------------------------------------------------------------------ the control loop
    def update(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        self._est = est
        self._t = est.time_s
        if not self._armed:
            return _ZERO4
        # vertical acceleration (up) and its magnitude, filtered at the loop rate
        q = est.quat
        w, x, y, z = q
        fx, fy, fz = est.accel_body
        acc_d = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + GRAVITY
        self._acc_up_f += (-acc_d - self._acc_up_f) * 0.27   # ~20 Hz at 400 Hz
        self._step += 1
        if self._step >= self._nav_div:
            self._step = 0
            # mode, landed state, mission progress and events change only here (or in the commands):
            # the shell re-reads them when nav_ticks moves
            self.nav_ticks += 1
            self._nav(est, dt * self._nav_div)
        return self._attitude_and_motors(est, dt)

    def _nav(self, est: Estimate, dt: float) -> None:
        self._yaw_rate_d = 0.0
        self._spool_logic(dt)
        if self._spool != THROTTLE_UNLIMITED:
            # on the ground (idle or spooling): hold targets at the current state
            if self._landed:
                self._ground_targets(est)
                if self._mode == "AUTO" and self._mstate == MissionState.ACTIVE and self._cmd_state == "takeoff":
                    self._run_takeoff(est, dt)
                elif self._mode == "AUTO" and self._cmd_state == "land_descend" and self._spool == GROUND_IDLE:
                    self._run_auto(est, dt)
                elif self._mode in ("LAND", "RTL") and self._spool == GROUND_IDLE:
                    self._auto_disarm_on_land()
                self._land_detector(est, dt, grounded=True)
                self._auto_disarm_idle(dt)
                return
        m = self._mode
        if m == "AUTO":
            self._run_auto(est, dt)
        elif m == "GUIDED":
            if self._guided_takeoff:
                self._run_takeoff(est, dt)
            else:
                self._run_hold(est, dt)
        elif m == "LOITER":
            self._run_hold(est, dt)
        elif m == "LAND":
            self._run_land(est, dt)
        elif m == "RTL":
            self._run_rtl(est, dt)
        elif m == "BRAKE":
            self._run_brake(est, dt)
        elif m == "ALT_HOLD":
            self._shape_z(self._hold_z, dt)
            self._xy_active = False
        else:  # STABILIZE
            self._xy_active = False
            self._z_active = False
        self._pos_control(est, dt)
        self._land_detector(est, dt, grounded=False)
        if self._landed and self._mode in ("LAND", "RTL"):
            self._auto_disarm_on_land()
        self._learn_hover(est, dt)
        self._xy_active = True
        self._z_active = True

    def _auto_disarm_idle(self, dt: float) -> None:
        """DISARM_DELAY (Copter auto_disarm_check): disarm after that long armed on the ground at idle with nothing to do.

        The timer runs only while the vehicle is landed, at ground idle and not about to take off
        (no spool-up, no running mission, no takeoff): a harness-driven run never sits there with
        its clock running, so its flights are unchanged.
        """
        delay = constrain(self.params["DISARM_DELAY"], 0.0, 127.0)
        if delay <= 0 or not self._armed or not self._landed or self._spool != GROUND_IDLE or self.active:
            self._disarm_timer = 0.0
            return
        self._disarm_timer += dt
        if self._disarm_timer >= delay - 1e-9:
            self._disarm_timer = 0.0
            self._do_disarm("Disarming motors")

    def _auto_disarm_on_land(self) -> None:
        if self._spool == THROTTLE_UNLIMITED:
            self._spool = SPOOLING_DOWN
        elif self._spool == GROUND_IDLE and self._armed and (self._mode == "LAND" or self._rtl_state == "land"):
            self._do_disarm("Disarming motors (landed)")
            if self._mode == "AUTO":
                self._mstate = MissionState.COMPLETE

    def _ground_targets(self, est: Estimate) -> None:
        self._pd = list(est.pos_ned)
        self._vd = [0.0, 0.0, 0.0]
        self._ad = [0.0, 0.0, 0.0]
        self._roll_t = 0.0
        self._pitch_t = 0.0
        self._thr_out = 0.0
        self._yaw_d = est.euler[2]

    def _spool_logic(self, dt: float) -> None:
        s = self._spool
        step = dt / self._p_spool_time
        if s == SPOOLING_UP:
            self._spool_ratio += step
            if self._spool_ratio >= 1.0:
                self._spool_ratio = 1.0
                self._spool = THROTTLE_UNLIMITED
                self._reset_controllers()
                self._pid_accz.reset(0.0)
        elif s == SPOOLING_DOWN:
            self._spool_ratio -= step
            if self._spool_ratio <= 0.0:
                self._spool_ratio = 0.0
                self._spool = GROUND_IDLE
        elif s == GROUND_IDLE:
            self._spool_ratio = 0.0
        elif s == THROTTLE_UNLIMITED:
            self._spool_ratio = 1.0
            # a landed vehicle with nothing to do spools down (make_safe_ground_handling)
            if self._landed and not self._is_taking_off():
                self._spool = SPOOLING_DOWN

    def _pos_control(self, est: Estimate, dt: float) -> None:
        pn, pe, pdn = est.pos_ned
        vn, ve, vdn = est.vel_ned
        pd, vd, ad = self._pd, self._vd, self._ad
        yaw = est.euler[2]
        if self._xy_active:
            cx, cy = sqrt_controller_2d(pd[0] - pn, pd[1] - pe, self._p_posxy_p, self._p_accel, dt)
            vtx = cx + vd[0]
            vty = cy + vd[1]
            lim = self._xy_lim
            ax = self._pid_vn.update(vtx, vn, dt, lim) + ad[0]
            ay = self._pid_ve.update(vty, ve, dt, lim) + ad[1]
            am = _sqrt(ax * ax + ay * ay)
            amax = self._p_accel_lean
            self._xy_lim = am > amax
            if am > amax:
                ax *= amax / am
                ay *= amax / am
            cyw = _cos(yaw)
            syw = _sin(yaw)
            fwd = ax * cyw + ay * syw
            rgt = -ax * syw + ay * cyw
            pitch = _atan(-fwd / GRAVITY)
            roll = _atan(rgt * _cos(pitch) / GRAVITY)
            amx = self._p_angle_max
            self._pitch_t = -amx if pitch < -amx else (amx if pitch > amx else pitch)
            self._roll_t = -amx if roll < -amx else (amx if roll > amx else roll)
        else:
            self._roll_t = 0.0
            self._pitch_t = 0.0
        if self._z_active:
            ez = pdn - pd[2]                      # up error = desired up - actual up
            corr = sqrt_controller(ez, self._p_posz_p, self._p_accel_z, dt)
            lo = -self._p_speed_dn
            hi = self._p_speed_up
            corr = lo if corr < lo else (hi if corr > hi else corr)
            vz_t = corr - vd[2]
            az_t = (vz_t - (-vdn)) * self._p_velz_p - ad[2]
            acc_up = self._acc_up_f
            limits = self._limits
            limz = (limits[2] and az_t < acc_up) or (limits[3] and az_t > acc_up)
            thr = self._pid_accz.update(az_t, acc_up, dt, limz) + self._thr_hover
        else:
            thr = self._thr_hover       # STABILIZE: throttle stick centred = hover throttle
        # angle boost
        eul = est.euler
        cos_tilt = _cos(eul[0]) * _cos(eul[1])
        if self._p_angle_boost:
            inv = 10.0 * cos_tilt
            inv = 0.0 if inv < 0.0 else (1.0 if inv > 1.0 else inv)
            thr = thr * inv / (0.5 if cos_tilt < 0.5 else (1.0 if cos_tilt > 1.0 else cos_tilt))
        self._thr_out = 0.0 if thr < 0.0 else (1.0 if thr > 1.0 else thr)
        # yaw: along the target velocity (AUTO waypoints), otherwise held
        # throttle mix: minimum while calmly descending / landing, maximum otherwise
        descending = vd[2] > 0.0
        calm = abs(self._acc_up_f) < 3.0
        target_mix = self._p_mix_min if (descending and calm) else self._p_mix_max
        if self._landed:
            target_mix = self._p_mix_min
        m = self._thr_mix
        d = target_mix - m
        lo = -0.5 * dt
        hi = 2.0 * dt
        m += lo if d < lo else (hi if d > hi else d)
        self._thr_mix = m

    def _learn_hover(self, est: Estimate, dt: float) -> None:
        learn = self._p_hover_learn
        if learn < 1 or self._landed or not self._z_active:
            return
        eul = est.euler
        if abs(est.vel_ned[2]) < 0.6 and abs(eul[0]) < 0.0873 and abs(eul[1]) < 0.0873:
            th = self._thr_hover + (dt / (dt + 10.0)) * (self._thr_out - self._thr_hover)
            self._thr_hover = 0.125 if th < 0.125 else (0.6875 if th > 0.6875 else th)
            if learn >= 2:
                self.params["MOT_THST_HOVER"] = self._thr_hover

    def _land_detector(self, est: Estimate, dt: float, grounded: bool) -> None:
        if grounded:
            self._land_count = 0.0
            self._land_maybe = self._landed
            return
        if self._landed:
            return
        lim_lo = self._limits[2] or self._thr_out <= 0.0
        mix_min = self._thr_mix < 1.25 * self._p_mix_min
        acc = abs(self._acc_up_f)
        still = acc <= LAND_DETECTOR_ACCEL_MAX
        slow = abs(est.vel_ned[2]) < 1.0
        if lim_lo and mix_min and still and slow and not self._is_taking_off():
            self._land_count += dt
            if self._land_count >= LAND_DETECTOR_TRIGGER_S:
                self._landed = True
                self._text(6, "Landed")
        else:
            self._land_count = 0.0
        self._land_maybe = self._landed or self._land_count >= LAND_DETECTOR_MAYBE_S

    # ------------------------------------------------------------------ attitude, rate, motors (400 Hz)
    def _attitude_and_motors(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        spool = self._spool
        spin_arm = self._p_spin_arm
        if spool == GROUND_IDLE:
            self._att_e = [est.euler[0], est.euler[1], est.euler[2]]
            self._att_r = [0.0, 0.0, 0.0]
            return (spin_arm, spin_arm, spin_arm, spin_arm)
        spin_min = self._p_spin_min
        if spool != THROTTLE_UNLIMITED:
            v = spin_arm + (spin_min - spin_arm) * self._spool_ratio
            self._att_e = [est.euler[0], est.euler[1], est.euler[2]]
            self._att_r = [0.0, 0.0, 0.0]
            return (v, v, v, v)
        r_out, p_out, y_out = self._attitude_rate(est, dt)
        thr = self._thr_out
        mix = self._thr_mix
        tam = thr * (1.0 - mix) + self._thr_hover * mix
        if tam < thr:
            tam = thr
        out = self._out
        c = self._c_motors
        if c is not None:                    # the same in C (sitl/_acatt.c)
            self._limits, m = c(thr, r_out, p_out, y_out, tam, self._p_headroom, out, self._p_expo_k, spin_min,
                                self._p_spin_max)
            return m
        self._limits = ardupilot_mix(thr, r_out, p_out, y_out, tam, self._p_headroom, out)
        # thrust linearisation (MOT_THST_EXPO) and spin range
        t0, t1, t2, t3 = out
        t0 = 0.0 if t0 < 0.0 else (1.0 if t0 > 1.0 else t0)
        t1 = 0.0 if t1 < 0.0 else (1.0 if t1 > 1.0 else t1)
        t2 = 0.0 if t2 < 0.0 else (1.0 if t2 > 1.0 else t2)
        t3 = 0.0 if t3 < 0.0 else (1.0 if t3 > 1.0 else t3)
        ex = self._p_expo_k
        if ex is not None:
            a, b, c, k = ex
            return (spin_min + (a + _sqrt(b + c * t0)) * k, spin_min + (a + _sqrt(b + c * t1)) * k,
                    spin_min + (a + _sqrt(b + c * t2)) * k, spin_min + (a + _sqrt(b + c * t3)) * k)
        span = self._p_spin_max - spin_min
        return (spin_min + span * t0, spin_min + span * t1, spin_min + span * t2, spin_min + span * t3)

    def _attitude_rate(self, est: Estimate, dt: float) -> tuple[float, float, float]:
        # (the 400 Hz path: q_from_euler, q_mul, wrap_pi and, when the gains allow, sqrt_controller written
        # out with its constants from _apply_params; state in locals)
        sq = self._p_att_sq
        if sq is None or not dt > 0.0:
            return self._attitude_rate_generic(est, dt)
        c = self._c_att
        if c is not None:                    # the same in C (sitl/_acatt.c), then the rate PIDs below
            rt_p, rt_q, rt_r = c(sq, self._att_e, self._att_r, self._p_tc_p, self._p_acc_max, self._roll_t,
                                 self._pitch_t, self._yaw_d, self._yaw_rate_d, self._p_slew_yaw, est.quat,
                                 self._p_ang_p, dt)
            return self._rate_pids(rt_p, rt_q, rt_r, est, dt)
        (l0, h0, w0), (l1, h1, w1), (l2, h2, w2), (l3, h3, w3), (l4, h4, w4), (l5, h5, w5) = sq
        # --- Euler input shaping toward the angle targets (input_euler_angle_roll_pitch_yaw)
        ae = self._att_e
        ar = self._att_r
        ae0, ae1, ae2 = ae
        ar0, ar1, ar2 = ar
        tc_p = self._p_tc_p
        amr, amp, amy = self._p_acc_max
        # roll: d = sqrt_controller(x, tc_p, amr, dt)
        x = self._roll_t - ae0
        if x > l0:
            d = _sqrt(w0 * (x - h0))
        elif x < -l0:
            d = -_sqrt(w0 * (-x - h0))
        else:
            d = x * tc_p
        m = (x if x > 0.0 else -x) / dt
        if d > m:
            d = m
        elif d < -m:
            d = -m
        dv = amr * dt
        d = ar0 + dv if d > ar0 + dv else (ar0 - dv if d < ar0 - dv else d)
        ar0 = d
        ae0 += d * dt
        # pitch
        x = self._pitch_t - ae1
        if x > l1:
            d = _sqrt(w1 * (x - h1))
        elif x < -l1:
            d = -_sqrt(w1 * (-x - h1))
        else:
            d = x * tc_p
        m = (x if x > 0.0 else -x) / dt
        if d > m:
            d = m
        elif d < -m:
            d = -m
        dv = amp * dt
        d = ar1 + dv if d > ar1 + dv else (ar1 - dv if d < ar1 - dv else d)
        ar1 = d
        ae1 += d * dt
        # yaw (slew limited by ATC_SLEW_YAW, with the turn-rate feed-forward)
        x = self._yaw_d - ae2
        if not -_pi <= x < _pi:
            x = (x + _pi) % _tau - _pi
        if x > l2:
            d = _sqrt(w2 * (x - h2))
        elif x < -l2:
            d = -_sqrt(w2 * (-x - h2))
        else:
            d = x * tc_p
        m = (x if x > 0.0 else -x) / dt
        if d > m:
            d = m
        elif d < -m:
            d = -m
        d += self._yaw_rate_d
        sl = self._p_slew_yaw
        d = sl if d > sl else (-sl if d < -sl else d)
        dv = amy * dt
        d = ar2 + dv if d > ar2 + dv else (ar2 - dv if d < ar2 - dv else d)
        ar2 = d
        x = ae2 + d * dt
        if not -_pi <= x < _pi:
            x = (x + _pi) % _tau - _pi
        ae2 = x
        ae[0] = ae0
        ae[1] = ae1
        ae[2] = ae2
        ar[0] = ar0
        ar[1] = ar1
        ar[2] = ar2
        # --- attitude error (quaternion) -> rate targets through the square-root angle controllers
        # target quaternion (q_from_euler), error = conj(q) * target (q_mul)
        cr = _cos(0.5 * ae0)
        sr = _sin(0.5 * ae0)
        cp = _cos(0.5 * ae1)
        sp = _sin(0.5 * ae1)
        cy = _cos(0.5 * ae2)
        sy = _sin(0.5 * ae2)
        bw = cr * cp * cy + sr * sp * sy
        bx = sr * cp * cy - cr * sp * sy
        by = cr * sp * cy + sr * cp * sy
        bz = cr * cp * sy - sr * sp * cy
        aw, ax, ay, az = est.quat
        ax = -ax
        ay = -ay
        az = -az
        ew = aw * bw - ax * bx - ay * by - az * bz
        ex = aw * bx + ax * bw + ay * bz - az * by
        ey = aw * by - ax * bz + ay * bw + az * bx
        ez = aw * bz + ax * by - ay * bx + az * bw
        if ew < 0.0:
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        vn = _sqrt(ex * ex + ey * ey + ez * ez)
        if vn > 1e-9:
            ang = 2.0 * _atan2(vn, ew) / vn
            ex *= ang
            ey *= ang
            ez *= ang
        else:
            ex *= 2.0
            ey *= 2.0
            ez *= 2.0
        # feed-forward: Euler rate target -> body rates (at the target attitude)
        sr, cr = _sin(ae0), _cos(ae0)
        sp, cp = _sin(ae1), _cos(ae1)
        ff_p = ar0 - sp * ar2
        ff_q = cr * ar1 + sr * cp * ar2
        ff_r = -sr * ar1 + cr * cp * ar2
        kp0, kp1, kp2 = self._p_ang_p
        # rt = sqrt_controller(e, kp, accel max, dt) + ff, each axis
        if ex > l3:
            o = _sqrt(w3 * (ex - h3))
        elif ex < -l3:
            o = -_sqrt(w3 * (-ex - h3))
        else:
            o = ex * kp0
        m = (ex if ex > 0.0 else -ex) / dt
        if o > m:
            o = m
        elif o < -m:
            o = -m
        rt_p = o + ff_p
        if ey > l4:
            o = _sqrt(w4 * (ey - h4))
        elif ey < -l4:
            o = -_sqrt(w4 * (-ey - h4))
        else:
            o = ey * kp1
        m = (ey if ey > 0.0 else -ey) / dt
        if o > m:
            o = m
        elif o < -m:
            o = -m
        rt_q = o + ff_q
        if ez > l5:
            o = _sqrt(w5 * (ez - h5))
        elif ez < -l5:
            o = -_sqrt(w5 * (-ez - h5))
        else:
            o = ez * kp2
        m = (ez if ez > 0.0 else -ez) / dt
        if o > m:
            o = m
        elif o < -m:
            o = -m
        rt_r = o + ff_r
        return self._rate_pids(rt_p, rt_q, rt_r, est, dt)

    def _rate_pids(self, rt_p: float, rt_q: float, rt_r: float, est: Estimate, dt: float) -> tuple[float, float, float]:
        """The rate PIDs of _attitude_rate: body-rate targets to roll, pitch and yaw outputs (-1..1)."""
        gx, gy, gz = est.gyro
        lim_rp, lim_y = self._limits[0], self._limits[1]
        r_out = self._pid_rll.update(rt_p, gx, dt, lim_rp)
        p_out = self._pid_pit.update(rt_q, gy, dt, lim_rp)
        y_out = self._pid_yaw.update(rt_r, gz, dt, lim_y)
        r_out = -1.0 if r_out < -1.0 else (1.0 if r_out > 1.0 else r_out)
        p_out = -1.0 if p_out < -1.0 else (1.0 if p_out > 1.0 else p_out)
        y_out = -1.0 if y_out < -1.0 else (1.0 if y_out > 1.0 else y_out)
        return r_out, p_out, y_out

    def _attitude_rate_generic(self, est: Estimate, dt: float) -> tuple[float, float, float]:
        # (any gains: sqrt_controller called)
        # --- Euler input shaping toward the angle targets (input_euler_angle_roll_pitch_yaw)
        ae = self._att_e
        ar = self._att_r
        ae0, ae1, ae2 = ae
        ar0, ar1, ar2 = ar
        tc_p = 1.0 / self._p_input_tc
        amr, amp, amy = self._p_acc_max
        sqc = sqrt_controller
        # roll
        d = sqc(self._roll_t - ae0, tc_p, amr, dt)
        dv = amr * dt
        d = ar0 + dv if d > ar0 + dv else (ar0 - dv if d < ar0 - dv else d)
        ar0 = d
        ae0 += d * dt
        # pitch
        d = sqc(self._pitch_t - ae1, tc_p, amp, dt)
        dv = amp * dt
        d = ar1 + dv if d > ar1 + dv else (ar1 - dv if d < ar1 - dv else d)
        ar1 = d
        ae1 += d * dt
        # yaw (slew limited by ATC_SLEW_YAW, with the turn-rate feed-forward)
        a = self._yaw_d - ae2
        if not -_pi <= a < _pi:
            a = (a + _pi) % _tau - _pi
        d = sqc(a, tc_p, amy, dt) + self._yaw_rate_d
        sl = self._p_slew_yaw
        d = sl if d > sl else (-sl if d < -sl else d)
        dv = amy * dt
        d = ar2 + dv if d > ar2 + dv else (ar2 - dv if d < ar2 - dv else d)
        ar2 = d
        a = ae2 + d * dt
        if not -_pi <= a < _pi:
            a = (a + _pi) % _tau - _pi
        ae2 = a
        ae[0] = ae0
        ae[1] = ae1
        ae[2] = ae2
        ar[0] = ar0
        ar[1] = ar1
        ar[2] = ar2
        # --- attitude error (quaternion) -> rate targets through the square-root angle controllers
        # target quaternion (q_from_euler), error = conj(q) * target (q_mul)
        cr = _cos(0.5 * ae0)
        sr = _sin(0.5 * ae0)
        cp = _cos(0.5 * ae1)
        sp = _sin(0.5 * ae1)
        cy = _cos(0.5 * ae2)
        sy = _sin(0.5 * ae2)
        bw = cr * cp * cy + sr * sp * sy
        bx = sr * cp * cy - cr * sp * sy
        by = cr * sp * cy + sr * cp * sy
        bz = cr * cp * sy - sr * sp * cy
        aw, ax, ay, az = est.quat
        ax = -ax
        ay = -ay
        az = -az
        ew = aw * bw - ax * bx - ay * by - az * bz
        ex = aw * bx + ax * bw + ay * bz - az * by
        ey = aw * by - ax * bz + ay * bw + az * bx
        ez = aw * bz + ax * by - ay * bx + az * bw
        if ew < 0.0:
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        vn = _sqrt(ex * ex + ey * ey + ez * ez)
        if vn > 1e-9:
            ang = 2.0 * _atan2(vn, ew) / vn
            ex *= ang
            ey *= ang
            ez *= ang
        else:
            ex *= 2.0
            ey *= 2.0
            ez *= 2.0
        # feed-forward: Euler rate target -> body rates (at the target attitude)
        sr, cr = _sin(ae0), _cos(ae0)
        sp, cp = _sin(ae1), _cos(ae1)
        ff_p = ar0 - sp * ar2
        ff_q = cr * ar1 + sr * cp * ar2
        ff_r = -sr * ar1 + cr * cp * ar2
        kp = self._p_ang_p
        rt_p = sqc(ex, kp[0], amr, dt) + ff_p
        rt_q = sqc(ey, kp[1], amp, dt) + ff_q
        rt_r = sqc(ez, kp[2], amy, dt) + ff_r
        # --- rate PIDs
        gx, gy, gz = est.gyro
        lim_rp, lim_y = self._limits[0], self._limits[1]
        r_out = self._pid_rll.update(rt_p, gx, dt, lim_rp)
        p_out = self._pid_pit.update(rt_q, gy, dt, lim_rp)
        y_out = self._pid_yaw.update(rt_r, gz, dt, lim_y)
        r_out = -1.0 if r_out < -1.0 else (1.0 if r_out > 1.0 else r_out)
        p_out = -1.0 if p_out < -1.0 else (1.0 if p_out > 1.0 else p_out)
        y_out = -1.0 if y_out < -1.0 else (1.0 if y_out > 1.0 else y_out)
        return r_out, p_out, y_out


class _WpNav:
    """ArduPilot-style waypoint navigator: S-curve legs, corner blending, track and speed scalers."""

    def __init__(self, stack: ArduCopterStack):
        self.s = stack
        self.prev = SCurve()
        self.this = SCurve()
        self.next = SCurve()
        self.speed = stack._p_wp_speed
        self.reset()

    def reset(self) -> None:
        """Forget the legs (the next destination starts from the desired position); keep the speed."""
        self.prev.init()
        self.this.init()
        self.next.init()
        self.fast = False
        self.reached = True
        self.active = False
        self.dest = None
        self.next_dest = None
        self.track_scaler = 1.0
        self.offset_vel = self.speed
        self.offset_acc = 0.0
        self.leg_speed = self.speed

    def _plan(self, leg: SCurve, origin, dest) -> None:
        s = self.s
        leg.calculate_track(origin, dest, self.speed, s._p_speed_up, s._p_speed_dn, s._p_accel, s._p_accel_z,
                            s._p_jerk)

    def set_speed_xy(self, speed: float) -> None:
        self.speed = max(0.2, speed)
        if self.fast and self.dest is not None and self.next_dest is not None and self.next.time <= 0.0:
            self._plan(self.next, self.dest, self.next_dest)

    def set_destination(self, dest) -> None:
        s = self.s
        if self.active and self.reached and self.dest is not None:
            origin = self.dest
            self.prev, self.this = self.this, self.prev
            if self.fast and self.next.segs and self.next_dest is not None and _same(self.next_dest, dest):
                self.this, self.next = self.next, self.this
            else:
                self._plan(self.this, origin, dest)
        else:
            # start from the current desired position (stopping point of the position controller)
            origin = (s._pd[0], s._pd[1], s._pd[2])
            self.prev.init()
            self._plan(self.this, origin, dest)
            self.track_scaler = 1.0
            self.offset_vel = self.speed
            self.offset_acc = 0.0
        self.next.init()
        self.next_dest = None
        self.dest = tuple(dest)
        self.fast = False
        self.reached = False
        self.active = True
        self.leg_speed = self.speed

    def set_destination_next(self, nxt) -> None:
        self.next_dest = tuple(nxt)
        self._plan(self.next, self.dest, self.next_dest)
        self.fast = self.next.segs != []

    def update(self, est: Estimate, dt: float, yaw: bool = True) -> None:
        s = self.s
        pd, vd = s._pd, s._vd
        # track scaler: slow the trajectory when the vehicle lags behind it
        vx, vy, vz = vd
        vl = _sqrt(vx * vx + vy * vy + vz * vz)
        ts = 1.0
        pn, pe, pdn = est.pos_ned
        if vl > 1e-6:
            ux, uy, uz = vx / vl, vy / vl, vz / vl
            en = pd[0] - pn
            ee = pd[1] - pe
            ed = pd[2] - pdn
            err = en * ux + ee * uy + ed * uz
            evn, eve, evd = est.vel_ned
            tv = evn * ux + eve * uy + evd * uz
            ts = 0.05 + (tv - s._p_posxy_p * err) / vl
            ts = 0.0 if ts < 0.0 else (1.0 if ts > 1.0 else ts)
        tc = s._p_accel / s._p_jerk
        f = dt / tc
        self.track_scaler += (ts - self.track_scaler) * (f if f < 1.0 else 1.0)
        # speed offset shaping (DO_CHANGE_SPEED)
        self.offset_vel += self.offset_acc * dt
        self.offset_acc = shape_vel_accel(self.speed, 0.0, self.offset_vel, self.offset_acc, -s._p_accel, s._p_accel,
                                          s._p_jerk, dt)
        vs = self.offset_vel / self.leg_speed if self.leg_speed > 0 else 1.0
        k = self.track_scaler * vs
        acc, finished = advance_legs(self.prev, self.this, self.next, s._p_wp_radius, s._p_accel_c, self.fast, k * dt)
        pd[0], pd[1], pd[2] = acc[0], acc[1], acc[2]
        vd[0], vd[1], vd[2] = acc[3] * vs, acc[4] * vs, acc[5] * vs
        vs2 = vs * vs
        s._ad[0], s._ad[1], s._ad[2] = acc[6] * vs2, acc[7] * vs2, acc[8] * vs2
        if not self.reached and finished:
            if self.fast:
                self.reached = True
            else:
                d = self.dest
                dn = pn - d[0]
                de = pe - d[1]
                dd = pdn - d[2]
                if dn * dn + de * de + dd * dd <= s._p_wp_radius * s._p_wp_radius:
                    self.reached = True
        # (a consumed leg holds its destination: advance_legs keeps returning its end)
        # yaw along the desired horizontal velocity (AC_PosControl::calculate_yaw_and_rate_yaw)
        if yaw and s._p_yaw_along:
            hx, hy = vd[0], vd[1]
            hs = _sqrt(hx * hx + hy * hy)
            if hs > 0.05 * self.speed:
                axd, ayd = s._ad[0], s._ad[1]
                fwd = (axd * hx + ayd * hy) / hs
                tx = axd - hx * fwd / hs
                ty = ayd - hy * fwd / hs
                rate = _sqrt(tx * tx + ty * ty) / hs
                if ty * hx - tx * hy < 0.0:
                    rate = -rate
                s._yaw_d = _atan2(hy, hx)
                s._yaw_rate_d = rate
            else:
                s._yaw_rate_d = 0.0
        else:
            s._yaw_rate_d = 0.0


def _same(a, b) -> bool:
    return abs(a[0] - b[0]) < 1e-6 and abs(a[1] - b[1]) < 1e-6 and abs(a[2] - b[2]) < 1e-6
