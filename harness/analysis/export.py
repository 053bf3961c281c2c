"""`cpsdiff export DB... --format csv|parquet|jsonl --out DIR`: the stores' tidy tables as files, one per table.

The tables and their columns are harness/analysis/frames.py's (docs/data.md): `DIR/<table>.csv`
(a header line, then one row per line; empty cells where there is no value), `.parquet` (pyarrow;
typed columns) or `.jsonl` (one JSON object per row, null where there is no value). Every table is
written, an empty one too (its columns only), unless `--table` names some.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from harness.errors import InputError
from harness.paths import absolute

FORMATS = {"csv": ".csv", "parquet": ".parquet", "jsonl": ".jsonl"}
DEFAULT_FORMAT = "csv"


@dataclass(frozen=True)
class Exported:
    """One written table: its name, rows and file."""

    table: str
    rows: int
    path: Path


def write_frame(df, path: Path, fmt: str) -> None:
    """Write one DataFrame as `fmt` (csv, parquet, jsonl)."""
    if fmt == "csv":
        df.to_csv(path, index=False)
    elif fmt == "parquet":
        df.to_parquet(path, index=False)
    else:                                    # by hand: pandas' JSON keeps 15 digits, a float needs 17
        import json
        import math

        import pandas as pd

        with open(path, "w", encoding="utf-8") as f:
            for rec in df.to_dict("records"):
                clean = {k: (None if v is pd.NA or (isinstance(v, float) and not math.isfinite(v)) else v)
                         for k, v in rec.items()}
                f.write(json.dumps(clean, ensure_ascii=False) + "\n")


def export(dbs: Sequence[str | Path], out: str | Path, fmt: str = DEFAULT_FORMAT,
           tables: Sequence[str] | None = None) -> list[Exported]:
    """Write the tables of the stores `dbs` into folder `out` as `fmt`; InputError for bad input."""
    from harness.analysis.results import TABLES, open_results

    if fmt not in FORMATS:
        raise InputError(f"--format: unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("--format parquet: needs pyarrow (pip install pyarrow)") from None
    names = list(dict.fromkeys(tables or TABLES))
    for n in names:
        if n not in TABLES:
            raise InputError(f"--table: unknown table {n!r} (known: {', '.join(TABLES)})")
    res = open_results(*dbs)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError.at(out, "", "--out: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for n in names:
        df = res.table(n)
        path = out / f"{n}{FORMATS[fmt]}"
        write_frame(df, path, fmt)
        done.append(Exported(n, len(df), path))
    return done


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("db", nargs="+", type=absolute, help="results stores (SQLite) written by cpsdiff")
    p.add_argument("--format", default=DEFAULT_FORMAT, choices=tuple(FORMATS),
                   help=f"file format (default {DEFAULT_FORMAT})")
    p.add_argument("--out", required=True, type=absolute, help="folder for the files, one per table")
    p.add_argument("--table", action="append", metavar="NAME",
                   help="write only this table (repeatable; default: every table)")


def cli_main(args: argparse.Namespace) -> int:
    """`cpsdiff export`."""
    for e in export(args.db, args.out, args.format, args.table):
        print(f"{e.table}: {e.rows} rows -> {e.path}")
    return 0
