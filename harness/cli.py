"""The `cpsdiff` command line: one subcommand per job (bench, sitl, physics, fly, search, report, ...)."""
from __future__ import annotations

import argparse
import re
import signal
import sys
from typing import Callable, NoReturn, Sequence


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line (`cpsdiff fly: error: --seed: ...`, exit code 2), like
    every other input error; the subcommands' parsers are of this class too (add_subparsers)."""

    def error(self, message: str) -> NoReturn:
        text = " ".join(message.split())
        text = re.sub(r"^argument (\S+): \1: ", r"\1: ", text).removeprefix("argument ")
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def _checked(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """`run` of a vehicle process (`cpsdiff sitl`, `cpsdiff physics`) after the checks of the values
    whose options are defined elsewhere (--seed, --speedup: aircraft/cli_args.py's limits)."""
    def checked(args: argparse.Namespace) -> int:
        from aircraft.cli_args import process_problem

        why = process_problem(args)
        if why:
            raise UsageError(why)
        return run(args)
    return checked


def _cmd_bench(args: argparse.Namespace) -> int:
    from harness.benchmarks import registry as bench

    unknown = [n for n in (args.only or []) if n not in bench.GROUPS]
    if unknown:
        raise UsageError(f"bench: unknown group {unknown[0]!r} (known: {', '.join(bench.GROUPS)})")
    for fig in bench.run(args.only):
        bench.emit(fig, args.json)
    return 0


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure speed figures (name, value, unit)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--only", action="append", metavar="NAME", help="run only this group (repeatable)")
    p.set_defaults(func=_cmd_bench)


def _add_sitl(sub: argparse._SubParsersAction) -> None:
    from sitl import cli as sitl_cli   # argument definitions only; the process is started by sitl.cli.run

    p = sub.add_parser("sitl", help="run one built-in autopilot as a SITL process")
    sitl_cli.add_arguments(p)
    p.set_defaults(func=_checked(sitl_cli.run))


def _add_physics(sub: argparse._SubParsersAction) -> None:
    from aircraft import bridge   # argument definitions only; JSBSim loads when the bridge starts

    p = sub.add_parser("physics", help="serve the JSBSim IRIS+ to one autopilot over a physics link "
                                       "(ardupilot-json, px4-hil)")
    bridge.add_arguments(p)
    p.set_defaults(func=_checked(bridge.run))


def _add_fly(sub: argparse._SubParsersAction) -> None:
    from harness.flying import fly

    p = sub.add_parser("fly", help="fly one mission on both controllers and compare their energy")
    fly.add_arguments(p)
    p.set_defaults(func=fly.cli_main)


def _add_search(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import campaign

    p = sub.add_parser("search", help="run (or --resume) a search campaign for the largest energy difference")
    campaign.add_arguments(p)
    p.set_defaults(func=campaign.cli_main)


def _add_report(sub: argparse._SubParsersAction) -> None:
    from harness.analysis import report

    p = sub.add_parser("report", help="figures (PNG), report.md / report.html and the best mission files "
                                      "from one or more results stores")
    report.add_arguments(p)
    p.set_defaults(func=report.cli_main)


def _add_export(sub: argparse._SubParsersAction) -> None:
    from harness.analysis import export

    p = sub.add_parser("export", help="the stores' tidy tables (evaluations, sides, items, confirmations, ...) as "
                                      "CSV, Parquet or JSON lines, one file per table")
    export.add_arguments(p)
    p.set_defaults(func=export.cli_main)


def _add_confirm(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import confirm

    p = sub.add_parser("confirm", help="fly a campaign's best inputs again and store each one's Diff spread")
    confirm.add_arguments(p)
    p.set_defaults(func=confirm.cli_main)


def _add_minimize(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import minimize

    p = sub.add_parser("minimize", help="delta-debug a finding to the smallest TAKEOFF ... LAND sub-mission "
                                        "that keeps a share of its Diff")
    minimize.add_arguments(p)
    p.set_defaults(func=minimize.cli_main)


def _add_fidelity(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import fidelity

    p = sub.add_parser("fidelity", help="fly the same inputs on the built-in pair and on the real autopilots and "
                                        "measure how far apart they are (energy, flight time, phases, Diff ranks)")
    fidelity.add_arguments(p)
    p.set_defaults(func=fidelity.cli_main)


def _add_promote(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import promote

    p = sub.add_parser("promote", help="fly a campaign's best findings on another pair (the real autopilots) "
                                       "and store each one's Diff there (multi-fidelity search)")
    promote.add_arguments(p)
    p.set_defaults(func=promote.cli_main)


def _add_check(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import check

    p = sub.add_parser("check", help="energy regression check: fly a suite on a baseline and a candidate autopilot; "
                                     "a verdict per entry with its confidence (JUnit, Markdown)")
    check.add_arguments(p)
    p.set_defaults(func=check.cli_main)


def _add_suite(sub: argparse._SubParsersAction) -> None:
    from harness.campaigns import suite

    p = sub.add_parser("suite", help="write a check suite from a campaign's confirmed findings (and their "
                                     "minimised missions)")
    suite.add_arguments(p)
    p.set_defaults(func=suite.cli_main)


# Each entry adds one subcommand; later modules register theirs here.
SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_add_bench, _add_sitl, _add_physics, _add_fly, _add_search,
                                                                   _add_report, _add_export, _add_confirm, _add_minimize,
                                                                   _add_fidelity, _add_promote, _add_check, _add_suite]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every subcommand."""
    parser = OneLineParser(
        prog="cpsdiff",
        description="Energy-aware differential testing for drone autopilots.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `cpsdiff` console script.

    Bad input (UsageError, harness.errors.InputError) and the machine's failures that are not bugs
    (harness.errors.machine_problem: a full disk, a path the OS refuses, no free SITL instance) are
    one line on stderr, `cpsdiff COMMAND: error: ...`, exit code 2.
    """
    from harness.errors import InputError, machine_problem

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command != "sitl":
        # SIGTERM unwinds like Ctrl-C, so every `finally` that stops child processes runs.
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except (UsageError, InputError) as exc:
        print(f"cpsdiff {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cpsdiff: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        why = machine_problem(exc)
        if why is None:
            raise
        print(f"cpsdiff {args.command}: error: {why}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
