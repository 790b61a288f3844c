"""Affordance prediction on the completed cloud and the affordance hypotheses A_t^(k) (Eq. 2).

The paper runs GEAL (a learned 3D affordance network conditioned on the affordance text a*) on the
completed cloud before registration. That model cannot run offline here; the default substitute
:class:`PartLabelTransfer` (registry id ``"part_label"``) reads the part labels that the
category-parametric shape prior generated with the surface: score 1 on the named part, decaying
smoothly off it, 0 far away. It is a label transfer, not a learned predictor.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from atap.errors import ConfigError, PerceptionError
from atap.perception.config import AffordanceConfig
from atap.perception.types import Completion


@runtime_checkable
class AffordancePredictor(Protocol):
    """Per-point affordance scores on a completed cloud."""

    def predict(self, completion: Completion, affordance: str) -> np.ndarray:
        """Scores s (N,) in [0, 1] for the completion's N points, conditioned on ``affordance``."""
        ...


class PartLabelTransfer:
    """s_j = 1 on the named part; elsewhere s_j = exp(−(d_j / ℓ)²), d_j = distance to that part.

    ℓ = ``AffordanceConfig.boundary_length`` (default 4 mm): the score softens over a few
    millimetres at the part boundary (where a handle meets the body), so thresholding at γ ∈
    [0.05, 0.4] keeps the part plus a band of at most ≈ 1.7 ℓ around it.
    """

    def __init__(self, config: AffordanceConfig | None = None) -> None:
        self.config = config or AffordanceConfig()

    def predict(self, completion: Completion, affordance: str) -> np.ndarray:
        names = tuple(completion.part_names)
        if affordance not in names:
            raise PerceptionError(
                f"affordance {affordance!r} is not a part of the {completion.category!r} completion; "
                f"available part names: {list(names)} (check the task's affordance / the knowledge base)")
        from scipy.spatial import cKDTree

        idx = names.index(affordance)
        lab = np.asarray(completion.part_labels)
        pts = np.asarray(completion.points, float)
        on = lab == idx
        s = np.zeros(len(pts))
        if not on.any():
            return s
        s[on] = 1.0
        d, _ = cKDTree(pts[on]).query(pts[~on], distance_upper_bound=4.0 * self.config.boundary_length)
        s[~on] = np.where(np.isfinite(d), np.exp(-(d / self.config.boundary_length) ** 2), 0.0)
        return s


#: Registry of affordance predictors by id.
AFFORDANCE_PREDICTORS: dict[str, type] = {"part_label": PartLabelTransfer}


def make_affordance_predictor(config: AffordanceConfig | None = None) -> AffordancePredictor:
    """Build the predictor named by ``config.method``."""
    cfg = config or AffordanceConfig()
    if cfg.method not in AFFORDANCE_PREDICTORS:
        raise ConfigError(f"AffordanceConfig.method {cfg.method!r} is unknown; available: {sorted(AFFORDANCE_PREDICTORS)}")
    return AFFORDANCE_PREDICTORS[cfg.method](cfg)


def affordance_mask(scores: np.ndarray, gamma: float) -> np.ndarray:
    """(N,) bool: s_j ≥ γ — the completion points kept in every A_t^(k) (Eq. 2)."""
    return np.asarray(scores) >= gamma


def affordance_hypotheses(registered: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Eq. (2): A_t^(k) = { T_reg^(k)(α^(k) p_j) | p_j ∈ P̂_comp, s_j ≥ γ } for each hypothesis k.

    registered: (K, N, 3) the completion under each registration, T_reg^(k)(α^(k) P̂_comp) (base frame);
    mask: (N,) bool s_j ≥ γ (:func:`affordance_mask`). Returns (K, M, 3): the same M points under each
    registration (the scores do not change). Registration calls it for every hypothesis it refines."""
    X, m = np.asarray(registered, float), np.asarray(mask, bool)
    if X.ndim != 3 or X.shape[2] != 3 or m.shape != (X.shape[1],):
        raise PerceptionError(f"affordance_hypotheses needs registered (K, N, 3) and mask (N,), got {X.shape} and "
                              f"{m.shape}")
    return X[:, m]