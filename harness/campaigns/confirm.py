"""Confirmation: fly a campaign's best inputs again, so a lucky or noisy run is never reported as the finding.

After a campaign, its `top_k` evaluations with the largest Diff are each flown `repeats` more
times with the campaign's own scenario (controllers, budgets, energy model, simulation seed). The
re-flights are stored in the results store's `confirmations` table (one row per evaluation and
repeat, harness/campaigns/store.py), their files in `<db>.runs/<campaign id>/confirm/<idx>/<repeat>/{a,b}/`.
Each finding is then reported with the mean and spread (sample standard deviation, min, max) of
its re-flown Diffs next to the Diff the search saw.

With the deterministic built-in autopilots (same input, same simulation seed, lockstep physics)
every re-flight gives exactly the stored Diff, so the spread is zero; real SITL binaries have
scheduling noise and the spread says how far the finding can be trusted.

Confirmation is idempotent: (idx, repeat) pairs already stored are not flown again, so running it
twice, or after a campaign was resumed with more iterations, flies only what is missing.

    cpsdiff confirm results/ar.db [--campaign NAME|ID] [--top-k 3] [--repeats 3]
    cpsdiff search ... (--confirm is the default; --no-confirm skips it)
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import shutil
import statistics
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

from harness.errors import InputError, check_counts, input_file_problem
from harness.model import pair_status
from harness.outcome import words_exit_status
from harness.paths import absolute

MINIMIZE_ALGORITHM = "minimize"     # campaigns written by harness/campaigns/minimize.py: nothing to confirm


@dataclass
class Finding:
    """One confirmed (or partly confirmed) evaluation: the search's Diff and its re-flown Diffs."""

    campaign_id: int
    campaign: str
    algorithm: str
    idx: int
    original_diff: float | None
    diffs: list[float | None] = field(default_factory=list)   # one per repeat (None: a run failed)
    statuses: list[str] = field(default_factory=list)          # pair status per repeat
    native_logs: list[str] = field(default_factory=list)       # the re-flights' PX4 ULog / ArduCopter .BIN files

    @property
    def ok(self) -> list[float]:
        """The finite re-flown Diffs."""
        return [d for d in self.diffs if d is not None and math.isfinite(d)]

    @property
    def repeats(self) -> int:
        return len(self.diffs)

    @property
    def failed(self) -> int:
        """Re-flights without a Diff (a run did not end ok)."""
        return self.repeats - len(self.ok)

    @property
    def mean(self) -> float | None:
        return statistics.fmean(self.ok) if self.ok else None

    @property
    def std(self) -> float | None:
        """Sample standard deviation of the re-flown Diffs (0 for a single one)."""
        ok = self.ok
        if not ok:
            return None
        return statistics.stdev(ok) if len(ok) > 1 else 0.0

    @property
    def min(self) -> float | None:
        return min(self.ok) if self.ok else None

    @property
    def max(self) -> float | None:
        return max(self.ok) if self.ok else None

    @property
    def confirmed(self) -> bool:
        """Every re-flight ended ok on both sides (so mean and spread describe all of them)."""
        return self.repeats > 0 and self.failed == 0

    def to_json(self) -> dict[str, Any]:
        return {"campaign": self.campaign, "campaign_id": self.campaign_id, "algorithm": self.algorithm,
                "idx": self.idx, "original_diff": _num(self.original_diff), "repeats": self.repeats,
                "diffs": [_num(d) for d in self.diffs], "statuses": self.statuses, "failed": self.failed,
                "mean": _num(self.mean), "std": _num(self.std), "min": _num(self.min), "max": _num(self.max),
                "native_logs": self.native_logs}


def _num(x: float | None) -> float | str | None:
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"


def findings(store, campaign_id: int) -> list[Finding]:
    """The stored confirmations of a campaign, one Finding per re-flown evaluation, ranked by re-flown mean.

    The search's own Diff of a real autopilot is one noisy flight, picked by the maximum: a finding
    ranks by the mean of its re-flights (its search Diff only while it has none ok).
    """
    camp = store.campaign(int(campaign_id))
    by_idx: dict[int, Finding] = {}
    for sc in store.confirmations(camp.id):
        f = by_idx.get(sc.idx)
        if f is None:
            se = store.evaluation(camp.id, sc.idx)
            f = by_idx[sc.idx] = Finding(camp.id, camp.name, camp.algorithm, sc.idx, None if se is None else se.diff)
        f.diffs.append(sc.diff)
        f.statuses.append(pair_status(sc.evaluation))
        for side, rel in (("a", sc.log_dir_a), ("b", sc.log_dir_b)):
            run = getattr(sc.evaluation, side)
            base = Path(rel) if Path(rel).is_absolute() else store.path.resolve().parent / rel
            f.native_logs += [str(base / p) for p in run.native_logs]
    def rank(f: Finding) -> float:
        x = f.mean if f.mean is not None else f.original_diff
        return x if x is not None else -math.inf
    return sorted(by_idx.values(), key=lambda f: (-rank(f), f.idx))


def scenario_of(camp, where: str):
    """The scenario a stored campaign ran with (parsed from the YAML text stored with it)."""
    from harness.config import load_scenario_text

    if not camp.scenario_yaml.strip():
        raise InputError(f"{where}: campaign {camp.name!r} has no scenario text stored")
    return load_scenario_text(camp.scenario_yaml, f"{where}: campaign {camp.name!r} scenario")


def confirm_campaign(db, campaign: int | str, top_k: int | None = None, repeats: int | None = None, *,
                     workers: int = 1, executor=None, instance_base: int = 0,
                     progress: Callable[[str], None] | None = None) -> list[Finding]:
    """Fly the campaign's `top_k` best evaluations `repeats` times each (what is not stored yet) and store them.

    `top_k` / `repeats` default to the campaign scenario's `search.confirm`. `executor`: an
    harness.flying.executor.Executor (default LocalExecutor(workers) with the campaign's scenario).
    Returns the campaign's findings (every stored confirmation, including earlier ones).
    """
    from harness.campaigns.lock import CampaignLock
    from harness.flying.executor import INSTANCES_PER_WORKER, MAX_INSTANCE, FlightSetup, Job, LocalExecutor
    from harness.campaigns.store import DuplicateEvaluation, Store

    db = Path(db)
    check_store_path(db)
    with Store(db) as store:
        camp = store.campaign(campaign)
        scenario = scenario_of(camp, str(db))
        top_k = scenario.search.confirm.top_k if top_k is None else int(top_k)
        repeats = scenario.search.confirm.repeats if repeats is None else int(repeats)
        if top_k < 0:
            raise InputError(f"--top-k: must be 0 or more, got {top_k}")
        if repeats < 1:
            raise InputError(f"--repeats: must be at least 1, got {repeats}")
        best = store.best(camp.id, top_k + 16) if top_k else []     # inf (a side drew nothing) is no finding
        best = [se for se in best if se.diff is not None and math.isfinite(se.diff)][:top_k]
        have = {(sc.idx, sc.repeat) for sc in store.confirmations(camp.id)}
        todo: list[tuple[int, int, Any]] = [(se.idx, r, se) for se in best for r in range(repeats)
                                            if (se.idx, r) not in have]
        if todo:
            lock = CampaignLock(store.run_dir(camp.id, 0, "a").parent.parent / ".lock",
                                 f"{db}: campaign {camp.name!r}")
            own = executor is None
            try:
                if own:
                    try:
                        fits = (MAX_INSTANCE + 1 - instance_base) // INSTANCES_PER_WORKER   # flown on this machine
                        # confirmed findings keep the autopilots' own logs (PX4 ULog, ArduCopter .BIN)
                        setup = replace(FlightSetup.from_scenario(scenario), native_logs=True)
                        executor = LocalExecutor(max(1, min(workers, len(todo), fits)), setup,
                                                 instance_base=instance_base)
                    except ValueError as exc:
                        raise InputError(f"--workers: {exc}") from None
                jobs, where = [], {}
                for n, (idx, r, se) in enumerate(todo):
                    d = store.confirm_dir(camp.id, idx, r)
                    if d.exists():
                        shutil.rmtree(d, ignore_errors=True)      # left by a confirmation killed mid-flight
                    jobs.append(Job(n, se.evaluation.input, str(d)))
                    where[n] = (idx, r, se)
                done = 0
                with contextlib.closing(executor.map(jobs)) as finished:
                    for job, ev in finished:
                        idx, r, se = where[job.idx]
                        with contextlib.suppress(DuplicateEvaluation):
                            store.add_confirmation(camp.id, idx, r, ev)
                        done += 1
                        if progress is not None:
                            d = ev.diff
                            got = "-" if d is None else f"{d * 100:.2f} %"
                            progress(f"[confirm {done}/{len(jobs)}] {camp.name} #{idx} repeat {r + 1}/{repeats}: "
                                     f"Diff {got} (search: {se.diff * 100:.2f} %), {pair_status(ev)}")
            finally:
                if own and executor is not None:
                    executor.close()
                lock.release()
        return findings(store, camp.id)


def check_store_path(db: Path) -> None:
    """InputError unless `db` is an existing SQLite file (a results store must not be created by a reader)."""
    if not db.exists():
        raise InputError.at(db, "", "no such results store")
    if db.is_dir():
        raise InputError.at(db, "", "is a folder, not a results store")
    if why := input_file_problem(db, max_bytes=None):       # a FIFO would block the read below
        raise InputError.at(db, "", why)
    try:
        with open(db, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise InputError.at(db, "", f"cannot read: {exc}") from None
    if head != b"SQLite format 3\x00":
        raise InputError.at(db, "", "not a cpsdiff results store (not an SQLite database)")
    import sqlite3                      # read-only look first: a foreign database is never changed

    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
        try:
            found = con.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name = 'meta'").fetchone()
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise InputError.at(db, "", f"not a usable SQLite database ({exc})") from None
    if found is None:
        raise InputError.at(db, "meta", "not a cpsdiff results store (no meta table)")


def search_campaigns(store, key: str | None) -> list:
    """The campaigns `cpsdiff confirm` works on: the one named/numbered `key`, else every search campaign."""
    if key is not None:
        return [store.campaign(int(key) if key.isdigit() else key)]
    return [c for c in store.campaigns() if c.algorithm != MINIMIZE_ALGORITHM]


def campaigns_of_args(args: argparse.Namespace) -> tuple[Path, list]:
    """The store and its campaigns that `cpsdiff confirm` / `cpsdiff promote` work on, after checking
    their counts (--top-k / --top, --repeats, --workers, --instance-base) and the store (InputError
    naming the flag or the file)."""
    from aircraft.cli_args import MAX_INSTANCE
    from harness.campaigns.store import Store

    check_counts(args, {"top_k": (0, None), "top": (0, None), "repeats": (1, None), "workers": (1, None),
                        "instance_base": (0, MAX_INSTANCE)})

    db = Path(args.db)
    check_store_path(db)
    with Store(db) as store:
        camps = search_campaigns(store, args.campaign)
    if not camps:
        raise InputError.at(db, "campaigns", "no search campaign stored")
    return db, camps


def format_findings(found: list[Finding]) -> str:
    """A table: campaign, evaluation, search Diff, re-flown mean, std, min, max, failures."""
    if not found:
        return "confirmation: nothing to confirm (no evaluation with a Diff)"
    rows = [("campaign", "eval", "search Diff", "repeats", "mean", "std", "min", "max", "failed")]

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{x * 100:.2f} %"

    for f in found:
        rows.append((f.campaign, f"{f.campaign_id}:{f.idx}", pct(f.original_diff), str(f.repeats), pct(f.mean),
                     pct(f.std), pct(f.min), pct(f.max), str(f.failed)))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["confirmation (each finding flown again; Diff mean and spread over the re-flights):"]
    for r in rows:
        lines.append("  " + "  ".join(v.ljust(w) if c == 0 else v.rjust(w) for c, (v, w) in enumerate(zip(r, widths))))
    return "\n".join(lines)


def after_search(summary, scenario, *, workers: int = 1, instance_base: int = 0,
                 progress: Callable[[str], None] | None = None, top_k: int | None = None,
                 repeats: int | None = None) -> list[Finding]:
    """The hook `cpsdiff search` calls at the end of a campaign: the scenario's search.confirm settings, or
    `top_k` / `repeats` where given (--confirm-top, --confirm-repeats)."""
    c = scenario.search.confirm
    top_k = c.top_k if top_k is None else top_k
    if top_k == 0:
        return []
    return confirm_campaign(summary.db, summary.campaign_id, top_k, c.repeats if repeats is None else repeats,
                            workers=workers, instance_base=instance_base, progress=progress)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- the command line ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", type=absolute, help="results store (SQLite) written by cpsdiff search")
    p.add_argument("--campaign", help="campaign name or id (default: every search campaign in the store)")
    p.add_argument("--top-k", type=int, help="how many of the best evaluations (default: the scenario's "
                                             "search.confirm.top_k, 3)")
    p.add_argument("--repeats", type=int, help="re-flights of each (default: search.confirm.repeats, 3)")
    p.add_argument("--workers", type=int, default=1, help="paired runs in parallel (default 1)")
    p.add_argument("--instance-base", type=int, default=0, help="first SITL instance number (ports)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff confirm`."""
    db, camps = campaigns_of_args(args)
    found: list[Finding] = []
    for camp in camps:
        found += confirm_campaign(db, camp.id, args.top_k, args.repeats, workers=args.workers,
                                  instance_base=args.instance_base, progress=_stderr)
    if args.json:
        print(json.dumps({"db": str(db), "findings": [f.to_json() for f in found]}))
    else:
        print(format_findings(found))
    return words_exit_status(w for f in found for w in f.statuses)
