"""Paths as they enter the harness: made absolute once, against the folder the command was started in.

Every path a user types (`--scenario`, `--mission-file`, `--out`, `--db`, a SPEC's binary or
params=FILE) or that defaults (`runs/fly-<time>`, `results/<scenario>-<algorithm>.db`) passes
through `absolute` where it is read, so nothing downstream depends on the working folder of any
process: the harness's own, a worker's, or an autopilot started in its run folder.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable


def absolute(text: str) -> str:
    """`text` as an absolute, normalised path (``~`` expanded); the argparse `type` of every path option."""
    return os.path.abspath(os.path.expanduser(text))


def shown(path: str) -> str:
    """A path as a person reads it: relative to the current folder when inside it, else absolute."""
    full = absolute(path)
    here = os.getcwd()
    if full == here or full.startswith(here.rstrip(os.sep) + os.sep):
        return os.path.relpath(full, here)
    return full


def distinct(paths: Iterable[str | Path]) -> list[Path]:
    """`paths` in order without repeats (two names of one file count once): a store named twice is read once."""
    out, seen = [], set()
    for p in paths:
        key = Path(p).resolve()
        if key not in seen:
            seen.add(key)
            out.append(Path(p))
    return out
