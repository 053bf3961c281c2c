"""Flying inputs: one vehicle (`fly_one`) and the paired run of both controllers (`fly_pair`).

Both vehicles fly the same input at the same time, each as its own process(es) with its own
ports. Every process is ended when its run ends, on every path: success, FlightError, any other
exception, Ctrl-C (the `finally` blocks below are the only place processes are stopped).
"""
from __future__ import annotations

import os
import shutil
import threading
import time
from dataclasses import dataclass, field

from aircraft.geo import Home
from harness.codec import item_to_dict
from harness.station.energy import EnergyModel, distance_flown
from harness.station.gcs import FlightError, GroundStation
from harness.flying.launch import ControllerSpec, InstanceBusy, InstancePool, Launched, launch
from harness.station.link import Link
from harness.model import Evaluation, Input, RunResult, Status
from harness.station.telemetry import Trace, save_trace
from harness.flying.watchdog import Budgets, Fence, Watchdog, derive_sim_budget


@dataclass
class RunOptions:
    """How to fly: budgets, energy model, fence, seed, pacing, and whether to read the mission back."""

    budgets: Budgets = field(default_factory=Budgets)
    energy: EnergyModel = field(default_factory=EnergyModel)
    fence: Fence | None = None
    seed: int = 0
    speedup: float = 0.0
    verify_upload: bool = True
    native_logs: bool = True       # the autopilots' own logs (PX4 ULog, ArduCopter DataFlash .bin) for this run


@dataclass
class Flight:
    """One vehicle's result plus its trace (kept in memory for live views and reports)."""

    result: RunResult
    trace: Trace
    warm_lost: bool = False      # its processes were forked by a warm pool whose server has died since


START_ATTEMPTS = 3       # a controller that cannot start (a port taken meanwhile) is tried on this many instances


class StartFailure(Exception):
    """The controller's processes could not start (a port taken, ...): the machine's fault, not the autopilot's."""


def fly_one(spec: ControllerSpec, inp: Input, home: Home, opts: RunOptions, log_dir: str, instance: int,
            stop: threading.Event | None = None, listener=None, via=None, pool: InstancePool | None = None,
            warm=None) -> Flight:
    """Launch one controller, fly the input on it, and end its processes whatever happens.

    `via` maps the ground station's port to the one the vehicle is told to send to (a relay in tests).
    If the controller cannot start because a port was taken meanwhile (another campaign on the same
    machine), it is started again on another instance from `pool` (START_ATTEMPTS in all); if it
    still cannot, the run is `error` with the reason, never the autopilot's `died`.
    `warm` (harness.flying.warm.WarmPool) forks the built-in processes warm; a run whose processes died
    because the pool's server did (not the autopilot's doing) is flown again with fresh processes.
    """
    for attempt in range(START_ATTEMPTS):
        try:
            flight = _fly_one(spec, inp, home, opts, log_dir, instance, stop, listener, via, warm)
            if flight.warm_lost and flight.result.status is Status.DIED and not (stop is not None and stop.is_set()):
                shutil.rmtree(log_dir, ignore_errors=True)
                flight = _fly_one(spec, inp, home, opts, log_dir, instance, stop, listener, via, None)
            return flight
        except StartFailure as exc:
            if pool is None or attempt == START_ATTEMPTS - 1:
                reason = f"{exc} (after {attempt + 1} attempt{'s' if attempt else ''})"
                result = RunResult(status=Status.ERROR, reason=reason, controller=spec.label, log_dir=log_dir)
                save_trace(os.path.join(log_dir, "trace.npz"), Trace.empty())
                return Flight(result, Trace.empty())
            instance = pool.take()
            shutil.rmtree(log_dir, ignore_errors=True)
    raise AssertionError("unreachable")


def _fly_one(spec: ControllerSpec, inp: Input, home: Home, opts: RunOptions, log_dir: str, instance: int,
             stop: threading.Event | None, listener, via, warm=None) -> Flight:
    stop = stop or threading.Event()
    os.makedirs(log_dir, exist_ok=True)
    t0 = time.monotonic()
    link = Link(tlog=os.path.join(log_dir, "flight.tlog"))
    launched = None
    gcs = None
    status, reason = Status.OK, ""
    held_items: list[dict] = []
    sim_budget = opts.budgets.sim_time_s or derive_sim_budget(inp.mission.items, home)
    try:
        port = via(link.address[1]) if via else link.address[1]
        try:
            launched = launch(spec, instance, port, opts.seed, home, inp.wind, log_dir, opts.speedup,
                              opts.native_logs, warm=warm)
        except InstanceBusy as exc:
            link.close()
            raise StartFailure(str(exc)) from None
        dog = Watchdog(opts.budgets, sim_budget, opts.fence, launched.problem, time.monotonic, stop.is_set)
        gcs = GroundStation(link, opts.energy, check=dog, clock=launched.clock, events=launched.events)
        if listener is not None:
            gcs.listeners.append(listener)
        gcs.connect()
        gcs.request_streams()
        gcs.wait_ready()
        gcs.check_params(spec.params)
        gcs.upload(inp.mission.items, home)
        if opts.verify_upload:
            held = gcs.verify(inp.mission.items, home)
        else:
            held = gcs.dialect.held_mission(inp.mission.items)
        held_items = [item_to_dict(it) for it in held]
        gcs.start_mission(launched.settle_s)
        gcs.watch()
    except FlightError as exc:
        status, reason = exc.status, exc.reason
        found = launched.finding if launched is not None else None
        if found is not None and found.retry and (gcs is None or gcs.view.sysid is None):
            launched.stop()                          # a port or an instance taken meanwhile: try another one
            link.close()
            raise StartFailure(f"could not start: {found.reason}") from None
    except StartFailure:
        raise
    except Exception as exc:             # a harness bug must not lose the other vehicle's result
        status, reason = Status.ERROR, f"{type(exc).__name__}: {exc}"
    finally:
        if launched is not None:
            launched.stop()
        link.close()
    result = RunResult(status=status, reason=reason, controller=spec.label, log_dir=log_dir,
                       wall_s=time.monotonic() - t0, held_items=held_items)
    trace = Trace.empty()
    if gcs is not None:
        summary = gcs.energy.summary()
        trace = gcs.trace.build()
        result.consumed_mah = summary.consumed_mah
        result.pack_pct = summary.pack_pct
        # The motors' own on-time, to the sample (50 Hz): the window's HEARTBEAT ends are 1 Hz, so
        # its span depends on their phase (real PX4: 33.64 / 34.56 s for the same flight), and it
        # includes ArduCopter's 2 s arming delay at PWM 1000.
        result.flight_time_s = summary.flight_time_s
        result.mean_current_a = summary.consumed_mah * 3.6 / summary.flight_time_s if summary.flight_time_s > 0 else 0.0
        result.peak_current_a = summary.peak_current_a
        result.per_item_mah = list(summary.per_item_mah)
        result.sample_gaps = summary.gaps
        result.samples = summary.samples
        result.sim_time_s = gcs.end_sim_s if gcs.end_sim_s is not None else gcs.view.sim_s
        result.armed_sim_s = gcs.start_sim_s
        result.distance_m = distance_flown(trace.pos_ned) if len(trace) > 1 else 0.0
        if status is Status.OK and summary.samples < 2:
            result.status, result.reason = Status.ERROR, "no SERVO_OUTPUT_RAW samples during the flight"
    result.native_logs = native_logs(log_dir)
    save_trace(os.path.join(log_dir, "trace.npz"), trace)
    lost = launched is not None and launched.warm and warm is not None and not warm.alive
    return Flight(result, trace, warm_lost=lost)


NATIVE_LOG_SUFFIXES = (".ulg", ".BIN", ".bin")


def native_logs(log_dir: str) -> list[str]:
    """The autopilot's own logs a run left (PX4 ULog, ArduCopter DataFlash), relative to its folder."""
    found = []
    for root, _dirs, files in os.walk(log_dir):
        for name in files:
            if name.endswith(NATIVE_LOG_SUFFIXES) and name != "eeprom.bin":
                found.append(os.path.relpath(os.path.join(root, name), log_dir))
    return sorted(found)


def fly_pair(inp: Input, home: Home, a: ControllerSpec, b: ControllerSpec, opts: RunOptions, log_dir: str,
             pool: InstancePool | None = None, listeners=(None, None), warm=None) -> tuple[Evaluation, Flight, Flight]:
    """Fly the same input on both controllers at the same time; Diff only if both are OK (`warm`: see fly_one)."""
    pool = pool or InstancePool()
    stop = threading.Event()
    flights: dict[str, Flight] = {}
    t0 = time.monotonic()
    ia, ib = pool.take(), pool.take()

    done = {"a": threading.Event(), "b": threading.Event()}
    failed: dict[str, BaseException] = {}

    def worker(side: str, spec: ControllerSpec, instance: int, listener) -> None:
        """Fly one side; what it raises (a full disk writing its logs) is carried to the caller, not printed."""
        try:
            flights[side] = fly_one(spec, inp, home, opts, os.path.join(log_dir, side), instance, stop, listener,
                                    pool=pool, warm=warm)
        except BaseException as exc:     # raised again below, in the caller's thread; the pair has no result
            failed[side] = exc
            stop.set()                   # so the other side ends now too (its fly_one stops its processes)
        finally:
            done[side].set()

    threads = [threading.Thread(target=worker, args=("a", a, ia, listeners[0]), daemon=True),
               threading.Thread(target=worker, args=("b", b, ib, listeners[1]), daemon=True)]
    for t in threads:
        t.start()
    # Waiting on Events, not Thread.join: a KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one)
    # inside join() can mark a thread that is still running as finished (CPython bpo-45274), and the
    # process would then exit before the flights have stopped their autopilots.
    try:
        for e in done.values():
            while not e.wait(0.2):
                pass
    except BaseException:
        stop.set()                       # each fly_one stops its processes in its finally
        deadline = time.monotonic() + 30.0
        for e in done.values():
            while not e.is_set() and time.monotonic() < deadline:
                try:
                    e.wait(0.2)
                except KeyboardInterrupt:
                    continue
        raise
    for side in ("a", "b"):
        if side in failed:
            raise failed[side]
    ev = Evaluation(inp, flights["a"].result, flights["b"].result, seed=opts.seed,
                    wall_s=time.monotonic() - t0)
    return ev, flights["a"], flights["b"]
