"""The hover thrust estimate of the PX4-like: the thrust that holds the vehicle, learned in flight.

Follows src/modules/mc_hover_thrust_estimator/MulticopterHoverThrustEstimator.cpp at PX4 02e73e3b
(MPC_THR_HOVER as its start, MPC_USE_HTE to use it). Simplification (sitl/README.md): a first-order
filter of thrust x g / (g - a_z) instead of the upstream Kalman filter.
"""
from __future__ import annotations

import math

from sitl.control.mathutil import GRAVITY, constrain


class HoverThrustEstimator:
    """The hover thrust (0.1..0.8), from MPC_THR_HOVER, refined while flying steadily."""

    def __init__(self, params: dict[str, float]) -> None:
        self.hover = params["MPC_THR_HOVER"]

    def set(self, value: float) -> None:
        """MPC_THR_HOVER set by a ground station: the estimate starts again there."""
        self.hover = constrain(float(value), 0.1, 0.8)

    def update(self, thrust: float, euler: tuple[float, float, float], az: float, dt: float) -> None:
        """One step: thrust's vertical part and the vertical acceleration (down, filtered) give a measurement."""
        t = thrust * math.cos(euler[0]) * math.cos(euler[1])
        if t < 0.05 or abs(az) > 3.0:
            return
        meas = t * GRAVITY / max(GRAVITY - az, 1.0)
        self.hover += (meas - self.hover) * (dt / (dt + 2.0))
        self.hover = constrain(self.hover, 0.1, 0.8)
