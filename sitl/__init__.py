"""The built-in reference autopilots: arducopter/ (after ArduPilot 90700977c553d2dfd95a305acf1c3e098e4d9477),
px4/ (after PX4-Autopilot 02e73e3b6f4826a376d0805ee12e30b7538ada99), the MAVLink side (mavlink/), the
shared estimator and control math, the SITL process; and the launch parameters of the real binaries
(params/). The layout, package by package: docs/architecture.md.
"""
