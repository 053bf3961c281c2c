"""The results store: campaigns and their evaluations in SQLite (WAL), one transaction per evaluation.

Layout on disk, for a store at `results.db`:

* `results.db` (+ `-wal`, `-shm` while open): the tables below;
* `results.db.runs/<campaign id>/<idx>/{a,b}/`: each run's telemetry (.tlog) and compact trace
  (.npz), see `run_dir`.

Exactly-once resume: an evaluation is stored with `add_evaluation` in a single transaction, and
`(campaign_id, idx)` is UNIQUE. Adding an index that is already stored raises
`DuplicateEvaluation` (it never overwrites and never stores twice), so a resumed campaign that
starts from `next_index` / skips `done_indices` neither loses nor repeats work; a process killed
at any point leaves every committed evaluation intact.

Schema versions: the `meta` table holds `schema_version`. A store written by a newer cpsdiff is
refused with a clear error instead of being misread.

Confirmation flights (harness/campaigns/confirm.py): the `confirmations` table holds re-flights of a
campaign's best evaluations, one row per (campaign, evaluation idx, repeat), UNIQUE like the
evaluations. It is additive: created by `CREATE TABLE IF NOT EXISTS` when any store is opened,
so stores written before it get it on first open (schema_version stays 1; an older cpsdiff just
does not see the table). Their files go in `<db>.runs/<campaign id>/confirm/<idx>/<repeat>/{a,b}/`.

Fidelity studies (harness/campaigns/fidelity.py) and promotions (harness/campaigns/promote.py) are additive the same
way (`_ADDITIVE`: every table created IF NOT EXISTS on open, inside one transaction, so a store of
any earlier cpsdiff gains them and loses nothing; schema_version stays 1):

* `fidelity_studies`: one row per study (name, the scenario text whose controllers are the
  built-in pair, the real pair's SPECs); `fidelity_inputs`: the inputs it flies, each with a stable
  key (so a resumed study with more inputs adds only those) and the scenario text it is flown with;
  `fidelity_runs`: one row per (input, pair 'builtin' | 'real', repeat) with both sides' results and
  their phase split, UNIQUE so nothing is flown or stored twice. Files:
  `<db>.runs/fidelity/<study id>/<idx>/<pair>/<repeat>/{a,b}/`;
* `promotions`: a campaign's best evaluations re-flown on another pair (the real autopilots), one
  row per (campaign, evaluation idx, pair SPECs, repeat). Files:
  `<db>.runs/<campaign id>/promote/<pair tag>/<idx>/<repeat>/{a,b}/`;
* `checks` (harness/campaigns/check.py): one row per energy regression check (the suite's name and
  file, its entries with their inputs and the scenario text each is flown with, the baseline and
  candidate SPECs, the settings); `check_flights`: one row per (check, entry, role, repeat), role
  'check' (A the baseline, B the candidate) or 'null' (the baseline against itself, --calibrate),
  UNIQUE so a resumed check flies only what is missing. Files:
  `<db>.runs/check/<check id>/<entry>/<role>/<repeat>/{a,b}/`.

Additive tables need no schema_version bump: an older cpsdiff opens the store and does not see
them, and nothing it reads changed.
"""
from __future__ import annotations

import json
import os
import sqlite3
from dataclasses import dataclass
from datetime import datetime, timezone
from os import PathLike
from pathlib import Path
from typing import Any, Iterator

from harness.codec import input_from_dict, input_to_dict
from harness.errors import InputError, disk_full, path_problem
from harness.model import Evaluation, Input, RunResult

SCHEMA_VERSION = 1
SIDES = ("a", "b")

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE campaigns (
    id        INTEGER PRIMARY KEY,
    name      TEXT NOT NULL UNIQUE,
    scenario  TEXT NOT NULL,          -- the scenario YAML text the campaign ran with
    algorithm TEXT NOT NULL,
    seed      TEXT NOT NULL,          -- decimal: seeds may exceed SQLite's 64-bit integers
    params    TEXT NOT NULL,          -- JSON object
    created   TEXT NOT NULL,          -- ISO 8601 UTC
    status    TEXT NOT NULL
);
CREATE TABLE evaluations (
    id          INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    idx         INTEGER NOT NULL CHECK (idx >= 0),   -- 0..N-1, the campaign's order
    input       TEXT NOT NULL,        -- JSON, harness.codec.input_to_dict
    seed        TEXT NOT NULL,
    a           TEXT NOT NULL,        -- JSON, RunResult.to_dict
    b           TEXT NOT NULL,
    status_a    TEXT NOT NULL,
    status_b    TEXT NOT NULL,
    diff        REAL,                 -- NULL unless both runs are ok
    wall_s      REAL NOT NULL,
    log_dir_a   TEXT NOT NULL DEFAULT '',  -- relative to the db's folder when inside it
    log_dir_b   TEXT NOT NULL DEFAULT '',
    created     TEXT NOT NULL,
    UNIQUE (campaign_id, idx)
);
CREATE INDEX evaluations_by_diff ON evaluations (campaign_id, diff);
"""

# Additive (no schema_version bump): re-flights of a campaign's best evaluations (harness/campaigns/confirm.py).
_CONFIRMATIONS = """
CREATE TABLE IF NOT EXISTS confirmations (
    id          INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    idx         INTEGER NOT NULL,     -- the evaluation (of that campaign) flown again
    repeat      INTEGER NOT NULL CHECK (repeat >= 0),
    input       TEXT NOT NULL,        -- JSON, harness.codec.input_to_dict (the evaluation's input)
    seed        TEXT NOT NULL,
    a           TEXT NOT NULL,        -- JSON, RunResult.to_dict
    b           TEXT NOT NULL,
    status_a    TEXT NOT NULL,
    status_b    TEXT NOT NULL,
    diff        REAL,                 -- NULL unless both runs are ok
    wall_s      REAL NOT NULL,
    log_dir_a   TEXT NOT NULL DEFAULT '',
    log_dir_b   TEXT NOT NULL DEFAULT '',
    created     TEXT NOT NULL,
    UNIQUE (campaign_id, idx, repeat)
)
"""


# Additive too: fidelity studies (harness/campaigns/fidelity.py).
_FIDELITY = ("""
CREATE TABLE IF NOT EXISTS fidelity_studies (
    id        INTEGER PRIMARY KEY,
    name      TEXT NOT NULL UNIQUE,
    scenario  TEXT NOT NULL,          -- the scenario YAML text whose controllers are the built-in pair
    builtin_a TEXT NOT NULL,
    builtin_b TEXT NOT NULL,
    real_a    TEXT NOT NULL,
    real_b    TEXT NOT NULL,
    params    TEXT NOT NULL,          -- JSON object (where the inputs came from)
    created   TEXT NOT NULL,
    status    TEXT NOT NULL
)""", """
CREATE TABLE IF NOT EXISTS fidelity_inputs (
    id        INTEGER PRIMARY KEY,
    study_id  INTEGER NOT NULL REFERENCES fidelity_studies(id),
    idx       INTEGER NOT NULL CHECK (idx >= 0),
    key       TEXT NOT NULL,          -- stable name of the input (mission:..., sample:..., eval:...)
    label     TEXT NOT NULL,
    input     TEXT NOT NULL,          -- JSON, harness.codec.input_to_dict
    setup     TEXT NOT NULL,          -- the scenario YAML text it is flown with (home, budgets, fence, seed)
    created   TEXT NOT NULL,
    UNIQUE (study_id, idx),
    UNIQUE (study_id, key)
)""", """
CREATE TABLE IF NOT EXISTS fidelity_runs (
    id          INTEGER PRIMARY KEY,
    study_id    INTEGER NOT NULL REFERENCES fidelity_studies(id),
    idx         INTEGER NOT NULL,     -- the input (fidelity_inputs.idx)
    pair        TEXT NOT NULL CHECK (pair IN ('builtin', 'real')),
    repeat      INTEGER NOT NULL CHECK (repeat >= 0),
    seed        TEXT NOT NULL,
    a           TEXT NOT NULL,        -- JSON, RunResult.to_dict
    b           TEXT NOT NULL,
    status_a    TEXT NOT NULL,
    status_b    TEXT NOT NULL,
    diff        REAL,
    wall_s      REAL NOT NULL,
    log_dir_a   TEXT NOT NULL DEFAULT '',
    log_dir_b   TEXT NOT NULL DEFAULT '',
    phases      TEXT NOT NULL DEFAULT '{}',   -- JSON {a: RunPhases, b: RunPhases} (harness/campaigns/phases.py), ok runs
    created     TEXT NOT NULL,
    UNIQUE (study_id, idx, pair, repeat)
)""")

# Additive too: a campaign's best evaluations re-flown on another pair (harness/campaigns/promote.py).
_PROMOTIONS = """
CREATE TABLE IF NOT EXISTS promotions (
    id          INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    idx         INTEGER NOT NULL,     -- the evaluation (of that campaign) promoted
    spec_a      TEXT NOT NULL,        -- the pair it is flown on
    spec_b      TEXT NOT NULL,
    repeat      INTEGER NOT NULL CHECK (repeat >= 0),
    input       TEXT NOT NULL,
    seed        TEXT NOT NULL,
    a           TEXT NOT NULL,
    b           TEXT NOT NULL,
    status_a    TEXT NOT NULL,
    status_b    TEXT NOT NULL,
    diff        REAL,
    wall_s      REAL NOT NULL,
    log_dir_a   TEXT NOT NULL DEFAULT '',
    log_dir_b   TEXT NOT NULL DEFAULT '',
    created     TEXT NOT NULL,
    UNIQUE (campaign_id, idx, spec_a, spec_b, repeat)
)
"""

# Additive too: energy regression checks (harness/campaigns/check.py).
_CHECKS = ("""
CREATE TABLE IF NOT EXISTS checks (
    id         INTEGER PRIMARY KEY,
    name       TEXT NOT NULL UNIQUE,
    suite      TEXT NOT NULL,         -- the suite's name
    suite_path TEXT NOT NULL,         -- the file it was read from
    baseline   TEXT NOT NULL,         -- SPECs (absolute paths); candidate '' for a calibration only
    candidate  TEXT NOT NULL,
    entries    TEXT NOT NULL,         -- JSON [{name, input, scenario: the YAML text it is flown with}]
    params     TEXT NOT NULL,         -- JSON object (threshold, repeats, max_repeats, ...)
    created    TEXT NOT NULL,
    status     TEXT NOT NULL
)""", """
CREATE TABLE IF NOT EXISTS check_flights (
    id        INTEGER PRIMARY KEY,
    check_id  INTEGER NOT NULL REFERENCES checks(id),
    entry     INTEGER NOT NULL CHECK (entry >= 0),    -- index into the check's entries
    role      TEXT NOT NULL CHECK (role IN ('check', 'null')),
    repeat    INTEGER NOT NULL CHECK (repeat >= 0),
    input     TEXT NOT NULL,
    seed      TEXT NOT NULL,
    a         TEXT NOT NULL,          -- JSON, RunResult.to_dict: the baseline
    b         TEXT NOT NULL,          -- the candidate ('check') or the baseline again ('null')
    status_a  TEXT NOT NULL,
    status_b  TEXT NOT NULL,
    wall_s    REAL NOT NULL,
    log_dir_a TEXT NOT NULL DEFAULT '',
    log_dir_b TEXT NOT NULL DEFAULT '',
    created   TEXT NOT NULL,
    UNIQUE (check_id, entry, role, repeat)
)""")
CHECK_ROLES = ("check", "null")

_ADDITIVE = (_CONFIRMATIONS, *_FIDELITY, _PROMOTIONS, *_CHECKS)


class StoreError(InputError):
    """The store cannot be used as asked (newer schema, not a cpsdiff store, unknown campaign)."""


class DuplicateEvaluation(StoreError):
    """An evaluation with this (campaign, idx) is already stored: stored work is never overwritten."""


@dataclass(frozen=True)
class StoredConfirmation:
    """One stored confirmation flight: evaluation `idx` of a campaign flown again (repeat 0, 1, ...)."""

    campaign_id: int
    idx: int
    repeat: int
    evaluation: Evaluation
    diff: float | None
    status_a: str
    status_b: str
    wall_s: float
    log_dir_a: str
    log_dir_b: str
    created: str


@dataclass(frozen=True)
class Campaign:
    """One stored campaign: its name, the scenario text it ran with, algorithm, seed, params, status."""

    id: int
    name: str
    scenario_yaml: str
    algorithm: str
    seed: int
    params: dict[str, Any]
    created: str
    status: str


@dataclass(frozen=True)
class StoredEvaluation:
    """One stored evaluation with its place in the campaign and where its runs' files are."""

    campaign_id: int
    idx: int
    evaluation: Evaluation
    diff: float | None
    status_a: str
    status_b: str
    wall_s: float
    log_dir_a: str
    log_dir_b: str
    created: str


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


RESULTS = "results"      # the folder (in the folder a command starts in) default stores go to


def default_store(scenario_name: str, what: str) -> str:
    """The default store of a scenario's campaign (`what`: the algorithm) or study ("fidelity"):
    results/<scenario>-<what>.db, absolute; InputError naming `name` if it would lie anywhere else
    (a scenario's name is a plain word, harness/config.py name_problem, so it never does)."""
    folder = os.path.abspath(RESULTS)
    path = os.path.abspath(os.path.join(folder, f"{scenario_name or 'scenario'}-{what}.db"))
    if os.path.dirname(path) != folder:
        raise InputError(f"name: {scenario_name!r}: the default store {path} would be outside {folder}/ "
                         "(give the scenario a plain name, or --db)")
    return path


def store_path_problem(path: str | PathLike[str]) -> str | None:
    """Why a results store cannot be opened or created at `path`, or None; nothing is created.

    The store is a file; SQLite's -wal and -shm files go next to it, and the runs' files under
    `<path>.runs/` (a folder): checked before a campaign starts anything (harness.errors.path_problem).
    """
    why = path_problem(path, folder=False)
    if why is None and (runs_why := path_problem(f"{os.fspath(path)}.runs", folder=True)):
        why = f"{os.fspath(path)}.runs (the runs' files): {runs_why}"
    return why


def run_dir(db_path: str | PathLike[str], campaign_id: int, idx: int, side: str) -> Path:
    """Folder for one run's files: `<db>.runs/<campaign id>/<idx>/<side>/` (side "a" or "b")."""
    if side not in SIDES:
        raise ValueError(f"side: expected 'a' or 'b', got {side!r}")
    return Path(f"{os.fspath(db_path)}.runs") / str(int(campaign_id)) / str(int(idx)) / side


class Store:
    """An open results store. Use as a context manager, or call close()."""

    def __init__(self, path: str | PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self._db = sqlite3.connect(os.fspath(self.path), isolation_level=None, timeout=30.0)
        except sqlite3.Error as exc:            # a folder, no permission, a path under a regular file
            raise StoreError.at(self.path, "", f"cannot open the store ({store_path_problem(self.path) or exc})") from None
        try:
            self._db.execute("PRAGMA busy_timeout = 30000")
            mode = self._db.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError.at(self.path, "journal_mode", f"cannot switch to WAL (got {mode})")
            self._db.execute("PRAGMA synchronous = FULL")
            self._db.execute("PRAGMA foreign_keys = ON")
            self._check_or_create_schema()
        except sqlite3.DatabaseError as exc:
            self._db.close()
            if disk_full(exc):
                raise                           # not the store's fault: reported as a full disk
            if isinstance(exc, sqlite3.OperationalError) and (why := store_path_problem(self.path)):
                raise StoreError.at(self.path, "", f"cannot open the store ({why})") from None
            raise StoreError.at(self.path, "", f"not a usable SQLite database ({exc})") from None
        except BaseException:
            self._db.close()
            raise

    # -- lifecycle -----------------------------------------------------------------------------
    def close(self) -> None:
        """Close the connection (committed data is already on disk)."""
        self._db.close()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _tx(self) -> "_Transaction":
        return _Transaction(self._db)

    def _check_or_create_schema(self) -> None:
        with self._tx():
            tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not tables:
                for stmt in filter(str.strip, _SCHEMA.split(";")):
                    self._db.execute(stmt)
                self._db.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
                self._db.execute("INSERT INTO meta (key, value) VALUES ('created', ?)", (_now(),))
                for stmt in _ADDITIVE:
                    self._db.execute(stmt)
                return
            if "meta" not in tables:
                raise StoreError.at(self.path, "meta", "not a cpsdiff results store (no meta table)")
            row = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            if row is None:
                raise StoreError.at(self.path, "meta.schema_version", "missing: not a cpsdiff results store")
            try:
                version = int(row[0])
            except ValueError:
                raise StoreError.at(self.path, "meta.schema_version", f"not a number: {row[0]!r}") from None
            if version > SCHEMA_VERSION:
                raise StoreError.at(self.path, "meta.schema_version",
                                    f"schema version {version} is newer than this cpsdiff supports "
                                    f"({SCHEMA_VERSION}); use a newer cpsdiff to read it")
            if version < 1:
                raise StoreError.at(self.path, "meta.schema_version", f"unknown schema version {version}")
            for stmt in _ADDITIVE:              # tables a later cpsdiff added: created, nothing else touched
                self._db.execute(stmt)

    @property
    def schema_version(self) -> int:
        """The schema version recorded in the store."""
        return int(self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0])

    # -- campaigns -----------------------------------------------------------------------------
    def create_campaign(self, name: str, scenario_yaml: str = "", algorithm: str = "", seed: int = 0,
                        params: dict[str, Any] | None = None, status: str = "running") -> Campaign:
        """Store a new campaign; names are unique (StoreError if `name` exists)."""
        try:
            with self._tx():
                cur = self._db.execute(
                    "INSERT INTO campaigns (name, scenario, algorithm, seed, params, created, status)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (name, scenario_yaml, algorithm, str(int(seed)), json.dumps(params or {}), _now(), status))
        except sqlite3.IntegrityError:
            raise StoreError.at(self.path, "campaigns.name", f"a campaign named {name!r} already exists") from None
        return self.campaign(int(cur.lastrowid))

    @staticmethod
    def _campaign_row(r: tuple) -> Campaign:
        return Campaign(int(r[0]), r[1], r[2], r[3], int(r[4]), json.loads(r[5]), r[6], r[7])

    _CAMPAIGN_COLS = "id, name, scenario, algorithm, seed, params, created, status"

    def campaign(self, key: int | str) -> Campaign:
        """The campaign with this id (int) or name (str); StoreError if there is none."""
        col = "id" if isinstance(key, int) else "name"
        r = self._db.execute(f"SELECT {self._CAMPAIGN_COLS} FROM campaigns WHERE {col} = ?", (key,)).fetchone()
        if r is None:
            raise StoreError.at(self.path, "campaign", f"no campaign {key!r}")
        return self._campaign_row(r)

    def find_campaign(self, name: str) -> Campaign | None:
        """The campaign with this name, or None."""
        r = self._db.execute(f"SELECT {self._CAMPAIGN_COLS} FROM campaigns WHERE name = ?", (name,)).fetchone()
        return None if r is None else self._campaign_row(r)

    def campaigns(self) -> list[Campaign]:
        """All campaigns, oldest first."""
        return [self._campaign_row(r) for r in
                self._db.execute(f"SELECT {self._CAMPAIGN_COLS} FROM campaigns ORDER BY id")]

    def set_status(self, campaign_id: int, status: str) -> None:
        """Record a campaign's status (running, done, interrupted, failed, ...)."""
        with self._tx():
            cur = self._db.execute("UPDATE campaigns SET status = ? WHERE id = ?", (status, campaign_id))
        if cur.rowcount != 1:
            raise StoreError.at(self.path, "campaign", f"no campaign {campaign_id!r}")

    # -- evaluations ---------------------------------------------------------------------------
    def run_dir(self, campaign_id: int, idx: int, side: str) -> Path:
        """Folder for one run's files next to this store (see module-level run_dir)."""
        return run_dir(self.path, campaign_id, idx, side)

    def _relative(self, log_dir: str) -> str:
        """A log folder relative to the store's folder when it lies inside it (so the lot can move)."""
        if not log_dir:
            return ""
        base = self.path.resolve().parent
        try:
            return Path(log_dir).resolve().relative_to(base).as_posix()
        except ValueError:
            return log_dir

    def log_dir(self, stored: StoredEvaluation, side: str) -> Path | None:
        """Absolute folder of a stored run's files, or None if the run recorded none."""
        rel = stored.log_dir_a if side == "a" else stored.log_dir_b
        if not rel:
            return None
        p = Path(rel)
        return p if p.is_absolute() else self.path.resolve().parent / p

    def add_evaluation(self, campaign_id: int, idx: int, evaluation: Evaluation) -> None:
        """Store evaluation `idx` of a campaign atomically; DuplicateEvaluation if idx is already stored."""
        ev = evaluation
        row = (campaign_id, int(idx), json.dumps(input_to_dict(ev.input)), str(int(ev.seed)),
               json.dumps(ev.a.to_dict()), json.dumps(ev.b.to_dict()), ev.a.status.value, ev.b.status.value,
               ev.diff, float(ev.wall_s), self._relative(ev.a.log_dir), self._relative(ev.b.log_dir), _now())
        try:
            with self._tx():
                self._db.execute(
                    "INSERT INTO evaluations (campaign_id, idx, input, seed, a, b, status_a, status_b, diff,"
                    " wall_s, log_dir_a, log_dir_b, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise DuplicateEvaluation.at(self.path, "evaluations.idx",
                                             f"evaluation {idx} of campaign {campaign_id} is already stored") from None
            raise StoreError.at(self.path, "evaluations.campaign_id", f"no campaign {campaign_id!r}") from None

    _EVAL_COLS = "campaign_id, idx, input, seed, a, b, status_a, status_b, diff, wall_s, log_dir_a, log_dir_b, created"

    @staticmethod
    def _eval_row(r: tuple) -> StoredEvaluation:
        ev = Evaluation(input_from_dict(json.loads(r[2])), RunResult.from_dict(json.loads(r[4])),
                        RunResult.from_dict(json.loads(r[5])), seed=int(r[3]), wall_s=float(r[9]))
        return StoredEvaluation(int(r[0]), int(r[1]), ev, r[8], r[6], r[7], float(r[9]), r[10], r[11], r[12])

    def iter_evaluations(self, campaign_id: int) -> Iterator[StoredEvaluation]:
        """A campaign's evaluations in index order, one at a time."""
        cur = self._db.execute(f"SELECT {self._EVAL_COLS} FROM evaluations WHERE campaign_id = ? ORDER BY idx",
                               (campaign_id,))
        for r in cur:
            yield self._eval_row(r)

    def evaluations(self, campaign_id: int) -> list[StoredEvaluation]:
        """A campaign's evaluations in index order."""
        return list(self.iter_evaluations(campaign_id))

    def evaluation(self, campaign_id: int, idx: int) -> StoredEvaluation | None:
        """One stored evaluation, or None."""
        r = self._db.execute(f"SELECT {self._EVAL_COLS} FROM evaluations WHERE campaign_id = ? AND idx = ?",
                             (campaign_id, idx)).fetchone()
        return None if r is None else self._eval_row(r)

    def best(self, campaign_id: int, k: int = 10) -> list[StoredEvaluation]:
        """The k evaluations with the largest Diff (both runs ok), largest first; ties by index."""
        cur = self._db.execute(
            f"SELECT {self._EVAL_COLS} FROM evaluations WHERE campaign_id = ? AND diff IS NOT NULL"
            " ORDER BY diff DESC, idx ASC LIMIT ?", (campaign_id, int(k)))
        return [self._eval_row(r) for r in cur]

    def status_counts(self, campaign_id: int) -> dict[str, dict[str, int]]:
        """Run statuses counted per side: {"a": {"ok": 9, "crashed": 1}, "b": {...}}."""
        out: dict[str, dict[str, int]] = {"a": {}, "b": {}}
        for side in SIDES:
            for status, n in self._db.execute(
                    f"SELECT status_{side}, COUNT(*) FROM evaluations WHERE campaign_id = ?"
                    f" GROUP BY status_{side} ORDER BY status_{side}", (campaign_id,)):
                out[side][status] = int(n)
        return out

    def count(self, campaign_id: int) -> int:
        """How many evaluations of the campaign are stored."""
        return int(self._db.execute("SELECT COUNT(*) FROM evaluations WHERE campaign_id = ?",
                                    (campaign_id,)).fetchone()[0])

    def done_indices(self, campaign_id: int) -> set[int]:
        """The indices already stored for a campaign."""
        return {int(r[0]) for r in self._db.execute("SELECT idx FROM evaluations WHERE campaign_id = ?",
                                                     (campaign_id,))}

    def next_index(self, campaign_id: int) -> int:
        """The smallest index not yet stored (0 for a new campaign): where a resumed campaign goes on.

        With parallel workers a killed campaign may have holes (5 stored, 4 not): this is the first
        hole; `done_indices` says which later ones to skip.
        """
        done = self.done_indices(campaign_id)
        i = 0
        while i in done:
            i += 1
        return i

    # -- confirmation flights (harness/campaigns/confirm.py) ---------------------------------------------
    def confirm_dir(self, campaign_id: int, idx: int, repeat: int) -> Path:
        """Folder of one confirmation flight's files: `<db>.runs/<campaign id>/confirm/<idx>/<repeat>/`."""
        return Path(f"{os.fspath(self.path)}.runs") / str(int(campaign_id)) / "confirm" / str(int(idx)) / str(int(repeat))

    def add_confirmation(self, campaign_id: int, idx: int, repeat: int, evaluation: Evaluation) -> None:
        """Store one confirmation flight atomically; DuplicateEvaluation if (idx, repeat) is already stored."""
        ev = evaluation
        row = (campaign_id, int(idx), int(repeat), json.dumps(input_to_dict(ev.input)), str(int(ev.seed)),
               json.dumps(ev.a.to_dict()), json.dumps(ev.b.to_dict()), ev.a.status.value, ev.b.status.value,
               ev.diff, float(ev.wall_s), self._relative(ev.a.log_dir), self._relative(ev.b.log_dir), _now())
        try:
            with self._tx():
                self._db.execute(
                    "INSERT INTO confirmations (campaign_id, idx, repeat, input, seed, a, b, status_a, status_b,"
                    " diff, wall_s, log_dir_a, log_dir_b, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    row)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise DuplicateEvaluation.at(self.path, "confirmations.repeat",
                                             f"confirmation {repeat} of evaluation {idx} of campaign {campaign_id}"
                                             " is already stored") from None
            raise StoreError.at(self.path, "confirmations.campaign_id", f"no campaign {campaign_id!r}") from None

    def confirmations(self, campaign_id: int) -> list[StoredConfirmation]:
        """A campaign's confirmation flights, by evaluation index then repeat."""
        cur = self._db.execute(
            "SELECT campaign_id, idx, repeat, input, seed, a, b, status_a, status_b, diff, wall_s, log_dir_a,"
            " log_dir_b, created FROM confirmations WHERE campaign_id = ? ORDER BY idx, repeat", (campaign_id,))
        out = []
        for r in cur:
            ev = Evaluation(input_from_dict(json.loads(r[3])), RunResult.from_dict(json.loads(r[5])),
                            RunResult.from_dict(json.loads(r[6])), seed=int(r[4]), wall_s=float(r[10]))
            out.append(StoredConfirmation(int(r[0]), int(r[1]), int(r[2]), ev, r[9], r[7], r[8], float(r[10]),
                                          r[11], r[12], r[13]))
        return out


    # -- fidelity studies (harness/campaigns/fidelity.py) -------------------------------------------------
    def create_study(self, name: str, scenario_yaml: str, builtin_a: str, builtin_b: str, real_a: str, real_b: str,
                     params: dict[str, Any] | None = None, status: str = "running") -> "FidelityStudy":
        """Store a new fidelity study; names are unique (StoreError if `name` exists)."""
        try:
            with self._tx():
                cur = self._db.execute(
                    "INSERT INTO fidelity_studies (name, scenario, builtin_a, builtin_b, real_a, real_b, params,"
                    " created, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (name, scenario_yaml, builtin_a, builtin_b, real_a, real_b, json.dumps(params or {}), _now(),
                     status))
        except sqlite3.IntegrityError:
            raise StoreError.at(self.path, "fidelity_studies.name", f"a fidelity study named {name!r} already exists") from None
        return self.study(int(cur.lastrowid))

    _STUDY_COLS = "id, name, scenario, builtin_a, builtin_b, real_a, real_b, params, created, status"

    @staticmethod
    def _study_row(r: tuple) -> "FidelityStudy":
        return FidelityStudy(int(r[0]), r[1], r[2], r[3], r[4], r[5], r[6], json.loads(r[7]), r[8], r[9])

    def study(self, key: int | str) -> "FidelityStudy":
        """The fidelity study with this id (int) or name (str); StoreError if there is none."""
        col = "id" if isinstance(key, int) else "name"
        r = self._db.execute(f"SELECT {self._STUDY_COLS} FROM fidelity_studies WHERE {col} = ?", (key,)).fetchone()
        if r is None:
            raise StoreError.at(self.path, "fidelity study", f"no fidelity study {key!r}")
        return self._study_row(r)

    def find_study(self, name: str) -> "FidelityStudy | None":
        """The fidelity study with this name, or None."""
        r = self._db.execute(f"SELECT {self._STUDY_COLS} FROM fidelity_studies WHERE name = ?", (name,)).fetchone()
        return None if r is None else self._study_row(r)

    def studies(self) -> list["FidelityStudy"]:
        """All fidelity studies, oldest first."""
        return [self._study_row(r) for r in
                self._db.execute(f"SELECT {self._STUDY_COLS} FROM fidelity_studies ORDER BY id")]

    def set_study_status(self, study_id: int, status: str) -> None:
        """Record a study's status (running, done, interrupted, failed)."""
        with self._tx():
            self._db.execute("UPDATE fidelity_studies SET status = ? WHERE id = ?", (status, study_id))

    def add_study_inputs(self, study_id: int, inputs: list[tuple[str, str, Input, str]]) -> None:
        """Append inputs (key, label, input, setup scenario text) to a study, in one transaction, after the
        stored ones; a key already stored is skipped (the caller checks it is the same input)."""
        with self._tx():
            have = {r[0] for r in self._db.execute("SELECT key FROM fidelity_inputs WHERE study_id = ?", (study_id,))}
            nxt = int(self._db.execute("SELECT COALESCE(MAX(idx) + 1, 0) FROM fidelity_inputs WHERE study_id = ?",
                                       (study_id,)).fetchone()[0])
            for key, label, inp, setup in inputs:
                if key in have:
                    continue
                self._db.execute("INSERT INTO fidelity_inputs (study_id, idx, key, label, input, setup, created)"
                                 " VALUES (?, ?, ?, ?, ?, ?, ?)",
                                 (study_id, nxt, key, label, json.dumps(input_to_dict(inp)), setup, _now()))
                have.add(key)
                nxt += 1

    def study_inputs(self, study_id: int) -> list["FidelityInput"]:
        """A study's inputs in index order."""
        return [FidelityInput(int(r[0]), int(r[1]), r[2], r[3], input_from_dict(json.loads(r[4])), r[5])
                for r in self._db.execute("SELECT study_id, idx, key, label, input, setup FROM fidelity_inputs"
                                          " WHERE study_id = ? ORDER BY idx", (study_id,))]

    def fidelity_dir(self, study_id: int, idx: int, pair: str, repeat: int) -> Path:
        """Folder of one fidelity flight's files: `<db>.runs/fidelity/<study id>/<idx>/<pair>/<repeat>/`."""
        return (Path(f"{os.fspath(self.path)}.runs") / "fidelity" / str(int(study_id)) / str(int(idx)) / pair
                / str(int(repeat)))

    def add_fidelity_run(self, study_id: int, idx: int, pair: str, repeat: int, evaluation: Evaluation,
                         phases: dict[str, Any] | None = None) -> None:
        """Store one fidelity flight atomically; DuplicateEvaluation if (idx, pair, repeat) is already stored."""
        if pair not in PAIRS:
            raise ValueError(f"pair: expected one of {PAIRS}, got {pair!r}")
        ev = evaluation
        row = (study_id, int(idx), pair, int(repeat), str(int(ev.seed)), json.dumps(ev.a.to_dict()),
               json.dumps(ev.b.to_dict()), ev.a.status.value, ev.b.status.value, ev.diff, float(ev.wall_s),
               self._relative(ev.a.log_dir), self._relative(ev.b.log_dir), json.dumps(phases or {}), _now())
        try:
            with self._tx():
                self._db.execute(
                    "INSERT INTO fidelity_runs (study_id, idx, pair, repeat, seed, a, b, status_a, status_b, diff,"
                    " wall_s, log_dir_a, log_dir_b, phases, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?,"
                    " ?, ?)", row)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise DuplicateEvaluation.at(self.path, "fidelity_runs.repeat",
                                             f"{pair} flight {repeat} of input {idx} of study {study_id}"
                                             " is already stored") from None
            raise StoreError.at(self.path, "fidelity_runs.study_id", f"no fidelity study {study_id!r}") from None

    def fidelity_runs(self, study_id: int) -> list["FidelityRun"]:
        """A study's flights, by input index, pair (builtin first) and repeat."""
        out = []
        for r in self._db.execute(
                "SELECT study_id, idx, pair, repeat, seed, a, b, diff, wall_s, phases, created FROM fidelity_runs"
                " WHERE study_id = ? ORDER BY idx, pair, repeat", (study_id,)):
            out.append(FidelityRun(int(r[0]), int(r[1]), r[2], int(r[3]), int(r[4]),
                                   RunResult.from_dict(json.loads(r[5])), RunResult.from_dict(json.loads(r[6])),
                                   r[7], float(r[8]), json.loads(r[9] or "{}"), r[10]))
        return out

    # -- promotions (harness/campaigns/promote.py) -------------------------------------------------------
    def promote_dir(self, campaign_id: int, tag: str, idx: int, repeat: int) -> Path:
        """Folder of one promoted flight's files: `<db>.runs/<campaign id>/promote/<tag>/<idx>/<repeat>/`."""
        return (Path(f"{os.fspath(self.path)}.runs") / str(int(campaign_id)) / "promote" / tag / str(int(idx))
                / str(int(repeat)))

    def add_promotion(self, campaign_id: int, idx: int, spec_a: str, spec_b: str, repeat: int,
                      evaluation: Evaluation) -> None:
        """Store one promoted flight atomically; DuplicateEvaluation if it is already stored."""
        ev = evaluation
        row = (campaign_id, int(idx), spec_a, spec_b, int(repeat), json.dumps(input_to_dict(ev.input)),
               str(int(ev.seed)), json.dumps(ev.a.to_dict()), json.dumps(ev.b.to_dict()), ev.a.status.value,
               ev.b.status.value, ev.diff, float(ev.wall_s), self._relative(ev.a.log_dir),
               self._relative(ev.b.log_dir), _now())
        try:
            with self._tx():
                self._db.execute(
                    "INSERT INTO promotions (campaign_id, idx, spec_a, spec_b, repeat, input, seed, a, b, status_a,"
                    " status_b, diff, wall_s, log_dir_a, log_dir_b, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?,"
                    " ?, ?, ?, ?, ?, ?)", row)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise DuplicateEvaluation.at(self.path, "promotions.repeat",
                                             f"promotion {repeat} of evaluation {idx} of campaign {campaign_id}"
                                             f" on {spec_a} / {spec_b} is already stored") from None
            raise StoreError.at(self.path, "promotions.campaign_id", f"no campaign {campaign_id!r}") from None

    def promotions(self, campaign_id: int) -> list["StoredPromotion"]:
        """A campaign's promoted flights, by pair, evaluation index and repeat."""
        out = []
        for r in self._db.execute(
                "SELECT campaign_id, idx, spec_a, spec_b, repeat, input, seed, a, b, diff, wall_s, created"
                " FROM promotions WHERE campaign_id = ? ORDER BY spec_a, spec_b, idx, repeat", (campaign_id,)):
            ev = Evaluation(input_from_dict(json.loads(r[5])), RunResult.from_dict(json.loads(r[7])),
                            RunResult.from_dict(json.loads(r[8])), seed=int(r[6]), wall_s=float(r[10]))
            out.append(StoredPromotion(int(r[0]), int(r[1]), r[2], r[3], int(r[4]), ev, r[9], float(r[10]), r[11]))
        return out

    # -- energy regression checks (harness/campaigns/check.py) -----------------------------------------
    _CHECK_COLS = "id, name, suite, suite_path, baseline, candidate, entries, params, created, status"

    @staticmethod
    def _check_row(r: tuple) -> "CheckRecord":
        return CheckRecord(int(r[0]), r[1], r[2], r[3], r[4], r[5], json.loads(r[6]), json.loads(r[7]), r[8], r[9])

    def create_check(self, name: str, suite: str, suite_path: str, baseline: str, candidate: str,
                     entries: list[dict[str, Any]], params: dict[str, Any] | None = None,
                     status: str = "running") -> "CheckRecord":
        """Store a new check; names are unique (StoreError if `name` exists)."""
        try:
            with self._tx():
                cur = self._db.execute(
                    "INSERT INTO checks (name, suite, suite_path, baseline, candidate, entries, params, created, status)"
                    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (name, suite, suite_path, baseline, candidate, json.dumps(entries), json.dumps(params or {}),
                     _now(), status))
        except sqlite3.IntegrityError:
            raise StoreError.at(self.path, "checks.name", f"a check named {name!r} already exists") from None
        return self.check(int(cur.lastrowid))

    def check(self, key: int | str) -> "CheckRecord":
        """The check with this id (int) or name (str); StoreError if there is none."""
        col = "id" if isinstance(key, int) else "name"
        r = self._db.execute(f"SELECT {self._CHECK_COLS} FROM checks WHERE {col} = ?", (key,)).fetchone()
        if r is None:
            raise StoreError.at(self.path, "check", f"no check {key!r}")
        return self._check_row(r)

    def checks(self) -> list["CheckRecord"]:
        """All checks, oldest first."""
        return [self._check_row(r) for r in self._db.execute(f"SELECT {self._CHECK_COLS} FROM checks ORDER BY id")]

    def set_check(self, check_id: int, status: str, params: dict[str, Any] | None = None) -> None:
        """Record a check's status (running, done, interrupted, failed) and, when given, the settings it ran with."""
        with self._tx():
            if params is None:
                self._db.execute("UPDATE checks SET status = ? WHERE id = ?", (status, check_id))
            else:
                self._db.execute("UPDATE checks SET status = ?, params = ? WHERE id = ?",
                                 (status, json.dumps(params), check_id))

    def check_dir(self, check_id: int, entry: int, role: str, repeat: int) -> Path:
        """Folder of one check flight's files: `<db>.runs/check/<check id>/<entry>/<role>/<repeat>/`."""
        return (Path(f"{os.fspath(self.path)}.runs") / "check" / str(int(check_id)) / str(int(entry)) / role
                / str(int(repeat)))

    def add_check_flight(self, check_id: int, entry: int, role: str, repeat: int, evaluation: Evaluation) -> None:
        """Store one check flight atomically; DuplicateEvaluation if (entry, role, repeat) is already stored."""
        if role not in CHECK_ROLES:
            raise ValueError(f"role: expected one of {CHECK_ROLES}, got {role!r}")
        ev = evaluation
        row = (check_id, int(entry), role, int(repeat), json.dumps(input_to_dict(ev.input)), str(int(ev.seed)),
               json.dumps(ev.a.to_dict()), json.dumps(ev.b.to_dict()), ev.a.status.value, ev.b.status.value,
               float(ev.wall_s), self._relative(ev.a.log_dir), self._relative(ev.b.log_dir), _now())
        try:
            with self._tx():
                self._db.execute(
                    "INSERT INTO check_flights (check_id, entry, role, repeat, input, seed, a, b, status_a, status_b,"
                    " wall_s, log_dir_a, log_dir_b, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row)
        except sqlite3.IntegrityError as exc:
            if "UNIQUE" in str(exc):
                raise DuplicateEvaluation.at(self.path, "check_flights.repeat",
                                             f"{role} flight {repeat} of entry {entry} of check {check_id}"
                                             " is already stored") from None
            raise StoreError.at(self.path, "check_flights.check_id", f"no check {check_id!r}") from None

    def check_flights(self, check_id: int) -> list["StoredCheckFlight"]:
        """A check's flights, by entry, role and repeat."""
        out = []
        for r in self._db.execute(
                "SELECT check_id, entry, role, repeat, input, seed, a, b, wall_s, created FROM check_flights"
                " WHERE check_id = ? ORDER BY entry, role, repeat", (check_id,)):
            ev = Evaluation(input_from_dict(json.loads(r[4])), RunResult.from_dict(json.loads(r[6])),
                            RunResult.from_dict(json.loads(r[7])), seed=int(r[5]), wall_s=float(r[8]))
            out.append(StoredCheckFlight(int(r[0]), int(r[1]), r[2], int(r[3]), ev, float(r[8]), r[9]))
        return out


PAIRS = ("builtin", "real")


@dataclass(frozen=True)
class CheckRecord:
    """One stored check: its suite, entries (name, input, scenario text), the two SPECs, settings, status."""

    id: int
    name: str
    suite: str
    suite_path: str
    baseline: str
    candidate: str
    entries: list[dict[str, Any]]
    params: dict[str, Any]
    created: str
    status: str


@dataclass(frozen=True)
class StoredCheckFlight:
    """One stored check flight: entry `entry` flown as `role` ('check': A baseline, B candidate; 'null':
    the baseline on both sides), repeat r."""

    check_id: int
    entry: int
    role: str
    repeat: int
    evaluation: Evaluation
    wall_s: float
    created: str


@dataclass(frozen=True)
class FidelityStudy:
    """One stored fidelity study: the built-in pair (from its scenario), the real pair, where its inputs came from."""

    id: int
    name: str
    scenario_yaml: str
    builtin_a: str
    builtin_b: str
    real_a: str
    real_b: str
    params: dict[str, Any]
    created: str
    status: str


@dataclass(frozen=True)
class FidelityInput:
    """One input of a study: its index, stable key, label, the input and the scenario text it is flown with."""

    study_id: int
    idx: int
    key: str
    label: str
    input: Input
    setup: str


@dataclass(frozen=True)
class FidelityRun:
    """One stored fidelity flight: input idx flown on the built-in or the real pair (repeat r)."""

    study_id: int
    idx: int
    pair: str
    repeat: int
    seed: int
    a: RunResult
    b: RunResult
    diff: float | None
    wall_s: float
    phases: dict[str, Any]
    created: str


@dataclass(frozen=True)
class StoredPromotion:
    """One stored promoted flight: evaluation idx of a campaign flown on the pair (spec_a, spec_b), repeat r."""

    campaign_id: int
    idx: int
    spec_a: str
    spec_b: str
    repeat: int
    evaluation: Evaluation
    diff: float | None
    wall_s: float
    created: str


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT (ROLLBACK on error): one write transaction, taken up front."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self._db = db

    def __enter__(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self._db.execute("COMMIT")
        else:
            self._db.execute("ROLLBACK")
