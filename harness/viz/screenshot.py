"""Screenshot of a page in headless Chromium, after it had time to render (how docs/img/viewer.png is made).

    python -m harness.viz.screenshot URL OUT.png [--wait S] [--size 1600x900]

It starts `chromium --headless` with software WebGL (SwiftShader), opens URL through the Chrome
DevTools Protocol, waits S seconds of wall time (the Rerun web viewer loads a large wasm file and
renders slowly on a software rasteriser) and saves a PNG. Standard library only: the few
WebSocket frames the protocol needs are written by hand (RFC 6455, client side).

The README screenshot was made with a flight served live, of a paper-style mission inside
scenarios/paper.yaml's fence (TAKEOFF 10 m; WAYPOINT N18 E20 15 m; LOITER_TIME N-17 E18 8 m 3 s;
WAYPOINT N-18 E-20 18 m; WAYPOINT N16 E-18 12 m; LAND), saved as demo.waypoints with
harness.station.missionfile.save_waypoints:

    CPSDIFF_VIZ_GRPC_PORT=19881 CPSDIFF_VIZ_WEB_PORT=19094 cpsdiff fly --scenario scenarios/paper.yaml \\
        --mission-file demo.waypoints --speedup 1 --viz serve 40 &
    python -m harness.viz.screenshot \\
        "http://localhost:19094/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A19881%2Fproxy" docs/img/viewer.png --wait 50
"""
from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request
from urllib.parse import urlparse


class _WebSocket:
    """A minimal blocking WebSocket client: text frames out (masked), text frames in."""

    def __init__(self, url: str, timeout_s: float = 60.0) -> None:
        u = urlparse(url)
        self.sock = socket.create_connection((u.hostname, u.port or 80), timeout=timeout_s)
        key = base64.b64encode(os.urandom(16)).decode()
        req = (f"GET {u.path or '/'} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
        self.sock.sendall(req.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake: connection closed")
            head += chunk
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status:
            raise ConnectionError(f"websocket handshake refused: {status.decode(errors='replace')}")
        self.buf = head.split(b"\r\n\r\n", 1)[1]

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def send(self, text: str) -> None:
        data = text.encode()
        n = len(data)
        head = bytes([0x81])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self) -> str:
        parts = []
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            payload = self._read(n)
            opcode = b0 & 0x0F
            if opcode == 0x8:
                raise ConnectionError("websocket closed by the browser")
            if opcode in (0x9, 0xA):          # ping / pong: not used by the DevTools protocol in practice
                continue
            parts.append(payload)
            if b0 & 0x80:
                return b"".join(parts).decode()

    def close(self) -> None:
        self.sock.close()


def screenshot(url: str, out: str, wait_s: float = 40.0, size: tuple[int, int] = (1600, 900),
               chromium: str | None = None, port: int = 0) -> None:
    """Open `url` in headless Chromium, wait `wait_s` seconds, save a PNG of the page to `out`."""
    exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if not exe:
        raise SystemExit("screenshot: no chromium on PATH (Debian: apt-get install chromium)")
    if not port:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
    w, h = size
    profile = tempfile.mkdtemp(prefix="cpsdiff-chromium-")
    proc = subprocess.Popen(
        [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--no-first-run",
         f"--user-data-dir={profile}", f"--window-size={w},{h}", f"--remote-debugging-port={port}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2) as r:
                    tabs = json.load(r)
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise SystemExit("screenshot: chromium did not start its DevTools endpoint") from None
                time.sleep(0.2)
        page = next(t for t in tabs if t.get("type") == "page")
        ws = _WebSocket(page["webSocketDebuggerUrl"])
        ids = iter(range(1, 1 << 30))

        def call(method: str, **params):
            i = next(ids)
            ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                msg = json.loads(ws.recv())
                if msg.get("id") == i:
                    if "error" in msg:
                        raise SystemExit(f"screenshot: {method}: {msg['error']}")
                    return msg.get("result", {})

        call("Emulation.setDeviceMetricsOverride", width=w, height=h, deviceScaleFactor=1, mobile=False)
        call("Page.navigate", url=url)
        time.sleep(wait_s)
        data = call("Page.captureScreenshot", format="png")["data"]
        with open(out, "wb") as f:
            f.write(base64.b64decode(data))
        ws.close()
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m harness.viz.screenshot", description=__doc__.split("\n")[0])
    p.add_argument("url")
    p.add_argument("out")
    p.add_argument("--wait", type=float, default=40.0, help="seconds to let the page load and render")
    p.add_argument("--size", default="1600x900", help="WIDTHxHEIGHT in pixels")
    a = p.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    screenshot(a.url, a.out, a.wait, (w, h))
    print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
