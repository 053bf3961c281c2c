"""The built-in ArduCopter-like: one module per part of ArduCopter it follows (ArduPilot 90700977).

stack.py wires them as Copter's scheduler does (the 400 Hz fast loop: attitude, rate, motors; the
100 Hz navigation: modes, waypoint navigation, position control, land detector). This package's
own __init__ imports nothing, so reading its parameter table (params.py) loads no flight stack.
"""
