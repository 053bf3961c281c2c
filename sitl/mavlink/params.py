"""The parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET, each answered with PARAM_VALUE.

Follows libraries/GCS_MAVLink/GCS_Param.cpp at ArduPilot 90700977 and
src/modules/mavlink/mavlink_parameters.cpp at PX4 02e73e3b, with every value a float32
(MAV_PARAM_TYPE_REAL32), names in sorted order, and a renamed spelling of another version of the
family (sitl/core.py Renamed) answered in its own name and unit.
"""
from __future__ import annotations

import math
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.core import FlightStack, param_spelling

Send = Callable[[object, tuple[str, int] | None], None]


def param_id(raw) -> str:
    """A PARAM_* message's param_id as text: up to its first NUL, without spaces."""
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00")[0].strip()


class ParamProtocol:
    """Answers the parameter messages from the stack's `params` (its set_param applies a value at once)."""

    def __init__(self, stack: FlightStack, send: Send, text: Callable[[int, str], None]) -> None:
        self.stack = stack
        self._send = send
        self._text = text

    def names(self) -> list[str]:
        """The parameters in the order PARAM_VALUE indexes them."""
        return sorted(self.stack.params)

    def value(self, name: str, index: int, count: int, addr, value: float | None = None) -> None:
        """PARAM_VALUE of `name` (or of `value` under that name) to `addr`."""
        v = self.stack.params[name] if value is None else value
        self._send(mavlink.MAVLink_param_value_message(name.encode(), float(v),
                                                       mavlink.MAV_PARAM_TYPE_REAL32, count, index), addr)

    def handle_request_list(self, msg, addr) -> None:
        """PARAM_REQUEST_LIST: every parameter, in order."""
        names = self.names()
        for i, name in enumerate(names):
            self.value(name, i, len(names), addr)

    def handle_request_read(self, msg, addr) -> None:
        """PARAM_REQUEST_READ by name, or by index when the name is empty."""
        names = self.names()
        name = param_id(msg.param_id)
        if msg.param_index >= 0 and msg.param_index < len(names) and not name:
            name = names[msg.param_index]
        if name in self.stack.params:
            self.value(name, names.index(name), len(names), addr)
        elif spelt := param_spelling(self.stack, name):
            # a renamed spelling (another version of the family): answered in its own name and unit
            self.value(name, 0xFFFF, len(names), addr, self.stack.params[spelt[0]] / spelt[1])

    def handle_set(self, msg, addr) -> None:
        """PARAM_SET: set and answer with the value held; an unknown name or a value that is not finite is a text."""
        name = param_id(msg.param_id)
        spelt = param_spelling(self.stack, name)
        if spelt and math.isfinite(msg.param_value):
            kept, factor = spelt
            self.stack.set_param(kept, float(msg.param_value) * factor)
            names = self.names()
            index = names.index(name) if name in names else 0xFFFF
            self.value(name, index, len(names), addr, self.stack.params[kept] / factor)
        else:
            self._text(4, f"unknown parameter {name}")
