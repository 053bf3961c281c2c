"""MAVLink 2 frames packed with struct: the bytes pymavlink's ``Message.pack(mav)`` gives, for a fraction of its cost.

pymavlink builds a message object, a header object and a bytearray per message (about 11 µs for a
HIL_SENSOR here); a physics link sends one to four messages per lockstep step, hundreds of steps per
wall second. A :class:`FramePacker` does the same work with one precompiled ``struct`` and the same
CRC function, and gives the same bytes:

* payload = the message's wire-order struct (pymavlink's ``unpacker``), trailing zero bytes
  removed but at least one kept (MAVLink 2 payload truncation, as pymavlink does it);
* header = ``0xFD, len, incompat 0, compat 0, seq, sysid, compid, msgid (3 bytes)``, unsigned;
* CRC-16/MCRF4XX over header (without the 0xFD) + payload + the message's CRC_EXTRA byte.

``seq`` is fixed at construction: the links never call ``MAVLink.send`` (which is what advances
pymavlink's sequence number), they only ``pack``, so every frame they send has sequence 0.
tests/test_bridges.py checks the bytes against pymavlink for every message the links send.
"""
from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["FramePacker", "crc16"]

try:                                   # pymavlink's own choice: fastcrc when installed
    from pymavlink.dialects.v20.common import mcrf4xx as _mcrf4xx
except ImportError:                    # pragma: no cover - older pymavlink
    _mcrf4xx = None


def crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX of `data` from 0xFFFF: MAVLink's checksum (pymavlink's x25crc)."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, 0xFFFF)
    return mavlink.x25crc(data).crc


_HEADER = struct.Struct("<BBBBBBBHB")


class FramePacker:
    """Packs one MAVLink message type into MAVLink 2 frames; `pack` takes the fields in wire order."""

    __slots__ = ("msg_class", "wire", "_pack", "_heads", "_extra", "_crc")

    def __init__(self, msg_class: Any, src_system: int, src_component: int, seq: int = 0) -> None:
        self.msg_class = msg_class
        # field names in wire order (pymavlink's `orders`: declaration index -> wire index)
        names = [""] * len(msg_class.fieldnames)
        for decl, wire in enumerate(msg_class.orders):
            names[wire] = msg_class.fieldnames[decl]
        self.wire: tuple[str, ...] = tuple(names)
        self._pack = msg_class.unpacker.pack
        msg_id = msg_class.id
        # the header after its 0xFD, for every payload length (a truncated payload is 1..size bytes)
        self._heads = tuple(_HEADER.pack(0xFD, n, 0, 0, seq & 0xFF, src_system, src_component, msg_id & 0xFFFF,
                                         msg_id >> 16)[1:] for n in range(msg_class.unpacker.size + 1))
        self._extra = bytes([msg_class.crc_extra])
        self._crc = _mcrf4xx if _mcrf4xx is not None else (lambda data, _start: crc16(data))

    def pack(self, *wire_values: Any) -> bytes:
        """One frame; `wire_values` are the message's fields in wire order (arrays flattened)."""
        payload = self._pack(*wire_values).rstrip(b"\0") or b"\0"
        body = self._heads[len(payload)] + payload
        return b"\xfd" + body + self._crc(body + self._extra, 0xFFFF).to_bytes(2, "little")
