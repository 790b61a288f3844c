"""Task-oriented grasp ranking Q(g) (paper Sec. IV.D).

    Q(g) = λ1 s_AG(g) + λ2 φ_cen(g) + λ3 φ_near(g)
    φ_cen(g)  = exp(-d_cen(g)² / 2σ_c²),  d_cen  = |c(g) - mean(A_ver)|
    φ_near(g) = exp(-d_near(g)² / 2σ_n²), d_near = min_a |c(g) - a|, a ∈ A_ver

The grasp center c(g) is the grasp frame origin ``T_base_grasp[:3, 3]`` (between the fingertip
pads, :mod:`atap.robot`); for the antipodal generator it is the contact midpoint. s_AG is the
generator's quality s ∈ [0, 1]. With an empty verified affordance set A_ver both φ terms are 0
(Q = λ1 s) and every ranked entry says so (``terms["affordance_empty"]``) so the caller can record
the fallback. Among the candidates that pass ``feasible_fn`` (IK + collision on the robot), the
first of the returned list is the one to execute.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from atap.grasping.config import RankingConfig
from atap.grasping.types import GraspCandidate
from atap.robot import ReachResult


def _points(a, name: str) -> np.ndarray:
    P = np.asarray(a, dtype=float)
    if P.size == 0:
        return P.reshape(0, 3)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got shape {P.shape}")
    return P


def d_cen(centers: np.ndarray, A_ver: np.ndarray) -> np.ndarray:
    """(G,) distances from grasp centers (G, 3) to the centroid of A_ver (M, 3); inf when M = 0."""
    C, A = _points(centers, "centers"), _points(A_ver, "A_ver")
    if len(A) == 0:
        return np.full(len(C), np.inf)
    return np.linalg.norm(C - A.mean(axis=0), axis=1)


def d_near(centers: np.ndarray, A_ver: np.ndarray) -> np.ndarray:
    """(G,) distances from grasp centers (G, 3) to the nearest point of A_ver (M, 3) (KD-tree); inf when M = 0."""
    C, A = _points(centers, "centers"), _points(A_ver, "A_ver")
    if len(A) == 0 or len(C) == 0:
        return np.full(len(C), np.inf)
    d, _ = cKDTree(A).query(C)
    return np.asarray(d, dtype=float)


def phi_cen(centers: np.ndarray, A_ver: np.ndarray, sigma_c: float) -> np.ndarray:
    """φ_cen (G,) = exp(-d_cen² / 2σ_c²); zeros when A_ver is empty (σ_c: ``RankingConfig.sigma_c``)."""
    return np.exp(-d_cen(centers, A_ver) ** 2 / (2.0 * sigma_c ** 2))


def phi_near(centers: np.ndarray, A_ver: np.ndarray, sigma_n: float) -> np.ndarray:
    """φ_near (G,) = exp(-d_near² / 2σ_n²); zeros when A_ver is empty (σ_n: ``RankingConfig.sigma_n``)."""
    return np.exp(-d_near(centers, A_ver) ** 2 / (2.0 * sigma_n ** 2))


def grasp_score_Q(s, phi_cen_, phi_near_, lambdas: tuple[float, float, float]) -> np.ndarray:
    """Q(g) = λ1 s + λ2 φ_cen + λ3 φ_near, elementwise over (G,) arrays (or scalars); λ: ``RankingConfig.lambdas``."""
    l1, l2, l3 = lambdas
    return l1 * np.asarray(s, float) + l2 * np.asarray(phi_cen_, float) + l3 * np.asarray(phi_near_, float)


def on_affordance(candidates: list[GraspCandidate], A_ver: np.ndarray, gate: float | None) -> np.ndarray:
    """(G,) bool: every contact of the candidate (its centre when it has none) lies within ``gate`` (m)
    of A_ver (M, 3). All False when gate is None or A_ver is empty (plain Q(g) order)."""
    if gate is None or len(A_ver) == 0 or not candidates:
        return np.zeros(len(candidates), bool)
    pts = [c.contacts if c.contacts is not None else c.center[None] for c in candidates]
    d, _ = cKDTree(A_ver).query(np.concatenate(pts))
    ends = np.cumsum([len(p) for p in pts])
    return np.array([np.all(seg <= gate) for seg in np.split(d, ends[:-1])])


class RankedGrasp(NamedTuple):
    """One ranked grasp: (candidate, Q, terms). terms (all float()-able): s, phi_cen, phi_near,
    d_cen, d_near (m; nan when A_ver is empty), affordance_empty (bool), rank_by_Q (0-based position
    before the feasibility filter), feasibility_checked (bool: feasible_fn accepted it),
    on_affordance (bool: passed the affordance gate)."""

    candidate: GraspCandidate
    Q: float
    terms: dict[str, Any]


FeasibleFn = Callable[[GraspCandidate], "bool | ReachResult"]


def rank_grasps(candidates: list[GraspCandidate], affordance_points: np.ndarray | None,
                cfg: RankingConfig | None = None, feasible_fn: FeasibleFn | None = None) -> list[RankedGrasp]:
    """Rank candidates by Q(g) (descending, stable), keeping only those feasible_fn accepts. With
    ``cfg.affordance_gate`` set, candidates whose contacts lie on A_ver (:func:`on_affordance`) come first.

    candidates: G grasps; affordance_points: A_ver (M, 3) in the base frame (None/empty → φ = 0).
    feasible_fn(candidate) -> bool | ReachResult is called lazily in Q order (at most
    cfg.max_feasibility_checks calls; stops after cfg.top_k feasible grasps). It receives the
    GraspCandidate (pose ``T_base_grasp`` and opening ``width``); an IK on the panda_hand link wants
    T_base_hand = T_base_grasp @ invert(T_HAND_GRASP).
    """
    return rank_grasps_with_info(candidates, affordance_points, cfg, feasible_fn)[0]


def rank_grasps_with_info(candidates: list[GraspCandidate], affordance_points: np.ndarray | None,
                          cfg: RankingConfig | None = None, feasible_fn: FeasibleFn | None = None
                          ) -> tuple[list[RankedGrasp], dict[str, Any]]:
    """:func:`rank_grasps` plus a summary: n_candidates, affordance_empty, n_checked, n_infeasible,
    infeasible_reasons (reason -> count)."""
    cfg = cfg if cfg is not None else RankingConfig()
    A = _points(np.zeros((0, 3)) if affordance_points is None else affordance_points, "affordance_points")
    A = A[np.all(np.isfinite(A), axis=1)]
    empty = len(A) == 0
    info: dict[str, Any] = {"n_candidates": len(candidates), "affordance_empty": empty, "n_checked": 0,
                            "n_infeasible": 0, "infeasible_reasons": {}}
    if not candidates:
        return [], info
    C = np.stack([c.T_base_grasp[:3, 3] for c in candidates])
    s = np.array([c.quality for c in candidates], dtype=float)
    dc, dn = d_cen(C, A), d_near(C, A)
    pc, pn = phi_cen(C, A, cfg.sigma_c), phi_near(C, A, cfg.sigma_n)
    Q = grasp_score_Q(s, pc, pn, cfg.lambdas)
    gated = on_affordance(candidates, A, cfg.affordance_gate)
    order = np.lexsort((-Q, ~gated))           # on-affordance first (when gated), then Q descending
    info["n_on_affordance"] = int(gated.sum())
    out: list[RankedGrasp] = []
    for rank, o in enumerate(order):
        if feasible_fn is not None:
            if cfg.max_feasibility_checks is not None and info["n_checked"] >= cfg.max_feasibility_checks:
                break
            res = feasible_fn(candidates[o])
            info["n_checked"] += 1
            ok = bool(res.ok) if isinstance(res, ReachResult) else bool(res)
            reason = (res.reason if isinstance(res, ReachResult) else ("ok" if ok else "infeasible"))
            if not ok:
                info["n_infeasible"] += 1
                info["infeasible_reasons"][reason] = info["infeasible_reasons"].get(reason, 0) + 1
                continue
        terms = {"s": float(s[o]), "phi_cen": float(pc[o]), "phi_near": float(pn[o]),
                 "d_cen": float("nan") if empty else float(dc[o]), "d_near": float("nan") if empty else float(dn[o]),
                 "affordance_empty": empty, "rank_by_Q": rank, "feasibility_checked": feasible_fn is not None,
                 "on_affordance": bool(gated[o])}
        out.append(RankedGrasp(candidates[o], float(Q[o]), terms))
        if cfg.top_k is not None and len(out) >= cfg.top_k:
            break
    return out, info
