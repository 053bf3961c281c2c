"""A run's files: a fresh working folder (by a plain path, for the autopilots' start-up scripts), and the
UNIX sockets an abruptly ended autopilot leaves behind."""
from __future__ import annotations

import os
import re
import shutil
import tempfile

# What a path may hold to be passed as is to an autopilot's own start-up: PX4's rcS expands
# ${R}etc/... unquoted (a space splits it), ArduPilot splits --defaults at commas.
_PLAIN = re.compile(r"[A-Za-z0-9_./+-]+")


def fresh_dir(path: str) -> str:
    """An empty folder at `path` (whatever was there is removed): nothing leaks from one run into the next."""
    if os.path.lexists(path):
        shutil.rmtree(path) if os.path.isdir(path) and not os.path.islink(path) else os.remove(path)
    os.makedirs(path)
    return path


def work_dir(place: str) -> tuple[str, str | None]:
    """A fresh, empty working folder for an autopilot, by a path made only of [A-Za-z0-9_./+-].

    Returns (the path to give the autopilot, None) when `place` is such a path; otherwise the folder
    is made in the temporary folder, `place` becomes a symlink to it, and the second value is that
    temporary folder, which `move_back` puts in its place when the run ends. Not an alias: PX4 takes
    its folder from getcwd(), which resolves every symlink.
    """
    full = os.path.abspath(place)
    if _PLAIN.fullmatch(full):
        return fresh_dir(full), None
    base = tempfile.gettempdir()
    tmp = tempfile.mkdtemp(prefix="cpsdiff-run-", dir=base if _PLAIN.fullmatch(base) else "/tmp")
    os.chmod(tmp, 0o755)                     # as os.makedirs would have made it
    if os.path.lexists(full):
        shutil.rmtree(full) if os.path.isdir(full) and not os.path.islink(full) else os.remove(full)
    os.makedirs(os.path.dirname(full), exist_ok=True)
    os.symlink(tmp, full)
    return tmp, tmp


def move_back(tmp: str, place: str) -> None:
    """Put a working folder made by work_dir in the temporary folder back in its place in the run's folder."""
    if os.path.islink(place):
        os.remove(place)
    if os.path.isdir(tmp) and not os.path.lexists(place):
        shutil.move(tmp, place)


def socket_alive(path: str) -> bool:
    """True if a process accepts connections on this UNIX socket."""
    import socket as _socket
    if not os.path.exists(path):
        return False
    s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    s.settimeout(0.2)
    try:
        s.connect(path)
        return True
    except (ConnectionRefusedError, FileNotFoundError):
        return False             # nobody listens: stale
    except OSError:
        return True              # a busy listener (full backlog, timeout) is still a listener
    finally:
        s.close()


def remove_stale_socket(path: str) -> bool:
    """Remove a UNIX socket nobody serves any more (a SIGKILLed PX4's); True if removed."""
    if os.path.lexists(path) and not socket_alive(path):
        try:
            os.unlink(path)
            return True
        except OSError:
            return False
    return False
