"""The exclusive lock of a campaign or study: one process flies it at a time (campaigns, confirm, promote, fidelity)."""
from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from harness.errors import InputError


class CampaignLock:
    """An exclusive lock on a campaign (flock: released by the kernel even on SIGKILL)."""

    def __init__(self, path: Path, what: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "a+")
        try:
            fcntl.flock(self._f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._f.close()
            raise InputError(f"{what}: being run by another process right now (lock {path})") from None
        self._f.seek(0)
        self._f.truncate()
        self._f.write(f"{os.getpid()}\n")
        self._f.flush()

    def release(self) -> None:
        with contextlib.suppress(OSError):
            fcntl.flock(self._f, fcntl.LOCK_UN)
        self._f.close()
