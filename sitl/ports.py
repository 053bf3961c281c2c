"""Port numbers derived from an instance number, so parallel SITL processes never collide.

After the real SITLs' schemes (ArduPilot's Tools/autotest/sim_vehicle.py: 5760 + 10 N; PX4's
simulator port 4560 + N); the numbers themselves are cpsdiff's.
"""
from __future__ import annotations

from dataclasses import dataclass

from aircraft.cli_args import MAX_INSTANCE   # the limit every command line checks too

BUILTIN_MAVLINK_BASE = 15760   # the built-in's own MAVLink UDP port (like ArduPilot's 5760 + 10 N)
GCS_BASE = 14550               # where it sends telemetry by default (the usual GCS port)
STRIDE = 10


@dataclass(frozen=True)
class Ports:
    """The UDP ports of one SITL instance."""

    mavlink: int
    gcs: int
    ardupilot_json: int
    px4_hil: int


def builtin_ports(instance: int) -> Ports:
    """Ports of instance N: every base + 10 N (PX4's simulator TCP port is 4560 + N, as PX4 does)."""
    if not 0 <= instance <= MAX_INSTANCE:
        raise ValueError(f"instance {instance} out of range 0..{MAX_INSTANCE}")
    return Ports(
        mavlink=BUILTIN_MAVLINK_BASE + STRIDE * instance,
        gcs=GCS_BASE + STRIDE * instance,
        ardupilot_json=9002 + STRIDE * instance,
        px4_hil=4560 + instance,
    )
