"""Shared control building blocks of the built-in flight stacks (pure Python, no numpy per step).

Each module names the upstream file it follows (ArduPilot 90700977, PX4 02e73e3b).

* mathutil: constrain, wrap, square-root controller (ArduPilot's), kinematic limits, quaternions
* pid: PID with integrator limit, target/error/derivative filters and feed-forward
* shaping: ArduPilot-style jerk-limited kinematic input shaping (pos/vel/accel)
* scurve: ArduPilot-style jerk-limited straight legs with corner blending
* velsmooth: PX4-style jerk-limited velocity smoothing with time synchronisation
"""
from .mathutil import GRAVITY, constrain, wrap_pi, sqrt_controller, kinematic_limit  # noqa: F401
from .pid import PID  # noqa: F401
