"""What a session saw and decided at one step, with its arrays: the public trace for viewers.

``session.add_observer(fn)`` makes the session call ``fn(StepSnapshot)`` at the end of every step
(and of ``force_grasp``). A snapshot holds only what the planner itself saw and computed: the latest
frame, the accumulated clouds, the occluder boxes, the hypotheses with their verification partition,
the scored candidate views and, at the grasp step, the top-ranked grasp candidates. No simulator
ground truth is in it. Snapshots are built only when an observer is registered, so the benchmark pays
nothing for them; the JSON trace (``StepRecord``) stays the compact record of the same step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from atap.episode.decisions import GraspDecision, NextView
from atap.grasping.ranking import RankedGrasp
from atap.observation import Observation
from atap.perception.types import Box

SNAPSHOT_TOP_GRASPS = 10  #: grasp candidates a GraspSnapshot keeps (the first of the ranking order)


@dataclass(frozen=True)
class HypothesisSnapshot:
    """One registration hypothesis h_k as the planner held it at step t.

    points: (P, 3) registered completion (base frame); affordance: (A, 3) A_t^(k);
    verified: (A,) bool S_t^(k) (all False where the policy did not partition it)."""

    points: np.ndarray
    affordance: np.ndarray
    verified: np.ndarray
    w: float
    rho: float
    alpha: float


@dataclass(frozen=True)
class ViewScores:
    """The candidate views V of step t and the scores of the feasible ones V_t.

    candidates: (V, 4, 4) T_base_cam; feasible: (F,) indices into candidates; total: (F,) the view
    score; terms: name -> (F,) score terms (ΔH, q̄, c_move, ...); chosen: index of v* or None."""

    candidates: np.ndarray
    feasible: np.ndarray
    total: np.ndarray
    terms: dict[str, np.ndarray] = field(default_factory=dict)
    chosen: int | None = None


@dataclass(frozen=True)
class GraspSnapshot:
    """The grasp step: the affordance set the grasp was ranked with and the top candidates.

    affordance: (M, 3) A_ver (or the fallback named by ``source``); top: the first candidates of the
    ranking order (before the robot's feasibility filter), each with Q(g) and its terms."""

    affordance: np.ndarray
    source: str
    top: list[RankedGrasp]


@dataclass(frozen=True)
class StepSnapshot:
    """Step t of a session: inputs, perception state, view scores and the decision.

    record: the step's JSON trace record (``StepRecord.to_dict()``); observation: the latest frame;
    target_points: (N, 3) accumulated target cloud P_obs; scene_points: (M, 3) observed non-target
    points near the target; boxes: occluder boxes B_t; k_star: best hypothesis; views: None when the
    step scored no view; grasps: set at the grasp step only."""

    t: int
    record: dict
    observation: Observation
    target_points: np.ndarray
    scene_points: np.ndarray
    boxes: list[Box]
    hypotheses: list[HypothesisSnapshot]
    k_star: int
    H_t: float
    decision: NextView | GraspDecision
    views: ViewScores | None = None
    grasps: GraspSnapshot | None = None


Observer = Callable[[StepSnapshot], None]


def hypothesis_snapshots(state, plan) -> list[HypothesisSnapshot]:
    """HypothesisSnapshot per hypothesis of a PerceptionState, with the plan's verified masks S."""
    out = []
    for k, (h, w) in enumerate(zip(state.hypotheses, state.weights)):
        n = len(h.affordance_points)
        S = plan.S[k] if plan is not None and plan.S and k < len(plan.S) and len(plan.S[k]) == n else np.zeros(n, bool)
        out.append(HypothesisSnapshot(points=h.points, affordance=h.affordance_points, verified=np.asarray(S, bool),
                                      w=float(w), rho=float(h.rho), alpha=float(h.alpha)))
    return out


def view_scores(plan) -> ViewScores | None:
    """ViewScores of a PlanDecision, or None when it scored no candidate."""
    if plan is None or plan.candidates is None or plan.scores is None:
        return None
    sc = plan.scores
    terms = {k: np.asarray(v) for k, v in sc.items()
             if k not in ("candidate_index", "total") and np.ndim(v) == 1 and len(v) == len(sc["candidate_index"])}
    return ViewScores(candidates=np.asarray(plan.candidates), feasible=np.asarray(sc["candidate_index"], int),
                      total=np.asarray(sc["total"], float), terms=terms, chosen=plan.next_index)
