"""A headless Chromium driven over the Chrome DevTools Protocol on a pipe (no WebDriver, no extra package).

`Browser()` starts Debian's chromium with --remote-debugging-pipe: the protocol's JSON messages,
each ended by a NUL byte, go to the browser on its fd 3 and come back on its fd 4. `open(url)`
loads a page in a new tab and returns what a test needs to know about it: every image with its
natural size, and every error the page raised (console errors, uncaught exceptions, log entries of
level error, failed loads).
"""
from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--no-default-browser-check",
         "--remote-debugging-pipe")


def chromium() -> str | None:
    """The chromium binary on PATH (Debian's package), or None."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class Page:
    """What a loaded page showed: its title, its images (src head, complete, naturalWidth, naturalHeight), errors."""

    title: str
    images: list[dict[str, Any]]
    errors: list[str] = field(default_factory=list)
    tables: int = 0


class Browser:
    """One headless chromium with a fresh profile, ended (with its profile) on close()."""

    def __init__(self, binary: str | None = None, timeout_s: float = 60.0) -> None:
        binary = binary or chromium()
        if binary is None:
            raise FileNotFoundError("chromium is not installed")
        self.timeout_s = timeout_s
        self.profile = tempfile.mkdtemp(prefix="cpsdiff-chromium-")
        to_r, self._to_w = os.pipe()          # we write, chromium reads on its fd 3
        self._from_r, from_w = os.pipe()      # chromium writes on its fd 4, we read

        def child_fds() -> None:           # in the child: our ends on its fds 3 and 4, whatever numbers they had
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (to_r, from_w)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        # close_fds=False: subprocess would close fds 3 and 4 after child_fds; every other fd of ours is
        # close-on-exec anyway (Python's default)
        self.proc = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={self.profile}", "about:blank"],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     preexec_fn=child_fds, close_fds=False, start_new_session=True)
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._next = 0
        self.events: list[dict[str, Any]] = []

    # -- the protocol --------------------------------------------------------------------------
    def _read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("chromium did not answer in time")
            r, _, _ = select.select([self._from_r], [], [], left)
            if r:
                chunk = os.read(self._from_r, 1 << 20)
                if not chunk:
                    raise ConnectionError("chromium closed its DevTools pipe")
                self._buf += chunk
        msg, _, self._buf = self._buf.partition(b"\0")
        return json.loads(msg)

    def send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> dict[str, Any]:
        """Call a DevTools method and wait for its result (events that come first are kept in `events`)."""
        self._next += 1
        msg: dict[str, Any] = {"id": self._next, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            m = self._read(deadline)
            if m.get("id") == self._next:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_for(self, method: str, session: str) -> dict[str, Any]:
        """Wait for an event of this page (or find it among those already received)."""
        deadline = time.monotonic() + self.timeout_s
        for m in self.events:
            if m.get("method") == method and m.get("sessionId") == session:
                return m
        while True:
            m = self._read(deadline)
            self.events.append(m)
            if m.get("method") == method and m.get("sessionId") == session:
                return m

    # -- pages ---------------------------------------------------------------------------------
    def open(self, url: str) -> Page:
        """Load `url` in a new tab, wait for its load event and a moment for late errors, and report on it."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        s = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable", session=s)
        self.send("Page.navigate", {"url": url}, session=s)
        self.wait_for("Page.loadEventFired", s)
        probe = ("JSON.stringify({title: document.title, tables: document.querySelectorAll('table').length,"
                 " images: Array.from(document.images).map(i => ({src: i.src.slice(0, 40), complete: i.complete,"
                 " naturalWidth: i.naturalWidth, naturalHeight: i.naturalHeight}))})")
        time.sleep(0.5)
        value = json.loads(self.send("Runtime.evaluate", {"expression": probe, "returnByValue": True},
                                     session=s)["result"]["value"])
        errors = []
        for m in self.events:
            if m.get("sessionId") != s:
                continue
            p = m.get("params", {})
            if m.get("method") == "Runtime.exceptionThrown":
                det = p.get("exceptionDetails", {})
                errors.append(f"exception: {det.get('text', '')} {det.get('exception', {}).get('description', '')}")
            elif m.get("method") == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                errors.append("console: " + " ".join(str(a.get("value", a.get("description", "")))
                                                     for a in p.get("args", [])))
            elif m.get("method") == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                errors.append("log: " + p["entry"].get("text", ""))
            elif m.get("method") == "Network.loadingFailed":
                errors.append("load failed: " + p.get("errorText", ""))
        return Page(value["title"], value["images"], errors, value["tables"])

    def close(self) -> None:
        """End chromium (Browser.close, then the process group) and remove its profile."""
        try:
            self.send("Browser.close")
        except Exception:
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()
        for fd in (self._to_w, self._from_r):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
