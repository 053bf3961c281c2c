"""The ground station: MAVLink link, wire dialect, GCS, clocks, energy, traces, mission files."""
