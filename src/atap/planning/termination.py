"""Termination of the NBV loop: r_t (Eq. unverified_ratio) and the joint rule (Eq. joint_termination)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from atap.planning.config import PlannerConfig, PlanningInputError

#: Termination reasons reported by :func:`should_terminate`.
REASON_VERIFIED = "verified"
REASON_BUDGET = "budget"


def best_hypothesis(w: np.ndarray) -> int:
    """k* = argmax_k w_k, the best-supported hypothesis (first on ties). w: (K,)."""
    w = np.asarray(w, float).reshape(-1)
    if len(w) == 0:
        raise PlanningInputError("weights are empty: at least one hypothesis is needed to pick k*")
    return int(np.argmax(w))


def unverified_ratio(S: Sequence[np.ndarray], U: Sequence[np.ndarray], w: np.ndarray, eps: float = 1e-6
                     ) -> tuple[float, int]:
    """r_t = |U^(k*)| / (|A^(k*)| + ε) with k* = argmax_k w_k; returns (r_t, k*).

    S, U: per-hypothesis (|A^(k)|,) bool masks (verified / unverified), |A^(k)| = |S^(k)| + |U^(k)|;
    w: (K,) hypothesis weights. An empty A^(k*) gives r_t = 0 (the formula; callers decide).
    """
    if len(S) != len(U) or len(S) != len(np.asarray(w).reshape(-1)):
        raise PlanningInputError(f"S ({len(S)}), U ({len(U)}) and w ({np.size(w)}) must have one entry per hypothesis")
    k = best_hypothesis(w)
    s, u = np.asarray(S[k], bool), np.asarray(U[k], bool)
    if s.shape != u.shape:
        raise PlanningInputError(f"S[{k}] {s.shape} and U[{k}] {u.shape} must be masks over the same A^(k)")
    n_u = int(u.sum())
    n_a = int(s.sum()) + n_u
    return n_u / (n_a + eps), k


def should_terminate(r_t: float, H_t: float, t: int, cfg: PlannerConfig) -> tuple[bool, str | None]:
    """(r_t < τ_r ∧ H_t < τ_H) ∨ t >= T; returns (stop, reason).

    reason: "verified" when the first clause holds (takes precedence), "budget" when only t >= T,
    None when the loop continues. t counts view adjustments after the initial observation.
    """
    if r_t < cfg.tau_r and H_t < cfg.tau_H:
        return True, REASON_VERIFIED
    if t >= cfg.T:
        return True, REASON_BUDGET
    return False, None
