"""The view-policy contract: a frozen :class:`PlanContext` in, a :class:`PlanDecision` out.

ATAP's :class:`~atap.planning.nbv.ViewPlanner`, every baseline (:mod:`atap.planning.baselines`) and the
oracle (:mod:`atap.episode.oracle`) are :class:`ViewPolicy` subclasses. The session builds one
PlanContext per step from its perception state; a policy reads only that. A new baseline is one
ViewPolicy subclass plus one registry line in :mod:`atap.episode.methods`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from atap.observation import Observation
from atap.perception.types import Box, Hypothesis
from atap.planning.candidates import feasibility_summary
from atap.robot import ReachabilityChecker, ReachResult


@dataclass(frozen=True)
class GraspAffordance:
    """The point set the session ranks grasps with instead of ATAP's A_ver.

    points: (N, 3) base frame (may be empty: grasp quality only); source: the GraspDecision's
    ``affordance_source``; note: a trace note ("" for none)."""

    points: np.ndarray
    source: str
    note: str = ""


@dataclass(frozen=True)
class PlanContext:
    """What a view policy sees at step t.

    hypotheses: K registration hypotheses h_k; weights: (K,) w_k; frames: the frames acquired up to t
    (≥ 1); boxes: occluder boxes B_t; target_points: (N, 3) observed target cloud P_obs (base frame);
    checker: reachability of camera poses; t: view count; H_t: hypothesis entropy (Eq. 5) from
    perception; stop_on_verified: False makes ATAP's planner report "verified" and keep choosing views
    (grasp-aware verification decides the stop); target_centroid: (3,) centre of the candidate sphere
    (default: the mean of target_points); T_base_cam / K / image_shape: the camera that takes the next
    frame (default: that of the latest frame)."""

    hypotheses: Sequence[Hypothesis]
    weights: np.ndarray
    frames: Sequence[Observation]
    boxes: Sequence[Box]
    checker: ReachabilityChecker
    t: int
    target_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    H_t: float | None = None
    stop_on_verified: bool = True
    target_centroid: np.ndarray | None = None
    T_base_cam: np.ndarray | None = None
    K: np.ndarray | None = None
    image_shape: tuple[int, int] | None = None

    @property
    def centroid(self) -> np.ndarray:
        """(3,) the candidate sphere's centre."""
        if self.target_centroid is not None:
            return np.asarray(self.target_centroid, float)
        return np.asarray(self.target_points, float).mean(axis=0)


@dataclass
class PlanDecision:
    """Output of one view-policy step (:meth:`ViewPolicy.plan`).

    terminate / reason: stop the NBV loop and why ("verified", "budget", "no_affordance" when
    A^(k*) is empty, "no_feasible_view" when V_t is empty), or (False, None).
    r_t, H_t, k_star: unverified ratio (the one termination used, see ``PlannerConfig.r_t_scope``),
    hypothesis entropy and best hypothesis at step t; r_t_all: r_t over all of A^(k*) (the paper's Eq.).
    S, U: per-hypothesis (|A^(k)|,) bool masks; A^ver = S[k_star] guides the grasp.
    candidates: (|V|, 4, 4) all candidates (None when terminated before sampling);
    feasible: (|V_t|,) indices of V_t into candidates; reach: ReachResult per candidate.
    next_index / next_view: chosen v* (index into candidates, (4, 4) T_base_cam) or None.
    scores: NBV terms over V_t (see :func:`nbv_scores`) plus "candidate_index" (|V_t|,).
    timings: seconds for "verification", "feasibility", "view_scoring".
    message: human-readable note (e.g. the fix hint when no view is feasible).
    grasp_affordance: a baseline's own grasp affordance, or None (the session uses ATAP's A_ver).
    """

    t: int
    terminate: bool
    reason: str | None
    r_t: float
    H_t: float
    k_star: int
    S: list[np.ndarray]
    U: list[np.ndarray]
    candidates: np.ndarray | None = None
    feasible: np.ndarray | None = None
    reach: list[ReachResult] = field(default_factory=list)
    next_index: int | None = None
    next_view: np.ndarray | None = None
    scores: dict[str, np.ndarray] | None = None
    timings: dict[str, float] = field(default_factory=dict)
    message: str = ""
    r_t_all: float | None = None
    verified: bool = False
    """The verification condition (r_t < τ_r ∧ H_t < τ_H) held; with ``stop_on_verified=False`` the
    planner reports it here and keeps choosing views (the caller decides whether to stop)."""
    grasp_affordance: GraspAffordance | None = None

    @property
    def n_candidates(self) -> int:
        """|V|, or 0 when no candidates were sampled."""
        return 0 if self.candidates is None else len(self.candidates)

    @property
    def n_feasible(self) -> int:
        """|V_t|, or 0 when no candidates were sampled."""
        return 0 if self.feasible is None else len(self.feasible)

    def chosen_scores(self) -> dict[str, float | list[float]] | None:
        """Score breakdown of v* (q_ver per hypothesis, q̄, ΔH, c_move, total), or None."""
        if self.scores is None or self.next_index is None:
            return None
        j = int(np.nonzero(self.scores["candidate_index"] == self.next_index)[0][0])
        return {"q_ver": self.scores["q_ver"][:, j].tolist(), "q_bar": float(self.scores["q_bar"][j]),
                "delta_H": float(self.scores["delta_H"][j]), "H_hat": float(self.scores["H_hat"][j]),
                "c_move": float(self.scores["c_move"][j]), "total": float(self.scores["total"][j])}

    def to_dict(self) -> dict:
        """JSON-able summary for the episode trace (no per-candidate arrays)."""
        return {
            "t": self.t, "terminate": self.terminate, "reason": self.reason, "r_t": self.r_t,
            "r_t_all": self.r_t_all, "H_t": self.H_t,
            "k_star": self.k_star, "n_verified": [int(s.sum()) for s in self.S],
            "n_unverified": [int(u.sum()) for u in self.U], "n_candidates": self.n_candidates,
            "n_feasible": self.n_feasible, "feasibility": feasibility_summary(self.reach),
            "next_index": self.next_index,
            "next_view": None if self.next_view is None else self.next_view.tolist(),
            "chosen": self.chosen_scores(), "timings": dict(self.timings), "message": self.message,
        }



class ViewPolicy(ABC):
    """A view policy: ``plan(ctx)`` decides the next view or the stop at each step."""

    method_id: str = ""

    @abstractmethod
    def plan(self, ctx: PlanContext) -> PlanDecision:
        """One planning step on ``ctx``."""
