"""The built-in PX4-like flight stack (family "px4"): the modules of this package, wired.

Follows how PX4 02e73e3b runs a multicopter (ROMFS/px4fmu_common/init.d/rc.mc_apps and the work
queues): the 400 Hz rate controller and control allocation (mc_rate_control, control_allocator) with
the gyro filters, the 200 Hz attitude controller (mc_att_control), and the 50 Hz position loop with
the commander's auto-disarm, the navigator, the takeoff state, the flight task, the position
controller and the land detector. Every default and its source: sitl/README.md.

No RC is modelled: sticks are neutral (centred in the air, throttle down on the ground).
"""
from __future__ import annotations

from typing import Sequence

from aircraft import native
from sitl.core import Estimate, LandedState, MissionState, NavItem, StackEvents
from sitl.px4.commander import Commander
from sitl.px4.modules import Px4Modules
from sitl.px4.navigator import Navigator
from sitl.px4.params import DEFAULTS   # names, defaults and ranges: data, read by the harness too
from sitl.px4.takeoff import FLIGHT, RAMPUP, READY, SPOOLUP

POS_HZ = 50.0
ATT_HZ = 200.0
_ZERO4 = (0.0, 0.0, 0.0, 0.0)
# spooling up after arming (COM_SPOOLUP_TIME, zero thrust): PX4 SITL reports PWM 1001 on every motor
# there (measured on the shared build), so its motors count as running from the arming on
_IDLE4 = (0.001, 0.001, 0.001, 0.001)
_px4rate = native.load("sitl.px4._px4rate")       # the rate controller with the allocation in C (setup.py; optional)


class Px4Stack:
    """PX4-like modes, arming, mission execution, trajectory and control (the FlightStack of sitl/core.py)."""

    family = "px4"

    def __init__(self, params: dict[str, float] | None = None, *, rate_hz: float = 400.0,
                 compiled: bool | None = None):
        # compiled: the C rate controller, allocation and attitude controller where built (None: unless CPSDIFF_PURE_PYTHON=1)
        self.params: dict[str, float] = dict(DEFAULTS)
        if params:
            self.params.update(params)
        self.nav_ticks = 0              # runs of the position loop (see update)
        self.rate_hz = rate_hz
        self._pos_div = max(1, int(round(rate_hz / POS_HZ)))
        self._att_div = max(1, int(round(rate_hz / ATT_HZ)))
        self._step_pos = 0
        self._step_att = 0
        self.m = Px4Modules(self.params, rate_hz, self._pos_div, compiled)
        self.navigator = Navigator(self.m)
        self.commander = Commander(self.m, self.navigator)
        self._c_rate = _px4rate.rate_and_allocate if native.use(_px4rate, compiled) else None

    @property
    def events(self) -> StackEvents:
        return self.m.events

    def set_param(self, name: str, value: float) -> bool:
        if name not in self.params:
            return False
        self.params[name] = float(value)
        if name == "MPC_THR_HOVER":
            self.m.hover.set(value)
        if name == "MPC_XY_CRUISE":
            self.m.triplet.cruise = float(value)
        self.m.configure()
        return True

    # ------------------------------------------------------------------ reported state
    @property
    def armed(self) -> bool:
        return self.m.armed

    @property
    def mode(self) -> str:
        return self.m.mode

    @property
    def landed_state(self) -> LandedState:
        m = self.m
        if not m.armed or m.land.landed:
            return LandedState.ON_GROUND
        if m.triplet.task == "land":
            return LandedState.LANDING
        if m.triplet.task == "takeoff" or m.takeoff.state == RAMPUP:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    @property
    def mission_seq(self) -> int:
        return self.navigator.seq

    @property
    def mission_state(self) -> MissionState:
        return self.navigator.state

    @property
    def active(self) -> bool:
        m = self.m
        if not m.armed:
            return False
        if not m.land.landed:
            return True
        if m.triplet.task == "takeoff":
            return True
        if m.mode == "AUTO.MISSION" and self.navigator.state == MissionState.ACTIVE:
            return True
        # landed and armed in a mode that lands: the auto-disarm timer runs
        return m.triplet.task == "land" or m.mode in ("AUTO.LAND", "AUTO.RTL")

    # ------------------------------------------------------------------ commands (the commander's)
    def set_mode(self, mode: str) -> tuple[bool, str]:
        return self.commander.set_mode(mode)

    def arm(self, force: bool = False) -> tuple[bool, str]:
        return self.commander.arm(force)

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        return self.commander.disarm(force)

    def set_mission(self, items: Sequence[NavItem]) -> None:
        self.navigator.set_mission(items)

    def set_current(self, seq: int) -> bool:
        return self.navigator.set_current(seq)

    def start_mission(self, first: int = 0) -> tuple[bool, str]:
        return self.commander.start_mission(first)

    def takeoff(self, alt_m: float) -> tuple[bool, str]:
        return self.commander.takeoff(alt_m)

    def land(self) -> tuple[bool, str]:
        return self.set_mode("AUTO.LAND")

    def rtl(self) -> tuple[bool, str]:
        return self.set_mode("AUTO.RTL")

    # ------------------------------------------------------------------ the loops
    def update(self, est: Estimate, dt: float) -> tuple[float, float, float, float]:
        """One physics step (400 Hz): the gyro filters, the position loop (50 Hz), attitude (200 Hz), rate and motors."""
        m = self.m
        m.est = est
        m.t = est.time_s
        if not m.armed:
            return _ZERO4
        m.rate_control.filter_gyro(est.gyro, dt)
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
            m.att_control.update(est.quat, m.pos_control.q_sp, m.flight_task.yawspeed_sp)
        return self._rate_and_allocate(dt)

    def _position_loop(self, est: Estimate, dt: float) -> None:
        m = self.m
        m.pos_control.update_vel_dot(est)
        if self.commander.auto_disarm():
            return
        if m.mode == "AUTO.MISSION":
            self.navigator.run_mission(est)
        elif m.mode == "AUTO.RTL":
            self.navigator.rtl.run(est)
        elif m.mode == "AUTO.TAKEOFF" and m.triplet.task == "takeoff":
            self.navigator.run_takeoff_mode(est)
        if not m.armed:
            return
        m.takeoff.update(m.t, dt, m.triplet.task == "takeoff", -m.pos()[2], m.land, self.params, m.text)
        m.flight_task.update(est, dt, m.triplet, m.land.landed, m.takeoff.state, self.params)
        m.pos_control.update(est, dt, m.triplet, m.flight_task, m.takeoff, m.land, m.hover, self.params)
        self._land_detector(est, dt)

    def _land_detector(self, est: Estimate, dt: float) -> None:
        m = self.m
        land = m.land
        if not land.landed and m.takeoff.state != FLIGHT:
            land.not_flying()
            return
        descending = m.flight_task.traj[2].v > 0.1 or m.triplet.task == "land"
        if land.update(est, dt, m.t, m.pos_control.thrust, m.hover.hover, descending, m.pos_control.vel_int[2] < -1.0,
                       self.params):
            m.takeoff.landed()
            m.text(6, "Landing detected")

    def _rate_and_allocate(self, dt: float) -> tuple[float, float, float, float]:
        """The rate controller and the allocation (400 Hz): zero on the ground before the thrust rises."""
        m = self.m
        rate, alloc = m.rate_control, m.allocator
        thrust = m.pos_control.thrust
        if thrust <= 0.0 and (m.land.landed or m.takeoff.state in (SPOOLUP, READY)):
            rate.reset()
            return _IDLE4 if m.takeoff.state == SPOOLUP else _ZERO4
        integrate = not (m.land.landed or not m.takeoff.airborne)
        c = self._c_rate
        if c is not None:                    # the same in C (sitl/px4/_px4rate.c)
            rate.integral, out = c(m.att_control.rate_sp, rate.gyro, rate.ang_acc, rate.k, rate.p, rate.d, rate.ff,
                                   rate.integral, rate.i, rate.int_lim, integrate, dt, thrust,
                                   alloc.mr, alloc.mp, alloc.my, alloc.mt, alloc.sat_pos, alloc.sat_neg, alloc.out)
            return out
        t0, t1, t2 = rate.update(m.att_control.rate_sp, integrate, alloc.sat_pos, alloc.sat_neg, dt)
        out = alloc.out
        alloc.allocate(t0, t1, t2, thrust, out)
        return (out[0], out[1], out[2], out[3])
