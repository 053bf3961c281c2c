"""The Rerun sink: a recording fed from both ground stations' MAVLink streams, and the search's evaluations.

Threading: each vehicle's listener (`VehicleSink.__call__`) runs in that vehicle's ground-station
thread and touches only its own state; the one piece shared by both, the running Diff, is behind
a lock. Rerun's RecordingStream is itself thread-safe. Everything temporal goes out through
`send_columns` in batches (a batch per vehicle about every `FLUSH_WALL_S` wall seconds, or every
`FLUSH_WALL_SAVE_S` when only a file is written), with
explicit time columns, so no thread-local `set_time` state is involved.

Decimation (simulation time): PWM / current / mAh rows at most every `SERVO_DT_S`, poses every
`POSE_DT_S`, trajectory points every `TRAJ_DT_S`. Every SERVO_OUTPUT_RAW sample still goes into
the running mAh (the scenario's EnergyModel, the same left Riemann sum as harness.station.energy, in
floats: it agrees with the harness's exact figure to rounding as long as the motors draw nothing
before the mission starts, which holds while disarmed); `FlightViz.final` logs the exact result.

A listener never raises: the first exception disables that vehicle's sink with one warning on
stderr, so a visualisation problem can not end a flight.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from aircraft.geo import Home
from harness.families import dialect_for
from harness.station.energy import EnergyModel
from harness.model import Input
from harness.viz import scene

TIMELINE = "sim_time"            # the vehicles' own clocks (SERVO_OUTPUT_RAW.time_usec, ATTITUDE.time_boot_ms)
ITERATION = "iteration"          # evaluation index during a search
SERVO_DT_S = 0.04                # PWM, current, mAh: <= 25 Hz of simulation time
POSE_DT_S = 0.05                 # vehicle pose: <= 20 Hz
TRAJ_DT_S = 0.05                 # trajectory points: <= 20 Hz (GLOBAL_POSITION_INT comes at 10 Hz)
DIFF_DT_S = 0.2                  # running Diff: every 0.2 s of simulation time both vehicles have reached
DIFF_MIN_MAH = 10.0              # no running Diff until both have drawn this much (~1 s of hover): a ratio
                                 # of two near-zero figures, e.g. while one vehicle is armed and the other not yet, is noise
FLUSH_WALL_S = 0.2               # send a batch at least this often (wall clock) so a live viewer keeps up
FLUSH_WALL_SAVE_S = 2.0          # ... and when only a file is written (fewer, larger chunks: cheaper)
FLUSH_ROWS = 5000                # ... or when this many PWM rows are waiting
WRAP_US = 1 << 32

COLORS = {"a": (255, 127, 14), "b": (31, 119, 180)}      # A orange, B blue (matplotlib tab10)
PATH_COLOR, WAYPOINT_COLOR = (140, 140, 140), (110, 110, 110)   # mid-greys: visible on dark and light themes
# Radii are negative: UI points (screen pixels), so lines stay visible from 20 m to 2 km scenes.
SIDES = ("a", "b")


def _shade(rgb: tuple[int, int, int], k: int, n: int) -> tuple[int, int, int]:
    """The k-th of n shades of a colour (darker to lighter), for one vehicle's motors."""
    f = 0.6 + 0.8 * k / max(1, n - 1)
    return tuple(int(min(255, c * f + (40 if f > 1 else 0))) for c in rgb)  # type: ignore[return-value]


def _indexes(ts: Sequence[float], iteration: int | None) -> list:
    idx = [rr.TimeColumn(TIMELINE, duration=np.asarray(ts, dtype=np.float64))]
    if iteration is not None:
        idx.append(rr.TimeColumn(ITERATION, sequence=np.full(len(ts), iteration, dtype=np.int64)))
    return idx


# ---------------------------------------------------------------------------- shared Diff
class DiffTracker:
    """Running Diff = |A - B| / min(A, B) at simulation times both vehicles have reached.

    Each vehicle reports (t, mAh) at its logged rows; the value at tick k (t = k * DIFF_DT_S) is the
    first reported at or after it. A row is produced once both sides have tick k.
    """

    def __init__(self, step_s: float = DIFF_DT_S, min_mah: float = DIFF_MIN_MAH) -> None:
        self.step = step_s
        self.min_mah = min_mah
        self.lock = threading.Lock()
        self._ticks: dict[str, dict[int, float]] = {s: {} for s in SIDES}
        self._last: dict[str, int | None] = {s: None for s in SIDES}
        self.rows: list[tuple[float, float]] = []       # (t, Diff %), waiting to be sent

    def update(self, side: str, t_s: float, mah: float) -> None:
        k = math.floor(t_s / self.step + 1e-9)
        other = "b" if side == "a" else "a"
        with self.lock:
            last = self._last[side]
            first = k if last is None or k - last > 10_000 else last + 1
            if last is not None and k <= last:
                return
            mine, theirs = self._ticks[side], self._ticks[other]
            for j in range(first, k + 1):
                if j in theirs:
                    self._row(j, mah if side == "a" else theirs[j], theirs[j] if side == "a" else mah)
                    del theirs[j]
                else:
                    mine[j] = mah
            self._last[side] = k

    def _row(self, k: int, a: float, b: float) -> None:
        low = min(a, b)
        if low >= self.min_mah:
            self.rows.append((k * self.step, 100.0 * abs(a - b) / low))

    def finish(self, final_mah: dict[str, float]) -> None:
        """Both flights are over: ticks only one side reached pair with the other's final mAh."""
        with self.lock:
            for side in SIDES:
                other = "b" if side == "a" else "a"
                for k, mah in sorted(self._ticks[side].items()):
                    a, b = (mah, final_mah[other]) if side == "a" else (final_mah[other], mah)
                    self._row(k, a, b)
                self._ticks[side].clear()
            self.rows.sort()

    def take(self) -> list[tuple[float, float]]:
        with self.lock:
            rows, self.rows = self.rows, []
        return rows


# ---------------------------------------------------------------------------- one vehicle
class VehicleSink:
    """The listener of one vehicle: MAVLink messages in, decimated Rerun batches out."""

    def __init__(self, rec: "rr.RecordingStream", side: str, label: str, model: EnergyModel, home: Home,
                 diff: DiffTracker | None, iteration: int | None = None, on_flush=None,
                 flush_wall_s: float = FLUSH_WALL_S) -> None:
        self.rec, self.side, self.label, self.home = rec, side, label, home
        self.model = model
        self.channels = model.motor_channels
        self._pwm_lo, self._pwm_span = int(model.pwm_min), model.pwm_range
        self._amps_per_unit = model.current_at_full_a / (model.motors * model.pwm_range)
        self._amp_s = 0.0
        self._current_last = 0.0
        self._t_us_last = -1
        self.diff = diff
        self.iteration = iteration
        self.on_flush = on_flush
        self.flush_wall_s = flush_wall_s
        self.enabled = True
        self.messages = 0
        self.dialect = None
        self.armed: bool | None = None
        self.mode = ""
        self.item_index: int | None = None
        self.items: Sequence = ()
        # clocks
        self.t_s = 0.0
        self._wrap = 0
        self._raw_last = -1
        # latest state
        self._att: tuple[float, float, float] | None = None
        self._pos: tuple[float, float, float] | None = None
        self._vel = (0.0, 0.0, 0.0)
        self._t_pos = 0.0
        self._last_servo = -math.inf
        self._last_pose = -math.inf
        self._last_traj = -math.inf
        self._traj_prev: tuple[float, float, float] | None = None
        self._pending_servo: tuple | None = None        # latest servo row not logged (sent at close)
        # buffers
        self._servo: list[tuple] = []                   # (t, pwm..., current, mAh)
        self._pose: list[tuple] = []                    # (t, x, y, z, roll, pitch, yaw)
        self._traj: list[tuple] = []                    # (t, x0, y0, z0, x1, y1, z1)
        self._item: list[tuple[float, int]] = []
        self._text: list[tuple[float, str, str]] = []
        self._flushed_wall = time.monotonic()
        self.first_t: float | None = None
        self.last_t = 0.0
        self.lock = threading.RLock()                   # flush() may also be called from the main thread
        self._handlers = {"SERVO_OUTPUT_RAW": self._servo_msg, "ATTITUDE": self._attitude_msg,
                          "GLOBAL_POSITION_INT": self._position_msg, "HEARTBEAT": self._heartbeat_msg,
                          "MISSION_CURRENT": self._mission_current_msg, "STATUSTEXT": self._statustext_msg}

    # -- receiving ---------------------------------------------------------------------------
    def __call__(self, m: Any) -> None:
        if not self.enabled:
            return
        try:
            self._on(m)
        except Exception as exc:  # noqa: BLE001 - a viewer problem must not end a flight
            self.enabled = False
            print(f"cpsdiff: viz: vehicle {self.side.upper()} sink disabled after "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)

    def _on(self, m: Any) -> None:
        self.messages += 1
        handler = self._handlers.get(m.get_type())
        if handler is None:
            return
        handler(m)
        if time.monotonic() - self._flushed_wall >= self.flush_wall_s:
            self.flush()

    def _servo_msg(self, m: Any) -> None:
        raw = m.time_usec
        if self._raw_last >= 0 and raw < self._raw_last and self._raw_last - raw > (1 << 31):
            self._wrap += WRAP_US
        self._raw_last = raw
        t_us = raw + self._wrap
        if t_us <= self._t_us_last:                 # a duplicate (frozen clock on the ground) or out of order
            return
        ts = t_us / 1e6
        self._clock(ts)
        pwms = (m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw, m.servo5_raw, m.servo6_raw,
                m.servo7_raw, m.servo8_raw)
        motors = [pwms[c - 1] for c in self.channels]
        units = 0
        for p in motors:
            v = p - self._pwm_lo
            units += self._pwm_span if v > self._pwm_span else (v if v > 0 else 0)
        if self._t_us_last >= 0:                    # left Riemann sum, as harness.station.energy does
            self._amp_s += self._current_last * (t_us - self._t_us_last) / 1e6
        self._t_us_last = t_us
        self._current_last = current = units * self._amps_per_unit
        row = (ts, *motors, current, self._amp_s / 3.6)
        if ts >= self._last_servo + SERVO_DT_S - 1e-6:
            self._last_servo = ts
            self._log_servo(row)
        else:
            self._pending_servo = row

    def _attitude_msg(self, m: Any) -> None:
        ts = m.time_boot_ms / 1e3
        self._clock(ts)
        self._att = (m.roll, m.pitch, m.yaw)
        self._pose_row(ts)

    def _position_msg(self, m: Any) -> None:
        ts = m.time_boot_ms / 1e3
        self._clock(ts)
        x, y, _ = scene.enu_from_geodetic(self.home, m.lat / 1e7, m.lon / 1e7, 0.0)
        self._pos = (x, y, m.relative_alt / 1e3)
        self._vel = (m.vy / 100.0, m.vx / 100.0, -m.vz / 100.0)
        self._t_pos = ts
        if ts >= self._last_traj + TRAJ_DT_S - 1e-6:
            self._last_traj = ts
            prev = self._traj_prev or self._pos
            self._traj.append((ts, *prev, *self._pos))
            self._traj_prev = self._pos
        self._pose_row(ts)

    def _heartbeat_msg(self, m: Any) -> None:
        if m.get_srcComponent() != 1 or m.type in (6, 18):      # GCS / onboard computer heartbeats
            return
        if self.dialect is None:
            try:
                self.dialect = dialect_for(m.autopilot)
            except ValueError:
                return
        armed = bool(m.base_mode & 128)
        if armed != self.armed:
            if self.armed is not None:
                self._say("armed" if armed else "disarmed")
            self.armed = armed
        mode = self.dialect.mode_name(m.custom_mode)
        if mode != self.mode:
            self.mode = mode
            self._say(f"mode {mode}")

    def _mission_current_msg(self, m: Any) -> None:
        if self.dialect is None:
            return
        index = self.dialect.index_of_seq(m.seq)
        if index != self.item_index and index >= 0:
            self.item_index = index
            self._item.append((self.t_s, index))
            name = self.items[index].name if index < len(self.items) else "?"
            self._say(f"item {index}: {name}")

    def _statustext_msg(self, m: Any) -> None:
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        self._say(text.rstrip("\x00"), "WARN" if m.severity <= 4 else "INFO")

    @property
    def consumed_mah(self) -> float:
        """mAh drawn so far by the running integration (up to the last sample)."""
        return self._amp_s / 3.6

    def _clock(self, ts: float) -> None:
        if ts > self.t_s:
            self.t_s = ts

    def _say(self, text: str, level: str = "INFO") -> None:
        self._text.append((self.t_s, f"{self.side.upper()} {self.label}: {text}", level))

    def _log_servo(self, row: tuple) -> None:
        mah = row[-1]
        self._servo.append(row)
        self._pending_servo = None
        if self.first_t is None:
            self.first_t = row[0]
        self.last_t = max(self.last_t, row[0])
        if self.diff is not None:
            self.diff.update(self.side, row[0], mah)
        if len(self._servo) >= FLUSH_ROWS:
            self.flush()

    def _pose_row(self, ts: float) -> None:
        if self._pos is None or self._att is None or ts < self._last_pose + POSE_DT_S - 1e-6:
            return
        self._last_pose = ts
        dt = max(-0.2, min(0.2, ts - self._t_pos))    # position is 10 Hz: carry it to the attitude's time
        x, y, z = (p + v * dt for p, v in zip(self._pos, self._vel))
        self._pose.append((ts, x, y, z, *self._att))

    # -- sending -----------------------------------------------------------------------------
    def flush(self, final: bool = False) -> None:
        """Send what is buffered as column batches (and, at the end, the last unlogged sample)."""
        with self.lock:
            if final and self._pending_servo is not None:
                self._log_servo(self._pending_servo)
            servo, pose, traj = self._servo, self._pose, self._traj
            item, text = self._item, self._text
            self._servo, self._pose, self._traj, self._item, self._text = [], [], [], [], []
            self._flushed_wall = time.monotonic()
            rec, s, it = self.rec, self.side, self.iteration
            if servo:
                a = np.array(servo, dtype=np.float64)
                idx = _indexes(a[:, 0], it)
                n = len(self.channels)
                for k in range(n):
                    rec.send_columns(f"plots/{s}/pwm/m{k + 1}", indexes=idx, columns=rr.Scalars.columns(scalars=a[:, 1 + k]))
                rec.send_columns(f"plots/{s}/current", indexes=idx, columns=rr.Scalars.columns(scalars=a[:, 1 + n]))
                rec.send_columns(f"plots/{s}/consumed", indexes=idx, columns=rr.Scalars.columns(scalars=a[:, 2 + n]))
            if pose:
                a = np.array(pose, dtype=np.float64)
                q = scene.quat_enu_from_flu(a[:, 4], a[:, 5], a[:, 6])
                rec.send_columns(f"world/{s}/vehicle", indexes=_indexes(a[:, 0], it),
                                 columns=rr.Transform3D.columns(translation=a[:, 1:4], quaternion=q))
            if traj:
                a = np.array(traj, dtype=np.float64)
                rec.send_columns(f"world/{s}/trajectory", indexes=_indexes(a[:, 0], it),
                                 columns=rr.LineStrips3D.columns(strips=a[:, 1:7].reshape(-1, 2, 3)))
            if item:
                rec.send_columns(f"plots/{s}/mission_item", indexes=_indexes([r[0] for r in item], it),
                                 columns=rr.Scalars.columns(scalars=np.array([r[1] for r in item], dtype=np.float64)))
            if text:
                rec.send_columns(f"log/{s}", indexes=_indexes([r[0] for r in text], it),
                                 columns=rr.TextLog.columns(text=[r[1] for r in text], level=[r[2] for r in text]))
        if self.on_flush is not None:
            self.on_flush()


# ---------------------------------------------------------------------------- static content
def log_static_scene(rec: "rr.RecordingStream", scenario, inp: Input | None, labels: dict[str, str],
                     model: EnergyModel, root: str = "world") -> None:
    """Frame, fence, mission, vehicle shapes and series styles: everything that does not move."""
    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/home", rr.Points3D([[0.0, 0.0, 0.0]], radii=-5.0, colors=[(40, 170, 40)], labels=["home"]),
            static=True)
    box = scene.fence_box(scenario.fence, scenario.home)
    if box is not None:
        rec.log(f"{root}/fence", rr.Boxes3D(centers=[box[0]], half_sizes=[box[1]], colors=[(200, 60, 60)], fill_mode="MajorWireframe",
                                             radii=-1.0, labels=["fence"], show_labels=False), static=True)
    if inp is not None:
        log_mission(rec, f"{root}/mission", inp, scenario.home, static=True)
    pts = scene.mission_points(inp.mission.items, scenario.home)[0] if inp is not None else np.zeros((1, 3))
    scale = scene.vehicle_scale(pts)
    shape = scene.quad_shape(scale)
    for s in SIDES:
        c = COLORS[s]
        rec.log(f"{root}/{s}/vehicle/shape", rr.LineStrips3D(shape, colors=[c], radii=-1.5), static=True)
        rec.log(f"{root}/{s}/vehicle/label", rr.Points3D([[0.0, 0.0, 1.0 * scale]], radii=-0.5, colors=[c],
                                                          labels=[f"{s.upper()}: {labels[s]}"]), static=True)
        rec.log(f"{root}/{s}/trajectory", rr.LineStrips3D.from_fields(colors=[c], radii=-2.5), static=True)
        n = model.motors
        for k in range(n):
            rec.log(f"plots/{s}/pwm/m{k + 1}", rr.SeriesLines(colors=[_shade(c, k, n)], names=[f"{s.upper()} m{k + 1}"],
                                                               widths=[1.0]), static=True)
        rec.log(f"plots/{s}/current", rr.SeriesLines(colors=[c], names=[f"{s.upper()} {labels[s]} (A)"]), static=True)
        rec.log(f"plots/{s}/consumed", rr.SeriesLines(colors=[c], names=[f"{s.upper()} {labels[s]} (mAh)"]), static=True)
        rec.log(f"plots/{s}/mission_item", rr.SeriesLines(colors=[c], names=[f"{s.upper()} item"],
                                                           interpolation_mode="StepAfter"), static=True)
    rec.log("plots/diff", rr.SeriesLines(colors=[(90, 90, 90)], names=["Diff (%)"], widths=[2.0]), static=True)


def log_mission(rec: "rr.RecordingStream", path: str, inp: Input, home: Home, static: bool = False,
                indexes: list | None = None) -> None:
    """The planned path and its waypoints (labelled with item index and command)."""
    pts, labels = scene.mission_points(inp.mission.items, home)
    keep = [i for i, lab in enumerate(labels) if lab and lab != "home"]
    strips = rr.LineStrips3D([pts], colors=[PATH_COLOR], radii=-1.0)
    points = rr.Points3D(pts[keep], colors=[WAYPOINT_COLOR], radii=-4.0, labels=[labels[i] for i in keep])
    if static:
        rec.log(f"{path}/path", strips, static=True)
        rec.log(f"{path}/waypoints", points, static=True)
    else:
        rec.send_columns(f"{path}/path", indexes=indexes,
                         columns=rr.LineStrips3D.columns(strips=[pts], colors=[PATH_COLOR], radii=[-1.0]))
        rec.send_columns(f"{path}/waypoints", indexes=indexes,
                         columns=rr.Points3D.columns(positions=pts[keep], radii=np.full(len(keep), -4.0),
                                                     labels=[labels[i] for i in keep]).partition([len(keep)]))


# ---------------------------------------------------------------------------- blueprints
def _series(name: str, contents) -> "rrb.TimeSeriesView":
    """A plot of the whole flight (x axis: all of sim_time, shared by the plots; not a scrolling window)."""
    everything = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(name=name, contents=contents, plot_legend=rrb.PlotLegend(visible=True),
                              axis_x=rrb.TimeAxis(link="Independent", view_range=everything))


def flight_views(labels: dict[str, str], points: np.ndarray | None = None) -> tuple["rrb.View", "rrb.Container"]:
    """The 3-D view and the stack of plots of one paired flight (camera framing `points`, ENU)."""
    eye, target = scene.camera(points if points is not None else np.zeros((1, 3)))
    view3d = rrb.Spatial3DView(
        name="both flights (ENU m from home)", origin="world", contents=["world/**", "- world/eval/**"],
        time_ranges=[rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                          end=rrb.TimeRangeBoundary.cursor_relative())],
        line_grid=rrb.LineGrid3D(visible=True, spacing=10.0),
        eye_controls=rrb.EyeControls3D(kind="Orbital", position=eye, look_target=target, eye_up=[0.0, 0.0, 1.0]))
    plots = rrb.Vertical(
        rrb.Horizontal(_series(f"A {labels['a']}: PWM (us)", "plots/a/pwm/**"),
                       _series(f"B {labels['b']}: PWM (us)", "plots/b/pwm/**")),
        _series("current (A)", ["plots/a/current", "plots/b/current"]),
        _series("consumed (mAh)", ["plots/a/consumed", "plots/b/consumed"]),
        rrb.Horizontal(_series("Diff = |A - B| / min(A, B) (%)", "plots/diff"),
                       rrb.Tabs(_series("mission item", ["plots/a/mission_item", "plots/b/mission_item"]),
                                rrb.TextLogView(name="events", origin="log"),
                                rrb.TextDocumentView(name="result", origin="summary"))),
        row_shares=[1.2, 1, 1, 1])
    return view3d, plots


def flight_blueprint(labels: dict[str, str], points: np.ndarray | None = None) -> "rrb.Blueprint":
    """3-D view on the left, PWM / current / mAh / Diff / item plots on the right, on sim_time."""
    view3d, plots = flight_views(labels, points)
    return rrb.Blueprint(rrb.Horizontal(view3d, plots, column_shares=[1.1, 1.0]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed"), collapse_panels=True)


def search_blueprint(points: np.ndarray | None = None) -> "rrb.Blueprint":
    """A "search" tab (evaluation at the iteration cursor, Diff and best so far) and a "live flight" tab."""
    labels = {"a": "A", "b": "B"}
    view3d, plots = flight_views(labels, points)
    eye, target = scene.camera(points if points is not None else np.zeros((1, 3)))
    evals3d = rrb.Spatial3DView(name="evaluation at the iteration cursor", origin="world",
                                contents=["world/eval/**", "world/fence", "world/home"],
                                line_grid=rrb.LineGrid3D(visible=True, spacing=10.0),
                                eye_controls=rrb.EyeControls3D(kind="Orbital", position=eye, look_target=target,
                                                               eye_up=[0.0, 0.0, 1.0]))
    search = rrb.Vertical(
        rrb.TimeSeriesView(name="Diff per evaluation and best so far (%)", contents="search/**",
                           plot_legend=rrb.PlotLegend(visible=True)),
        rrb.TextLogView(name="evaluations", origin="log/search"),
        row_shares=[2, 1])
    return rrb.Blueprint(
        rrb.Tabs(rrb.Horizontal(evals3d, search, column_shares=[1, 1], name="search"),
                 rrb.Horizontal(view3d, plots, column_shares=[1.1, 1.0], name="live flight"), active_tab=0),
        rrb.TimePanel(timeline=ITERATION, state="collapsed"), collapse_panels=True)
