"""What the benchmark groups measure a process or a campaign with: CPU time from /proc, a campaign that flew."""
from __future__ import annotations

import glob
import threading
import time


def process_cpu_s(pid: int) -> float:
    """CPU seconds used so far by every thread of a process (/proc/PID/task/*/schedstat, ns)."""
    total = 0
    for path in glob.glob(f"/proc/{pid}/task/*/schedstat"):
        try:
            with open(path) as f:
                total += int(f.read().split()[0])
        except (OSError, ValueError, IndexError):
            pass
    return total / 1e9


def thread_cpu_s(thread: threading.Thread) -> float:
    """CPU seconds used so far by a thread of this process."""
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def require_flown(summary, what: str) -> None:
    """Raise if any evaluation of a campaign summary died or errored: a rate of runs that never flew
    would measure nothing."""
    broken = {k: n for k, n in summary.status_counts.get("pair", {}).items() if k in ("died", "error")}
    if broken:
        raise RuntimeError(f"{what}: evaluations that did not fly: {broken}")
