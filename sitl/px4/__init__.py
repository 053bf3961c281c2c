"""The built-in PX4-like: one module per PX4 module it follows (PX4-Autopilot 02e73e3b).

stack.py wires them as PX4's work queues run them (400 Hz rate control and allocation, 200 Hz
attitude control, 50 Hz position control with the navigator, commander, flight task and land
detector), and modules.py holds what they share (PX4's uORB topics). This package's own __init__
imports nothing, so reading its parameter table (params.py) loads no flight stack.
"""
