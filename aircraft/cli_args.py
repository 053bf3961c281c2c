"""Command-line options shared by the processes that hold a vehicle: where it starts, wind, gusts.

This module also holds the limits of those values and of the seed and pacing every process takes,
in one place: `cpsdiff sitl` and `cpsdiff physics` (argparse types below), `cpsdiff fly` and
`cpsdiff search` (harness/flying/fly.py, harness/campaigns/campaign.py) and the scenario's search space
(harness/config.py) all check against the same `*_problem` functions, so a value one accepts the
others accept too (the harness passes a scenario's wind on to `python -m sitl --wind`).
"""
from __future__ import annotations

import argparse
import math
from typing import Callable, TypeVar

from aircraft.geo import Home
from aircraft.wind import Gust, Wind

DEFAULT_HOME = (40.4222, -86.9322, 180.0)     # the paper's site (scenarios/paper.yaml)

MAX_WIND_MPS = 30.0          # steady wind and gust peak (m/s): far beyond what a small quadcopter flies in
MAX_GUST_S = 600.0           # the longest gust
MAX_GUST_START_S = 86400.0   # a gust starts within a day of the flight's start
SEED_END = 2 ** 63           # seeds are whole numbers 0 .. 2**63 - 1 (a signed 64-bit integer everywhere)
PORT_MAX = 65535             # UDP and TCP port numbers are 16 bits
MAX_INSTANCE = 500           # SITL instance numbers 0..500 (sitl/ports.py, the bridge's --instance): every port fits

T = TypeVar("T")


def shown(value: object) -> str:
    """A value for a one-line error message, cut short (a 5000-digit number must not flood the line)."""
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def home_problem(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[str, str] | None:
    """(which of "lat", "lon", "alt", problem) if a home position (degrees, ground altitude AMSL in
    metres) is unusable, or None."""
    if not -90.0 <= lat_deg <= 90.0:
        return "lat", f"{shown(lat_deg)} is outside [-90, 90]"
    if not -180.0 <= lon_deg <= 180.0:
        return "lon", f"{shown(lon_deg)} is outside [-180, 180]"
    if not math.isfinite(alt_m):
        return "alt", f"{shown(alt_m)} is not a finite number"
    return None


def _direction_problem(what: str, direction_deg: float) -> str | None:
    """Any finite direction is fine: the wind model takes its cosine and sine (370 blows as 10 does)."""
    if not math.isfinite(direction_deg):
        return f"{what} direction {shown(direction_deg)} is not a finite number"
    return None


def _speed_problem(what: str, speed_mps: float) -> str | None:
    if not 0.0 <= speed_mps <= MAX_WIND_MPS:
        return f"{what} speed {shown(speed_mps)} m/s is outside 0 .. {MAX_WIND_MPS:g} m/s"
    return None


def wind_problem(direction_deg: float, speed_mps: float) -> str | None:
    """Why a steady wind (direction it blows from, speed) is not one cpsdiff flies, or None."""
    return _direction_problem("wind", direction_deg) or _speed_problem("wind", speed_mps)


def gust_problem(direction_deg: float, speed_mps: float, duration_s: float, start_s: float) -> str | None:
    """Why a 1-cosine gust (direction, peak speed, duration, start) is not one cpsdiff flies, or None."""
    if why := _direction_problem("gust", direction_deg) or _speed_problem("gust", speed_mps):
        return why
    if not 0.0 < duration_s <= MAX_GUST_S:
        return f"gust duration {shown(duration_s)} s is outside (0, {MAX_GUST_S:g}] s"
    if not 0.0 <= start_s <= MAX_GUST_START_S:
        return f"gust start {shown(start_s)} s is outside 0 .. {MAX_GUST_START_S:g} s"
    return None


def seed_problem(seed: object) -> str | None:
    """Why `seed` is not a seed (a whole number 0 .. 2**63 - 1), or None."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        return f"expected a whole number, got {shown(seed)}"
    if seed < 0:
        return f"{seed} is negative (a seed is a whole number 0 .. 2**63 - 1)"
    if seed >= SEED_END:
        return f"{shown(seed)} is too large (a seed is a whole number 0 .. 2**63 - 1)"
    return None


def port_problem(port: object, zero: bool = False) -> str | None:
    """Why `port` is not a port number (1..65535; 0 too when `zero`: a listener the OS gives a free port), or None."""
    if isinstance(port, bool) or not isinstance(port, int):
        return f"expected a port number, got {shown(port)}"
    lo = 0 if zero else 1
    if not lo <= port <= PORT_MAX:
        return f"{shown(port)} is not a port number ({lo}..{PORT_MAX})"
    return None


def instance_problem(instance: object) -> str | None:
    """Why `instance` is not a SITL instance number (0..MAX_INSTANCE: each port is a base + a multiple of it), or None."""
    if isinstance(instance, bool) or not isinstance(instance, int):
        return f"expected a whole number, got {shown(instance)}"
    if not 0 <= instance <= MAX_INSTANCE:
        return f"{shown(instance)} is outside 0..{MAX_INSTANCE} (the ports are base + a multiple of the instance)"
    return None


def speedup_problem(speedup: float) -> str | None:
    """Why `speedup` is not a pace (0: as fast as possible; X > 0: X times real time), or None."""
    if not math.isfinite(speedup):
        return f"{shown(speedup)} is not a finite number (0: as fast as possible, X > 0: X times real time)"
    if speedup < 0.0:
        return f"{shown(speedup)} is negative (0: as fast as possible, X > 0: X times real time)"
    return None


def numbers(text: str, names: tuple[str, ...]) -> list[float]:
    """len(names) comma-separated numbers (`names` say what they are); ValueError saying what is wrong."""
    parts = text.split(",")
    shape = ",".join(names)
    if len(parts) != len(names):
        raise ValueError(f"expected {shape} ({len(names)} comma-separated numbers), got {shown(text)}")
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"expected {shape} (numbers), got {shown(text)}") from None


def parse_wind(text: str) -> list[float]:
    """`DIR,SPEED` -> [direction, speed], checked; ValueError saying what is wrong.

    The direction is kept as given (not reduced modulo 360), so a value the harness passes on to
    `python -m sitl --wind` flies bit for bit as it did before it was checked.
    """
    d, s = numbers(text, ("DIR", "SPEED"))
    if why := wind_problem(d, s):
        raise ValueError(why)
    return [d, s]


def parse_gust(text: str) -> list[float]:
    """`DIR,SPEED,DURATION,START` -> the gust's values, checked; ValueError saying what is wrong."""
    d, s, dur, start = numbers(text, ("DIR", "SPEED", "DURATION", "START"))
    if why := gust_problem(d, s, dur, start):
        raise ValueError(why)
    return [d, s, dur, start]


def parse_home(text: str) -> list[float]:
    """`LAT,LON,ALT` -> the home's values, checked; ValueError saying what is wrong."""
    lat, lon, alt = numbers(text, ("LAT", "LON", "ALT"))
    if bad := home_problem(lat, lon, alt):
        raise ValueError(" ".join(bad))
    return [lat, lon, alt]


def _argument(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type from a parser that raises ValueError: argparse then shows our message."""
    def convert(text: str) -> T:
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    convert.__name__ = parse.__name__
    return convert


def process_problem(a: argparse.Namespace) -> str | None:
    """Why the parsed --seed, --speedup, --instance or --port of a vehicle process cannot be used
    (`--flag: problem`), or None.

    For the commands whose options are defined elsewhere (sitl/cli.py, aircraft/bridge.py): checked
    before the process starts (--gcs and --gate check their own port where they are parsed).
    """
    instance = getattr(a, "instance", None)
    if instance is not None and (why := instance_problem(instance)):
        return f"--instance: {why}"
    port = getattr(a, "port", None)
    if port is not None and (why := port_problem(port, zero=True)):
        return f"--port: {why}"
    seed = getattr(a, "seed", None)
    if seed is not None and (why := seed_problem(seed)):
        return f"--seed: {why}"
    speedup = getattr(a, "speedup", None)
    if speedup is not None and (why := speedup_problem(speedup)):
        return f"--speedup: {why}"
    return None


def add_environment_arguments(p: argparse.ArgumentParser, gust_start: str) -> None:
    """--home, --wind and --gust; `gust_start` says what the gust's START counts from."""
    p.add_argument("--home", type=_argument(parse_home), default=list(DEFAULT_HOME),
                   metavar="LAT,LON,ALT", help="where the vehicle rests at time 0 (ground altitude AMSL, m)")
    p.add_argument("--wind", type=_argument(parse_wind), default=None, metavar="DIR,SPEED",
                   help=f"steady wind: direction it blows from (deg) and speed (0..{MAX_WIND_MPS:g} m/s)")
    p.add_argument("--gust", type=_argument(parse_gust), default=None,
                   metavar="DIR,SPEED,DURATION,START",
                   help=f"a 1-cos gust (deg, 0..{MAX_WIND_MPS:g} m/s, (0, {MAX_GUST_S:g}] s, s {gust_start})")


def environment_from_args(a: argparse.Namespace) -> tuple[Home, Wind | None]:
    """Home and wind (None when calm) from parsed --home/--wind/--gust."""
    wind = None
    if a.wind or a.gust:
        d, s = a.wind or (0.0, 0.0)
        wind = Wind(d, s, Gust(*a.gust) if a.gust else None)
    return Home(*a.home), wind
