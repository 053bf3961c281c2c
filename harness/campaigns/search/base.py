"""The ask/tell interface every search algorithm implements, and the objective it maximises."""
from __future__ import annotations

import math
from collections import deque
from typing import Any, ClassVar, Iterable, Mapping, Sequence

import numpy as np

from harness.errors import InputError
from harness.model import Evaluation, Input

Outcome = Evaluation | float | None


def objective(outcome: Outcome) -> float | None:
    """The value to maximise: an Evaluation's Diff (or a plain number); None when it is undefined.

    None (skipped by every algorithm's model) for a failed evaluation (a run that did not end ok)
    and for a non-finite Diff (one side consumed nothing), which no optimiser can rank.
    """
    if outcome is None:
        return None
    value = outcome.diff if isinstance(outcome, Evaluation) else float(outcome)
    if value is None or not math.isfinite(value):
        return None
    return float(value)


class Algorithm:
    """Propose inputs (`ask`), learn from their evaluations (`tell`). Subclasses implement _ask and _tell.

    * `ask(n)` returns between 1 and n valid inputs of the space (fewer only where the algorithm
      has a natural batch boundary, e.g. the end of a CMA-ES generation).
    * `tell(inputs, outcomes)`: outcomes are Evaluations (or Diff values, or None for a failure),
      in the same order; inputs the algorithm did not propose are accepted too (they are encoded).
    * Deterministic: state and proposals are a function of the seed, the ask sizes and the told
      history. Randomness comes only from `self.rng`, a numpy Generator seeded with the seed.
    """

    name: ClassVar[str] = ""
    PARAMS: ClassVar[dict[str, Any]] = {}   # parameter -> default (its type is the default's type)

    def __init__(self, space, seed: int, params: Mapping[str, Any] | None = None, batch: int = 1) -> None:
        if int(seed) < 0:
            raise InputError(f"seed: must be 0 or more, got {seed}")
        self.space = space
        self.seed = int(seed)
        self.batch = max(1, int(batch))
        self.params = self.resolve_params(params)
        self.rng = np.random.default_rng(self.seed)
        self.n_asked = 0
        self.n_told = 0
        self.best_value: float | None = None
        self.best_input: Input | None = None
        self._pending: dict[Input, deque] = {}

    # -- parameters ----------------------------------------------------------------------------
    @classmethod
    def resolve_params(cls, params: Mapping[str, Any] | None) -> dict[str, Any]:
        """Defaults overridden by `params`, type-checked, then checked by `check_params`."""
        out = dict(cls.PARAMS)
        for key, value in (params or {}).items():
            if key not in cls.PARAMS:
                known = ", ".join(cls.PARAMS) or "none"
                raise InputError(f"{cls.name}.{key}: unknown parameter of {cls.name} (known: {known})")
            default = cls.PARAMS[key]
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise InputError(f"{cls.name}.{key}: expected true or false, got {value!r}")
            elif isinstance(default, int):
                if isinstance(value, bool) or not isinstance(value, int):
                    if isinstance(value, float) and value.is_integer():
                        value = int(value)
                    else:
                        raise InputError(f"{cls.name}.{key}: expected an integer, got {value!r}")
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise InputError(f"{cls.name}.{key}: expected a number, got {value!r}")
                value = float(value)
            out[key] = value
        problem = cls.check_params(out)
        if problem:
            key, _, why = problem.partition(": ")
            raise InputError(f"{cls.name}.{key}: {why}")
        return out

    @classmethod
    def check_params(cls, params: dict[str, Any]) -> str | None:
        """"key: problem" if a parameter value is out of range, else None."""
        return None

    # -- the interface -------------------------------------------------------------------------
    def ask(self, n: int = 1) -> list[Input]:
        """Propose up to n inputs (at least one)."""
        if n < 1:
            raise ValueError(f"ask: n must be at least 1, got {n}")
        proposals = self._ask(int(n))
        assert 1 <= len(proposals) <= n, f"{self.name}: asked for {n}, proposed {len(proposals)}"
        for inp, token in proposals:
            self._pending.setdefault(inp, deque()).append(token)
        self.n_asked += len(proposals)
        return [inp for inp, _ in proposals]

    def tell(self, inputs: Sequence[Input], outcomes: Iterable[Outcome]) -> None:
        """Learn the outcomes of inputs (in order). Failed ones (Diff None) are skipped by the objective."""
        outcomes = list(outcomes)
        if len(outcomes) != len(inputs):
            raise ValueError(f"tell: {len(inputs)} inputs but {len(outcomes)} outcomes")
        for inp, out in zip(inputs, outcomes):
            token = self._take_pending(inp)
            value = objective(out)
            if value is not None and (self.best_value is None or value > self.best_value):
                self.best_value, self.best_input = value, inp
            self.n_told += 1
            self._tell(inp, token, value)

    def _take_pending(self, inp: Input) -> Any:
        q = self._pending.get(inp)
        if not q:
            return None
        token = q.popleft()
        if not q:
            del self._pending[inp]
        return token

    @property
    def pending(self) -> int:
        """Inputs proposed and not yet told."""
        return sum(len(q) for q in self._pending.values())

    # -- for subclasses ------------------------------------------------------------------------
    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        """Proposals with a token each (anything the algorithm wants back at tell time)."""
        raise NotImplementedError

    def _tell(self, inp: Input, token: Any, value: float | None) -> None:
        """One told outcome; token is what _ask attached, or None for an input it did not propose."""

    def describe(self) -> str:
        """One line: name and parameters."""
        ps = ", ".join(f"{k}={v}" for k, v in self.params.items())
        return f"{self.name}({ps})" if ps else self.name
