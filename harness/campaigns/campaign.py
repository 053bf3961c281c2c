"""Search campaigns: ask -> evaluate -> store -> tell, until N evaluations; resume after a kill; `cpsdiff search`.

A campaign is one algorithm with one seed on one scenario, stored in the SQLite results store
(harness/campaigns/store.py) under a name (default `<scenario>-<algorithm>-seed<S>`). The loop:

1. `ask(n)` the algorithm for a batch (n = the batch size, the number of workers, or what is left);
2. inputs that cannot be flown (InputSpace.check: outside the fence, not a sequence of the
   grammar) are rejected before any simulation: told to the algorithm as failures, never stored,
   never counted, so the budget is spent only on real flights;
3. the others get the next indices and are flown by the executor, in parallel;
4. each evaluation is stored in its own transaction as soon as every lower index is stored
   (indices are committed in order, so the store always holds a prefix 0..k-1 of the campaign);
5. the whole batch is told to the algorithm, in ask order.

Resume (`resume=True`): the campaign's stored evaluations are replayed through the same loop, with
`tell()` in index order and the same batch sizes, without flying them. Every algorithm is a
deterministic function of its seed, the ask sizes and the told history, so the replayed asks
propose exactly the stored inputs (checked: a mismatch is reported and the stored history wins),
the algorithm ends up in the state it had, and the campaign goes on as if it had never stopped:
no evaluation is repeated or lost. A stale log folder of an index that was being flown when the
campaign was killed is removed before that index is flown again.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from harness.codec import input_to_dict
from harness.errors import InputError
from harness.campaigns.lock import CampaignLock
from harness.model import Evaluation, Input, RunResult, Status, pair_status
from harness.outcome import counts_exit_status
from harness.paths import absolute

FORMAT = 1   # version of the campaign params layout below


def default_name(scenario_name: str, algorithm: str, seed: int) -> str:
    """The default campaign name."""
    return f"{scenario_name or 'scenario'}-{algorithm}-seed{seed}"


def scenario_params(scenario, algorithm: str) -> dict[str, Any]:
    """The algorithm's parameters the scenario's `search` section sets (ar and hcrr have sections)."""
    from dataclasses import asdict

    section = getattr(scenario.search, algorithm, None)
    return asdict(section) if section is not None and hasattr(section, "__dataclass_fields__") else {}


def rejected_evaluation(inp: Input, why: str) -> Evaluation:
    """What the algorithm is told about an input rejected before flying (never stored)."""
    r = RunResult(status=Status.REJECTED, reason=f"not flown: {why}")
    return Evaluation(inp, r, RunResult(status=Status.REJECTED, reason=r.reason))


@dataclass
class Progress:
    """Where a campaign is: shown by the CLI's live line after every stored evaluation."""

    done: int
    total: int
    best_diff: float | None
    best_idx: int | None
    counts: dict[str, int]
    new: int
    elapsed_s: float
    replayed: int = 0

    @property
    def per_minute(self) -> float:
        """Evaluations flown per minute in this session."""
        return 60.0 * self.new / self.elapsed_s if self.elapsed_s > 0 and self.new else 0.0

    @property
    def eta_s(self) -> float | None:
        """Seconds to the end at this session's pace (None before the first evaluation)."""
        if not self.new:
            return None
        return (self.total - self.done) * self.elapsed_s / self.new

    def line(self) -> str:
        best = "-" if self.best_diff is None else f"{self.best_diff * 100:.2f} % (#{self.best_idx})"
        counts = " ".join(f"{k} {v}" for k, v in sorted(self.counts.items(), key=lambda kv: (kv[0] != "ok", kv[0])))
        eta = self.eta_s
        eta_text = "-" if eta is None else _duration(eta)
        return (f"[{self.done}/{self.total}] best Diff {best} | {counts or 'no evaluations'} | "
                f"{self.per_minute:.1f}/min | ETA {eta_text}")


def _duration(s: float) -> str:
    s = int(round(s))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


@dataclass
class CampaignSummary:
    """The outcome of running (or resuming) a campaign."""

    name: str
    db: Path
    campaign_id: int
    algorithm: str
    seed: int
    iterations: int
    evaluations: int
    new: int
    replayed: int
    diverged: int
    rejected: int
    best: Any                 # harness.campaigns.store.StoredEvaluation | None
    status_counts: dict[str, dict[str, int]]
    wall_s: float
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def best_diff(self) -> float | None:
        return None if self.best is None else self.best.diff

    def to_json(self) -> dict[str, Any]:
        """The `--json` object: best_diff, best_input, evaluations, status_counts, wall_s and context."""
        b = self.best
        best_runs = None
        if b is not None:
            best_runs = {s: {"controller": r.controller, "status": r.status.value, "consumed_mah": r.consumed_mah,
                             "flight_time_s": r.flight_time_s, "per_item_mah": r.per_item_mah}
                         for s, r in (("a", b.evaluation.a), ("b", b.evaluation.b))}
        return {"campaign": self.name, "db": str(self.db), "algorithm": self.algorithm, "seed": self.seed,
                "params": self.params, "iterations": self.iterations,
                "best_diff": None if b is None else _json_number(b.diff),
                "best_idx": None if b is None else b.idx,
                "best_input": None if b is None else input_to_dict(b.evaluation.input),
                "best_runs": best_runs,
                "evaluations": self.evaluations, "new_evaluations": self.new, "replayed": self.replayed,
                "rejected_before_flight": self.rejected, "status_counts": self.status_counts,
                "wall_s": round(self.wall_s, 3)}


def _json_number(x: float | None) -> float | str | None:
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"


def setup_of(scenario, native_logs: bool = False, warm: bool = True):
    """The FlightSetup of a campaign's scenario (harness.flying.executor), with or without native logs and warm pool."""
    from dataclasses import replace

    from harness.flying.executor import FlightSetup
    return replace(FlightSetup.from_scenario(scenario), native_logs=native_logs, warm=warm)


def run_campaign(scenario, algorithm: str, iterations: int | None, seed: int, db: str | os.PathLike[str], *,
                 workers: int | None = 1, batch: int | None = None, resume: bool = False, name: str | None = None,
                 params: Mapping[str, Any] | None = None, executor=None, instance_base: int = 0,
                 executor_kind: str = "local", ray_address: str | None = None,
                 ray_options: Mapping[str, Any] | None = None,
                 progress: Callable[[Progress], None] | None = None,
                 warn: Callable[[str], None] | None = None,
                 on_evaluation: Callable[[int, Evaluation], None] | None = None,
                 native_logs: bool = False, instances_per_worker: int | None = None,
                 warm: bool = True) -> CampaignSummary:
    """Create (or, with resume, continue) a campaign and run it to `iterations` stored evaluations.

    `native_logs`: keep the autopilots' own logs (PX4 ULog, ArduCopter DataFlash) of every run (off
    by default: a PX4 flight writes about 27 MB; confirmation re-flights keep theirs).
    `executor`: an harness.flying.executor.Executor (default: LocalExecutor(workers) flying the scenario's
    controllers). `batch`: proposals per ask (default: workers). `params` override the scenario's
    parameters of the algorithm. `iterations` None: the stored campaign's (resume) or the scenario's.
    `executor_kind` "ray" (issue 8): the default executor is a harness.flying.executor_ray.RayExecutor on the
    cluster at `ray_address` (None: a local Ray instance; "auto": this node's cluster) with
    `ray_options` (cpus_per_task, logs, max_retries, ...); `workers` None: the cluster's task slots.
    `on_evaluation(idx, evaluation)` is called for every evaluation as it is accounted (replayed ones
    too), in index order: the Rerun search view (harness.viz.open_search_viz) hooks in here.
    `instances_per_worker`: SITL instance numbers each local worker takes from `instance_base`
    (default harness.flying.executor.INSTANCES_PER_WORKER, 40).
    `warm`: each worker forks the built-ins' processes (and the bridges) from its warm pool
    (harness/flying/warm.py; the same results, bit for bit, as fresh processes); False: fresh ones.
    Raises InputError for bad input (before anything is stored or flown).
    """
    from harness.campaigns import search
    from harness.campaigns.space import InputSpace
    from harness.campaigns.store import Store

    warn = warn or (lambda msg: print(f"cpsdiff search: {msg}", file=sys.stderr))
    space = InputSpace.from_scenario(scenario)
    cls = search.algorithm_class(algorithm)
    if seed < 0:
        raise InputError(f"--seed: must be 0 or more, got {seed}")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be at least 1, got {workers}")
    if executor_kind not in ("local", "ray"):
        raise InputError(f"--executor: unknown executor {executor_kind!r} (known: local, ray)")
    merged = dict(scenario_params(scenario, algorithm))
    merged.update(params or {})
    alg_params = cls.resolve_params(merged)
    name = name or default_name(scenario.name, algorithm, seed)
    own_executor = executor is None
    if own_executor:            # checked before the store is touched (no processes start until used)
        from harness.flying.executor import FlightSetup, LocalExecutor

        try:
            if executor_kind == "ray":          # issue 8: harness/flying/executor_ray.py; joins the cluster here
                from harness.flying.executor_ray import RayExecutor

                executor = RayExecutor(ray_address, workers, setup_of(scenario, native_logs, warm),
                                       instance_base=instance_base, **dict(ray_options or {}))
            else:
                from harness.flying.executor import INSTANCES_PER_WORKER

                executor = LocalExecutor(workers or 1, setup_of(scenario, native_logs, warm),
                                         instance_base=instance_base,
                                         per_worker=instances_per_worker or INSTANCES_PER_WORKER)
        except InputError:                      # names its own flag (--ray-address, ...)
            raise
        except ValueError as exc:
            raise InputError(f"--workers: {exc}") from None
    if workers is None:                         # ray without --workers: as many as the cluster has slots
        workers = getattr(executor, "workers", 1)
    db = Path(db)
    if db.parent and not db.parent.exists():
        db.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with Store(db) as store, _closed_on_error(executor if own_executor else None):
        camp = store.find_campaign(name)
        if camp is not None and not resume:
            raise InputError(f"{db}: campaign {name!r} already exists ({store.count(camp.id)} evaluations stored): "
                             "add --resume to continue it, or give another --name or --db")
        if camp is not None:
            stored_params = camp.params
            if camp.algorithm != algorithm:
                raise InputError(f"--algorithm: campaign {name!r} in {db} runs {camp.algorithm!r}, not {algorithm!r}")
            if camp.seed != seed:
                raise InputError(f"--seed: campaign {name!r} in {db} has seed {camp.seed}, not {seed}")
            from harness.config import same_scenario

            if not same_scenario(camp.scenario_yaml, scenario):
                raise InputError(f"{scenario.source}: the scenario differs from the one campaign {name!r} in {db} "
                                 "started with; resume with the same file (or start a new campaign)")
            old = cls.resolve_params(stored_params.get("algorithm_params", {}))
            if params and cls.resolve_params({**old, **params}) != old:
                raise InputError(f"--param: campaign {name!r} was started with {algorithm} parameters {old}; "
                                 "they cannot change on resume")
            alg_params = old
            batch = int(stored_params.get("batch", batch or workers))
            if iterations is None:
                iterations = int(stored_params.get("iterations", scenario.search.iterations))
        else:
            batch = int(batch or workers)
            if iterations is None:
                iterations = scenario.search.iterations
        if iterations < 1:
            raise InputError(f"--iterations: must be at least 1, got {iterations}")
        if batch < 1:
            raise InputError(f"batch: must be at least 1, got {batch}")
        if camp is None:
            camp = store.create_campaign(name, scenario.text, algorithm, seed, params={
                "format": FORMAT, "iterations": iterations, "batch": batch, "workers": workers,
                "algorithm_params": alg_params, "space": space.describe(), "dim": space.dim,
                "scenario": scenario.name, "scenario_file": scenario.source})
        lock = CampaignLock(store.run_dir(camp.id, 0, "a").parent.parent / ".lock", f"{db}: campaign {name!r}")
        try:
            return _run(store, camp, scenario, space, algorithm, alg_params, seed, iterations, batch, workers,
                        executor, own_executor, progress, warn, t0, on_evaluation)
        finally:
            lock.release()


@contextlib.contextmanager
def _closed_on_error(executor):
    """Close our own executor if the campaign stops before _run (which closes it) takes over: a Ray
    executor has joined (or started) a cluster by then."""
    try:
        yield
    except BaseException:
        if executor is not None:
            executor.close()
        raise


def _run(store, camp, scenario, space, algorithm, alg_params, seed, iterations, batch, workers, executor,
         own_executor, progress, warn, t0, on_evaluation=None) -> CampaignSummary:
    from harness.campaigns import search
    from harness.flying.executor import Job

    alg = search.create(algorithm, space, seed, alg_params, batch=batch)
    stored = {se.idx: se for se in store.iter_evaluations(camp.id)}
    counts: dict[str, int] = {}
    best: tuple[float, int] | None = None
    replayed = diverged = rejected = new = 0
    t_session = time.monotonic()

    def account(idx: int, ev: Evaluation) -> None:
        nonlocal best
        label = pair_status(ev)
        counts[label] = counts.get(label, 0) + 1
        d = ev.diff
        if d is not None and not math.isnan(d) and (best is None or d > best[0]):
            best = (d, idx)
        if on_evaluation is not None:
            on_evaluation(idx, ev)

    def report() -> None:
        if progress is not None:
            progress(Progress(done, iterations, None if best is None else best[0], None if best is None else best[1],
                              dict(counts), new, time.monotonic() - t_session, replayed))

    status = "failed"
    done = 0
    empty_asks = 0
    announced = False
    try:
        store.set_status(camp.id, "running")
        while done < iterations:
            inputs = alg.ask(min(batch, iterations - done))
            outcomes: list[Evaluation | None] = [None] * len(inputs)
            jobs = []
            for j, inp in enumerate(inputs):
                why = space.check(inp)
                if why:
                    rejected += 1
                    outcomes[j] = rejected_evaluation(inp, why)
                    continue
                idx = done + len(jobs)
                jobs.append((j, idx))
            if not jobs:
                empty_asks += 1
                if empty_asks > 1000:
                    raise RuntimeError(f"{algorithm}: 1000 batches in a row proposed only inputs that cannot be flown")
                alg.tell(inputs, outcomes)
                continue
            empty_asks = 0
            to_fly = []
            for j, idx in jobs:
                se = stored.get(idx)
                if se is not None:
                    if se.evaluation.input != inputs[j]:
                        diverged += 1
                        if diverged == 1:
                            warn(f"resume: evaluation {idx} is not what {algorithm} proposes on replay; "
                                 "continuing from the stored history (the rest differs from an uninterrupted run)")
                        inputs[j] = se.evaluation.input
                    outcomes[j] = se.evaluation
                    replayed += 1
                else:
                    log_dir = store.run_dir(camp.id, idx, "a").parent
                    if log_dir.exists():
                        shutil.rmtree(log_dir, ignore_errors=True)   # left by a run killed mid-flight
                    to_fly.append(Job(idx, inputs[j], str(log_dir)))
            by_idx = {idx: j for j, idx in jobs}
            results: dict[int, Evaluation] = {}
            commit = done          # next index to store
            last = done + len(jobs)

            def flush() -> None:
                nonlocal commit, new, done
                while commit < last:
                    if commit in stored:
                        account(commit, stored[commit].evaluation)
                        commit += 1
                        done = commit
                        continue
                    if commit not in results:
                        return
                    store.add_evaluation(camp.id, commit, results.pop(commit))
                    account(commit, outcomes[by_idx[commit]])
                    new += 1
                    commit += 1
                    done = commit
                    report()

            flush()
            if replayed and to_fly and not announced:
                announced = True
                warn(f"resumed campaign {camp.name!r}: {replayed} stored evaluations replayed into {algorithm}")
            if to_fly:
                with contextlib.closing(executor.map(to_fly)) as finished:
                    for job, ev in finished:
                        outcomes[by_idx[job.idx]] = ev
                        results[job.idx] = ev
                        flush()
            flush()
            assert done == last, f"campaign: batch ended at {done}, expected {last}"
            alg.tell(inputs, outcomes)
        status = "done"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if own_executor:
            executor.close()
        with contextlib.suppress(Exception):
            store.set_status(camp.id, status)
    best_rows = store.best(camp.id, 1)
    return CampaignSummary(camp.name, store.path, camp.id, algorithm, seed, iterations, store.count(camp.id), new,
                           replayed, diverged, rejected, best_rows[0] if best_rows else None,
                           _status_counts(store, camp.id), time.monotonic() - t0, alg_params)


def _status_counts(store, campaign_id: int) -> dict[str, dict[str, int]]:
    out = store.status_counts(campaign_id)
    pair: dict[str, int] = {}
    for se in store.iter_evaluations(campaign_id):
        k = pair_status(se.evaluation)
        pair[k] = pair.get(k, 0) + 1
    out["pair"] = pair
    return out


# -- the command line ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    from harness.campaigns import search

    p.add_argument("--scenario", required=True, type=absolute, help="scenario YAML with a `space` section (e.g. scenarios/paper.yaml)")
    p.add_argument("--algorithm", help=f"search algorithm: {', '.join(search.names())} (default: the scenario's)")
    p.add_argument("--iterations", type=int, help="evaluations (paired runs) in the campaign (default: the scenario's)")
    p.add_argument("--seed", type=int, help="search seed (default: the scenario's)")
    p.add_argument("--db", type=absolute, help="results store (SQLite); default results/<scenario>-<algorithm>.db")
    p.add_argument("--workers", type=int, help="paired runs in parallel (default: the scenario's search.workers, "
                                               "or half the cores)")
    p.add_argument("--a", dest="spec_a", help="controller A SPEC instead of the scenario's (stored with the campaign)")
    p.add_argument("--b", dest="spec_b", help="controller B SPEC instead of the scenario's (stored with the campaign)")
    p.add_argument("--resume", action="store_true", help="continue the campaign if it exists in --db")
    p.add_argument("--name", help="campaign name (default <scenario>-<algorithm>-seed<S>)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="algorithm parameter, e.g. --param k=20 for ar (repeatable)")
    p.add_argument("--instance-base", type=int, default=0,
                   help="first SITL instance number (ports); worker w uses base + 40 w ...")
    p.add_argument("--instances-per-worker", type=int, default=None, metavar="N",
                   help="SITL instance numbers each local worker takes (default 40; a paired run needs 2, more "
                        "let a start that finds a port taken retry elsewhere), to fit several campaigns in 0..500")
    # issue 8: where the paired runs fly (harness/flying/executor_ray.py, docs/ray.md)
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: one Ray task per evaluation")
    p.add_argument("--ray-address", metavar="ADDR|auto",
                   help="with --executor ray: the cluster (auto: the one this node joined with `ray start`; "
                        "HOST:6379; ray://HOST:10001); default: start a local Ray instance")
    p.add_argument("--ray-cpus-per-task", type=float, default=2.0, metavar="N",
                   help="with --executor ray: CPUs Ray reserves per paired run (default 2: two autopilots)")
    p.add_argument("--ray-logs", default="auto", metavar="auto|ship|DIR",
                   help="with --executor ray: auto (tasks on other nodes ship their logs back), ship, or a "
                        "folder mounted at the same path on every node")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--viz", nargs="+", metavar=("MODE", "FILE"),          # harness/viz: the Rerun search view
                   help="Rerun view of the search (Diff per evaluation, best so far, each evaluation's paths): "
                        "live | serve [KEEP_S] | save FILE.rrd")
    p.add_argument("--warm", action=argparse.BooleanOptionalAction, default=True,
                   help="fork the built-ins' SITL and bridge processes from a warm pool per worker instead of "
                        "starting fresh interpreters (same results; default: on)")
    p.add_argument("--native-logs", action="store_true",
                   help="keep the autopilots' own logs (PX4 ULog, ArduCopter DataFlash .BIN) of every run; "
                        "confirmation re-flights always keep theirs")
    p.add_argument("--confirm", action=argparse.BooleanOptionalAction, default=True,   # harness/campaigns/confirm.py
                   help="at the end, fly the best search.confirm.top_k inputs search.confirm.repeats times again "
                        "and report each one's Diff as mean and spread (default: on)")
    p.add_argument("--confirm-top", type=int, metavar="K", help="how many of the best inputs confirmation re-flies "
                                                               "(default: the scenario's search.confirm.top_k)")
    p.add_argument("--confirm-repeats", type=int, metavar="R", help="re-flights of each (default: the scenario's "
                                                                   "search.confirm.repeats)")
    # harness/campaigns/promote.py: multi-fidelity search, the best findings flown on another pair (the real autopilots)
    p.add_argument("--promote-a", metavar="SPEC", help="after the campaign, fly its best findings on this "
                                                       "controller A (with --promote-b; default: search.promote.a)")
    p.add_argument("--promote-b", metavar="SPEC", help="... against this controller B (default: search.promote.b)")
    p.add_argument("--promote-top", type=int, metavar="K", help="how many findings are promoted (default: "
                                                                "search.promote.top_k, 5; 0: none)")
    p.add_argument("--promote-repeats", type=int, metavar="R", help="flights of each on that pair (default: "
                                                                    "search.promote.repeats, 3)")


def parse_params(items: list[str]) -> dict[str, Any]:
    """`KEY=VALUE` strings to a dict (numbers and true/false recognised); InputError naming --param."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"--param: {item!r} is not KEY=VALUE")
        text = text.strip()
        low = text.lower()
        value: Any
        if low in ("true", "false"):
            value = low == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    raise InputError(f"--param: {key}={text!r} is not a number or true/false") from None
        out[key] = value
    return out


def auto_workers(scenario) -> int:
    """Default --workers: the scenario's search.workers if set above 1, else half the cores (a pair = 2 SITLs)."""
    if scenario.search.workers > 1:
        return scenario.search.workers
    return max(1, (os.cpu_count() or 2) // 2)


class _LiveLine:
    """The progress line on stderr: rewritten in place on a terminal, one line per update otherwise."""

    def __init__(self, stream=sys.stderr) -> None:
        self.stream = stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._width = 0

    def __call__(self, p: Progress) -> None:
        text = p.line()
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def format_summary(s: CampaignSummary) -> str:
    """The final table: campaign, statuses, and the best input with both runs' energy.

    Altitudes and holds show what each autopilot held where it differs from the generated input
    (ArduCopter keeps whole centimetres and whole seconds).
    """
    from harness.codec import with_held
    from harness.model import Command

    lines = [f"campaign {s.name} ({s.algorithm}, seed {s.seed}) in {s.db}: {s.evaluations}/{s.iterations} evaluations"
             f" ({s.new} flown now, {s.replayed} replayed) in {s.wall_s:.1f} s"]
    pair = s.status_counts.get("pair", {})
    lines.append("  statuses: " + (", ".join(f"{k} {v}" for k, v in sorted(pair.items())) or "none"))
    if s.rejected:
        lines.append(f"  rejected before flying: {s.rejected}")
    b = s.best
    if b is None:
        lines.append("  no evaluation with a Diff yet (no paired run ended ok on both sides)")
        return "\n".join(lines)
    ev = b.evaluation
    lines.append(f"  best Diff {b.diff * 100:.2f} % at evaluation {b.idx}: "
                 f"A {ev.a.consumed_mah:.1f} mAh ({ev.a.controller or 'a'}), B {ev.b.consumed_mah:.1f} mAh "
                 f"({ev.b.controller or 'b'})")
    rows = [("#", "command", "lat", "lon", "alt (m)", "hold (s)", "A mAh", "B mAh")]
    for i, it in enumerate(ev.input.mission.items):
        hold = with_held(ev, i, "param1") if it.command in (Command.WAYPOINT, Command.LOITER_TIME) else ""
        am = f"{ev.a.per_item_mah[i]:.1f}" if i < len(ev.a.per_item_mah) else ""
        bm = f"{ev.b.per_item_mah[i]:.1f}" if i < len(ev.b.per_item_mah) else ""
        alt = with_held(ev, i, "alt_m") if it.command != Command.LAND else f"{it.alt_m:.2f}"
        rows.append((str(i), it.name, f"{it.lat_deg:.7f}", f"{it.lon_deg:.7f}", alt, hold, am, bm))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    for r in rows:
        lines.append("  " + "  ".join(v.ljust(w) if c in (1,) else v.rjust(w) for c, (v, w) in enumerate(zip(r, widths))))
    w = ev.input.wind
    env = "calm" if w.speed_mps == 0 and w.gust is None else f"wind from {w.direction_deg:.0f} deg at {w.speed_mps:.2f} m/s"
    if w.gust is not None:
        g = w.gust
        env += (f"; gust from {g.direction_deg:.0f} deg, {g.speed_mps:.2f} m/s for {g.duration_s:.1f} s "
                f"at t = {g.start_s:.1f} s")
    lines.append(f"  environment: {env}")
    if ev.a.log_dir:
        lines.append(f"  logs: {Path(ev.a.log_dir).parent}")
    return "\n".join(lines)


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff search`.

    Bad input is an InputError before anything is stored or started (harness/cli.py prints it in one
    line); a disk that fills during the campaign ends it with one line saying so: every evaluation
    stored before is kept, and --resume goes on from there.
    """
    from aircraft.cli_args import MAX_INSTANCE, seed_problem
    from harness.campaigns import search
    from harness.config import load_scenario
    from harness.errors import check_counts, disk_full
    from harness.campaigns.store import default_store, store_path_problem
    from harness.flying.launch import parse_spec

    check_counts(args, {"iterations": (1, None), "workers": (1, None), "instance_base": (0, MAX_INSTANCE),
                        "instances_per_worker": (2, None), "promote_top": (0, None), "promote_repeats": (1, None),
                        "confirm_top": (0, None), "confirm_repeats": (1, None)})
    override = {k: v for k, v in (("a", getattr(args, "spec_a", None)), ("b", getattr(args, "spec_b", None))) if v}
    for side, spec in override.items():            # named by its flag, not by the scenario field it replaces
        parse_spec(spec, f"--{side}")
    scenario = load_scenario(args.scenario, override or None)
    if scenario.space is None:
        raise InputError.at(args.scenario, "space", "missing: cpsdiff search needs an input space (see docs/scenarios.md)")
    algorithm = args.algorithm or scenario.search.algorithm
    search.algorithm_class(algorithm, "--algorithm" if args.algorithm else f"{args.scenario}: search.algorithm")
    if args.seed is not None and (why := seed_problem(args.seed)):
        raise InputError(f"--seed: {why}")
    seed = scenario.search_seed if args.seed is None else args.seed
    workers = auto_workers(scenario) if args.workers is None else args.workers
    executor_kind = getattr(args, "executor", "local")      # issue 8: --executor ray
    ray_kw: dict[str, Any] = {}
    if executor_kind == "ray":
        ray_kw = {"executor_kind": "ray", "ray_address": args.ray_address,
                  "ray_options": {"cpus_per_task": args.ray_cpus_per_task, "logs": args.ray_logs}}
    elif getattr(args, "ray_address", None):
        raise InputError("--ray-address: only with --executor ray")
    per_worker = getattr(args, "instances_per_worker", None)
    db = args.db or default_store(scenario.name, algorithm)
    if why := store_path_problem(db):           # before anything is created or started
        raise InputError(f"--db {db}: {why}")
    params = parse_params(args.param)
    from harness.campaigns import promote                  # --promote-*: checked before anything is stored or flown
    promotion = promote.settings_from_args(args, scenario)
    live = _LiveLine(sys.stderr)          # the stderr of now (the default was bound at import)
    viz = None                                   # --viz: harness/viz's search view
    if getattr(args, "viz", None):
        from harness.viz import open_search_viz
        viz = open_search_viz(args.viz, scenario)
    try:
        summary = run_campaign(scenario, algorithm, args.iterations, seed, db,
                               workers=None if ray_kw and args.workers is None else workers, **ray_kw,
                               resume=args.resume,
                               name=args.name, params=params, instance_base=args.instance_base, progress=live,
                               on_evaluation=viz.evaluation if viz else None,
                               native_logs=getattr(args, "native_logs", False), instances_per_worker=per_worker,
                               warm=getattr(args, "warm", True))
    except KeyboardInterrupt:
        live.end()
        print("cpsdiff search: interrupted; every finished evaluation is stored (continue with --resume)",
              file=sys.stderr)
        return 130
    except Exception as exc:
        if not disk_full(exc):
            raise
        live.end()                  # each evaluation is its own transaction: the ones before are on disk
        print(f"cpsdiff search: error: {db}: the disk is full; every finished evaluation is stored: "
              "free some space, then continue with --resume", file=sys.stderr)
        return 2
    finally:
        if viz:
            viz.close()
    live.end()
    found = None                                 # --confirm: harness/campaigns/confirm.py re-flies the best inputs
    if getattr(args, "confirm", False):
        from harness.campaigns import confirm
        try:
            found = confirm.after_search(summary, scenario, workers=workers, instance_base=args.instance_base,
                                         top_k=getattr(args, "confirm_top", None),
                                         repeats=getattr(args, "confirm_repeats", None),
                                         progress=lambda msg: print(msg, file=sys.stderr, flush=True))
        except KeyboardInterrupt:
            print("cpsdiff search: confirmation interrupted; the campaign and every finished re-flight are stored "
                  "(continue with cpsdiff confirm)", file=sys.stderr)
            return 130
    promoted = None
    if promotion is not None:
        try:
            promoted = promote.after_search(summary, promotion, workers=workers, instance_base=args.instance_base,
                                            progress=lambda msg: print(msg, file=sys.stderr, flush=True))
        except KeyboardInterrupt:
            print("cpsdiff search: promotion interrupted; the campaign and every finished promoted flight are "
                  "stored (continue with --resume or cpsdiff promote)", file=sys.stderr)
            return 130
    if args.json:
        out = summary.to_json()
        if found is not None:
            out["confirmation"] = [f.to_json() for f in found]
        if promoted is not None:
            out["promotion"] = [p.to_json() for p in promoted]
        print(json.dumps(out))
    else:
        print(format_summary(summary))
        if found is not None:
            print(confirm.format_findings(found))
        if promoted is not None:
            print(promote.format_promoted(promoted))
    if viz:
        viz.hold()                               # --viz serve: keep serving (KEEP_S s, or until Ctrl-C)
    return counts_exit_status(summary.status_counts)     # harness/outcome.py: 0, 1 no Diff, 3 an error
