"""The warm fork server: built-in SITL and bridge processes forked from a process that has imported them.

cpsdiff's own (no upstream counterpart).

A fresh `python -m sitl` costs an interpreter start and the imports of the flight stacks, JSBSim,
pymavlink and numpy (about half a second of CPU) before it flies; a campaign pays that twice per
evaluation. This server pays it once per harness worker: it imports the entry points, then forks one
child per request, and the child runs the same `main(argv)` a fresh process would, with its own
session, its own log files and its own working directory. Nothing of a flight is built before the
fork (no JSBSim instance, no socket, no random state in use), so a forked flight is the fresh one,
bit for bit (tests/test_warm.py).

Wire (a Unix socket, abstract name given by --socket): the harness connects once per process,
sends one JSON line ``{"module": M, "args": [...], "stdout": path, "stderr": path, "cwd": dir}``,
and reads ``{"pid": N}`` (or ``{"error": text}``); the same connection later carries
``{"status": S}`` (the wait status) when the child has ended, then closes. The server dies with the
harness (its parent) and takes its children with it.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import json
import os
import select
import signal
import socket
import sys
import traceback

from sitl.parent_death import die_with_parent

# The modules a child may run, and the function called with its arguments (what `python -m M` runs).
ENTRY_POINTS = {"sitl": "sitl.cli:main", "aircraft.bridge": "aircraft.bridge:main"}
# Imported up front: what the entry points import when they run (the cost a fork saves).
WARM_IMPORTS = ("sitl.process", "sitl.arducopter.stack", "sitl.px4.stack", "sitl.mavlink.server", "sitl.physics_client",
                "aircraft.vehicle", "aircraft.sensors", "sitl.estimator", "aircraft.bridge",
                "aircraft.links.ardupilot_json", "aircraft.links.px4_hil")
READY = "cpsdiff-forkserver: ready"


class ForkServer:
    """Accepts spawn requests on an abstract Unix socket, forks, and reports each child's end."""

    def __init__(self, name: str) -> None:
        self.entries = {m: self._resolve(target) for m, target in ENTRY_POINTS.items()}
        for module in WARM_IMPORTS:
            importlib.import_module(module)
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind("\0" + name)
        self.listener.listen(16)
        self.children: dict[int, socket.socket] = {}
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_r, False)
        os.set_blocking(self.wake_w, False)
        self.parent = os.getppid()
        self.stop = False

    @staticmethod
    def _resolve(target: str):
        module, func = target.split(":")
        return getattr(importlib.import_module(module), func)

    def serve(self) -> int:
        """Serve until SIGTERM or until the harness that started us is gone; then end every child."""
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.signal(signal.SIGTERM, self._on_term)
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C is the harness's to handle
        signal.set_wakeup_fd(self.wake_w)
        print(READY, flush=True)
        try:
            while not self.stop:
                try:
                    ready, _, _ = select.select([self.listener, self.wake_r], [], [], 1.0)
                except InterruptedError:
                    ready = []
                if self.wake_r in ready:
                    try:
                        while os.read(self.wake_r, 512):
                            pass
                    except BlockingIOError:
                        pass
                self._reap()
                if self.listener in ready:
                    self._accept()
                if os.getppid() != self.parent:
                    break
        finally:
            self._end_children()
        return 0

    def _on_term(self, signum, frame) -> None:
        self.stop = True

    def _accept(self) -> None:
        conn, _ = self.listener.accept()
        conn.settimeout(5.0)
        try:
            line = b""
            while not line.endswith(b"\n"):
                chunk = conn.recv(65536)
                if not chunk:
                    conn.close()
                    return
                line += chunk
            req = json.loads(line)
            entry = self.entries.get(req.get("module"))
            if entry is None:
                raise ValueError(f"module {req.get('module')!r} is not served (served: {', '.join(self.entries)})")
            pid = self._fork(entry, req, conn)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            try:
                conn.sendall((json.dumps({"error": f"{type(exc).__name__}: {exc}"}) + "\n").encode())
            except OSError:
                pass
            conn.close()
            return
        self.children[pid] = conn
        try:
            conn.sendall((json.dumps({"pid": pid}) + "\n").encode())
        except OSError:
            pass

    def _fork(self, entry, req: dict, conn: socket.socket) -> int:
        args = [str(a) for a in req["args"]]
        sys.stdout.flush()
        sys.stderr.flush()
        out = os.open(req["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            err = os.open(req["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError:
            os.close(out)
            raise
        server_pid = os.getpid()
        pid = os.fork()
        if pid == 0:
            self._child(entry, req, args, out, err, conn, server_pid)   # never returns
        os.close(out)
        os.close(err)
        return pid

    def _child(self, entry, req: dict, args: list[str], out: int, err: int, conn: socket.socket,
               server_pid: int) -> None:
        rc = 1
        try:
            signal.set_wakeup_fd(-1)
            for sig in (signal.SIGCHLD, signal.SIGTERM):
                signal.signal(sig, signal.SIG_DFL)
            signal.signal(signal.SIGINT, signal.default_int_handler)    # as in a fresh interpreter
            self.listener.close()
            conn.close()
            for c in self.children.values():
                c.close()
            os.close(self.wake_r)
            os.close(self.wake_w)
            os.setsid()                                   # its own process group: the harness signals it
            die_with_parent(signal.SIGKILL)
            if os.getppid() != server_pid:
                os._exit(1)
            null = os.open(os.devnull, os.O_RDONLY)
            os.dup2(null, 0)
            os.dup2(out, 1)
            os.dup2(err, 2)
            for fd in (null, out, err):
                os.close(fd)
            os.chdir(req.get("cwd") or os.getcwd())
            sys.argv = [req["module"], *args]
            rc = entry(args)
        except SystemExit as exc:                          # argparse errors, sys.exit in main
            code = exc.code
            rc = code if isinstance(code, int) else (0 if code is None else 1)
            if code is not None and not isinstance(code, int):
                print(code, file=sys.stderr)
        except BaseException:                              # noqa: BLE001 - the child's traceback, as python prints it
            traceback.print_exc()
            rc = 1
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(rc if isinstance(rc, int) else 0)

    def _reap(self) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            conn = self.children.pop(pid, None)
            if conn is not None:
                try:
                    conn.sendall((json.dumps({"status": status}) + "\n").encode())
                except OSError:
                    pass
                conn.close()

    def _end_children(self) -> None:
        for pid in list(self.children):
            for kill in (os.killpg, os.kill):
                try:
                    kill(pid, signal.SIGKILL)
                    break
                except (ProcessLookupError, PermissionError):
                    continue
        for pid, conn in list(self.children.items()):
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass
            conn.close()
        self.children.clear()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl.forkserver",
                                     description="Fork built-in SITL and bridge processes warm (see module doc).")
    parser.add_argument("--socket", required=True, help="abstract Unix socket name to listen on")
    a = parser.parse_args(argv)
    try:
        server = ForkServer(a.socket)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            print(f"cpsdiff-forkserver: error: socket {a.socket!r} is already in use", file=sys.stderr)
            return 2
        raise
    return server.serve()


if __name__ == "__main__":
    sys.exit(main())
