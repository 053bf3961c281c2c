"""The built-ins as a real ground station meets them: MAVFTP, SYS_STATUS, REQUEST_DATA_STREAM, routing, the
idle clock, the port-in-use error, and a whole mission flown from MAVProxy (tests/test_sitl_mavlink.py has
the rest of the MAVLink surface). Every test runs a real `python -m sitl` process over real MAVLink/UDP.
"""
from __future__ import annotations

import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from harness.flying.launch import InstancePool  # noqa: E402
from harness.station.link import free_udp_port  # noqa: E402
from sitl.ports import builtin_ports  # noqa: E402

HOME = (40.4222, -86.9322, 180.0)
POOL = InstancePool(start=260, count=40)      # 260..299: no other test file uses these
REPO = Path(__file__).resolve().parent.parent
FAMILIES = ["arducopter", "px4"]

# SYS_STATUS as the real builds report it at rest (../shared/autopilots, read from their telemetry)
REAL_SYS_STATUS = {
    "arducopter": (0x5331FC2F, 0x52219C2F, 0x57319C2F),      # STABILIZE, never armed
    "px4": (0x0300C02F, 0x0301C02F, 0x1320C83F),
}
GEOFENCE = mavlink.MAV_SYS_STATUS_GEOFENCE
POSITION_CONTROL = mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL

# MAVFTP (mavlink.io/en/services/ftp.html)
FTP_HEADER = struct.Struct("<HBBBBBBI")
QUIET_S = 0.5                     # no answer within this on loopback is no answer (one comes within milliseconds)
OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ, OP_BURST = 1, 2, 3, 4, 5, 15
ACK, NAK = 128, 129
ERR_EOF, ERR_FILE_NOT_FOUND = 6, 10


class Vehicle:
    """A built-in SITL process and a raw pymavlink ground station (system 255, component 190) on it."""

    def __init__(self, autopilot: str, *extra: str):
        self.family = autopilot
        port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="ardupilotmega")
        self.instance = POOL.take()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--autopilot", autopilot, "--instance", str(self.instance),
             "--gcs", f"udp:127.0.0.1:{port}", "--home", ",".join(map(str, HOME)), *extra],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        self.banner = self.proc.stdout.readline().decode()
        assert self.conn.wait_heartbeat(timeout=30) is not None, "no heartbeat from the built-in"

    def recv(self, types, timeout: float = 3.0, cond=lambda m: True):
        """The next message of `types` meeting `cond` within `timeout` wall seconds, else None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.conn.recv_match(type=types, blocking=True, timeout=0.1)
            if m is not None and cond(m):
                return m
        return None

    def drain(self) -> None:
        """Forget what has arrived so far."""
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        self.conn.close()


@pytest.fixture
def vehicles():
    """Start vehicles with vehicles(family, *args); every one is killed at the end."""
    started: list[Vehicle] = []

    def start(family: str, *extra: str) -> Vehicle:
        v = Vehicle(family, *extra)
        started.append(v)
        return v
    yield start
    for v in started:
        v.close()


# ---------------------------------------------------------------------- MAVFTP
@dataclass
class Ftp:
    """What a MAVFTP reply says."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes


def ftp_send(v: Vehicle, seq: int, session: int, opcode: int, *, data: bytes = b"", size: int | None = None,
             offset: int = 0, target_component: int = 1) -> None:
    payload = FTP_HEADER.pack(seq, session, opcode, len(data) if size is None else size, 0, 0, 0, offset) + data
    v.conn.mav.file_transfer_protocol_send(0, 1, target_component, list(payload.ljust(251, b"\x00")))


def ftp_recv(v: Vehicle, timeout: float = 1.0) -> Ftp | None:
    m = v.recv("FILE_TRANSFER_PROTOCOL", timeout=timeout)
    if m is None:
        return None
    assert (m.target_system, m.target_component) == (255, 190), "a reply goes back to who asked"
    raw = bytes(m.payload)
    head = FTP_HEADER.unpack_from(raw)
    return Ftp(head[0], head[1], head[2], head[3], head[4], head[5], head[7], raw[12:12 + head[3]])


def unpack_param_file(data: bytes) -> tuple[int, int, list[tuple[str, float, float | None, int]]]:
    """(magic, total, [(name, value, default or None, end of the entry)]): param.pck as ArduPilot documents it."""
    magic, count, total = struct.unpack_from("<HHH", data)
    out, last, i = [], b"", 6
    while i < len(data):
        if data[i] == 0:                     # pad byte
            i += 1
            continue
        ptype, lens = data[i], data[i + 1]
        assert ptype & 0x0F == 4, "every built-in parameter is a float"
        name_len, common = (lens >> 4) + 1, lens & 0x0F
        name = last[:common] + data[i + 2:i + 2 + name_len]
        at = i + 2 + name_len
        value = struct.unpack_from("<f", data, at)[0]
        default = struct.unpack_from("<f", data, at + 4)[0] if ptype >> 4 & 1 else None
        last, i = name, at + (8 if default is not None else 4)
        out.append((name.decode(), value, default, i))
    assert len(out) == count
    return magic, total, out


def read_burst(v: Vehicle, session: int, block: int, first_seq: int) -> tuple[bytes, list[Ftp]]:
    """The whole file of a session by BurstReadFile, and every reply.

    As MAVProxy reads it: a burst completed on a full block is asked to go on from there; a short block ends
    the file (the EOF NAK follows it).
    """
    data, replies, seq, offset = b"", [], first_seq, 0
    while True:
        ftp_send(v, seq, session, OP_BURST, size=block, offset=offset)
        seq += 1
        while True:
            r = ftp_recv(v)
            assert r is not None, f"burst stalled at {offset}"
            replies.append(r)
            if r.opcode == NAK:
                assert r.data[0] == ERR_EOF, r
                return data, replies
            assert r.offset == len(data), "blocks arrive in order on loopback"
            data += r.data
            if r.burst_complete and len(r.data) == block:
                offset = len(data)
                break


def test_mavftp_serves_the_parameter_file_on_the_arducopter_like(vehicles):
    v = vehicles("arducopter", "--param", "WPNAV_SPEED=500")
    t0 = time.monotonic()
    ftp_send(v, 7, 3, OP_LIST, data=b"@PARAM")
    listing = ftp_recv(v)
    assert listing is not None and time.monotonic() - t0 < 1.0
    assert (listing.opcode, listing.seq, listing.session, listing.req_opcode) == (ACK, 8, 3, OP_LIST)
    entries = [e for e in listing.data.split(b"\x00") if e]
    assert entries and entries[0].startswith(b"Fparam.pck\t")
    ftp_send(v, 8, 3, OP_LIST, data=b"@PARAM", offset=len(entries))       # past the last entry: EOF
    assert (r := ftp_recv(v)) is not None and (r.opcode, r.data[0]) == (NAK, ERR_EOF)

    ftp_send(v, 9, 3, OP_OPEN_RO, data=b"@PARAM/param.pck?withdefaults=1")
    opened = ftp_recv(v)
    assert opened is not None and (opened.opcode, opened.seq, opened.size) == (ACK, 10, 4)
    ftp_send(v, 9, 3, OP_OPEN_RO, data=b"@PARAM/param.pck?withdefaults=1")  # a retry: the same answer again
    again = ftp_recv(v)
    assert again is not None and (again.opcode, again.seq, again.data) == (ACK, 10, opened.data)

    block = 80
    data, replies = read_burst(v, 3, block, 11)
    magic, total, params = unpack_param_file(data)
    assert magic == 0x671C and total == len(params)
    assert [r.seq for r in replies] == sorted({r.seq for r in replies})          # seq goes up block by block
    # ArduPilot's padding: an entry's last float never crosses a block, so a block fetched again cannot split it
    assert all((end - 4) // block == (end - 1) // block for _, _, _, end in params)
    assert b"\x00" in data[6:], "this parameter list needs pad bytes at 80-byte blocks"
    by_name = {name: (value, default) for name, value, default, _ in params}
    assert by_name["WPNAV_SPEED"] == (500.0, 1000.0)           # set at start: the default comes with it
    assert by_name["ARMING_CHECK"] == (1.0, None)              # at its default: none
    assert by_name["DISARM_DELAY"] == (10.0, None)

    # the same list as PARAM_REQUEST_LIST gives, in its order
    v.conn.mav.param_request_list_send(1, 1)
    listed = {}
    while len(listed) < total:
        m = v.recv("PARAM_VALUE")
        assert m is not None, f"PARAM_VALUE stopped at {len(listed)} of {total}"
        listed[m.param_index] = (m.param_id, m.param_value)
    assert [listed[i][0] for i in range(total)] == [name for name, _, _, _ in params]

    ftp_send(v, 100, 3, OP_READ, size=block, offset=len(data))          # reading past the end: EOF
    assert (r := ftp_recv(v)) is not None and (r.opcode, r.data[0]) == (NAK, ERR_EOF)
    ftp_send(v, 101, 3, OP_READ, size=block, offset=block)              # a block again: the same bytes
    assert (r := ftp_recv(v)) is not None and r.data == data[block:2 * block]
    ftp_send(v, 102, 3, OP_TERMINATE)
    assert (r := ftp_recv(v)) is not None and (r.opcode, r.req_opcode) == (ACK, OP_TERMINATE)
    ftp_send(v, 103, 3, OP_READ, size=block, offset=0)                  # the session is closed
    assert (r := ftp_recv(v)) is not None and (r.opcode, r.data[0]) == (NAK, ERR_FILE_NOT_FOUND)
    ftp_send(v, 104, 4, OP_OPEN_RO, data=b"@SYS/threads.txt")
    assert (r := ftp_recv(v)) is not None and (r.opcode, r.data[0]) == (NAK, ERR_FILE_NOT_FOUND)


def test_opening_the_parameter_file_sends_the_banner(vehicles):
    """ArduPilot names firmware and frame when a ground station opens @PARAM/param.pck (MAVProxy 1.8.75 does
    not print STATUSTEXT that arrives during its first FTP fetch, so this is checked on the wire)."""
    v = vehicles("arducopter")
    v.drain()
    ftp_send(v, 1, 0, OP_OPEN_RO, data=b"@PARAM/param.pck\x00")
    texts = []
    while (m := v.recv("STATUSTEXT", timeout=1.0)) is not None:
        texts.append(m.text)
    assert "Frame: QUAD/X" in texts and any(t.startswith("ArduCopter V") for t in texts), texts


def test_mavftp_is_refused_at_once_by_the_px4_like(vehicles):
    v = vehicles("px4")
    for seq, (opcode, data) in enumerate([(OP_OPEN_RO, b"@PARAM/param.pck?withdefaults=1"), (OP_LIST, b"/"),
                                          (OP_BURST, b"")]):
        t0 = time.monotonic()
        ftp_send(v, 10 * seq, 0, opcode, data=data, size=len(data) or 239)
        r = ftp_recv(v)
        assert r is not None and time.monotonic() - t0 < 1.0, f"no answer to opcode {opcode}"
        assert (r.opcode, r.seq, r.req_opcode) == (NAK, 10 * seq + 1, opcode)
    ftp_send(v, 50, 0, OP_RESET)
    assert (r := ftp_recv(v)) is not None and r.opcode == ACK


def test_mavftp_to_another_component_is_not_answered(vehicles):
    v = vehicles("arducopter")
    ftp_send(v, 1, 0, OP_LIST, data=b"/", target_component=99)
    assert ftp_recv(v, timeout=QUIET_S) is None
    ftp_send(v, 2, 0, OP_LIST, data=b"/", target_component=0)          # broadcast
    assert (r := ftp_recv(v)) is not None and r.opcode == ACK and r.data.split(b"\x00")[0] == b"D@PARAM"


# ---------------------------------------------------------------------- SYS_STATUS
@pytest.mark.parametrize("family", FAMILIES)
def test_sys_status_bits_are_the_real_familys(vehicles, family):
    v = vehicles(family)
    m = v.recv("SYS_STATUS")
    assert m is not None
    bits = (m.onboard_control_sensors_present, m.onboard_control_sensors_enabled, m.onboard_control_sensors_health)
    assert bits == REAL_SYS_STATUS[family], [hex(b) for b in bits]
    if family == "arducopter":
        assert m.onboard_control_sensors_health & GEOFENCE     # MAVProxy says "fence breach" without it
        v.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)     # GUIDED
        assert v.recv("HEARTBEAT", cond=lambda hb: hb.custom_mode == 4) is not None
        v.drain()
        m = v.recv("SYS_STATUS")
        assert m.onboard_control_sensors_enabled & POSITION_CONTROL == POSITION_CONTROL
        assert m.onboard_control_sensors_health & POSITION_CONTROL == POSITION_CONTROL


# ---------------------------------------------------------------------- REQUEST_DATA_STREAM
def stream_period_ms(v: Vehicle, kind: str, clock, n: int = 4) -> float:
    """The spacing of `n` + 1 consecutive `kind` messages on their own simulation timestamp (ms)."""
    time.sleep(0.3)                  # what was sent before the last request has arrived
    v.drain()
    stamps = []
    while len(stamps) <= n:
        m = v.recv(kind, timeout=3.0)
        assert m is not None, f"no {kind}"
        stamps.append(clock(m))
    gaps = {b - a for a, b in zip(stamps, stamps[1:])}
    assert len(gaps) == 1, f"{kind} not evenly spaced: {stamps}"
    return float(gaps.pop())


def stream_silent(v: Vehicle, kind: str, seconds: float = 1.0) -> bool:
    v.drain()
    return v.recv(kind, timeout=seconds) is None


def test_request_data_stream_sets_rates_on_the_arducopter_like(vehicles):
    v = vehicles("arducopter", "--speedup", "4")          # the clock runs: streams are spaced on simulation time
    attitude = lambda m: m.time_boot_ms
    servo = lambda m: m.time_usec // 1000
    assert stream_period_ms(v, "ATTITUDE", attitude) == 100.0                         # the default 10 Hz
    v.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 4, 1)   # ATTITUDE's group at 4 Hz
    assert stream_period_ms(v, "ATTITUDE", attitude) == 250.0
    assert stream_period_ms(v, "SERVO_OUTPUT_RAW", servo) == 20.0                     # another group: unchanged
    v.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 4, 0)   # stop
    assert stream_silent(v, "ATTITUDE")
    v.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 5, 1)      # everything at 5 Hz
    assert stream_period_ms(v, "ATTITUDE", attitude) == 200.0
    assert stream_period_ms(v, "SERVO_OUTPUT_RAW", servo) == 200.0
    v.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 0, 1)  # rate 0 stops it too
    assert stream_silent(v, "GLOBAL_POSITION_INT")
    assert v.recv("HEARTBEAT") is not None                                            # in no group
    v.conn.mav.request_data_stream_send(1, 99, mavlink.MAV_DATA_STREAM_ALL, 1, 1)     # for another component
    assert stream_period_ms(v, "ATTITUDE", attitude) == 200.0


def test_request_data_stream_is_ignored_by_the_px4_like(vehicles):
    v = vehicles("px4", "--speedup", "4")
    v.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 1, 1)
    assert stream_period_ms(v, "ATTITUDE", lambda m: m.time_boot_ms) == 100.0


# ---------------------------------------------------------------------- routing
def arm_ack(v: Vehicle, target_system: int, target_component: int, arm: bool = True, timeout: float = 3.0):
    v.drain()
    v.conn.mav.command_long_send(target_system, target_component, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                 1 if arm else 0, 0, 0, 0, 0, 0, 0)
    return v.recv("COMMAND_ACK", timeout=timeout, cond=lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)


def armed(v: Vehicle) -> bool:
    v.drain()
    hb = v.recv("HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_command_to_another_component_is_ignored(vehicles, family):
    v = vehicles(family, "--idle-clock", "frozen")       # nothing disarms by itself while this runs
    v.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, 100_000, 0, 0, 0, 0, 0)
    assert v.recv("COMMAND_ACK", cond=lambda m: m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) is not None
    for target in ((1, 99), (2, 1), (2, 0)):
        assert arm_ack(v, *target, timeout=QUIET_S) is None, f"answered a command to {target}"
    assert not armed(v)
    ack = arm_ack(v, 1, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and armed(v)
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert arm_ack(v, 1, 1, arm=False).result == mavlink.MAV_RESULT_ACCEPTED and not armed(v)
    ack = arm_ack(v, 1, 0)                              # component 0 is every component
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and armed(v)
    assert arm_ack(v, 1, 99, arm=False, timeout=QUIET_S) is None and armed(v)
    assert arm_ack(v, 1, 1, arm=False).result == mavlink.MAV_RESULT_ACCEPTED
    # system 0: ArduPilot takes it as broadcast, PX4 wants its own system id for a command
    ack = arm_ack(v, 0, 0, timeout=1.0)
    if family == "arducopter":
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and armed(v)
    else:
        assert ack is None and not armed(v)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_mission_count_to_another_component_is_ignored(vehicles, family):
    v = vehicles(family, "--idle-clock", "frozen")
    asks = ["MISSION_REQUEST", "MISSION_REQUEST_INT"]
    v.conn.mav.mission_count_send(1, 99, 3, 0)
    assert v.recv(asks, timeout=QUIET_S) is None
    v.conn.mav.mission_count_send(1, 190, 3, 0)          # PX4 also takes the mission planner's component id
    if family == "px4":
        assert v.recv(asks, timeout=QUIET_S) is not None
        v.conn.mav.mission_clear_all_send(1, 1, 0)       # end that upload
        assert v.recv("MISSION_ACK") is not None
        time.sleep(0.3)
        v.drain()
    else:
        assert v.recv(asks, timeout=QUIET_S) is None
    v.conn.mav.mission_count_send(1, 1, 3, 0)
    m = v.recv(asks)
    assert m is not None and m.seq == 0 and (m.target_system, m.target_component) == (255, 190)


# ---------------------------------------------------------------------- errors
def test_a_taken_port_names_port_and_instance():
    instance = POOL.take()
    port = builtin_ports(instance).mavlink
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", port))
    try:
        r = subprocess.run([sys.executable, "-m", "sitl", "--autopilot", "px4", "--instance", str(instance)],
                           cwd=REPO, capture_output=True, text=True, timeout=60)
    finally:
        blocker.close()
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("cpsdiff sitl: error: ") and "Errno" not in lines[0]
    assert f"127.0.0.1:{port}" in lines[0] and f"instance {instance}" in lines[0] and "--instance" in lines[0]


# ---------------------------------------------------------------------- the idle clock
ARM_SETUP = {
    "arducopter": ((mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 0), "DISARM_DELAY=4"),       # GUIDED, then arm
    "px4": ((mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3), "COM_DISARM_PRFLT=4"),           # AUTO.LOITER
}


@pytest.mark.parametrize("family", FAMILIES)
def test_a_running_idle_clock_auto_disarms_and_a_frozen_one_stands_still(vehicles, family):
    (cmd, p1, p2, p3), delay = ARM_SETUP[family]
    runs = {}
    for clock in ("run", "frozen"):
        v = vehicles(family, "--idle-clock", clock, "--speedup", "4", "--param", delay)
        assert f"idle_clock={clock}" in v.banner
        v.conn.mav.command_long_send(1, 1, cmd, 0, p1, p2, p3, 0, 0, 0, 0)
        assert v.recv("COMMAND_ACK", cond=lambda m: m.command == cmd).result == mavlink.MAV_RESULT_ACCEPTED
        assert arm_ack(v, 1, 1).result == mavlink.MAV_RESULT_ACCEPTED
        t_arm = v.recv("ATTITUDE").time_boot_ms        # within a stream period (0.1 s) of the arming
        said = v.recv("STATUSTEXT", timeout=3.0 if clock == "run" else 1.5, cond=lambda m: "isarm" in m.text)
        t_end = v.recv("ATTITUDE").time_boot_ms
        hb = v.recv("HEARTBEAT", timeout=3.0, cond=lambda m: m.get_srcComponent() == 1)
        runs[clock] = (said is not None, bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), t_arm, t_end,
                       v.recv("GLOBAL_POSITION_INT").relative_alt)
    said, still_armed, t_arm, t_end, alt_mm = runs["run"]
    assert said and not still_armed, "the running clock did not auto-disarm"
    assert 4000 - 150 <= t_end - t_arm <= 4000 + 150, (t_arm, t_end)      # after its delay, on the vehicle clock
    assert abs(alt_mm) < 300                                             # and it never left the ground
    said, still_armed, t_arm, t_end, _ = runs["frozen"]
    assert not said and still_armed and t_end == t_arm, "the frozen clock moved"


# ---------------------------------------------------------------------- MAVProxy
WAYPOINTS = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t40.4222\t-86.9322\t180.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\t1
2\t0\t3\t16\t0\t0\t0\t0\t40.4224\t-86.9322\t10\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


class MavProxy:
    """MAVProxy (from PyPI) at the built-in's GCS port, headless, its command shell driven over a pipe."""

    def __init__(self, port: int, cwd: Path):
        self.proc = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
                                      "--no-state"],
                                     cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        self.out = ""
        self._seen = 0

    def expect(self, text: str, timeout: float) -> float:
        """Wait for `text` in what MAVProxy prints after what was already matched; returns the wall time it took."""
        t0 = time.monotonic()
        while text not in self.out[self._seen:]:
            left = t0 + timeout - time.monotonic()
            assert left > 0, f"MAVProxy never printed {text!r}; it printed:\n{self.out[-3000:]}"
            ready, _, _ = select.select([self.proc.stdout], [], [], min(left, 0.2))
            if ready:
                chunk = os.read(self.proc.stdout.fileno(), 65536)
                assert chunk, f"MAVProxy exited; it printed:\n{self.out[-3000:]}"
                self.out += chunk.decode(errors="replace")
        self._seen = self.out.index(text, self._seen) + len(text)
        return time.monotonic() - t0

    def command(self, line: str) -> None:
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)


def test_mavproxy_flies_a_whole_mission_on_the_arducopter_like(tmp_path):
    pytest.importorskip("MAVProxy")
    (tmp_path / "mission.waypoints").write_text(WAYPOINTS)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--autopilot", "arducopter", "--instance", str(POOL.take()),
                             "--gcs", f"udp:127.0.0.1:{port}", "--home", ",".join(map(str, HOME)), "--speedup", "4"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    mp = MavProxy(port, tmp_path)
    try:
        mp.expect("Detected vehicle 1:1", 30)
        # the parameters come over MAVFTP at once (no 10 s FTP time-out), and no false alarm on connect
        assert mp.expect("parameters (ftp)", 5) < 5
        assert "fence breach" not in mp.out and "FTP: request timed out" not in mp.out
        mp.command("wp load mission.waypoints")
        mp.expect("Sent all 4 waypoints", 10)
        mp.expect("TYPE_MISSION: ACCEPTED", 10)
        mp.command("mode guided")
        mp.expect("Mode GUIDED", 10)
        mp.command("arm throttle")
        mp.expect("ARMED", 10)
        mp.command("mode auto")
        mp.expect("Mission: 1 Takeoff", 10)
        mp.expect("Reached command #2", 60)
        mp.expect("Disarming motors (landed)", 60)
        mp.expect("DISARMED", 10)
        assert "Arming checks disabled" not in mp.out          # ARMING_CHECK is there, at 1 (all)
        mp.command("wp list")
        mp.expect("Requesting 4 waypoints", 10)
    finally:
        mp.close()
        if sitl.poll() is None:
            os.killpg(sitl.pid, signal.SIGKILL)
        sitl.wait(10)


# ---------------------------------------------------------------------- renamed parameters
def _param(v: Vehicle, name: str) -> float | None:
    v.drain()
    v.conn.mav.param_request_read_send(v.conn.target_system or 1, 1, name.encode(), -1)
    m = v.recv("PARAM_VALUE", cond=lambda m: m.param_id == name)
    return None if m is None else m.param_value


def test_a_renamed_parameter_is_taken_in_either_spelling(vehicles):
    """WP_SPD (m/s, newer ArduPilot master) and WPNAV_SPEED (cm/s) are one setting on the ArduCopter-like."""
    v = vehicles("arducopter", "--param", "WP_SPD=7.5")
    assert _param(v, "WPNAV_SPEED") == pytest.approx(750.0)
    assert _param(v, "WP_SPD") == pytest.approx(7.5)
    v.conn.mav.param_set_send(v.conn.target_system or 1, 1, b"WP_SPD", 4.0, mavlink.MAV_PARAM_TYPE_REAL32)
    ack = v.recv("PARAM_VALUE", cond=lambda m: m.param_id == "WP_SPD")
    assert ack is not None and ack.param_value == pytest.approx(4.0)
    assert _param(v, "WPNAV_SPEED") == pytest.approx(400.0)
    # the list shows the kept spelling only, once
    v.drain()
    v.conn.mav.param_request_list_send(v.conn.target_system or 1, 1)
    names = set()
    while (m := v.recv("PARAM_VALUE", timeout=1.0)) is not None:
        names.add(m.param_id)
    assert "WPNAV_SPEED" in names and "WP_SPD" not in names
    # the PX4-like has no such spelling
    w = vehicles("px4")
    assert _param(w, "WP_SPD") is None


def test_a_statustext_in_chunks_is_read_whole(tmp_path):
    """A refusal longer than 50 characters comes as STATUSTEXT chunks of one id (ArduPilot's way; the built-ins'
    too): the ground station keeps the whole text, not its last chunk's tail ("... invalid argu" + "ments")."""
    import socket as _socket

    from harness.station.gcs import GroundStation
    from harness.station.link import Link
    from pymavlink.dialects.v20 import ardupilotmega as mav
    from sitl.mavlink.frames import statustext_chunks

    text = "Arm: Internal errors 0x100000 l:279 invalid arguments to a call (cpsdiff test)"
    chunks = statustext_chunks(4, text, 7)
    assert len(chunks) == 2 and [c.chunk_seq for c in chunks] == [0, 1] and {c.id for c in chunks} == {7}
    assert statustext_chunks(4, "short", 8)[0].id == 0
    link = Link(tlog=str(tmp_path / "t.tlog"))
    vehicle = _socket.socket(_socket.AF_INET, _socket.SOCK_DGRAM)
    sender = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    try:
        g = GroundStation(link)
        for m in [mav.MAVLink_statustext_message(6, b"before"), *chunks, mav.MAVLink_statustext_message(6, b"after")]:
            vehicle.sendto(m.pack(sender), link.address)
        deadline = time.monotonic() + 5.0
        while len(g.view.texts) < 3 and time.monotonic() < deadline:
            g.pump(0.05)
        assert g.view.texts == ["before", text, "after"]
    finally:
        vehicle.close()
        link.close()
