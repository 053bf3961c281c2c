"""Promotion (multi-fidelity search): a campaign's best findings on the built-ins, flown on the real pair.

A campaign on the built-in autopilots explores thousands of missions at their speed; promotion
spends real-autopilot time only on its `top_k` findings (largest built-in Diff), each flown
`repeats` times on another pair, normally real ArduCopter against real PX4. Each finding is then
reported with its built-in Diff next to its real Diff (mean, sample standard deviation, min, max
over the flights): the finding a user can trust is one that holds on the real pair.

The flights are stored in the results store's `promotions` table (harness/campaigns/store.py), one row per
(campaign, evaluation idx, pair, repeat), their files in
`<db>.runs/<campaign id>/promote/<pair tag>/<idx>/<repeat>/{a,b}/` with the autopilots' own logs.
Promotion is idempotent: what is stored is never flown again, so `cpsdiff search --resume` with
promotion, or `cpsdiff promote` run twice, flies only what is missing.

    cpsdiff search --scenario scenarios/paper.yaml ... --promote-a arducopter:$AC --promote-b px4:$PX4 --promote-top 5
    cpsdiff promote results/ar.db [--campaign NAME|ID] --a arducopter:$AC --b px4:$PX4 [--top 5] [--repeats 3]
    scenario: search.promote: {a: SPEC, b: SPEC, top_k: 5, repeats: 3}
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import shutil
import sys
from dataclasses import dataclass, field
from typing import Any, Callable

from harness.errors import InputError
from harness.campaigns.stats import mean_std
from harness.outcome import words_exit_status
from harness.paths import absolute

INSTANCES_PER_WORKER = 10     # worker w flies with instance_base + 10 w ...


@dataclass
class Promoted:
    """One promoted finding: its built-in Diff (search, and re-flown mean if confirmed) and its Diffs on the pair."""

    campaign_id: int
    campaign: str
    idx: int
    spec_a: str
    spec_b: str
    builtin_diff: float | None
    builtin_confirmed: float | None = None
    diffs: list[float | None] = field(default_factory=list)     # one per flight (None: a run did not end ok)
    statuses: list[str] = field(default_factory=list)
    mah_a: list[float] = field(default_factory=list)            # the ok flights' consumption per side
    mah_b: list[float] = field(default_factory=list)

    @property
    def ok(self) -> list[float]:
        return [d for d in self.diffs if d is not None and math.isfinite(d)]

    @property
    def repeats(self) -> int:
        return len(self.diffs)

    @property
    def failed(self) -> int:
        return self.repeats - len(self.ok)

    @property
    def mean(self) -> float | None:
        return mean_std(self.ok)[0]

    @property
    def std(self) -> float | None:
        """Sample standard deviation of the ok flights' Diffs (0 for a single one)."""
        m, s = mean_std(self.ok)
        return None if m is None else (s if s is not None else 0.0)

    @property
    def min(self) -> float | None:
        return min(self.ok) if self.ok else None

    @property
    def max(self) -> float | None:
        return max(self.ok) if self.ok else None

    def to_json(self) -> dict[str, Any]:
        return {"campaign": self.campaign, "campaign_id": self.campaign_id, "idx": self.idx,
                "a": self.spec_a, "b": self.spec_b, "builtin_diff": _num(self.builtin_diff),
                "builtin_confirmed_mean": _num(self.builtin_confirmed), "repeats": self.repeats,
                "diffs": [_num(d) for d in self.diffs], "statuses": self.statuses, "failed": self.failed,
                "real_diff_mean": _num(self.mean), "real_diff_std": _num(self.std), "real_diff_min": _num(self.min),
                "real_diff_max": _num(self.max), "a_mah_mean": mean_std(self.mah_a)[0],
                "b_mah_mean": mean_std(self.mah_b)[0]}


def _num(x: float | None) -> float | str | None:
    if x is None or math.isfinite(x):
        return x
    return "inf" if x > 0 else "-inf"


def pair_tag(spec_a: str, spec_b: str) -> str:
    """A short stable folder name for a pair of SPECs (a campaign may be promoted to several pairs)."""
    return hashlib.sha1(f"{spec_a}\n{spec_b}".encode()).hexdigest()[:10]


def promoted(store, campaign_id: int, spec_a: str | None = None, spec_b: str | None = None) -> list[Promoted]:
    """The stored promotions of a campaign (to one pair, or every pair), ranked by their mean Diff on that pair."""
    from harness.model import pair_status
    from harness.campaigns.confirm import findings

    camp = store.campaign(int(campaign_id))
    confirmed = {f.idx: f.mean for f in findings(store, camp.id)}
    by: dict[tuple[str, str, int], Promoted] = {}
    for sp in store.promotions(camp.id):
        if spec_a is not None and (sp.spec_a, sp.spec_b) != (spec_a, spec_b):
            continue
        key = (sp.spec_a, sp.spec_b, sp.idx)
        p = by.get(key)
        if p is None:
            se = store.evaluation(camp.id, sp.idx)
            p = by[key] = Promoted(camp.id, camp.name, sp.idx, sp.spec_a, sp.spec_b,
                                   None if se is None else se.diff, confirmed.get(sp.idx))
        p.diffs.append(sp.diff)
        p.statuses.append(pair_status(sp.evaluation))
        if sp.diff is not None:
            p.mah_a.append(sp.evaluation.a.consumed_mah)
            p.mah_b.append(sp.evaluation.b.consumed_mah)

    def rank(p: Promoted) -> float:
        return p.mean if p.mean is not None else -math.inf
    return sorted(by.values(), key=lambda p: (p.spec_a, p.spec_b, -rank(p), p.idx))


def resolve(campaign_scenario, a: str | None, b: str | None, top_k: int | None, repeats: int | None,
            where: str = "") -> tuple[str, str, int, int]:
    """The pair (absolute SPECs), top_k and repeats: the arguments, else the campaign scenario's search.promote."""
    from harness.config import absolute_spec
    from harness.flying.launch import parse_spec

    d = campaign_scenario.search.promote
    a, b = a or d.a, b or d.b
    if not a or not b:
        flag = "--a" if not a else "--b"
        raise InputError(f"{flag}: missing: the pair to promote to (or search.promote.{flag[2:]} in the "
                         f"scenario{' of ' + where if where else ''})")
    a, b = absolute_spec(a), absolute_spec(b)
    parse_spec(a, "--a")
    parse_spec(b, "--b")
    top_k = d.top_k if top_k is None else int(top_k)
    repeats = d.repeats if repeats is None else int(repeats)
    if top_k < 0:
        raise InputError(f"--top: must be 0 or more, got {top_k}")
    if repeats < 1:
        raise InputError(f"--repeats: must be at least 1, got {repeats}")
    return a, b, top_k, repeats


def promote_campaign(db, campaign: int | str, a: str | None = None, b: str | None = None, top_k: int | None = None,
                     repeats: int | None = None, *, workers: int = 1, instance_base: int = 0,
                     progress: Callable[[str], None] | None = None) -> list[Promoted]:
    """Fly the campaign's `top_k` best evaluations `repeats` times each on the pair (a, b) (what is not stored yet).

    Defaults: the campaign scenario's `search.promote`. Returns every stored promotion of the
    campaign to that pair, ranked by its mean Diff there.
    """
    from pathlib import Path

    from harness.campaigns.lock import CampaignLock
    from harness.model import pair_status
    from harness.campaigns.confirm import check_store_path, scenario_of
    from harness.flying.executor import MAX_INSTANCE, FlightSetup, Job, LocalExecutor
    from harness.flying.launch import instance_limit, parse_spec
    from harness.campaigns.store import DuplicateEvaluation, Store

    db = Path(db)
    check_store_path(db)
    if workers < 1:
        raise InputError(f"--workers: must be at least 1, got {workers}")
    with Store(db) as store:
        camp = store.campaign(campaign)
        scenario = scenario_of(camp, str(db))
        a, b, top_k, repeats = resolve(scenario, a, b, top_k, repeats, f"{db}: campaign {camp.name!r}")
        pa, pb = parse_spec(a, "--a"), parse_spec(b, "--b")
        top = instance_limit((pa, pb), MAX_INSTANCE)
        if instance_base < 0 or instance_base + INSTANCES_PER_WORKER - 1 > top:
            raise InputError(f"--instance-base: must be in 0..{top - INSTANCES_PER_WORKER + 1}, got {instance_base}")
        best = store.best(camp.id, top_k + 16) if top_k else []   # inf (a side drew nothing) is no finding
        best = [se for se in best if se.diff is not None and math.isfinite(se.diff)][:top_k]
        have = {(sp.idx, sp.repeat) for sp in store.promotions(camp.id) if (sp.spec_a, sp.spec_b) == (a, b)}
        todo = [(se, r) for se in best for r in range(repeats) if (se.idx, r) not in have]
        if todo:
            tag = pair_tag(a, b)
            lock = CampaignLock(store.run_dir(camp.id, 0, "a").parent.parent / ".lock",
                                 f"{db}: campaign {camp.name!r}")
            try:
                setup = FlightSetup(scenario.home, pa, pb, scenario.budgets, scenario.energy, scenario.fence,
                                    scenario.seed, native_logs=True)
                fits = (top + 1 - instance_base) // INSTANCES_PER_WORKER
                jobs, where = [], {}
                for n, (se, r) in enumerate(todo):
                    d = store.promote_dir(camp.id, tag, se.idx, r)
                    if d.exists():
                        shutil.rmtree(d, ignore_errors=True)      # left by a promotion killed mid-flight
                    jobs.append(Job(n, se.evaluation.input, str(d)))
                    where[n] = (se, r)
                done = 0
                with LocalExecutor(max(1, min(workers, len(jobs), fits)), setup, instance_base=instance_base,
                                   per_worker=INSTANCES_PER_WORKER) as ex, \
                        contextlib.closing(ex.map(jobs)) as finished:
                    for job, ev in finished:
                        se, r = where[job.idx]
                        with contextlib.suppress(DuplicateEvaluation):
                            store.add_promotion(camp.id, se.idx, a, b, r, ev)
                        done += 1
                        if progress is not None:
                            got = "-" if ev.diff is None else f"{ev.diff * 100:.2f} %"
                            progress(f"[promote {done}/{len(jobs)}] {camp.name} #{se.idx} flight {r + 1}/{repeats}: "
                                     f"Diff {got} (built-in: {se.diff * 100:.2f} %), {pair_status(ev)}")
            finally:
                lock.release()
        return promoted(store, camp.id, a, b)


def format_promoted(found: list[Promoted]) -> str:
    """A table: campaign, evaluation, built-in Diff, Diff on the pair (mean, sd, min, max), failures."""
    if not found:
        return "promotion: nothing promoted (no evaluation with a Diff)"
    rows = [("campaign", "eval", "built-in Diff", "flights", "real mean", "sd", "min", "max", "failed")]

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{x * 100:.2f} %"

    for p in found:
        rows.append((p.campaign, f"{p.campaign_id}:{p.idx}", pct(p.builtin_diff), str(p.repeats), pct(p.mean),
                     pct(p.std), pct(p.min), pct(p.max), str(p.failed)))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    pairs = sorted({(p.spec_a, p.spec_b) for p in found})
    lines = [f"promotion to {' ; '.join(f'{x} / {y}' for x, y in pairs)} (each finding flown again there; "
             "Diff mean and spread over its flights):"]
    for r in rows:
        lines.append("  " + "  ".join(v.ljust(w) if c == 0 else v.rjust(w) for c, (v, w) in enumerate(zip(r, widths))))
    return "\n".join(lines)


def settings_from_args(args: argparse.Namespace, scenario) -> tuple[str, str, int, int] | None:
    """`cpsdiff search`'s promotion (--promote-a/-b/-top/-repeats over the scenario's search.promote), or None
    when there is none; InputError for bad input, before the campaign starts."""
    d = scenario.search.promote
    a, b = getattr(args, "promote_a", None), getattr(args, "promote_b", None)
    top, reps = getattr(args, "promote_top", None), getattr(args, "promote_repeats", None)
    if not (a or b or d.a):
        if top is not None or reps is not None:
            raise InputError(f"{'--promote-top' if top is not None else '--promote-repeats'}: needs the pair to "
                             "promote to (--promote-a and --promote-b, or search.promote in the scenario)")
        return None
    try:
        out = resolve(scenario, a, b, top, reps)
    except InputError as exc:       # name the search command's own flags
        text = str(exc)
        for flag in ("--a", "--b", "--top", "--repeats"):
            if text.startswith(flag + ":"):
                text = "--promote-" + text[2:]
        raise InputError(text) from None
    return out if out[2] > 0 else None


def after_search(summary, settings: tuple[str, str, int, int], *, workers: int = 1, instance_base: int = 0,
                 progress: Callable[[str], None] | None = None) -> list[Promoted]:
    """The hook `cpsdiff search` calls at the end of a campaign (after confirmation)."""
    a, b, top_k, repeats = settings
    return promote_campaign(summary.db, summary.campaign_id, a, b, top_k, repeats, workers=workers,
                            instance_base=instance_base, progress=progress)


# -- the command line ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", type=absolute, help="results store (SQLite) written by cpsdiff search")
    p.add_argument("--campaign", help="campaign name or id (default: every search campaign in the store)")
    p.add_argument("--a", dest="spec_a", metavar="SPEC", help="controller A of the pair to promote to "
                                                              "(default: the scenario's search.promote.a)")
    p.add_argument("--b", dest="spec_b", metavar="SPEC", help="controller B (default: search.promote.b)")
    p.add_argument("--top", type=int, help="how many of the best evaluations (default: search.promote.top_k, 5)")
    p.add_argument("--repeats", type=int, help="flights of each (default: search.promote.repeats, 3)")
    p.add_argument("--workers", type=int, default=1, help="paired runs in parallel (default 1)")
    p.add_argument("--instance-base", type=int, default=0,
                   help=f"first SITL instance number (ports); worker w uses base + {INSTANCES_PER_WORKER} w ...")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff promote`."""
    from harness.campaigns.confirm import campaigns_of_args

    db, camps = campaigns_of_args(args)
    found: list[Promoted] = []
    try:
        for camp in camps:
            found += promote_campaign(db, camp.id, args.spec_a, args.spec_b, args.top, args.repeats,
                                      workers=args.workers, instance_base=args.instance_base,
                                      progress=lambda m: print(m, file=sys.stderr, flush=True))
    except KeyboardInterrupt:
        print("cpsdiff promote: interrupted; every finished flight is stored (run it again to continue)",
              file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps({"db": str(db), "promoted": [p.to_json() for p in found]}))
    else:
        print(format_promoted(found))
    return words_exit_status(w for p in found for w in p.statuses)
