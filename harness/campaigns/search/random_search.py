"""`random`: independent uniform inputs from the grammar (the paper's Random baseline)."""
from __future__ import annotations

from typing import Any

from harness.model import Input
from harness.campaigns.search.base import Algorithm


class RandomSearch(Algorithm):
    """Each proposal is a fresh grammar sample: uniform positions in the fence, uniform delays and wind.

    Batching is free: proposals do not depend on results, so ask(n) is n independent samples and
    the campaign is the same sequence of inputs whatever the batch size.
    """

    name = "random"

    def _ask(self, n: int) -> list[tuple[Input, Any]]:
        return [(self.space.decode(self.space.sample_vector(self.rng)), None) for _ in range(n)]
