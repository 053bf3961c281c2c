"""ArduPilot SITL's "JSON" physics backend, physics side (``arducopter --model JSON:127.0.0.1``).

Wire facts (checked against ArduPilot master's libraries/SITL/SIM_JSON.cpp; see PROTOCOLS.md):

* SITL sends a servo packet to UDP 9002 + 10 x instance every frame: little-endian
  ``uint16 magic 18458, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]`` (40 bytes), or magic
  29569 with pwm[32] (72 bytes) when SERVO_32_ENABLE = 1. pwm in µs, 0 = unused channel.
* It blocks until a reply reaches the packet's source port; without one it re-sends the same packet
  about once a second. frame_count advances only when a reply has been accepted and restarts at 0
  when SITL restarts. frame_rate is SITL's current rate (SIM_RATE_HZ at start, then it follows
  1 / the timestamp steps of the replies, pulled towards SIM_RATE_HZ).
* The reply is one line ``"\\n{...}\\n"`` of *compact* JSON. Keys are found by substring search
  (``strstr``), first occurrence wins: ``velocity`` must come before ``velocity_wind``.

What this server does per packet:

* a new run (the first packet, frame_count going backwards, or frame 0 from a new source port):
  physics restarts at rest at home (at the packet's frame_rate unless --rate fixes it) and the
  packet is answered with the resting state at timestamp 0, without a step;
* a duplicate (same frame_count as the last one answered): the last reply is sent again, no step;
* otherwise: one physics step with the packet's motor commands, then the new state.

With ``--pipeline`` the answer to frame N is the state stepped from frame N-1's motor commands,
computed right after the previous answer went out, i.e. while the autopilot computes frame N: the
physics overlaps the autopilot (faster on two cores) at the price of one physics step of actuator
latency (1.25 ms at 800 Hz). Off by default: lockstep then means "the answer has seen this PWM".

Reply keys: timestamp, imu.gyro, imu.accel_body, position, quaternion, velocity (required or
preferred by SITL), velocity_wind (wind NED, m/s), battery.voltage / battery.current (the pack),
and on_ground (0/1, the model's ground contact: SITL ignores it; the built-ins' client reads it).
no_time_sync 1 only when asked for (it also makes SITL default AHRS_EKF_TYPE to 10).
"""
from __future__ import annotations

import functools
import json
import math
import socket
import struct
from typing import Callable, Sequence

from aircraft import native
from aircraft.links import ARDUPILOT_CHANNEL_OF_MOTOR, PWM_MAX, PWM_MIN, motors_from_pwm

_json32 = native.load("aircraft.links._json32")   # the reply and servo packets in C (setup.py; else Python)

__all__ = ["SERVO16", "SERVO32", "MAGIC16", "MAGIC32", "BASE_PORT", "NUMBERS", "port_for", "encode_servo",
           "decode_servo", "servo_motors", "servo_reader", "encode_state", "float32_safe", "ReplyEncoder",
           "parse_reply", "JsonServer"]

SERVO16 = struct.Struct("<HHI16H")
SERVO32 = struct.Struct("<HHI32H")
MAGIC16 = 18458
MAGIC32 = 29569
BASE_PORT = 9002
STRIDE = 10
MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 5000.0


def port_for(instance: int) -> int:
    """UDP port SITL instance N sends its servo packets to."""
    return BASE_PORT + STRIDE * instance


def encode_servo(frame_rate: int, frame_count: int, pwm: Sequence[int]) -> bytes:
    """A servo packet as SITL sends it (16 channels, or 32 if more are given)."""
    if len(pwm) > 16:
        p = list(pwm) + [0] * (32 - len(pwm))
        return SERVO32.pack(MAGIC32, frame_rate & 0xFFFF, frame_count & 0xFFFFFFFF, *p[:32])
    p = list(pwm) + [0] * (16 - len(pwm))
    return SERVO16.pack(MAGIC16, frame_rate & 0xFFFF, frame_count & 0xFFFFFFFF, *p)


def decode_servo(data: bytes) -> tuple[int, int, tuple[int, ...]] | None:
    """(frame_rate, frame_count, pwm) of a servo packet, or None if it is not one."""
    if len(data) == SERVO16.size:
        v = SERVO16.unpack(data)
        if v[0] == MAGIC16:
            return v[1], v[2], v[3:]
    elif len(data) == SERVO32.size:
        v = SERVO32.unpack(data)
        if v[0] == MAGIC32:
            return v[1], v[2], v[3:]
    return None


def servo_motors(data: bytes) -> tuple[int, int, tuple[float, float, float, float]] | None:
    """(frame_rate, frame_count, motor commands 0..1) of a servo packet, or None if it is not one."""
    pkt = decode_servo(data)
    if pkt is None:
        return None
    return pkt[0], pkt[1], motors_from_pwm(pkt[2])


def servo_reader(compiled: bool | None = None) -> Callable[[bytes], tuple | None]:
    """servo_motors, in C where aircraft/links/_json32.c was built (the same numbers, one pass; None:
    unless CPSDIFF_PURE_PYTHON=1)."""
    if native.use(_json32, compiled):
        return functools.partial(_json32.servo, ARDUPILOT_CHANNEL_OF_MOTOR, PWM_MIN, float(PWM_MAX - PWM_MIN))
    return servo_motors


_NO_TIME_SYNC = ',"no_time_sync":1'
_STAMP = b'\n{"timestamp":'      # how every reply starts; its timestamp follows (%.17g)
# %.17g is the shortest format that round-trips every double (the built-ins' client reads them back
# exactly) and about twice as fast as repr; "nan"/"inf" are not JSON and are written as 0.
_STATE = ('\n{"timestamp":%.17g,"imu":{"gyro":[%.17g,%.17g,%.17g],"accel_body":[%.17g,%.17g,%.17g]},'
          '"position":[%.17g,%.17g,%.17g],"quaternion":[%.17g,%.17g,%.17g,%.17g],"velocity":[%.17g,%.17g,%.17g],'
          '"velocity_wind":[%.17g,%.17g,%.17g],"battery":{"voltage":%.17g,"current":%.17g},"on_ground":%d%s}\n')


def encode_state(state, battery_v: float, battery_a: float, no_time_sync: bool = False) -> bytes:
    """The JSON reply line for a VehicleState: compact, keys in an order SITL's strstr parser reads right."""
    g, a, p, q, v, w = state.gyro, state.accel_body, state.pos_ned, state.quat, state.vel_ned, state.wind_ned
    values = (state.time_s, g[0], g[1], g[2], a[0], a[1], a[2], p[0], p[1], p[2], q[0], q[1], q[2], q[3],
              v[0], v[1], v[2], w[0], w[1], w[2], battery_v, battery_a)
    text = _STATE % (*values, 1 if state.on_ground else 0, _NO_TIME_SYNC if no_time_sync else "")
    if "nan" in text or "inf" in text:
        text = _STATE % (*(x if math.isfinite(x) else 0.0 for x in values), 1 if state.on_ground else 0,
                         _NO_TIME_SYNC if no_time_sync else "")
    return text.encode()


NUMBERS = ("exact", "float32")
_F18 = struct.Struct("<18f")
_D18 = struct.Struct("<18d")
_LOW_WORDS = struct.Struct("<" + "I4x" * 18)      # the low 32 bits of each of 18 packed doubles
_D4 = struct.Struct("<4d")
_D2 = struct.Struct("<2d")
_LOW29, _TIE29 = (1 << 29) - 1, 1 << 28          # the double's bits below float32 precision; their tie
_TIE_WORDS = frozenset(_TIE29 | k << 29 for k in range(8))   # low words whose 29 low bits are the tie
_FLT_MIN = 2.0 ** -126                            # the smallest normal float32
# The reply in three parts: the numbers that move every step, velocity_wind + battery.voltage (constant
# unless a gust blows: formatted once per value and reused), battery.current with the rest.
_HEAD = ('\n{"timestamp":%.17g,"imu":{"gyro":[%.17g,%.17g,%.17g],"accel_body":[%.17g,%.17g,%.17g]},'
         '"position":[%.17g,%.17g,%.17g],"quaternion":[%.17g,%.17g,%.17g,%.17g],"velocity":[%.17g,%.17g,%.17g],'
         '"velocity_wind":[')
_MID = '%.17g,%.17g,%.17g],"battery":{"voltage":%.17g,"current":'
_TAIL = '%.17g},"on_ground":%d%s}\n'
# float32 numbers: timestamp and position (read as double) keep 17 digits, the rest 9 (see ReplyEncoder)
_HEAD32 = ('\n{"timestamp":%.17g,"imu":{"gyro":[%.9g,%.9g,%.9g],"accel_body":[%.9g,%.9g,%.9g]},'
           '"position":[%.17g,%.17g,%.17g],"quaternion":[%.9g,%.9g,%.9g,%.9g],"velocity":[%.9g,%.9g,%.9g],'
           '"velocity_wind":[')
_MID32 = '%.9g,%.9g,%.9g],"battery":{"voltage":%.9g,"current":'
_TAIL32 = '%.9g},"on_ground":%d%s}\n'


def float32_safe(x: float) -> bool:
    """True if x rounds to float32 the same from itself and from its 17-digit text (see ReplyEncoder).

    Zero, or a normal float32 magnitude (2^-126 <= |x| < 2^128) whose 29 bits below float32 precision
    are not exactly the rounding tie: no float32 rounding boundary then lies within one double step of
    x, and the 17-digit text is within half a step of it.
    """
    bits = struct.unpack("<Q", struct.pack("<d", x))[0]
    return x == 0.0 or (_FLT_MIN <= abs(x) < 2.0 ** 128 and bits & _LOW29 != _TIE29)


def _all_float32_safe(values: tuple, doubles: bytes) -> bool:
    """float32_safe of every value (`doubles` = their packed bits), in a few C-level passes."""
    return (_TIE_WORDS.isdisjoint(_LOW_WORDS.unpack(doubles))
            and min(filter(None, map(abs, values)), default=1.0) >= _FLT_MIN)


class ReplyEncoder:
    """The reply line for each step, its numbers written for the reader at the other end.

    ``exact`` (default): :func:`encode_state`'s bytes, every number with 17 significant digits, so
    that a reader parsing doubles (the built-ins' client, tests) gets the bridge's doubles back.

    ``float32``: what ArduPilot SITL itself reads, with fewer digits where it keeps fewer bits.
    SITL's parser (parse_sensors in libraries/SITL/SIM_JSON.cpp) reads ``timestamp`` with atof into
    a double and ``position`` with sscanf ``%lf`` into a Vector3d: those keep 17 digits, the same
    text as ``exact``. It reads ``imu.gyro``, ``imu.accel_body`` and ``velocity`` with sscanf ``%f``
    into Vector3f and ``quaternion`` with ``%f`` into floats (the shared build reads these six: its
    "JSON received:" list); later masters also read ``velocity_wind`` with ``%f`` and
    ``battery.voltage`` / ``battery.current`` with atof into a double stored as a float. glibc's
    strtof / strtod round correctly. For a value x, ``exact`` writes s17(x), 17 significant digits,
    which reads back as x: |s17(x) - x| <= half a double step. Then, if x is zero or a normal
    float32 magnitude that is not exactly a float32 rounding tie (:func:`float32_safe`):

    * the float32 rounding boundaries nearest x are ties, which are doubles: at least one double
      step away from x, so none lies between x and s17(x): ``%f`` read s17(x) as F, the float32
      nearest x, and the cast of atof's double (x itself) gives F too;
    * ``%.9g`` of F is within 5e-9 |F| of F (nine significant digits), well inside F's rounding
      interval (half a float32 step is at least 2^-25 |F|, 3e-8 |F|; atof's double adds 2^-53 |F|):
      ``%f`` reads it as F, and atof's double casts to F.

    A message with any other value (exactly a tie: about one value in 5e8; a float32 subnormal,
    beyond float32, not finite) is written ``exact``: the very text ArduPilot read before.
    tests/test_bridges.py checks both against glibc's own sscanf / atof.

    Both formats keep the text of velocity_wind and battery.voltage from the last step while their
    bits stay the same (they only move with a gust): the same bytes, formatted once.

    ``float32`` runs in C (aircraft/links/_json32.c, built by `make setup`) where that module was
    built and `compiled` is true: the same bytes for every message it writes, and the messages it
    does not (any value the Python code would write ``exact``) are left to the Python code.
    """

    def __init__(self, numbers: str = "exact", no_time_sync: bool = False, compiled: bool | None = None) -> None:
        if numbers not in NUMBERS:
            raise ValueError(f"numbers={numbers!r}: expected one of {', '.join(NUMBERS)}")
        self.numbers = numbers
        self.no_time_sync = no_time_sync
        self._suffix = _NO_TIME_SYNC if no_time_sync else ""
        self.exact_fallbacks = 0           # float32 messages written exact (a value no float32 text can carry)
        self._mid_key: bytes | None = None
        self._mid = ""
        self.encode = self._float32 if numbers == "float32" else self._exact
        self._c = _json32.reply if native.use(_json32, compiled) else None
        self._suffix_b = self._suffix.encode()

    @property
    def compiled(self) -> bool:
        """True if float32 replies are written by the C module."""
        return self._c is not None and self.numbers == "float32"

    def _exact(self, state, battery_v: float, battery_a: float) -> bytes:
        g, a, p, q, v, w = state.gyro, state.accel_body, state.pos_ned, state.quat, state.vel_ned, state.wind_ned
        key = _D4.pack(w[0], w[1], w[2], battery_v)
        if key != self._mid_key:
            self._mid_key, self._mid = key, _MID % (w[0], w[1], w[2], battery_v)
        text = (_HEAD % (state.time_s, g[0], g[1], g[2], a[0], a[1], a[2], p[0], p[1], p[2], q[0], q[1], q[2], q[3],
                         v[0], v[1], v[2])
                + self._mid + _TAIL % (battery_a, 1 if state.on_ground else 0, self._suffix))
        if "nan" in text or "inf" in text:
            return encode_state(state, battery_v, battery_a, self.no_time_sync)
        return text.encode()

    def _float32(self, state, battery_v: float, battery_a: float) -> bytes:
        c = self._c
        if c is not None:
            out = c(state, battery_v, battery_a, self._suffix_b)
            if out is not None:
                return out
        g, a, q, v, w = state.gyro, state.accel_body, state.quat, state.vel_ned, state.wind_ned
        f = (g[0], g[1], g[2], a[0], a[1], a[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2], w[0], w[1], w[2],
             battery_v, battery_a)
        try:
            packed = _F18.pack(*f)        # OverflowError beyond float32; NaN and inf are caught below
        except OverflowError:
            packed = None
        if packed is not None and _all_float32_safe(f, _D18.pack(*f)):
            r = _F18.unpack(packed)
            key = packed[52:68]           # velocity_wind and battery.voltage as float32
            if key != self._mid_key:
                self._mid_key, self._mid = key, _MID32 % (r[13], r[14], r[15], r[16])
            p = state.pos_ned
            text = (_HEAD32 % (state.time_s, r[0], r[1], r[2], r[3], r[4], r[5], p[0], p[1], p[2], r[6], r[7], r[8],
                               r[9], r[10], r[11], r[12])
                    + self._mid + _TAIL32 % (r[17], 1 if state.on_ground else 0, self._suffix))
            if "nan" not in text and "inf" not in text:
                return text.encode()
        self.exact_fallbacks += 1
        return encode_state(state, battery_v, battery_a, self.no_time_sync)


def parse_reply(data: bytes) -> dict | None:
    """The last complete JSON object in a reply datagram (SITL takes the last line too), or None."""
    for line in reversed(data.split(b"\n")):
        line = line.strip()
        if line.startswith(b"{"):
            try:
                return json.loads(line)
            except ValueError:
                return None
    return None


class JsonServer:
    """Serves a PhysicsCore to one ArduPilot SITL over UDP (lockstep on frame_count)."""

    def __init__(self, opts, core=None, compiled: bool | None = None):
        """`compiled`: the C modules where built (None: unless CPSDIFF_PURE_PYTHON=1), False the Python code."""
        from aircraft.physics import PhysicsCore

        self.opts = opts
        self.follow_rate = opts.rate_hz is None
        self.core = core or PhysicsCore(opts.home, opts.wind, rate_hz=opts.rate_hz or 400.0,
                                        rest=getattr(opts, "rest", "hold"), compiled=compiled)
        self.no_time_sync = opts.no_time_sync
        self.encoder = ReplyEncoder(getattr(opts, "json_numbers", "exact"), opts.no_time_sync, compiled=compiled)
        self._servo = servo_reader(compiled)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((opts.host, opts.port if opts.port is not None else port_for(opts.instance)))
        self.address = self.sock.getsockname()
        self.last_count: int | None = None
        self.last_addr = None
        self.last_reply = b""
        self.frame_rate_changes = 0
        self._frame_rate = 0
        # pipelined mode (--pipeline): one frame of actuator latency, physics overlapped with the autopilot
        self.pipeline = bool(getattr(opts, "pipeline", False))
        self._pending = None
        self._next_reply = b""
        self.gate = None
        if getattr(opts, "gate", None):
            from aircraft.gate import Gate
            self.gate = Gate(opts.gate)
        self._stopper = lambda: False
        self._rest_key = None            # the held rest state (its numbers) whose reply text is cached
        self._rest_text = b""            # that reply after its timestamp

    def describe(self) -> str:
        rate = "rate=frame_rate" if self.follow_rate else f"rate={self.core.rate_hz:g}Hz"
        return (rate + (" pipeline" if self.pipeline else " lockstep")
                + (f" numbers={self.encoder.numbers}" if self.encoder.numbers != "exact" else "")
                + (" (C)" if self.encoder.compiled else "")
                + ("" if self.core.rest_hold else " rest=step"))

    def _reply(self, state) -> bytes:
        core = self.core
        v = core.vehicle
        if core.resting:
            return self._rest_reply(state, v)
        return self.encoder.encode(state, v.battery_voltage_v, v.battery_current_a)

    def _rest_reply(self, state, v) -> bytes:
        """The reply to a frame held at rest: only the timestamp moves, the rest of the text is cached.

        The encoders write the timestamp first with %.17g and nothing after it depends on it, so the
        bytes are the encoder's own for this state (tests/test_bridges.py checks it frame by frame).
        """
        # the same tuples (Vehicle.rest keeps them) and the same battery bits: equality would take
        # -0.0 for 0.0, whose text differs
        src = (state.pos_ned, state.vel_ned, state.quat, state.gyro, state.accel_body, state.wind_ned)
        battery = _D2.pack(v.battery_voltage_v, v.battery_current_a)
        stamp = b"%.17g" % state.time_s
        k = self._rest_key
        if not (k is not None and k[1] == battery and k[2] is state.on_ground and k[0][0] is src[0]
                and k[0][1] is src[1] and k[0][2] is src[2] and k[0][3] is src[3] and k[0][4] is src[4]
                and k[0][5] is src[5]):
            text = self.encoder.encode(state, v.battery_voltage_v, v.battery_current_a)
            head = _STAMP + stamp
            if not text.startswith(head):
                return text
            self._rest_key, self._rest_text = (src, battery, state.on_ground), text[len(head):]
        return _STAMP + stamp + self._rest_text

    def handle(self, data: bytes, addr) -> bytes | None:
        """The reply to one datagram (None for a datagram that is not a servo packet)."""
        pkt = self._servo(data)
        core = self.core
        if pkt is None:
            core.bad_packets += 1
            return None
        frame_rate, count, motors = pkt
        core.heard()
        last = self.last_count
        if last is None or count < last or (count == 0 and addr != self.last_addr):
            rate = None
            if self.follow_rate and MIN_RATE_HZ <= frame_rate <= MAX_RATE_HZ:
                rate = float(frame_rate)
            core.restart(rate)
            self._frame_rate = frame_rate
            self.last_count, self.last_addr = count, addr
            self.last_reply = self._reply(core.state)
            self._pending = motors if self.pipeline else None
            return self.last_reply
        if count == last:
            core.duplicates += 1
            return self.last_reply
        if frame_rate != self._frame_rate:
            self._frame_rate = frame_rate
            self.frame_rate_changes += 1
        self.last_count, self.last_addr = count, addr
        if self.pipeline:
            # answer with the state stepped (after the previous answer) from the previous frame's
            # PWM; this frame's PWM is stepped after the answer is sent (after_send)
            self._pending = motors
            self.last_reply = self._next_reply
            return self.last_reply
        gate = self.gate
        if gate is not None:
            t = core.vehicle.time_s
            if not gate.hold(t, t + core.dt, self._stopper):
                return None
        self.last_reply = reply = self._reply(core.step(motors))
        return reply

    def after_send(self) -> None:
        """Pipelined mode: step the physics with the PWM just received while the autopilot computes."""
        motors = self._pending
        if motors is not None:
            self._pending = None
            self._next_reply = self._reply(self.core.step(motors))

    def serve(self, stopper) -> None:
        """Answer packets until stopped: one blocking recvfrom per frame (SO_RCVTIMEO wakes it for checks)."""
        sock = self.sock
        sock.setblocking(True)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", 0, 200_000))
        recv, send = sock.recvfrom, sock.sendto
        handle = self.handle
        after, pipelined = self.after_send, self.pipeline
        opts = self.opts
        core = self.core
        self._stopper = stopper
        while not stopper():
            try:
                data, addr = recv(2048)
            except (BlockingIOError, InterruptedError, TimeoutError):
                if core.check_silence(opts.silent_report_s, opts.silent_exit_s):
                    stopper.stop, stopper.code = True, 3
                    core.log(f"ending: autopilot silent for over {opts.silent_exit_s:g} s")
                continue
            except OSError:
                if stopper():
                    break
                raise
            out = handle(data, addr)
            if out is not None:
                try:
                    send(out, addr)
                except OSError:
                    pass
                if pipelined:
                    after()

    def close(self) -> None:
        self.sock.close()
