"""PX4's simulator MAVLink link, physics side (PX4's simulator_mavlink connects as a TCP client).

Wire facts (PX4 main's src/modules/simulation/simulator_mavlink; see PROTOCOLS.md):

* The simulator is the TCP server on 127.0.0.1:4560 + instance; PX4 connects and keeps retrying,
  so start order does not matter. On connect PX4 sends a HEARTBEAT and SET_MESSAGE_INTERVAL
  (COMMAND_LONG 511) asking for HIL_STATE_QUATERNION at 200 Hz (ground truth; not used by EKF2).
* HIL_SENSOR (107) with sensor id 0 sets PX4's lockstep clock from its time_usec: strictly
  increasing. fields_updated groups are taken whole: accel 0x7, gyro 0x38, mag 0x1C0, baro 0x1A00.
  Body FRD, accel = specific force (m/s^2), gyro rad/s, mag gauss, pressure hPa, temperature C.
* HIL_GPS (113): lat/lon 1e-7 deg, alt mm, eph/epv cm, velocities cm/s; its time_usec becomes
  GPS UTC time, so it is a Unix-epoch time (here a fixed epoch plus simulation time: reproducible).
* HIL_ACTUATOR_CONTROLS (93): one per control cycle, controls[i] = output i (motors 0..1), all 0
  while disarmed, mode 129 armed / 1 disarmed, flags bit 0 = lockstep. Its time_usec is PX4's
  clock, i.e. the time of the HIL_SENSOR it answers.

How this server runs a connection:

1. start-up (free-running): until the first HIL_ACTUATOR_CONTROLS arrives, PX4 is booting and its
   clock only moves when sensors come, so the server steps the resting vehicle and sends a batch
   every dt of wall time (x --prestart-speedup), like Gazebo before its first actuator message;
2. lockstep: after that, each batch waits for its answer (time_usec = the batch's HIL_SENSOR time,
   as PX4's lockstep clock gives it); the answer's controls drive exactly one physics step, then the
   next batch goes out. A further answer to a batch already stepped only updates the controls. (Should
   an autopilot answer with other times, only stale answers for STALE_FALLBACK_S: every answer steps.)

A batch is, in this order: HIL_GPS (when the GPS model has a fix due, 10 Hz), HIL_STATE_QUATERNION
(every step until asked otherwise), BATTERY_STATUS and EXTENDED_SYS_STATE (only if asked for with
SET_MESSAGE_INTERVAL, which PX4 never does: the built-ins' client uses them for the pack current and
the model's ground contact), then HIL_SENSOR, which closes it. HIL_SENSOR and HIL_GPS carry the
sensor models of aircraft/sensors.py (seeded noise); HIL_STATE_QUATERNION the truth, with
xacc/yacc/zacc the body-frame specific force in mG.

A new connection (PX4 restarted) restarts the physics at rest at home.

Per step this is the bridge's hot path: frames are packed by :mod:`aircraft.links.mavlink_frames`
(pymavlink's bytes, checked against :mod:`aircraft.links.reference`), answers decoded by
:class:`MavStream`, and in lockstep one blocking read per step waits for the answer (no select).
"""
from __future__ import annotations

import math
import select
import socket
import struct
import time
from collections import namedtuple

from pymavlink.dialects.v20 import common as mavlink

from aircraft.links import motors_from_controls
from aircraft.links.mavlink_frames import FramePacker

__all__ = ["BASE_PORT", "port_for", "HilServer", "FIELDS_ALL", "CLOCK_START_US", "GPS_EPOCH_US",
           "MSG_HIL_STATE_QUATERNION", "MSG_BATTERY_STATUS", "MSG_EXTENDED_SYS_STATE", "hil_batch_time"]

BASE_PORT = 4560
DEFAULT_RATE_HZ = 250.0
FIELDS_ALL = 0x1BFF                 # accel 0x7 | gyro 0x38 | mag 0x1C0 | baro 0x1A00 (no diff pressure)
CLOCK_START_US = 1_000_000          # HIL_SENSOR time of physics time 0 (PX4's clock starts at 1 s, not 0)
GPS_EPOCH_US = 1_704_067_200_000_000  # 2024-01-01T00:00:00Z: HIL_GPS time = this + simulation time
MSG_HIL_STATE_QUATERNION = 115
MSG_BATTERY_STATUS = 147
MSG_EXTENDED_SYS_STATE = 245
SIM_SYSID, SIM_COMPID = 1, 51
SEND_TIMEOUT_S = 5.0
RECV_WAKE_S = 0.2                   # a lockstep read gives up after this long to check silence and stop
STALE_FALLBACK_S = 1.0              # only answers older than the last batch for this long: stop matching times
_MG = 1000.0 / 9.80665


class MavStream:
    """MAVLink frames of a few message types out of a byte stream, decoded with struct (CRC checked).

    pymavlink's parser costs about 25 µs a message; this one a few, which matters at hundreds of
    lockstep steps per wall second. Messages come out as (name, namedtuple) with pymavlink's field
    names (arrays as tuples); other message ids are skipped. MAVLink 2 (and 1) frames; a signed
    frame's signature is skipped, not checked (this is a loopback link between local processes).
    """

    def __init__(self, classes) -> None:
        self._types = {}
        for cls in classes:
            lengths = list(cls.lengths)                      # wire order
            plan = []
            for order in cls.orders:                         # declaration order -> wire position
                plan.append((sum(lengths[:order]), lengths[order]))
            self._types[cls.id] = (cls.msgname, namedtuple(cls.msgname, cls.fieldnames), cls.unpacker,
                                   cls.unpacker.size, bytes([cls.crc_extra]), tuple(plan))
        self._buf = bytearray()
        self.bad = 0
        from pymavlink.dialects.v20.common import mcrf4xx
        self._crc = mcrf4xx

    def feed(self, data: bytes) -> list:
        """The messages of our types completed by `data`, in order (a partial frame waits for the rest)."""
        buf = self._buf
        buf += data
        out = []
        types = self._types
        crc_fn = self._crc
        while buf:
            b0 = buf[0]
            if b0 != 0xFD and b0 != 0xFE:
                i2, i1 = buf.find(0xFD), buf.find(0xFE)
                i = (min(i2, i1) if i1 >= 0 else i2) if i2 >= 0 else i1
                if i < 0:
                    buf.clear()
                    break
                del buf[:i]
                b0 = buf[0]
            v2 = b0 == 0xFD
            head = 10 if v2 else 6
            have = len(buf)
            if have < head:
                break
            plen = buf[1]
            total = head + plen + 2 + (13 if v2 and buf[2] & 1 else 0)
            if have < total:
                break
            msgid = (buf[7] | (buf[8] << 8) | (buf[9] << 16)) if v2 else buf[5]
            t = types.get(msgid)
            if t is None:
                # not one of ours: skip the frame if its length makes sense, else resync by one byte
                del buf[:total]
                continue
            name, tup, unpacker, size, extra, plan = t
            end = head + plen
            want = buf[end] | (buf[end + 1] << 8)
            body = bytes(buf[1:end]) + extra
            if (crc_fn(body, 0xFFFF) if crc_fn is not None else mavlink.x25crc(body).crc) != want:
                self.bad += 1
                del buf[:1]
                continue
            if plen >= size:
                vals = unpacker.unpack_from(buf, head)
            else:
                vals = unpacker.unpack(bytes(buf[head:end]) + bytes(size - plen))
            del buf[:total]
            out.append((name, tup(*[vals[s] if n == 1 else vals[s:s + n] for s, n in plan])))
        return out


def port_for(instance: int) -> int:
    """TCP port of PX4 instance N's simulator link."""
    return BASE_PORT + instance


def hil_batch_time(physics_time_s: float) -> int:
    """HIL_SENSOR time_usec of a physics time."""
    return CLOCK_START_US + int(round(physics_time_s * 1e6))


def _timeval(seconds: float) -> bytes:
    """struct timeval for SO_RCVTIMEO / SO_SNDTIMEO."""
    return struct.pack("ll", int(seconds), int(round((seconds % 1.0) * 1e6)))


def _i16(x: float) -> int:
    """round(x) clipped to +-32767 (an int16 field)."""
    v = round(x)
    return v if -32767 <= v <= 32767 else (32767 if v > 0 else -32767)


class _Intervals:
    """SET_MESSAGE_INTERVAL bookkeeping in simulation µs: None = off, 0 = every batch."""

    def __init__(self) -> None:
        self.interval: dict[int, int | None] = {MSG_HIL_STATE_QUATERNION: 0,
                                                MSG_BATTERY_STATUS: None, MSG_EXTENDED_SYS_STATE: None}
        self.next_us: dict[int, int] = {}
        self.watched = False          # BATTERY_STATUS or EXTENDED_SYS_STATE asked for (a built-in's extension)

    def set(self, msg_id: int, interval_us: float) -> bool:
        if msg_id not in self.interval:
            return False
        if interval_us < 0:
            self.interval[msg_id] = None
        elif interval_us == 0:
            self.interval[msg_id] = 0 if msg_id == MSG_HIL_STATE_QUATERNION else None
        else:
            self.interval[msg_id] = int(interval_us)
        self.next_us.pop(msg_id, None)
        self.watched = (self.interval[MSG_BATTERY_STATUS] is not None
                        or self.interval[MSG_EXTENDED_SYS_STATE] is not None)
        return True

    def due(self, msg_id: int, t_us: int) -> bool:
        iv = self.interval.get(msg_id)
        if iv is None:
            return False
        if iv == 0:
            return True
        nxt = self.next_us.get(msg_id)
        if nxt is None or t_us >= nxt:
            nxt = (nxt + iv) if nxt is not None else t_us + iv
            if nxt <= t_us:
                nxt = t_us + iv
            self.next_us[msg_id] = nxt
            return True
        return False


class HilServer:
    """Serves a PhysicsCore to one PX4 (or built-in) over TCP, lockstep on HIL_SENSOR time."""

    def __init__(self, opts, core=None):
        from aircraft.physics import PhysicsCore
        from aircraft.sensors import Sensors

        self.opts = opts
        self.core = core or PhysicsCore(opts.home, opts.wind, rate_hz=opts.rate_hz or DEFAULT_RATE_HZ,
                                        rest=getattr(opts, "rest", "hold"))
        self._Sensors = Sensors
        self.sensors = Sensors(opts.seed)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((opts.host, opts.port if opts.port is not None else port_for(opts.instance)))
        self.listener.listen(1)
        self.address = self.listener.getsockname()
        self.mav = mavlink.MAVLink(None, srcSystem=SIM_SYSID, srcComponent=SIM_COMPID)
        self._gps = FramePacker(mavlink.MAVLink_hil_gps_message, SIM_SYSID, SIM_COMPID)
        self._hsq = FramePacker(mavlink.MAVLink_hil_state_quaternion_message, SIM_SYSID, SIM_COMPID)
        self._battery = FramePacker(mavlink.MAVLink_battery_status_message, SIM_SYSID, SIM_COMPID)
        self._ext = FramePacker(mavlink.MAVLink_extended_sys_state_message, SIM_SYSID, SIM_COMPID)
        self._sensor = FramePacker(mavlink.MAVLink_hil_sensor_message, SIM_SYSID, SIM_COMPID)
        self.intervals = _Intervals()
        self.connections = 0
        self.batches = 0
        self.answers = 0
        self.lockstep = False
        self.match_time = True
        self.stale_answers = 0
        self.last_batch_us = 0
        self.conn: socket.socket | None = None
        self.gate = None
        if getattr(opts, "gate", None):
            from aircraft.gate import Gate
            self.gate = Gate(opts.gate)

    def describe(self) -> str:
        return f"rate={self.core.rate_hz:g}Hz"

    # ------------------------------------------------------------------ encoding
    def batch(self, state) -> bytes:
        """The messages of one step, HIL_SENSOR last (the bytes of aircraft.links.reference.pymavlink_batch)."""
        t = state.time_s
        t_us = CLOCK_START_US + round(t * 1e6)
        iv = self.intervals
        sens = self.sensors
        out = b""
        fix = sens.gps(state) if t + 1e-9 >= sens.gps_due_s else None
        if fix is not None:
            vn, ve, vd = fix.vel_ned
            ground = math.hypot(vn, ve)
            cog = round(math.degrees(math.atan2(ve, vn)) * 100.0) % 36000 if ground > 0.2 else 65535
            out = self._gps.pack(
                GPS_EPOCH_US + round(t * 1e6), round(fix.lat_deg * 1e7), round(fix.lon_deg * 1e7),
                round(fix.alt_m * 1000.0), min(65534, round(fix.eph_m * 100.0)),
                min(65534, round(fix.epv_m * 100.0)), min(65534, round(ground * 100.0)),
                _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), cog, fix.fix_type, fix.satellites, 0, 0)
        if iv.due(MSG_HIL_STATE_QUATERNION, t_us):
            v, w, a = state.vel_ned, state.wind_ned, state.accel_body
            air = math.sqrt((v[0] - w[0]) ** 2 + (v[1] - w[1]) ** 2 + (v[2] - w[2]) ** 2)
            g, q = state.gyro, state.quat
            speed = min(65535, round(air * 100.0))
            out += self._hsq.pack(
                t_us, q[0], q[1], q[2], q[3], g[0], g[1], g[2],
                round(state.lat_deg * 1e7), round(state.lon_deg * 1e7), round(state.alt_m * 1000.0),
                _i16(v[0] * 100.0), _i16(v[1] * 100.0), _i16(v[2] * 100.0), speed, speed,
                _i16(a[0] * _MG), _i16(a[1] * _MG), _i16(a[2] * _MG))
        if iv.watched:
            core = self.core
            if iv.due(MSG_BATTERY_STATUS, t_us):
                mv = min(65534, round(core.battery_voltage_v * 1000.0))
                out += self._battery.pack(-1, -1, 32767, mv, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535,
                                          65535, _i16(core.battery_current_a * 100.0), 0, 1, 2, -1, 0, 0, 0, 0, 0,
                                          0, 0, 0)
            if iv.due(MSG_EXTENDED_SYS_STATE, t_us):
                out += self._ext.pack(0, 1 if state.on_ground else 2)
        (ax, ay, az), (gx, gy, gz) = sens.imu_raw(state)
        mx, my, mz = sens.mag_raw(state)
        pressure, temperature, alt = sens.baro_raw(state)
        out += self._sensor.pack(t_us, ax, ay, az, gx, gy, gz, mx, my, mz, pressure, 0.0, alt, temperature,
                                 FIELDS_ALL, 0)
        self.batches += 1
        self.last_batch_us = t_us
        return out

    # ------------------------------------------------------------------ a connection
    def _on_message(self, t: str, m) -> None:
        if t == "HIL_ACTUATOR_CONTROLS":
            self.answers += 1
            self._answer = m
        elif t == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.intervals.set(int(m.param1), m.param2)

    def _read(self, conn: socket.socket, rx) -> bool | None:
        """Read what is there (waiting up to RECV_WAKE_S); False when the peer closed, None if nothing came."""
        try:
            data = conn.recv(65536)
        except (BlockingIOError, InterruptedError, socket.timeout):
            return None
        except OSError:
            return False
        if not data:
            return False
        self.core.heard()
        for name, m in rx.feed(data):
            self._on_message(name, m)
        self.core.bad_packets = rx.bad
        return True

    def session(self, conn: socket.socket, stopper) -> None:
        """Run one connection until it closes or we are told to stop."""
        core = self.core
        opts = self.opts
        if not core.fresh:
            core.restart()
        self.sensors = self._Sensors(opts.seed)
        self.intervals = _Intervals()
        self.lockstep = False
        self.match_time = True
        self._answer = None
        self._controls = (0.0, 0.0, 0.0, 0.0)
        self._stale_since = None
        rx = MavStream((mavlink.MAVLink_hil_actuator_controls_message, mavlink.MAVLink_command_long_message))
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # Blocking, with kernel timeouts: a send blocked for SEND_TIMEOUT_S ends the session; in lockstep
        # one recv per step waits for the answer (up to RECV_WAKE_S, then the silence check), no select
        conn.settimeout(None)
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, _timeval(SEND_TIMEOUT_S))
        conn.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _timeval(RECV_WAKE_S))
        self.conn = conn
        core.heard()
        pace = core.dt / max(1e-3, opts.prestart_speedup)
        # read PX4's opening HEARTBEAT / SET_MESSAGE_INTERVAL if it is already there
        r, _, _ = select.select((conn,), (), (), 0.02)
        if r and self._read(conn, rx) is False:
            return
        try:
            conn.sendall(self.batch(core.state))
        except OSError:
            return
        next_free = time.monotonic() + pace
        while not stopper():
            if self.lockstep:
                r = self._read(conn, rx)         # waits for the answer (None: RECV_WAKE_S without one)
                if r is False:
                    return
            else:
                r, _, _ = select.select((conn,), (), (), max(0.0, next_free - time.monotonic()))
                if r and self._read(conn, rx) is False:
                    return
            now = time.monotonic()
            motors = None
            ans = self._answer
            if ans is not None:
                self._answer = None
                self._controls = motors_from_controls(ans.controls, bool(ans.mode & 128))
                if not self.lockstep:
                    self.lockstep = True             # PX4 is up: from now on one step per answered batch
                    motors = self._controls
                elif not self.match_time or ans.time_usec == 0 or ans.time_usec >= self.last_batch_us:
                    motors = self._controls
                else:                                # a second answer to a batch already stepped
                    self.stale_answers += 1
                    if self._stale_since is None:
                        self._stale_since = now
            if motors is None and self._stale_since is not None and now - self._stale_since > STALE_FALLBACK_S:
                self.match_time = False
                core.log("HIL_ACTUATOR_CONTROLS.time_usec does not match the HIL_SENSOR time it answers: "
                         "stepping on every answer from now on")
                motors = self._controls
            if motors is None and not self.lockstep and now >= next_free:
                motors = (0.0, 0.0, 0.0, 0.0)
                next_free += pace
            if motors is None:
                if self.lockstep and not r and core.check_silence(opts.silent_report_s, opts.silent_exit_s):
                    stopper.stop, stopper.code = True, 3
                    core.log(f"ending: autopilot silent for over {opts.silent_exit_s:g} s")
                continue
            self._stale_since = None
            gate = self.gate
            if gate is not None:
                t = core.vehicle.time_s
                if not gate.allows(t + core.dt):
                    if not gate.hold(t, t + core.dt, stopper):
                        return
                    next_free = time.monotonic() + pace      # no burst of free-running steps after a hold
            state = core.step(motors)
            try:
                conn.sendall(self.batch(state))
            except OSError:              # includes the send timeout: the peer stopped reading
                core.log(f"cannot send to the autopilot (sim time {core.vehicle.time_s:.3f} s): closing")
                return

    def serve(self, stopper) -> None:
        while not stopper():
            r, _, _ = select.select((self.listener,), (), (), 0.2)
            if not r:
                continue
            try:
                conn, _addr = self.listener.accept()
            except OSError:
                continue
            self.connections += 1
            self.core.log(f"autopilot connected (connection {self.connections})")
            try:
                self.session(conn, stopper)
            finally:
                self.conn = None
                conn.close()
            if not stopper():
                self.core.log(f"autopilot disconnected at sim time {self.core.vehicle.time_s:.3f} s")
            self.clean_stale()

    def clean_stale(self) -> None:
        """Remove the sockets a PX4 that just went away leaves behind (it closes our link as it exits)."""
        from aircraft.physics import remove_when_stale
        for path in getattr(self.opts, "stale", ()):
            remove_when_stale(path, wait_s=1.0)

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.listener.close()
        if self.gate is not None:
            self.gate.close()
