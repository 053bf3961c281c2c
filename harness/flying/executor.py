"""Executors: run paired flights (jobs) and hand back their evaluations as they finish.

    with LocalExecutor(workers=2, setup=FlightSetup.from_scenario(scenario)) as ex:
        for job, evaluation in ex.map(jobs):
            ...

The interface is `Executor.map(jobs) -> iterator of (job, Evaluation)` in completion order. An
executor never raises for a failed flight: a job whose worker raised or died comes back as an
Evaluation with status error / died on both sides and the reason, so the campaign records it and
goes on. Algorithms never see executors, so a RayExecutor (issue 8) is one more subclass: each job
is a task calling `FlightSetup.fly(job, pool)` on a worker with its own InstancePool range.

A full disk is the exception: nothing more can be stored, so it ends the map (harness/cli.py
prints one line), where any other failure of a job is recorded and the campaign goes on.

* `SerialExecutor(evaluate)`: in this process, one job at a time; `evaluate(job) -> Evaluation`.
  For tests with a synthetic objective, and for embedding.
* `LocalExecutor(workers, setup)`: a process pool on this machine. Worker w flies with SITL
  instance numbers `instance_base + 40 w ...` (InstancePool(start, 40)), so parallel runs never
  share ports. Each worker dies with its parent (PR_SET_PDEATHSIG) and turns SIGTERM into
  KeyboardInterrupt, so a killed campaign's flights unwind and stop their autopilot processes;
  whatever a worker launched that is still alive STOP_GRACE_S later is killed with it.
"""
from __future__ import annotations

import abc
import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

from aircraft.cli_args import MAX_INSTANCE   # instance numbers 0..500 (sitl/ports.py); re-exported
from aircraft.geo import Home
from harness.errors import disk_full
from harness.station.energy import EnergyModel
from harness.flying.launch import ControllerSpec, InstancePool
from harness.model import Evaluation, Input, RunResult, Status
from sitl.parent_death import die_with_parent

INSTANCES_PER_WORKER = 40


@dataclass(frozen=True)
class Job:
    """One paired run to do: the campaign's index, the input, and the folder for its logs (a/ and b/)."""

    idx: int
    input: Input
    log_dir: str


@dataclass(frozen=True)
class FlightSetup:
    """Everything a worker needs to fly a job (picklable): home, the two SPECs, budgets, energy, fence, seed."""

    home: Home
    spec_a: ControllerSpec
    spec_b: ControllerSpec
    budgets: object            # harness.config.Budgets (the scenario's; resolved per mission)
    energy: EnergyModel
    fence: object              # harness.config.Fence
    seed: int = 0
    speedup: float = 0.0
    native_logs: bool = False  # the autopilots' own logs for every run (off in campaigns: 27 MB a PX4 flight)
    warm: bool = True          # workers fork the built-ins' processes from a warm pool (harness/flying/warm.py)

    @classmethod
    def from_scenario(cls, scenario, seed: int | None = None) -> "FlightSetup":
        """The setup of a scenario: its controllers, budgets, energy model, fence and simulation seed."""
        from harness.flying.launch import parse_spec

        src = scenario.source or scenario.name
        return cls(scenario.home, parse_spec(scenario.controllers.a, f"{src}: controllers.a"),
                   parse_spec(scenario.controllers.b, f"{src}: controllers.b"), scenario.budgets,
                   scenario.energy, scenario.fence, scenario.seed if seed is None else int(seed))

    def run_options(self, inp: Input):
        """RunOptions for flying `inp`, as `cpsdiff fly` builds them (budgets resolved for the mission)."""
        from harness.flying.run import RunOptions

        return RunOptions(budgets=self.budgets.to_watchdog(inp.mission, self.home), energy=self.energy,
                          fence=self.fence.to_watchdog(), seed=self.seed, speedup=self.speedup,
                          native_logs=self.native_logs)

    def fly(self, job: Job, pool: InstancePool | None = None, warm=None) -> Evaluation:
        """Fly the job's input on both controllers (real SITL processes) and return the evaluation.

        `warm`: the worker's harness.flying.warm.WarmPool (used only if self.warm), else fresh processes.
        """
        from harness.flying.run import fly_pair

        ev, _fa, _fb = fly_pair(job.input, self.home, self.spec_a, self.spec_b, self.run_options(job.input),
                                job.log_dir, pool=pool, warm=warm if self.warm else None)
        return ev


def failed_evaluation(job: Job, status: Status, reason: str, wall_s: float = 0.0, seed: int = 0) -> Evaluation:
    """An evaluation whose two runs never produced a result (worker raised or died)."""
    def side(s: str) -> RunResult:
        return RunResult(status=status, reason=reason, log_dir=os.path.join(job.log_dir, s))
    return Evaluation(job.input, side("a"), side("b"), seed=seed, wall_s=wall_s)


class Executor(abc.ABC):
    """Maps jobs over workers; yields (job, evaluation) as each finishes. Use as a context manager."""

    workers: int = 1

    @abc.abstractmethod
    def map(self, jobs: Iterable[Job]) -> Iterator[tuple[Job, Evaluation]]:
        """Run the jobs (up to `workers` at a time); yield each with its evaluation as it finishes."""

    def close(self) -> None:
        """Stop the workers (flights in progress are interrupted and their processes stopped)."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Runs each job in this process with `evaluate(job)`; an exception becomes an error evaluation."""

    def __init__(self, evaluate: Callable[[Job], Evaluation]) -> None:
        self.evaluate = evaluate
        self.workers = 1

    def map(self, jobs: Iterable[Job]) -> Iterator[tuple[Job, Evaluation]]:
        for job in jobs:
            t0 = time.monotonic()
            try:
                ev = self.evaluate(job)
            except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
                if disk_full(exc):            # nothing more can be stored: the campaign ends (one line)
                    raise
                ev = failed_evaluation(job, Status.ERROR, f"{type(exc).__name__}: {exc}", time.monotonic() - t0)
            yield job, ev


# -- the local process pool ----------------------------------------------------------------------
_POOL: InstancePool | None = None
_WARM = None                 # this worker's harness.flying.warm.WarmPool, made at its first warm job
_IN_TASK = False


STOP_GRACE_S = 8.0   # after SIGTERM, a worker's flight has this long to unwind before it is cut short


def _kill_children() -> None:
    """SIGKILL the process group of every child of this process (the autopilots it launched)."""
    me = os.getpid()
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", "rb") as f:
                ppid = int(f.read().rsplit(b")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == me:
            for kill in (lambda: os.killpg(int(d), signal.SIGKILL), lambda: os.kill(int(d), signal.SIGKILL)):
                try:
                    kill()
                except (ProcessLookupError, PermissionError):
                    pass


def _exit_now() -> None:
    _kill_children()
    os._exit(1)


def _on_sigterm(signum, frame):
    """Stop: unwind a flight in progress (its finally blocks stop the autopilots), or just exit when idle.

    The flight gets STOP_GRACE_S to unwind; then whatever this worker launched is killed and it exits.
    """
    if not _IN_TASK:
        _exit_now()
    timer = threading.Timer(STOP_GRACE_S, _exit_now)
    timer.daemon = True
    timer.start()
    raise KeyboardInterrupt


def _worker_init(slots, instance_base: int, per_worker: int, parent: int) -> None:
    global _POOL
    die_with_parent(signal.SIGTERM)
    if os.getppid() != parent:                 # the parent died before prctl took effect
        os._exit(1)
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the campaign's to handle; it stops us
    w = slots.get()
    _POOL = InstancePool(start=instance_base + per_worker * w, count=per_worker)


def _worker_fly(setup: FlightSetup, job: Job) -> Evaluation:
    global _IN_TASK, _WARM
    t0 = time.monotonic()
    _IN_TASK = True
    try:
        if setup.warm and _WARM is None:
            from harness.flying.warm import WarmPool
            _WARM = WarmPool()
        return setup.fly(job, _POOL, _WARM)
    except KeyboardInterrupt:
        # SIGTERM (the campaign stopping us, or our parent died): the flight has unwound and stopped
        # its processes (anything left is killed); there is nobody to report to, so end this worker.
        _exit_now()
    except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
        if disk_full(exc):                   # not the flight's fault: the campaign stops (LocalExecutor.map)
            raise
        return failed_evaluation(job, Status.ERROR, f"{type(exc).__name__}: {exc}", time.monotonic() - t0,
                                 setup.seed)
    finally:
        _IN_TASK = False


class LocalExecutor(Executor):
    """A pool of `workers` processes on this machine, each flying one paired run at a time.

    `retries`: how many times a job whose worker process died is run again (on a fresh pool) before
    it is recorded as died.
    """

    def __init__(self, workers: int, setup: FlightSetup, instance_base: int = 0,
                 per_worker: int = INSTANCES_PER_WORKER, retries: int = 1,
                 fly: Callable[[FlightSetup, Job], Evaluation] = _worker_fly) -> None:
        if workers < 1:
            raise ValueError(f"workers: must be at least 1, got {workers}")
        from harness.flying.launch import instance_limit   # e.g. real ArduCopter SITL: -I is a uint8
        top = instance_limit((setup.spec_a, setup.spec_b), MAX_INSTANCE)
        if instance_base < 0 or instance_base + per_worker * workers - 1 > top:
            raise ValueError(f"{workers} workers x {per_worker} SITL instances from {instance_base} "
                             f"do not fit in instance numbers 0..{top}")
        self.workers, self.setup = workers, setup
        self.instance_base, self.per_worker, self.retries = instance_base, per_worker, retries
        self._fly = fly
        self._ctx = mp.get_context("spawn")
        self._pool: cf.ProcessPoolExecutor | None = None

    def _start(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            slots = self._ctx.Queue()
            for w in range(self.workers):
                slots.put(w)
            self._pool = cf.ProcessPoolExecutor(
                self.workers, mp_context=self._ctx, initializer=_worker_init,
                initargs=(slots, self.instance_base, self.per_worker, os.getpid()))
        return self._pool

    def map(self, jobs: Iterable[Job]) -> Iterator[tuple[Job, Evaluation]]:
        todo = list(jobs)
        tries = {job.idx: 0 for job in todo}
        while todo:
            pool = self._start()
            futures = {pool.submit(self._fly, self.setup, job): job for job in todo}
            todo = []
            broken = False
            try:
                for fut in cf.as_completed(futures):
                    job = futures[fut]
                    try:
                        ev = fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = True
                        tries[job.idx] += 1
                        if tries[job.idx] > self.retries:
                            yield job, failed_evaluation(job, Status.DIED, "the worker process running it died",
                                                         seed=self.setup.seed)
                        else:
                            todo.append(job)
                        continue
                    except Exception as exc:  # noqa: BLE001
                        if disk_full(exc):    # a worker could not write its flight's logs: the campaign ends
                            raise
                        ev = failed_evaluation(job, Status.ERROR, f"{type(exc).__name__}: {exc}",
                                               seed=self.setup.seed)
                    yield job, ev
            except BaseException:
                self._abort()
                raise
            if broken:
                self._abort()
            todo.sort(key=lambda j: j.idx)

    def _abort(self) -> None:
        """Stop the pool now: SIGTERM each worker (its flight unwinds and stops its processes), then wait."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())
        for p in procs:
            try:
                if p.is_alive():
                    os.kill(p.pid, signal.SIGTERM)
            except (ProcessLookupError, OSError):
                pass
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + STOP_GRACE_S + 5.0     # each worker exits by itself within the grace
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
