"""A ground station for one vehicle: readiness, mission upload/download, arming, mission start, watching.

It does what QGroundControl or MAVProxy does, with the mission protocol's timers and retries, and
nothing that only works on the built-ins: the family-specific parts come from harness/families/dialect.py.
While it watches a flight it feeds the energy integrator from SERVO_OUTPUT_RAW (simulation time),
records a trace for plots, and asks the watchdog after every batch of messages.
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home, ned_from_geodetic
from harness.station.clock import WallClock
from harness.families import dialect_for
from harness.families.dialect import Dialect
from harness.station.energy import EnergyIntegrator, EnergyModel
from harness.station.link import Link
from harness.model import Command, MissionItem, Status
from harness.families.px4_events import EVENT_MSG_ID, EventCatalog, decode as decode_event, payload_of
from harness.station.telemetry import TraceBuilder

FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
PREARM_CHECK = 0x10000000
REQUEST_TIMEOUT_S = 1.5        # MAVLink mission protocol: default response timeout
UPLOAD_RETRIES = 5
COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 4
READY_BUDGET_S = 120.0         # pre-arm checks, GPS and home: a real EKF converges in tens of seconds
ARM_BUDGET_S = 60.0            # arming refused while the estimator settles ("Need Position Estimate"): retry
START_BUDGET_S = 30.0          # PX4 refuses MISSION_START until it has checked the new mission: retry
RETRY_EVERY_S = 1.0            # between two attempts of a refused arm / mission start (protocol clock)
WAIT_STEP_S = 0.25             # gate step while only waiting (readiness, between retries): fewer holds
_INT_PARAM_TYPES = (1, 2, 3, 4, 5, 6)   # MAV_PARAM_TYPE_UINT8 .. INT32
LANDED_IN_AIR = 2              # EXTENDED_SYS_STATE.landed_state MAV_LANDED_STATE_IN_AIR
POWERED_PWM = 1050             # a motor output above this drives the vehicle (disarmed: 900-1000, armed idle 1100+)
DISARM_IN_AIR_M = 2.0          # a disarm this high above home (estimated) is one in the air
SEND_SETTLE_S = 0.005          # wall time between a send and the next gate step (see pump)
SETTLE_STEP_S = 1.0            # gate step while waiting for the family's start time (nothing to decide)
SERVO_INTERVAL_US = 20_000     # ask for SERVO_OUTPUT_RAW at 50 Hz (PX4 sends 1 Hz until asked)
POSITION_INTERVAL_US = 100_000


class FlightError(Exception):
    """A run ended without a normal landing: carries the status to record and why."""

    def __init__(self, status: Status, reason: str):
        super().__init__(f"{status.value}: {reason}")
        self.status = status
        self.reason = reason


@dataclass
class VehicleView:
    """What the ground station currently knows about the vehicle, from its telemetry."""

    autopilot: int | None = None
    sysid: int | None = None      # the autopilot's MAVLink system id (PX4 -i N is N + 1): every message goes to it
    compid: int = 1
    armed: bool = False
    custom_mode: int = 0
    mode: str = ""
    landed_state: int = 0
    mission_seq: int = -1
    mission_state: int = 0
    gps_fix: int = 0
    prearm_ok: bool | None = None
    home: Home | None = None
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    rel_alt_m: float = 0.0
    vel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    sim_s: float = 0.0            # the vehicle's clock (from SERVO_OUTPUT_RAW / ATTITUDE timestamps)
    last_rx_wall: float = 0.0
    sim_advanced_wall: float = 0.0
    texts: list[str] = field(default_factory=list)   # STATUSTEXT and decoded PX4 events, oldest first


def mission_messages(items: Sequence[MissionItem], home: Home, dialect: Dialect,
                     target: tuple[int, int] = (0, 0)) -> list:
    """MISSION_ITEM_INT messages for an upload, in the family's numbering (ArduPilot: home at seq 0).

    `target` is (system, component) of the vehicle: PX4 ignores items not addressed to its own system.
    """
    out = []
    ts, tc = target
    if dialect.home_is_item0:
        out.append(mavlink.MAVLink_mission_item_int_message(
            ts, tc, 0, FRAME_GLOBAL, int(Command.WAYPOINT), 0, 1, 0, 0, 0, 0,
            int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)), float(home.alt_m), 0))
    for i, it in enumerate(items):
        seq = dialect.seq_of_index(i)
        frame = FRAME_MISSION if it.command == Command.DO_CHANGE_SPEED else FRAME_GLOBAL_RELATIVE_ALT_INT
        out.append(mavlink.MAVLink_mission_item_int_message(
            ts, tc, seq, frame, int(it.command), 1 if seq == 0 else 0, 1,
            it.param1, it.param2, it.param3, it.param4, *dialect.wire_position(items, i), float(it.alt_m), 0))
    return out


def _mission_error_name(code: int) -> str:
    for name in dir(mavlink):
        if name.startswith("MAV_MISSION_") and getattr(mavlink, name) == code and "TYPE" not in name:
            return name
    return f"MAV_MISSION_{code}"


class GroundStation:
    """Drives one vehicle over one Link. Blocking calls; each raises FlightError on failure."""

    def __init__(self, link: Link, energy: EnergyModel | None = None,
                 check: Callable[["GroundStation"], None] | None = None,
                 wall: Callable[[], float] = time.monotonic, clock=None,
                 events: EventCatalog | None = None):
        self.link = link
        self.clock = clock or WallClock(wall)   # the protocol timers' clock (harness/station/clock.py)
        self.events = events                    # PX4's event metadata, to read its refusals
        self.view = VehicleView()
        self.dialect: Dialect | None = None
        self.energy = EnergyIntegrator(energy or EnergyModel())
        self.trace = TraceBuilder()
        self.pos_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.item_index = -1
        self.check = check            # the watchdog, called after every batch of messages
        self.wall = wall
        self.recording = False
        self.arming = False                   # start_mission began: the flight window opens at the armed HEARTBEAT
        self.flight_started = False
        self.start_sim_s: float | None = None  # the vehicle clock at the armed HEARTBEAT that opened the flight
        self.mission_count = 0                 # items of the uploaded mission (without ArduPilot's home)
        self.furthest_index = -1               # the furthest mission item current or reached during the flight
        self.disarmed_at: tuple[float, int, int] | None = None   # (altitude m, landed_state, furthest item)
        self._powered_alt_m = -math.inf   # altitude at the last SERVO_OUTPUT_RAW with a motor above POWERED_PWM
        self.end_sim_s: float | None = None   # the vehicle clock at the disarm that ended the flight
        self._servo_wrap = 0
        self._servo_last = -1
        self._window_us = -1                  # the flight window's opening on the servo clock (us)
        self._sent_at_step = 0
        self._acks: list = []
        self._params: dict[str, float] = {}
        self._mission_msgs: list = []
        self._text_chunk: tuple[int, int] | None = None   # (id, chunk_seq) of the last STATUSTEXT chunk
        self.listeners: list[Callable[[object], None]] = []

    # ------------------------------------------------------------------ receiving
    def now(self) -> float:
        """The protocol timers' clock: simulation time of the last hold through a gate, else wall time."""
        return self.clock.now()

    def pump(self, timeout_s: float = 0.05, step_s: float | None = None) -> list:
        """Read what arrived, update the view (and energy, trace), run the watchdog.

        Through a closed clock gate one pump is one set-up step: the vehicle runs one step of
        simulation time (`step_s`, default the clock's), then everything it sent up to the hold is read.
        """
        if self.clock.gated:
            # Never act before the hold: a step that is late (a loaded machine, an autopilot still
            # booting) is waited for, reading and watching meanwhile, so what is sent next reaches
            # the autopilot at the same simulation time in every run.
            if self.link.sent != self._sent_at_step:
                # Let a multi-threaded autopilot (PX4's MAVLink receiver) take in what was just sent
                # while its clock still stands, so that it acts on it at the first frame after the hold.
                time.sleep(SEND_SETTLE_S)
                self._sent_at_step = self.link.sent
            while not self.clock.advance(step_s) and self.clock.gated:
                self._process(self.link.recv(0.0))
            msgs = self.link.recv(0.002)
            while True:
                more = self.link.recv(0.0)
                if not more:
                    break
                msgs.extend(more)
        else:
            msgs = self.link.recv(timeout_s)
        return self._process(msgs)

    def _process(self, msgs: list) -> list:
        now = self.wall()
        v = self.view
        if msgs:
            v.last_rx_wall = now
        for m in msgs:
            self._on(m, now)
            for f in self.listeners:
                f(m)
        if self.check is not None:
            self.check(self)
        return msgs

    def _advance(self, sim_s: float, now: float) -> None:
        if sim_s > self.view.sim_s:
            self.view.sim_s = sim_s
            self.view.sim_advanced_wall = now

    def _on(self, m, now: float) -> None:
        v = self.view
        t = m.get_type()
        if t == "SERVO_OUTPUT_RAW":
            raw = m.time_usec
            if self._servo_last >= 0 and raw < self._servo_last and self._servo_last - raw > (1 << 31):
                self._servo_wrap += 1 << 32
            self._servo_last = raw
            t_us = raw + self._servo_wrap
            self._advance(t_us / 1e6, now)
            if self.recording and t_us > self._window_us:
                # samples from the window's opening on: one stamped with the opening itself (a frozen
                # idle clock streams it until the flight starts) may or may not arrive, by wall timing
                pwms = (m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw, m.servo5_raw, m.servo6_raw,
                        m.servo7_raw, m.servo8_raw)
                if max(pwms[:4]) > POWERED_PWM:
                    self._powered_alt_m = v.rel_alt_m
                if self.energy.add(t_us, pwms):
                    en = self.energy
                    self.trace.add(t_us / 1e6, self.pos_ned, pwms[:4], en.model.current_a(pwms),
                                   en.consumed_mah, self.item_index)
        elif t == "HEARTBEAT":
            if m.get_srcComponent() != 1 or m.type in (6, 18):      # GCS / onboard computer heartbeats
                return
            if v.sysid is None:
                v.sysid, v.compid = m.get_srcSystem(), m.get_srcComponent()
            elif m.get_srcSystem() != v.sysid:
                return
            if v.autopilot is None:
                v.autopilot = m.autopilot
                self.dialect = dialect_for(m.autopilot)
            armed = bool(m.base_mode & 128)
            if armed:
                # The flight opens at the armed HEARTBEAT (or the accepted arm command before it):
                # what the motors did while the autopilot was still refusing (a real PX4 outputs PWM
                # 900 for tens of seconds) is not flight.
                self._open_window()
            if self.recording and v.armed and not armed:
                # The flight ends at the disarm HEARTBEAT: samples after it, in this batch or later,
                # are not part of it (otherwise the window's end would depend on batch timing).
                self.recording = False
                self.end_sim_s = v.sim_s
                # where the motors last drove the vehicle: the 1 Hz HEARTBEAT can come a second into a fall
                self.disarmed_at = (max(v.rel_alt_m, self._powered_alt_m), v.landed_state, self.furthest_index)
            v.armed = armed
            v.custom_mode = m.custom_mode
            v.mode = self.dialect.mode_name(m.custom_mode) if self.dialect else ""
        elif t == "ATTITUDE":
            v.roll, v.pitch = m.roll, m.pitch
            self._advance(m.time_boot_ms / 1e3, now)
        elif t == "GLOBAL_POSITION_INT":
            v.lat_deg, v.lon_deg, v.rel_alt_m = m.lat / 1e7, m.lon / 1e7, m.relative_alt / 1e3
            v.vel_ned = (m.vx / 100.0, m.vy / 100.0, m.vz / 100.0)
            self._advance(m.time_boot_ms / 1e3, now)
            if v.home is not None:
                n, e, _ = ned_from_geodetic(v.home, v.lat_deg, v.lon_deg, v.home.alt_m)
                self.pos_ned = (n, e, -v.rel_alt_m)
        elif t == "GPS_RAW_INT":
            v.gps_fix = m.fix_type
        elif t == "HOME_POSITION":
            v.home = Home(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1e3)
        elif t == "SYS_STATUS":
            if m.onboard_control_sensors_present & PREARM_CHECK or (self.dialect and self.dialect.prearm_health_only):
                v.prearm_ok = bool(m.onboard_control_sensors_health & PREARM_CHECK)
        elif t == "EXTENDED_SYS_STATE":
            v.landed_state = m.landed_state
        elif t == "MISSION_CURRENT":
            v.mission_seq, v.mission_state = m.seq, getattr(m, "mission_state", 0)
            if self.recording and self.dialect is not None:
                self.furthest_index = max(self.furthest_index, self.dialect.index_of_seq(m.seq))
        elif t == "MISSION_ITEM_REACHED":
            if self.recording and self.dialect is not None:
                index = self.dialect.index_of_seq(m.seq)
                self.furthest_index = max(self.furthest_index, index)
                if index > self.item_index:
                    self.energy.mark_item(index, self._servo_last if self._servo_last >= 0 else None)
                    self.item_index = index
        elif t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            text = text.rstrip("\x00")
            # MAVLink 2 sends a text longer than 50 characters in chunks of one id, chunk_seq 0, 1, ...
            # ("Arm: Internal errors ..." arrives as several): each chunk extends the text it continues
            chunk_id, seq = getattr(m, "id", 0) or 0, getattr(m, "chunk_seq", 0) or 0
            if chunk_id and seq > 0 and self._text_chunk == (chunk_id, seq - 1) and v.texts:
                v.texts[-1] += text
            else:
                v.texts.append(text)
            self._text_chunk = (chunk_id, seq) if chunk_id else None
        elif t == "COMMAND_ACK":
            self._acks.append(m)
        elif t == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            value = m.param_value
            if self.dialect is not None and self.dialect.param_bytewise and m.param_type in _INT_PARAM_TYPES:
                value = float(struct.unpack("<i", struct.pack("<f", value))[0])    # PX4: int bits in the float
            self._params[name] = float(value)
        elif t.startswith("UNKNOWN_") and m.get_msgId() == EVENT_MSG_ID:
            ev = decode_event(payload_of(m.get_msgbuf()), self.events)
            if ev is not None:
                v.texts.append(ev.text)
        elif t in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_COUNT",
                   "MISSION_ITEM_INT", "MISSION_ITEM"):
            self._mission_msgs.append(m)

    def _drain(self, limit: int = 200) -> None:
        """Process everything already received (bounded), without waiting and without stepping a gate."""
        for _ in range(limit):
            if not self._process(self.link.recv(0.0)):
                return

    def wait_for(self, cond: Callable[[], bool], timeout_s: float, what: str,
                 status: Status = Status.ERROR) -> None:
        """Pump until cond() holds; FlightError(status) naming `what` after timeout_s on the protocol clock."""
        deadline = self.now() + timeout_s
        while not cond():
            if self.now() > deadline:
                raise FlightError(status, f"timed out after {timeout_s:g} s waiting for {what}")
            self.pump(0.05)

    def sleep(self, seconds: float) -> None:
        """Keep reading for `seconds` on the protocol clock (simulation time through a gate)."""
        end = self.now() + seconds
        while self.now() < end - 1e-9:
            left = max(0.0, end - self.now())
            self.pump(min(0.05, left), step_s=min(WAIT_STEP_S, left))

    # ------------------------------------------------------------------ set-up
    def connect(self, timeout_s: float = 30.0) -> Dialect:
        """Wait for the autopilot's HEARTBEAT and pick the dialect from its autopilot field."""
        self.wait_for(lambda: self.dialect is not None, timeout_s, "a HEARTBEAT from the autopilot")
        assert self.dialect is not None
        return self.dialect

    def request_streams(self) -> None:
        """Ask for the streams the energy model and the watchdog need, at the rates they need."""
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 36, SERVO_INTERVAL_US)
        for msg_id in (33, 30):        # GLOBAL_POSITION_INT, ATTITUDE
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, POSITION_INTERVAL_US, accept_any=True)
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242, accept_any=True)   # HOME_POSITION

    def wait_ready(self, timeout_s: float = READY_BUDGET_S) -> None:
        """Ready to fly: 3-D GPS fix, home known, pre-arm checks good where the autopilot reports them.

        `timeout_s` is on the protocol clock (simulation time through a gate): a real autopilot's
        estimator converges in simulated seconds whatever the machine's speed. A vehicle that is
        still not ready then ends the run `rejected` with its own last word on why.
        """
        def ready() -> bool:
            v = self.view
            return v.gps_fix >= 3 and v.home is not None and v.prearm_ok is not False
        deadline = self.now() + timeout_s
        last_home_req = -math.inf
        while not ready():
            now = self.now()
            if now > deadline:
                v = self.view
                raise FlightError(Status.REJECTED, f"vehicle not ready after {timeout_s:g} s "
                                  f"(gps_fix={v.gps_fix}, home={'yes' if v.home else 'no'}, prearm={v.prearm_ok}): "
                                  f"{self._last_text()}")
            if self.view.home is None and now - last_home_req > 1.0:
                last_home_req = now
                self._send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, (242,))
            self.pump(0.05, step_s=WAIT_STEP_S)

    # ------------------------------------------------------------------ commands
    @property
    def target(self) -> tuple[int, int]:
        """(system, component) of the autopilot, from its HEARTBEAT (1, 1 before one was seen)."""
        v = self.view
        return (v.sysid if v.sysid is not None else 1), v.compid

    def _send_command(self, cmd: int, params: Sequence[float], confirmation: int = 0) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.send(mavlink.MAVLink_command_long_message(*self.target, cmd, confirmation, *p))

    def command(self, cmd: int, *params: float, accept_any: bool = False,
                timeout_s: float = COMMAND_TIMEOUT_S, retries: int = COMMAND_RETRIES) -> int:
        """COMMAND_LONG with retries; returns MAV_RESULT. Raises FlightError if never acknowledged."""
        for attempt in range(retries + 1):
            self._acks = [a for a in self._acks if a.command != cmd]
            self._send_command(cmd, params, attempt)
            deadline = self.now() + timeout_s
            while True:
                expired = self.now() >= deadline
                if expired:
                    self._drain()     # the ACK may sit behind a backlog of telemetry: read it all first
                else:
                    self.pump(0.02)
                for a in self._acks:
                    if a.command == cmd and a.result != mavlink.MAV_RESULT_IN_PROGRESS:
                        self._acks.remove(a)
                        return a.result
                if expired:
                    break
        if accept_any:
            return -1
        raise FlightError(Status.ERROR, f"no COMMAND_ACK for command {cmd} after {retries + 1} tries")

    def set_mode(self, name: str, timeout_s: float = 5.0) -> None:
        """DO_SET_MODE into a named mode; wait until the HEARTBEAT shows it (only on the wall clock).

        Through a clock gate the accepted COMMAND_ACK is enough (both families switch inside the
        command handler): a 1 Hz HEARTBEAT falls into one set-up step or the next depending on the
        autopilot's boot timing, and acting on it would move everything after it by a step.
        """
        assert self.dialect is not None
        result = self.command(mavlink.MAV_CMD_DO_SET_MODE, *self.dialect.set_mode_params(name))
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise FlightError(Status.REJECTED, f"mode {name} refused (MAV_RESULT {result}): {self._last_text()}")
        if not self.clock.gated:
            self._wait_heartbeat(lambda: self.view.mode == name, timeout_s, f"mode {name}")

    def _until_accepted(self, what: str, cmd: int, params: Sequence[float], budget_s: float) -> None:
        """Send a command until it is accepted, RETRY_EVERY_S apart, for budget_s on the protocol clock.

        A refusal while the autopilot is still converging (PX4's heading estimate, ArduCopter's
        "Need Position Estimate", a mission not yet checked) is a reason to wait, not a result; one
        that persists for the whole budget ends the run `rejected` with the autopilot's own reason.
        """
        deadline = self.now() + budget_s
        while True:
            result = self.command(cmd, *params)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return
            if self.now() + RETRY_EVERY_S > deadline:
                raise FlightError(Status.REJECTED, f"{what} refused for {budget_s:g} s (MAV_RESULT {result}): "
                                  f"{self._last_text()}")
            self.sleep(RETRY_EVERY_S)

    def arm(self, budget_s: float = ARM_BUDGET_S) -> None:
        """Arm, retrying while the autopilot says not yet (pre-arm checks settle after boot).

        An accepted arm command means armed (both families arm inside the handler): the flight
        window opens there, and through a clock gate nothing waits for the next 1 Hz HEARTBEAT.
        """
        self._until_accepted("arming", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), budget_s)
        self._open_window()
        if not self.clock.gated:
            self._wait_heartbeat(lambda: self.view.armed, 5.0, "the armed flag in HEARTBEAT")

    def _wait_heartbeat(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Wait until a HEARTBEAT shows cond(), asking for one at once (MAV_CMD_REQUEST_MESSAGE 0).

        Without it the wait is up to a second of the 1 Hz HEARTBEAT on the wall clock, per step; a
        HEARTBEAT sent on request changes nothing in the vehicle, so the flight is the same.
        """
        if not cond():
            self._send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, (0,))
        self.wait_for(cond, timeout_s, what)

    def _open_window(self) -> None:
        """The flight (energy, trace, flight time) starts now, if start_mission began it and it is not open."""
        if self.arming and not self.recording and self.end_sim_s is None:
            self.recording = True
            self.start_sim_s = self.view.sim_s
            self._window_us = round(self.view.sim_s * 1e6)
            self.energy.open_at(self._window_us)

    def sleep_until(self, sim_s: float) -> None:
        """Through a clock gate: let the vehicle run until its clock reaches sim_s (no-op otherwise)."""
        while self.clock.gated and self.now() < sim_s - 1e-9:
            self.pump(0.05, step_s=min(SETTLE_STEP_S, sim_s - self.now()))

    def _last_text(self) -> str:
        return self.view.texts[-1] if self.view.texts else "no reason given"

    # ------------------------------------------------------------------ parameters
    def read_param(self, name: str, retries: int = 2) -> float | None:
        """PARAM_REQUEST_READ by name; the value (decoded the family's way), or None if never answered."""
        for _ in range(retries + 1):
            self._params.pop(name, None)
            self.link.send(mavlink.MAVLink_param_request_read_message(*self.target, name.encode(), -1))
            deadline = self.now() + COMMAND_TIMEOUT_S
            while self.now() < deadline and name not in self._params:
                self.pump(0.02)
            if name in self._params:
                return self._params[name]
        return None

    def check_params(self, params: Sequence[tuple[str, float]]) -> None:
        """Read every SPEC override back after boot: a name the autopilot does not have, or another value, is
        `rejected` naming the parameter (ArduCopter ignores an unknown name without a word, and a
        comparison with a parameter that never took is a lie: WP_SPD on a release that calls it
        WPNAV_SPEED flies at the default speed)."""
        for name, want in params:
            got = self.read_param(name)
            if got is None:
                raise FlightError(Status.REJECTED, f"parameter {name}: the autopilot has no such parameter "
                                  f"(no PARAM_VALUE in reply to PARAM_REQUEST_READ)")
            if not _close(float(np.float32(want)), float(np.float32(got)), 1e-6 * max(1.0, abs(want))):
                raise FlightError(Status.REJECTED, f"parameter {name}: set to {want:g}, the autopilot holds {got:g}")

    # ------------------------------------------------------------------ missions
    def upload(self, items: Sequence[MissionItem], home: Home) -> None:
        """Upload with MISSION_COUNT / MISSION_REQUEST(_INT) / MISSION_ITEM_INT / MISSION_ACK and retries.

        A refusal (an error MISSION_ACK) raises FlightError(REJECTED) naming the MAV_MISSION error.
        """
        assert self.dialect is not None
        msgs = mission_messages(items, home, self.dialect, self.target)
        self.mission_count = len(items)
        count = mavlink.MAVLink_mission_count_message(*self.target, len(msgs), 0)
        self._mission_msgs.clear()
        last = count
        self.link.send(count)
        deadline = self.now() + REQUEST_TIMEOUT_S
        retries = 0
        highest = -1
        while True:
            self.pump(0.02)
            for m in self._mission_msgs:
                t = m.get_type()
                if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and getattr(m, "mission_type", 0) == 0:
                    if 0 <= m.seq < len(msgs):
                        last = msgs[m.seq]
                        self.link.send(last)
                        highest = max(highest, m.seq)
                        deadline = self.now() + REQUEST_TIMEOUT_S
                        retries = 0
                elif t == "MISSION_ACK" and getattr(m, "mission_type", 0) == 0:
                    if m.type == mavlink.MAV_MISSION_ACCEPTED:
                        if highest == len(msgs) - 1:
                            self._mission_msgs.clear()
                            return
                    elif m.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                        continue          # ArduPilot's complaint about an out-of-order item; it re-requests
                    else:
                        self._mission_msgs.clear()
                        raise FlightError(Status.REJECTED, f"mission refused: {_mission_error_name(m.type)} "
                                          f"(after item {highest}): {self._last_text()}")
            self._mission_msgs.clear()
            if self.now() > deadline:
                retries += 1
                if retries > UPLOAD_RETRIES:
                    raise FlightError(Status.ERROR, f"mission upload timed out (last item sent {highest})")
                self.link.send(last)
                deadline = self.now() + REQUEST_TIMEOUT_S

    def download(self) -> list:
        """Read the vehicle's mission back (MISSION_REQUEST_LIST, then each item with MISSION_REQUEST_INT)."""
        self._mission_msgs.clear()
        count = None
        for _ in range(UPLOAD_RETRIES + 1):
            self.link.send(mavlink.MAVLink_mission_request_list_message(*self.target, 0))
            deadline = self.now() + REQUEST_TIMEOUT_S
            while self.now() < deadline and count is None:
                self.pump(0.02)
                for m in self._mission_msgs:
                    if m.get_type() == "MISSION_COUNT" and getattr(m, "mission_type", 0) == 0:
                        count = m.count
                self._mission_msgs.clear()
            if count is not None:
                break
        if count is None:
            raise FlightError(Status.ERROR, "no MISSION_COUNT in reply to MISSION_REQUEST_LIST")
        items = []
        for seq in range(count):
            got = None
            for _ in range(UPLOAD_RETRIES + 1):
                self.link.send(mavlink.MAVLink_mission_request_int_message(*self.target, seq, 0))
                deadline = self.now() + REQUEST_TIMEOUT_S
                while self.now() < deadline and got is None:
                    self.pump(0.02)
                    for m in self._mission_msgs:
                        if m.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM") and m.seq == seq:
                            got = m
                    self._mission_msgs.clear()
                if got is not None:
                    break
            if got is None:
                raise FlightError(Status.ERROR, f"mission download: item {seq} never came")
            items.append(got)
        self.link.send(mavlink.MAVLink_mission_ack_message(*self.target, mavlink.MAV_MISSION_ACCEPTED, 0))
        return items

    def verify(self, items: Sequence[MissionItem], home: Home) -> tuple[MissionItem, ...]:
        """Download the mission, check it is what this family holds of the upload, and return it.

        The comparison is against the family's storage (Dialect.held: ArduCopter keeps whole
        centimetres and whole seconds), and the returned items are the mission as the autopilot
        holds and flies it, which the run records next to the generated input.
        """
        assert self.dialect is not None
        got = self.download()
        held = items_from_download(got, self.dialect, home)
        expect = self.dialect.held_mission(items)
        if len(held) != len(expect):
            raise FlightError(Status.ERROR, f"mission read back has {len(held)} items, uploaded {len(expect)}")
        for i, (e, g) in enumerate(zip(expect, held)):
            same = (e.command == g.command and abs(e.lat_deg - g.lat_deg) <= 1.5e-7
                    and abs(e.lon_deg - g.lon_deg) <= 1.5e-7 and _close(e.alt_m, g.alt_m, 1e-4)
                    and (e.hold_s == g.hold_s or _close(e.hold_s, g.hold_s, 1e-4)))
            if not same:
                raise FlightError(Status.ERROR, f"mission item {self.dialect.seq_of_index(i)} read back differs "
                                  f"from what {self.dialect.name} stores of it (expected cmd {e.command} at "
                                  f"{e.lat_deg:.7f},{e.lon_deg:.7f},{e.alt_m:g} hold {e.hold_s:g}; got cmd "
                                  f"{g.command} at {g.lat_deg:.7f},{g.lon_deg:.7f},{g.alt_m:g} hold {g.hold_s:g})")
        return tuple(held)

    # ------------------------------------------------------------------ flying
    def start_mission(self, settle_s: float = 0.0) -> None:
        """Arm and start the uploaded mission the family's way; the flight window opens at the armed HEARTBEAT.

        Refusals while the autopilot is still settling are retried on the protocol clock (see
        _until_accepted). Through a clock gate the flight starts at `settle_s` on the vehicle clock
        at the earliest (the launcher's figure for the autopilot: see harness/flying/launch.py), and the
        gate opens once the mission runs.
        """
        assert self.dialect is not None
        d = self.dialect
        # Through a clock gate the flight starts at a fixed time on the vehicle clock, not the moment
        # readiness was seen: which set-up step shows a 1-2 Hz status message depends on the boot's
        # wall-clock timing, and a flight started one step later meets other sensor noise.
        self.sleep_until(settle_s)
        self.arming = True
        if d.arm_mode is not None:                # ArduCopter: GUIDED, arm, MISSION_START(0, 0)
            if self.view.mode != d.arm_mode:
                self.set_mode(d.arm_mode)
            self.arm()
            self._until_accepted("MISSION_START", mavlink.MAV_CMD_MISSION_START, (0, 0), START_BUDGET_S)
        else:                                     # PX4: MISSION_START switches to AUTO.MISSION and arms
            self._until_accepted("MISSION_START", mavlink.MAV_CMD_MISSION_START, (0, 0), START_BUDGET_S)
            # accepted means arming now: the window opens here, not at the next 1 Hz HEARTBEAT, so no
            # sample of the spin-up depends on when that HEARTBEAT falls
            self._open_window()
            try:
                self.wait_for(lambda: self.view.armed, 3.0, "arming by MISSION_START")
            except FlightError:
                if self.view.mode not in d.mission_modes:
                    self.set_mode(d.mission_modes[0])
                self.arm()
        self.flight_started = True
        self.clock.release()

    def watch(self) -> None:
        """Pump until the vehicle disarms after the mission (the watchdog ends it otherwise), then judge the end.

        A run is ok only if the vehicle disarmed on the ground after the mission's last item had
        begun. A disarm in the air (a force-disarm, a failsafe, a motor cut) ends it `crashed` with
        the altitude in the reason: a vehicle that falls out of the sky must never look like a
        frugal flight. A disarm on the ground before the last item ends it `aborted`.
        """
        self.wait_for(lambda: self.disarmed_at is not None, 1e9, "the disarm after the mission")
        alt, landed, furthest = self.disarmed_at
        n = self.mission_count
        where = f"mission item {max(furthest, 0)} of {n} (0-based)"
        if landed == LANDED_IN_AIR or alt > DISARM_IN_AIR_M:
            raise FlightError(Status.CRASHED, f"disarmed in the air at {alt:.1f} m above home, {where}")
        if n and furthest < n - 1:
            raise FlightError(Status.ABORTED, f"disarmed on the ground before the mission's last item, at {where}: "
                              f"{self._last_text()}")


def _close(a: float, b: float, tol: float) -> bool:
    return abs(a - b) <= tol or (math.isnan(a) and math.isnan(b))


def items_from_download(msgs: Sequence, dialect: Dialect, home: Home) -> list[MissionItem]:
    """MISSION_ITEM(_INT) messages read back from a vehicle as mission items (ArduPilot's home item dropped).

    Altitudes in an absolute frame (0, 5) are turned into metres above `home`; relative frames
    (3, 6) are kept as they are; a mission-frame item (2) keeps its z.
    """
    out = []
    for m in msgs:
        if dialect.home_is_item0 and m.seq == 0:
            continue
        if m.get_type() == "MISSION_ITEM_INT":
            lat, lon = m.x / 1e7, m.y / 1e7
        else:
            lat, lon = float(m.x), float(m.y)
        alt = float(m.z) - home.alt_m if m.frame in (FRAME_GLOBAL, 5) else float(m.z)
        lat, lon = dialect.read_position(out, int(m.command), lat, lon)
        out.append(MissionItem(int(m.command), lat, lon, alt, float(m.param1), float(m.param2),
                               float(m.param3), float(m.param4)))
    return out
