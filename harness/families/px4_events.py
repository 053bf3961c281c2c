"""PX4's events (MAVLink EVENT, id 410) turned into text with the build's own event metadata.

PX4 reports why it refuses something (``Preflight Fail: heading estimate not stable``, ``Mission
start denied! No valid mission``) as EVENT messages, not STATUSTEXT: a ground station looks the
event id up in the metadata the build ships (``etc/extras/all_events.json.xz``, the file
QGroundControl downloads over MAVFTP) and formats the message template with the arguments.
Only what a rejection reason needs is implemented: templates with ``{N}``, ``{N:.P}`` and unit
suffixes, numeric and enum arguments; anything else is shown raw.
"""
from __future__ import annotations

import json
import lzma
import os
import re
import struct
from dataclasses import dataclass, field

EVENT_MSG_ID = 410
_HEADER = struct.Struct("<IIHBBB")           # id, event_time_boot_ms, sequence, dest comp, dest sys, log_levels
_SIZES = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
          "uint64_t": "Q", "int64_t": "q", "float": "f"}
_FIELD = re.compile(r"\{(\d+)(?::([^}]*))?\}")
_TAGS = re.compile(r"</?[a-z][^>]*>")


@dataclass(frozen=True)
class Event:
    """One decoded event: its id, the vehicle clock (ms since boot) and the formatted text."""

    event_id: int
    time_boot_ms: int
    text: str


@dataclass
class EventCatalog:
    """Event id -> (message template, argument types), plus the enums those types name."""

    events: dict[int, tuple[str, tuple[str, ...]]] = field(default_factory=dict)
    enums: dict[str, tuple[str, dict[int, str], bool]] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str) -> "EventCatalog":
        """Read all_events.json(.xz); an unreadable file gives an empty catalog (events shown raw)."""
        try:
            opener = lzma.open if path.endswith(".xz") else open
            with opener(path, "rt") as f:
                data = json.load(f)
        except (OSError, ValueError, lzma.LZMAError):
            return cls()
        cat = cls()
        for comp_id, comp in data.get("components", {}).items():
            ns = comp.get("namespace", "")
            for name, enum in comp.get("enums", {}).items():
                entries = {int(k): v.get("description") or v.get("name", k)
                           for k, v in enum.get("entries", {}).items()}
                cat.enums[f"{ns}::{name}"] = (enum.get("type", "uint8_t"), entries,
                                              bool(enum.get("is_bitfield", False)))
                cat.enums.setdefault(name, cat.enums[f"{ns}::{name}"])
            for group in comp.get("event_groups", {}).values():
                for sub_id, ev in group.get("events", {}).items():
                    types = tuple(a.get("type", "uint8_t") for a in ev.get("arguments", []))
                    cat.events[(int(comp_id) << 24) | int(sub_id)] = (ev.get("message", ""), types)
        return cat

    @classmethod
    def for_px4_build(cls, build: str) -> "EventCatalog":
        """The catalog of a PX4 SITL build folder (etc/extras/all_events.json.xz), empty if absent."""
        return cls.load(os.path.join(build, "etc", "extras", "all_events.json.xz"))

    def _value(self, type_name: str, args: bytes, offset: int) -> tuple[object, int]:
        if type_name in _SIZES:
            fmt = "<" + _SIZES[type_name]
            return struct.unpack_from(fmt, args, offset)[0], offset + struct.calcsize(fmt)
        base, entries, bitfield = self.enums.get(type_name, ("uint8_t", {}, False))
        raw, offset = self._value(base if base in _SIZES else "uint8_t", args, offset)
        if bitfield:
            names = [text for bit, text in sorted(entries.items()) if bit and raw & bit == bit]
            return (", ".join(names) if names else str(raw)), offset
        return entries.get(int(raw), str(raw)), offset

    def text(self, event_id: int, args: bytes) -> str:
        """The event's message with its arguments filled in (unknown ids: 'PX4 event 0x...')."""
        known = self.events.get(event_id)
        if known is None:
            return f"PX4 event 0x{event_id:08x}"
        template, types = known
        values: list[object] = []
        offset = 0
        padded = bytes(args) + bytes(40)
        try:
            for t in types:
                v, offset = self._value(t, padded, offset)
                values.append(v)
        except struct.error:
            return template

        def fill(m: re.Match) -> str:
            i = int(m.group(1)) - 1
            if not 0 <= i < len(values):
                return m.group(0)
            v, spec = values[i], m.group(2) or ""
            p = re.match(r"\.(\d+)", spec)
            if isinstance(v, float) and p:
                return f"{v:.{int(p.group(1))}f}"
            return f"{v:g}" if isinstance(v, float) else str(v)
        return _TAGS.sub("", _FIELD.sub(fill, template))


def payload_of(frame: bytes) -> bytes:
    """The payload of a raw MAVLink frame (v2: 10-byte header; v1: 6), as pymavlink keeps unknown messages."""
    if not frame:
        return b""
    start = 10 if frame[0] == 0xFD else 6
    return bytes(frame[start:start + frame[1]])


def decode(payload: bytes, catalog: EventCatalog | None = None) -> Event | None:
    """An EVENT message's payload (MAVLink 2 may have cut trailing zeros) as an Event, or None."""
    data = bytes(payload) + bytes(max(0, _HEADER.size + 40 - len(payload)))
    try:
        event_id, t_ms, _seq, _comp, _sys, _levels = _HEADER.unpack_from(data, 0)
    except struct.error:
        return None
    args = data[_HEADER.size:_HEADER.size + 40]
    text = (catalog or EventCatalog()).text(event_id, args)
    return Event(event_id, t_ms, text)
