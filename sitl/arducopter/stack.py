"""The built-in ArduCopter-like flight stack (family "arducopter"): the modules of this package, wired.

Follows ArduCopter's scheduler at ArduPilot 90700977 (ArduCopter/Copter.cpp: the 400 Hz fast_loop's
attitude and rate controllers and motor output, the 100 Hz update_flight_mode with the land detector
and the hover throttle learning) and its mode changes (ArduCopter/mode.cpp set_mode); arming is
arming.py's. Every default and its source: sitl/README.md.

No RC is modelled: pilot sticks are neutral (centred in the air, throttle down on the ground).
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping, Sequence

from sitl.arducopter.arming import Arming
from sitl.arducopter.copter import Copter
from sitl.arducopter.mode_auto import ModeAuto
from sitl.arducopter.mode_land import ModeLand
from sitl.arducopter.mode_rtl import ModeRTL
from sitl.arducopter.modes import MODES, ModeBrake, run_alt_hold, run_stabilize
from sitl.arducopter.motors import GROUND_IDLE, SPOOLING_DOWN, SPOOLING_UP, THROTTLE_UNLIMITED
from sitl.arducopter.params import DEFAULTS, RENAMED   # names, defaults and ranges: data, read by the harness too
from sitl.arducopter.takeoff import Takeoff
from sitl.core import Estimate, LandedState, MissionState, NavItem, Renamed, StackEvents

NAV_HZ = 100.0
_ZERO4 = (0.0, 0.0, 0.0, 0.0)


class ArduCopterStack:
    """ArduCopter-like modes, arming, mission execution, navigation and control (the FlightStack of sitl/core.py)."""

    family = "arducopter"
    defaults: Mapping[str, float] = MappingProxyType(DEFAULTS)   # what param.pck?withdefaults=1 reports
    renamed: Mapping[str, Renamed] = RENAMED                      # accepted on PARAM_SET / READ and in SPECs

    def __init__(self, params: dict[str, float] | None = None, *, rate_hz: float = 400.0,
                 compiled: bool | None = None):
        # compiled: the C attitude controller, motor output and PID where built (None: unless CPSDIFF_PURE_PYTHON=1)
        self.params: dict[str, float] = dict(DEFAULTS)
        if params:
            self.params.update(params)
        self.copter = c = Copter(self.params, compiled)
        self.nav_ticks = 0              # runs of the navigation loop (see update)
        self.rate_hz = rate_hz
        self._nav_div = max(1, int(round(rate_hz / NAV_HZ)))
        self._step = 0
        self.mode_land = ModeLand(c)
        self.climb = Takeoff(c)         # the takeoff climb of AUTO and GUIDED
        self.mode_rtl = ModeRTL(c, self.mode_land)
        self.mode_auto = ModeAuto(c, self.climb, self.mode_land, self.mode_rtl)
        self.mode_brake = ModeBrake(c)
        self.arming = Arming(c, self.mode_auto, self.mode_rtl)

    @property
    def events(self) -> StackEvents:
        return self.copter.events

    def set_param(self, name: str, value: float) -> bool:
        if name not in self.params:
            return False
        self.params[name] = float(value)
        if name == "MOT_THST_HOVER":
            self.copter.motors.set_hover(value)
        self.copter.configure()
        self.mode_land.configure(self.params)
        return True

    # ------------------------------------------------------------------ reported state
    @property
    def armed(self) -> bool:
        return self.copter.armed

    @property
    def mode(self) -> str:
        return self.copter.mode

    @property
    def landed_state(self) -> LandedState:
        c = self.copter
        if not c.armed or c.landed:
            return LandedState.ON_GROUND
        if self._is_landing():
            return LandedState.LANDING
        if self._is_taking_off():
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    @property
    def mission_seq(self) -> int:
        return self.mode_auto.seq

    @property
    def mission_state(self) -> MissionState:
        return self.mode_auto.state

    @property
    def active(self) -> bool:
        c = self.copter
        if not c.armed:
            return False
        if not c.landed:
            return True
        # armed on the ground: active only when something is about to lift off or spool
        if c.motors.spool in (SPOOLING_UP, SPOOLING_DOWN):
            return True
        if c.mode == "AUTO" and self.mode_auto.state == MissionState.ACTIVE:
            return True
        return c.guided_takeoff

    def _is_landing(self) -> bool:
        mode = self.copter.mode
        if mode == "LAND":
            return True
        if mode == "RTL" or (mode == "AUTO" and self.mode_auto.cmd.startswith("rtl")):
            return self.mode_rtl.state == "land"
        return mode == "AUTO" and self.mode_auto.cmd == "land_descend"

    def _is_taking_off(self) -> bool:
        return (self.copter.mode == "AUTO" and self.mode_auto.cmd == "takeoff") or self.copter.guided_takeoff

    # ------------------------------------------------------------------ commands
    def set_mode(self, mode: str) -> tuple[bool, str]:
        if mode not in MODES:
            return False, f"mode {mode} not supported"
        c = self.copter
        if mode == "AUTO":
            if not self.mode_auto.items:
                return False, "Auto: no mission"
            if c.armed and c.landed and not self.mode_auto.starts_with_takeoff():
                return False, "Auto: Missing Takeoff Cmd"
        self._enter_mode(mode)
        return True, ""

    def _enter_mode(self, mode: str) -> None:
        c = self.copter
        prev = c.mode
        c.mode = mode
        if prev == "AUTO" and mode != "AUTO" and self.mode_auto.state == MissionState.ACTIVE:
            self.mode_auto.state = MissionState.PAUSED
        est = c.est
        c.guided_takeoff = False
        c.hold_here()
        if mode == "AUTO" and c.armed:
            self.mode_auto.start_or_resume()
        elif mode == "RTL":
            self.mode_rtl.start()
        elif mode == "LAND":
            self.mode_land.start(None)
        elif mode == "BRAKE":
            self.mode_brake.start()
        if est is not None and mode != prev:
            c.pos.yaw = est.euler[2]
        c.text(6, f"Mode {mode}")

    def arm(self, force: bool = False) -> tuple[bool, str]:
        return self.arming.arm(force)

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        return self.arming.disarm(force)

    def set_mission(self, items: Sequence[NavItem]) -> None:
        self.mode_auto.set_mission(items)

    def set_current(self, seq: int) -> bool:
        return self.mode_auto.set_current(seq)

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        if not self.mode_auto.items:
            return False, "no mission"
        if not self.copter.armed:
            return False, "Arm first"
        if self.copter.mode != "AUTO":
            ok, why = self.set_mode("AUTO")
            if not ok:
                return False, why
        elif self.mode_auto.state != MissionState.ACTIVE:
            self.mode_auto.start_or_resume()
        return True, ""

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        c = self.copter
        if c.mode != "GUIDED":
            return False, "Takeoff only in GUIDED"
        if not c.armed:
            return False, "Arm first"
        if not c.landed:
            return False, "Already flying"
        self.climb.start(alt_m)
        c.guided_takeoff = True
        return True, ""

    def land(self) -> tuple[bool, str]:
        return self.set_mode("LAND")

    def rtl(self) -> tuple[bool, str]:
        return self.set_mode("RTL")

    # ------------------------------------------------------------------ the loops
    def update(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        """One physics step (400 Hz): the navigation loop every fourth, then attitude, rate and motors."""
        c = self.copter
        c.est = est
        c.t = est.time_s
        if not c.armed:
            return _ZERO4
        c.pos.update_accel(est.quat, est.accel_body)
        self._step += 1
        if self._step >= self._nav_div:
            self._step = 0
            # mode, landed state, mission progress and events change only here (or in the commands):
            # the shell re-reads them when nav_ticks moves
            self.nav_ticks += 1
            self._nav(est, dt * self._nav_div)
        motors = c.motors
        if motors.spool != THROTTLE_UNLIMITED:
            c.att.relax(est.euler)
            return motors.output_spooling()
        pos = c.pos
        target = c.att.update(pos.roll, pos.pitch, pos.yaw, pos.yaw_rate, est.quat, dt)
        lim = motors.limits
        r, p, y = c.rate.update(target, est.gyro, lim[0], lim[1], dt)
        return motors.output(pos.thr_out, r, p, y, c.att.thr_mix)

    def _nav(self, est: Estimate, dt: float) -> None:
        """The 100 Hz loop: spool, the mode's run, position control, land detector, hover learning."""
        c = self.copter
        pos, motors = c.pos, c.motors
        pos.yaw_rate = 0.0
        if motors.output_logic(dt, c.landed, self._is_taking_off()):
            c.reset_controllers()
            pos.accel_z.reset(0.0)
        if motors.spool != THROTTLE_UNLIMITED and c.landed:
            self._on_ground(est, dt)
            return
        self._run_mode(est, dt)
        thr = pos.update(est, dt, motors.limits, motors.thr_hover)
        pos.thr_out = c.att.throttle_boosted(thr, est.euler)
        # throttle mix: minimum while calmly descending / landing, maximum otherwise
        c.att.update_throttle_mix((pos.vd[2] > 0.0 and abs(pos.acc_up) < 3.0) or c.landed, dt)
        if c.land.update(dt, motors.limits[2] or pos.thr_out <= 0.0, c.att.thr_mix < 1.25 * c.att.mix_min,
                         pos.acc_up, est.vel_ned[2], self._is_taking_off()):
            c.text(6, "Landed")
        if c.landed and c.mode in ("LAND", "RTL"):
            self.arming.auto_disarm_on_land()
        eul = est.euler
        if (not motors.hover_learn < 1 and not c.landed and pos.z_active and abs(est.vel_ned[2]) < 0.6
                and abs(eul[0]) < 0.0873 and abs(eul[1]) < 0.0873):
            motors.update_throttle_hover(pos.thr_out, dt, self.params)
        pos.xy_active = True
        pos.z_active = True

    def _run_mode(self, est: Estimate, dt: float) -> None:
        c = self.copter
        m = c.mode
        if m == "AUTO":
            self.mode_auto.run(est, dt)
        elif m == "GUIDED":
            if c.guided_takeoff:
                self.climb.run(est, dt)
            else:
                c.pos.run_hold(dt)
        elif m == "LOITER":
            c.pos.run_hold(dt)
        elif m == "LAND":
            self.mode_land.run(est, dt)
        elif m == "RTL":
            self.mode_rtl.run(est, dt)
        elif m == "BRAKE":
            self.mode_brake.run(est, dt)
        elif m == "ALT_HOLD":
            run_alt_hold(c, dt)
        else:  # STABILIZE
            run_stabilize(c)

    def _on_ground(self, est: Estimate, dt: float) -> None:
        """On the ground at idle or spooling: targets at the vehicle, a takeoff or a landing's end, auto-disarm."""
        c = self.copter
        c.pos.ground_targets(est)
        idle = c.motors.spool == GROUND_IDLE
        if c.mode == "AUTO" and self.mode_auto.state == MissionState.ACTIVE and self.mode_auto.cmd == "takeoff":
            self.climb.run(est, dt)
        elif c.mode == "AUTO" and self.mode_auto.cmd == "land_descend" and idle:
            self.mode_auto.run(est, dt)
        elif c.mode in ("LAND", "RTL") and idle:
            self.arming.auto_disarm_on_land()
        c.land.grounded()
        self.arming.auto_disarm_idle(dt, self.active)
