"""MAVFTP (FILE_TRANSFER_PROTOCOL), the vehicle side, as each family answers it.

ArduCopter-like: follows libraries/GCS_MAVLink/GCS_FTP.cpp at ArduPilot 90700977 over its one
virtual file, @PARAM/param.pck (param_file.py). PX4-like: follows the answers of
src/modules/mavlink/mavlink_ftp.cpp at PX4 02e73e3b on a vehicle without files. The payload is
mavlink.io/en/services/ftp.html's.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.mavlink.family import Family
from sitl.mavlink.param_file import (PARAM_DIR, PARAM_FILE, PARAM_SIZE_PER_ENTRY, ParamQuery, pack_params,
                                     parse_param_query)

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
