"""The built-in PX4-like flight stack (family "px4").

Design (after PX4 main multicopter with the rc.mc_defaults airframe defaults, re-derived from its
documented behaviour and parameters; see sitl/README.md for every default and its source):

* Navigator: mission items become a (previous, current, next) triplet; a waypoint is reached when
  the vehicle is within NAV_ACC_RAD horizontally and NAV_MC_ALT_RAD vertically, then its hold time
  runs; TAKEOFF climbs to max(item altitude, MIS_TAKEOFF_ALT); LAND flies to its position at the
  current altitude first; a waypoint's finite yaw (param4) is its heading, else yaw points toward
  the waypoint (MPC_YAW_MODE 0); rate-limited by MPC_YAWRAUTO_MAX.
* Trajectory (FlightTaskAuto + PositionSmoothing, 50 Hz): a velocity setpoint toward the current
  waypoint (or an L1-style crossing point while turning) whose speed is limited so that the vehicle
  can brake to the speed allowed at the waypoint, computed from the angle between the legs, the
  acceptance radius, MPC_ACC_HOR and MPC_XY_TRAJ_P; then per-axis jerk-limited velocity smoothing
  (MPC_JERK_AUTO, MPC_ACC_HOR, MPC_ACC_UP_MAX/DOWN_MAX) with time synchronisation and a time
  stretch when the vehicle lags (MPC_XY_ERR_MAX).
* Position control (50 Hz): P position (MPC_XY_P, MPC_Z_P), PID velocity in acceleration units
  (MPC_*_VEL_*_ACC) with anti-windup, acceleration to a thrust vector around the estimated hover
  thrust (MPC_THR_HOVER, hover thrust estimator), tilt limit MPC_TILTMAX_AIR, thrust limits and
  horizontal margin (MPC_THR_MIN/MAX/XY_MARG), attitude setpoint from the thrust vector and yaw.
* Attitude control (200 Hz): quaternion P control with reduced-attitude yaw de-prioritisation
  (MC_ROLL_P, MC_PITCH_P, MC_YAW_P, MC_YAW_WEIGHT), yaw-rate feed-forward, rate limits.
* Rate control (400 Hz): PID with derivative on the filtered gyro derivative (IMU_GYRO_CUTOFF,
  IMU_DGYRO_CUTOFF), K gains, integrator with limits, I-factor and saturation anti-windup.
* Control allocation: pseudo-inverse of the IRIS rotor geometry (CA_ROTORn_*) with sequential
  desaturation, airmode off; motors output 0..1 directly (no minimum spin: armed idle is 0, as the
  PX4 SITL output driver's PWM_MAIN_MIN = 1000).
* Takeoff ramp (COM_SPOOLUP_TIME, MPC_TKO_RAMP_T, MPC_TKO_SPEED), land detector (ground contact ->
  maybe landed -> landed), landing speed between MPC_LAND_ALT1/ALT2, auto-disarm COM_DISARM_LAND.

No RC is modelled: sticks are neutral (centred in the air, throttle down on the ground).
"""
from __future__ import annotations

import math
from typing import Sequence

from aircraft import native
from sitl.control.mathutil import GRAVITY, constrain, lp_alpha, q_from_two_vectors, q_mul, wrap_pi
from sitl.control.mixer import Px4Allocator
from sitl.control.velsmooth import VelocitySmoothing, time_synchronize
from sitl.core import Estimate, LandedState, MissionState, NavItem, StackEvents
from sitl.px4_params import DEFAULTS   # names, defaults and ranges: data, read by the harness too

CMD_WAYPOINT = 16
CMD_LOITER_TIME = 19
CMD_RTL = 20
CMD_LAND = 21
CMD_TAKEOFF = 22
CMD_CHANGE_SPEED = 178
NAV_CMDS = (CMD_WAYPOINT, CMD_LOITER_TIME, CMD_RTL, CMD_LAND, CMD_TAKEOFF)

MODES = ("MANUAL", "ALTCTL", "POSCTL", "AUTO.MISSION", "AUTO.LOITER", "AUTO.RTL", "AUTO.LAND",
         "AUTO.TAKEOFF", "AUTO.READY")
ARMABLE = ("MANUAL", "ALTCTL", "POSCTL", "AUTO.MISSION", "AUTO.LOITER", "AUTO.TAKEOFF", "AUTO.READY")

POS_HZ = 50.0
ATT_HZ = 200.0
# land detector stage times (MulticopterLandDetector hysteresis, about 1 s in total)
GROUND_CONTACT_S = 0.35
MAYBE_LANDED_S = 0.25
LANDED_S = 0.3

# takeoff states (PX4 Takeoff.hpp)
TK_DISARMED, TK_SPOOLUP, TK_READY, TK_RAMPUP, TK_FLIGHT = range(5)

_ZERO4 = (0.0, 0.0, 0.0, 0.0)
_px4rate = native.load("sitl._px4rate")       # _rate_and_allocate, _attitude in C (setup.py; optional)
_sqrt = math.sqrt
_atan2 = math.atan2
_cos = math.cos
_sin = math.sin
_tan = math.tan
_acos = math.acos
_asin = math.asin


def max_speed_from_distance(jerk: float, accel: float, dist: float, final_speed: float) -> float:
    """PX4 TrajMath::computeMaxSpeedFromDistance (re-derived)."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * dist - final_speed * final_speed
    v = 0.5 * (-b + _sqrt(b * b - 4.0 * c))
    return v if v > final_speed else final_speed


def max_speed_in_waypoint(alpha: float, accel: float, d: float) -> float:
    """PX4 TrajMath::computeMaxSpeedInWaypoint: tangent circle of two legs of length d at angle alpha."""
    return _sqrt(max(0.0, accel * d * _tan(alpha / 2.0)))


class Px4Stack:
    """PX4-like modes, arming, mission execution, trajectory and control (see module doc)."""

    family = "px4"

    def __init__(self, params: dict[str, float] | None = None, *, rate_hz: float = 400.0,
                 compiled: bool | None = None):
        self.params: dict[str, float] = dict(DEFAULTS)
        if params:
            self.params.update(params)
        self.events = StackEvents()
        self.nav_ticks = 0              # runs of the position loop (see update)
        self.rate_hz = rate_hz
        # the 400 Hz rate loop and allocation and the 200 Hz attitude loop in C where built (None: unless CPSDIFF_PURE_PYTHON=1)
        c = native.use(_px4rate, compiled)
        self._c_rate = _px4rate.rate_and_allocate if c else None
        self._c_att = _px4rate.attitude if c else None
        self._pos_div = max(1, int(round(rate_hz / POS_HZ)))
        self._att_div = max(1, int(round(rate_hz / ATT_HZ)))
        self._alloc = Px4Allocator((0.1, -0.1, 0.1, -0.1), (0.1, -0.1, -0.1, 0.1), (0.05, 0.05, -0.05, -0.05))
        self._traj = (VelocitySmoothing(), VelocitySmoothing(), VelocitySmoothing())
        self._apply_params()
        self._items: list[NavItem] = []
        self._armed = False
        self._mode = "AUTO.LOITER"
        self._mstate = MissionState.NO_MISSION
        self._idx = 0
        self._cur_seq = 0
        self._t = 0.0
        self._step_pos = 0
        self._step_att = 0
        self._est: Estimate | None = None
        self._hover = self.params["MPC_THR_HOVER"]
        self._landed = True
        self._maybe_landed = True
        self._ground_contact = True
        self._gc_t = self._ml_t = self._ld_t = 0.0
        self._landed_since = 0.0
        self._arm_t = 0.0
        self._tk = TK_DISARMED
        self._tk_t0 = 0.0
        self._tk_progress = 0.0
        self._cruise = self.params["MPC_XY_CRUISE"]
        self._acc_ef = [0.0, 0.0, 0.0]
        self._vel_dot = [0.0, 0.0, 0.0]
        self._gyro_f = (0.0, 0.0, 0.0)        # low-passed gyro (its previous value feeds the derivative)
        self._ang_acc = (0.0, 0.0, 0.0)
        self._rate_int = (0.0, 0.0, 0.0)
        self._rate_sp = (0.0, 0.0, 0.0)
        self._q_sp = (1.0, 0.0, 0.0, 0.0)
        self._thrust = 0.0
        self._vel_int = [0.0, 0.0, 0.0]
        self._out = [0.0, 0.0, 0.0, 0.0]
        self._yaw_sp = 0.0
        self._yaw_sp_prev = 0.0
        self._yawspeed_sp = 0.0
        self._yawspeed_f = 0.0
        self._task = "idle"         # idle | position | takeoff | land | manual | altitude
        self._target = (0.0, 0.0, 0.0)
        self._prev_wp = (0.0, 0.0, 0.0)
        self._next_wp = None
        self._max_speed_prev = 0.0
        self._land_speed_sp = 0.0
        self._item_state = ""
        self._inside_t = None
        self._item_yaw: float | None = None
        self._rtl_state = ""
        self._pending_arm_start = False

    # ------------------------------------------------------------------ parameters
    def _apply_params(self) -> None:
        p = self.params
        self._alloc.configure(tuple(p[f"CA_ROTOR{i}_PX"] for i in range(4)),
                              tuple(p[f"CA_ROTOR{i}_PY"] for i in range(4)),
                              tuple(p[f"CA_ROTOR{i}_KM"] for i in range(4)))
        self._rk = (p["MC_ROLLRATE_K"], p["MC_PITCHRATE_K"], p["MC_YAWRATE_K"])
        self._rp = (p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"])
        self._ri = (p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"])
        self._rd = (p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"])
        self._rff = (p["MC_ROLLRATE_FF"], p["MC_PITCHRATE_FF"], p["MC_YAWRATE_FF"])
        self._rlim = (p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"])
        self._att_p = (p["MC_ROLL_P"], p["MC_PITCH_P"], p["MC_YAW_P"])
        self._rate_max = (math.radians(p["MC_ROLLRATE_MAX"]), math.radians(p["MC_PITCHRATE_MAX"]),
                          math.radians(p["MC_YAWRATE_MAX"]))
        self._yaw_w = constrain(p["MC_YAW_WEIGHT"], 0.0, 1.0)
        # the yaw gain is given in full, the weight only de-prioritises the yaw correction
        if self._yaw_w > 1e-4:
            self._att_p = (self._att_p[0], self._att_p[1], self._att_p[2] / self._yaw_w)
        dt = 1.0 / self.rate_hz
        self._a_gyro = lp_alpha(p["IMU_GYRO_CUTOFF"], dt)
        self._a_dgyro = lp_alpha(p["IMU_DGYRO_CUTOFF"], dt)
        self._a_veld = lp_alpha(p["MPC_VELD_LP"], dt * self._pos_div)
        self._tilt_max = math.radians(p["MPC_TILTMAX_AIR"])
        # velocity PID gains (acceleration units): P, I, D, each (x, y, z)
        self._vel_gains = ((p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"]),
                           (p["MPC_XY_VEL_I_ACC"], p["MPC_XY_VEL_I_ACC"], p["MPC_Z_VEL_I_ACC"]),
                           (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"]))
        self._tilt_lnd = math.radians(p["MPC_TILTMAX_LND"])

    def set_param(self, name: str, value: float) -> bool:
        if name not in self.params:
            return False
        self.params[name] = float(value)
        if name == "MPC_THR_HOVER":
            self._hover = constrain(float(value), 0.1, 0.8)
        if name == "MPC_XY_CRUISE":
            self._cruise = float(value)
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
        if self._task == "land":
            return LandedState.LANDING
        if self._task == "takeoff" or self._tk in (TK_RAMPUP,):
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
        if self._task in ("takeoff",):
            return True
        if self._mode == "AUTO.MISSION" and self._mstate == MissionState.ACTIVE:
            return True
        # landed and armed in a mode that lands: the auto-disarm timer runs
        return self._task == "land" or self._mode in ("AUTO.LAND", "AUTO.RTL")

    # ------------------------------------------------------------------ commands
    def set_mode(self, mode: str) -> tuple[bool, str]:
        if mode not in MODES:
            return False, f"mode {mode} not supported"
        if mode == "AUTO.MISSION" and not self._items:
            return False, "Mission rejected: no mission"
        self._enter_mode(mode)
        return True, ""

    def _enter_mode(self, mode: str) -> None:
        prev = self._mode
        if prev == "AUTO.MISSION" and mode != "AUTO.MISSION" and self._mstate == MissionState.ACTIVE:
            self._mstate = MissionState.PAUSED
        self._mode = mode
        self._text(6, f"Mode {mode}")
        if not self._armed:
            self._task = "idle"
            return
        if mode == "AUTO.MISSION":
            self._mission_start_or_resume(None)
        elif mode == "AUTO.LOITER":
            self._hold_here()
        elif mode == "AUTO.TAKEOFF":
            self._start_takeoff_mode(self.params["MIS_TAKEOFF_ALT"])
        elif mode == "AUTO.LAND":
            self._start_land(None)
        elif mode == "AUTO.RTL":
            self._rtl_start()
        elif mode in ("POSCTL", "AUTO.READY"):
            self._hold_here()
        elif mode == "ALTCTL":
            self._hold_here()
            self._task = "altitude" if not self._landed else "idle"
        elif mode == "MANUAL":
            self._task = "manual" if not self._landed else "idle"

    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self._armed:
            return True, ""
        if not force and self._mode not in ARMABLE:
            return False, "Arming denied: not in an armable mode"
        if self._mode == "AUTO.MISSION" and not self._items:
            return False, "Arming denied: no valid mission"
        self._armed = True
        self._arm_t = self._t
        self._landed = self._maybe_landed = self._ground_contact = True
        self._tk = TK_SPOOLUP
        self._tk_t0 = self._t
        self._airborne = False
        self._flew = False
        self._rate_int = (0.0, 0.0, 0.0)
        self._vel_int = [0.0, 0.0, 0.0]
        self._task = "idle"
        self._hold_here()
        self._text(6, "Armed by external command")
        if self._mode == "AUTO.MISSION":
            self._mission_start_or_resume(None)
        elif self._mode == "AUTO.TAKEOFF":
            self._start_takeoff_mode(self._takeoff_req if hasattr(self, "_takeoff_req") else self.params["MIS_TAKEOFF_ALT"])
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self._armed:
            return True, ""
        if not force and not self._landed:
            return False, "Disarming denied: not landed"
        self._do_disarm("Disarmed by external command")
        return True, ""

    def _do_disarm(self, why: str) -> None:
        self._armed = False
        self._tk = TK_DISARMED
        self._task = "idle"
        self._text(6, why)

    def set_mission(self, items: Sequence[NavItem]) -> None:
        self._items = sorted(items, key=lambda it: it.seq)
        self._idx = 0
        self._cur_seq = self._items[0].seq if self._items else 0
        self._mstate = MissionState.NOT_STARTED if self._items else MissionState.NO_MISSION

    def set_current(self, seq: int) -> bool:
        for i, it in enumerate(self._items):
            if it.seq == seq:
                self._idx = i
                self._cur_seq = seq
                if self._mode == "AUTO.MISSION" and self._mstate == MissionState.ACTIVE and self._armed:
                    self._start_item(i)
                elif self._mstate == MissionState.COMPLETE:
                    self._mstate = MissionState.NOT_STARTED
                return True
        return False

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        if not self._items:
            return False, "Mission rejected: no mission"
        start = None
        for i, it in enumerate(self._items):
            if it.seq == first:
                start = i
        if start is None:
            start = 0
        self._idx = start
        self._cur_seq = self._items[start].seq
        self._mstate = MissionState.NOT_STARTED
        self._mode = "AUTO.MISSION"
        self._text(6, "Mode AUTO.MISSION")
        if not self._armed:
            ok, why = self.arm()
            if not ok:
                return False, why
        else:
            self._mission_start_or_resume(start)
        return True, ""

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        if not self._landed and self._armed:
            return False, "Takeoff denied: already flying"
        alt = alt_m if alt_m == alt_m and alt_m > 0 else self.params["MIS_TAKEOFF_ALT"]
        self._takeoff_req = alt
        self._mode = "AUTO.TAKEOFF"
        self._text(6, "Mode AUTO.TAKEOFF")
        if self._armed:
            self._start_takeoff_mode(alt)
        return True, ""

    def land(self) -> tuple[bool, str]:
        return self.set_mode("AUTO.LAND")

    def rtl(self) -> tuple[bool, str]:
        return self.set_mode("AUTO.RTL")

    # ------------------------------------------------------------------ helpers
    def _text(self, sev: int, txt: str) -> None:
        self.events.texts.append((sev, txt))

    def _pos(self):
        est = self._est
        return est.pos_ned if est is not None else (0.0, 0.0, 0.0)

    def _hold_here(self) -> None:
        """Loiter at the current position (AUTO.LOITER / POSCTL with centred sticks)."""
        self._item_yaw = None
        p = self._pos()
        if self._landed:
            self._task = "idle"
        else:
            self._task = "position"
        self._target = (p[0], p[1], p[2])
        self._prev_wp = self._target
        self._next_wp = None
        if self._est is not None:
            self._yaw_sp = self._est.euler[2]

    def _set_position_target(self, target, next_wp=None, prev=None) -> None:
        self._prev_wp = prev if prev is not None else self._target
        self._target = target
        self._next_wp = next_wp
        self._task = "position"

    # ------------------------------------------------------------------ mission (navigator)
    def _mission_start_or_resume(self, start) -> None:
        if not self._items or not self._armed:
            return
        if start is None:
            start = self._idx if self._mstate in (MissionState.PAUSED, MissionState.NOT_STARTED) else 0
        self._mstate = MissionState.ACTIVE
        self._text(6, "Executing mission")
        self._start_item(start)

    def _item_xy(self, it: NavItem):
        if it.has_position:
            return it.north_m, it.east_m
        p = self._pos()
        return p[0], p[1]

    def _start_item(self, i: int) -> None:
        items = self._items
        while True:
            if i >= len(items):
                self._mission_finished()
                return
            it = items[i]
            self._idx = i
            self._cur_seq = it.seq
            if it.command == CMD_CHANGE_SPEED:
                if it.param2 > 0.0:
                    self._cruise = min(it.param2, self.params["MPC_XY_VEL_MAX"])
                self.events.reached.append(it.seq)
                i += 1
                continue
            if it.command not in NAV_CMDS:
                self.events.reached.append(it.seq)
                i += 1
                continue
            break
        self._inside_t = None
        p = self._pos()
        c = it.command
        # a finite yaw (param4, degrees) in a waypoint is the heading PX4 flies it with; NaN: MPC_YAW_MODE
        self._item_yaw = (math.radians(it.param4) if c in (CMD_WAYPOINT, CMD_LOITER_TIME) and
                          math.isfinite(it.param4) else None)
        if c == CMD_TAKEOFF:
            alt = max(it.up_m, self.params["MIS_TAKEOFF_ALT"])
            if not self._landed and -p[2] >= alt - self.params["NAV_MC_ALT_RAD"]:
                self._item_state = "done"
                return
            self._start_takeoff((self._target[0], self._target[1]) if not self._landed else (p[0], p[1]), alt)
            self._item_state = "takeoff"
        elif c in (CMD_WAYPOINT, CMD_LOITER_TIME):
            n, e = self._item_xy(it)
            nxt = self._next_position(i) if (c == CMD_WAYPOINT and it.param1 <= 0.0) else None
            self._set_position_target((n, e, -it.up_m), nxt)
            self._item_state = "wp"
        elif c == CMD_LAND:
            if it.has_position and math.hypot(it.north_m - p[0], it.east_m - p[1]) > self.params["NAV_ACC_RAD"]:
                self._set_position_target((it.north_m, it.east_m, p[2]), None)
                self._item_state = "land_move"
            else:
                self._start_land(self._item_xy(it) if it.has_position else None)
                self._item_state = "land"
        elif c == CMD_RTL:
            self.events.reached.append(it.seq)
            self._mstate = MissionState.COMPLETE
            self._mode = "AUTO.RTL"
            self._text(6, "Mode AUTO.RTL")
            self._rtl_start()

    def _next_position(self, i: int):
        items = self._items
        j = i + 1
        while j < len(items) and items[j].command not in NAV_CMDS:
            j += 1
        if j >= len(items):
            return None
        it = items[j]
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and it.has_position:
            return (it.north_m, it.east_m, -it.up_m)
        if it.command == CMD_LAND and it.has_position:
            return (it.north_m, it.east_m, -items[i].up_m)
        return None

    def _item_reached(self) -> None:
        it = self._items[self._idx]
        self.events.reached.append(it.seq)
        self._start_item(self._idx + 1)

    def _mission_finished(self) -> None:
        self._item_yaw = None
        self._mstate = MissionState.COMPLETE
        self._text(6, "Mission finished" + (", landed" if self._landed else ", loitering"))
        if not self._landed:
            self._target = (self._target[0], self._target[1], self._target[2])
            self._prev_wp = self._target
            self._next_wp = None
            self._task = "position"
        self._item_state = "complete"

    def _run_mission(self, est: Estimate) -> None:
        if self._mstate != MissionState.ACTIVE:
            return
        it = self._items[self._idx]
        st = self._item_state
        p = est.pos_ned
        if st == "takeoff":
            if abs(p[2] - self._target[2]) < self.params["NAV_MC_ALT_RAD"] and not self._landed:
                self._item_reached()
        elif st == "wp":
            t = self._target
            if math.hypot(p[0] - t[0], p[1] - t[1]) < self.params["NAV_ACC_RAD"] and \
                    abs(p[2] - t[2]) < self.params["NAV_MC_ALT_RAD"]:
                if self._inside_t is None:
                    self._inside_t = self._t
                if self._t - self._inside_t >= it.param1:
                    self._item_reached()
        elif st == "land_move":
            t = self._target
            if math.hypot(p[0] - t[0], p[1] - t[1]) < self.params["NAV_ACC_RAD"]:
                self._start_land((it.north_m, it.east_m))
                self._item_state = "land"
        elif st == "land":
            if self._landed:
                self._item_reached()
        elif st == "done":
            self._item_reached()

    # ------------------------------------------------------------------ takeoff / land / rtl
    def _start_takeoff(self, xy, alt: float) -> None:
        p = self._pos()
        self._prev_wp = (xy[0], xy[1], p[2])
        self._target = (xy[0], xy[1], -alt)
        self._next_wp = None
        self._task = "takeoff"
        if self._landed:
            self._reset_traj_to_ground()
            if self._tk in (TK_DISARMED,):
                self._tk = TK_SPOOLUP
                self._tk_t0 = self._t

    def _start_takeoff_mode(self, alt: float) -> None:
        p = self._pos()
        self._start_takeoff((p[0], p[1]), max(alt, 0.5))
        self._item_state = "takeoff_mode"

    def _start_land(self, xy) -> None:
        if xy is None:
            # set_land_item: land where the vehicle is when the item starts
            p = self._pos()
            xy = (p[0], p[1])
        self._target = (xy[0], xy[1], self._pos()[2])
        self._prev_wp = self._target
        self._next_wp = None
        self._task = "land"

    def _rtl_start(self) -> None:
        self._item_yaw = None
        p = self._pos()
        if self._landed:
            self._task = "idle"
            self._rtl_state = "landed"
            return
        dist = math.hypot(p[0], p[1])
        prm = self.params
        acc = prm["NAV_ACC_RAD"]
        ret = prm["RTL_RETURN_ALT"]
        if dist <= acc:
            ret = 2.0 * dist
        else:
            cone = prm["RTL_CONE_ANG"]
            if cone > 0.0 and dist <= prm["RTL_MIN_DIST"]:
                ret = min(dist / _tan(math.radians(constrain(cone, 1.0, 89.0))), ret)
            ret = max(ret, 2.0 * acc)
        self._rtl_alt = max(ret, -p[2])
        self._set_position_target((p[0], p[1], -self._rtl_alt), None, prev=(p[0], p[1], p[2]))
        self._rtl_state = "climb"

    def _run_rtl(self, est: Estimate) -> None:
        s = self._rtl_state
        p = est.pos_ned
        prm = self.params
        if s == "climb":
            if abs(-p[2] - self._rtl_alt) < prm["NAV_MC_ALT_RAD"]:
                self._set_position_target((0.0, 0.0, -self._rtl_alt), None)
                self._rtl_state = "return"
        elif s == "return":
            if math.hypot(p[0], p[1]) < prm["NAV_ACC_RAD"]:
                desc = min(self._rtl_alt, prm["RTL_DESCEND_ALT"])
                self._set_position_target((0.0, 0.0, -desc), None)
                self._rtl_state = "descend"
        elif s == "descend":
            if abs(p[2] - self._target[2]) < prm["NAV_MC_ALT_RAD"]:
                self._rtl_state = "loiter"
                self._rtl_t0 = self._t
        elif s == "loiter":
            delay = prm["RTL_LAND_DELAY"]
            if delay >= 0.0 and self._t - self._rtl_t0 >= delay:
                self._start_land((0.0, 0.0))
                self._rtl_state = "land"

    # ------------------------------------------------------------------ the control loop
    def update(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        self._est = est
        self._t = est.time_s
        if not self._armed:
            return _ZERO4
        # gyro low-pass and its derivative (IMU_GYRO_CUTOFF, IMU_DGYRO_CUTOFF), every step
        f0, f1, f2 = self._gyro_f
        a0, a1, a2 = self._ang_acc
        ag = self._a_gyro
        ad = self._a_dgyro
        g0, g1, g2 = est.gyro
        inv_dt = 1.0 / dt
        gi = f0 + (g0 - f0) * ag
        a0 += ((gi - f0) * inv_dt - a0) * ad
        f0 = gi
        gi = f1 + (g1 - f1) * ag
        a1 += ((gi - f1) * inv_dt - a1) * ad
        f1 = gi
        gi = f2 + (g2 - f2) * ag
        a2 += ((gi - f2) * inv_dt - a2) * ad
        f2 = gi
        self._gyro_f = (f0, f1, f2)
        self._ang_acc = (a0, a1, a2)
        self._step_pos += 1
        if self._step_pos >= self._pos_div:
            self._step_pos = 0
            # mode, landed state, mission progress and events change only here (or in the commands):
            # the shell re-reads them when nav_ticks moves
            self.nav_ticks += 1
            self._position_loop(est, dt * self._pos_div)
        self._step_att += 1
        if self._step_att >= self._att_div:
            self._step_att = 0
            self._attitude(est)
        return self._rate_and_allocate(dt)

    def _position_loop(self, est: Estimate, dt: float) -> None:
        # earth-frame kinematic acceleration (for the velocity D term and the hover estimator)
        w, x, y, z = est.quat
        fx, fy, fz = est.accel_body
        an = (1.0 - 2.0 * (y * y + z * z)) * fx + 2.0 * (x * y - w * z) * fy + 2.0 * (x * z + w * y) * fz
        ae = 2.0 * (x * y + w * z) * fx + (1.0 - 2.0 * (x * x + z * z)) * fy + 2.0 * (y * z - w * x) * fz
        adn = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + GRAVITY
        a = self._a_veld
        vd = self._vel_dot
        vd[0] += (an - vd[0]) * a
        vd[1] += (ae - vd[1]) * a
        vd[2] += (adn - vd[2]) * a
        # commander: auto-disarm after landing, or when not taking off after arming
        if self._landed:
            if self._t - self._landed_since >= self.params["COM_DISARM_LAND"] > 0 and self._tk != TK_SPOOLUP \
                    and self._task not in ("takeoff",) and self._flew:
                self._do_disarm("Disarmed by landing")
                return
            if (not self._flew and self._task not in ("takeoff",) and self.params["COM_DISARM_PRFLT"] > 0
                    and self._t - self._arm_t >= self.params["COM_DISARM_PRFLT"]):
                self._do_disarm("Disarmed: no takeoff")
                return
        # navigator
        if self._mode == "AUTO.MISSION":
            self._run_mission(est)
        elif self._mode == "AUTO.RTL":
            self._run_rtl(est)
        elif self._mode == "AUTO.TAKEOFF" and self._task == "takeoff":
            if abs(est.pos_ned[2] - self._target[2]) < self.params["NAV_MC_ALT_RAD"] and not self._landed:
                self._mode = "AUTO.LOITER"
                self._text(6, "Mode AUTO.LOITER")
                tgt = self._target
                self._hold_here()
                self._target = self._prev_wp = tgt
        if not self._armed:
            return
        self._takeoff_logic(dt)
        self._flight_task(est, dt)
        self._pos_control(est, dt)
        self._land_detector(est, dt)

    _flew = False
    _airborne = False
    _tk_alt0 = 0.0

    def _takeoff_logic(self, dt: float) -> None:
        if self._tk == TK_SPOOLUP and self._t - self._tk_t0 >= self.params["COM_SPOOLUP_TIME"]:
            self._tk = TK_READY
        if self._tk == TK_READY and self._task == "takeoff":
            self._tk = TK_RAMPUP
            self._tk_progress = 0.0
            self._landed = False
            self._landed_since = self._t
            self._flew = True
            self._airborne = False
            self._tk_alt0 = -self._pos()[2]
        if not self._airborne and not self._landed and -self._pos()[2] > self._tk_alt0 + 0.3:
            self._airborne = True
            self._text(6, "Takeoff detected")
        if self._tk == TK_RAMPUP:
            rt = self.params["MPC_TKO_RAMP_T"]
            self._tk_progress = 1.0 if rt <= dt else self._tk_progress + dt / rt
            if self._tk_progress >= 1.0:
                self._tk = TK_FLIGHT

    def _low_takeoff(self) -> bool:
        """Climbing in a takeoff below MPC_LAND_ALT1 above home, where PX4 limits the climb to MPC_TKO_SPEED."""
        return self._task == "takeoff" and -self._pos()[2] < self.params["MPC_LAND_ALT1"]

    def _reset_traj_to_ground(self) -> None:
        """FlightTaskAuto::reActivate on the ground: zero acceleration, 0.7 m/s *down*, at the vehicle.

        PX4 re-activates the task until the takeoff ramp starts, so a climb begins by decelerating
        that downward velocity at the ramp's acceleration (MPC_TKO_SPEED / MPC_TKO_RAMP_T).
        """
        p = self._pos()
        self._traj[0].reset(0.0, 0.0, p[0])
        self._traj[1].reset(0.0, 0.0, p[1])
        self._traj[2].reset(0.0, 0.7, p[2])
        self._max_speed_prev = 0.0

    def _traj_limits(self, vz_sp: float) -> None:
        p = self.params
        tx, ty, tz = self._traj
        for ax in (tx, ty):
            ax.max_jerk = p["MPC_JERK_AUTO"]
            ax.max_accel = p["MPC_ACC_HOR"]
            ax.max_vel = p["MPC_XY_VEL_MAX"]
        tz.max_jerk = p["MPC_JERK_AUTO"]
        if self._low_takeoff():
            # FlightTaskAuto::_updateTrajConstraints: the takeoff speed and the ramp's acceleration
            # apply below MPC_LAND_ALT1 only, and the trajectory is held at the vehicle's altitude
            tz.max_vel = p["MPC_TKO_SPEED"]
            tz.max_accel = min(p["MPC_ACC_UP_MAX"], p["MPC_TKO_SPEED"] / max(p["MPC_TKO_RAMP_T"], 1e-3))
            tz.x = self._pos()[2]
        elif vz_sp < 0.0:
            tz.max_vel = p["MPC_Z_V_AUTO_UP"]
            tz.max_accel = p["MPC_ACC_UP_MAX"]
        else:
            tz.max_vel = max(p["MPC_Z_V_AUTO_DN"], self._land_speed_sp)
            tz.max_accel = p["MPC_ACC_DOWN_MAX"]

    def _flight_task(self, est: Estimate, dt: float) -> None:
        """FlightTaskAuto + PositionSmoothing: trajectory setpoints and yaw."""
        task = self._task
        tx, ty, tz = self._traj
        if task in ("idle", "manual", "altitude") or self._landed and task != "takeoff":
            if task == "altitude":
                pass
            p = est.pos_ned
            v = est.vel_ned
            if self._landed:
                v = (0.0, 0.0, 0.0)
            for i, ax in enumerate(self._traj):
                ax.reset(0.0, v[i], p[i])
            self._yaw_sp = self._yaw_sp_prev = est.euler[2]
            self._yawspeed_sp = 0.0
            return
        if task == "takeoff" and self._tk < TK_RAMPUP:
            self._reset_traj_to_ground()
        prm = self.params
        pos_traj = (tx.x, ty.x, tz.x)
        vel_traj = (tx.v, ty.v, tz.v)
        target = self._target
        nxt = self._next_wp if self._next_wp is not None else target
        acc_rad = prm["NAV_ACC_RAD"]
        # --- velocity setpoint (PositionSmoothing::_generateVelocitySetpoint)
        if task == "land":
            alt = -est.pos_ned[2]
            a1, a2 = prm["MPC_LAND_ALT1"], prm["MPC_LAND_ALT2"]
            vmax_dn = prm["MPC_Z_VEL_MAX_DN"]
            ls = prm["MPC_LAND_SPEED"]
            if alt <= a2:
                vz = ls
            elif alt >= a1:
                vz = vmax_dn
            else:
                vz = ls + (vmax_dn - ls) * (alt - a2) / (a1 - a2)
            self._land_speed_sp = vz
            ex = target[0] - pos_traj[0]
            ey = target[1] - pos_traj[1]
            dxy = _sqrt(ex * ex + ey * ey)
            sxy = max_speed_from_distance(prm["MPC_JERK_AUTO"], prm["MPC_ACC_HOR"], dxy, 0.0)
            sxy = min(sxy, self._cruise)
            if dxy > 1e-3:
                vsp = (ex / dxy * sxy, ey / dxy * sxy, vz)
            else:
                vsp = (0.0, 0.0, vz)
        else:
            self._land_speed_sp = 0.0
            turning = self._is_turning(pos_traj, vel_traj, target, acc_rad)
            cross = self._l1_point(pos_traj, target, acc_rad) if (turning and self._next_wp is not None or
                                                                  turning and self._prev_wp != target) else target
            xy_speed = self._max_xy_speed(pos_traj, target, nxt, acc_rad)
            z_speed = self._max_z_speed(pos_traj, target, nxt)
            if turning:
                xy_speed = min(self._max_speed_prev, xy_speed)
            else:
                self._max_speed_prev = xy_speed
            dx = cross[0] - pos_traj[0]
            dy = cross[1] - pos_traj[1]
            dz = cross[2] - pos_traj[2]
            dxy = _sqrt(dx * dx + dy * dy)
            ux, uy = (dx / dxy, dy / dxy) if dxy > 1e-6 else (0.0, 0.0)
            zs = 1.0 if dz > 1e-6 else (-1.0 if dz < -1e-6 else 0.0)
            vsp = (ux * xy_speed, uy * xy_speed, zs * z_speed)
        # --- integrate the trajectory (time stretch when the vehicle lags behind it)
        stretch = 1.0
        emax = prm["MPC_XY_ERR_MAX"]
        ex = pos_traj[0] - est.pos_ned[0]
        ey = pos_traj[1] - est.pos_ned[1]
        if emax > 1e-6 and ex * vel_traj[0] + ey * vel_traj[1] >= 0.0:
            stretch = 1.0 - constrain(_sqrt(ex * ex + ey * ey) / emax, 0.0, 1.0)
        self._traj_limits(vsp[2])
        for ax in self._traj:
            ax.update_traj(dt, stretch)
        for i, ax in enumerate(self._traj):
            ax.update_durations(vsp[i])
        time_synchronize(self._traj)
        # --- yaw: toward the waypoint (MPC_YAW_MODE 0), rate limited (MPC_YAWRAUTO_MAX)
        if task == "position":
            p = est.pos_ned
            d = math.hypot(target[0] - p[0], target[1] - p[1])
            if self._item_yaw is not None:
                self._yaw_sp = self._item_yaw
            elif d > max(acc_rad, 1.0) and prm["MPC_YAW_MODE"] == 0:
                self._yaw_sp = _atan2(target[1] - p[1], target[0] - p[0])
        yrm = math.radians(prm["MPC_YAWRAUTO_MAX"])
        dyaw = wrap_pi(self._yaw_sp - self._yaw_sp_prev)
        lim = yrm * dt
        dyaw = constrain(dyaw, -lim, lim)
        ysp = wrap_pi(self._yaw_sp_prev + dyaw)
        a = dt / (dt + 0.2)
        self._yawspeed_f += (dyaw / dt - self._yawspeed_f) * a
        self._yawspeed_sp = constrain(self._yawspeed_f, -yrm, yrm)
        self._yaw_sp_prev = ysp

    def _is_turning(self, pos_traj, vel_traj, target, acc_rad: float) -> bool:
        vx, vy = vel_traj[0], vel_traj[1]
        vn = _sqrt(vx * vx + vy * vy)
        px = target[0] - pos_traj[0]
        py = target[1] - pos_traj[1]
        pn = _sqrt(px * px + py * py)
        if vn <= 0.2 or pn <= acc_rad:
            return False
        return (vx * px + vy * py) / (vn * pn) < 0.98

    def _l1_point(self, pos_traj, target, acc_rad: float):
        prev = self._prev_wp
        ux, uy, uz = target[0] - prev[0], target[1] - prev[1], target[2] - prev[2]
        n = _sqrt(ux * ux + uy * uy + uz * uz)
        if n < 1e-6:
            return target
        ux, uy, uz = ux / n, uy / n, uz / n
        rx, ry, rz = pos_traj[0] - prev[0], pos_traj[1] - prev[1], pos_traj[2] - prev[2]
        s = rx * ux + ry * uy + rz * uz
        cx, cy, cz = prev[0] + ux * s, prev[1] + uy * s, prev[2] + uz * s
        ex, ey, ez = cx - pos_traj[0], cy - pos_traj[1], cz - pos_traj[2]
        xt = _sqrt(ex * ex + ey * ey + ez * ez)
        l1 = max(acc_rad, 5.0)
        at = _sqrt(l1 * l1 - xt * xt) if l1 > xt else 0.0
        return (cx + at * ux, cy + at * uy, cz + at * uz)

    def _start_xy_speed(self, start, target, nxt, exit_speed: float, acc_rad: float) -> float:
        prm = self.params
        cruise = self._cruise
        dtn = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
        speed_at_target = 0.0
        if dtn > 0.001 and dtn >= acc_rad:
            ax, ay = target[0] - start[0], target[1] - start[1]
            bx, by = target[0] - nxt[0], target[1] - nxt[1]
            na = _sqrt(ax * ax + ay * ay)
            nb = _sqrt(bx * bx + by * by)
            if na > 1e-6 and nb > 1e-6:
                c = constrain((ax * bx + ay * by) / (na * nb), -1.0, 1.0)
                alpha = constrain(math.acos(c), 0.0, math.pi - 1e-6)
                v_turn = max_speed_in_waypoint(alpha, prm["MPC_XY_TRAJ_P"] * prm["MPC_ACC_HOR"], acc_rad)
                speed_at_target = min(v_turn, exit_speed, cruise)
        d = math.hypot(start[0] - target[0], start[1] - target[1])
        v = max_speed_from_distance(prm["MPC_JERK_AUTO"], prm["MPC_ACC_HOR"], d, speed_at_target)
        return min(cruise, v)

    def _max_xy_speed(self, pos_traj, target, nxt, acc_rad: float) -> float:
        # computeXYSpeedFromWaypoints<3>: backwards from the next waypoint
        v = self._start_xy_speed(target, nxt, nxt, 0.0, acc_rad)
        return self._start_xy_speed(pos_traj, target, nxt, v, acc_rad)

    def _max_z_speed(self, pos_traj, target, nxt) -> float:
        tz = self._traj[2]
        prm = self.params
        vmax = prm["MPC_TKO_SPEED"] if self._low_takeoff() else (
            prm["MPC_Z_V_AUTO_UP"] if target[2] < pos_traj[2] else prm["MPC_Z_V_AUTO_DN"])
        amax = prm["MPC_ACC_UP_MAX"] if target[2] < pos_traj[2] else prm["MPC_ACC_DOWN_MAX"]
        if self._low_takeoff():
            amax = min(amax, prm["MPC_TKO_SPEED"] / max(prm["MPC_TKO_RAMP_T"], 1e-3))
        arrival = 0.0
        if abs(target[2] - nxt[2]) > 0.001:
            sxy = math.hypot(pos_traj[0], pos_traj[1])
            txy = math.hypot(target[0], target[1])
            nxy = math.hypot(nxt[0], nxt[1])
            ax, az = txy - sxy, target[2] - pos_traj[2]
            bx, bz = txy - nxy, target[2] - nxt[2]
            na = _sqrt(ax * ax + az * az)
            nb = _sqrt(bx * bx + bz * bz)
            if na > 1e-6 and nb > 1e-6:
                alpha = constrain(math.acos(constrain((ax * bx + az * bz) / (na * nb), -1.0, 1.0)), 0.0, math.pi - 1e-6)
                arrival = min(max_speed_in_waypoint(alpha, amax, prm["NAV_MC_ALT_RAD"]), vmax)
        d = abs(target[2] - pos_traj[2])
        return min(vmax, max_speed_from_distance(prm["MPC_JERK_AUTO"], amax, d, arrival))

    # ------------------------------------------------------------------ position control (50 Hz)
    def _pos_control(self, est: Estimate, dt: float) -> None:
        prm = self.params
        hover = self._hover
        task = self._task
        if self._landed and task != "takeoff" or self._tk in (TK_SPOOLUP, TK_READY) or task == "idle":
            # idle on the ground: zero thrust, keep the attitude
            self._thrust = 0.0
            self._q_sp = est.quat
            self._vel_int = [0.0, 0.0, 0.0]
            return
        p = est.pos_ned
        v = est.vel_ned
        tx, ty, tz = self._traj
        if task == "manual":
            # stabilized with centred sticks: level, hover thrust
            thr = (0.0, 0.0, -hover)
        else:
            kp_xy = prm["MPC_XY_P"]
            kp_z = prm["MPC_Z_P"]
            if task == "altitude":
                psp = (None, None, self._target[2])
                vff = (0.0, 0.0, 0.0)
                aff = (0.0, 0.0, 0.0)
            else:
                psp = (tx.x, ty.x, tz.x)
                vff = (tx.v, ty.v, tz.v)
                aff = (tx.a, ty.a, tz.a)
            if psp[0] is None:
                cvx = cvy = 0.0
                vsx, vsy = 0.0, 0.0
            else:
                cvx = (psp[0] - p[0]) * kp_xy
                cvy = (psp[1] - p[1]) * kp_xy
                vsx, vsy = cvx + vff[0], cvy + vff[1]
                # constrainXY: priority to the position correction within MPC_XY_VEL_MAX
                vmax = prm["MPC_XY_VEL_MAX"]
                sp = _sqrt(vsx * vsx + vsy * vsy)
                if sp > vmax:
                    cn = _sqrt(cvx * cvx + cvy * cvy)
                    if cn >= vmax:
                        vsx, vsy = cvx / cn * vmax, cvy / cn * vmax
                    else:
                        fx, fy = vff[0], vff[1]
                        # scale the feed-forward so the sum has length vmax
                        a2 = fx * fx + fy * fy
                        b2 = 2.0 * (cvx * fx + cvy * fy)
                        c2 = cn * cn - vmax * vmax
                        k = (-b2 + _sqrt(max(0.0, b2 * b2 - 4 * a2 * c2))) / (2 * a2) if a2 > 1e-9 else 0.0
                        vsx, vsy = cvx + k * fx, cvy + k * fy
            vsz = (psp[2] - p[2]) * kp_z + vff[2]
            # the flight task's constraint (1.2 x MPC_Z_V_AUTO_UP) within MPC_Z_VEL_MAX_UP
            up_lim = min(prm["MPC_Z_VEL_MAX_UP"], 1.2 * prm["MPC_Z_V_AUTO_UP"])
            if self._tk == TK_RAMPUP:
                # takeoff ramp (Takeoff::updateRamp): the allowed climb rate rises from "descend to zero
                # thrust" to that constraint
                vz_init = -GRAVITY / max(prm["MPC_Z_VEL_P_ACC"], 0.1)
                up_lim = vz_init + (up_lim - vz_init) * self._tk_progress
            vsz = constrain(vsz, -up_lim, max(prm["MPC_Z_VEL_MAX_DN"], self._land_speed_sp))
            if self._ground_contact and task == "land":
                vsx = vsy = 0.0
                aff = (0.0, 0.0, aff[2])
            # velocity PID (acceleration units)
            kv, ki, kd = self._vel_gains
            vi = self._vel_int
            vi[2] = constrain(vi[2], -GRAVITY, GRAVITY)
            ve = (vsx - v[0], vsy - v[1], vsz - v[2])
            vdot = self._vel_dot
            acc = [ve[0] * kv[0] + vi[0] - vdot[0] * kd[0] + aff[0],
                   ve[1] * kv[1] + vi[1] - vdot[1] * kd[1] + aff[1],
                   ve[2] * kv[2] + vi[2] - vdot[2] * kd[2] + aff[2]]
            if psp[0] is None:
                acc[0] = acc[1] = 0.0
            # acceleration -> thrust (ACC_DECOUPLE: tilt from horizontal acceleration only)
            bx, by, bz = -acc[0], -acc[1], GRAVITY
            bn = _sqrt(bx * bx + by * by + bz * bz)
            bx, by, bz = bx / bn, by / bn, bz / bn
            # limit tilt
            tilt_max = self._tilt_max if self._tk == TK_FLIGHT else self._tilt_lnd
            if bz < _cos(tilt_max):
                hn = _sqrt(bx * bx + by * by)
                s = _sin(tilt_max) / hn if hn > 1e-9 else 0.0
                bx, by, bz = bx * s, by * s, _cos(tilt_max)
            thr_z = acc[2] * (hover / GRAVITY) - hover
            thr_min = prm["MPC_THR_MIN"]
            thr_max = prm["MPC_THR_MAX"]
            coll = min(thr_z / bz, -thr_min)
            thr = [bx * coll, by * coll, bz * coll]
            # anti-windup (vertical)
            vez = ve[2]
            if (thr[2] >= -thr_min and vez >= 0.0) or (thr[2] <= -thr_max and vez <= 0.0):
                vez = 0.0
            # vertical priority with horizontal margin
            txy = _sqrt(thr[0] * thr[0] + thr[1] * thr[1])
            alloc_h = min(txy, prm["MPC_THR_XY_MARG"])
            tzmax2 = thr_max * thr_max - alloc_h * alloc_h
            thr[2] = max(thr[2], -_sqrt(max(tzmax2, 0.0)))
            txymax2 = thr_max * thr_max - thr[2] * thr[2]
            txymax = _sqrt(txymax2) if txymax2 > 0.0 else 0.0
            if txy > txymax:
                thr[0] = thr[0] / txy * txymax
                thr[1] = thr[1] / txy * txymax
            # horizontal tracking anti-windup
            px_ = thr[0] * (GRAVITY / hover)
            py_ = thr[1] * (GRAVITY / hover)
            arw = 2.0 / kv[0]
            if acc[0] * acc[0] + acc[1] * acc[1] > px_ * px_ + py_ * py_:
                lx, ly = px_, py_
            else:
                lx, ly = acc[0], acc[1]
            vex = ve[0] - arw * (acc[0] - lx)
            vey = ve[1] - arw * (acc[1] - ly)
            vi[0] += vex * ki[0] * dt
            vi[1] += vey * ki[1] * dt
            vi[2] += vez * ki[2] * dt
            thr = tuple(thr)
            self._hover_estimator(est, dt)
        # thrust vector -> attitude setpoint (bodyzToAttitude) with the yaw setpoint
        tn = _sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
        self._thrust = tn
        zx, zy, zz = (-thr[0] / tn, -thr[1] / tn, -thr[2] / tn) if tn > 1e-6 else (0.0, 0.0, 1.0)
        yaw = self._yaw_sp_prev
        ycx, ycy = -_sin(yaw), _cos(yaw)
        # body x = y_C x body_z
        bxx = ycy * zz
        bxy = -ycx * zz
        bxz = ycx * zy - ycy * zx
        if zz < 0.0:
            bxx, bxy, bxz = -bxx, -bxy, -bxz
        n = _sqrt(bxx * bxx + bxy * bxy + bxz * bxz)
        bxx, bxy, bxz = bxx / n, bxy / n, bxz / n
        # body y = body_z x body_x
        byx = zy * bxz - zz * bxy
        byy = zz * bxx - zx * bxz
        byz = zx * bxy - zy * bxx
        self._q_sp = _quat_from_cols(bxx, bxy, bxz, byx, byy, byz, zx, zy, zz)

    def _hover_estimator(self, est: Estimate, dt: float) -> None:
        """Hover thrust estimate from thrust and vertical acceleration (cf. mc_hover_thrust_estimator)."""
        if not self.params["MPC_USE_HTE"] or self._landed or self._tk != TK_FLIGHT:
            return
        az = self._vel_dot[2]
        t = self._thrust * _cos(self._est.euler[0]) * _cos(self._est.euler[1])
        if t < 0.05 or abs(az) > 3.0:
            return
        meas = t * GRAVITY / max(GRAVITY - az, 1.0)
        self._hover += (meas - self._hover) * (dt / (dt + 2.0))
        self._hover = constrain(self._hover, 0.1, 0.8)

    def _land_detector(self, est: Estimate, dt: float) -> None:
        prm = self.params
        if self._landed:
            self._ground_contact = self._maybe_landed = True
            return
        if self._tk != TK_FLIGHT:
            self._ground_contact = self._maybe_landed = False
            self._gc_t = self._ml_t = self._ld_t = 0.0
            return
        v = est.vel_ned
        hover = self._hover
        thr_min = prm["MPC_THR_MIN"]
        low_thrust = self._thrust <= thr_min + (hover - thr_min) * 0.3
        descending_cmd = self._traj[2].v > 0.1 or self._task == "land"
        vz_small = abs(v[2]) < prm["LNDMC_Z_VEL_MAX"]
        xy_small = math.hypot(v[0], v[1]) < prm["LNDMC_XY_VEL_MAX"]
        g0, g1, g2 = est.gyro
        rot = math.degrees(math.sqrt(g0 * g0 + g1 * g1 + g2 * g2))
        gc = descending_cmd and vz_small and xy_small and (low_thrust or self._vel_int[2] < -1.0)
        self._gc_t = self._gc_t + dt if gc else 0.0
        self._ground_contact = self._gc_t >= GROUND_CONTACT_S
        ml = self._ground_contact and low_thrust and rot < prm["LNDMC_ROT_MAX"]
        self._ml_t = self._ml_t + dt if ml else 0.0
        self._maybe_landed = self._ml_t >= MAYBE_LANDED_S
        ld = self._maybe_landed
        self._ld_t = self._ld_t + dt if ld else 0.0
        if self._ld_t >= LANDED_S:
            self._landed = True
            self._airborne = False
            self._landed_since = self._t
            self._tk = TK_READY
            self._text(6, "Landing detected")

    # ------------------------------------------------------------------ attitude (200 Hz)
    def _attitude(self, est: Estimate) -> None:
        c = self._c_att
        if c is not None:                    # the same in C (sitl/_px4rate.c)
            self._rate_sp = c(est.quat, self._q_sp, self._yaw_w, self._att_p, self._yawspeed_sp, self._rate_max)
            return
        # (q_dcm_z, q_mul and constrain written out where they run at 200 Hz)
        q = est.quat
        qw, qx, qy, qz = q
        qd = self._q_sp
        dw, dx, dy, dz = qd
        # body z axes in NED (q_dcm_z) of the attitude and of the setpoint
        qr = q_from_two_vectors(2.0 * (qw * qy + qx * qz), 2.0 * (qy * qz - qw * qx), qw * qw - qx * qx - qy * qy + qz * qz,
                                2.0 * (dw * dy + dx * dz), 2.0 * (dy * dz - dw * dx), dw * dw - dx * dx - dy * dy + dz * dz)
        if abs(qr[1]) > 1.0 - 1e-5 or abs(qr[2]) > 1.0 - 1e-5:
            qd_red = qd
        else:
            qd_red = q_mul(qr, q)
        # mix full and reduced attitude with the yaw weight: w and z of conj(qd_red) * qd (q_mul)
        rw, rx, ry, rz = qd_red
        aw, ax, ay, az = rw, -rx, -ry, -rz
        w0 = aw * dw - ax * dx - ay * dy - az * dz
        w3 = aw * dz + ax * dy - ay * dx + az * dw
        if w0 < 0.0:
            w0, w3 = -w0, -w3
        w0 = -1.0 if w0 < -1.0 else (1.0 if w0 > 1.0 else w0)
        w3 = -1.0 if w3 < -1.0 else (1.0 if w3 > 1.0 else w3)
        yw = self._yaw_w
        # qd = qd_red * (cos, 0, 0, sin) (q_mul)
        bw = _cos(yw * _acos(w0))
        bz = _sin(yw * _asin(w3))
        sw = rw * bw - rx * 0.0 - ry * 0.0 - rz * bz
        sx = rw * 0.0 + rx * bw + ry * bz - rz * 0.0
        sy = rw * 0.0 - rx * bz + ry * bw + rz * 0.0
        sz = rw * bz + rx * 0.0 - ry * 0.0 + rz * bw
        # attitude error conj(q) * qd (q_mul)
        aw, ax, ay, az = qw, -qx, -qy, -qz
        e0 = aw * sw - ax * sx - ay * sy - az * sz
        e1 = aw * sx + ax * sw + ay * sz - az * sy
        e2 = aw * sy - ax * sz + ay * sw + az * sx
        e3 = aw * sz + ax * sy - ay * sx + az * sw
        if e0 < 0.0:
            e1, e2, e3 = -e1, -e2, -e3
        kp0, kp1, kp2 = self._att_p
        r0 = 2.0 * e1 * kp0
        r1 = 2.0 * e2 * kp1
        r2 = 2.0 * e3 * kp2
        ys = self._yawspeed_sp
        if ys:
            # world z in the body frame (q_dcm_z of the conjugate)
            r0 += 2.0 * (qw * -qy + -qx * -qz) * ys
            r1 += 2.0 * (-qy * -qz - qw * -qx) * ys
            r2 += (qw * qw - -qx * -qx - -qy * -qy + -qz * -qz) * ys
        rm0, rm1, rm2 = self._rate_max
        self._rate_sp = (-rm0 if r0 < -rm0 else (rm0 if r0 > rm0 else r0),
                         -rm1 if r1 < -rm1 else (rm1 if r1 > rm1 else r1),
                         -rm2 if r2 < -rm2 else (rm2 if r2 > rm2 else r2))

    # ------------------------------------------------------------------ rate control + allocation (400 Hz)
    def _rate_and_allocate(self, dt: float) -> tuple[float, float, float, float]:
        if self._thrust <= 0.0 and (self._landed or self._tk in (TK_SPOOLUP, TK_READY)):
            self._rate_int = (0.0, 0.0, 0.0)
            return _ZERO4
        c = self._c_rate
        if c is not None:                    # the same in C (sitl/_px4rate.c)
            alloc = self._alloc
            self._rate_int, out = c(self._rate_sp, self._gyro_f, self._ang_acc, self._rk, self._rp, self._rd,
                                    self._rff, self._rate_int, self._ri, self._rlim,
                                    not (self._landed or not self._airborne), dt, self._thrust,
                                    alloc.mr, alloc.mp, alloc.my, alloc.mt, alloc.sat_pos, alloc.sat_neg, self._out)
            return out
        # (the 400 Hz path: the three axes written out)
        s0, s1, s2 = self._rate_sp
        f0, f1, f2 = self._gyro_f
        a0, a1, a2 = self._ang_acc
        rk0, rk1, rk2 = self._rk
        rp0, rp1, rp2 = self._rp
        rd0, rd1, rd2 = self._rd
        rf0, rf1, rf2 = self._rff
        i0, i1, i2 = self._rate_int
        alloc = self._alloc
        e0 = s0 - f0
        e1 = s1 - f1
        e2 = s2 - f2
        t0 = rk0 * (rp0 * e0 + i0 - rd0 * a0) + rf0 * s0
        t1 = rk1 * (rp1 * e1 + i1 - rd1 * a1) + rf1 * s1
        t2 = rk2 * (rp2 * e2 + i2 - rd2 * a2) + rf2 * s2
        if not (self._landed or not self._airborne):
            # integrators: frozen toward a saturated side, faded for large errors (400 deg/s), limited
            ri0, ri1, ri2 = self._ri
            sat_p, sat_n = alloc.sat_pos, alloc.sat_neg
            lim0, lim1, lim2 = self._rlim
            if ri0 != 0.0:
                e = e0
                if sat_p[0] and e > 0.0:
                    e = 0.0
                if sat_n[0] and e < 0.0:
                    e = 0.0
                f = e / 6.981317
                f = 1.0 - f * f
                if f < 0.0:
                    f = 0.0
                v = i0 + f * ri0 * e * dt
                i0 = lim0 if v > lim0 else (-lim0 if v < -lim0 else v)
            if ri1 != 0.0:
                e = e1
                if sat_p[1] and e > 0.0:
                    e = 0.0
                if sat_n[1] and e < 0.0:
                    e = 0.0
                f = e / 6.981317
                f = 1.0 - f * f
                if f < 0.0:
                    f = 0.0
                v = i1 + f * ri1 * e * dt
                i1 = lim1 if v > lim1 else (-lim1 if v < -lim1 else v)
            if ri2 != 0.0:
                e = e2
                if sat_p[2] and e > 0.0:
                    e = 0.0
                if sat_n[2] and e < 0.0:
                    e = 0.0
                f = e / 6.981317
                f = 1.0 - f * f
                if f < 0.0:
                    f = 0.0
                v = i2 + f * ri2 * e * dt
                i2 = lim2 if v > lim2 else (-lim2 if v < -lim2 else v)
            self._rate_int = (i0, i1, i2)
        out = self._out
        alloc.allocate(-1.0 if t0 < -1.0 else (1.0 if t0 > 1.0 else t0),
                       -1.0 if t1 < -1.0 else (1.0 if t1 > 1.0 else t1),
                       -1.0 if t2 < -1.0 else (1.0 if t2 > 1.0 else t2), self._thrust, out)
        return (out[0], out[1], out[2], out[3])


def _quat_from_cols(xx, xy, xz, yx, yy, yz, zx, zy, zz):
    """Quaternion of the rotation matrix with columns (body x, body y, body z) in NED."""
    # matrix elements R[row][col]: R00=xx R10=xy R20=xz, R01=yx ..., R02=zx ...
    tr = xx + yy + zz
    if tr > 0.0:
        s = _sqrt(tr + 1.0) * 2.0
        w = 0.25 * s
        x = (yz - zy) / s
        y = (zx - xz) / s
        z = (xy - yx) / s
    elif xx > yy and xx > zz:
        s = _sqrt(1.0 + xx - yy - zz) * 2.0
        w = (yz - zy) / s
        x = 0.25 * s
        y = (yx + xy) / s
        z = (zx + xz) / s
    elif yy > zz:
        s = _sqrt(1.0 + yy - xx - zz) * 2.0
        w = (zx - xz) / s
        x = (yx + xy) / s
        y = 0.25 * s
        z = (zy + yz) / s
    else:
        s = _sqrt(1.0 + zz - xx - yy) * 2.0
        w = (xy - yx) / s
        x = (zx + xz) / s
        y = (zy + yz) / s
        z = 0.25 * s
    return (w, x, y, z)
