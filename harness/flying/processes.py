"""The processes of one controller: start each in its own session, ended by the kernel if the harness dies; stop them for sure.

Below harness/flying/launch.py and the families' launchers (harness/families/), which start their
processes with `start_process` and collect them in a `Launched`; the warm pool (harness/flying/warm.py)
falls back to `start_process` too.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field

from harness.families.runfiles import move_back, remove_stale_socket
from harness.families.startup import HEAR_S, Finding, StartupWatch
from harness.model import Status
from harness.station.clock import WallClock
from sitl.parent_death import die_with_parent


@dataclass
class Launched:
    """The processes of one controller, each in its own process group, and how to talk to its clock.

    `clock` is the ground station's end of the bridge's clock gate (harness/station/clock.py) when there
    is a bridge, else a wall clock; `events` PX4's event metadata (to read its refusals); `stale`
    the files an abruptly ended autopilot leaves behind (PX4's /tmp/px4-sock-N), removed by stop();
    `moved` the (temporary folder, place) of working folders made outside the run's folder
    (harness/families/runfiles.py: work_dir), put back in their place by stop().
    """

    procs: list[subprocess.Popen] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    log_dir: str = ""
    clock: object = field(default_factory=WallClock)
    events: object = None
    stale: list[str] = field(default_factory=list)
    moved: list[tuple[str, str]] = field(default_factory=list)
    settle_s: float = 0.0      # through the gate, the flight starts at this vehicle time at the earliest
    lock: int | None = None    # the fd holding this instance's lock (lock_instance), closed by stop()
    warm: bool = False         # a process was forked by a warm pool (harness/flying/warm.py), not started fresh
    watch: StartupWatch | None = None    # reads its logs for fatal lines (harness/families/startup.py)
    started: float = field(default_factory=time.monotonic)
    finding: Finding | None = None       # what problem() found, once it found something

    def dead(self) -> str | None:
        """Why the controller is no longer running (a process exited), or None."""
        for p, name in zip(self.procs, self.names):
            rc = p.poll()
            if rc is not None:
                how = f"killed by signal {-rc}" if rc < 0 else f"exited with code {rc}"
                return f"{name} process {how}"
        return None

    def problem(self) -> Finding | None:
        """Why this controller will not fly, or None: a fatal line in its logs, a process that exited (with its
        last words), a gated bridge that never heard its autopilot (HEAR_S). Kept in `finding`."""
        if self.finding is None:
            self.finding = self._problem()
        return self.finding

    def _problem(self) -> Finding | None:
        found = self.watch.scan() if self.watch is not None else None
        if found is not None:
            return found
        why = self.dead()
        if why is not None:
            found = self.watch.scan(final=True) if self.watch is not None else None
            if found is not None:
                return Finding(found.status, f"{why}: {found.reason}", found.retry)
            killed = any(p.returncode is not None and p.returncode < 0 for p in self.procs)
            words = self.watch.last_words(failure=not killed) if self.watch is not None else ""
            if killed and words:
                words = f"its last line {words}"
            # 126 / 127: what setpriv and the shell exit with when the program could not be run at all
            # (execvp runs a file the kernel refuses as a shell script): the path it was given, not a flight
            status = Status.ERROR if any(p.returncode in (126, 127) for p in self.procs) else Status.DIED
            return Finding(status, why + (f": {words}" if words else ""))
        clock = self.clock
        if clock.gated and not clock.heard and time.monotonic() - self.started > HEAR_S:
            words = self.watch.last_words() if self.watch is not None else ""
            return Finding(Status.ERROR, f"the physics bridge heard nothing from the autopilot in {HEAR_S:g} s"
                           + (f" (last line {words})" if words else ""))
        return None

    def stop(self, grace_s: float = 3.0) -> None:
        """End every process group: SIGCONT (a stopped process cannot die politely), SIGTERM, then SIGKILL.

        The clock gate opens first: an autopilot waiting for its physics obeys no SIGTERM.
        """
        try:
            self.clock.close()
        except OSError:
            pass
        for p in self.procs:
            for sig in (signal.SIGCONT, signal.SIGTERM):
                try:
                    os.killpg(p.pid, sig)
                except (ProcessLookupError, PermissionError):
                    pass
        deadline = time.monotonic() + grace_s
        for p in self.procs:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        for path in self.stale:
            remove_stale_socket(path)
        for tmp, place in self.moved:
            move_back(tmp, place)
        self.moved = []
        if self.lock is not None:
            os.close(self.lock)
            self.lock = None


SETPRIV = shutil.which("setpriv")


def start_process(cmd: list[str], log_dir: str, name: str, cwd: str | None = None,
           env: dict[str, str] | None = None, death_signal: str = "KILL") -> subprocess.Popen:
    """Start one process in its own session, logs in log_dir, ended by the kernel if its parent dies.

    `death_signal` (KILL, or TERM for our own processes, which clean up on it) is delivered when
    the thread that started it ends: a harness that is SIGKILLed leaves no autopilot behind (a
    real binary waiting for its physics obeys nothing but SIGKILL).
    """
    os.makedirs(log_dir, exist_ok=True)
    out = open(os.path.join(log_dir, f"{name}.stdout.log"), "wb")
    err = open(os.path.join(log_dir, f"{name}.stderr.log"), "wb")
    preexec = None
    if SETPRIV:
        cmd = [SETPRIV, f"--pdeathsig={death_signal}", "--", *cmd]
    else:
        sig = getattr(signal, f"SIG{death_signal}")
        preexec = lambda: die_with_parent(sig)       # noqa: E731
    try:
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err, start_new_session=True,
                                cwd=cwd or log_dir, env=env, preexec_fn=preexec)
    finally:
        out.close()
        err.close()
