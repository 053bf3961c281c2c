"""The results store as tidy tables: one row per campaign, evaluation, side, mission item, re-flight, check flight.

Each table is a `Table` (its name, its columns in order with their meaning) and a function that
yields its rows from one open store (harness/campaigns/store.py); `frame(name, stores)` builds the
pandas DataFrame of several stores (a `db` column says which). The column lists here are the
documented ones (docs/data.md names every column; tests/test_export.py checks both). What each
table holds:

* `campaigns`: one row per search campaign (and minimised mission);
* `evaluations`: one row per evaluation (paired run) of a campaign, both sides' key figures, its
  best-so-far within the campaign and the mission's shape (harness/campaigns/features.py);
* `sides`: one row per evaluation and side (a, b): everything the run recorded but its files;
* `items`: one row per evaluation, side-by-side per mission item: the item and the charge each
  autopilot drew on it (RunResult.per_item_mah; a row with item = the number of items and an empty
  command holds what was drawn after the last item event, when anything was);
* `confirmations`, `promotions`: re-flights of a campaign's evaluations (the built-in pair again;
  another pair, the real autopilots);
* `fidelity_studies`, `fidelity_runs`: fidelity studies and their flights (builtin | real pair);
* `checks`, `check_flights`: energy regression checks and their paired flights.

Numbers are floats (NaN where there is none: the Diff of a failed paired run), counts and ids
integers, statuses the words of harness/model.py Status.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from harness.codec import input_to_dict
from harness.model import Command, Evaluation, RunResult, pair_status


@dataclass(frozen=True)
class Column:
    """One documented column: its name, pandas dtype and meaning."""

    name: str
    dtype: str            # "int64", "float64", "string", "bool"
    doc: str


@dataclass(frozen=True)
class Table:
    """One tidy table: its name, what a row is, and its columns in order."""

    name: str
    row: str              # what one row is ("evaluation (paired run) of a campaign")
    columns: tuple[Column, ...]
    rows: Callable[[Any, str], Iterator[dict[str, Any]]]

    @property
    def names(self) -> list[str]:
        """The column names, in order."""
        return [c.name for c in self.columns]


def _c(name: str, dtype: str, doc: str) -> Column:
    return Column(name, dtype, doc)


def _side_cols(suffix: str, who: str) -> tuple[Column, ...]:
    return (_c(f"status_{suffix}", "string", f"{who}'s run status"),
            _c(f"consumed_mah_{suffix}", "float64", f"{who}'s consumed charge (mAh)"),
            _c(f"flight_time_s_{suffix}", "float64", f"{who}'s flight time (motors on, s)"),
            _c(f"distance_m_{suffix}", "float64", f"{who}'s distance flown (m)"))


_DB = _c("db", "string", "the results store (absolute path)")
_CAMPAIGN = (_DB, _c("campaign_id", "int64", "the campaign's id in its store"),
             _c("campaign", "string", "the campaign's name"), _c("algorithm", "string", "its search algorithm"),
             _c("seed", "int64", "its search seed"))


def _finite(x: float | None) -> float:
    return float(x) if x is not None else math.nan


def _sides(ev: Evaluation) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in ("a", "b"):
        r: RunResult = getattr(ev, s)
        out.update({f"status_{s}": r.status.value, f"consumed_mah_{s}": float(r.consumed_mah),
                    f"flight_time_s_{s}": float(r.flight_time_s), f"distance_m_{s}": float(r.distance_m)})
    return out


def _campaign_key(c) -> dict[str, Any]:
    return {"campaign_id": c.id, "campaign": c.name, "algorithm": c.algorithm, "seed": int(c.seed)}


# -- campaigns -----------------------------------------------------------------------------------
CAMPAIGNS = (*_CAMPAIGN, _c("scenario", "string", "the scenario's name"),
             _c("status", "string", "running, done, interrupted or failed"),
             _c("created", "string", "when it was created (ISO 8601, UTC)"),
             _c("iterations", "int64", "the evaluations it was asked for (0: not recorded)"),
             _c("batch", "int64", "proposals per ask (its workers; 0: not recorded)"),
             _c("evaluations", "int64", "evaluations stored"),
             _c("params", "string", "the algorithm's parameters (JSON object)"))


def _campaign_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for c in store.campaigns():
        p = c.params
        yield {"db": db, **_campaign_key(c), "scenario": str(p.get("scenario", "") or ""), "status": c.status,
               "created": c.created, "iterations": int(p.get("iterations", 0) or 0),
               "batch": int(p.get("batch", 0) or 0), "evaluations": store.count(c.id),
               "params": json.dumps(p.get("algorithm_params", {}), sort_keys=True)}


# -- evaluations ---------------------------------------------------------------------------------
def _feature_cols() -> tuple[Column, ...]:
    from harness.campaigns.features import NAMES

    docs = {"path_m": "the mission's horizontal path length (m)", "climb_m": "the path's climbs, summed (m)",
            "descent_m": "the path's descents, summed (m)", "hold_s": "WAYPOINT holds and LOITER_TIME times, summed (s)",
            "loiters": "LOITER_TIME items", "waypoints": "WAYPOINT items",
            "sharpness": "mean turning angle of the path / 180 deg (AR's sharpness)",
            "land_alt_m": "the altitude the vehicle lands from (m)", "max_alt_m": "the path's highest point (m)",
            "mean_alt_m": "the mean altitude of the path's airborne points (m)"}
    ints = {"loiters", "waypoints"}
    return tuple(_c(n, "int64" if n in ints else "float64", docs[n]) for n in NAMES)


EVALUATIONS = (*_CAMPAIGN, _c("idx", "int64", "the evaluation's index in its campaign (0, 1, ...)"),
               _c("diff", "float64", "Diff = |A - B| / min(A, B) (NaN unless both runs ended ok)"),
               _c("best_so_far", "float64", "the campaign's largest finite Diff among evaluations 0..idx (NaN before the first)"),
               _c("pair_status", "string", "ok, or the first failing side's status"),
               *_side_cols("a", "A"), *_side_cols("b", "B"),
               _c("controller_a", "string", "A's SPEC"), _c("controller_b", "string", "B's SPEC"),
               _c("items", "int64", "mission items"),
               _c("wind_direction_deg", "float64", "wind from (deg)"), _c("wind_speed_mps", "float64", "wind speed (m/s)"),
               _c("gust_speed_mps", "float64", "gust speed (m/s; 0: no gust)"),
               *_feature_cols(),
               _c("sim_seed", "int64", "the simulation seed it was flown with"),
               _c("wall_s", "float64", "wall seconds the paired run took"),
               _c("created", "string", "when it was stored (ISO 8601, UTC)"),
               _c("input", "string", "the input (JSON, harness.codec form: mission items and wind)"))


def _home_of(camp, evaluation) -> Any:
    """The campaign's home (from its scenario text), else the first TAKEOFF's position."""
    from aircraft.geo import Home

    try:
        from harness.config import load_scenario_text

        if camp.scenario_yaml.strip():
            return load_scenario_text(camp.scenario_yaml, f"campaign {camp.name}").home
    except Exception:                        # a scenario that no longer parses: the mission still has a shape
        pass
    for it in evaluation.input.mission.items:
        if it.command == Command.TAKEOFF:
            return Home(it.lat_deg, it.lon_deg, 0.0)
    return Home(0.0, 0.0, 0.0)


def _evaluation_rows(store, db: str) -> Iterator[dict[str, Any]]:
    from harness.campaigns.features import mission_features

    for c in store.campaigns():
        best = -math.inf
        home = None
        for se in store.iter_evaluations(c.id):
            ev = se.evaluation
            if home is None:
                home = _home_of(c, ev)
            d = se.diff
            if d is not None and math.isfinite(d) and d > best:
                best = d
            w = ev.input.wind
            yield {"db": db, **_campaign_key(c), "idx": se.idx, "diff": _finite(d),
                   "best_so_far": best if best > -math.inf else math.nan, "pair_status": pair_status(ev),
                   **_sides(ev), "controller_a": ev.a.controller, "controller_b": ev.b.controller,
                   "items": len(ev.input.mission), "wind_direction_deg": float(w.direction_deg),
                   "wind_speed_mps": float(w.speed_mps),
                   "gust_speed_mps": float(w.gust.speed_mps) if w.gust is not None else 0.0,
                   **mission_features(ev.input.mission, home).as_dict(),
                   "sim_seed": int(ev.seed), "wall_s": float(se.wall_s), "created": se.created,
                   "input": json.dumps(input_to_dict(ev.input))}


# -- sides ---------------------------------------------------------------------------------------
SIDES = (*_CAMPAIGN, _c("idx", "int64", "the evaluation's index"), _c("side", "string", "a or b"),
         _c("controller", "string", "the side's SPEC"), _c("status", "string", "the run's status"),
         _c("reason", "string", "why it ended so (empty for ok)"),
         _c("consumed_mah", "float64", "charge consumed over the flight window (mAh)"),
         _c("pack_pct", "float64", "consumed, % of the pack"),
         _c("flight_time_s", "float64", "motors-on time between arming and disarming (s)"),
         _c("distance_m", "float64", "distance flown (m)"), _c("mean_current_a", "float64", "mean current (A)"),
         _c("peak_current_a", "float64", "peak current (A)"),
         _c("samples", "int64", "SERVO_OUTPUT_RAW samples integrated"),
         _c("sample_gaps", "int64", "gaps in them"), _c("sim_time_s", "float64", "simulation time of the run (s)"),
         _c("wall_s", "float64", "wall seconds of the run"),
         _c("armed_sim_s", "float64", "the vehicle clock when the flight window opened (s; NaN: not recorded)"),
         _c("log_dir", "string", "the run's files (relative to the store's folder when inside it)"))


def _side_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for c in store.campaigns():
        for se in store.iter_evaluations(c.id):
            for s in ("a", "b"):
                r: RunResult = getattr(se.evaluation, s)
                yield {"db": db, **_campaign_key(c), "idx": se.idx, "side": s, "controller": r.controller,
                       "status": r.status.value, "reason": r.reason, "consumed_mah": float(r.consumed_mah),
                       "pack_pct": float(r.pack_pct), "flight_time_s": float(r.flight_time_s),
                       "distance_m": float(r.distance_m), "mean_current_a": float(r.mean_current_a),
                       "peak_current_a": float(r.peak_current_a), "samples": int(r.samples),
                       "sample_gaps": int(r.sample_gaps), "sim_time_s": float(r.sim_time_s),
                       "wall_s": float(r.wall_s), "armed_sim_s": _finite(r.armed_sim_s),
                       "log_dir": se.log_dir_a if s == "a" else se.log_dir_b}


# -- items ---------------------------------------------------------------------------------------
ITEMS = (*_CAMPAIGN, _c("idx", "int64", "the evaluation's index"),
         _c("item", "int64", "the mission item (0 = TAKEOFF); the number of items: after the last item event"),
         _c("command", "string", "TAKEOFF, WAYPOINT, LOITER_TIME, LAND, ... (empty: after the last item)"),
         _c("lat_deg", "float64", "the item's latitude (deg; NaN after the last item)"),
         _c("lon_deg", "float64", "its longitude (deg)"), _c("alt_m", "float64", "its altitude above home (m)"),
         _c("param1", "float64", "its hold or loiter time (s)"),
         _c("mah_a", "float64", "charge A drew from the previous item event to this item's (mAh; NaN: none recorded)"),
         _c("mah_b", "float64", "the same for B (mAh)"), _c("diff_mah", "float64", "mah_b - mah_a"),
         _c("pair_status", "string", "the evaluation's pair status"))


def _item_rows(store, db: str) -> Iterator[dict[str, Any]]:
    nan = math.nan
    for c in store.campaigns():
        for se in store.iter_evaluations(c.id):
            ev = se.evaluation
            items = ev.input.mission.items
            a, b = ev.a.per_item_mah, ev.b.per_item_mah
            ps = pair_status(ev)
            for i in range(max(len(items), len(a), len(b))):
                it = items[i] if i < len(items) else None
                am = float(a[i]) if i < len(a) else nan
                bm = float(b[i]) if i < len(b) else nan
                yield {"db": db, **_campaign_key(c), "idx": se.idx, "item": i, "command": it.name if it else "",
                       "lat_deg": it.lat_deg if it else nan, "lon_deg": it.lon_deg if it else nan,
                       "alt_m": it.alt_m if it else nan, "param1": it.param1 if it else nan,
                       "mah_a": am, "mah_b": bm, "diff_mah": bm - am, "pair_status": ps}


# -- confirmations and promotions --------------------------------------------------------------
CONFIRMATIONS = (*_CAMPAIGN, _c("idx", "int64", "the evaluation flown again"), _c("repeat", "int64", "0, 1, ..."),
                 _c("search_diff", "float64", "the evaluation's Diff in the search"),
                 _c("diff", "float64", "the re-flight's Diff (NaN unless both runs ended ok)"),
                 _c("pair_status", "string", "ok, or the first failing side's status"),
                 *_side_cols("a", "A"), *_side_cols("b", "B"),
                 _c("wall_s", "float64", "wall seconds"), _c("created", "string", "when it was stored"))


def _search_diffs(store, campaign_id: int, idxs: set[int]) -> dict[int, float]:
    """The search's Diff of these evaluations of a campaign (NaN for one not stored or without a Diff)."""
    out = {}
    for i in sorted(idxs):
        se = store.evaluation(campaign_id, i)
        out[i] = _finite(se.diff) if se is not None else math.nan
    return out


def _confirmation_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for c in store.campaigns():
        rows = store.confirmations(c.id)
        if not rows:
            continue
        sd = _search_diffs(store, c.id, {r.idx for r in rows})
        for r in rows:
            yield {"db": db, **_campaign_key(c), "idx": r.idx, "repeat": r.repeat,
                   "search_diff": sd.get(r.idx, math.nan), "diff": _finite(r.diff),
                   "pair_status": pair_status(r.evaluation), **_sides(r.evaluation), "wall_s": r.wall_s,
                   "created": r.created}


PROMOTIONS = (*_CAMPAIGN, _c("idx", "int64", "the evaluation promoted"),
              _c("spec_a", "string", "the pair it was flown on: A"), _c("spec_b", "string", "and B"),
              _c("repeat", "int64", "0, 1, ..."), _c("search_diff", "float64", "its Diff in the search (the built-in pair)"),
              _c("diff", "float64", "the Diff on that pair (NaN unless both runs ended ok)"),
              _c("pair_status", "string", "ok, or the first failing side's status"),
              *_side_cols("a", "A"), *_side_cols("b", "B"),
              _c("wall_s", "float64", "wall seconds"), _c("created", "string", "when it was stored"))


def _promotion_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for c in store.campaigns():
        rows = store.promotions(c.id)
        if not rows:
            continue
        sd = _search_diffs(store, c.id, {r.idx for r in rows})
        for r in rows:
            yield {"db": db, **_campaign_key(c), "idx": r.idx, "spec_a": r.spec_a, "spec_b": r.spec_b,
                   "repeat": r.repeat, "search_diff": sd.get(r.idx, math.nan), "diff": _finite(r.diff),
                   "pair_status": pair_status(r.evaluation), **_sides(r.evaluation), "wall_s": r.wall_s,
                   "created": r.created}


# -- fidelity ------------------------------------------------------------------------------------
FIDELITY_STUDIES = (_DB, _c("study_id", "int64", "the study's id in its store"), _c("study", "string", "its name"),
                    _c("builtin_a", "string", "the built-in pair: A"), _c("builtin_b", "string", "B"),
                    _c("real_a", "string", "the real pair: A"), _c("real_b", "string", "B"),
                    _c("inputs", "int64", "inputs it flies"), _c("status", "string", "running, done, ..."),
                    _c("created", "string", "when it was created"))


def _study_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for st in store.studies():
        yield {"db": db, "study_id": st.id, "study": st.name, "builtin_a": st.builtin_a, "builtin_b": st.builtin_b,
               "real_a": st.real_a, "real_b": st.real_b, "inputs": len(store.study_inputs(st.id)),
               "status": st.status, "created": st.created}


FIDELITY_RUNS = (_DB, _c("study_id", "int64", "the study's id"), _c("study", "string", "its name"),
                 _c("idx", "int64", "the input's index in the study"), _c("key", "string", "the input's stable key"),
                 _c("label", "string", "its label"), _c("pair", "string", "builtin or real"),
                 _c("repeat", "int64", "0, 1, ..."), _c("diff", "float64", "the flight's Diff (NaN unless both ok)"),
                 _c("pair_status", "string", "ok, or the first failing side's status"),
                 *_side_cols("a", "A"), *_side_cols("b", "B"),
                 _c("wall_s", "float64", "wall seconds"), _c("created", "string", "when it was stored"))


def _fidelity_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for st in store.studies():
        inputs = {fi.idx: fi for fi in store.study_inputs(st.id)}
        for r in store.fidelity_runs(st.id):
            fi = inputs.get(r.idx)
            ev = Evaluation(fi.input if fi else None, r.a, r.b)
            yield {"db": db, "study_id": st.id, "study": st.name, "idx": r.idx, "key": fi.key if fi else "",
                   "label": fi.label if fi else "", "pair": r.pair, "repeat": r.repeat, "diff": _finite(r.diff),
                   "pair_status": pair_status(ev), **_sides(ev), "wall_s": r.wall_s, "created": r.created}


# -- checks --------------------------------------------------------------------------------------
CHECKS = (_DB, _c("check_id", "int64", "the check's id in its store"), _c("check", "string", "its name"),
          _c("suite", "string", "the suite's name"), _c("suite_path", "string", "the file it was read from"),
          _c("baseline", "string", "the baseline SPEC (A)"), _c("candidate", "string", "the candidate SPEC (B)"),
          _c("entries", "int64", "the suite's entries"), _c("status", "string", "running, done, ..."),
          _c("created", "string", "when it was created"), _c("params", "string", "its settings (JSON object)"))


def _check_rows(store, db: str) -> Iterator[dict[str, Any]]:
    for ck in store.checks():
        yield {"db": db, "check_id": ck.id, "check": ck.name, "suite": ck.suite, "suite_path": ck.suite_path,
               "baseline": ck.baseline, "candidate": ck.candidate, "entries": len(ck.entries), "status": ck.status,
               "created": ck.created, "params": json.dumps(ck.params, sort_keys=True)}


CHECK_FLIGHTS = (_DB, _c("check_id", "int64", "the check's id"), _c("check", "string", "its name"),
                 _c("entry", "int64", "the entry's index in the suite"), _c("entry_name", "string", "its name"),
                 _c("role", "string", "check (A baseline, B candidate) or null (the baseline on both sides)"),
                 _c("repeat", "int64", "0, 1, ..."), *_side_cols("a", "A (the baseline)"),
                 *_side_cols("b", "B (the candidate, or the baseline again)"),
                 _c("change_pct", "float64", "100 (B / A - 1) of the consumed charge (NaN unless both ok)"),
                 _c("wall_s", "float64", "wall seconds"), _c("created", "string", "when it was stored"))


def _check_flight_rows(store, db: str) -> Iterator[dict[str, Any]]:
    from harness.model import Status

    for ck in store.checks():
        for r in store.check_flights(ck.id):
            ev = r.evaluation
            ok = ev.a.status is Status.OK and ev.b.status is Status.OK and ev.a.consumed_mah > 0
            name = ck.entries[r.entry].get("name", "") if r.entry < len(ck.entries) else ""
            yield {"db": db, "check_id": ck.id, "check": ck.name, "entry": r.entry, "entry_name": str(name),
                   "role": r.role, "repeat": r.repeat, **_sides(ev),
                   "change_pct": 100.0 * (ev.b.consumed_mah / ev.a.consumed_mah - 1.0) if ok else math.nan,
                   "wall_s": r.wall_s, "created": r.created}


TABLES: dict[str, Table] = {t.name: t for t in (
    Table("campaigns", "search campaign (or minimised mission)", CAMPAIGNS, _campaign_rows),
    Table("evaluations", "evaluation (paired run) of a campaign", EVALUATIONS, _evaluation_rows),
    Table("sides", "side (a, b) of an evaluation", SIDES, _side_rows),
    Table("items", "mission item of an evaluation, with both sides' charge on it", ITEMS, _item_rows),
    Table("confirmations", "re-flight of a campaign's evaluation on its own pair", CONFIRMATIONS, _confirmation_rows),
    Table("promotions", "flight of a campaign's evaluation on another pair (the real autopilots)", PROMOTIONS,
          _promotion_rows),
    Table("fidelity_studies", "fidelity study", FIDELITY_STUDIES, _study_rows),
    Table("fidelity_runs", "flight of a fidelity study's input on one pair", FIDELITY_RUNS, _fidelity_rows),
    Table("checks", "energy regression check", CHECKS, _check_rows),
    Table("check_flights", "paired flight of a check", CHECK_FLIGHTS, _check_flight_rows),
)}


def table(name: str) -> Table:
    """The table of this name (KeyError naming the known ones)."""
    if name not in TABLES:
        raise KeyError(f"unknown table {name!r} (known: {', '.join(TABLES)})")
    return TABLES[name]


def frame(name: str, stores: Sequence[tuple[Any, str]]):
    """The DataFrame of table `name` over open stores given as (Store, db label) pairs, columns as documented."""
    import pandas as pd

    t = table(name)
    rows = [r for store, db in stores for r in t.rows(store, db)]
    df = pd.DataFrame.from_records(rows, columns=t.names)
    return df.astype({c.name: c.dtype for c in t.columns})


def db_label(path: str | Path) -> str:
    """How a store is named in the tables' `db` column: its absolute path."""
    return str(Path(path).absolute())
