"""Test helpers: a lossy UDP relay, and a look at the process table for orphans."""
from __future__ import annotations

import os
import random
import select
import socket
import threading
import time


class LossyRelay:
    """Relays UDP between a vehicle and a ground station, dropping a seeded share of packets both ways.

    The vehicle is told to send to `vehicle_side_port`; the relay forwards to the ground station at
    `gcs_port` from its other socket, and relays replies back to wherever the vehicle sent from.
    Each direction draws from its own seeded generator, so which of its packets are dropped does not
    depend on how the two directions' packets interleave in time.
    """

    def __init__(self, gcs_port: int, drop: float = 0.1, seed: int = 1):
        self.gcs = ("127.0.0.1", gcs_port)
        self.drop = drop
        self.rngs = (random.Random(2 * seed), random.Random(2 * seed + 1))   # vehicle -> GCS, GCS -> vehicle
        self.vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vside.bind(("127.0.0.1", 0))
        self.gside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gside.bind(("127.0.0.1", 0))
        for s in (self.vside, self.gside):
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.vehicle_side_port = self.vside.getsockname()[1]
        self.vehicle: tuple[str, int] | None = None
        self.dropped = [0, 0]
        self.passed = [0, 0]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.vside, self.gside], [], [], 0.05)
            for s in r:
                data, addr = s.recvfrom(65536)
                up = s is self.vside
                if up:
                    self.vehicle = addr
                d = 0 if up else 1
                if self.rngs[d].random() < self.drop:
                    self.dropped[d] += 1
                    continue
                self.passed[d] += 1
                if up:
                    self.gside.sendto(data, self.gcs)
                elif self.vehicle is not None:
                    self.vside.sendto(data, self.vehicle)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.vside.close()
        self.gside.close()


def sitl_processes(under: str | None = None, instances: range | None = None) -> list[int]:
    """PIDs of built-in SITL processes (python -m sitl) alive, zombies excluded.

    With `under`, only those whose working directory (their run's log folder) is inside it; with
    `instances`, only those started with an --instance in that range. So a test sees its own
    processes and not those of anything else running on the machine.
    """
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().split(b"\0")
            with open(f"/proc/{d}/stat", "rb") as f:
                state = f.read().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue
        if b"-m" not in cmd or b"sitl" not in cmd or state == b"Z":
            continue
        if under is not None:
            try:
                if not os.readlink(f"/proc/{d}/cwd").startswith(str(under)):
                    continue
            except OSError:
                continue
        if instances is not None:
            try:
                if int(cmd[cmd.index(b"--instance") + 1]) not in instances:
                    continue
            except (ValueError, IndexError):
                continue
        pids.append(int(d))
    return pids



def sitl_gone(timeout: float = 20.0, **scope) -> list[int]:
    """Wait up to `timeout` s for the built-in SITL processes of `scope` (sitl_processes' `under` /
    `instances`) to end, and return those still alive: [] once a run's processes have all gone."""
    deadline = time.monotonic() + timeout
    while sitl_processes(**scope) and time.monotonic() < deadline:
        time.sleep(0.2)
    return sitl_processes(**scope)


def stored_count(db: os.PathLike, campaign: str) -> int:
    """Evaluations stored for the campaign named `campaign` in `db` (0 while neither exists yet): a
    resume test's "killed once k are stored" condition and the count it expects replayed."""
    from harness.campaigns.store import Store

    if not os.path.exists(db):
        return 0
    with Store(db) as st:
        c = st.find_campaign(campaign)
        return st.count(c.id) if c else 0

# ---------------------------------------------------------------------- the real autopilots
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENABLE_HINT = ("set CPSDIFF_ARDUCOPTER=/path/to/arducopter and CPSDIFF_PX4=/path/to/px4_sitl_default "
               "(or put the builds in ../shared/autopilots) to fly the real autopilots")


def real_autopilot(kind: str) -> str | None:
    """The real binary a test flies for `kind` ('arducopter' or 'px4'), or None (harness.flying.launch.real_autopilot)."""
    from harness.flying.launch import real_autopilot as found
    return found(kind)


def real_processes(marker: str) -> list[int]:
    """PIDs (zombies excluded) of arducopter / px4 / bridge processes whose command line or working
    directory contains `marker` (a test's own log folder), so a test sees only what it started."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ")
            with open(f"/proc/{d}/stat", "rb") as f:
                state = f.read().rsplit(b")", 1)[1].split()[0]
            cwd = os.readlink(f"/proc/{d}/cwd")
        except OSError:
            continue
        if state == b"Z":
            continue
        if marker.encode() in cmd or cwd.startswith(marker):
            if any(k in cmd for k in (b"arducopter", b"px4", b"aircraft.bridge", b"-m sitl")):
                pids.append(int(d))
    return pids


def sigkill_when(args: list[str], cwd: str | os.PathLike, log_path: os.PathLike, ready, timeout: float) -> None:
    """Start `args` (stdout and stderr to `log_path`), poll `ready()` every 0.2 s, and SIGKILL the process once it
    says yes: the kill -9 of a resume test. Fails with the log's tail when the process ended first or `ready`
    never said yes within `timeout` s; the process is gone when this returns, whatever happens."""
    import signal
    import subprocess

    with open(log_path, "wb") as log:
        proc = subprocess.Popen(args, cwd=cwd, stdout=log, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.2)
                if ready():
                    break
            assert proc.poll() is None, open(log_path, "rb").read().decode(errors="replace")[-2000:]
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
