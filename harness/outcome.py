"""The exit status of a command that flies: what a script, a Makefile or a CI step reads of how its runs ended.

======  ===================================================================================
code    meaning
======  ===================================================================================
0       `fly`: every flight ended ok on both autopilots. `search`, `confirm`, `promote`,
        `fidelity`, `minimize`: done, and at least one paired run has a Diff (a crash or a
        timeout among them is a finding, stored and reported). `check`: no entry regressed
        (each is same, improvement or baseline-failed)
1       `fly`: a flight did not end ok (crashed, timeout, stuck, aborted, rejected, died: the
        autopilot's doing, a finding; the reason is printed). `check`: an entry regressed (its
        energy, or its status: the candidate failed where the baseline flew ok). The others: no
        paired run ended ok on both sides, so there is no Diff to compare
2       bad input (one line naming the file and field), or a full disk: nothing was started
3       a run ended `error`: the harness or the machine failed (a path, a port, a process that
        could not start), so that run is not a result; the reason is printed and stored
4       `check`: no regression was found, but an entry is inconclusive (its confidence interval
        crosses the threshold after every repeat allowed): the change cannot be told from noise
130     interrupted (Ctrl-C, SIGTERM): every finished run is stored
======  ===================================================================================
"""
from __future__ import annotations

from typing import Iterable

from harness.model import Status

OK, FINDING, BAD_INPUT, HARNESS, INCONCLUSIVE, INTERRUPTED = 0, 1, 2, 3, 4, 130


def exit_status(pairs: Iterable[tuple[Status | str, Status | str]], every: bool) -> int:
    """The exit code for the paired runs a command flew (each a (status of A, status of B)).

    `every`: every pair must be ok for 0 (`fly`); otherwise one pair with a Diff is enough.
    """
    pairs = [(Status(a), Status(b)) for a, b in pairs]
    if any(Status.ERROR in p for p in pairs):
        return HARNESS
    ok = [a is Status.OK and b is Status.OK for a, b in pairs]
    if every:
        return OK if all(ok) else FINDING
    return OK if any(ok) or not pairs else FINDING


def counts_exit_status(counts: dict[str, dict[str, int]]) -> int:
    """The exit code of a campaign from its stored status counts ({"a": {...}, "b": {...}, "pair": {...}})."""
    if counts.get("a", {}).get("error") or counts.get("b", {}).get("error"):
        return HARNESS
    pair = counts.get("pair", {})
    return OK if pair.get("ok") or not sum(pair.values()) else FINDING


def words_exit_status(words: Iterable[str]) -> int:
    """The exit code for paired runs given as one word each (harness.model.pair_status: "ok", or the first
    failing side's status), as confirmation, promotion and minimisation keep them; one with a Diff is enough."""
    return exit_status(((w, Status.OK) for w in words), every=False)


def check_exit_status(verdicts: Iterable[str]) -> int:
    """The exit code of `cpsdiff check` from its entries' verdicts: an `error` first (3: the check did not
    finish its job), then a `regression` (1), then an `inconclusive` (4), else 0."""
    v = set(verdicts)
    if "error" in v:
        return HARNESS
    if "regression" in v:
        return FINDING
    if "inconclusive" in v:
        return INCONCLUSIVE
    return OK
