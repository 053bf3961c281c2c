"""Each mission item as the leg that ends at it, in numbers, for many candidate vectors at once (the `surrogate` search).

The charge an autopilot draws on mission item i (RunResult.per_item_mah: from the previous item's
MISSION_ITEM_REACHED to this one's) is mostly what it takes to fly the leg that ends at item i and
to hold where the leg before ended. `legs(space, X)` decodes the candidate vectors X (N x d) into
a `Legs` table of N x S slots (S = the space's slots; a slot past the mission's end is not an item),
and `features(legs)` gives per slot the numbers a per-item energy model is fitted on:

* the item's command and the previous one's, one-hot (TAKEOFF, WAYPOINT, LOITER_TIME, LAND, RTL);
* the leg: horizontal length d and sqrt(d), climb and descent and their square roots, the end
  altitude and the start altitude, this item's hold (param1 of a WAYPOINT or LOITER_TIME) and the
  previous one's, the next leg's horizontal length and its square root, the cosines of the turns
  at the leg's start and at its end (1: straight on, -1: straight back; 1 where there is no turn),
  and the environment genes of the space (wind, gust), when it searches them;
* every product of two of those leg numbers (a quadratic model, still linear in its weights).

Fixed grammars (paper.yaml) are decoded with numpy, straight from the genes; state-machine
grammars one vector at a time through InputSpace.walk (the same items: tests/test_surrogate.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.campaigns.space import InputSpace
from harness.model import Command, Input

COMMANDS = ("TAKEOFF", "WAYPOINT", "LOITER_TIME", "LAND", "RTL")
_CODE = {int(Command.TAKEOFF): 0, int(Command.WAYPOINT): 1, int(Command.LOITER_TIME): 2, int(Command.LAND): 3,
         int(Command.RETURN_TO_LAUNCH): 4}
NONE = -1                       # a slot without an item (past the mission's end)
BASE = ("d", "sqrt_d", "up", "down", "sqrt_up", "sqrt_down", "alt", "alt_before", "hold", "hold_before",
        "d_next", "sqrt_d_next", "cos_turn_start", "cos_turn_end")


@dataclass(frozen=True)
class Legs:
    """N candidates x S slots: each item's command code (NONE past the end), end point (north, east, up m), hold."""

    cmd: np.ndarray          # (N, S) int, index into COMMANDS or NONE
    north: np.ndarray        # (N, S) float, where the vehicle is when the item is done (m from home)
    east: np.ndarray
    up: np.ndarray
    hold: np.ndarray         # (N, S) float, s
    env: np.ndarray          # (N, E) the environment genes (wind, gust), E = 0 without

    @property
    def items(self) -> np.ndarray:
        """(N, S) bool: which slots hold a mission item."""
        return self.cmd != NONE


def _fixed(space: InputSpace, X: np.ndarray) -> Legs:
    """Legs of a fixed grammar's vectors, decoded with numpy (InputSpace.step's rules, one slot at a time)."""
    n, s = len(X), space.slots
    cmd = np.full((n, s), NONE, dtype=int)
    north, east, up, hold = (np.zeros((n, s)) for _ in range(4))
    pn, pe, pu = np.zeros(n), np.zeros(n), np.zeros(n)
    lat0, lon0 = space.home.lat_deg, space.home.lon_deg
    for i in range(s):
        choices = space.slot_choices[i]
        gi = space._slot_genes[i]
        if "cmd" in gi:
            k = np.minimum((X[:, gi["cmd"]] * len(choices)).astype(int), len(choices) - 1)
        else:
            k = np.zeros(n, dtype=int)

        def val(f: str) -> np.ndarray:
            g = space.genes[gi[f]]
            return np.clip(g.lo + X[:, gi[f]] * (g.hi - g.lo), g.lo, g.hi)

        for j, name in enumerate(choices):
            m = k == j
            if not m.any():
                continue
            if name == "TAKEOFF":
                pu = np.where(m, val("alt"), pu)
                cmd[m, i] = 0
            elif name in ("WAYPOINT", "LOITER_TIME"):
                pn = np.where(m, (val("lat") - lat0) * space._m_per_deg_lat, pn)
                pe = np.where(m, (val("lon") - lon0) * space._m_per_deg_lon, pe)
                pu = np.where(m, val("alt"), pu)
                hold[m, i] = val("delay")[m]
                cmd[m, i] = COMMANDS.index(name)
            elif name == "HOVER":
                hold[m, i] = val("delay")[m]
                cmd[m, i] = 1
            elif name == "LAND":
                pu = np.where(m, 0.0, pu)
                cmd[m, i] = 3
            elif name == "RTL":
                pn, pe, pu = np.where(m, 0.0, pn), np.where(m, 0.0, pe), np.where(m, 0.0, pu)
                cmd[m, i] = 4
        north[:, i], east[:, i], up[:, i] = pn, pe, pu
    return Legs(cmd, north, east, up, hold, _env(space, X))


def _env(space: InputSpace, X: np.ndarray) -> np.ndarray:
    cols = space._block_cols[space.env_block] if space.blocks > space.slots else np.zeros(0, dtype=int)
    return X[:, cols] if len(cols) else np.zeros((len(X), 0))


def of_inputs(space: InputSpace, inputs: list[Input]) -> Legs:
    """Legs of inputs (each item's end point from the mission itself: works for any grammar)."""
    n, s = len(inputs), space.slots
    cmd = np.full((n, s), NONE, dtype=int)
    north, east, up, hold = (np.zeros((n, s)) for _ in range(4))
    lat0, lon0 = space.home.lat_deg, space.home.lon_deg
    X = np.array([space.encode(inp) for inp in inputs]) if inputs else np.zeros((0, space.dim))
    for r, inp in enumerate(inputs):
        pn = pe = pu = 0.0
        for i, it in enumerate(inp.mission.items[:s]):
            c = int(it.command)
            if c == Command.TAKEOFF:
                pu = it.alt_m
            elif c in (Command.WAYPOINT, Command.LOITER_TIME):
                pn, pe, pu = (it.lat_deg - lat0) * space._m_per_deg_lat, (it.lon_deg - lon0) * space._m_per_deg_lon, it.alt_m
                hold[r, i] = it.param1
            elif c == Command.LAND:
                pu = 0.0
            elif c == Command.RETURN_TO_LAUNCH:
                pn = pe = pu = 0.0
            cmd[r, i] = _CODE.get(c, 1)
            north[r, i], east[r, i], up[r, i] = pn, pe, pu
    return Legs(cmd, north, east, up, hold, _env(space, X))


def legs(space: InputSpace, X: np.ndarray) -> Legs:
    """The legs of candidate vectors X (N x d): numpy for a fixed grammar, else each vector decoded."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if space.fixed:
        return _fixed(space, X)
    return of_inputs(space, [space.decode(x) for x in X])


def _cos(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    na, nb = np.hypot(ax, ay), np.hypot(bx, by)
    ok = (na > 1e-3) & (nb > 1e-3)
    out = np.ones_like(na)
    out[ok] = (ax[ok] * bx[ok] + ay[ok] * by[ok]) / (na[ok] * nb[ok])
    return out


def features(lg: Legs) -> np.ndarray:
    """(N, S, F) per slot: command one-hots, the leg numbers and their pairwise products (module docstring);
    zero for a slot without an item."""
    n, s = lg.cmd.shape
    pad = lambda a, v=0.0: np.concatenate([np.full((n, 1), v), a], axis=1)   # noqa: E731 (the start: home, ground)
    pn, pe, pu = pad(lg.north), pad(lg.east), pad(lg.up)
    dn, de = np.diff(pn, axis=1), np.diff(pe, axis=1)
    dz = np.diff(pu, axis=1)
    d = np.hypot(dn, de)
    nxt_n = np.concatenate([dn[:, 1:], np.zeros((n, 1))], axis=1)
    nxt_e = np.concatenate([de[:, 1:], np.zeros((n, 1))], axis=1)
    prv_n = np.concatenate([np.zeros((n, 1)), dn[:, :-1]], axis=1)
    prv_e = np.concatenate([np.zeros((n, 1)), de[:, :-1]], axis=1)
    items = lg.items
    nxt_item = np.concatenate([items[:, 1:], np.zeros((n, 1), dtype=bool)], axis=1)
    d_next = np.where(nxt_item, np.hypot(nxt_n, nxt_e), 0.0)
    hold_before = np.concatenate([np.zeros((n, 1)), lg.hold[:, :-1]], axis=1)
    base = np.stack([d, np.sqrt(d), np.maximum(dz, 0.0), np.maximum(-dz, 0.0), np.sqrt(np.maximum(dz, 0.0)),
                     np.sqrt(np.maximum(-dz, 0.0)), pu[:, 1:], pu[:, :-1], lg.hold, hold_before, d_next,
                     np.sqrt(d_next), _cos(prv_n, prv_e, dn, de), np.where(nxt_item, _cos(dn, de, nxt_n, nxt_e), 1.0)],
                    axis=2)
    if lg.env.shape[1]:
        base = np.concatenate([base, np.repeat(lg.env[:, None, :], s, axis=1)], axis=2)
    k = base.shape[2]
    iu = np.triu_indices(k)
    quad = base[:, :, iu[0]] * base[:, :, iu[1]]
    onehot = np.zeros((n, s, 2 * len(COMMANDS)))
    prev = np.concatenate([np.full((n, 1), NONE), lg.cmd[:, :-1]], axis=1)
    rows, cols = np.nonzero(items)
    onehot[rows, cols, lg.cmd[rows, cols]] = 1.0
    has_prev = prev[rows, cols] != NONE
    onehot[rows[has_prev], cols[has_prev], len(COMMANDS) + prev[rows, cols][has_prev]] = 1.0
    out = np.concatenate([onehot, base, quad], axis=2)
    out[~items] = 0.0
    return out


def feature_count(space: InputSpace) -> int:
    """F of `features` for this space."""
    k = len(BASE) + (space.dim - sum(len(space._block_cols[b]) for b in range(space.slots)))
    return 2 * len(COMMANDS) + k + k * (k + 1) // 2
