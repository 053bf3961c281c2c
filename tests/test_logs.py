"""The logs a run leaves read like a real flight's: .tlog stamped on the vehicle's clock."""
from __future__ import annotations

import os
import re
import subprocess
import sys

from pymavlink import mavutil

from harness.config import load_scenario
from harness.flying.launch import InstancePool, parse_spec
from harness.model import Input, Status
from harness.flying.run import RunOptions, fly_one

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIG3 = load_scenario(os.path.join(ROOT, "scenarios", "fig3.yaml"))
POOL = InstancePool(start=460, count=10)


def test_tlog_is_stamped_with_simulation_time_and_mavflighttime_agrees(tmp_path):
    mission = FIG3.mission("horizontal")
    opts = RunOptions(budgets=FIG3.budgets.to_watchdog(mission, FIG3.home), energy=FIG3.energy,
                      fence=FIG3.fence.to_watchdog())
    r = fly_one(parse_spec("builtin:arducopter"), Input(mission), FIG3.home, opts, str(tmp_path), POOL.take()).result
    assert r.status is Status.OK, r.reason
    tlog = str(tmp_path / "flight.tlog")
    log = mavutil.mavlink_connection(tlog, dialect="ardupilotmega")
    stamps, boot, moving, last_gps = [], [], 0.0, None
    while True:
        m = log.recv_match()
        if m is None:
            break
        stamps.append(m._timestamp)
        if getattr(m, "time_boot_ms", None) is not None and m.get_srcSystem() != 255:
            boot.append(m.time_boot_ms / 1e3)
        if m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3:
            t = m.time_usec / 1e6
            if last_gps is not None and last_gps[1] > 300:       # mavflighttime's 3 m/s rule, on the vehicle clock
                moving += t - last_gps[0]
            last_gps = (t, m.vel)
    # the log spans the simulated time (150 s of flight and more), not the few wall seconds it took
    assert stamps == sorted(stamps)
    span, sim = stamps[-1] - stamps[0], boot[-1] - boot[0]
    assert sim >= r.flight_time_s - 0.1 and r.flight_time_s > 100.0
    assert abs(span - sim) < 0.01 * sim + 0.2, (span, sim, r.wall_s)
    out = subprocess.run([sys.executable, os.path.join(os.path.dirname(sys.executable), "mavflighttime.py"), tlog],
                         capture_output=True, text=True, timeout=120)
    found = re.search(r"Total time in air: (\d+):(\d\d)", out.stdout)
    assert found, out.stdout[-500:] + out.stderr[-500:]
    in_air = 60 * int(found.group(1)) + int(found.group(2))
    assert moving > 60.0 and abs(in_air - moving) <= max(0.05 * moving, 2.0), (in_air, moving)
