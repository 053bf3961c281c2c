"""The MAVLink face of a built-in autopilot, one module per part of the protocol a ground station uses.

server.py wires them (a UDP endpoint, its batches, the dispatch of what arrives); family.py says how
each family looks on the wire; streams.py sends the telemetry; commands.py, params.py, ftp.py
(with param_file.py) and mission.py answer the requests. None of them imports a flight stack: they
talk to it through sitl/core.py's FlightStack.
"""
