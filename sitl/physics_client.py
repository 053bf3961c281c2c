"""The built-in autopilots' side of the two physics links: fly the bridge's vehicle as a real binary would.

`connect_physics(link, instance, home, rate_hz)` returns an object with `step(motors) ->
VehicleState`, `state`, `dt`, `battery_current_a` and `close()`, the same surface as
aircraft.vehicle.Vehicle, so sitl/process.py cannot tell in-process physics from a bridge.

Follows the real binaries' side of each link: libraries/SITL/SIM_JSON.cpp at ArduPilot 90700977
and src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp at PX4 02e73e3b.

* ``ardupilot-json``: like ``arducopter --model JSON``: a 40-byte servo packet (magic 18458,
  frame_rate, frame_count, pwm[16] with the motors on SERVO1..4 as PWM 1000..2000) to UDP
  9002 + 10 x instance, then wait for the JSON line that answers it; no answer within 1 s: send the
  same packet again (as SITL does). frame_count starts at 0 (a new run: the bridge restarts its
  physics) and goes up by one per accepted reply. The state is built from the reply's
  timestamp, position, velocity, quaternion, imu.gyro, imu.accel_body (all doubles, exact), plus
  battery.current, velocity_wind and on_ground where present.
* ``px4-hil``: like PX4's simulator_mavlink: a TCP client of 127.0.0.1:4560 + instance; asks with
  SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION at every step (and, as cpsdiff extensions a real
  PX4 never requests, BATTERY_STATUS for the pack current and EXTENDED_SYS_STATE for the model's
  ground contact), and answers each HIL_SENSOR with one HIL_ACTUATOR_CONTROLS (controls 0..1 per
  output, mode 129 armed / 1 disarmed, flags 1 = lockstep). The state is the ground truth of
  HIL_STATE_QUATERNION (quaternion and rates as float32, lat/lon 1e-7 deg, alt mm, velocity cm/s,
  xacc..zacc = body specific force in mG); the noisy HIL_SENSOR is not used: the built-in's own
  estimator adds its seeded sensor noise to the truth, exactly as with in-process physics.

Time: the built-in sees time 0 at the state it connected on (the bridge's resting state), so its
timeline matches in-process physics step for step. A bridge that stops answering for
`stall_s` (default 60 s) raises RuntimeError: the built-in process ends and the harness records it.
"""
from __future__ import annotations

import math
import select
import socket
import time

from aircraft.geo import Home, geodetic_from_ned, ned_from_geodetic
from aircraft.vehicle import VehicleState

__all__ = ["connect_physics", "JsonClient", "HilClient", "euler_from_quat"]

CONNECT_TIMEOUT_S = 30.0
RESEND_S = 1.0
STALL_S = 60.0
ON_GROUND_MARGIN_M = 0.02        # fallback ground contact: CG within this of its resting height


def euler_from_quat(q) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad; ZYX, yaw in (-pi, pi]) of a unit quaternion [w, x, y, z] body FRD -> NED."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def connect_physics(link: str, instance: int, home: Home, rate_hz: float, *, host: str = "127.0.0.1",
                    port: int | None = None, timeout_s: float = CONNECT_TIMEOUT_S):
    """Connect to a `cpsdiff physics` bridge (or any simulator speaking that link); blocks until it answers."""
    if link == "ardupilot-json":
        return JsonClient(instance, home, rate_hz, host=host, port=port, timeout_s=timeout_s)
    if link == "px4-hil":
        return HilClient(instance, home, rate_hz, host=host, port=port, timeout_s=timeout_s)
    raise ValueError(f"unknown physics link {link!r} (known: ardupilot-json, px4-hil)")


_ZERO4 = (0.0, 0.0, 0.0, 0.0)


class _Client:
    """What both clients share: the state, the time offset, the resting height."""

    def __init__(self, home: Home, rate_hz: float):
        self.home = home
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.battery_current_a = 0.0
        self.offset_s = 0.0
        self.rest_alt_m: float | None = None
        self.steps = 0
        self.resends = 0
        self.state: VehicleState

    def _on_ground(self, alt_m: float, vd: float) -> bool:
        if self.rest_alt_m is None:
            return True
        return alt_m <= self.rest_alt_m + ON_GROUND_MARGIN_M and abs(vd) < 0.5

    def _make(self, t: float, lat: float, lon: float, alt: float, pos, vel, quat, gyro, accel,
              on_ground: bool | None, wind) -> VehicleState:
        if on_ground is None:
            on_ground = self._on_ground(alt, vel[2])
        return VehicleState(t, lat, lon, alt, pos, vel, quat, euler_from_quat(quat), gyro, accel,
                            _ZERO4, _ZERO4, on_ground, wind)


# ---------------------------------------------------------------------- ardupilot-json
class JsonClient(_Client):
    """A built-in flying through ArduPilot's JSON link, as `arducopter --model JSON` does."""

    def __init__(self, instance: int, home: Home, rate_hz: float, *, host: str = "127.0.0.1",
                 port: int | None = None, timeout_s: float = CONNECT_TIMEOUT_S, stall_s: float = STALL_S):
        from aircraft.links.ardupilot_json import port_for

        super().__init__(home, rate_hz)
        self.target = (host, port if port is not None else port_for(instance))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.stall_s = stall_s
        self.frame_rate = int(round(self.rate_hz))
        self.frame_count = 0
        self._last_ts: float | None = None
        reply = self._exchange((0.0, 0.0, 0.0, 0.0), timeout_s, first=True)
        self.offset_s = float(reply["timestamp"])
        self.state = self._state(reply)
        self.rest_alt_m = self.state.alt_m

    def _exchange(self, motors, give_up_s: float, first: bool = False) -> dict:
        from aircraft.links import pwm_from_motors
        from aircraft.links.ardupilot_json import encode_servo, parse_reply

        pkt = encode_servo(self.frame_rate, self.frame_count, pwm_from_motors(motors))
        sock = self.sock
        start = time.monotonic()
        while True:
            try:
                sock.sendto(pkt, self.target)
            except OSError:
                pass
            resend_at = time.monotonic() + (0.2 if first else RESEND_S)
            while True:
                wait = resend_at - time.monotonic()
                if wait <= 0:
                    break
                r, _, _ = select.select((sock,), (), (), wait)
                if not r:
                    continue
                while True:
                    try:
                        data, _ = sock.recvfrom(65536)
                    except BlockingIOError:
                        break
                    except OSError:          # ICMP port unreachable: the bridge is not up yet
                        break
                    reply = parse_reply(data)
                    if reply is None or "timestamp" not in reply:
                        continue
                    ts = float(reply["timestamp"])
                    if self._last_ts is not None and not first and ts <= self._last_ts:
                        continue             # a late answer to a re-sent packet
                    self._last_ts = ts
                    return reply
            if time.monotonic() - start > give_up_s:
                raise RuntimeError(f"ardupilot-json physics at {self.target[0]}:{self.target[1]} did not "
                                   f"answer frame {self.frame_count} within {give_up_s:g} s")
            self.resends += 1

    def _state(self, r: dict) -> VehicleState:
        n, e, d = (float(x) for x in r["position"])
        lat, lon, alt = geodetic_from_ned(self.home, n, e, d)
        imu = r["imu"]
        vel = tuple(float(x) for x in r["velocity"])
        quat = tuple(float(x) for x in r["quaternion"])
        battery = r.get("battery")
        if isinstance(battery, dict) and "current" in battery:
            self.battery_current_a = float(battery["current"])
        wind = tuple(float(x) for x in r["velocity_wind"]) if "velocity_wind" in r else (0.0, 0.0, 0.0)
        og = r.get("on_ground")
        return self._make(float(r["timestamp"]) - self.offset_s, lat, lon, alt, (n, e, d), vel, quat,
                          tuple(float(x) for x in imu["gyro"]), tuple(float(x) for x in imu["accel_body"]),
                          None if og is None else bool(og), wind)

    def step(self, motors) -> VehicleState:
        self.frame_count += 1
        reply = self._exchange(motors, self.stall_s)
        self.state = s = self._state(reply)
        self.steps += 1
        return s

    def close(self) -> None:
        self.sock.close()


# ---------------------------------------------------------------------- px4-hil
class HilClient(_Client):
    """A built-in flying through PX4's simulator link, as PX4's simulator_mavlink does."""

    def __init__(self, instance: int, home: Home, rate_hz: float, *, host: str = "127.0.0.1",
                 port: int | None = None, timeout_s: float = CONNECT_TIMEOUT_S, stall_s: float = STALL_S,
                 drain_s: float = 0.1):
        from pymavlink.dialects.v20 import common as mavlink
        from aircraft.links.px4_hil import (MSG_BATTERY_STATUS, MSG_EXTENDED_SYS_STATE, MSG_HIL_STATE_QUATERNION,
                                            MavStream, port_for)

        super().__init__(home, rate_hz)
        self._mavlink = mavlink
        self.stall_s = stall_s
        addr = (host, port if port is not None else port_for(instance))
        deadline = time.monotonic() + timeout_s
        while True:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                s.connect(addr)
                break
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    raise RuntimeError(f"px4-hil physics at {addr[0]}:{addr[1]} not reachable "
                                       f"within {timeout_s:g} s") from None
                time.sleep(0.05)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(None)          # blocking sends; reads only after select says there is data
        self.sock = s
        self.tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = MavStream((mavlink.MAVLink_hil_sensor_message, mavlink.MAVLink_hil_state_quaternion_message,
                             mavlink.MAVLink_battery_status_message, mavlink.MAVLink_extended_sys_state_message))
        self._queue: list = []
        dt_us = int(round(1e6 / self.rate_hz))
        out = [mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(self.tx)]
        for msg_id in (MSG_HIL_STATE_QUATERNION, MSG_BATTERY_STATUS, MSG_EXTENDED_SYS_STATE):
            out.append(mavlink.MAVLink_command_long_message(
                0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, dt_us, 0, 0, 0, 0, 0).pack(self.tx))
        self._send(b"".join(out))
        # wait for a complete batch (the bridge runs free until its first answer), answer it, then
        # take every batch the free-running start-up still sent: the last one is the one awaited
        batch = None
        while batch is None or not self._complete(batch):
            batch = self._read_batch(max(0.1, deadline - time.monotonic()), "the first HIL_SENSOR")
        self.batch_us = batch["sensor"].time_usec
        self._answer((0.0, 0.0, 0.0, 0.0))
        batch = self._read_batch(stall_s, "the answer to the first HIL_ACTUATOR_CONTROLS")
        quiet_until = time.monotonic() + drain_s
        while time.monotonic() < quiet_until:
            more = self._read_batch(quiet_until - time.monotonic(), None)
            if more is None:
                break
            batch = more
            quiet_until = time.monotonic() + drain_s
        self.batch_us = batch["sensor"].time_usec
        self.offset_s = self._batch_time(batch)
        self.state = self._state(batch)
        self.rest_alt_m = self.state.alt_m

    # --- wire
    def _send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def _answer(self, motors) -> None:
        from aircraft.links import controls_from_motors

        armed = motors[0] > 0.0 or motors[1] > 0.0 or motors[2] > 0.0 or motors[3] > 0.0
        msg = self._mavlink.MAVLink_hil_actuator_controls_message(
            self.batch_us, controls_from_motors(motors), 129 if armed else 1, 1)
        self._send(msg.pack(self.tx))

    @staticmethod
    def _complete(b: dict) -> bool:
        return b.get("hsq") is not None and b.get("battery") is not None and b.get("ext") is not None

    def _read_batch(self, timeout_s: float, what: str | None):
        """Messages up to and including the next HIL_SENSOR, as a dict; None on timeout if `what` is None."""
        batch: dict = {}
        deadline = time.monotonic() + timeout_s
        while True:
            q = self._queue
            while q:
                t, m = q.pop(0)
                if t == "HIL_STATE_QUATERNION":
                    batch["hsq"] = m
                elif t == "BATTERY_STATUS":
                    batch["battery"] = m
                elif t == "EXTENDED_SYS_STATE":
                    batch["ext"] = m
                elif t == "HIL_SENSOR" and m.id == 0:
                    batch["sensor"] = m
                    return batch
            wait = deadline - time.monotonic()
            if wait <= 0:
                if what is None:
                    return None
                raise RuntimeError(f"px4-hil physics sent no {what} within {timeout_s:g} s")
            r, _, _ = select.select((self.sock,), (), (), min(wait, 1.0))
            if not r:
                continue
            data = self.sock.recv(65536)
            if not data:
                raise RuntimeError("px4-hil physics closed the connection")
            self._queue.extend(self.rx.feed(data))

    @staticmethod
    def _batch_time(b: dict) -> float:
        from aircraft.links.px4_hil import CLOCK_START_US
        return (b["sensor"].time_usec - CLOCK_START_US) / 1e6

    def _state(self, b: dict) -> VehicleState:
        h = b.get("hsq")
        if h is None:
            raise RuntimeError("px4-hil physics sent a HIL_SENSOR without HIL_STATE_QUATERNION "
                               "(SET_MESSAGE_INTERVAL for message 115 not honoured)")
        lat, lon, alt = h.lat / 1e7, h.lon / 1e7, h.alt / 1000.0
        pos = ned_from_geodetic(self.home, lat, lon, alt)
        vel = (h.vx / 100.0, h.vy / 100.0, h.vz / 100.0)
        k = 9.80665 / 1000.0
        bat = b.get("battery")
        if bat is not None and bat.current_battery != -1:
            self.battery_current_a = bat.current_battery / 100.0
        ext = b.get("ext")
        og = None if ext is None or ext.landed_state == 0 else ext.landed_state == 1
        q = h.attitude_quaternion
        return self._make(self._batch_time(b) - self.offset_s, lat, lon, alt, pos, vel,
                          (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                          (h.rollspeed, h.pitchspeed, h.yawspeed), (h.xacc * k, h.yacc * k, h.zacc * k),
                          og, (0.0, 0.0, 0.0))

    def step(self, motors) -> VehicleState:
        self._answer(motors)
        b = self._read_batch(self.stall_s, "HIL_SENSOR after HIL_ACTUATOR_CONTROLS")
        self.batch_us = b["sensor"].time_usec
        self.state = s = self._state(b)
        self.steps += 1
        return s

    def close(self) -> None:
        self.sock.close()
