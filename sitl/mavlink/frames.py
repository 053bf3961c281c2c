"""MAVLink 2 frames written straight from a message's arguments, and STATUSTEXT in chunks.

Follows the framing of the MAVLink C library (mavlink/c_library_v2 mavlink_helpers.h,
mavlink_finalize_message: header, payload without trailing zeros, CRC-16/MCRF4XX with the message's
CRC_EXTRA), which pymavlink's `pack` writes too, and ArduPilot's chunked STATUSTEXT
(libraries/GCS_MAVLink/GCS_Common.cpp GCS::send_textv at ArduPilot 90700977: id and chunk_seq when
a text is longer than 50 bytes).
"""
from __future__ import annotations

import inspect
import operator
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER = struct.Struct("<BBBBBBBHB")
_mcrf4xx = getattr(mavlink, "mcrf4xx", None)     # the C CRC pymavlink's x25crc uses when it has it
_CRC = struct.Struct("<H")


def statustext_chunks(severity: int, text: str, text_id: int) -> list:
    """The STATUSTEXT messages of one text: one with id 0 if it fits in 50 bytes, else 50-byte chunks of `text_id`."""
    data = text.encode()
    if len(data) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, data)]
    return [mavlink.MAVLink_statustext_message(severity, data[i:i + 50], text_id, seq)
            for seq, i in enumerate(range(0, len(data), 50))]


class Frame:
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
        """The frame of `cls(*args)` on link `mav` (its sequence number and ids)."""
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
