"""The built-in autopilots' MAVLink surface, driven by hand with raw pymavlink, as a ground station sees it."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from harness.station.link import free_udp_port  # noqa: E402
from harness.flying.launch import InstancePool  # noqa: E402

HOME = (40.4222, -86.9322, 180.0)
POOL = InstancePool(start=200, count=40)


class Vehicle:
    """A built-in SITL process and a raw pymavlink connection to it."""

    def __init__(self, autopilot: str):
        port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="ardupilotmega")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--autopilot", autopilot, "--instance", str(POOL.take()),
             "--gcs", f"udp:127.0.0.1:{port}", "--home", ",".join(map(str, HOME)), "--idle-clock", "frozen"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
        banner = self.proc.stdout.readline().decode()
        host, port_text = banner.split("mavlink=udp:")[1].split()[0].rsplit(":", 1)
        self.address = (host, int(port_text))              # the vehicle's own MAVLink port
        hb = self.conn.wait_heartbeat(timeout=30)
        assert hb is not None, "no heartbeat from the built-in"
        self.hb = hb
        self.conn.target_system, self.conn.target_component = 1, 1

    def recv(self, types, timeout=3.0, cond=lambda m: True):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.conn.recv_match(type=types, blocking=True, timeout=0.2)
            if m is not None and cond(m):
                return m
        return None

    def close(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        self.conn.close()


@pytest.fixture(params=["arducopter", "px4"])
def vehicle(request):
    v = Vehicle(request.param)
    v.family = request.param
    yield v
    v.close()


def items_for(family: str):
    """TAKEOFF, 2 x WAYPOINT, LOITER_TIME, LAND as MISSION_ITEM_INT tuples in the family's numbering."""
    lat, lon, _ = HOME
    body = [(22, 0, 0, 10.0, 0.0), (16, int((lat + 2e-4) * 1e7), int(lon * 1e7), 10.0, 1.0),
            (16, int((lat + 2e-4) * 1e7), int((lon + 2e-4) * 1e7), 12.0, 0.0),
            (19, int(lat * 1e7), int((lon + 2e-4) * 1e7), 12.0, 2.0), (21, 0, 0, 0.0, 0.0)]
    if family == "arducopter":
        body = [(16, int(lat * 1e7), int(lon * 1e7), 0.0, 0.0)] + body   # seq 0: home placeholder
    return body


def send_item(v: Vehicle, seq: int, item, frame=6):
    cmd, x, y, z, p1 = item
    v.conn.mav.send(mavlink.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, 0, 0, 0, x, y, z, 0))


def test_identity_and_streams(vehicle):
    hb = vehicle.hb
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == (3 if vehicle.family == "arducopter" else 12)
    if vehicle.family == "px4":
        assert (hb.custom_mode >> 16) & 0xFF in (1, 2, 3, 4)          # a PX4 main mode
    for t in ("SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "BATTERY_STATUS",
              "EXTENDED_SYS_STATE", "SYSTEM_TIME", "SERVO_OUTPUT_RAW", "MISSION_CURRENT"):
        assert vehicle.recv(t, timeout=5) is not None, t


def test_upload_by_hand_with_a_rerequested_item(vehicle):
    items = items_for(vehicle.family)
    request_type = "MISSION_REQUEST" if vehicle.family == "arducopter" else "MISSION_REQUEST_INT"
    vehicle.conn.mav.mission_count_send(1, 1, len(items), 0)
    asked: list[int] = []
    skipped = False
    ack = None
    deadline = time.monotonic() + 20
    while ack is None and time.monotonic() < deadline:
        m = vehicle.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout=3)
        assert m is not None, f"vehicle stopped asking after {asked}"
        if m.get_type() == "MISSION_ACK":
            ack = m
            break
        assert m.get_type() == request_type          # the family's own quirk
        asked.append(m.seq)
        if m.seq == 2 and not skipped:
            skipped = True                           # "lose" item 2: the vehicle must ask again
            continue
        send_item(vehicle, m.seq, items[m.seq])
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert asked.count(2) >= 2, f"item 2 was not re-requested: {asked}"

    # Read it back: same items; ArduPilot reports home at seq 0.
    vehicle.conn.mav.mission_request_list_send(1, 1, 0)
    count = vehicle.recv("MISSION_COUNT")
    assert count.count == len(items)
    for seq in range(count.count):
        vehicle.conn.mav.mission_request_int_send(1, 1, seq, 0)
        it = vehicle.recv("MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
        assert it is not None
        if vehicle.family == "arducopter" and seq == 0:
            assert abs(it.x - int(HOME[0] * 1e7)) <= 1 and it.z == pytest.approx(HOME[2])
            continue
        assert (it.command, it.x, it.y) == items[seq][:3]
        assert it.z == pytest.approx(items[seq][3]) and it.param1 == pytest.approx(items[seq][4])
    vehicle.conn.mav.mission_ack_send(1, 1, 0, 0)


def test_refused_items_and_mission_kept(vehicle):
    items = items_for(vehicle.family)
    bad_cases = [((183, 0, 0, 0.0, 0.0), 6, mavlink.MAV_MISSION_UNSUPPORTED),          # DO_SET_SERVO: unsupported
                 ((16, int(95e7), 0, 10.0, 0.0), 6, mavlink.MAV_MISSION_INVALID_PARAM5_X),
                 ((16, int(HOME[0] * 1e7), int(HOME[1] * 1e7), 10.0, 0.0), 10, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
                 ((16, int(HOME[0] * 1e7), int(HOME[1] * 1e7), 10.0, -1.0), 6, mavlink.MAV_MISSION_INVALID_PARAM1)]
    for bad, frame, code in bad_cases:
        vehicle.conn.mav.mission_count_send(1, 1, len(items), 0)
        bad_seq = 2
        while True:
            m = vehicle.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout=5)
            assert m is not None
            if m.get_type() == "MISSION_ACK":
                break
            if m.seq == bad_seq:
                send_item(vehicle, m.seq, bad, frame)
            else:
                send_item(vehicle, m.seq, items[m.seq])
        assert m.type == code, (bad, m.type)
    assert vehicle.proc.poll() is None
    vehicle.conn.mav.mission_request_list_send(1, 1, 0)
    count = vehicle.recv("MISSION_COUNT")
    assert count.count == (1 if vehicle.family == "arducopter" else 0)      # nothing half-uploaded was kept


def test_commands_modes_and_params(vehicle):
    c = vehicle.conn
    # parameters: list, read, set
    c.mav.param_request_list_send(1, 1)
    values = {}
    total = None
    deadline = time.monotonic() + 10
    while (total is None or len(values) < total) and time.monotonic() < deadline:
        m = vehicle.recv("PARAM_VALUE", timeout=2)
        assert m is not None
        total = m.param_count
        values[m.param_id] = m.param_value
    assert total and len(values) == total
    name = "WPNAV_SPEED" if vehicle.family == "arducopter" else "MPC_XY_CRUISE"
    assert name in values
    c.mav.param_set_send(1, 1, name.encode(), values[name] * 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
    m = vehicle.recv("PARAM_VALUE", cond=lambda m: m.param_id == name)
    assert m.param_value == pytest.approx(values[name] * 0.5)
    c.mav.param_request_read_send(1, 1, name.encode(), -1)
    assert vehicle.recv("PARAM_VALUE", cond=lambda m: m.param_id == name).param_value == pytest.approx(values[name] * 0.5)

    # modes: DO_SET_MODE in the family's encoding
    if vehicle.family == "arducopter":
        c.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)   # GUIDED
        want = lambda hb: hb.custom_mode == 4
    else:
        c.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)   # AUTO.LOITER
        want = lambda hb: hb.custom_mode == (4 << 16 | 3 << 24)
    ack = vehicle.recv("COMMAND_ACK", cond=lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.recv("HEARTBEAT", timeout=5, cond=want) is not None

    # an unknown command is refused, not fatal
    c.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
    assert vehicle.recv("COMMAND_ACK", cond=lambda m: m.command == 31000).result == mavlink.MAV_RESULT_UNSUPPORTED

    # SET_MESSAGE_INTERVAL raises SERVO_OUTPUT_RAW to 50 Hz (the PX4-like one streams it at 1 Hz until asked)
    c.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 36, 20000, 0, 0, 0, 0, 0)
    assert vehicle.recv("COMMAND_ACK", cond=lambda m: m.command == 511).result == mavlink.MAV_RESULT_ACCEPTED
    # REQUEST_MESSAGE: AUTOPILOT_VERSION
    c.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    assert vehicle.recv("AUTOPILOT_VERSION") is not None


def test_servo_rate_follows_set_message_interval():
    v = Vehicle("px4")
    try:
        def rate(seconds=1.0):
            n, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < seconds:
                if v.conn.recv_match(type="SERVO_OUTPUT_RAW", blocking=True, timeout=0.1):
                    n += 1
            return n / seconds
        slow = rate()
        v.conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 36, 20000, 0, 0, 0, 0, 0)
        fast = rate()
        assert slow <= 3 and fast >= 30, (slow, fast)
    finally:
        v.close()


def test_hostile_packets_are_ignored_and_sigterm_is_clean():
    v = Vehicle("arducopter")
    try:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # garbage, a truncated frame, a frame with a bad CRC, a huge datagram
        vehicle_addr = v.address
        good = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 255, 190))
        for junk in (b"\x00" * 50, os.urandom(300), good[:7], good[:-2] + b"\xff\xff", b"\xfd" * 2000):
            s.sendto(junk, vehicle_addr)
        # a MISSION_ITEM_INT with NaN/inf values outside any upload
        v.conn.mav.send(mavlink.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, float("nan"), 0, 0, 0, 0, 0,
                                                                 float("inf"), 0))
        time.sleep(0.5)
        assert v.proc.poll() is None
        v.conn.mav.param_request_read_send(1, 1, b"", 0)
        assert v.recv("PARAM_VALUE", timeout=5) is not None          # still answering
        os.killpg(v.proc.pid, signal.SIGTERM)
        assert v.proc.wait(10) == 0
        err = v.proc.stderr.read().decode()
        assert "bad_packets=" in err and "bad_packets=0 " not in err
    finally:
        v.close()


def test_batched_telemetry_keeps_order_and_datagram_size():
    """Broadcast frames wait for flush() (one datagram, at most MAX_DATAGRAM bytes); a reply sends them first."""
    from aircraft.geo import Home
    from sitl.mavlink.family import FAMILIES
    from sitl.process import make_stack
    from sitl.mavlink.server import MAX_DATAGRAM, MavlinkServer
    from sitl.mavlink.telemetry import Telemetry

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    home = Home(*HOME)
    family = FAMILIES["px4"]
    server = MavlinkServer(family, make_stack(family, home, 0), home, Telemetry(), bind=("127.0.0.1", 0),
                           gcs=gcs.getsockname())
    rx = mavlink.MAVLink(None, 255, 190)

    def datagram() -> list[str]:
        return [m.get_type() for m in rx.parse_buffer(gcs.recv(65536))]

    def pending() -> bool:
        gcs.setblocking(False)
        try:
            gcs.recv(65536)
            return True
        except BlockingIOError:
            return False
        finally:
            gcs.settimeout(2.0)

    try:
        for i in range(3):
            server.send(mavlink.MAVLink_statustext_message(6, f"frame {i}".encode()))
        assert not pending()                         # batched, nothing sent yet
        server.send(mavlink.MAVLink_command_ack_message(512, 0, 0, 0, 255, 190), gcs.getsockname())
        assert datagram() == ["STATUSTEXT"] * 3      # what was batched goes first, as one datagram
        assert datagram() == ["COMMAND_ACK"]         # then the reply
        big = mavlink.MAVLink_statustext_message(6, b"x" * 50)
        n = 3 * MAX_DATAGRAM // len(big.pack(mavlink.MAVLink(None, 1, 1)))
        for _ in range(n):
            server.send(big)
        server.flush()
        sizes, frames = [], 0
        while frames < n:
            data = gcs.recv(65536)
            sizes.append(len(data))
            frames += len(rx.parse_buffer(data))
        assert frames == n and len(sizes) >= 3 and max(sizes) <= MAX_DATAGRAM, sizes
        assert server.stats.tx == 3 + 1 + n and server.stats.datagrams == 2 + len(sizes)
    finally:
        server.close()
        gcs.close()
