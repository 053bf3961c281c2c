"""The telemetry streams: which messages, how often, and what each one says.

Follows each family's stream handling: ArduPilot's GCS_MAVLINK stream rates, SET_MESSAGE_INTERVAL
and REQUEST_DATA_STREAM groups (libraries/GCS_MAVLink/GCS_Common.cpp, ArduCopter/GCS_MAVLink_Copter.cpp
at ArduPilot 90700977) and PX4's per-message intervals (src/modules/mavlink/mavlink_main.cpp
configure_streams, MavlinkStream at PX4 02e73e3b). Every timestamp is simulation time.
"""
from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home, geodetic_from_ned
from sitl.core import FlightStack
from sitl.mavlink.family import Family
from sitl.mavlink.frames import Frame
from sitl.mavlink.telemetry import Telemetry

MAV_TYPE_QUADROTOR = 2
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MODE_FLAG_ARMED = 128
MODE_FLAG_CUSTOM = 1
MODE_FLAG_STABILIZE = 16
MODE_FLAG_GUIDED = 8
MODE_FLAG_AUTO = 4
AUTO_MODES = ("AUTO", "AUTO.MISSION", "AUTO.LOITER", "AUTO.RTL", "AUTO.LAND", "AUTO.TAKEOFF", "RTL")
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
UNIX_EPOCH_US = 1_767_225_600_000_000   # 2026-01-01T00:00:00Z: simulation time 0 as UTC (deterministic)

# Default stream periods in seconds (simulation time). SERVO_OUTPUT_RAW comes from the family.
DEFAULT_STREAMS: dict[str, float] = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "SYSTEM_TIME": 1.0, "GPS_RAW_INT": 0.2, "ATTITUDE": 0.1,
    "GLOBAL_POSITION_INT": 0.1, "LOCAL_POSITION_NED": 0.1, "BATTERY_STATUS": 1.0, "MISSION_CURRENT": 1.0,
    "EXTENDED_SYS_STATE": 1.0, "VFR_HUD": 0.25, "HOME_POSITION": 5.0,
}
MSG_IDS: dict[str, int] = {
    "HEARTBEAT": 0, "SYS_STATUS": 1, "SYSTEM_TIME": 2, "GPS_RAW_INT": 24, "ATTITUDE": 30,
    "LOCAL_POSITION_NED": 32, "GLOBAL_POSITION_INT": 33, "SERVO_OUTPUT_RAW": 36, "MISSION_CURRENT": 42,
    "VFR_HUD": 74, "AUTOPILOT_VERSION": 148, "BATTERY_STATUS": 147, "HOME_POSITION": 242,
    "EXTENDED_SYS_STATE": 245,
}
NAMES_BY_ID = {v: k for k, v in MSG_IDS.items()}

# REQUEST_DATA_STREAM groups as ArduCopter fills them (GCS_MAVLink_Copter.cpp, the STREAM_*_msgs tables),
# restricted to what a built-in sends: RAW_SENSORS (1) holds RAW_IMU / SCALED_PRESSURE (not modelled),
# Copter has no RAW_CONTROLLER (4) group, and HEARTBEAT, EXTENDED_SYS_STATE, HOME_POSITION are in none.
# MAV_DATA_STREAM_ALL (0) sets every group.
DATA_STREAMS: dict[int, tuple[str, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: (),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT"),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW",),
    mavlink.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS"),
}
MIN_PERIOD_US = 2500             # the fastest a stream goes: once per physics step at 400 Hz


class Streams:
    """Each stream's period and next due time on the stream clock (simulation time while flying)."""

    def __init__(self, family: Family) -> None:
        self.family = family
        self.periods_us: dict[str, int] = {k: int(v * 1e6) for k, v in DEFAULT_STREAMS.items()}
        self.periods_us["SERVO_OUTPUT_RAW"] = int(family.servo_interval_s * 1e6)
        self.next_due_us: dict[str, int] = {k: 0 for k in self.periods_us}
        self.next_any_us = 0
        self.clock_us = 0          # the stream clock: simulation time while flying, wall-paced while idle

    def realign(self, now_us: int) -> None:
        """Restart every stream's schedule at now: makes sample phases independent of idle wall time."""
        for k in self.next_due_us:
            self.next_due_us[k] = now_us
        self.next_any_us = now_us
        self.clock_us = now_us

    def emit_due(self, now_us: int, emit: Callable[[str], None]) -> None:
        """emit(name) for every stream due at `now_us`, in the streams' order; schedule each one's next time."""
        nxt = 1 << 62
        periods = self.periods_us
        dues = self.next_due_us
        for name, due in dues.items():
            period = periods[name]
            if period <= 0:
                continue
            if now_us >= due:
                emit(name)
                due = due + period if due + period > now_us else now_us + period
                dues[name] = due
            if due < nxt:
                nxt = due
        self.next_any_us = nxt

    def set_interval(self, msg_id: int, interval_us: float) -> tuple[int, str]:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 the default, else the period (at least MIN_PERIOD_US)."""
        name = NAMES_BY_ID.get(msg_id)
        if name is None or name == "AUTOPILOT_VERSION":
            return mavlink.MAV_RESULT_DENIED, ""
        if interval_us < 0:
            period = 0
        elif interval_us == 0:
            period = int((self.family.servo_interval_s if name == "SERVO_OUTPUT_RAW"
                          else DEFAULT_STREAMS[name]) * 1e6)
        else:
            period = max(int(interval_us), MIN_PERIOD_US)
        self.set_period(name, period)
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def request_data_stream(self, stream_id: int, rate_hz: int, start_stop: int) -> None:
        """REQUEST_DATA_STREAM as ArduPilot handles it: every message of the group(s) at 1000 // rate ms, 0 or stop = off.

        No answer is sent (ArduPilot sends none); a later SET_MESSAGE_INTERVAL overrides it per message.
        """
        if start_stop not in (0, 1):
            return
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = [n for group in DATA_STREAMS.values() for n in group]
        else:
            names = list(DATA_STREAMS.get(stream_id, ()))
        rate = rate_hz if start_stop == 1 else 0
        period = max(MIN_PERIOD_US, min(60000, 1000 // rate) * 1000) if rate > 0 else 0
        for name in names:
            self.set_period(name, period)

    def set_period(self, name: str, period_us: int) -> None:
        """Stream `name` every period_us of the stream clock from now on (0: not at all)."""
        self.periods_us[name] = period_us
        self.next_due_us[name] = self.clock_us
        self.next_any_us = min(self.next_any_us, self.clock_us)


class Messages:
    """The messages a built-in sends, built from the telemetry, the stack's state and the mission's size."""

    def __init__(self, family: Family, stack: FlightStack, home: Home, telemetry: Telemetry, sysid: int,
                 mission_count: Callable[[], int]) -> None:
        self.family = family
        self.stack = stack
        self.home = home
        self.tm = telemetry
        self.sysid = sysid
        self._mission_count = mission_count
        self._armed_before = False     # SYS_STATUS: ArduPilot's logging is enabled from the first arming on
        self.build: dict[str, Callable[[], object]] = {
            "HEARTBEAT": self.heartbeat, "SYS_STATUS": self.sys_status, "SYSTEM_TIME": self.system_time,
            "GPS_RAW_INT": self.gps_raw, "ATTITUDE": self.attitude, "GLOBAL_POSITION_INT": self.global_pos,
            "LOCAL_POSITION_NED": self.local_pos, "SERVO_OUTPUT_RAW": self.servo, "BATTERY_STATUS": self.battery,
            "MISSION_CURRENT": self.mission_current, "EXTENDED_SYS_STATE": self.ext_state,
            "VFR_HUD": self.vfr_hud, "HOME_POSITION": self.home_position,
            "AUTOPILOT_VERSION": self.autopilot_version,
        }
        # the high-rate streams: encoded from their arguments (same bytes, no message object)
        self.fast: dict[str, tuple[Frame, Callable[[], tuple]]] = {
            "SERVO_OUTPUT_RAW": (Frame(mavlink.MAVLink_servo_output_raw_message), self.servo_args),
            "ATTITUDE": (Frame(mavlink.MAVLink_attitude_message), self.attitude_args),
            "GLOBAL_POSITION_INT": (Frame(mavlink.MAVLink_global_position_int_message), self.global_pos_args),
            "LOCAL_POSITION_NED": (Frame(mavlink.MAVLink_local_position_ned_message), self.local_pos_args),
            "GPS_RAW_INT": (Frame(mavlink.MAVLink_gps_raw_int_message), self.gps_raw_args),
            "VFR_HUD": (Frame(mavlink.MAVLink_vfr_hud_message), self.vfr_hud_args),
        }

    def _boot_ms(self) -> int:
        return self.tm.time_us // 1000

    def heartbeat(self):
        """HEARTBEAT: the family's identity, its mode word and the armed flag."""
        st = self.stack
        base = MODE_FLAG_CUSTOM | MODE_FLAG_STABILIZE
        if st.mode in AUTO_MODES:
            base |= MODE_FLAG_AUTO | MODE_FLAG_GUIDED
        elif st.mode == "GUIDED":
            base |= MODE_FLAG_GUIDED
        if st.armed:
            base |= MODE_FLAG_ARMED
        return mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_QUADROTOR, self.family.autopilot, base, self.family.custom_mode(st.mode),
            MAV_STATE_ACTIVE if st.armed else MAV_STATE_STANDBY, 3)

    def sys_status(self):
        """SYS_STATUS: the family's sensor bits in this mode, the battery."""
        tm = self.tm
        self._armed_before = self._armed_before or self.stack.armed
        present, enabled, health = self.family.sensors.bits(self.stack.mode, self._armed_before)
        return mavlink.MAVLink_sys_status_message(
            present, enabled, health, 100, int(tm.battery_v * 1000), int(tm.battery_a * 100), tm.remaining_pct,
            0, 0, 0, 0, 0, 0)

    def system_time(self):
        return mavlink.MAVLink_system_time_message(UNIX_EPOCH_US + self.tm.time_us, self._boot_ms())

    def _latlonalt(self) -> tuple[float, float, float]:
        n, e, d = self.tm.est.pos_ned
        return geodetic_from_ned(self.home, n, e, d)

    def gps_raw_args(self) -> tuple:
        g = self.tm.gps
        if g is None:
            lat, lon, alt = self._latlonalt()
            vn, ve, _ = self.tm.est.vel_ned
            fix, eph, sats = 3, 80, 10
        else:
            lat, lon, alt = g.lat_deg, g.lon_deg, g.alt_m
            vn, ve, _ = g.vel_ned
            fix, eph, sats = g.fix_type, int(g.eph_m * 100), g.satellites
        cog = int(math.degrees(math.atan2(ve, vn)) % 360 * 100)
        return (self.tm.time_us, fix, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), eph, eph,
                int(math.hypot(vn, ve) * 100), cog, sats)

    def gps_raw(self):
        return mavlink.MAVLink_gps_raw_int_message(*self.gps_raw_args())

    def attitude_args(self) -> tuple:
        e = self.tm.est
        r, p, y = e.euler
        return (self._boot_ms(), r, p, y, *e.gyro)

    def attitude(self):
        return mavlink.MAVLink_attitude_message(*self.attitude_args())

    def global_pos_args(self) -> tuple:
        e = self.tm.est
        lat, lon, alt = self._latlonalt()
        vn, ve, vd = e.vel_ned
        hdg = int(math.degrees(e.euler[2]) % 360 * 100)
        return (self._boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(-e.pos_ned[2] * 1000),
                int(vn * 100), int(ve * 100), int(vd * 100), hdg)

    def global_pos(self):
        return mavlink.MAVLink_global_position_int_message(*self.global_pos_args())

    def local_pos_args(self) -> tuple:
        e = self.tm.est
        return (self._boot_ms(), *e.pos_ned, *e.vel_ned)

    def local_pos(self):
        return mavlink.MAVLink_local_position_ned_message(*self.local_pos_args())

    def servo_args(self) -> tuple:
        p = self.tm.pwm
        return (self.tm.time_us & 0xFFFFFFFF, 0, p[0], p[1], p[2], p[3], 0, 0, 0, 0)

    def servo(self):
        return mavlink.MAVLink_servo_output_raw_message(*self.servo_args())

    def battery(self):
        tm = self.tm
        cells = int(tm.battery_v * 1000 / 3)
        return mavlink.MAVLink_battery_status_message(
            0, 1, 3, 2500, [cells, cells, cells] + [65535] * 7, int(tm.battery_a * 100),
            int(tm.consumed_mah), -1, tm.remaining_pct)

    def mission_current(self):
        st = self.stack
        return mavlink.MAVLink_mission_current_message(st.mission_seq, self._mission_count(), int(st.mission_state), 0)

    def ext_state(self):
        return mavlink.MAVLink_extended_sys_state_message(0, int(self.stack.landed_state))

    def vfr_hud_args(self) -> tuple:
        e = self.tm.est
        vn, ve, vd = e.vel_ned
        throttle = int(sum(self.tm.pwm) / 4 - 1000) // 10
        return (math.hypot(vn, ve), math.hypot(vn, ve), int(math.degrees(e.euler[2]) % 360), max(0, throttle),
                self.home.alt_m - e.pos_ned[2], -vd)

    def vfr_hud(self):
        return mavlink.MAVLink_vfr_hud_message(*self.vfr_hud_args())

    def home_position(self):
        h = self.home
        return mavlink.MAVLink_home_position_message(
            int(h.lat_deg * 1e7), int(h.lon_deg * 1e7), int(h.alt_m * 1000), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.tm.time_us)

    def autopilot_version(self):
        """AUTOPILOT_VERSION: the family's version word and capabilities (FTP where it serves a file)."""
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255 if self.family.name == "arducopter" else \
            (1 << 24) | (15 << 16) | (0 << 8) | 255
        capabilities = CAPABILITIES | (mavlink.MAV_PROTOCOL_CAPABILITY_FTP if self.family.param_file else 0)
        return mavlink.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x0C5D1FF000000000 + self.sysid)
