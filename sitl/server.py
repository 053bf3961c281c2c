"""The MAVLink face of a built-in autopilot: streams, commands, modes, parameters, the mission protocol.

A ground station sees what it sees on a real ArduCopter or PX4: the family's HEARTBEAT identity
and mode encoding, its SYS_STATUS sensor bits, its mission quirks, its default stream rates (and
REQUEST_DATA_STREAM on the ArduCopter-like), its MAVLink routing (target system and component) and
its answer to MAVFTP (the ArduCopter-like serves @PARAM/param.pck; the PX4-like refuses at once).
Every timestamp is simulation time. Malformed or hostile packets are counted and dropped, never fatal.
"""
from __future__ import annotations

import inspect
import math
import operator
import select
import socket
import struct
import time
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from aircraft.geo import Home, geodetic_from_ned
from sitl.core import Estimate, FlightStack, LandedState, MissionState, param_spelling
from sitl.family import Family
from sitl.mission_protocol import MissionServer

MAV_TYPE_QUADROTOR = 2
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MODE_FLAG_ARMED = 128
MODE_FLAG_CUSTOM = 1
MODE_FLAG_STABILIZE = 16
MODE_FLAG_GUIDED = 8
MODE_FLAG_AUTO = 4
FORCE_MAGIC = 21196
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
MAX_DATAGRAM = 1400     # bytes of batched frames in one UDP datagram: under a 1500-byte Ethernet MTU
UNIX_EPOCH_US = 1_767_225_600_000_000   # 2026-01-01T00:00:00Z: simulation time 0 as UTC (deterministic)
MAX_PEERS = 4
RETRANSMIT_WINDOW_S = 6.0        # a COMMAND_LONG retry (confirmation > 0) within this of the original is a duplicate



def statustext_chunks(severity: int, text: str, text_id: int) -> list:
    """The STATUSTEXT messages of one text: one with id 0 if it fits in 50 bytes, else 50-byte chunks of `text_id`."""
    data = text.encode()
    if len(data) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, data)]
    return [mavlink.MAVLink_statustext_message(severity, data[i:i + 50], text_id, seq)
            for seq, i in enumerate(range(0, len(data), 50))]

class Telemetry:
    """What the shell last measured, for the streams: filled every physics step (cheap assignments).

    `pwm` and `battery_v` are derived from the motor commands, the current and the charge when a
    stream reads them (the same values as if they were computed every step).
    """

    __slots__ = ("time_us", "est", "motors", "gps", "battery_a", "consumed_mah", "capacity_mah")

    def __init__(self, time_us: int = 0, est: Estimate | None = None,
                 motors: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0), gps: object | None = None,
                 battery_a: float = 0.0, consumed_mah: float = 0.0, capacity_mah: float = 5100.0) -> None:
        self.time_us = time_us
        self.est = est if est is not None else Estimate()
        self.motors = motors              # the stack's outputs 0..1, canonical order
        self.gps = gps                    # aircraft.sensors.GpsSample of the last fix
        self.battery_a = battery_a
        self.consumed_mah = consumed_mah
        self.capacity_mah = capacity_mah

    @property
    def pwm(self) -> tuple[int, int, int, int]:
        m = self.motors
        return (int(1000.5 + 1000.0 * m[0]), int(1000.5 + 1000.0 * m[1]),
                int(1000.5 + 1000.0 * m[2]), int(1000.5 + 1000.0 * m[3]))

    @property
    def battery_v(self) -> float:
        return 12.6 - 2.1 * min(1.0, self.consumed_mah / self.capacity_mah) - 0.015 * self.battery_a


@dataclass
class Stats:
    """Link counters, printed on exit."""

    rx: int = 0
    tx: int = 0            # frames sent (a frame to two ground stations counts twice)
    datagrams: int = 0     # UDP datagrams those frames went in
    bad: int = 0
    ignored: int = 0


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


_HEADER = struct.Struct("<BBBBBBBHB")
_mcrf4xx = getattr(mavlink, "mcrf4xx", None)     # the C CRC pymavlink's x25crc uses when it has it
_CRC = struct.Struct("<H")


class _Frame:
    """One message type encoded straight from its constructor arguments, byte for byte as pymavlink's
    ``msg.pack(mav)`` does on an unsigned MAVLink 2 link: header with the link's seq and ids, the payload
    in wire order without trailing zeros (at least one byte), CRC-16/MCRF4XX with the type's crc_extra.
    Saves building the message object for the high-rate streams; a signing link falls back to pymavlink."""

    def __init__(self, cls) -> None:
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        names = [q.name for q in params]
        if names != list(cls.fieldnames) or any(cls.array_lengths):
            raise ValueError(f"{cls.msgname}: not a flat message")
        self.cls = cls
        self.defaults = tuple(q.default for q in params)
        self.wire = operator.itemgetter(*(names.index(n) for n in cls.ordered_fieldnames))
        self.body = cls.unpacker
        self.crc_extra = struct.pack("B", cls.crc_extra)
        self.msg_id = cls.id

    def encode(self, mav, args: tuple) -> bytes:
        if mav.signing.sign_outgoing:
            return self.cls(*args).pack(mav)
        if len(args) < len(self.defaults):
            args = args + self.defaults[len(args):]
        payload = self.body.pack(*self.wire(args))
        p = payload.rstrip(b"\x00") or payload[:1]
        mid = self.msg_id
        head = _HEADER.pack(253, len(p), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, mid & 0xFFFF, mid >> 16)
        if _mcrf4xx is not None:
            crc = _mcrf4xx(head[1:] + p + self.crc_extra, 0xFFFF)
        else:
            c = mavlink.x25crc(head[1:] + p)
            c.accumulate(self.crc_extra)
            crc = c.crc
        return head + p + _CRC.pack(crc)


# ---------------------------------------------------------------------- MAVFTP
# The FILE_TRANSFER_PROTOCOL payload (mavlink.io/en/services/ftp.html): seq uint16, session, opcode, size,
# req_opcode, burst_complete, padding (uint8 each), offset uint32, then data[239]; little-endian.
FTP_HEADER = struct.Struct("<HBBBBBBI")
FTP_PAYLOAD_LEN = 251
FTP_DATA_MAX = FTP_PAYLOAD_LEN - FTP_HEADER.size      # 239
(FTP_NONE, FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS, FTP_LIST_DIRECTORY, FTP_OPEN_FILE_RO, FTP_READ_FILE,
 FTP_CREATE_FILE, FTP_WRITE_FILE, FTP_REMOVE_FILE, FTP_CREATE_DIRECTORY, FTP_REMOVE_DIRECTORY, FTP_OPEN_FILE_WO,
 FTP_TRUNCATE_FILE, FTP_RENAME, FTP_CALC_FILE_CRC32, FTP_BURST_READ_FILE) = range(16)
FTP_ACK, FTP_NAK = 128, 129
(FTP_ERR_NONE, FTP_ERR_FAIL, FTP_ERR_FAIL_ERRNO, FTP_ERR_INVALID_DATA_SIZE, FTP_ERR_INVALID_SESSION,
 FTP_ERR_NO_SESSIONS_AVAILABLE, FTP_ERR_EOF, FTP_ERR_UNKNOWN_COMMAND, FTP_ERR_FILE_EXISTS, FTP_ERR_FILE_PROTECTED,
 FTP_ERR_FILE_NOT_FOUND) = range(11)
FTP_PATH_OPCODES = (FTP_LIST_DIRECTORY, FTP_OPEN_FILE_RO, FTP_CREATE_FILE, FTP_REMOVE_FILE, FTP_CREATE_DIRECTORY,
                    FTP_REMOVE_DIRECTORY, FTP_OPEN_FILE_WO, FTP_TRUNCATE_FILE, FTP_RENAME, FTP_CALC_FILE_CRC32)
FTP_SESSION_OPCODES = (FTP_READ_FILE, FTP_BURST_READ_FILE, FTP_WRITE_FILE)
FTP_MAX_SESSIONS = 4             # open read sessions kept at once (the least recently used goes first)
FTP_SESSION_TIMEOUT_S = 3.0      # ArduPilot reopens a session idle this long (FTP_SESSION_TIMEOUT)
FTP_BURST_MAX_PACKETS = 2000     # ArduPilot's transfer_size: enough for the whole parameter file
EINVAL = 22

PARAM_DIR = "@PARAM"
PARAM_FILE = "param.pck"
PARAM_MAGIC = 0x671B             # AP_Filesystem_Param packed format; 0x671C when defaults are included
PARAM_MAGIC_DEFAULTS = 0x671C
PARAM_TYPE_FLOAT = 4             # AP_PARAM_FLOAT: every built-in parameter is a float (as PARAM_VALUE says)
PARAM_SIZE_PER_ENTRY = 12        # ArduPilot's stat() estimate of param.pck: 12 bytes a parameter


@dataclass(frozen=True)
class FtpPacket:
    """One MAVFTP payload: the 12-byte header and up to 239 bytes of data."""

    seq: int
    session: int
    opcode: int
    size: int = 0
    req_opcode: int = 0
    burst_complete: int = 0
    offset: int = 0
    data: bytes = b""

    @classmethod
    def decode(cls, payload: Sequence[int]) -> FtpPacket:
        """Parse FILE_TRANSFER_PROTOCOL.payload (a short payload reads as zero-padded, as MAVLink 2 sends it)."""
        raw = bytes(payload[:FTP_PAYLOAD_LEN]).ljust(FTP_PAYLOAD_LEN, b"\x00")
        seq, session, opcode, size, req_opcode, burst, _pad, offset = FTP_HEADER.unpack_from(raw)
        return cls(seq, session, opcode, size, req_opcode, burst, offset, raw[FTP_HEADER.size:])

    def encode(self) -> list[int]:
        """The 251 payload bytes of FILE_TRANSFER_PROTOCOL."""
        head = FTP_HEADER.pack(self.seq & 0xFFFF, self.session, self.opcode, self.size, self.req_opcode,
                               self.burst_complete, 0, self.offset & 0xFFFFFFFF)
        return list((head + self.data[:FTP_DATA_MAX]).ljust(FTP_PAYLOAD_LEN, b"\x00"))

    def path(self) -> str:
        """The path a path opcode carries: data[:size] up to its first NUL."""
        return self.data[:min(self.size, FTP_DATA_MAX)].split(b"\x00")[0].decode("ascii", errors="replace")


@dataclass(frozen=True)
class ParamQuery:
    """The query string ArduPilot accepts on @PARAM/param.pck: ?start=N&count=C&withdefaults=1."""

    start: int = 0
    count: int = 0                # 0: to the end
    with_defaults: bool = False


def parse_param_query(text: str) -> ParamQuery | None:
    """ParamQuery of 'start=50&count=10&withdefaults=1', or None if a value is out of range (EINVAL)."""
    start, count, with_defaults = 0, 0, False
    for part in filter(None, text.split("&")):
        key, _, value = part.partition("=")
        digits = value[:len(value) - len(value.lstrip("0123456789"))] or "0"   # strtoul: leading digits
        v = int(digits)
        if key == "start":
            if v >= 0xFFFF:
                return None
            start = v
        elif key == "count":
            if v >= 0xFFFF:
                return None
            count = v
        elif key == "withdefaults":
            if v > 1:
                return None
            with_defaults = v == 1
    return ParamQuery(start, count, with_defaults)


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def pack_params(values: Mapping[str, float], defaults: Mapping[str, float], query: ParamQuery,
                read_size: int) -> bytes:
    """@PARAM/param.pck as ArduPilot packs it (AP_Filesystem_Param.cpp, libraries/AP_Filesystem/README.md).

    Header: magic, num_params, total_params (uint16 LE). Per parameter, in the PARAM_VALUE order:
    type (low nibble) and flags (high nibble, bit 0: a default follows), common prefix length with the
    previous name (low nibble) and the remaining name length - 1 (high nibble), the remaining name,
    the value, and with ?withdefaults=1 the default when it differs from the value. Zero pad bytes go
    before an entry whose value would otherwise cross a `read_size` block of the file, so a block
    fetched again never splits a value. Every built-in parameter is a float.
    """
    names = sorted(values)
    total = len(names)
    if total <= query.start:
        return b""
    chosen = names[query.start:]
    if query.count:
        chosen = chosen[:query.count]
    header = struct.pack("<HHH", PARAM_MAGIC_DEFAULTS if query.with_defaults else PARAM_MAGIC, len(chosen), total)
    out = bytearray()
    last = b""
    for name in chosen:
        raw = name.encode("ascii", errors="replace")[:16]
        common = 0
        while common < min(len(raw), len(last), 15) and raw[common] == last[common]:
            common += 1
        if common == len(raw):            # never an empty remainder
            common -= 1
        rest = raw[common:]
        value = _f32(float(values[name]))
        default = _f32(float(defaults.get(name, value)))
        add_default = query.with_defaults and value != default
        entry = bytes([PARAM_TYPE_FLOAT | (int(add_default) << 4), common | ((len(rest) - 1) << 4)]) + rest \
            + struct.pack("<f", value) + (struct.pack("<f", default) if add_default else b"")
        end_mod = (len(out) + len(header) + len(entry)) % read_size
        if 0 < end_mod < 4:
            out += b"\x00" * (4 - end_mod)
        out += entry
        last = raw
    return header + bytes(out)


@dataclass
class _FtpSession:
    """An open read session of one client: the file is packed at its first read (the padding depends on the size)."""

    name: str
    query: ParamQuery
    data: bytes | None = None
    last_wall: float = 0.0


@dataclass
class _FtpLast:
    """The last reply, re-sent when the same request comes again (its answer was lost)."""

    client: tuple[int, int]
    session: int
    opcode: int                   # of the request it answered
    seq: int
    msg: object = None


class FtpServer:
    """The vehicle side of MAVFTP as the family answers it.

    ArduCopter-like (ArduPilot's GCS_FTP.cpp): a read-only virtual file system with @PARAM/param.pck
    (OpenFileRO, ReadFile, BurstReadFile, ListDirectory, TerminateSession, ResetSessions); anything
    else is refused with Fail, a missing file with FileNotFound. PX4-like: no files, so every path
    opcode gets FileNotFound, a read on no session InvalidSession, others UnknownCommand. Every
    request gets its answer at once (seq + 1, same session, req_opcode set), so a ground station
    falls back to PARAM_REQUEST_LIST straight away when it cannot have the file.
    """

    def __init__(self, family: Family, params: Callable[[], Mapping[str, float]], defaults: Mapping[str, float],
                 send: Callable[[object, tuple[str, int] | None], None], wall: Callable[[], float],
                 on_param_open: Callable[[], None] = lambda: None):
        self.family = family
        self._params = params
        self._defaults = defaults
        self._send = send
        self._wall = wall
        self._on_param_open = on_param_open      # ArduPilot sends its banner when param.pck is opened
        self._sessions: dict[tuple[int, int, int], _FtpSession] = {}
        self._last = _FtpLast((-1, -1), -1, -1, -1)
        self.requests = 0

    def handle(self, msg, addr: tuple[str, int]) -> None:
        """Answer one FILE_TRANSFER_PROTOCOL request."""
        self.requests += 1
        req = FtpPacket.decode(msg.payload)
        client = (msg.get_srcSystem(), msg.get_srcComponent())
        if req.opcode in (FTP_ACK, FTP_NAK):
            return                                   # a client's own replies: not for a server
        last = self._last
        if (last.msg is not None and last.client == client and last.session == req.session
                and last.opcode == req.opcode and last.seq == req.seq + 1):
            self._send(last.msg, addr)               # a retry (same seq, session and opcode): our answer was lost
            return
        if self.family.param_file:
            replies = self._ardupilot(req, client)
        else:
            replies = [self._px4(req, client)]
        for reply in replies:
            out = mavlink.MAVLink_file_transfer_protocol_message(0, client[0], client[1], reply.encode())
            self._send(out, addr)
            self._last = _FtpLast(client, req.session, req.opcode, reply.seq, out)

    # ------------------------------------------------------------------ answers
    @staticmethod
    def _ack(req: FtpPacket, data: bytes = b"", offset: int = 0, seq: int | None = None,
             burst_complete: int = 0) -> FtpPacket:
        return FtpPacket(req.seq + 1 if seq is None else seq, req.session, FTP_ACK, len(data), req.opcode,
                         burst_complete, offset, data)

    @staticmethod
    def _nak(req: FtpPacket, error: int, errno: int | None = None, offset: int = 0, seq: int | None = None,
             burst_complete: int = 0) -> FtpPacket:
        data = bytes([error]) if errno is None else bytes([error, errno])
        return FtpPacket(req.seq + 1 if seq is None else seq, req.session, FTP_NAK, len(data), req.opcode,
                         burst_complete, offset, data)

    def _px4(self, req: FtpPacket, client: tuple[int, int]) -> FtpPacket:
        """PX4's answers on a vehicle without files (mavlink_ftp.cpp error codes)."""
        if req.opcode in (FTP_NONE, FTP_RESET_SESSIONS):
            return self._ack(req)
        if req.opcode in FTP_PATH_OPCODES:
            return self._nak(req, FTP_ERR_FILE_NOT_FOUND)
        if req.opcode in FTP_SESSION_OPCODES + (FTP_TERMINATE_SESSION,):
            return self._nak(req, FTP_ERR_INVALID_SESSION)
        return self._nak(req, FTP_ERR_UNKNOWN_COMMAND)

    def _ardupilot(self, req: FtpPacket, client: tuple[int, int]) -> list[FtpPacket]:
        """ArduPilot's answers (GCS_FTP.cpp) over the virtual file system @PARAM/param.pck."""
        key = (client[0], client[1], req.session)
        op = req.opcode
        if op == FTP_RESET_SESSIONS:
            for k in [k for k in self._sessions if k[:2] == client]:
                del self._sessions[k]
            return [self._ack(req)]
        if req.size > FTP_DATA_MAX:
            return [self._nak(req, FTP_ERR_INVALID_DATA_SIZE)]
        if op == FTP_NONE:
            return [self._ack(req)]
        if op == FTP_TERMINATE_SESSION:
            self._sessions.pop(key, None)
            return [self._ack(req)]
        if op == FTP_LIST_DIRECTORY:
            return [self._list(req)]
        if op == FTP_OPEN_FILE_RO:
            return [self._open(req, key)]
        if op == FTP_READ_FILE:
            return [self._read(req, key)]
        if op == FTP_BURST_READ_FILE:
            return self._burst(req, key)
        return [self._nak(req, FTP_ERR_FAIL)]        # write, remove, rename, CRC ...: not on this file system

    def _param_name(self, path: str) -> tuple[str, str] | None:
        """(file, query) of a path into @PARAM, or None if the path names nothing we have."""
        path = path.lstrip("/")
        prefix = PARAM_DIR + "/"
        if not path.startswith(prefix):
            return None
        name, _, query = path[len(prefix):].partition("?")
        return (name, query) if name == PARAM_FILE else None

    def _size_estimate(self) -> int:
        return len(self._params()) * PARAM_SIZE_PER_ENTRY

    def _list(self, req: FtpPacket) -> FtpPacket:
        """ListDirectory: '/' holds the @PARAM directory, @PARAM holds param.pck (its size as stat() estimates it)."""
        if req.size == 0:
            return self._nak(req, FTP_ERR_INVALID_DATA_SIZE)
        path = req.path().strip("/")
        if path == "":
            entries = [f"D{PARAM_DIR}"]
        elif path == PARAM_DIR:
            entries = [f"F{PARAM_FILE}\t{self._size_estimate()}"]
        else:
            return self._nak(req, FTP_ERR_FILE_NOT_FOUND, offset=req.offset)
        data = b""
        for entry in entries[req.offset:]:
            raw = entry.encode() + b"\x00"
            if len(data) + len(raw) >= FTP_DATA_MAX:
                break
            data += raw
        if not data:
            return self._nak(req, FTP_ERR_EOF, offset=req.offset)
        return self._ack(req, data, offset=req.offset)

    def _open(self, req: FtpPacket, key: tuple[int, int, int]) -> FtpPacket:
        """OpenFileRO: a session on param.pck; its size in the ACK is ArduPilot's estimate (12 bytes a parameter)."""
        now = self._wall()
        held = self._sessions.get(key)
        if held is not None and now - held.last_wall <= FTP_SESSION_TIMEOUT_S:
            return self._nak(req, FTP_ERR_FAIL)          # one open file a session (a retry finds it open)
        if req.size == 0:
            return self._nak(req, FTP_ERR_INVALID_DATA_SIZE)
        target = self._param_name(req.path())
        if target is None:
            return self._nak(req, FTP_ERR_FILE_NOT_FOUND)
        query = parse_param_query(target[1])
        if query is None:
            return self._nak(req, FTP_ERR_FAIL_ERRNO, EINVAL)
        self._sessions.pop(key, None)
        while len(self._sessions) >= FTP_MAX_SESSIONS:
            oldest = min(self._sessions, key=lambda k: self._sessions[k].last_wall)
            del self._sessions[oldest]
        self._sessions[key] = _FtpSession(target[0], query, last_wall=now)
        self._on_param_open()
        return self._ack(req, struct.pack("<I", self._size_estimate()))

    def _file(self, session: _FtpSession, read_size: int) -> bytes:
        """The session's file, packed for the block size of its first read."""
        if session.data is None:
            session.data = pack_params(self._params(), self._defaults, session.query, max(1, read_size))
        return session.data

    def _read(self, req: FtpPacket, key: tuple[int, int, int]) -> FtpPacket:
        """ReadFile: up to `size` bytes from `offset`; NAK EOF at or past the end."""
        session = self._sessions.get(key)
        if session is None:
            return self._nak(req, FTP_ERR_FILE_NOT_FOUND)
        session.last_wall = self._wall()
        count = min(FTP_DATA_MAX, req.size)
        data = self._file(session, count)[req.offset:req.offset + count]
        if not data:
            return self._nak(req, FTP_ERR_EOF)
        return self._ack(req, data, offset=req.offset)

    def _burst(self, req: FtpPacket, key: tuple[int, int, int]) -> list[FtpPacket]:
        """BurstReadFile: blocks of `size` (0: 239) bytes from `offset` to the end, then NAK EOF.

        As ArduPilot: each block's seq goes up by one, the short last block has burst_complete set, and
        the EOF NAK follows at the end offset.
        """
        session = self._sessions.get(key)
        if session is None:
            return [self._nak(req, FTP_ERR_FILE_NOT_FOUND)]
        session.last_wall = self._wall()
        block = min(FTP_DATA_MAX, req.size or FTP_DATA_MAX)
        data = self._file(session, block)
        out: list[FtpPacket] = []
        seq, offset = req.seq + 1, req.offset
        for _ in range(FTP_BURST_MAX_PACKETS):
            chunk = data[offset:offset + block]
            if not chunk:
                out.append(self._nak(req, FTP_ERR_EOF, offset=offset, seq=seq))
                break
            out.append(self._ack(req, chunk, offset=offset, seq=seq, burst_complete=int(len(chunk) < block)))
            offset += len(chunk)
            seq += 1
        return out


class MavlinkServer:
    """One UDP MAVLink endpoint of a vehicle: handles what arrives, emits streams when due."""

    def __init__(self, family: Family, stack: FlightStack, home: Home, telemetry: Telemetry,
                 bind: tuple[str, int], gcs: tuple[str, int] | None, sysid: int = 1,
                 wall: Callable[[], float] = time.monotonic):
        self.family = family
        self.stack = stack
        self.home = home
        self.tm = telemetry
        self.sysid = sysid
        self.wall = wall
        self.stats = Stats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 21)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self._poller = select.poll()
        self._poller.register(self.sock, select.POLLIN)
        self.address = self.sock.getsockname()
        self.peers: list[tuple[str, int]] = [gcs] if gcs else []
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.rx = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx.robust_parsing = True
        self._batch: list[bytes] = []    # broadcast frames not yet sent (flush() sends them as one datagram)
        self._batch_len = 0
        self.missions = MissionServer(family, home, self.send, stack.set_mission)
        self.ftp = FtpServer(family, lambda: self.stack.params, getattr(stack, "defaults", {}), self.send, wall,
                             self._banner)
        self._armed_before = False     # SYS_STATUS: ArduPilot's logging is enabled from the first arming on
        self._text_id = 0              # the id of the last chunked STATUSTEXT
        self.periods_us: dict[str, int] = {k: int(v * 1e6) for k, v in DEFAULT_STREAMS.items()}
        self.periods_us["SERVO_OUTPUT_RAW"] = int(family.servo_interval_s * 1e6)
        self.next_due_us: dict[str, int] = {k: 0 for k in self.periods_us}
        self.next_any_us = 0
        self.clock_us = 0          # the stream clock: simulation time while flying, wall-paced while idle
        self._last_mission = (-1, -1)
        self._last_landed = -1
        # the stack's reported state changes only when its slow loop runs (nav_ticks) or in a command
        # (handled in poll): look at it then, not at every physics step
        self._gated = hasattr(stack, "nav_ticks")
        self._seen_ticks = -1
        self._dirty = True
        self._last_command: tuple[object, int, float] = (None, 0, 0.0)   # (command+params, result, wall time)
        self._builders: dict[str, Callable[[], object]] = {
            "HEARTBEAT": self._heartbeat, "SYS_STATUS": self._sys_status, "SYSTEM_TIME": self._system_time,
            "GPS_RAW_INT": self._gps_raw, "ATTITUDE": self._attitude, "GLOBAL_POSITION_INT": self._global_pos,
            "LOCAL_POSITION_NED": self._local_pos, "SERVO_OUTPUT_RAW": self._servo, "BATTERY_STATUS": self._battery,
            "MISSION_CURRENT": self._mission_current, "EXTENDED_SYS_STATE": self._ext_state,
            "VFR_HUD": self._vfr_hud, "HOME_POSITION": self._home_position,
            "AUTOPILOT_VERSION": self._autopilot_version,
        }
        # the high-rate streams: encoded from their arguments (same bytes, no message object)
        self._fast: dict[str, tuple[_Frame, Callable[[], tuple]]] = {
            "SERVO_OUTPUT_RAW": (_Frame(mavlink.MAVLink_servo_output_raw_message), self._servo_args),
            "ATTITUDE": (_Frame(mavlink.MAVLink_attitude_message), self._attitude_args),
            "GLOBAL_POSITION_INT": (_Frame(mavlink.MAVLink_global_position_int_message), self._global_pos_args),
            "LOCAL_POSITION_NED": (_Frame(mavlink.MAVLink_local_position_ned_message), self._local_pos_args),
            "GPS_RAW_INT": (_Frame(mavlink.MAVLink_gps_raw_int_message), self._gps_raw_args),
            "VFR_HUD": (_Frame(mavlink.MAVLink_vfr_hud_message), self._vfr_hud_args),
        }

    # ------------------------------------------------------------------ sending
    def send(self, msg, peer: tuple[str, int] | None = None) -> None:
        """Encode and send to one peer, or to every known ground station."""
        try:
            buf = msg.pack(self.mav)
        except Exception:          # a value out of range for its field: a bug, but never fatal to the flight
            self.stats.bad += 1
            return
        self._send_bytes(buf, peer)

    def _send_fast(self, frame: _Frame, args: tuple) -> None:
        """As send(frame.cls(*args)), to every known ground station."""
        try:
            buf = frame.encode(self.mav, args)
        except Exception:
            self.stats.bad += 1
            return
        self._send_bytes(buf, None)

    def _send_bytes(self, buf: bytes, peer: tuple[str, int] | None) -> None:
        """A frame for every ground station waits in the batch; one for a single peer goes now, after it."""
        if peer is None:
            if self._batch_len + len(buf) > MAX_DATAGRAM:
                self.flush()
            self._batch.append(buf)
            self._batch_len += len(buf)
            return
        self.flush()                # a reply never overtakes what was emitted before it
        try:
            self.sock.sendto(buf, peer)
            self.stats.tx += 1
            self.stats.datagrams += 1
        except OSError:
            pass

    def flush(self) -> None:
        """Send the batched frames, in order, as one datagram to every known ground station.

        A datagram may carry several MAVLink frames (as ArduPilot's and PX4's UDP links send them);
        one datagram per frame woke the ground station for each (docs/throughput.md)."""
        batch = self._batch
        if not batch:
            return
        buf = batch[0] if len(batch) == 1 else b"".join(batch)
        n = len(batch)
        self._batch = []
        self._batch_len = 0
        for p in self.peers:
            try:
                self.sock.sendto(buf, p)
                self.stats.tx += n
                self.stats.datagrams += 1
            except OSError:
                pass

    def text(self, severity: int, text: str) -> None:
        """STATUSTEXT; a text over 50 bytes goes in chunks of one id (chunk_seq 0, 1, ...), as ArduPilot sends it."""
        for msg in statustext_chunks(severity, text, self._next_text_id()):
            self.send(msg)

    def _next_text_id(self) -> int:
        self._text_id = self._text_id % 65535 + 1
        return self._text_id

    def _banner(self) -> None:
        """What ArduCopter says when a ground station opens @PARAM/param.pck: firmware and frame."""
        self.text(6, "ArduCopter V4.5.0 (cpsdiff built-in)")
        self.text(6, "Frame: QUAD/X")

    # ------------------------------------------------------------------ streams
    def realign(self, now_us: int) -> None:
        """Restart every stream's schedule at now: makes sample phases independent of idle wall time."""
        for k in self.next_due_us:
            self.next_due_us[k] = now_us
        self.next_any_us = now_us
        self.clock_us = now_us

    def tick(self, now_us: int) -> None:
        """Emit every stream that is due at `now_us` (stream clock), plus state-change messages."""
        self.clock_us = now_us
        if self._gated:
            ticks = self.stack.nav_ticks
            if ticks != self._seen_ticks or self._dirty:
                self._seen_ticks = ticks
                self._dirty = False
                self._state_changes()
        else:
            self._state_changes()
        if now_us < self.next_any_us:
            return
        nxt = 1 << 62
        periods = self.periods_us
        dues = self.next_due_us
        for name, due in dues.items():
            period = periods[name]
            if period <= 0:
                continue
            if now_us >= due:
                fast = self._fast.get(name)
                if fast is not None:
                    self._send_fast(fast[0], fast[1]())
                else:
                    self.send(self._builders[name]())
                due = due + period if due + period > now_us else now_us + period
                dues[name] = due
            if due < nxt:
                nxt = due
        self.next_any_us = nxt

    def _state_changes(self) -> None:
        ev = self.stack.events
        if ev.reached or ev.texts:
            for seq in ev.reached:
                self.send(mavlink.MAVLink_mission_item_reached_message(seq))
            for sev, txt in ev.texts:
                self.text(sev, txt)
            ev.clear()
        cur = (self.stack.mission_seq, int(self.stack.mission_state))
        if cur != self._last_mission:
            self._last_mission = cur
            self.send(self._mission_current())
        landed = int(self.stack.landed_state)
        if landed != self._last_landed:
            self._last_landed = landed
            self.send(self._ext_state())

    def _boot_ms(self) -> int:
        return self.tm.time_us // 1000

    def _heartbeat(self):
        st = self.stack
        base = MODE_FLAG_CUSTOM | MODE_FLAG_STABILIZE
        if st.mode in ("AUTO", "AUTO.MISSION", "AUTO.LOITER", "AUTO.RTL", "AUTO.LAND", "AUTO.TAKEOFF", "RTL"):
            base |= MODE_FLAG_AUTO | MODE_FLAG_GUIDED
        elif st.mode == "GUIDED":
            base |= MODE_FLAG_GUIDED
        if st.armed:
            base |= MODE_FLAG_ARMED
        return mavlink.MAVLink_heartbeat_message(
            MAV_TYPE_QUADROTOR, self.family.autopilot, base, self.family.custom_mode(st.mode),
            MAV_STATE_ACTIVE if st.armed else MAV_STATE_STANDBY, 3)

    def _sys_status(self):
        tm = self.tm
        remaining = max(0, min(100, int(100.0 * (1.0 - tm.consumed_mah / tm.capacity_mah))))
        self._armed_before = self._armed_before or self.stack.armed
        present, enabled, health = self.family.sensors.bits(self.stack.mode, self._armed_before)
        return mavlink.MAVLink_sys_status_message(
            present, enabled, health, 100, int(tm.battery_v * 1000), int(tm.battery_a * 100), remaining,
            0, 0, 0, 0, 0, 0)

    def _system_time(self):
        return mavlink.MAVLink_system_time_message(UNIX_EPOCH_US + self.tm.time_us, self._boot_ms())

    def _latlonalt(self) -> tuple[float, float, float]:
        n, e, d = self.tm.est.pos_ned
        return geodetic_from_ned(self.home, n, e, d)

    def _gps_raw_args(self) -> tuple:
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

    def _gps_raw(self):
        return mavlink.MAVLink_gps_raw_int_message(*self._gps_raw_args())

    def _attitude_args(self) -> tuple:
        e = self.tm.est
        r, p, y = e.euler
        return (self._boot_ms(), r, p, y, *e.gyro)

    def _attitude(self):
        return mavlink.MAVLink_attitude_message(*self._attitude_args())

    def _global_pos_args(self) -> tuple:
        e = self.tm.est
        lat, lon, alt = self._latlonalt()
        vn, ve, vd = e.vel_ned
        hdg = int(math.degrees(e.euler[2]) % 360 * 100)
        return (self._boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(-e.pos_ned[2] * 1000),
                int(vn * 100), int(ve * 100), int(vd * 100), hdg)

    def _global_pos(self):
        return mavlink.MAVLink_global_position_int_message(*self._global_pos_args())

    def _local_pos_args(self) -> tuple:
        e = self.tm.est
        return (self._boot_ms(), *e.pos_ned, *e.vel_ned)

    def _local_pos(self):
        return mavlink.MAVLink_local_position_ned_message(*self._local_pos_args())

    def _servo_args(self) -> tuple:
        p = self.tm.pwm
        return (self.tm.time_us & 0xFFFFFFFF, 0, p[0], p[1], p[2], p[3], 0, 0, 0, 0)

    def _servo(self):
        return mavlink.MAVLink_servo_output_raw_message(*self._servo_args())

    def _battery(self):
        tm = self.tm
        cells = int(tm.battery_v * 1000 / 3)
        remaining = max(0, min(100, int(100.0 * (1.0 - tm.consumed_mah / tm.capacity_mah))))
        return mavlink.MAVLink_battery_status_message(
            0, 1, 3, 2500, [cells, cells, cells] + [65535] * 7, int(tm.battery_a * 100),
            int(tm.consumed_mah), -1, remaining)

    def _mission_current(self):
        st = self.stack
        return mavlink.MAVLink_mission_current_message(st.mission_seq, self.missions.count, int(st.mission_state), 0)

    def _ext_state(self):
        return mavlink.MAVLink_extended_sys_state_message(0, int(self.stack.landed_state))

    def _vfr_hud_args(self) -> tuple:
        e = self.tm.est
        vn, ve, vd = e.vel_ned
        throttle = int(sum(self.tm.pwm) / 4 - 1000) // 10
        return (math.hypot(vn, ve), math.hypot(vn, ve), int(math.degrees(e.euler[2]) % 360), max(0, throttle),
                self.home.alt_m - e.pos_ned[2], -vd)

    def _vfr_hud(self):
        return mavlink.MAVLink_vfr_hud_message(*self._vfr_hud_args())

    def _home_position(self):
        h = self.home
        return mavlink.MAVLink_home_position_message(
            int(h.lat_deg * 1e7), int(h.lon_deg * 1e7), int(h.alt_m * 1000), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.tm.time_us)

    def _autopilot_version(self):
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255 if self.family.name == "arducopter" else \
            (1 << 24) | (15 << 16) | (0 << 8) | 255
        capabilities = CAPABILITIES | (mavlink.MAV_PROTOCOL_CAPABILITY_FTP if self.family.param_file else 0)
        return mavlink.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x0C5D1FF000000000 + self.sysid)

    # ------------------------------------------------------------------ receiving
    def wait(self, timeout_s: float) -> None:
        """Block until a packet arrives or the timeout passes (idle regime: no CPU burned)."""
        select.select([self.sock], [], [], max(0.0, timeout_s))

    def poll(self) -> int:
        """Handle every datagram already waiting; returns how many were read."""
        n = 0
        # poll(0) first: an empty socket (the usual case while flying) costs no exception
        if self._poller.poll(0):
            while True:
                try:
                    data, addr = self.sock.recvfrom(4096)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                n += 1
                self._datagram(data, addr)
            if n:
                self._dirty = True        # a command may have changed the stack's reported state
        self.missions.poll_timeouts(self.wall())
        return n

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msgs = self.rx.parse_buffer(data) or []
        except Exception:
            msgs = None
        if msgs is None or self.rx.buf_len() > 0:
            # A datagram carries whole frames: a truncated tail is junk, never the start of the next one.
            self.stats.bad += 1
            self.rx = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            self.rx.robust_parsing = True
            if msgs is None:
                return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.stats.bad += 1
                continue
            self.stats.rx += 1
            if addr not in self.peers and len(self.peers) < MAX_PEERS:
                self.peers.append(addr)
            try:
                self._handle(msg, addr)
            except Exception as exc:   # hostile content (odd values) must never kill the vehicle
                self.stats.bad += 1
                what = f" {getattr(msg, 'command', '')}" if msg.get_type().startswith("COMMAND") else ""
                self.text(3, f"bad {msg.get_type()}{what}: {type(exc).__name__}")

    def _for_us(self, msg, kind: str) -> bool:
        """MAVLink routing as the family does it: a message addressed to another system or component is not ours."""
        return self.family.accepts(kind, getattr(msg, "target_system", 0), getattr(msg, "target_component", 0),
                                   self.sysid, command=getattr(msg, "command", 0))

    def _handle(self, msg, addr) -> None:
        kind = msg.get_type()
        if not self._for_us(msg, kind):
            self.stats.ignored += 1
            return
        now_wall = self.wall()
        m = self.missions
        if kind == "MISSION_COUNT":
            m.handle_count(msg, addr, now_wall)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            m.handle_item(msg, addr, now_wall)
        elif kind == "MISSION_REQUEST_LIST":
            m.handle_request_list(msg, addr)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            m.handle_request(msg, addr, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            m.handle_clear(msg, addr)
        elif kind == "MISSION_SET_CURRENT":
            self.stack.set_current(msg.seq)
            self.send(self._mission_current(), addr)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, addr)
        elif kind == "SET_MODE":
            name = self.family.mode_from_custom(msg.custom_mode)
            if name is not None:
                ok, why = self.stack.set_mode(name)
                if not ok:
                    self.text(4, why or f"mode change to {name} denied")
        elif kind == "PARAM_REQUEST_LIST":
            names = self._param_names()
            for i, name in enumerate(names):
                self._param_value(name, i, len(names), addr)
        elif kind == "PARAM_REQUEST_READ":
            names = self._param_names()
            name = _param_id(msg.param_id)
            if msg.param_index >= 0 and msg.param_index < len(names) and not name:
                name = names[msg.param_index]
            if name in self.stack.params:
                self._param_value(name, names.index(name), len(names), addr)
            elif spelt := param_spelling(self.stack, name):
                # a renamed spelling (another version of the family): answered in its own name and unit
                self._param_value(name, 0xFFFF, len(names), addr, self.stack.params[spelt[0]] / spelt[1])
        elif kind == "PARAM_SET":
            name = _param_id(msg.param_id)
            spelt = param_spelling(self.stack, name)
            if spelt and math.isfinite(msg.param_value):
                kept, factor = spelt
                self.stack.set_param(kept, float(msg.param_value) * factor)
                names = self._param_names()
                index = names.index(name) if name in names else 0xFFFF
                self._param_value(name, index, len(names), addr, self.stack.params[kept] / factor)
            else:
                self.text(4, f"unknown parameter {name}")
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(mavlink.MAVLink_timesync_message(self.tm.time_us * 1000, msg.ts1), addr)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ftp.handle(msg, addr)
        elif kind == "REQUEST_DATA_STREAM" and self.family.data_streams:
            self._request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
        else:
            self.stats.ignored += 1

    # ------------------------------------------------------------------ parameters
    def _param_names(self) -> list[str]:
        return sorted(self.stack.params)

    def _param_value(self, name: str, index: int, count: int, addr, value: float | None = None) -> None:
        v = self.stack.params[name] if value is None else value
        self.send(mavlink.MAVLink_param_value_message(name.encode(), float(v),
                                                      mavlink.MAV_PARAM_TYPE_REAL32, count, index), addr)

    # ------------------------------------------------------------------ commands
    def _command(self, msg, addr) -> None:
        cmd = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            p7 = msg.z
        else:
            p7 = msg.param7
        key = (cmd, p, p7)
        now = self.wall()
        last_key, last_result, last_wall = self._last_command
        if (msg.get_type() == "COMMAND_LONG" and msg.confirmation > 0 and last_key == key
                and now - last_wall < RETRANSMIT_WINDOW_S):
            # A retransmission (its ACK was lost or late): acknowledge again, never execute twice.
            result, why = last_result, ""
        else:
            result, why = self._run_command(cmd, p, p7, addr)
            self._last_command = (key, result, now)
        self.send(mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                      msg.get_srcComponent()), addr)
        if why:
            self.text(4, why)

    def _run_command(self, cmd: int, p: tuple[float, ...], p7: float, addr) -> tuple[int, str]:
        st = self.stack
        # MAVLink: NaN means "unset" for many params (MAVSDK sends it); read it as 0.
        p = tuple(0.0 if not math.isfinite(x) else x for x in p)
        p7 = 0.0 if not math.isfinite(p7) else p7
        ok_or_denied = lambda r: (mavlink.MAV_RESULT_ACCEPTED, "") if r[0] else (mavlink.MAV_RESULT_DENIED, r[1])
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = int(round(p[1])) == FORCE_MAGIC
            return ok_or_denied(st.arm(force) if p[0] >= 0.5 else st.disarm(force))
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not (int(p[0]) & MODE_FLAG_CUSTOM):
                return mavlink.MAV_RESULT_DENIED, "DO_SET_MODE without custom mode flag"
            name = self.family.mode_from_main_sub(int(p[1]), int(p[2]))
            if name is None:
                return mavlink.MAV_RESULT_DENIED, f"unknown mode {int(p[1])}/{int(p[2])}"
            return ok_or_denied(st.set_mode(name))
        if cmd == mavlink.MAV_CMD_MISSION_START:
            if not self.family.mission_start_any_params and (p[0] != 0 or p[1] != 0):
                return mavlink.MAV_RESULT_DENIED, "MISSION_START takes no items"
            return ok_or_denied(st.start_mission(int(p[0])))
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            return ok_or_denied(st.takeoff(float(p7)))
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            return ok_or_denied(st.land())
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ok_or_denied(st.rtl())
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), p[1])
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = NAMES_BY_ID.get(int(p[0]))
            if name is None:
                return mavlink.MAV_RESULT_DENIED, ""
            self.send(self._builders[name](), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self._autopilot_version(), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            self.send(self._home_position(), addr)
            return mavlink.MAV_RESULT_ACCEPTED, ""
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ok_or_denied((st.set_current(int(p[0])), "no such item"))
        return mavlink.MAV_RESULT_UNSUPPORTED, ""

    def _set_interval(self, msg_id: int, interval_us: float) -> tuple[int, str]:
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
        self._set_period(name, period)
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def _request_data_stream(self, stream_id: int, rate_hz: int, start_stop: int) -> None:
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
            self._set_period(name, period)

    def _set_period(self, name: str, period_us: int) -> None:
        """Stream `name` every period_us of the stream clock from now on (0: not at all)."""
        self.periods_us[name] = period_us
        self.next_due_us[name] = self.clock_us
        self.next_any_us = min(self.next_any_us, self.clock_us)

    def close(self) -> None:
        self.flush()
        self.sock.close()


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00")[0].strip()
