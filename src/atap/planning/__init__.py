"""Affordance-targeted view planning (paper Sec. IV.C): candidates V and feasible set V_t,
depth-consistency verification (S / U), visibility, NBV scores (q_ver, q̄, w±, Ĥ, ΔH, c_move),
termination (r_t), and :class:`ViewPlanner`, which combines them per step. Every view policy (ATAP's
and the baselines') takes a :class:`PlanContext` and returns a :class:`PlanDecision` (:mod:`atap.planning.policy`).

Never imports ``atap.sim``: reachability comes in through :class:`atap.robot.ReachabilityChecker`.
"""

from atap.planning.candidates import effective_min_elevation, feasibility_summary, feasible_views, view_candidates
from atap.planning.config import PlannerConfig, PlanningInputError
from atap.planning.nbv import (
    REASON_NO_AFFORDANCE,
    REASON_NO_FEASIBLE_VIEW,
    ViewPlanner,
    check_weights,
    conditional_weights,
    count_visible_unverified,
    disambiguation_gain,
    expected_posterior_entropy,
    expected_verification_gain,
    motion_cost,
    nbv_score,
    nbv_scores,
    q_ver,
    select_next_best_view,
)
from atap.planning.policy import GraspAffordance, PlanContext, PlanDecision, ViewPolicy
from atap.planning.termination import (
    REASON_BUDGET,
    REASON_VERIFIED,
    best_hypothesis,
    should_terminate,
    unverified_ratio,
)
from atap.planning.verification import depth_consistent, partition_affordance, verify_points
from atap.planning.visibility import build_occlusion_scene, in_frustum, visible, visible_from_views

__all__ = [
    "PlannerConfig", "PlanningInputError", "ViewPlanner", "ViewPolicy", "PlanContext", "PlanDecision", "GraspAffordance",
    "view_candidates", "feasible_views", "feasibility_summary", "effective_min_elevation",
    "depth_consistent", "verify_points", "partition_affordance",
    "build_occlusion_scene", "in_frustum", "visible", "visible_from_views",
    "check_weights", "q_ver", "count_visible_unverified", "expected_verification_gain", "conditional_weights",
    "expected_posterior_entropy", "disambiguation_gain", "motion_cost", "nbv_score", "nbv_scores",
    "select_next_best_view", "best_hypothesis", "unverified_ratio", "should_terminate",
    "REASON_VERIFIED", "REASON_BUDGET", "REASON_NO_AFFORDANCE", "REASON_NO_FEASIBLE_VIEW",
]
