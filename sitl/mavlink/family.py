"""How each autopilot family looks on the wire: identity, mode encodings and mission-protocol quirks.

Follows ArduPilot 90700977 (ArduCopter/mode.h Mode::Number, libraries/GCS_MAVLink/MAVLink_routing.cpp)
and PX4 02e73e3b (src/modules/commander/px4_custom_mode.h, src/modules/mavlink/mavlink_receiver.cpp's
target checks), as seen on the shared builds' telemetry.

The built-in autopilots copy these from the real ArduCopter and PX4 (see ../shared/PROTOCOLS.md),
so a ground station that flies the built-ins also flies the real binaries.
"""
from __future__ import annotations

from dataclasses import dataclass, field

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_COMP_ID_ALL = 0
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_MISSIONPLANNER = 190
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520

COMMAND_MESSAGES = frozenset({"COMMAND_LONG", "COMMAND_INT"})
MISSION_MESSAGES = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST",
                              "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL",
                              "MISSION_SET_CURRENT", "MISSION_ACK"})
PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})

# MAV_SYS_STATUS_SENSOR bits used below
SENSOR_Z_ALTITUDE_CONTROL = 0x2000
SENSOR_XY_POSITION_CONTROL = 0x4000
SENSOR_GEOFENCE = 0x100000
SENSOR_LOGGING = 0x1000000
SENSOR_PREARM_CHECK = 0x10000000

# ArduCopter custom_mode numbers (flight_mode.h / Copter parameter FLTMODE1 list).
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5,
    "RTL": 6, "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21,
}

# PX4 (main, sub) mode numbers (px4_custom_mode.h).
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ACRO": (5, 0), "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
    "AUTO.READY": (4, 1), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5), "AUTO.LAND": (4, 6),
}


@dataclass(frozen=True)
class SensorBits:
    """SYS_STATUS onboard_control_sensors_{present,enabled,health} as the real family reports them.

    Read from the real builds' telemetry (../shared/autopilots, SITL at rest and flying). ArduCopter:
    GEOFENCE present and healthy but not enabled (FENCE_ENABLE 0; MAVProxy says "fence breach" when the
    health bit is clear), Z/XY control enabled in the modes that control them, LOGGING enabled from the
    first arming on (LOG_DISARMED 0), PREARM_CHECK healthy. PX4: constant, health bits beyond the
    present ones (its health report), no geofence bit.
    """

    present: int
    enabled: int                   # in a mode without automatic altitude or position control, before arming
    health: int
    position_modes: frozenset[str] = frozenset()   # modes that control altitude and position (adds Z | XY)
    altitude_modes: frozenset[str] = frozenset()   # modes that control altitude only (adds Z)
    enabled_once_armed: int = 0    # enabled from the first arming on

    def bits(self, mode: str, armed_before: bool) -> tuple[int, int, int]:
        """(present, enabled, health) in this mode, after an arming or not."""
        control = 0
        if mode in self.position_modes:
            control = SENSOR_Z_ALTITUDE_CONTROL | SENSOR_XY_POSITION_CONTROL
        elif mode in self.altitude_modes:
            control = SENSOR_Z_ALTITUDE_CONTROL
        enabled = self.enabled | control | (self.enabled_once_armed if armed_before else 0)
        return self.present, enabled, self.health | control


ARDUCOPTER_SENSORS = SensorBits(
    present=0x5331FC2F, enabled=0x52219C2F, health=0x57319C2F,
    position_modes=frozenset({"AUTO", "GUIDED", "LOITER", "RTL", "CIRCLE", "LAND", "POSHOLD", "BRAKE",
                              "SMART_RTL"}),
    altitude_modes=frozenset({"ALT_HOLD"}), enabled_once_armed=SENSOR_LOGGING)
PX4_SENSORS = SensorBits(present=0x0300C02F, enabled=0x0301C02F, health=0x1320C83F)


@dataclass(frozen=True)
class Family:
    """The wire identity of one autopilot family as a built-in mimics it."""

    name: str
    autopilot: int                 # HEARTBEAT.autopilot
    home_is_item0: bool            # ArduPilot: mission seq 0 is home, real items start at 1
    request_int: bool              # PX4 asks for items with MISSION_REQUEST_INT; ArduPilot with MISSION_REQUEST
    servo_interval_s: float        # default SERVO_OUTPUT_RAW period until a GCS asks for more
    upload_item_timeout_s: float   # re-request an item not received within this (wall seconds)
    upload_abort_s: float          # give up an upload after this long without an item (wall seconds)
    mission_start_any_params: bool  # PX4 honours MISSION_START p1; ArduCopter only accepts (0, 0)
    sensors: SensorBits = ARDUCOPTER_SENSORS
    data_streams: bool = False     # honours REQUEST_DATA_STREAM (ArduPilot does; PX4 ignores it)
    param_file: bool = False       # serves @PARAM/param.pck over MAVFTP (ArduPilot); else every FTP request is NAKed
    modes: dict[str, int] = field(default_factory=dict)

    def accepts(self, kind: str, target_system: int, target_component: int, sysid: int,
                compid: int = MAV_COMP_ID_AUTOPILOT1, command: int = 0) -> bool:
        """True if this family's autopilot handles a message of type `kind` addressed to (system, component).

        ArduPilot (MAVLink_routing): system 0 or ours and component 0 or ours, for every message. PX4:
        commands, mission and parameter messages need our system id itself (0 is not enough), a mission
        message may also go to MAV_COMP_ID_MISSIONPLANNER (190), the capability requests to any
        component; everything else as ArduPilot. A message for someone else is dropped without an answer.
        """
        broadcast_ok = target_system in (0, sysid) and target_component in (MAV_COMP_ID_ALL, compid)
        if self.name != "px4":
            return broadcast_ok
        if kind in COMMAND_MESSAGES:
            if command in (MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_REQUEST_PROTOCOL_VERSION):
                return target_system in (0, sysid)
            return target_system == sysid and target_component in (MAV_COMP_ID_ALL, compid)
        if kind in MISSION_MESSAGES:
            return target_system == sysid and target_component in (MAV_COMP_ID_ALL, compid, MAV_COMP_ID_MISSIONPLANNER)
        if kind in PARAM_MESSAGES:
            return target_system == sysid and target_component in (MAV_COMP_ID_ALL, compid)
        return broadcast_ok

    def custom_mode(self, mode: str) -> int:
        """HEARTBEAT.custom_mode of a mode name."""
        if self.name == "px4":
            main, sub = PX4_MODES[mode]
            return (main << 16) | (sub << 24)
        return ARDUCOPTER_MODES[mode]

    def mode_from_custom(self, custom_mode: int) -> str | None:
        """Mode name of a SET_MODE custom_mode word, or None if unknown."""
        if self.name == "px4":
            return self.mode_from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
        for name, number in ARDUCOPTER_MODES.items():
            if number == custom_mode:
                return name
        return None

    def mode_from_main_sub(self, main: int, sub: int) -> str | None:
        """Mode name of DO_SET_MODE params (p2 main/custom mode, p3 sub mode)."""
        if self.name != "px4":
            return self.mode_from_custom(main)
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or (main != 4 and s == 0)):
                return name
        return None


ARDUCOPTER = Family(
    name="arducopter", autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA, home_is_item0=True, request_int=False,
    servo_interval_s=0.02, upload_item_timeout_s=1.0, upload_abort_s=8.0, mission_start_any_params=False,
    sensors=ARDUCOPTER_SENSORS, data_streams=True, param_file=True,
)
PX4 = Family(
    name="px4", autopilot=MAV_AUTOPILOT_PX4, home_is_item0=False, request_int=True,
    servo_interval_s=1.0, upload_item_timeout_s=0.25, upload_abort_s=5.0, mission_start_any_params=True,
    sensors=PX4_SENSORS, data_streams=False, param_file=False,
)

FAMILIES: dict[str, Family] = {"arducopter": ARDUCOPTER, "px4": PX4}
