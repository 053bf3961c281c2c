"""`cpsdiff fly`: fly one input on both controllers and print the comparison (table or JSON).

Exit status (harness/outcome.py): 0 when every flight ended ok on both autopilots, 1 when one did
not (a finding), 3 when a run ended `error` (the harness's or the machine's fault), 2 for bad input.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from typing import Callable

from harness.errors import InputError
from harness.model import Evaluation, Gust, Input, Mission, Status, Wind
from harness.outcome import exit_status
from harness.paths import absolute


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True, type=absolute, help="scenario YAML (home, controllers, energy, budgets, missions)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mission", help="name of a mission in the scenario")
    g.add_argument("--mission-file", type=absolute, help="a .waypoints (QGC WPL 110) or .plan (QGroundControl) file")
    p.add_argument("--a", dest="spec_a", help="controller A SPEC (default: the scenario's)")
    p.add_argument("--b", dest="spec_b", help="controller B SPEC (default: the scenario's)")
    p.add_argument("--wind", help="DIR,SPEED: wind blowing from DIR degrees at SPEED m/s")
    p.add_argument("--gust", help="DIR,SPEED,DURATION,START: a 1-cos gust")
    p.add_argument("--seed", type=int, help="sensor-noise seed (default: the scenario's)")
    p.add_argument("--speedup", type=float, default=0.0, help="pace the autopilots at X times real time")
    p.add_argument("--out", type=absolute, help="log folder (default runs/fly-<time>)")
    p.add_argument("--repeats", type=int, default=1, metavar="R",
                   help="fly the same input R times (folders OUT/1..R) and report each figure's mean and spread: "
                        "a real autopilot is not bit-reproducible")
    p.add_argument("--native-logs", action=argparse.BooleanOptionalAction, default=True,
                   help="keep the autopilots' own logs (PX4 ULog, ArduCopter DataFlash .BIN; default: on)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--viz", nargs="+", metavar=("MODE", "FILE"),
                   help="Rerun view: live (spawn the viewer) | serve [KEEP_S] (gRPC + web viewer; keep serving "
                        "KEEP_S s after the run, default until Ctrl-C) | save FILE.rrd")


def _numbers(text: str, flag: str, parse: Callable[[str], list[float]]) -> list[float]:
    """`parse(text)` (aircraft/cli_args.py: the same rule as `cpsdiff sitl --wind`), or InputError naming the flag."""
    try:
        return parse(text)
    except ValueError as exc:
        raise InputError(f"{flag}: {exc}") from None


def check_arguments(args: argparse.Namespace) -> None:
    """InputError (one line naming the flag) for a --repeats, --seed, --speedup or --out that cannot be
    used, before anything is loaded or started (resolve_input checks --wind and --gust)."""
    from aircraft.cli_args import seed_problem, speedup_problem
    from harness.errors import check_counts, path_problem

    check_counts(args, {"repeats": (1, None)})

    seed = getattr(args, "seed", None)
    if seed is not None and (why := seed_problem(seed)):
        raise InputError(f"--seed: {why}")
    if why := speedup_problem(getattr(args, "speedup", 0.0)):
        raise InputError(f"--speedup: {why}")
    out = getattr(args, "out", None)
    if why := path_problem(out or "runs", folder=True):
        raise InputError(f"--out {out or 'runs (the default)'}: {why}")


def resolve_input(args: argparse.Namespace, scenario) -> tuple[Input, str]:
    """The mission (from the scenario or a file) and wind to fly, and a name for it.

    A mission file is held to the rule of the scenario's own missions (harness.config.mission_problem,
    with the scenario's altitude ceiling) and then to its fence.
    """
    from aircraft.cli_args import parse_gust, parse_wind
    from harness.station.missionfile import load_mission

    if args.mission_file:
        mission, _home = load_mission(args.mission_file, scenario.mission_alt_limit)
        name = os.path.splitext(os.path.basename(args.mission_file))[0]
        mission = Mission(mission.items, name)
    else:
        names = sorted(scenario.missions)
        name = args.mission or (names[0] if len(names) == 1 else None)
        if name is None:
            raise InputError(f"{scenario.source}: missions: choose one with --mission "
                             f"({', '.join(names) if names else 'the scenario has none'})")
        if name not in scenario.missions:
            raise InputError(f"{scenario.source}: missions.{name}: no such mission (have: {', '.join(names)})")
        mission = scenario.mission(name)
    wind = Wind()
    if args.wind:
        d, s = _numbers(args.wind, "--wind", parse_wind)
        wind = Wind(d, s)
    if args.gust:
        gd, gs, dur, start = _numbers(args.gust, "--gust", parse_gust)
        wind = replace(wind, gust=Gust(gd, gs, dur, start))
    outside = scenario.fence_contains(mission)
    if outside:
        raise InputError(f"{args.mission_file or scenario.source}: mission {name}: {outside}")
    return Input(mission, wind), name


def run(args: argparse.Namespace) -> int:
    from harness.config import load_scenario
    from harness.flying.launch import parse_spec
    from harness.flying.run import RunOptions, fly_pair

    check_arguments(args)
    scenario = load_scenario(args.scenario)
    inp, name = resolve_input(args, scenario)
    spec_a = parse_spec(args.spec_a or scenario.controllers.a, "--a" if args.spec_a else f"{scenario.source}: controllers.a")
    spec_b = parse_spec(args.spec_b or scenario.controllers.b, "--b" if args.spec_b else f"{scenario.source}: controllers.b")
    out = args.out or absolute(os.path.join("runs", time.strftime("fly-%Y%m%d-%H%M%S")))
    repeats = 1 if getattr(args, "repeats", None) is None else args.repeats    # checked: at least 1
    if repeats > 1 and args.viz:
        raise InputError("--repeats: one flight at a time with --viz")
    opts = RunOptions(budgets=scenario.budgets.to_watchdog(inp.mission, scenario.home), energy=scenario.energy,
                      fence=scenario.fence.to_watchdog(), seed=scenario.seed if args.seed is None else args.seed,
                      speedup=args.speedup, native_logs=getattr(args, "native_logs", True))
    viz = None
    if args.viz:
        from harness.viz import open_viz
        viz = open_viz(args.viz, scenario, inp, spec_a.label, spec_b.label)
    listeners = viz.listeners() if viz else (None, None)
    if repeats > 1:
        evs = []
        for r in range(repeats):
            ev, _fa, _fb = fly_pair(inp, scenario.home, spec_a, spec_b, opts, os.path.join(out, str(r + 1)))
            evs.append(ev)
            if not args.json:
                print(format_table(ev, f"{name} (flight {r + 1}/{repeats})", os.path.join(out, str(r + 1))))
        spread = repeat_summary(evs)
        if args.json:
            d = evaluation_json(evs[0], out)
            d["repeats"] = [evaluation_json(e, os.path.join(out, str(i + 1))) for i, e in enumerate(evs)]
            d.update(spread)
            print(json.dumps(d))
        else:
            print(format_spread(spread, repeats))
        return exit_status(((e.a.status, e.b.status) for e in evs), every=True)
    try:
        ev, fa, fb = fly_pair(inp, scenario.home, spec_a, spec_b, opts, out, listeners=listeners)
        if viz:
            viz.final(ev, fa.trace, fb.trace)
    finally:
        if viz:
            viz.close()
    if args.json:
        print(json.dumps(evaluation_json(ev, out)))
    else:
        print(format_table(ev, name, out))
    if viz:
        viz.hold()           # --viz serve: keep serving after the run (KEEP_S seconds, or until Ctrl-C)
    return exit_status([(ev.a.status, ev.b.status)], every=True)


def _stats(values: list[float]) -> dict[str, float | None]:
    import statistics
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": statistics.fmean(values), "std": statistics.stdev(values) if len(values) > 1 else 0.0,
            "min": min(values), "max": max(values), "n": len(values)}


def repeat_summary(evs: list[Evaluation]) -> dict:
    """Mean, sample standard deviation, min and max over repeated flights of one input.

    Keys: diff_mean, diff_std, diff_min, diff_max, diff_n (the flights where both ran ok) and per
    side (a, b) the same for consumed_mah and flight_time_s, e.g. a_consumed_mah_std.
    """
    out: dict = {}
    for k, v in _stats([e.diff for e in evs if e.diff is not None]).items():
        out[f"diff_{k}"] = v
    for side in ("a", "b"):
        runs = [getattr(e, side) for e in evs if getattr(e, side).status is Status.OK]
        for fig in ("consumed_mah", "flight_time_s"):
            for k, v in _stats([getattr(r, fig) for r in runs]).items():
                out[f"{side}_{fig}_{k}"] = v
    return out


def format_spread(s: dict, repeats: int) -> str:
    """The spread of repeated flights, one line per figure."""
    def line(label: str, key: str, scale: float = 1.0, unit: str = "") -> str:
        if s.get(f"{key}_mean") is None:
            return f"  {label}: no flight ended ok"
        return (f"  {label}: {s[f'{key}_mean'] * scale:.2f}{unit} +- {s[f'{key}_std'] * scale:.2f}{unit} "
                f"(min {s[f'{key}_min'] * scale:.2f}, max {s[f'{key}_max'] * scale:.2f}, {s[f'{key}_n']} ok)")
    return "\n".join([f"over {repeats} flights (mean +- sample standard deviation):",
                      line("Diff", "diff", 100.0, " %"),
                      line("A consumed", "a_consumed_mah", unit=" mAh"), line("B consumed", "b_consumed_mah", unit=" mAh"),
                      line("A flight time", "a_flight_time_s", unit=" s"),
                      line("B flight time", "b_flight_time_s", unit=" s")])


def evaluation_json(ev: Evaluation, logs: str) -> dict:
    """The machine-readable summary of one paired run (keys documented in the README)."""
    def side(r):
        return {"controller": r.controller, "status": r.status.value, "reason": r.reason,
                "consumed_mah": r.consumed_mah, "pack_pct": r.pack_pct, "flight_time_s": r.flight_time_s,
                "distance_m": r.distance_m, "mean_current_a": r.mean_current_a, "peak_current_a": r.peak_current_a,
                "per_item_mah": r.per_item_mah, "sample_gaps": r.sample_gaps, "wall_s": r.wall_s,
                "held_items": r.held_items, "native_logs": r.native_logs}
    return {"a": side(ev.a), "b": side(ev.b), "diff": ev.diff, "wall_s": ev.wall_s, "logs": os.path.abspath(logs)}


def format_table(ev: Evaluation, name: str, logs: str) -> str:
    """A human-readable comparison of one paired run."""
    rows = [("", "A", "B"),
            ("controller", ev.a.controller, ev.b.controller),
            ("status", ev.a.status.value, ev.b.status.value),
            ("consumed (mAh)", f"{ev.a.consumed_mah:.1f}", f"{ev.b.consumed_mah:.1f}"),
            ("pack (%)", f"{ev.a.pack_pct:.2f}", f"{ev.b.pack_pct:.2f}"),
            ("flight time (s)", f"{ev.a.flight_time_s:.1f}", f"{ev.b.flight_time_s:.1f}"),
            ("distance (m)", f"{ev.a.distance_m:.0f}", f"{ev.b.distance_m:.0f}"),
            ("mean current (A)", f"{ev.a.mean_current_a:.2f}", f"{ev.b.mean_current_a:.2f}"),
            ("peak current (A)", f"{ev.a.peak_current_a:.2f}", f"{ev.b.peak_current_a:.2f}")]
    for r in (ev.a, ev.b):
        if r.reason:
            rows.append(("why " + ("A" if r is ev.a else "B"), r.reason if r is ev.a else "", r.reason if r is ev.b else ""))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(str(r[1])) for r in rows)
    lines = [f"mission {name}: {len(ev.input.mission)} items"]
    lines += [f"  {r[0]:<{w0}}  {str(r[1]):<{w1}}  {r[2]}" for r in rows]
    diff = ev.diff
    lines.append(f"  Diff = |A - B| / min(A, B) = {diff * 100:.2f} %" if diff is not None
                 else "  Diff: undefined (a run did not end OK)")
    lines.append(f"  wall time {ev.wall_s:.1f} s; logs in {logs}")
    return "\n".join(lines)


def cli_main(args: argparse.Namespace) -> int:
    from harness.errors import disk_full_names

    try:
        with disk_full_names(getattr(args, "out", None) or "runs"):   # a disk that fills while flying: named
            return run(args)
    except InputError:
        raise
    except KeyboardInterrupt:
        print("cpsdiff fly: interrupted; processes stopped", file=sys.stderr)
        return 130
