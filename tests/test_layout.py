"""The import rule of docs/architecture.md, checked on every import of harness/ (lazy ones inside functions too).

harness/'s folders, top down: cli.py; benchmarks/, analysis/, campaigns/, flying/, viz/, station/,
families/; at the bottom model.py, codec.py, errors.py, paths.py, outcome.py. A module imports from
its own folder and from folders below it, never from one above. The one exception is config.py (the
scenario): every folder reads it, and it checks SPECs and budgets with flying/.
"""
from __future__ import annotations

import ast
from pathlib import Path

from tests.support import REPO

HARNESS = Path(REPO) / "harness"
ORDER = ["cli", "benchmarks", "analysis", "campaigns", "flying", "viz", "station", "families"]
BOTTOM = {"model", "codec", "errors", "paths", "outcome", "__init__"}


def _rank(parts: list[str]) -> float | None:
    """The folder rank of harness.<parts...> (higher is lower down), None for config (the exception)."""
    head = parts[0] if parts else "__init__"
    if head == "config":
        return None
    if head in BOTTOM:
        return len(ORDER)
    return float(ORDER.index(head)) if head in ORDER else None


def _imports(path: Path) -> list[tuple[int, list[str]]]:
    """(line, harness.<parts>) of every import of harness in a file, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "harness" and len(parts) > 1:
                out.append((node.lineno, parts[1:]))
    return out


def test_no_module_of_harness_imports_from_a_folder_above_its_own():
    wrong = []
    for path in sorted(HARNESS.rglob("*.py")):
        rel = path.relative_to(HARNESS).with_suffix("").parts
        own = _rank(list(rel) if len(rel) > 1 else [rel[0]])
        if own is None or rel == ("cli",):
            continue                                   # config.py and cli.py may import anything
        for line, parts in _imports(path):
            theirs = _rank(parts)
            if theirs is not None and theirs < own:
                wrong.append(f"harness/{'/'.join(rel)}.py:{line} imports harness.{'.'.join(parts)}")
    assert not wrong, "imports from a folder above:\n" + "\n".join(sorted(set(wrong)))
