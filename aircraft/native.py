"""The optional C modules (setup.py): each is loaded where `make setup` built it, and gives the same
results as the Python code it stands in for, bit for bit (each has a test comparing both).

``CPSDIFF_PURE_PYTHON=1`` in the environment runs the Python code everywhere (read when a Vehicle,
Estimator, reply encoder or servo reader is made, so it reaches the processes the harness starts):
for checking a result against the reference code, and for `cpsdiff bench`'s old-way figures.
"""
from __future__ import annotations

import contextlib
import importlib
import os
from types import ModuleType
from typing import Iterator

__all__ = ["ENV", "enabled", "load", "use", "python_only"]

ENV = "CPSDIFF_PURE_PYTHON"


def enabled() -> bool:
    """False if the environment asks for the Python code only (CPSDIFF_PURE_PYTHON=1)."""
    return os.environ.get(ENV, "").strip() in ("", "0")


def load(name: str) -> ModuleType | None:
    """The compiled module `name`, or None where it was not built (no C compiler at `make setup`)."""
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def use(module: ModuleType | None, compiled: bool | None) -> bool:
    """Whether to run `module`'s code: it was built, and `compiled` (None: unless CPSDIFF_PURE_PYTHON=1)."""
    return module is not None and (enabled() if compiled is None else compiled)


@contextlib.contextmanager
def python_only(on: bool = True) -> Iterator[None]:
    """CPSDIFF_PURE_PYTHON set to `on` for what starts inside (processes inherit it), restored after."""
    saved = os.environ.get(ENV)
    os.environ[ENV] = "1" if on else "0"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = saved
