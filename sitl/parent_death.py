"""The kernel's parent-death signal (PR_SET_PDEATHSIG): a process that must never outlive its parent asks for it.

cpsdiff's own (Linux prctl(2)).
"""
from __future__ import annotations

import ctypes

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int) -> None:
    """Ask Linux to send `sig` to this process when the thread that started it ends (no-op elsewhere)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
    except (OSError, AttributeError):
        pass
