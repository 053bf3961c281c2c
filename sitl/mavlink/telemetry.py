"""What the process loop last measured, for the streams to read, and the link's counters.

Stands in for the state an autopilot's telemetry reads from its own topics (ArduPilot's AHRS,
GPS and battery monitor in libraries/GCS_MAVLink/GCS_Common.cpp; PX4's uORB subscriptions in
src/modules/mavlink/streams/): here one object the shell fills every physics step.
"""
from __future__ import annotations

from dataclasses import dataclass

from sitl.core import Estimate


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
        """The motor outputs as PWM (1000 + 1000 x command, rounded), what SERVO_OUTPUT_RAW carries."""
        m = self.motors
        return (int(1000.5 + 1000.0 * m[0]), int(1000.5 + 1000.0 * m[1]),
                int(1000.5 + 1000.0 * m[2]), int(1000.5 + 1000.0 * m[3]))

    @property
    def battery_v(self) -> float:
        """A 3S pack's voltage from its charge and its current (a simple linear sag)."""
        return 12.6 - 2.1 * min(1.0, self.consumed_mah / self.capacity_mah) - 0.015 * self.battery_a

    @property
    def remaining_pct(self) -> int:
        """BATTERY_STATUS / SYS_STATUS battery_remaining: the charge left, 0..100 %."""
        return max(0, min(100, int(100.0 * (1.0 - self.consumed_mah / self.capacity_mah))))


@dataclass
class Stats:
    """Link counters, printed on exit."""

    rx: int = 0
    tx: int = 0            # frames sent (a frame to two ground stations counts twice)
    datagrams: int = 0     # UDP datagrams those frames went in
    bad: int = 0
    ignored: int = 0
