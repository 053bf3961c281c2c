"""Live Rerun view of both flights and of a search (`--viz live | serve [KEEP_S] | save FILE.rrd`).

Nothing of Rerun is imported until `open_viz` / `open_search_viz` is called (the harness imports
this package only when --viz is given); the geometry in `harness.viz.scene` is plain numpy.

Flight (`cpsdiff fly --viz ...`)::

    viz = open_viz(args.viz, scenario, inp, label_a, label_b)
    ev, fa, fb = fly_pair(..., listeners=viz.listeners())   # one listener per ground-station thread
    viz.final(ev, fa.trace, fb.trace)                       # results, exact final Diff
    viz.close()                                             # flush; finishes the .rrd
    viz.hold()                                              # serve: keep serving until Ctrl-C / KEEP_S

Search (`cpsdiff search --viz ...`: harness/campaigns/campaign.py passes `on_evaluation=sviz.evaluation`)::

    sviz = open_search_viz(args.viz, scenario)
    for idx, ev in ...:
        sviz.evaluation(idx, ev)   # traces: trace_a=/trace_b=, else read from each run's log_dir/trace.npz
        # optional, for a local sequential executor: listeners=sviz.flight(idx, ev.input, la, lb).listeners()
    sviz.close(); sviz.hold()

`--viz live` needs a display (DISPLAY / WAYLAND_DISPLAY); `--viz serve` prints the web viewer's URL
on stderr (ports 9876 gRPC / 9090 web, or CPSDIFF_VIZ_GRPC_PORT / CPSDIFF_VIZ_WEB_PORT) and keeps
serving after the run for KEEP_S seconds, or until Ctrl-C. No listener or hook ever raises: a
visualisation problem is one line on stderr, never a lost flight or search.

Scene and entity paths (ENU metres from home: x east, y north, z up; RIGHT_HAND_Z_UP):
``world/fence`` (Boxes3D), ``world/mission/{path,waypoints}``, ``world/{a,b}/trajectory`` (one
LineStrips3D segment per point; the 3-D view shows all of them up to the time cursor),
``world/{a,b}/vehicle`` (Transform3D from GLOBAL_POSITION_INT + ATTITUDE) with the quadcopter
``world/{a,b}/vehicle/shape`` (4 arms, 4 rotor circles, a nose line; drawn 4-20x life size) and a
``world/{a,b}/vehicle/label`` under it; ``plots/{a,b}/pwm/m1..m4`` (us), ``plots/{a,b}/current`` (A,
the scenario's EnergyModel), ``plots/{a,b}/consumed`` (mAh), ``plots/{a,b}/mission_item``,
``plots/diff`` (%), ``log/{a,b}`` events, ``summary`` (result table). Timeline ``sim_time``: the
vehicles' own simulation clocks. Search: ``search/diff``, ``search/best`` (%), ``log/search`` and
``world/eval/...`` on the ``iteration`` timeline.
"""
from __future__ import annotations

from typing import Sequence

from harness.errors import InputError

MODES = ("live", "serve", "save")


def parse_viz(spec: Sequence[str]) -> tuple[str, str | None, float | None]:
    """(mode, file, keep_s) from the --viz words; InputError naming --viz when they do not fit."""
    words = list(spec or [])
    if not words or words[0] not in MODES:
        raise InputError(f"--viz: expected one of live, serve [KEEP_S], save FILE.rrd; got {' '.join(words)!r}")
    mode = words[0]
    if mode == "save":
        if len(words) != 2:
            raise InputError("--viz save: give one file name, e.g. --viz save flight.rrd")
        if not words[1].endswith(".rrd"):
            raise InputError(f"--viz save: {words[1]!r}: the file name must end in .rrd")
        return mode, words[1], None
    if mode == "serve":
        if len(words) > 2:
            raise InputError("--viz serve: takes at most one number (seconds to keep serving after the run)")
        keep = None
        if len(words) == 2:
            try:
                keep = float(words[1])
            except ValueError:
                raise InputError(f"--viz serve: {words[1]!r} is not a number of seconds") from None
            if keep < 0:
                raise InputError(f"--viz serve: keep time must be 0 or more, got {keep:g}")
        return mode, None, keep
    if len(words) != 1:
        raise InputError("--viz live: takes no argument")
    return mode, None, None


def open_viz(spec: Sequence[str], scenario, inp, label_a: str, label_b: str):
    """A FlightViz for one paired flight, recording/streaming as `spec` says (see module doc)."""
    mode, path, keep = parse_viz(spec)
    from harness.viz.recorder import FlightViz

    return FlightViz(mode, path, keep, scenario, inp, label_a, label_b)


def open_search_viz(spec: Sequence[str], scenario):
    """A SearchViz: call `.evaluation(idx, evaluation)` after each evaluation of a search."""
    mode, path, keep = parse_viz(spec)
    from harness.viz.recorder import SearchViz

    return SearchViz(mode, path, keep, scenario)
