"""A run's files: a fresh working folder, and the UNIX sockets an abruptly ended autopilot leaves behind."""
from __future__ import annotations

import os
import shutil


def fresh_dir(path: str) -> str:
    """An empty folder at `path` (whatever was there is removed): nothing leaks from one run into the next."""
    if os.path.lexists(path):
        shutil.rmtree(path) if os.path.isdir(path) and not os.path.islink(path) else os.remove(path)
    os.makedirs(path)
    return path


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
