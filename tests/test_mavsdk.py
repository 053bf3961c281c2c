"""An independent client flies the built-ins: MAVSDK (its bundled C++ core) uploads, arms, starts, watches."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402

from harness.flying.launch import InstancePool  # noqa: E402
from harness.station.link import free_udp_port  # noqa: E402

HOME = (40.4222, -86.9322, 180.0)
POOL = InstancePool(start=360, count=20)


def raw_items(family: str) -> list[MissionItem]:
    """Takeoff, three waypoints, a loiter, land (plus ArduPilot's home placeholder at seq 0)."""
    lat, lon = int(HOME[0] * 1e7), int(HOME[1] * 1e7)
    d = 2000                                     # 2e-4 deg: about 22 m north / 17 m east
    body = [(22, 0, 0, 10.0, 0.0), (16, lat + d, lon, 10.0, 0.0), (16, lat + d, lon + d, 12.0, 0.0),
            (16, lat, lon + d, 12.0, 1.0), (19, lat, lon, 10.0, 3.0), (21, 0, 0, 0.0, 0.0)]
    if family == "arducopter":
        body = [(16, lat, lon, HOME[2], 0.0)] + body
    items = []
    for seq, (cmd, x, y, z, p1) in enumerate(body):
        frame = 0 if family == "arducopter" and seq == 0 else 6
        items.append(MissionItem(seq=seq, frame=frame, command=cmd, current=1 if seq == 0 else 0, autocontinue=1,
                                 param1=p1, x=x, y=y, z=z, mission_type=0))
    return items


@pytest.mark.parametrize("family", ["arducopter", "px4"])
def test_mavsdk_flies_the_builtin(family, tmp_path):
    port = free_udp_port()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}").name == "SUCCESS"
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--autopilot", family, "--instance", str(POOL.take()),
                             "--gcs", f"udp:127.0.0.1:{port}", "--home", ",".join(map(str, HOME)),
                             "--idle-clock", "frozen"],            # as fast as the harness flies it
                            stdout=subprocess.DEVNULL, stderr=open(tmp_path / "sitl.err", "wb"),
                            start_new_session=True)
    try:
        system = sdk.first_autopilot(30.0)
        assert system is not None, "MAVSDK found no autopilot"
        mission, action, telemetry = MissionRaw(system), Action(system), Telemetry(system)
        mission.upload_mission(raw_items(family))
        downloaded = mission.download_mission()
        assert [i.command for i in downloaded][-6:] == [22, 16, 16, 16, 19, 21]
        deadline = time.monotonic() + 20
        while True:                               # pre-arm checks may need a moment after boot
            try:
                action.arm()
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        mission.start_mission()
        deadline = time.monotonic() + 120
        airborne = False
        while time.monotonic() < deadline:
            armed = telemetry.armed()
            landed = telemetry.landed_state()
            if telemetry.in_air():
                airborne = True
            if airborne and not armed and landed.name == "ON_GROUND":
                break
            time.sleep(0.05)
        else:
            pytest.fail(f"mission did not finish (armed={armed}, landed={landed})")
        progress = mission.mission_progress()
        assert progress.current >= progress.total - 1
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        sdk.destroy() if hasattr(sdk, "destroy") else None
