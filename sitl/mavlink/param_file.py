"""@PARAM/param.pck, ArduPilot's packed parameter file, as the ArduCopter-like serves it over MAVFTP.

Follows libraries/AP_Filesystem/AP_Filesystem_Param.cpp (and the format described in
libraries/AP_Filesystem/README.md) at ArduPilot 90700977: the header, the per-parameter entries
with their common-prefix name compression, the ?start=&count=&withdefaults= query, and the padding
that keeps a value from crossing a read block.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Mapping

PARAM_DIR = "@PARAM"
PARAM_FILE = "param.pck"
PARAM_MAGIC = 0x671B             # AP_Filesystem_Param packed format; 0x671C when defaults are included
PARAM_MAGIC_DEFAULTS = 0x671C
PARAM_TYPE_FLOAT = 4             # AP_PARAM_FLOAT: every built-in parameter is a float (as PARAM_VALUE says)
PARAM_SIZE_PER_ENTRY = 12        # ArduPilot's stat() estimate of param.pck: 12 bytes a parameter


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

