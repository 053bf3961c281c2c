"""The warm pool: one fork server per harness process, so a built-in's processes start in milliseconds.

`WarmPool.spawn(cmd, ...)` starts a `python -m sitl ...` or `python -m aircraft.bridge ...` command
line as a child of the pool's fork server (sitl/forkserver.py) instead of a fresh interpreter, and
returns a `ForkedProcess` that Launched treats like a subprocess.Popen (pid, poll, wait; its own
process group). Any other command (a real binary, an environment to set) gets None: the caller
starts it fresh. A fork server that died is started again at the next spawn; a flight that lost
its processes with it is flown again fresh by harness.flying.run.fly_one.

The server is started by a keeper thread that lives as long as the pool: the kernel's parent-death
signal follows the thread that started a process, and a pool is used from short-lived flight threads.
"""
from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import threading
import time

from harness.flying.processes import start_process
from sitl.forkserver import ENTRY_POINTS, READY

SERVED_MODULES = tuple(ENTRY_POINTS)      # the modules the server forks (`python -m M` command lines)
START_TIMEOUT_S = 30.0


class WarmUnavailable(RuntimeError):
    """The fork server could not start or answer: the caller starts its process fresh."""


class ForkedProcess:
    """A process forked by the server: the part of subprocess.Popen that Launched and the runs use."""

    def __init__(self, pid: int, conn: socket.socket, args: list[str]) -> None:
        self.pid = pid
        self.args = args
        self.returncode: int | None = None
        self._conn = conn
        self._buf = b""

    def _read(self, timeout: float | None) -> None:
        while self.returncode is None:
            ready, _, _ = select.select([self._conn], [], [], timeout)
            if not ready:
                return
            try:
                chunk = self._conn.recv(4096)
            except OSError:
                chunk = b""
            if not chunk:                            # the server is gone: it killed its children
                self.returncode = -9
                break
            self._buf += chunk
            if b"\n" in self._buf:
                msg = json.loads(self._buf.split(b"\n", 1)[0])
                self.returncode = os.waitstatus_to_exitcode(int(msg["status"]))
                break
        if self.returncode is not None:
            self._conn.close()

    def poll(self) -> int | None:
        """The exit code (negative: the signal), or None while it runs."""
        if self.returncode is None:
            self._read(0.0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the end; subprocess.TimeoutExpired after `timeout` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            self._read(left)
        return self.returncode


def served_module(cmd: list[str]) -> str | None:
    """The module of a `<this python> -m MODULE ...` command line the server can fork, or None."""
    if len(cmd) >= 3 and cmd[0] == sys.executable and cmd[1] == "-m" and cmd[2] in SERVED_MODULES:
        return cmd[2]
    return None


class WarmPool:
    """One fork server for this process's flights (started at the first spawn, ended by close())."""

    def __init__(self, log_dir: str | None = None) -> None:
        self.log_dir = log_dir
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._name = ""
        self._closed = threading.Event()
        self.starts = 0                # how many times a server was started (1 unless one died)
        self.spawned = 0

    # ------------------------------------------------------------------ the server
    @property
    def alive(self) -> bool:
        """True while the fork server runs."""
        return self._proc is not None and self._proc.poll() is None

    @property
    def server_pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def _ensure(self) -> None:
        if self.alive:
            return
        if self._closed.is_set():
            raise WarmUnavailable("the warm pool is closed")
        self._stop_server()
        self.starts += 1
        self._name = f"cpsdiff-fork-{os.getpid()}-{id(self):x}-{self.starts}"
        log_dir = self.log_dir or os.path.join(os.environ.get("TMPDIR", "/tmp"), "cpsdiff-warm")
        os.makedirs(log_dir, exist_ok=True)
        started: dict[str, object] = {}
        ready = threading.Event()

        def keep() -> None:
            # the server's parent-death signal follows this thread: it lives until the pool closes
            try:
                started["proc"] = start_process([sys.executable, "-m", "sitl.forkserver", "--socket", self._name], log_dir,
                                         f"forkserver-{os.getpid()}", cwd=log_dir, death_signal="TERM")
            except BaseException as exc:             # noqa: BLE001 - reported to the caller below
                started["error"] = exc
            ready.set()
            proc = started.get("proc")
            while proc is not None and not self._closed.wait(0.5) and proc.poll() is None:
                pass

        threading.Thread(target=keep, name="cpsdiff-warm-keeper", daemon=True).start()
        ready.wait()
        if "error" in started:
            raise WarmUnavailable(f"could not start the fork server: {started['error']}")
        self._proc = started["proc"]           # type: ignore[assignment]
        out = os.path.join(log_dir, f"forkserver-{os.getpid()}.stdout.log")
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                raise WarmUnavailable(f"the fork server exited with code {self._proc.returncode} (see {out})")
            try:
                with open(out) as f:
                    if READY in f.read():
                        return
            except OSError:
                pass
            time.sleep(0.01)
        raise WarmUnavailable(f"the fork server did not get ready in {START_TIMEOUT_S:g} s")

    def _stop_server(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5.0)

    def close(self) -> None:
        """End the server (it ends any child still running)."""
        with self._lock:
            self._closed.set()
            self._stop_server()

    def __enter__(self) -> "WarmPool":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ spawning
    def spawn(self, cmd: list[str], log_dir: str, name: str, cwd: str | None = None) -> ForkedProcess | None:
        """Fork `cmd` (a served module's command line) with logs log_dir/name.std{out,err}.log; None if not served.

        Raises WarmUnavailable when the server cannot be reached even after a restart.
        """
        module = served_module(cmd)
        if module is None:
            return None
        os.makedirs(log_dir, exist_ok=True)
        req = {"module": module, "args": cmd[3:], "cwd": cwd or log_dir,
               "stdout": os.path.join(log_dir, f"{name}.stdout.log"),
               "stderr": os.path.join(log_dir, f"{name}.stderr.log")}
        last: Exception | None = None
        for _attempt in range(2):
            with self._lock:
                self._ensure()
                address = "\0" + self._name
            conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                conn.settimeout(10.0)
                conn.connect(address)
                conn.sendall((json.dumps(req) + "\n").encode())
                buf = b""
                while b"\n" not in buf:
                    chunk = conn.recv(4096)
                    if not chunk:
                        raise ConnectionError("the fork server closed the connection")
                    buf += chunk
                line, rest = buf.split(b"\n", 1)
                msg = json.loads(line)
                if "error" in msg:
                    conn.close()
                    raise WarmUnavailable(f"the fork server refused: {msg['error']}")
                conn.settimeout(None)
                proc = ForkedProcess(int(msg["pid"]), conn, cmd)
                proc._buf = rest
                self.spawned += 1
                return proc
            except (OSError, ValueError) as exc:       # a dead or dying server: start another once
                conn.close()
                last = exc
                with self._lock:
                    self._stop_server()
        raise WarmUnavailable(f"the fork server did not answer: {last}")
