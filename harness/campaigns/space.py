"""The input space of a scenario: random inputs from the grammar, the normalised vector form, distances,
HCRR neighbours, the "can this be flown?" check, and `.waypoints` round trips.

`InputSpace.from_scenario(scenario)` builds it from `scenario.space`, `scenario.fence` and
`scenario.home` (see docs/scenarios.md).

The vector form
---------------
Every input of a space is a point of [0, 1]^d, d fixed per space. The vector has one *block* of
genes per mission slot (slot i = mission item i) and, when the space searches wind or gust, one
environment block at the end:

* real genes: `lat`, `lon` (the fence's ranges), `alt` (fence.alt_m, metres above home), `delay`
  (space.delay_s: WAYPOINT hold, LOITER_TIME and HOVER time), `wind.direction_deg`,
  `wind.speed_mps`, `gust.*`. Value = min + gene x (max - min).
* `choice` genes (fixed grammar, a slot that allows several commands): command
  `choices[floor(gene x m)]` of the m allowed ones.
* `walk` genes (state-machine grammar): the random number the grammar's walk draws at that slot.
  The walk of docs/scenarios.md is run with these numbers in place of fresh draws: when LAND is
  allowed (not forced) gene < land_probability means LAND, otherwise the rest of [0, 1) is split
  among WAYPOINT / LOITER_TIME / HOVER by their weights; after a LAND, gene < retakeoff_probability
  means TAKEOFF again, otherwise the mission ends. So the vector has `max_length` slots and the
  mission is as long as its walk says; slots after the end, and genes a slot's command does not
  use (the position of a HOVER, a forced LAND's gene), are *inert*: decoding ignores them.

Only genes some allowed command of a slot can use are allocated (the paper's six-command space is
d = 21: the TAKEOFF altitude, then 4 x (command, lat, lon, alt, delay); LAND takes no gene because
it lands where the vehicle is). Decoding a uniform random vector is exactly sampling the grammar
(uniform positions in the fence, uniform delays and wind), so `sample` is `decode(uniform)`.

Every vector decodes to a valid mission. `encode(input)` gives the *canonical* vector of an input:
real genes from the values, discrete genes at the middle of their command's interval, inert genes
at 0.5; `decode(encode(inp))` equals `inp` up to float rounding (1e-12 of a range).

Distances are computed on features of the canonical vector: real genes as they are, and each
slot's command as a one-hot scaled by 1/sqrt(2), so two different commands at a slot add 1 to the
squared distance, like two real genes at opposite ends of their ranges. `distance` is the root mean
square over genes (real genes plus one per discrete slot), in [0, 1].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from os import PathLike
from typing import TYPE_CHECKING, Sequence

import numpy as np

from aircraft.geo import Home, earth_radii
from harness.errors import InputError
from harness.model import Command, Gust, Input, Mission, MissionItem, Wind

if TYPE_CHECKING:
    from harness.config import Fence, Scenario, Space

__all__ = ["Gene", "InputSpace", "InvalidInput", "path_points", "sharpness"]

MIDDLE = ("WAYPOINT", "LOITER_TIME", "HOVER")
TOKENS = ("TAKEOFF", "WAYPOINT", "LOITER_TIME", "HOVER", "LAND", "END")  # a state-machine slot's category
# Which real genes of a slot each command reads.
USES: dict[str, tuple[str, ...]] = {
    "TAKEOFF": ("alt",),
    "WAYPOINT": ("lat", "lon", "alt", "delay"),
    "LOITER_TIME": ("lat", "lon", "alt", "delay"),
    "HOVER": ("delay",),
    "LAND": (),
    "RTL": (),
    "END": (),
}
SLOT_FIELDS = ("lat", "lon", "alt", "delay")
ENV_FIELDS = ("wind.direction_deg", "wind.speed_mps", "gust.direction_deg", "gust.speed_mps",
              "gust.duration_s", "gust.start_s")
_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_COMMAND = {"WAYPOINT": Command.WAYPOINT, "LOITER_TIME": Command.LOITER_TIME}
_ITEM_ATTR = {"lat": "lat_deg", "lon": "lon_deg", "alt": "alt_m", "delay": "param1"}   # slot field -> MissionItem
_BELOW_ONE = math.nextafter(1.0, 0.0)
_POS_TOL_DEG = 1e-9
_TOL_M = 1e-6


class InvalidInput(ValueError):
    """An input that is not in the space (cannot be flown as the scenario allows): the message says why."""


@dataclass(frozen=True)
class Gene:
    """One coordinate of the vector form.

    kind: "real" (value = lo + gene x (hi - lo)), "choice" (one of `choices`) or "walk" (the
    state machine's random number at this slot). `block` is the mission slot, or the number of
    slots for the environment block; `field` is lat / lon / alt / delay / cmd or an ENV_FIELDS name.
    """

    name: str
    kind: str
    block: int
    field: str
    lo: float = 0.0
    hi: float = 1.0
    choices: tuple[str, ...] = ()

    def value(self, u: float) -> float:
        """The physical value of a real gene (clamped to its range)."""
        v = self.lo + float(u) * (self.hi - self.lo)
        return min(self.hi, max(self.lo, v))

    def unit(self, v: float) -> float:
        """The gene of a physical value (0.5 for a range of zero width), clipped to [0, 1]."""
        w = self.hi - self.lo
        if w <= 0.0:
            return 0.5
        return min(1.0, max(0.0, (float(v) - self.lo) / w))


@dataclass
class _Walk:
    """The state of decoding, slot by slot (used by decode, encode, features, and AR's incremental picks)."""

    lat: float
    lon: float
    alt: float = 0.0
    airborne: bool = False
    ended: bool = False
    items: list[MissionItem] = field(default_factory=list)
    cmds: list[str] = field(default_factory=list)          # one per slot: a command or "END"
    points: list[tuple[float, float, float]] = field(default_factory=list)  # north, east, up (m)
    turn_sum: float = 0.0     # sum of the path's turning angles so far (rad)
    turns: int = 0            # how many

    def copy(self) -> "_Walk":
        return _Walk(self.lat, self.lon, self.alt, self.airborne, self.ended, list(self.items), list(self.cmds),
                     list(self.points), self.turn_sum, self.turns)

    @property
    def sharpness(self) -> float:
        """Mean turning angle of the path so far, as a fraction of pi (see `sharpness`)."""
        return self.turn_sum / self.turns / math.pi if self.turns else 0.0


class InputSpace:
    """The searchable inputs of one scenario, their vector form, distances, neighbours and validity."""

    def __init__(self, space: "Space", fence: "Fence", home: Home, source: str = "<scenario>") -> None:
        from harness.config import FixedGrammar

        if not fence.complete:
            raise InputError.at(source, "fence", "a search space needs lat_deg, lon_deg and alt_m")
        self.space, self.fence, self.home, self.source = space, fence, home, source
        self.grammar = space.grammar
        self.fixed = isinstance(space.grammar, FixedGrammar)
        g = space.grammar
        if self.fixed:
            self.slots = len(g.positions)
            self.slot_choices: list[tuple[str, ...]] = [tuple(c) for c in g.positions]
        else:
            self.slots = g.max_length
            allowed = tuple(c for c in MIDDLE if g.weights.get(c, 0.0) > 0)
            self.slot_choices = [("TAKEOFF",)] + [allowed + ("TAKEOFF", "LAND", "END")] * (self.slots - 1)
            w = np.array([g.weights.get(c, 0.0) for c in MIDDLE], dtype=float)
            self._last_middle = int(np.flatnonzero(w > 0)[-1])
            self._cum = np.cumsum(w / w.sum())
            self._cum[self._last_middle:] = 1.0   # exact, so a zero-weight command's interval is empty
            self._mid_lo = np.concatenate([[0.0], self._cum[:-1]])
        ranges = {"lat": fence.lat_deg, "lon": fence.lon_deg, "alt": fence.alt_m, "delay": space.delay_s}
        genes: list[Gene] = []
        self._slot_genes: list[dict[str, int]] = []
        for i, choices in enumerate(self.slot_choices):
            idx: dict[str, int] = {}
            if self.fixed and len(choices) > 1:
                idx["cmd"] = len(genes)
                genes.append(Gene(f"item{i}.command", "choice", i, "cmd", choices=choices))
            elif not self.fixed and i > 0:
                idx["cmd"] = len(genes)
                genes.append(Gene(f"item{i}.command", "walk", i, "cmd"))
            used = {f for c in choices for f in USES[c]}
            for f in SLOT_FIELDS:
                if f in used:
                    r = ranges[f]
                    idx[f] = len(genes)
                    genes.append(Gene(f"item{i}.{f}", "real", i, f, r.min, r.max))
            self._slot_genes.append(idx)
        self.env_block = self.slots
        self._env_genes: dict[str, int] = {}
        env_ranges = []
        if space.wind is not None:
            env_ranges += [("wind.direction_deg", space.wind.direction_deg), ("wind.speed_mps", space.wind.speed_mps)]
        if space.gust is not None:
            gs = space.gust
            env_ranges += [("gust.direction_deg", gs.direction_deg), ("gust.speed_mps", gs.speed_mps),
                           ("gust.duration_s", gs.duration_s), ("gust.start_s", gs.start_s)]
        for name, r in env_ranges:
            self._env_genes[name] = len(genes)
            genes.append(Gene(name, "real", self.env_block, name, r.min, r.max))
        self.genes: tuple[Gene, ...] = tuple(genes)
        self.dim = len(genes)
        self.real_mask = np.array([gn.kind == "real" for gn in genes], dtype=bool)
        self.discrete_mask = ~self.real_mask
        self.blocks = self.slots + (1 if self._env_genes else 0)
        self._block_cols = [np.array([j for j, gn in enumerate(genes) if gn.block == b], dtype=int)
                            for b in range(self.blocks)]
        # Features: per block, its real genes then (if the slot's command varies) a one-hot of it.
        self._cat_tokens: list[tuple[str, ...]] = []
        feat_blocks: list[int] = []
        for b in range(self.blocks):
            reals = [j for j in self._block_cols[b] if genes[j].kind == "real"]
            tokens: tuple[str, ...] = ()
            if b < self.slots and "cmd" in self._slot_genes[b]:
                tokens = self.slot_choices[b] if self.fixed else TOKENS
            self._cat_tokens.append(tokens)
            feat_blocks += [b] * (len(reals) + len(tokens))
        self.feature_block = np.array(feat_blocks, dtype=int)
        self.feature_dim = len(feat_blocks)
        self._feat_slices: list[slice] = []
        start = 0
        for b in range(self.blocks):
            n = int(np.sum(self.feature_block == b))
            self._feat_slices.append(slice(start, start + n))
            start += n
        # Genes counted by the distance (one per real gene, one per slot whose command varies).
        self.block_units = np.array([sum(1 for j in self._block_cols[b] if genes[j].kind == "real")
                                     + (1 if self._cat_tokens[b] else 0) for b in range(self.blocks)], dtype=float)
        self.units = float(self.block_units.sum())
        # Precomputed for the hot paths (AR decodes k x k x slots partial missions per proposal):
        # per slot, field -> (gene column, lo, hi - lo, hi) for Gene.value; per block, the real
        # genes' (item attribute, lo, hi - lo) for Gene.unit, in column order.
        self._slot_values: list[dict[str, tuple[int, float, float, float]]] = [
            {f: (j, genes[j].lo, genes[j].hi - genes[j].lo, genes[j].hi) for f, j in idx.items() if f != "cmd"}
            for idx in self._slot_genes]
        self._feat_cmd_plans: dict[tuple[int, str], tuple] = {}     # (block, command) -> _feature_plan
        self._feat_plan: list[tuple[tuple[str, str, float, float], ...]] = [
            tuple((genes[j].field, _ITEM_ATTR.get(genes[j].field, ""), genes[j].lo, genes[j].hi - genes[j].lo)
                  for j in self._block_cols[b] if genes[j].kind == "real")
            for b in range(self.blocks)]
        rm, rn = earth_radii(math.radians(home.lat_deg))
        self._m_per_deg_lat = math.radians(1.0) * rm
        self._m_per_deg_lon = math.radians(1.0) * rn * math.cos(math.radians(home.lat_deg))

    @classmethod
    def from_scenario(cls, scenario: "Scenario") -> "InputSpace":
        """The space of a scenario; InputError (naming the file) if it has no `space` section."""
        if scenario.space is None:
            raise InputError.at(scenario.source or scenario.name or "<scenario>", "space",
                                "missing: a search needs an input space (see docs/scenarios.md)")
        return cls(scenario.space, scenario.fence, scenario.home, scenario.source or scenario.name or "<scenario>")

    # -- description ---------------------------------------------------------------------------
    @property
    def lengths(self) -> tuple[int, int]:
        """Shortest and longest mission (items)."""
        return self.grammar.lengths

    def describe(self) -> str:
        """One line: grammar, lengths and dimension."""
        lo, hi = self.lengths
        kind = "fixed" if self.fixed else "state machine"
        env = list(dict.fromkeys(k.split(".")[0] for k in self._env_genes))
        return f"{kind} grammar, {lo}..{hi} items, d = {self.dim}" + (f", with {' and '.join(env)}" if env else "")

    # -- sampling and decoding -----------------------------------------------------------------
    def sample_vector(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform random point of [0, 1]^d (decodes to a grammar sample)."""
        return rng.random(self.dim)

    def sample(self, rng: np.random.Generator) -> Input:
        """A random input: a grammar walk with uniform positions, delays and wind in their ranges."""
        return self.decode(self.sample_vector(rng))

    def start(self) -> _Walk:
        """The decoding state before slot 0 (on the ground at home)."""
        return _Walk(self.home.lat_deg, self.home.lon_deg)

    def _walk_cmd(self, st: _Walk, i: int, u: float) -> tuple[str, float | None]:
        """The state machine's command at slot i for random number u, and u's canonical value (None = inert)."""
        g = self.grammar
        u = min(max(float(u), 0.0), _BELOW_ONE)
        if st.ended:
            return "END", None
        if i == 0:
            return "TAKEOFF", None
        if st.airborne:
            if i + 1 >= g.max_length:
                return "LAND", None
            p = g.land_probability if i + 1 >= g.min_length else 0.0
            if u < p or p >= 1.0:
                return "LAND", u
            v = (u - p) / (1.0 - p)
            k = min(int(np.searchsorted(self._cum, v, side="right")), self._last_middle)
            return MIDDLE[k], u
        if i + 2 <= g.max_length and g.retakeoff_probability > 0.0:
            return ("TAKEOFF" if u < g.retakeoff_probability else "END"), u
        return "END", None

    def _walk_canonical(self, st: _Walk, i: int, cmd: str) -> float | None:
        """The canonical walk gene of `cmd` at slot i in state st (None: forced; raises if impossible)."""
        g = self.grammar
        if st.ended:
            if cmd != "END":
                raise InvalidInput(f"item {i} ({cmd}): the mission has already ended")
            return None
        if i == 0:
            if cmd != "TAKEOFF":
                raise InvalidInput(f"item 0 ({cmd}): a mission starts with TAKEOFF")
            return None
        if st.airborne:
            if cmd == "TAKEOFF":
                raise InvalidInput(f"item {i} (TAKEOFF): TAKEOFF while airborne (LAND first)")
            if cmd == "END":
                raise InvalidInput(f"item {i - 1}: the mission ends in the air: end it with LAND")
            if i + 1 >= g.max_length:
                if cmd != "LAND":
                    raise InvalidInput(f"item {i} ({cmd}): the grammar allows at most {g.max_length} items, "
                                       "so this one must be LAND")
                return None
            p = g.land_probability if i + 1 >= g.min_length else 0.0
            if cmd == "LAND":
                if p <= 0.0:
                    why = (f"LAND before min_length {g.min_length}" if i + 1 < g.min_length
                           else "land_probability is 0")
                    raise InvalidInput(f"item {i} (LAND): {why}")
                return p / 2.0
            k = MIDDLE.index(cmd)
            if self._cum[k] <= self._mid_lo[k]:
                raise InvalidInput(f"item {i} ({cmd}): its weight in space.grammar.weights is 0")
            if p >= 1.0:
                raise InvalidInput(f"item {i} ({cmd}): land_probability is 1, so only LAND may follow")
            v = (self._mid_lo[k] + self._cum[k]) / 2.0
            return float(p + (1.0 - p) * v)
        fits = i + 2 <= g.max_length and g.retakeoff_probability > 0.0
        if cmd == "TAKEOFF":
            if not fits:
                why = ("retakeoff_probability is 0" if g.retakeoff_probability <= 0.0
                       else f"no room for another flight within max_length {g.max_length}")
                raise InvalidInput(f"item {i} (TAKEOFF): taking off again is not allowed here ({why})")
            return g.retakeoff_probability / 2.0
        if cmd != "END":
            raise InvalidInput(f"item {i} ({cmd}): {cmd} while on the ground (only TAKEOFF may follow a LAND)")
        return (1.0 + g.retakeoff_probability) / 2.0 if fits else None

    def _point(self, lat: float, lon: float, up: float) -> tuple[float, float, float]:
        return ((lat - self.home.lat_deg) * self._m_per_deg_lat, (lon - self.home.lon_deg) * self._m_per_deg_lon, up)

    def _add_point(self, st: _Walk, p: tuple[float, float, float]) -> None:
        pts = st.points
        if pts:
            q = pts[-1]
            if abs(p[0] - q[0]) <= 1e-3 and abs(p[1] - q[1]) <= 1e-3 and abs(p[2] - q[2]) <= 1e-3:
                return
        if len(pts) >= 2:
            st.turn_sum += _turn(pts[-2], pts[-1], p)
            st.turns += 1
        pts.append(p)

    def step(self, st: _Walk, i: int, x: np.ndarray) -> _Walk:
        """Decode slot i of vector x on top of state st (st is not changed)."""
        st = st.copy()
        if not st.points:
            st.points.append(self._point(st.lat, st.lon, 0.0))
        gi = self._slot_genes[i]
        if self.fixed:
            choices = self.slot_choices[i]
            cmd = choices[min(int(float(x[gi["cmd"]]) * len(choices)), len(choices) - 1)] if "cmd" in gi else choices[0]
        else:
            cmd, _ = self._walk_cmd(st, i, float(x[gi["cmd"]]) if "cmd" in gi else 0.0)
        plan = self._slot_values[i]

        def val(f: str) -> float:
            j, lo, span, hi = plan[f]
            v = lo + float(x[j]) * span          # Gene.value, with its hi - lo computed once
            return min(hi, max(lo, v))
        self._apply(st, i, cmd, val)
        return st

    def _apply(self, st: _Walk, i: int, cmd: str, val) -> None:
        """Append slot i's item for `cmd`, reading its real values through val(field)."""
        st.cmds.append(cmd)
        if cmd == "END":
            st.ended = True
            return
        if cmd == "TAKEOFF":
            st.alt = val("alt")
            st.items.append(MissionItem(Command.TAKEOFF, st.lat, st.lon, st.alt))
            st.airborne = True
        elif cmd in ("WAYPOINT", "LOITER_TIME"):
            st.lat, st.lon, st.alt = val("lat"), val("lon"), val("alt")
            st.items.append(MissionItem(_COMMAND[cmd], st.lat, st.lon, st.alt, param1=val("delay")))
        elif cmd == "HOVER":
            st.items.append(MissionItem(Command.WAYPOINT, st.lat, st.lon, st.alt, param1=val("delay")))
        elif cmd == "LAND":
            st.items.append(MissionItem(Command.LAND, st.lat, st.lon, 0.0))
            self._add_point(st, self._point(st.lat, st.lon, st.alt))
            st.alt, st.airborne = 0.0, False
        elif cmd == "RTL":
            st.items.append(MissionItem(Command.RETURN_TO_LAUNCH))
            self._add_point(st, self._point(st.lat, st.lon, st.alt))
            st.lat, st.lon = self.home.lat_deg, self.home.lon_deg
            self._add_point(st, self._point(st.lat, st.lon, st.alt))
            st.alt, st.airborne = 0.0, False
        self._add_point(st, self._point(st.lat, st.lon, st.alt))
        if self.fixed and i == self.slots - 1:
            st.ended = True

    def walk(self, x: np.ndarray) -> _Walk:
        """Decode a whole vector into its decoding state (items, commands per slot, path points)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.dim,):
            raise ValueError(f"vector of shape {x.shape}, this space has d = {self.dim}")
        st = self.start()
        for i in range(self.slots):
            if st.ended:
                st.cmds.append("END")
                continue
            st = self.step(st, i, x)
        return st

    def wind_of(self, x: np.ndarray) -> Wind:
        """The environment genes of x as a Wind (calm when the space searches none)."""
        e = self._env_genes

        def v(name: str) -> float:
            return self.genes[e[name]].value(x[e[name]])

        gust = None
        if "gust.speed_mps" in e:
            gust = Gust(v("gust.direction_deg"), v("gust.speed_mps"), v("gust.duration_s"), v("gust.start_s"))
        if "wind.speed_mps" in e:
            return Wind(v("wind.direction_deg"), v("wind.speed_mps"), gust)
        return Wind(0.0, 0.0, gust)

    def decode(self, x: np.ndarray) -> Input:
        """The input a vector stands for (always valid: in the fence, a sequence of the grammar)."""
        st = self.walk(x)
        return Input(Mission(tuple(st.items)), self.wind_of(np.asarray(x, dtype=float)))

    # -- encoding ------------------------------------------------------------------------------
    def commands(self, mission: Mission) -> list[str]:
        """Each item's grammar command (HOVER recognised as a WAYPOINT holding where the vehicle is)."""
        out = []
        lat, lon, alt = self.home.lat_deg, self.home.lon_deg, 0.0
        for i, it in enumerate(mission.items):
            c = it.command
            if c == Command.WAYPOINT:
                here = (abs(it.lat_deg - lat) <= _POS_TOL_DEG and abs(it.lon_deg - lon) <= _POS_TOL_DEG
                        and abs(it.alt_m - alt) <= _TOL_M)
                allowed = self.slot_choices[i] if i < self.slots else ()
                # A WAYPOINT holding where the vehicle already is flies exactly like HOVER: call it
                # WAYPOINT when the slot allows that, HOVER when only HOVER is allowed.
                out.append("HOVER" if here and "HOVER" in allowed and "WAYPOINT" not in allowed else "WAYPOINT")
                lat, lon, alt = it.lat_deg, it.lon_deg, it.alt_m
            elif c == Command.LOITER_TIME:
                out.append("LOITER_TIME")
                lat, lon, alt = it.lat_deg, it.lon_deg, it.alt_m
            elif c == Command.TAKEOFF:
                out.append("TAKEOFF")
                alt = it.alt_m
            elif c == Command.LAND:
                out.append("LAND")
                alt = 0.0
            elif c == Command.RETURN_TO_LAUNCH:
                out.append("RTL")
                lat, lon, alt = self.home.lat_deg, self.home.lon_deg, 0.0
            else:
                out.append(it.name)
        return out

    def check(self, inp: Input) -> str | None:
        """Why an input cannot be flown in this space (one line), or None if it can.

        Checks the command sequence against the grammar, positions and altitudes against the fence,
        delays against space.delay_s, wind and gust against their ranges (or calm air when the space
        searches none), and that every item is what the grammar builds (TAKEOFF and LAND where the
        vehicle is, unused parameters zero).
        """
        try:
            self.encode(inp)
        except InvalidInput as exc:
            return str(exc)
        return None

    def encode(self, inp: Input) -> np.ndarray:
        """The canonical vector of an input; InvalidInput (saying why) if it is not in the space."""
        items = inp.mission.items
        cmds = self.commands(inp.mission)
        lo, hi = self.lengths
        if not lo <= len(items) <= hi:
            need = f"exactly {lo}" if lo == hi else f"{lo} to {hi}"
            raise InvalidInput(f"mission: {len(items)} items, the grammar makes {need}")
        for i, c in enumerate(cmds):
            if c not in USES:
                raise InvalidInput(f"item {i} ({c}): not a command of the grammar")
        why = self.fence.contains(inp.mission)
        if why:
            raise InvalidInput(why)
        x = np.full(self.dim, 0.5)
        st = self.start()
        for i in range(self.slots):
            cmd = cmds[i] if i < len(cmds) else "END"
            gi = self._slot_genes[i]
            if self.fixed:
                choices = self.slot_choices[i]
                if cmd not in choices:
                    raise InvalidInput(f"item {i} ({cmd}): not allowed at position {i} "
                                       f"(allowed: {', '.join(choices)})")
                if "cmd" in gi:
                    x[gi["cmd"]] = (choices.index(cmd) + 0.5) / len(choices)
            else:
                u = self._walk_canonical(st, i, cmd)
                if u is not None and "cmd" in gi:
                    x[gi["cmd"]] = u
            if cmd == "END":
                st.cmds.append("END")
                st.ended = True
                continue
            it = items[i]
            values = {"lat": it.lat_deg, "lon": it.lon_deg, "alt": it.alt_m, "delay": it.param1}
            if "delay" in USES[cmd] and not self.space.delay_s.contains(it.param1, 1e-9):
                what = "hold" if cmd == "WAYPOINT" else "time"
                raise InvalidInput(f"item {i} ({it.name}): {what} {it.param1:g} s is outside space.delay_s "
                                   f"[{self.space.delay_s.min:g}, {self.space.delay_s.max:g}]")
            for f in USES[cmd]:
                x[gi[f]] = self.genes[gi[f]].unit(values[f])
            st = self.step(st, i, x)
            got = st.items[-1]
            if not _same_item(got, it):
                raise InvalidInput(f"item {i} ({it.name}): not what the grammar builds here "
                                   f"(expected {_show_item(got)}, got {_show_item(it)})")
        if len(st.items) != len(items):
            raise InvalidInput(f"mission: {len(items)} items, but its walk through the grammar ends after "
                               f"{len(st.items)}")
        if st.airborne:
            raise InvalidInput(f"item {len(items) - 1}: the mission ends in the air: end it with LAND")
        self._encode_wind(inp.wind, x)
        return x

    def _encode_wind(self, wind: Wind, x: np.ndarray) -> None:
        e = self._env_genes
        sp = self.space

        def put(name: str, value: float, where: str) -> None:
            g = self.genes[e[name]]
            if not g.lo - 1e-9 <= value <= g.hi + 1e-9:
                raise InvalidInput(f"{name.split('.')[0]}: {name.split('.')[1]} {value:g} is outside "
                                   f"space.{where} [{g.lo:g}, {g.hi:g}]")
            x[e[name]] = g.unit(value)

        if sp.wind is None:
            if wind.speed_mps != 0.0:
                raise InvalidInput(f"wind: {wind.speed_mps:g} m/s, but the space searches no wind (calm air)")
        else:
            put("wind.direction_deg", wind.direction_deg, "wind.direction_deg")
            put("wind.speed_mps", wind.speed_mps, "wind.speed_mps")
        g = wind.gust
        if sp.gust is None:
            if g is not None and g.speed_mps != 0.0:
                raise InvalidInput("gust: the space searches no gust")
        else:
            if g is None:
                raise InvalidInput("gust: missing, but the space searches a gust")
            for name, value in (("direction_deg", g.direction_deg), ("speed_mps", g.speed_mps),
                                ("duration_s", g.duration_s), ("start_s", g.start_s)):
                put(f"gust.{name}", value, f"gust.{name}")

    def canonical(self, x: np.ndarray) -> np.ndarray:
        """The canonical form of a vector: encode(decode(x)) (discrete genes centred, inert genes 0.5)."""
        return self.encode(self.decode(x))

    # -- features and distance -----------------------------------------------------------------
    def block_features(self, st: _Walk, b: int, x: np.ndarray) -> np.ndarray:
        """Features of block b, from the decoded items in st (slots) or from x (the environment block).

        Features depend only on the mission, not on how the vector spelled it: a HOVER is featured
        as the WAYPOINT holding in place it becomes when the slot allows WAYPOINT too.
        """
        if b >= self.slots:
            return np.asarray(x, dtype=float)[self._block_cols[b]]
        return np.array(self.slot_features(st, b), dtype=float)

    def slot_features(self, st: _Walk, b: int) -> list[float]:
        """block_features of slot b as a list (AR stacks thousands of them per proposal)."""
        cmd = st.cmds[b]
        plan = self._feat_cmd_plans.get((b, cmd))
        if plan is None:
            plan = self._feat_cmd_plans[(b, cmd)] = self._feature_plan(b, cmd)
        reals, onehot, needs_item = plan
        it = st.items[b] if needs_item else None
        # Gene.unit of each used field (hi - lo computed once), 0.5 for a field the command ignores
        out = [0.5 if attr is None else (0.5 if span <= 0.0 else min(1.0, max(0.0, (float(getattr(it, attr)) - lo) / span)))
               for attr, lo, span in reals]
        out += onehot
        return out

    def _feature_plan(self, b: int, cmd: str) -> tuple[tuple[tuple[str | None, float, float], ...], list[float], bool]:
        """Slot b's features for command `cmd`: per real gene (item attribute or None, lo, hi - lo), the
        one-hot tail, and whether the slot's item is read. A HOVER is featured as the WAYPOINT holding
        in place it becomes when the slot allows WAYPOINT too."""
        if cmd == "HOVER" and "WAYPOINT" in self.slot_choices[b]:
            cmd = "WAYPOINT"
        used = USES.get(cmd, ())
        reals = tuple((attr if f in used else None, lo, span) for f, attr, lo, span in self._feat_plan[b])
        tokens = self._cat_tokens[b]
        onehot = [0.0] * len(tokens)
        if tokens:
            onehot[tokens.index(cmd)] = _INV_SQRT2
        return reals, onehot, any(attr is not None for attr, _, _ in reals)

    def features(self, x_or_input: np.ndarray | Input) -> np.ndarray:
        """The feature vector distances are computed on (see the module docstring)."""
        if isinstance(x_or_input, Input):
            x = self.encode(x_or_input)
        else:
            x = np.asarray(x_or_input, dtype=float)
        st = self.walk(x)
        return np.concatenate([self.block_features(st, b, x) for b in range(self.blocks)]) if self.blocks else np.zeros(0)

    def distance(self, a: np.ndarray | Input, b: np.ndarray | Input) -> float:
        """RMS distance over genes between two inputs (or vectors), in [0, 1]."""
        fa, fb = self.features(a), self.features(b)
        return float(math.sqrt(float(np.sum((fa - fb) ** 2)) / max(self.units, 1.0)))

    def nearest_distance(self, x: np.ndarray | Input, others: Sequence[np.ndarray | Input]) -> float:
        """Distance from x to the nearest of `others` (inputs or vectors); inf if there are none."""
        if len(others) == 0:
            return math.inf
        return min(self.distance(x, o) for o in others)

    # -- neighbours ----------------------------------------------------------------------------
    def neighbour(self, x: np.ndarray, rng: np.random.Generator, step: float = 0.05) -> np.ndarray:
        """HCRR's neighbour: every gene moved by U(-step, +step) (of its range: genes are in [0, 1]), clipped.

        Discrete genes (a slot's command) are moved the same way and, with probability `step`, drawn
        afresh (uniformly), so a command can change even when its gene is far from a boundary.
        """
        x = np.asarray(x, dtype=float)
        y = np.clip(x + rng.uniform(-step, step, self.dim), 0.0, 1.0)
        redraw = self.discrete_mask & (rng.random(self.dim) < step)
        y[redraw] = rng.random(int(redraw.sum()))
        return y

    # -- geometry (AR's turn sharpness) --------------------------------------------------------
    def path(self, x_or_input: np.ndarray | Input) -> np.ndarray:
        """The mission's path: (P, 3) north, east, up metres from home, repeated points dropped."""
        if isinstance(x_or_input, Input):
            return path_points(x_or_input.mission, self.home)
        return np.array(self.walk(np.asarray(x_or_input, dtype=float)).points, dtype=float)

    def sharpness(self, x_or_input: np.ndarray | Input) -> float:
        """Mean turning angle of the path at its vertices, as a fraction of 180 degrees (0 = straight)."""
        return sharpness(self.path(x_or_input))

    # -- mission files -------------------------------------------------------------------------
    def save_waypoints(self, inp: Input, path: str | PathLike[str]) -> None:
        """Write the input's mission as a QGC WPL 110 `.waypoints` file with this space's home."""
        from harness.station.missionfile import save_waypoints

        save_waypoints(path, inp.mission, self.home)

    def load_waypoints(self, path: str | PathLike[str], wind: Wind | None = None) -> Input:
        """Read a `.waypoints` (or `.plan`) mission as an input of this space (InputError if it is not one)."""
        from harness.station.missionfile import load_mission

        mission, _home = load_mission(path)
        inp = Input(Mission(mission.items), wind or Wind())
        why = self.check(inp)
        if why:
            raise InputError.at(path, "mission", f"not an input of {self.source}: {why}")
        return inp


def path_points(mission: Mission, home: Home) -> np.ndarray:
    """Path of a mission from the ground at home: (P, 3) north, east, up (m); repeated points dropped."""
    rm, rn = earth_radii(math.radians(home.lat_deg))
    mlat = math.radians(1.0) * rm
    mlon = math.radians(1.0) * rn * math.cos(math.radians(home.lat_deg))
    pts: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)]
    n = e = up = 0.0

    def add(p: tuple[float, float, float]) -> None:
        if max(abs(a - b) for a, b in zip(p, pts[-1])) > 1e-3:
            pts.append(p)

    for it in mission.items:
        c = it.command
        if c == Command.TAKEOFF:
            up = it.alt_m
        elif c in (Command.WAYPOINT, Command.LOITER_TIME):
            n, e, up = (it.lat_deg - home.lat_deg) * mlat, (it.lon_deg - home.lon_deg) * mlon, it.alt_m
        elif c == Command.LAND:
            if it.lat_deg != 0.0 or it.lon_deg != 0.0:
                add((n, e, up))
                n, e = (it.lat_deg - home.lat_deg) * mlat, (it.lon_deg - home.lon_deg) * mlon
            add((n, e, up))
            up = 0.0
        elif c == Command.RETURN_TO_LAUNCH:
            add((n, e, up))
            n = e = 0.0
            add((n, e, up))
            up = 0.0
        else:
            continue
        add((n, e, up))
    return np.array(pts, dtype=float)


def sharpness(points: np.ndarray) -> float:
    """Mean turning angle at the interior vertices of a polyline, divided by pi (in [0, 1]; 0 if none).

    The turn at vertex j is the angle between the leg arriving from j-1 and the leg leaving to j+1:
    the turning angle at each waypoint from the two before it.
    """
    p = np.asarray(points, dtype=float)
    if len(p) < 3:
        return 0.0
    u, v = p[1:-1] - p[:-2], p[2:] - p[1:-1]
    nu, nv = np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1)
    ok = (nu > 1e-9) & (nv > 1e-9)
    if not ok.any():
        return 0.0
    cos = np.sum(u[ok] * v[ok], axis=1) / (nu[ok] * nv[ok])
    return float(np.mean(np.arccos(np.clip(cos, -1.0, 1.0))) / math.pi)


def _turn(a: tuple[float, float, float], b: tuple[float, float, float], c: tuple[float, float, float]) -> float:
    """Turning angle (rad) at b of the path a -> b -> c."""
    u = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    v = (c[0] - b[0], c[1] - b[1], c[2] - b[2])
    nu = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    nv = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if nu <= 1e-9 or nv <= 1e-9:
        return 0.0
    cos = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (nu * nv)
    return math.acos(max(-1.0, min(1.0, cos)))


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    return (a.command == b.command and abs(a.lat_deg - b.lat_deg) <= _POS_TOL_DEG
            and abs(a.lon_deg - b.lon_deg) <= _POS_TOL_DEG and abs(a.alt_m - b.alt_m) <= _TOL_M
            and abs(a.param1 - b.param1) <= 1e-9 and a.param2 == b.param2 and a.param3 == b.param3
            and a.param4 == b.param4)


def _show_item(it: MissionItem) -> str:
    return (f"{it.name} at {it.lat_deg:.7f}, {it.lon_deg:.7f}, {it.alt_m:g} m"
            + (f", param1 {it.param1:g}" if it.param1 else "")
            + (f", params {it.param2:g}/{it.param3:g}/{it.param4:g}" if (it.param2 or it.param3 or it.param4) else ""))
