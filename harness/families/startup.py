"""An autopilot that will never fly, seen at once: its fatal lines read from its logs as it starts and runs.

A real ArduCopter that cannot read its parameter files prints ``PANIC: ...`` and keeps running
without ever asking its physics for a step; a PX4 whose start-up script fails prints why and exits;
an exec failure is one line of setpriv's. Waiting for a budget to run out would store such a run as
a timeout after minutes, a false finding. The watch reads the new lines of every log of the run's
folder (the autopilot's and the bridge's stdout / stderr) a few times a second and ends the run on
the first fatal line, quoting it:

* ``error`` when the run's set-up caused it: a line its Fatal marks so (an exec failure, a port or
  instance taken, PX4's start-up script missing a file the harness prepared), or one that names a
  file the harness wrote or a path it gave (the run's folder, cpsdiff's parameter files);
* the Fatal's own status otherwise (``died``: the autopilot itself failed; ``rejected``: it refused
  a parameter).
"""
from __future__ import annotations

import os
import re
import time
from collections import deque
from dataclasses import dataclass, field

from harness.model import Status

SCAN_EVERY_S = 0.25          # wall time between two reads of the logs
HEAR_S = 10.0                # a gated bridge that has not heard its autopilot by then never will


@dataclass(frozen=True)
class Fatal:
    """A line by which a process says it will not fly: a regular expression and the status it means."""

    pattern: str
    status: Status = Status.DIED
    retry: bool = False          # the machine's doing (a port, an instance taken): worth another instance

    def match(self, line: str) -> bool:
        """True if `line` is this fatal line."""
        return re.search(self.pattern, line) is not None


# Every process the harness starts: an exec failure of its command line, a port someone else holds.
GENERIC: tuple[Fatal, ...] = (
    Fatal(r"^setpriv: failed to execute", Status.ERROR),
    Fatal(r"already in use|EADDRINUSE", Status.ERROR, retry=True),
)


class LogTail:
    """The new complete lines of one growing log file, read from where the last read stopped."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.offset = 0
        self.rest = b""

    def lines(self) -> list[str]:
        """Lines written since the last call (a partial last line waits for its end, or for `flush`)."""
        try:
            with open(self.path, "rb") as f:
                size = os.fstat(f.fileno()).st_size
                if size < self.offset:                     # truncated: start over
                    self.offset, self.rest = 0, b""
                f.seek(self.offset)
                data = f.read()
        except OSError:
            return []
        self.offset += len(data)
        chunks = (self.rest + data).split(b"\n")
        self.rest = chunks.pop()
        return [c.decode("utf-8", "replace").rstrip("\r") for c in chunks]

    def flush(self) -> list[str]:
        """The rest: new lines and an unterminated last line (the process has exited)."""
        out = self.lines()
        if self.rest:
            out.append(self.rest.decode("utf-8", "replace"))
            self.rest = b""
        return out


@dataclass(frozen=True)
class Finding:
    """Why a run's controller will not fly: the status to store, the reason, and whether another instance may help."""

    status: Status
    reason: str
    retry: bool = False


@dataclass
class StartupWatch:
    """Reads the logs of one run's folder for fatal lines; `own` are the paths the harness made or gave."""

    log_dir: str
    fatals: tuple[Fatal, ...] = ()
    own: list[str] = field(default_factory=list)
    tails: dict[str, LogTail] = field(default_factory=dict)
    recent: deque = field(default_factory=lambda: deque(maxlen=200))   # (log name, line), oldest first
    _next: float = 0.0

    def _logs(self) -> list[str]:
        try:
            names = sorted(os.listdir(self.log_dir))
        except OSError:
            return []
        return [n for n in names if n.endswith((".stdout.log", ".stderr.log"))]

    def scan(self, final: bool = False) -> Finding | None:
        """The first fatal line written since the last scan; None if there is none.

        Reads at most every SCAN_EVERY_S unless `final` (a process exited: read everything left).
        """
        now = time.monotonic()
        if not final and now < self._next:
            return None
        self._next = now + SCAN_EVERY_S
        found = None
        for name in self._logs():
            tail = self.tails.get(name)
            if tail is None:
                tail = self.tails[name] = LogTail(os.path.join(self.log_dir, name))
            for line in (tail.flush() if final else tail.lines()):
                text = line.strip()
                if not text:
                    continue
                self.recent.append((name, text))
                if found is None:
                    found = self.classify(text, name)
        return found

    def classify(self, line: str, log: str) -> Finding | None:
        """A Finding if `line` is fatal: error when it names a path of the harness's, else its Fatal's status."""
        for fatal in GENERIC + self.fatals:
            if fatal.match(line):
                status = Status.ERROR if any(p and p in line for p in self.own) else fatal.status
                return Finding(status, f"{_who(log)}: {line}", fatal.retry)
        return None

    def last_words(self, failure: bool = True) -> str:
        """For a reason with nothing better: the last line that reads like a failure (`failure`, else none is
        looked for: a process killed by a signal said nothing of it), else the last line."""
        self.scan(final=True)
        for name, line in reversed(self.recent if failure else ()):
            if re.search(r"error|panic|fail|abort|exception|not found", line, re.IGNORECASE):
                return f"{_who(name)}: {line}"
        return f"{_who(self.recent[-1][0])}: {self.recent[-1][1]}" if self.recent else ""


def _who(log: str) -> str:
    """The process a log file is of (`px4.stdout.log` -> px4)."""
    return log.split(".")[0]
