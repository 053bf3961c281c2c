"""The physics bridge (`cpsdiff physics`) against scripted fake autopilots, and the built-ins flying through it.

* the per-family servo / actuator -> motor mapping, table and physics (which way each channel
  rolls, pitches and yaws the airframe), for both links;
* ardupilot-json: a frame_count restart resets physics; a duplicated frame is answered with the
  last state and not stepped; compact JSON that SITL's strstr parser reads right;
* px4-hil: lockstep (one step per answered batch, however many answers), a new connection resets
  physics, strictly increasing HIL_SENSOR time, the start-up phase runs free until the first answer;
* a silent autopilot: the bridge reports it, ends when told (SIGTERM, --silent-exit) and never
  hangs; through harness.flying.run.fly_one a frozen (SIGSTOP) built-in behind a bridge ends `stuck`;
* must-show: the ArduCopter-like built-in flies Fig. 3's horizontal mission through ardupilot-json
  and the PX4-like through px4-hil, each within 2 % of its in-process-physics consumption.
"""
from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from aircraft import links
from aircraft.physics import BridgeOptions, Stopper
from aircraft.links.ardupilot_json import (JsonServer, decode_servo, encode_servo, encode_state, parse_reply,
                                           port_for as json_port)
from aircraft.links.px4_hil import CLOCK_START_US, FIELDS_ALL, HilServer, port_for as hil_port
from harness.config import load_scenario
from harness.flying.launch import InstancePool, parse_spec
from harness.model import Input, Status
from harness.flying.run import RunOptions, fly_one
from harness.flying.watchdog import Budgets

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG3 = load_scenario(os.path.join(ROOT, "scenarios", "fig3.yaml"))
SMOKE = load_scenario(os.path.join(ROOT, "scenarios", "smoke.yaml"))
POOL = InstancePool(start=400, count=40)
RATE = 400.0
DT = 1.0 / RATE
# expected sign of (p, q, r) when one canonical motor runs faster than the others (FRD body axes):
# the lifted corner rolls / pitches away from it; a CCW propeller's drag yaws the airframe clockwise (r > 0)
EFFECT = {0: (-1, +1, +1),   # front-right CCW
          1: (+1, -1, +1),   # rear-left CCW
          2: (+1, +1, -1),   # front-left CW
          3: (-1, -1, -1)}   # rear-right CW


def _sign(x: float) -> int:
    return 1 if x > 0 else -1


# ---------------------------------------------------------------------- mapping tables
def test_mapping_tables_are_explicit_and_round_trip():
    assert links.ARDUPILOT_CHANNEL_OF_MOTOR == (0, 1, 2, 3)   # M1..M4 on SERVO1..4
    assert links.PX4_CHANNEL_OF_MOTOR == (0, 1, 2, 3)         # outputs 0..3
    m = (0.0, 0.25, 0.5, 1.0)
    pwm = links.pwm_from_motors(m)
    assert pwm[:4] == [1000, 1250, 1500, 2000] and pwm[4:] == [0] * 12
    assert links.motors_from_pwm(pwm) == m
    assert links.motors_from_pwm([0, 900, 2100, 1500]) == (0.0, 0.0, 1.0, 0.5)   # 0 = unused = off; clipped
    ctl = links.controls_from_motors(m)
    assert ctl[:4] == list(m) and len(ctl) == 16
    assert links.motors_from_controls(ctl) == m
    assert links.motors_from_controls(ctl, armed=False) == (0.0, 0.0, 0.0, 0.0)
    assert links.motors_from_controls([float("nan"), -1.0, 2.0, 0.3] + [0.0] * 12) == (0.0, 0.0, 1.0, 0.3)


def _json_server(**kw) -> JsonServer:
    return JsonServer(BridgeOptions(port=0, rate_hz=kw.pop("rate_hz", RATE), **kw))


def _fly_json(srv: JsonServer, kick: int | None, addr=("127.0.0.1", 9)) -> dict:
    """Frame 0, 1.5 s at PWM 1600 (airborne), then 0.1 s with channel `kick` 150 us higher."""
    fc = 0
    srv.handle(encode_servo(400, fc, [0] * 16), addr)
    reply = None
    for i in range(640):
        fc += 1
        pwm = [1600] * 4
        if kick is not None and i >= 600:
            pwm[kick] += 150
        reply = srv.handle(encode_servo(400, fc, pwm), addr)
    return json.loads(reply)


def test_ardupilot_channels_drive_the_right_motors():
    srv = _json_server()
    try:
        base = _fly_json(srv, None)["imu"]["gyro"]
        for ch, motor in enumerate(links.ARDUPILOT_CHANNEL_OF_MOTOR):
            gyro = _fly_json(srv, ch)["imu"]["gyro"]
            got = tuple(_sign(g - b) for g, b in zip(gyro, base))
            assert got == EFFECT[motor], f"SERVO{ch + 1} ({links.MOTOR_NAMES[motor]}): {got}"
    finally:
        srv.close()


# ---------------------------------------------------------------------- ardupilot-json wire
def test_json_reply_is_compact_and_in_an_order_sitl_reads():
    srv = _json_server()
    try:
        out = srv.handle(encode_servo(400, 0, [1000] * 4), ("127.0.0.1", 9))
    finally:
        srv.close()
    assert out.startswith(b"\n{") and out.endswith(b"}\n")
    text = out.decode()
    assert ": " not in text and ", " not in text
    d = parse_reply(out)
    assert d["timestamp"] == 0.0 and d["on_ground"] == 1
    assert d["imu"]["accel_body"][2] == pytest.approx(-9.81, abs=0.05)
    for key in ("timestamp", "gyro", "accel_body", "position", "quaternion", "velocity", "battery"):
        assert key in d or key in d["imu"]
    # SITL finds keys with strstr: the first "velocity" must be the vehicle's velocity
    assert text.index('"velocity"') < text.index('"velocity_wind"')
    assert "no_time_sync" not in text
    assert b'"no_time_sync":1' in encode_state(srv.core.state, 12.0, 0.0, no_time_sync=True)


@pytest.mark.parametrize("numbers", ["exact", "float32"])
def test_a_resting_vehicle_is_held_without_jsbsim_and_flies_as_if_just_reset(numbers):
    """--rest hold: until a motor runs, frames advance the clock and are answered with the resting state
    (the encoder's own bytes), JSBSim is not stepped; the flight after it is the one a fresh vehicle flies."""
    from aircraft.wind import Wind
    wind = Wind(60.0, 6.0, None)
    held = _json_server(json_numbers=numbers, wind=wind, rate_hz=800.0)
    fresh = _json_server(json_numbers=numbers, wind=wind, rate_hz=800.0)
    stepped = _json_server(json_numbers=numbers, wind=wind, rate_hz=800.0, rest="step")
    addr = ("127.0.0.1", 9)
    try:
        for srv in (held, fresh, stepped):
            srv.handle(encode_servo(800, 0, [1000] * 4), addr)
        sim0 = held.core.vehicle.fdm.get_sim_time()
        for fc in range(1, 801):                     # 1 s of boot, motors off (PWM 1000 and unused 0)
            out = held.handle(encode_servo(800, fc, [1000, 1000, 0, 1000]), addr)
            stepped.handle(encode_servo(800, fc, [1000, 1000, 0, 1000]), addr)
            v = held.core.vehicle
            assert out == held.encoder.encode(v.state, v.battery_voltage_v, v.battery_current_a)
        assert held.core.vehicle.fdm.get_sim_time() == sim0           # JSBSim never ran
        assert held.core.rested == 800 and held.core.vehicle.time_s == 800 / 800.0
        assert stepped.core.rested == 0 and stepped.core.vehicle.fdm.get_sim_time() > sim0
        assert json.loads(out)["timestamp"] == 1.0
        # the motors start: the held vehicle flies exactly as the fresh one, 1 s later on its clock
        for k in range(1, 801):
            pwm = [1650 + k % 7, 1660, 1640 + k % 3, 1655]
            a = held.handle(encode_servo(800, 800 + k, pwm), addr)
            b = fresh.handle(encode_servo(800, k, pwm), addr)
            ja, jb = json.loads(a), json.loads(b)
            assert ja["timestamp"] == pytest.approx(jb["timestamp"] + 1.0, abs=1e-12)
            ja.pop("timestamp"), jb.pop("timestamp")
            assert ja == jb, k
        assert held.core.rested == 800 and not held.core.resting
        assert json.loads(a)["position"][2] < -0.3                   # airborne
        # a restart holds again
        held.handle(encode_servo(800, 0, [1000] * 4), addr)
        held.handle(encode_servo(800, 1, [1000] * 4), addr)
        assert held.core.resting and held.core.rested == 801
    finally:
        for srv in (held, fresh, stepped):
            srv.close()


def test_rest_option_of_a_spec_reaches_the_bridge_and_a_bad_one_is_one_line():
    from harness.errors import InputError
    from harness.families.base import bridge_command
    from aircraft.geo import Home
    home = Home(40.0, -86.0, 180.0)
    assert "--rest" not in bridge_command("ardupilot-json", 3, home, None)
    cmd = bridge_command("px4-hil", 3, home, None, rest="step")
    assert cmd[cmd.index("--rest") + 1] == "step"
    fake = os.path.join(ROOT, "tests", "fake_px4")      # any path: the option is refused before the target
    with pytest.raises(InputError) as e:
        parse_spec(f"arducopter:{fake}?rest=maybe", where="--a")
    assert str(e.value).startswith("--a: rest='maybe': expected hold") and "\n" not in str(e.value)
    from aircraft.physics import PhysicsCore
    with pytest.raises(ValueError, match="rest='maybe'"):
        PhysicsCore(home, rest="maybe")


def test_json_pipelined_mode_is_lockstep_shifted_by_one_frame():
    """--pipeline answers frame N with the step of frame N-1's PWM (stepped after answering N-1)."""
    lock, piped = _json_server(), _json_server(pipeline=True)
    addr = ("127.0.0.1", 9)
    try:
        pwm = [[1000 + 7 * k] * 4 for k in range(120)]
        lock.handle(encode_servo(400, 0, [1000] * 4), addr)
        piped.handle(encode_servo(400, 0, pwm[0]), addr)
        piped.after_send()
        for k in range(1, 120):
            a = lock.handle(encode_servo(400, k, pwm[k - 1]), addr)
            b = piped.handle(encode_servo(400, k, pwm[k]), addr)
            assert a == b, k
            assert piped.handle(encode_servo(400, k, pwm[k]), addr) == b      # duplicate: same answer
            piped.after_send()
        assert piped.core.steps == 120 and lock.core.steps == 119
    finally:
        lock.close()
        piped.close()


def test_servo_packet_formats():
    p16 = encode_servo(400, 7, [1500] * 4)
    assert len(p16) == 40 and decode_servo(p16) == (400, 7, tuple([1500] * 4 + [0] * 12))
    p32 = encode_servo(1200, 8, [1100] * 20)
    assert len(p32) == 72 and decode_servo(p32)[:2] == (1200, 8)
    assert decode_servo(b"\x00" * 40) is None and decode_servo(b"junk") is None


# ---------------------------------------------------------------------- fast encoders = the reference bytes
def _flight_states(rate_hz: float, steps: int, seed: int = 1):
    """VehicleStates of a JSBSim flight: rest, a climb, random motor commands (every field moves)."""
    import random

    from aircraft.geo import Home
    from aircraft.vehicle import Vehicle
    from aircraft.wind import Gust, Wind

    v = Vehicle(Home(40.4222, -86.9322, 180.0), rate_hz=rate_hz,
                wind=Wind(250.0, 3.0, Gust(300.0, 4.0, 1.0, 0.2)))
    rnd = random.Random(seed)
    out = [v.state]
    for i in range(steps):
        m = (0.0,) * 4 if i < steps // 10 else tuple(rnd.uniform(0.45, 0.75) for _ in range(4))
        out.append(v.step(m))
    return v, out


def test_motor_conversions_give_the_values_of_the_table_formula():
    """motors_from_pwm / motors_from_controls written out: the values of min(1, max(0, x)), sign of zero too."""
    import math
    import random

    def unit(x):
        return min(1.0, max(0.0, x))

    rnd = random.Random(3)
    for _ in range(5000):
        pwm = [rnd.choice([0, 1, 999, 1000, 1001, 1500, 2000, 2001, 65535, rnd.randint(0, 3000)])
               for _ in range(rnd.choice([4, 16, 32]))]
        want = tuple(0.0 if pwm[c] <= 0 else unit((pwm[c] - 1000) / 1000.0) for c in links.ARDUPILOT_CHANNEL_OF_MOTOR)
        got = links.motors_from_pwm(pwm)
        assert [(x, math.copysign(1, x)) for x in got] == [(x, math.copysign(1, x)) for x in want], pwm
        ctl = [rnd.choice([math.nan, -0.0, 0.0, 1.0, -1.0, 2.0, 1e-45, rnd.uniform(-0.2, 1.2)]) for _ in range(16)]
        want = tuple(unit(ctl[c]) for c in links.PX4_CHANNEL_OF_MOTOR)
        got = links.motors_from_controls(ctl)
        assert [(x, math.copysign(1, x)) for x in got] == [(x, math.copysign(1, x)) for x in want], ctl


def test_frame_packer_gives_pymavlink_bytes():
    import random

    from aircraft.links.mavlink_frames import FramePacker

    rnd = random.Random(4)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=51)

    def value(fmt: str):
        if fmt in "fd":
            return rnd.choice([0.0, -0.0, rnd.uniform(-1e4, 1e4), rnd.uniform(-1, 1)])
        bits = {"B": 8, "b": 8, "H": 16, "h": 16, "I": 32, "i": 32, "Q": 64, "q": 64}[fmt]
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if fmt.islower() else (0, (1 << bits) - 1)
        return rnd.choice([0, lo, hi, rnd.randint(lo, hi)])

    for cls in (mavlink.MAVLink_hil_sensor_message, mavlink.MAVLink_hil_gps_message,
                mavlink.MAVLink_hil_state_quaternion_message, mavlink.MAVLink_battery_status_message,
                mavlink.MAVLink_extended_sys_state_message, mavlink.MAVLink_hil_actuator_controls_message,
                mavlink.MAVLink_command_long_message):
        packer = FramePacker(cls, 1, 51)
        fmts = [c for c in cls.unpacker.format.lstrip("<") if not c.isdigit()]
        counts = [int(n) if n else 1 for n in __import__("re").findall(r"(\d*)[a-zA-Z]", cls.unpacker.format)]
        for trial in range(300):
            wire = [[value(f) for _ in range(n)] if (n > 1) else value(f) for f, n in zip(fmts, counts)]
            if trial % 3 == 0:                           # trailing zeros are cut from the payload
                wire = [[0] * len(w) if isinstance(w, list) else 0 for w in wire]
                wire[0] = value(fmts[0]) if trial % 2 else wire[0]
            by_name = dict(zip(packer.wire, wire))
            ref = cls(*[by_name[n] for n in cls.fieldnames]).pack(mav)
            flat = [x for w in wire for x in (w if isinstance(w, list) else [w])]
            assert packer.pack(*flat) == ref, (cls.msgname, wire)


def test_hil_batches_are_the_pymavlink_reference_bytes():
    """Every batch of a flight (GPS fixes, HIL_STATE_QUATERNION at 200 Hz, the built-ins' extensions)."""
    from aircraft.links.reference import pymavlink_batch

    fast = HilServer(BridgeOptions(link="px4-hil", port=0, rate_hz=250.0, seed=3))
    ref = HilServer(BridgeOptions(link="px4-hil", port=0, rate_hz=250.0, seed=3))
    try:
        for srv in (fast, ref):
            srv.intervals.set(115, 5000)
            srv.intervals.set(147, 4000)
            srv.intervals.set(245, 20000)
        _, states = _flight_states(250.0, 1500)
        for i, s in enumerate(states):
            assert fast.batch(s) == pymavlink_batch(ref, s), i
        assert fast.batches == ref.batches == len(states) and fast.last_batch_us == ref.last_batch_us
    finally:
        fast.close()
        ref.close()


def test_mav_stream_decodes_what_pymavlink_decodes():
    """Random frames (ours, others, garbage, corrupted, MAVLink 1) cut at random points."""
    import random

    from aircraft.links.px4_hil import MavStream

    rnd = random.Random(6)
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    classes = (mavlink.MAVLink_hil_actuator_controls_message, mavlink.MAVLink_command_long_message)
    stream, want = b"", []
    for _ in range(400):
        k = rnd.randrange(5)
        if k == 0:
            m = mavlink.MAVLink_hil_actuator_controls_message(rnd.randrange(1 << 40), [rnd.uniform(-1, 1)] * 16,
                                                              rnd.choice([1, 129]), 1)
            stream += m.pack(tx, force_mavlink1=rnd.random() < 0.2)
            want.append(("HIL_ACTUATOR_CONTROLS", m.time_usec, tuple(mavlink.struct.unpack("<16f", mavlink.struct.pack(
                "<16f", *m.controls))), m.mode))
        elif k == 1:
            m = mavlink.MAVLink_command_long_message(1, 1, 511, 0, 115, rnd.randrange(1, 9999), 0, 0, 0, 0, 0)
            stream += m.pack(tx)
            want.append(("COMMAND_LONG", m.command, float(m.param2)))
        elif k == 2:
            stream += mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 6).pack(tx)
        elif k == 3:
            stream += bytes(rnd.randrange(1, 250) for _ in range(rnd.randrange(12)))
        else:
            bad = bytearray(mavlink.MAVLink_hil_actuator_controls_message(5, [0.0] * 16, 1, 0).pack(tx))
            bad[rnd.randrange(2, len(bad))] ^= 0x5A
            stream += bytes(bad)
    rx = MavStream(classes)
    got, pos = [], 0
    while pos < len(stream):
        n = rnd.randrange(1, 120)
        for name, m in rx.feed(stream[pos:pos + n]):
            got.append((name, m.time_usec, m.controls, m.mode) if name == "HIL_ACTUATOR_CONTROLS"
                       else (name, m.command, m.param2))
        pos += n
    assert got == want and rx.bad >= 1


def _glibc():
    import ctypes
    import ctypes.util

    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.atof.restype = ctypes.c_double
    libc.atof.argtypes = [ctypes.c_char_p]
    return libc


def _sitl_reads(libc, line: bytes) -> dict:
    """What ArduPilot SITL's parse_sensors (SIM_JSON.cpp, the shared build) stores from a reply, as bits."""
    import ctypes
    import struct

    text = line.strip(b"\n")
    out = {}
    for section, key, kind in (("", "timestamp", "double"), ("imu", "gyro", "3f"), ("imu", "accel_body", "3f"),
                               ("", "position", "3d"), ("", "quaternion", "4f"), ("", "velocity", "3f"),
                               ("", "velocity_wind", "3f"), ("battery", "voltage", "float"),
                               ("battery", "current", "float")):
        p = text.find(section.encode()) + len(section) + 1 if section else 1    # strstr(json, ""): the start
        p = text.find(key.encode(), p) + len(key) + 2
        arg = text[p:]
        if kind == "double":
            out[key] = struct.pack("<d", libc.atof(arg))
        elif kind == "float":
            out[key] = struct.pack("<f", ctypes.c_float(libc.atof(arg)).value)     # (float) of a double
        else:
            n, t = int(kind[0]), ctypes.c_float if kind[1] == "f" else ctypes.c_double
            vals = [t() for _ in range(n)]
            fmt = ("[" + ", ".join(["%f" if t is ctypes.c_float else "%lf"] * n) + "]").encode()
            assert libc.sscanf(arg, fmt, *[ctypes.byref(x) for x in vals]) == n, (key, arg[:80])
            out[key] = struct.pack("<%d%s" % (n, "f" if t is ctypes.c_float else "d"), *[x.value for x in vals])
    return out


def test_json_reply_parts_and_float32_safety_check():
    """The three-part reply is encode_state's format; the message-wide safety check is float32_safe per value."""
    import math
    import random

    from aircraft.links import ardupilot_json as J

    assert J._HEAD + J._MID + J._TAIL == J._STATE
    rnd = random.Random(7)
    tie = 1.0 + 2.0 ** -24
    edges = [0.0, -0.0, tie, -tie, math.nextafter(tie, 2.0), 2.0 ** -126, math.nextafter(2.0 ** -126, 0.0),
             2.0 ** -126 - 2.0 ** -150, 2.0 ** -150, 1e-40, 5e-324, 3.4e38, 1.0, 12.6]

    def value() -> float:
        k = rnd.random()
        if k < 0.1:
            return rnd.choice(edges)
        if k < 0.15:                                   # an exact float32 rounding tie, any exponent
            return ((rnd.getrandbits(23) | 1 << 23) + 0.5) * 2.0 ** rnd.randint(-140, 100) * rnd.choice((1, -1))
        return rnd.uniform(-1, 1) * 10.0 ** rnd.randint(-45, 38)

    unsafe = 0
    for _ in range(20000):
        f = tuple(value() for _ in range(rnd.choice((1, 2, 18))))
        f = (f * 18)[:18]
        try:
            J._F18.pack(*f)
        except OverflowError:                          # the encoder writes those exact before checking
            continue
        want = all(J.float32_safe(x) for x in f)
        assert J._all_float32_safe(f, J._D18.pack(*f)) == want, f
        unsafe += not want
    assert unsafe > 1000


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's strtof is the one ArduPilot SITL uses")
def test_float32_safe_values_read_back_as_their_float32():
    """For every value float32_safe accepts, glibc's strtof of its 17-digit text is its float32 (and ties are refused)."""
    import ctypes
    import math
    import random
    import struct

    from aircraft.links.ardupilot_json import float32_safe

    libc = _glibc()
    libc.strtof.restype = ctypes.c_float
    libc.strtof.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
    rnd = random.Random(8)
    refused = 0
    for i in range(60000):
        if i % 3 == 0:                                 # ties and their neighbours
            x = ((rnd.getrandbits(23) | 1 << 23) + 0.5) * 2.0 ** rnd.randint(-149, 104)
            x = (x, math.nextafter(x, math.inf), math.nextafter(x, 0.0))[i % 9 // 3]
        else:
            x = rnd.uniform(-1, 1) * 2.0 ** rnd.randint(-160, 127)
        if not float32_safe(x):
            refused += 1
            continue
        f32 = struct.unpack("<f", struct.pack("<f", x))[0]
        assert struct.pack("<f", libc.strtof(b"%.17g" % x, None)) == struct.pack("<f", f32), x
        assert struct.pack("<f", libc.strtof(b"%.9g" % f32, None)) == struct.pack("<f", f32), x
    assert refused > 10000


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's parser is the one ArduPilot SITL uses")
def test_json_float32_numbers_are_read_by_sitl_as_the_exact_ones():
    """float32 replies: glibc's sscanf/atof (what SIM_JSON.cpp calls) store the same bits as from the exact text."""
    import math
    import struct

    from aircraft.links.ardupilot_json import ReplyEncoder
    from aircraft.vehicle import VehicleState

    libc = _glibc()
    exact, short = ReplyEncoder("exact"), ReplyEncoder("float32")
    v, states = _flight_states(800.0, 2000)
    cases = [(s, v.battery_voltage_v, 0.37 * i) for i, s in enumerate(states)]
    # edge values: float32 rounding ties and their neighbours, subnormals, beyond float32, signed zero, nan
    tie = 1.0 + 2.0 ** -24
    edges = [tie, -tie, math.nextafter(tie, 2.0), math.nextafter(tie, 0.0), 1.5 * 2.0 ** -149, 2.0 ** -150,
             1e-40, 1e-50, 5e-324, 3.4028234663852886e38, 3.4028235677973366e38, -0.0, 0.0, math.nan,
             math.inf, 0.1, 1.0 / 3.0, 12.6, 9.80665, struct.unpack("<d", struct.pack("<Q", 0x3FF0000010000000))[0]]
    s0 = states[-1]
    for k, x in enumerate(edges):
        fields = dict(gyro=(x, s0.gyro[1], -x), accel_body=(s0.accel_body[0], x, s0.accel_body[2]),
                      quat=(s0.quat[0], x, s0.quat[2], s0.quat[3]), vel_ned=(x, x, s0.vel_ned[2]),
                      wind_ned=(0.0, x, 0.0))
        st = VehicleState(**{f: getattr(s0, f) for f in VehicleState.__slots__ if f not in fields}, **fields)
        cases.append((st, x if k % 2 else 12.6, x))
    shorter = 0
    for st, volts, amps in cases:
        a, b = exact.encode(st, volts, amps), short.encode(st, volts, amps)
        assert a == encode_state(st, volts, amps)
        assert _sitl_reads(libc, b) == _sitl_reads(libc, a), (a, b)
        shorter += len(b) < len(a)
    assert shorter > 0.95 * len(cases) and 0 < short.exact_fallbacks < len(edges) + 10


def test_the_c_float32_reply_is_the_python_one_byte_for_byte():
    """aircraft/links/_json32.c (built by `make setup`) writes the Python encoder's bytes, or leaves the message
    to it: flown states, random values of every magnitude, ties, subnormals, beyond float32, nan, inf, -0.0."""
    import math
    import random

    from aircraft.links import ardupilot_json as J
    from aircraft.vehicle import VehicleState

    if J._json32 is None:
        pytest.skip("the C module was not built (no C compiler at make setup); .ci/run requires it")
    v, states = _flight_states(800.0, 3000, seed=4)
    rnd = random.Random(11)
    tie = 1.0 + 2.0 ** -24
    edges = [0.0, -0.0, tie, -tie, math.nextafter(tie, 2.0), 2.0 ** -126, math.nextafter(2.0 ** -126, 0.0),
             2.0 ** -150, 1e-40, 5e-324, 3.4028234663852886e38, 3.4028235677973366e38, 1e39, math.nan, math.inf,
             -math.inf, 1.0, 12.6, 1.0 / 3.0, 1e300, -1e-310]

    def value() -> float:
        k = rnd.random()
        if k < 0.05:
            return rnd.choice(edges)
        if k < 0.08:
            return ((rnd.getrandbits(23) | 1 << 23) + 0.5) * 2.0 ** rnd.randint(-140, 100) * rnd.choice((1, -1))
        return rnd.uniform(-1, 1) * 10.0 ** rnd.randint(-45, 38)

    cases = [(s, v.battery_voltage_v, 0.37 * i) for i, s in enumerate(states)]
    s0 = states[-1]
    for _ in range(4000):
        fields = dict(time_s=abs(value()) if rnd.random() < 0.9 else value(),
                      gyro=(value(), s0.gyro[1], value()), accel_body=(s0.accel_body[0], value(), s0.accel_body[2]),
                      pos_ned=(s0.pos_ned[0], value() if rnd.random() < 0.2 else 3.0, s0.pos_ned[2]),
                      quat=(s0.quat[0], value(), s0.quat[2], s0.quat[3]), vel_ned=(value(), s0.vel_ned[1], value()),
                      wind_ned=(0.0, value() if rnd.random() < 0.3 else 2.5, 0.0), on_ground=rnd.random() < 0.5)
        st = VehicleState(**{f: getattr(s0, f) for f in VehicleState.__slots__ if f not in fields}, **fields)
        cases.append((st, value() if rnd.random() < 0.2 else 12.6, value()))
    listed = VehicleState(**{f: getattr(s0, f) for f in VehicleState.__slots__ if f != "gyro"}, gyro=list(s0.gyro))
    cases += [(listed, 12.6, 3.0), (s0, 12, 3.0)]             # not tuples of floats: the Python encoder's
    for no_time_sync in (False, True):
        c = J.ReplyEncoder("float32", no_time_sync, compiled=True)
        py = J.ReplyEncoder("float32", no_time_sync, compiled=False)
        assert c.compiled and not py.compiled
        for st, volts, amps in cases:
            assert c.encode(st, volts, amps) == py.encode(st, volts, amps), (st, volts, amps)
        assert c.exact_fallbacks == py.exact_fallbacks > 500


def test_the_c_servo_packet_reader_is_the_python_one():
    """servo_reader() in C against decode_servo + motors_from_pwm: 16 and 32 channels, pwm 0 (unused), below
    1000, above 2000, every frame_rate and frame_count width; anything else (bad magic, length) is None."""
    import random

    from aircraft.links import ardupilot_json as J

    if J._json32 is None:
        pytest.skip("the C module was not built (no C compiler at make setup); .ci/run requires it")
    c, py = J.servo_reader(compiled=True), J.servo_reader(compiled=False)
    assert c is not py and py is J.servo_motors
    rnd = random.Random(9)
    packets = [b"", b"\x1aH", bytes(40), bytes(72), J.encode_servo(800, 3, [1500] * 4)[:-1] + b"\x00\x00"]
    for _ in range(3000):
        n = rnd.choice((4, 8, 16, 20, 32))
        pwm = [rnd.choice((0, rnd.randint(1, 999), rnd.randint(1000, 2000), rnd.randint(2001, 65535))) for _ in range(n)]
        packets.append(J.encode_servo(rnd.randint(0, 65535), rnd.getrandbits(32), pwm))
    packets += [p[:-2] for p in packets[-50:]] + [b"\x00" + p[1:] for p in packets[-50:]]
    decoded = 0
    for p in packets:
        a, b = c(p), py(p)
        assert a == b and repr(a) == repr(b), p
        decoded += a is not None
    assert decoded >= 3000


def test_the_c_nine_digit_numbers_are_python_s_text():
    """_json32's own %.9g writer against Python's '%.9g' on float32 values: random bit patterns of every
    exponent, decimal ties (rounded to even), the neighbours of powers of ten (where the exponent or
    the notation changes, and where rounding carries into a new digit), -0.0; outside its range None."""
    import random
    import struct

    from aircraft.links import ardupilot_json as J

    if J._json32 is None:
        pytest.skip("the C module was not built (no C compiler at make setup); .ci/run requires it")
    f32 = struct.Struct("<f")

    def as_f32(bits: int) -> float:
        return f32.unpack(struct.pack("<I", bits))[0]

    def near(x: float) -> list[float]:
        b = struct.unpack("<I", f32.pack(x))[0]
        return [as_f32(b + k) for k in range(-3, 4)]

    rnd = random.Random(5)
    values = [0.0, -0.0, 0.5, 1.0, 100.0, 123456792.0, 1e-4, 1e-5, 9.5367431640625e-07]
    values += [x for k in range(-22, 22) for x in near(10.0 ** k) + near(-(10.0 ** k)) + near(9.9999999 * 10.0 ** k)]
    values += [as_f32(rnd.getrandbits(32)) for _ in range(60000)]
    # m / 512 in [1, 10), m odd: ten significant digits ending in 5, a tie at nine (1.001953125 -> 1.00195312)
    ties = [m / 512.0 for m in range(513, 5120, 2)]
    values += ties + [-x * 2.0 ** 10 for x in ties]
    values = [f32.unpack(f32.pack(x))[0] for x in values]  # all float32 values (the reply's nine-digit numbers)
    assert b"%.9g" % ties[0] == b"1.00195312" and b"%.9g" % ties[2] == b"1.00976562"
    written = 0
    for x in values:
        if x != x or x in (float("inf"), float("-inf")) or (x != 0.0 and abs(x) < 2.0 ** -126):
            continue                                      # never formatted here: the Python encoder's
        got = J._json32.format9(x)
        if 1e-23 < abs(x) < 1e22 or x == 0.0:
            assert got == b"%.9g" % x, (x.hex(), got)
            written += 1
        else:
            assert got is None or got == b"%.9g" % x, x.hex()
    assert written > 40000


# ---------------------------------------------------------------------- fake autopilots vs the bridge process
def _start_bridge(link: str, instance: int, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "aircraft.bridge", "--link", link, "--instance", str(instance),
           "--rate", str(RATE), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _end(p: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 5.0) -> tuple[int, str, str]:
    if p.poll() is None:
        os.killpg(p.pid, sig)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        pytest.fail("bridge did not end after SIGTERM")
    return p.returncode, out.decode(), err.decode()


class FakeArduPilot:
    """A scripted ArduPilot SITL: servo packets to the bridge, one reply awaited per packet."""

    def __init__(self, instance: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", json_port(instance))

    def frame(self, count: int, pwm, rate: int = 400, timeout: float = 10.0) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            self.sock.sendto(encode_servo(rate, count, pwm), self.target)
            r, _, _ = select.select([self.sock], [], [], 0.1)
            if r:
                try:
                    return parse_reply(self.sock.recv(65536))
                except ConnectionRefusedError:      # the bridge was not listening yet
                    pass
            if time.monotonic() > deadline:
                raise AssertionError(f"no reply to frame {count}")

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def json_bridge():
    inst = POOL.take()
    p = _start_bridge("ardupilot-json", inst)
    ap = FakeArduPilot(inst)
    yield p, ap
    ap.close()
    _end(p)


def test_json_frame_count_restart_resets_physics(json_bridge):
    _, ap = json_bridge
    first = ap.frame(0, [1000] * 4)
    assert first["timestamp"] == 0.0
    rest_down = first["position"][2]
    r = None
    for fc in range(1, 401):                    # 1 s at full throttle: well off the ground
        r = ap.frame(fc, [2000] * 4)
    assert r["timestamp"] == pytest.approx(400 * DT)
    assert r["position"][2] < rest_down - 2.0 and r["on_ground"] == 0
    again = ap.frame(0, [1000] * 4)             # SITL restarted: frame_count back to 0
    assert again["timestamp"] == 0.0
    assert again["position"] == first["position"] and again["velocity"] == first["velocity"]
    nxt = ap.frame(1, [1000] * 4)
    assert nxt["timestamp"] == pytest.approx(DT) and nxt["on_ground"] == 1


def test_json_duplicate_frame_is_answered_not_stepped(json_bridge):
    _, ap = json_bridge
    ap.frame(0, [1000] * 4)
    for fc in range(1, 101):
        a = ap.frame(fc, [1800] * 4)
    b = ap.frame(100, [1800] * 4)               # the same frame again (SITL re-sends when a reply is late)
    c = ap.frame(100, [2000] * 4)               # a duplicate's PWM is not applied either
    assert a == b == c
    d = ap.frame(101, [1800] * 4)
    assert d["timestamp"] == pytest.approx(a["timestamp"] + DT)   # one step, not three


def test_json_silent_autopilot_is_reported_and_can_end_the_bridge():
    inst = POOL.take()
    p = _start_bridge("ardupilot-json", inst, "--silent-report", "0.3", "--silent-exit", "1.0")
    ap = FakeArduPilot(inst)
    try:
        ap.frame(0, [1000] * 4)
        ap.frame(1, [1500] * 4)
        t0 = time.monotonic()                   # ... and then the autopilot says nothing more
        rc, out, err = _end(p, sig=0, timeout=10.0)   # signal 0: just wait for it to end by itself
        assert rc == 3 and time.monotonic() - t0 < 5.0
        assert "autopilot silent for" in err and "ending: autopilot silent" in err
        assert "steps=1 " in err
    finally:
        ap.close()
        if p.poll() is None:
            _end(p)


def test_bridge_ends_promptly_on_sigterm_while_waiting(json_bridge):
    p, ap = json_bridge
    ap.frame(0, [1000] * 4)
    time.sleep(0.3)                             # waiting for a frame that never comes
    t0 = time.monotonic()
    rc, out, err = _end(p)
    assert rc == 0 and time.monotonic() - t0 < 2.0
    assert "cpsdiff-physics: link=ardupilot-json" in out and "cpsdiff-physics: exit" in err


# ---------------------------------------------------------------------- px4-hil
class FakePx4:
    """A scripted PX4 simulator_mavlink: TCP client; reads batches (up to HIL_SENSOR), answers them."""

    def __init__(self, port: int, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        self.tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = mavlink.MAVLink(None)
        self.queue: list = []
        self.last_sensor = None
        self.send(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
        self.send(mavlink.MAVLink_command_long_message(0, 0, 511, 0, 115, 5000, 0, 0, 0, 0, 0))

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.tx))

    def batch(self, timeout: float = 5.0) -> list:
        out = []
        deadline = time.monotonic() + timeout
        while True:
            while self.queue:
                m = self.queue.pop(0)
                out.append(m)
                if m.get_type() == "HIL_SENSOR":
                    self.last_sensor = m
                    return out
            r, _, _ = select.select([self.sock], [], [], max(0.0, deadline - time.monotonic()))
            if not r:
                raise AssertionError("no HIL_SENSOR")
            self.queue.extend(self.rx.parse_buffer(self.sock.recv(65536)) or [])

    def pending(self, wait: float) -> bool:
        """True if anything arrives within `wait` seconds."""
        if self.queue:
            return True
        r, _, _ = select.select([self.sock], [], [], wait)
        return bool(r)

    def answer(self, motors, armed: bool = True) -> None:
        self.send(mavlink.MAVLink_hil_actuator_controls_message(
            self.last_sensor.time_usec, links.controls_from_motors(motors), 129 if armed else 1, 1))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def hil_server():
    srv = HilServer(BridgeOptions(link="px4-hil", port=0, rate_hz=RATE))
    stopper = Stopper()
    t = threading.Thread(target=srv.serve, args=(stopper,), daemon=True)
    t.start()
    yield srv
    stopper.stop = True
    t.join(5.0)
    srv.close()
    assert not t.is_alive()


def _lockstep(px4: FakePx4) -> None:
    """Read start-up batches, answer one, then take what the free-running phase still sent."""
    px4.batch()
    px4.answer((0.0,) * 4, armed=False)
    px4.batch()
    while px4.pending(0.1):
        px4.batch()


def test_hil_batches_and_lockstep(hil_server):
    px4 = FakePx4(hil_server.address[1])
    try:
        first = px4.batch()
        types = [m.get_type() for m in first]
        assert types[-1] == "HIL_SENSOR" and "HIL_GPS" in types
        s = first[-1]
        assert s.fields_updated == FIELDS_ALL and s.id == 0 and s.time_usec >= CLOCK_START_US
        assert s.zacc == pytest.approx(-9.81, abs=0.3)          # specific force, noisy sensor model
        gps = [m for m in first if m.get_type() == "HIL_GPS"][0]
        assert gps.time_usec > 1_600_000_000 * 10**6 and gps.fix_type == 3   # Unix-epoch time
        # free-running start-up: without an answer, batches keep coming (about one per dt of wall time)
        time.sleep(0.1)
        assert px4.pending(0.0)
        _lockstep(px4)
        t_us = px4.last_sensor.time_usec
        # lockstep: nothing more until we answer; two answers to one batch step physics once
        assert not px4.pending(0.3)
        px4.answer((0.5,) * 4)
        px4.answer((0.5,) * 4)
        b = px4.batch()
        assert b[-1].time_usec == t_us + int(DT * 1e6)
        assert not px4.pending(0.3)
        hsq = [m for m in b if m.get_type() == "HIL_STATE_QUATERNION"]
        assert len(hsq) <= 1                                     # asked for at 200 Hz, physics at 400 Hz
        times = []
        for _ in range(20):
            px4.answer((0.5,) * 4)
            times.append(px4.batch()[-1].time_usec)
        assert all(b - a == int(DT * 1e6) for a, b in zip(times, times[1:]))
    finally:
        px4.close()


def _hil_fly(px4: FakePx4, kick: int | None) -> tuple[float, float, float]:
    """0.9 s at 0.6 (airborne), 0.1 s with output `kick` 0.15 higher; body rates from HIL_STATE_QUATERNION."""
    hsq = None
    for i in range(400):
        m = [0.6] * 4
        if kick is not None and i >= 360:
            m[kick] += 0.15
        px4.answer(m)
        for msg in px4.batch():
            if msg.get_type() == "HIL_STATE_QUATERNION":
                hsq = msg
    return hsq.rollspeed, hsq.pitchspeed, hsq.yawspeed


def test_px4_outputs_drive_the_right_motors_and_reconnect_resets(hil_server):
    base = None
    for kick in (None, 0, 1, 2, 3):
        px4 = FakePx4(hil_server.address[1])   # each connection is a PX4 restart: physics back at rest
        try:
            _lockstep(px4)
            rates = _hil_fly(px4, kick)
        finally:
            px4.close()
        time.sleep(0.05)
        if kick is None:
            base = rates
            continue
        motor = links.PX4_CHANNEL_OF_MOTOR.index(kick)
        got = tuple(_sign(r - b) for r, b in zip(rates, base))
        assert got == EFFECT[motor], f"output {kick} ({links.MOTOR_NAMES[motor]}): {got}"
    assert hil_server.core.restarts >= 4 and hil_server.connections == 5


def test_hil_silent_autopilot_is_reported_and_can_end_the_bridge():
    inst = POOL.take()
    p = _start_bridge("px4-hil", inst, "--silent-report", "0.3", "--silent-exit", "1.0")
    px4 = FakePx4(hil_port(inst))
    try:
        _lockstep(px4)
        t0 = time.monotonic()
        rc, out, err = _end(p, sig=0, timeout=10.0)
        assert rc == 3 and time.monotonic() - t0 < 5.0
        assert "autopilot silent for" in err
    finally:
        px4.close()
        if p.poll() is None:
            _end(p)


# ---------------------------------------------------------------------- through the harness
def _options(scenario, mission, **kw) -> RunOptions:
    return RunOptions(budgets=scenario.budgets.to_watchdog(mission, scenario.home), energy=scenario.energy,
                      fence=scenario.fence.to_watchdog(), seed=scenario.seed, **kw)


def _builtin_pid(instance: int) -> int | None:
    """PID of the built-in SITL process (python -m sitl ... --instance N), not its bridge."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().split(b"\0")
        except OSError:
            continue
        if b"sitl" in cmd and b"-m" in cmd and b"--instance" in cmd:
            if cmd[cmd.index(b"--instance") + 1] == str(instance).encode():
                return int(d)
    return None


def test_frozen_builtin_behind_a_bridge_ends_stuck(tmp_path):
    """SIGSTOP the built-in mid-flight: its MAVLink and its physics link go silent together."""
    mission = SMOKE.mission("smoke")
    opts = _options(SMOKE, mission)
    opts.budgets = Budgets(wall_time_s=60.0, stall_s=2.0, setup_s=30.0)
    inst = POOL.take()
    frozen: list[int] = []

    def listener(m) -> None:
        if not frozen and m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 5000:
            pid = _builtin_pid(inst)
            if pid:
                os.kill(pid, signal.SIGSTOP)
                frozen.append(pid)

    t0 = time.monotonic()
    flight = fly_one(parse_spec("builtin:arducopter?physics=ardupilot-json"), Input(mission), SMOKE.home, opts,
                     str(tmp_path), inst, listener=listener)
    r = flight.result
    assert frozen, "the vehicle never climbed above 5 m"
    assert r.status is Status.STUCK, (r.status, r.reason)
    assert time.monotonic() - t0 < 30.0
    assert _builtin_pid(inst) is None                        # stopped (SIGCONT, SIGTERM) with its group
    with open(os.path.join(str(tmp_path), "physics.stderr.log")) as f:
        assert "cpsdiff-physics: exit" in f.read()


def test_builtins_fly_horizontal_through_bridges_within_2_percent(tmp_path, capsys):
    """Must-show: same consumption through each link as with in-process physics (within 2 %)."""
    mission = FIG3.mission("horizontal")
    inp = Input(mission)
    specs = {"ac": "builtin:arducopter", "ac-json": "builtin:arducopter?physics=ardupilot-json",
             "px4": "builtin:px4", "px4-hil": "builtin:px4?physics=px4-hil"}
    results: dict = {}

    def fly(key: str) -> None:
        # pool=: an instance someone took between POOL.take() and the launch is retried on another,
        # as a campaign's runs are (four flights start at once here)
        results[key] = fly_one(parse_spec(specs[key]), inp, FIG3.home, _options(FIG3, mission),
                               str(tmp_path / key), POOL.take(), pool=POOL).result

    threads = [threading.Thread(target=fly, args=(k,)) for k in specs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300.0)
    lines = []
    for ref, via in (("ac", "ac-json"), ("px4", "px4-hil")):
        a, b = results[ref], results[via]
        assert a.status is Status.OK, (ref, a.reason)
        assert b.status is Status.OK, (via, b.reason)
        assert b.distance_m == pytest.approx(1040, rel=0.1)
        rel = abs(b.consumed_mah - a.consumed_mah) / a.consumed_mah
        lines.append(f"{specs[via]}: {b.consumed_mah:.3f} mAh in {b.flight_time_s:.2f} s vs in-process "
                     f"{a.consumed_mah:.3f} mAh in {a.flight_time_s:.2f} s: {rel * 100:.4f} % "
                     f"(wall {b.wall_s:.1f} s vs {a.wall_s:.1f} s)")
        assert rel < 0.02, lines[-1]
    with capsys.disabled():
        print("\n" + "\n".join(lines))
