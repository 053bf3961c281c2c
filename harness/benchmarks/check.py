"""Bench group `check`: what an energy regression check costs on the shipped suite, and what racing saves.

On scenarios/suites/gate.yaml, WORKERS paired flights at a time:

* `check.builtin.wall_s`: the built-in PX4-like against itself (deterministic: one flight per side
  and entry), and `check.builtin.flights`;
* `check.real.{arducopter,px4}.wall_s`: the real build against itself at the default repeats
  (harness/campaigns/check.py DEFAULT_REPEATS per side), `.flights`, `.flagged` (entries that came out
  regression or improvement: a false finding; the goal is 0) and `.inconclusive`; where the shared
  builds (or CPSDIFF_ARDUCOPTER / CPSDIFF_PX4) are;
* racing against a fixed N on the same suite and change, real PX4 against PX4 with a planted change
  (RACING_CANDIDATE): `check.racing.fixed.flights` / `.wall_s` with --repeats RACING_MAX,
  `check.racing.raced.flights` / `.wall_s` with --repeats RACING_FIRST --max-repeats RACING_MAX,
  `check.racing.saved_flights_pct` and `check.racing.same_verdicts` (entries whose verdict agrees).
"""
from __future__ import annotations

import os
import tempfile
import time
from typing import Iterator

WORKERS = 2
INSTANCE_BASE = 120              # 2 workers x 10 instances (real ArduCopter: at most 255)
RACING_FIRST, RACING_MAX = 2, 5
RACING_CANDIDATE = "MPC_LAND_SPEED=0.67"     # PX4's landing 0.7 -> 0.67 m/s: about +1.5 % of energy here


def _suite():
    from harness.campaigns.suite import load_suite

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return load_suite(os.path.join(root, "scenarios", "suites", "gate.yaml"))


def _run(suite, baseline: str, candidate: str, folder: str, name: str, repeats: int, max_repeats: int):
    from harness.campaigns.check import Settings, run_check

    t0 = time.monotonic()
    r = run_check(suite, baseline, candidate, os.path.join(folder, f"{name}.db"),
                  Settings(repeats=repeats, max_repeats=max_repeats), workers=WORKERS, instance_base=INSTANCE_BASE)
    return r, time.monotonic() - t0


def check() -> Iterator:
    """The shipped suite's wall time, built-in and real, and racing's saving against a fixed N."""
    from harness.benchmarks.registry import Figure
    from harness.campaigns.check import DEFAULT_REPEATS
    from harness.flying.launch import real_autopilot

    suite = _suite()
    with tempfile.TemporaryDirectory(prefix="cpsdiff-bench-check-") as tmp:
        r, wall = _run(suite, "builtin:px4", "builtin:px4", tmp, "builtin", 1, 1)
        yield Figure("check.builtin.wall_s", wall, "s")
        yield Figure("check.builtin.flights", r.flown, "pairs")
        for kind in ("arducopter", "px4"):
            path = real_autopilot(kind)
            if not path:
                continue
            spec = f"{kind}:{path}"
            r, wall = _run(suite, spec, spec, tmp, kind, DEFAULT_REPEATS, DEFAULT_REPEATS)
            c = r.counts()
            yield Figure(f"check.real.{kind}.wall_s", wall, "s")
            yield Figure(f"check.real.{kind}.flights", r.flown, "pairs")
            yield Figure(f"check.real.{kind}.flagged", c.get("regression", 0) + c.get("improvement", 0), "entries")
            yield Figure(f"check.real.{kind}.inconclusive", c.get("inconclusive", 0), "entries")
        px4 = real_autopilot("px4")
        if not px4:
            return
        base, cand = f"px4:{px4}", f"px4:{px4}?{RACING_CANDIDATE}"
        fixed, fixed_wall = _run(suite, base, cand, tmp, "fixed", RACING_MAX, RACING_MAX)
        raced, raced_wall = _run(suite, base, cand, tmp, "raced", RACING_FIRST, RACING_MAX)
        yield Figure("check.racing.fixed.flights", fixed.flown, "pairs")
        yield Figure("check.racing.fixed.wall_s", fixed_wall, "s")
        yield Figure("check.racing.raced.flights", raced.flown, "pairs")
        yield Figure("check.racing.raced.wall_s", raced_wall, "s")
        yield Figure("check.racing.saved_flights_pct", 100.0 * (1.0 - raced.flown / max(1, fixed.flown)), "%")
        agree = sum(a.verdict == b.verdict for a, b in zip(fixed.entries, raced.entries))
        yield Figure("check.racing.same_verdicts", agree, f"of {len(fixed.entries)} entries")
        for tag, res in (("fixed", fixed), ("raced", raced)):
            c = res.counts()
            yield Figure(f"check.racing.{tag}.regressions", c.get("regression", 0), "entries")
