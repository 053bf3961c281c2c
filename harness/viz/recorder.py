"""Opening a Rerun stream (spawned viewer, gRPC + web viewer, or .rrd file), and the two front ends:
`FlightViz` (one paired flight, fed live by both ground stations) and `SearchViz` (a search's
evaluations on the `iteration` timeline). See harness/viz/__init__.py for the contract.
"""
from __future__ import annotations

import math
import os
import shutil
import socket
import sys
import time
import uuid
from urllib.parse import quote

import numpy as np
import rerun as rr

from harness.model import Evaluation, Input, Status
from harness.viz import scene
from harness.viz.sink import (COLORS, FLUSH_WALL_S, FLUSH_WALL_SAVE_S, ITERATION, SIDES, TIMELINE, DiffTracker, VehicleSink, flight_blueprint,
                              log_mission, log_static_scene, search_blueprint)
from harness.errors import InputError

GRPC_PORT = 9876         # the viewer's ports (CPSDIFF_VIZ_GRPC_PORT / CPSDIFF_VIZ_WEB_PORT override them)
WEB_PORT = 9090

FLUSH_TIMEOUT_S = 10.0


def _port(env: str, default: int) -> int:
    try:
        return int(os.environ.get(env, default))
    except ValueError:
        raise InputError(f"{env}: {os.environ[env]!r} is not a port number") from None


class Stream:
    """A RecordingStream connected the way --viz asked, and how to end it."""

    def __init__(self, mode: str, path: str | None, keep_s: float | None, blueprint, name: str) -> None:
        self.mode, self.path, self.keep_s = mode, path, keep_s
        self.url: str | None = None
        self.rec = rr.RecordingStream("cpsdiff", recording_id=str(uuid.uuid4()))
        if mode == "save":
            assert path is not None
            folder = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(folder):
                raise InputError(f"--viz save: {path}: folder {folder} does not exist")
            self.rec.save(path, default_blueprint=blueprint)
        elif mode == "live":
            if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                raise InputError("--viz live: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                                 "use --viz serve (web viewer) or --viz save FILE.rrd")
            exe = shutil.which("rerun") or os.path.join(os.path.dirname(sys.executable), "rerun")
            try:
                rr.spawn(recording=self.rec, executable_path=exe if os.path.exists(exe) else None,
                         port=_port("CPSDIFF_VIZ_GRPC_PORT", GRPC_PORT), default_blueprint=blueprint)
            except Exception as exc:  # noqa: BLE001 - e.g. no display, no viewer binary
                raise InputError(f"--viz live: cannot start the Rerun viewer ({exc}); "
                                 "on a machine without a display use --viz serve or --viz save FILE.rrd") from None
        elif mode == "serve":
            grpc_port, web_port = _port("CPSDIFF_VIZ_GRPC_PORT", GRPC_PORT), _port("CPSDIFF_VIZ_WEB_PORT", WEB_PORT)
            try:
                grpc_url = self.rec.serve_grpc(grpc_port=grpc_port, default_blueprint=blueprint)
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
            except Exception as exc:  # noqa: BLE001 - port in use
                raise InputError(f"--viz serve: cannot serve on ports {grpc_port} (gRPC) / {web_port} (web): {exc} "
                                 "(set CPSDIFF_VIZ_GRPC_PORT / CPSDIFF_VIZ_WEB_PORT)") from None
            host = socket.gethostname()
            data = grpc_url.replace("127.0.0.1", host)
            self.url = f"http://{host}:{web_port}/?url={quote(data, safe='')}"
            print(f"cpsdiff: viz: open {self.url}\n"
                  f"cpsdiff: viz: (or the native viewer: rerun --connect {data}; "
                  f"both bind all interfaces; localhost works on this machine)", file=sys.stderr, flush=True)
        else:
            raise InputError(f"--viz: unknown mode {mode!r}")
        self.rec.send_recording_name(name)

    def close(self) -> None:
        """Flush; a file is finished (footer written), a server keeps serving until hold().

        Never raises: a viewer that went away (closed window, dropped connection) costs at most
        FLUSH_TIMEOUT_S and one line on stderr, not the run's result.
        """
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as exc:  # noqa: BLE001
            print(f"cpsdiff: viz: not everything reached the viewer: {exc}", file=sys.stderr)
        if self.mode != "serve":
            try:
                self.rec.disconnect()
            except Exception as exc:  # noqa: BLE001
                print(f"cpsdiff: viz: {exc}", file=sys.stderr)

    def hold(self) -> None:
        """serve: keep the data available for viewers (KEEP_S seconds, or until Ctrl-C)."""
        if self.mode != "serve":
            return
        try:
            if self.keep_s is None:
                print("cpsdiff: viz: still serving; Ctrl-C to stop", file=sys.stderr, flush=True)
                while True:
                    time.sleep(3600)
            elif self.keep_s > 0:
                time.sleep(self.keep_s)
        except KeyboardInterrupt:
            pass
        try:
            self.rec.disconnect()
        except Exception as exc:  # noqa: BLE001
            print(f"cpsdiff: viz: {exc}", file=sys.stderr)


def _summary_markdown(ev: Evaluation) -> str:
    """The result table of a paired run, as markdown for the viewer's "result" tab."""
    rows = [("controller", lambda r: r.controller), ("status", lambda r: r.status.value),
            ("consumed (mAh)", lambda r: f"{r.consumed_mah:.1f}"), ("pack (%)", lambda r: f"{r.pack_pct:.2f}"),
            ("flight time (s)", lambda r: f"{r.flight_time_s:.1f}"), ("distance (m)", lambda r: f"{r.distance_m:.0f}"),
            ("mean current (A)", lambda r: f"{r.mean_current_a:.2f}"),
            ("peak current (A)", lambda r: f"{r.peak_current_a:.2f}"),
            ("per item (mAh)", lambda r: ", ".join(f"{x:.1f}" for x in r.per_item_mah))]
    lines = ["| | A | B |", "|---|---|---|"]
    lines += [f"| {name} | {f(ev.a)} | {f(ev.b)} |" for name, f in rows]
    for side, r in (("A", ev.a), ("B", ev.b)):
        if r.reason:
            lines.append(f"\n**{side}:** {r.reason}")
    d = ev.diff
    lines.append(f"\n**Diff = |A - B| / min(A, B) = {d * 100:.2f} %**" if d is not None and math.isfinite(d)
                 else "\n**Diff undefined** (a run did not end OK, or drew nothing)")
    return "\n".join(lines)


def _stored_trace(log_dir: str):
    """The trace fly_one saved in a run's log folder (trace.npz), or None."""
    if not log_dir:
        return None
    path = os.path.join(log_dir, "trace.npz")
    if not os.path.exists(path):
        return None
    from harness.station.telemetry import load_trace
    try:
        return load_trace(path)
    except InputError:
        return None


class FlightViz:
    """One paired flight: both ground stations' listeners feed one recording."""

    def __init__(self, mode: str | None, path: str | None, keep_s: float | None, scenario, inp: Input,
                 label_a: str, label_b: str, stream: Stream | None = None, iteration: int | None = None) -> None:
        self.labels = {"a": label_a, "b": label_b}
        self.scenario, self.input, self.iteration = scenario, inp, iteration
        points = scene.mission_points(inp.mission.items, scenario.home)[0]
        self.stream = stream or Stream(mode or "save", path, keep_s, flight_blueprint(self.labels, points),
                                       f"fly {inp.mission.name or 'mission'}: A {label_a} vs B {label_b}")
        self._owns_stream = stream is None
        self.rec = self.stream.rec
        model = scenario.energy
        log_static_scene(self.rec, scenario, inp, self.labels, model)
        self.diff = DiffTracker()
        every = FLUSH_WALL_SAVE_S if self.stream.mode == "save" else FLUSH_WALL_S
        self.sinks = {s: VehicleSink(self.rec, s, self.labels[s], model, scenario.home, self.diff, iteration,
                                     on_flush=self._send_diff, flush_wall_s=every) for s in SIDES}
        for s in self.sinks.values():
            s.items = inp.mission.items
        self._closed = False

    @property
    def url(self) -> str | None:
        return self.stream.url

    def listeners(self) -> tuple[VehicleSink, VehicleSink]:
        """(listener for A, listener for B): each takes every pymavlink message of its vehicle."""
        return self.sinks["a"], self.sinks["b"]

    def _send_diff(self) -> None:
        rows = self.diff.take()
        if rows:
            a = np.array(rows, dtype=np.float64)
            idx = [rr.TimeColumn(TIMELINE, duration=a[:, 0])]
            if self.iteration is not None:
                idx.append(rr.TimeColumn(ITERATION, sequence=np.full(len(a), self.iteration)))
            self.rec.send_columns("plots/diff", indexes=idx, columns=rr.Scalars.columns(scalars=a[:, 1]))

    def final(self, ev: Evaluation, trace_a=None, trace_b=None) -> None:
        """After the flight: the last samples, the exact final Diff at the end, and the result table.

        Never raises (a viewer problem must not lose the result): a failure is one line on stderr.
        """
        try:
            self._final(ev)
        except Exception as exc:  # noqa: BLE001
            print(f"cpsdiff: viz: could not log the result: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _final(self, ev: Evaluation) -> None:
        for s in self.sinks.values():
            s.flush(final=True)
        self.diff.finish({side: s.consumed_mah for side, s in self.sinks.items()})
        self._send_diff()
        t_end = max(s.last_t for s in self.sinks.values())
        idx = [rr.TimeColumn(TIMELINE, duration=[t_end])]
        if self.iteration is not None:
            idx.append(rr.TimeColumn(ITERATION, sequence=[self.iteration]))
        d = ev.diff
        if d is not None and math.isfinite(d):
            self.rec.send_columns("plots/diff", indexes=idx, columns=rr.Scalars.columns(scalars=[100.0 * d]))
        text = (f"result: Diff {100.0 * d:.2f} %" if d is not None and math.isfinite(d) else "result: Diff undefined")
        text += f" (A {ev.a.status.value} {ev.a.consumed_mah:.1f} mAh, B {ev.b.status.value} {ev.b.consumed_mah:.1f} mAh)"
        self.rec.send_columns("log/result", indexes=idx, columns=rr.TextLog.columns(
            text=[text], level=["INFO" if d is not None else "WARN"]))
        self.rec.log("summary", rr.TextDocument(_summary_markdown(ev), media_type="text/markdown"), static=True)

    def close(self) -> None:
        """Send everything still buffered and end the stream (a .rrd is complete after this)."""
        if self._closed:
            return
        self._closed = True
        for s in self.sinks.values():
            s.flush(final=True)
        if self._owns_stream:
            self.stream.close()
        else:
            try:
                self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001
                print(f"cpsdiff: viz: not everything reached the viewer: {exc}", file=sys.stderr)

    def hold(self) -> None:
        """--viz serve: keep serving after the run (KEEP_S seconds, or until Ctrl-C)."""
        if self._owns_stream:
            self.stream.hold()


class SearchViz:
    """A search: Diff per evaluation and best so far on the `iteration` timeline."""

    def __init__(self, mode: str, path: str | None, keep_s: float | None, scenario) -> None:
        self.scenario = scenario
        box = scene.fence_box(scenario.fence, scenario.home)
        points = np.array([box[0] - box[1], box[0] + box[1]]) if box is not None else None
        self.stream = Stream(mode, path, keep_s, search_blueprint(points), f"search {scenario.name or ''}".strip())
        self.rec = self.stream.rec
        self.best: float | None = None
        self.best_idx: int | None = None
        self.count = 0
        log_static_scene(self.rec, scenario, None, {"a": "A", "b": "B"}, scenario.energy)
        self.rec.log("search/diff", rr.SeriesPoints(colors=[(90, 90, 90)], names=["Diff (%)"], marker_sizes=[3.0]),
                     static=True)
        self.rec.log("search/best", rr.SeriesLines(colors=[(214, 39, 40)], names=["best so far (%)"], widths=[2.0],
                                                   interpolation_mode="StepAfter"), static=True)

    @property
    def url(self) -> str | None:
        return self.stream.url

    def evaluation(self, idx: int, evaluation: Evaluation, trace_a=None, trace_b=None) -> None:
        """Log one finished evaluation at iteration `idx`: its Diff, best so far, mission and paths.

        Traces not given are read from the runs' log folders (`<log_dir>/trace.npz`) when there.
        Never raises: a failure is one line on stderr, the search goes on.
        """
        try:
            self._evaluation(idx, evaluation, trace_a, trace_b)
        except Exception as exc:  # noqa: BLE001
            print(f"cpsdiff: viz: evaluation {idx} not shown: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _evaluation(self, idx: int, evaluation: Evaluation, trace_a, trace_b) -> None:
        self.count += 1
        col = [rr.TimeColumn(ITERATION, sequence=[int(idx)])]
        d = evaluation.diff
        if d is not None and math.isfinite(d):
            self.rec.send_columns("search/diff", indexes=col, columns=rr.Scalars.columns(scalars=[100.0 * d]))
            if self.best is None or d > self.best:
                self.best, self.best_idx = d, int(idx)
        if self.best is not None:
            self.rec.send_columns("search/best", indexes=col, columns=rr.Scalars.columns(scalars=[100.0 * self.best]))
        a, b = evaluation.a, evaluation.b
        if d is None:
            why = "; ".join(f"{s} {r.status.value}: {r.reason}" for s, r in (("A", a), ("B", b)) if r.status is not Status.OK)
            text, level = f"#{idx}: Diff undefined ({why})", "WARN"
        elif not math.isfinite(d):
            text, level = f"#{idx}: Diff infinite (A {a.consumed_mah:.1f} mAh, B {b.consumed_mah:.1f} mAh)", "WARN"
        else:
            text, level = (f"#{idx}: Diff {100 * d:.2f} % (A {a.consumed_mah:.1f} mAh, B {b.consumed_mah:.1f} mAh; "
                           f"{len(evaluation.input.mission)} items)"), "INFO"
        if self.best is not None:
            text += f"; best {100 * self.best:.2f} % at #{self.best_idx}"
        self.rec.send_columns("log/search", indexes=col, columns=rr.TextLog.columns(text=[text], level=[level]))
        log_mission(self.rec, "world/eval/mission", evaluation.input, self.scenario.home, indexes=col)
        for s, tr in (("a", trace_a), ("b", trace_b)):
            if tr is None:
                tr = _stored_trace(getattr(evaluation, s).log_dir)
            if tr is not None and len(tr) > 1:
                pts = scene.enu_from_ned(tr.pos_ned[:: max(1, len(tr) // 2000)])
                self.rec.send_columns(f"world/eval/{s}/path", indexes=col, columns=rr.LineStrips3D.columns(
                    strips=[pts], colors=[COLORS[s]], radii=[-2.5]))

    def flight(self, idx: int, inp: Input, label_a: str, label_b: str) -> FlightViz:
        """Live listeners for evaluation `idx` flown in this process (rows carry sim_time and iteration)."""
        return FlightViz(None, None, None, self.scenario, inp, label_a, label_b, stream=self.stream, iteration=idx)

    def close(self) -> None:
        self.stream.close()

    def hold(self) -> None:
        self.stream.hold()

