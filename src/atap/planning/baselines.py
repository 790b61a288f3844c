"""Baseline view policies sharing ATAP's candidates, feasibility checks and termination rule."""

from __future__ import annotations

import numpy as np

from atap.planning.config import PlannerConfig
from atap.planning.nbv import PlanDecision, ViewPlanner


class RandomViewPlanner(ViewPlanner):
    """``random-nbv``: a uniformly random feasible candidate each step; ATAP's termination rule."""

    method_id = "random-nbv"

    def __init__(self, cfg: PlannerConfig | None = None, rng: np.random.Generator | None = None) -> None:
        super().__init__(cfg)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def plan(self, *args, **kwargs) -> PlanDecision:
        dec = super().plan(*args, **kwargs)
        if dec.terminate or dec.feasible is None or len(dec.feasible) == 0:
            return dec
        j = int(self.rng.integers(len(dec.feasible)))
        dec.next_index = int(dec.feasible[j])
        dec.next_view = dec.candidates[dec.next_index].copy()
        return dec
