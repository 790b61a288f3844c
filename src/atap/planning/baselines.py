"""Baseline and ablation view policies (paper Sec. V), drop-in replacements of :class:`ViewPlanner`.

Every policy is a :class:`~atap.planning.policy.ViewPolicy`: ``plan(ctx: PlanContext)`` returns a
:class:`PlanDecision`. All active ones share ATAP's candidate generator (:func:`view_candidates`),
feasibility checks (:func:`feasible_views`, visited-view removal) and budget T (``PlannerConfig.T``),
and the session's grasp generator and ranking. A decision may carry a
:class:`~atap.planning.policy.GraspAffordance`: the point set the session ranks grasps with instead of
ATAP's A_ver (``Session._affordance_for_grasp``).

| id | policy | views | stop | grasp ranked with |
|---|---|---|---|---|
| random-nbv | :class:`RandomViewPlanner` | uniform over V_t | ATAP's rule | ATAP's A_ver |
| atap-no-active | :class:`NoActivePlanner` | none (T = 0) | t = 0 | A^(k*) (imagined) |
| fixed-view | :class:`FixedViewPlanner` | none (T = 0) | t = 0 | visible predicted affordance |
| semantic-nbv | :class:`SemanticNBVPlanner` | max new visible target surface | affordance grounded / T | grounded affordance |
| recon-nbv | :class:`ReconNBVPlanner` | max volumetric IG (atap.planning.recon) | gain < min / T | ATAP's A_ver |

The oracle bound (reads simulator ground truth) lives in :mod:`atap.episode.oracle`.

Grounding (AffordGrasp-style, the substitute used by fixed-view and semantic-nbv, :func:`ground_affordance`):
affordance is predicted on the *observed* target points only — each observed point takes the label of
the nearest point of the best-supported registered completion (k* = argmax w), if that point lies
within ``label_tol``; no hidden geometry is imagined into the grasp target.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields, replace
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.observation import Observation
from atap.perception.types import Hypothesis
from atap.planning.candidates import feasibility_summary, feasible_views, view_candidates
from atap.planning.config import PlannerConfig, PlanningInputError
from atap.perception.registration import hypothesis_entropy
from atap.planning.nbv import REASON_NO_FEASIBLE_VIEW, ViewPlanner, motion_cost, visited_views
from atap.planning.policy import GraspAffordance, PlanContext, PlanDecision, ViewPolicy
from atap.planning.recon import ReconConfig, information_gain, integrate_tsdf, target_box, view_utility
from atap.planning.termination import REASON_BUDGET, unverified_ratio
from atap.planning.verification import depth_residual, partition_affordance, verify_points
from atap.planning.visibility import build_occlusion_scene, visible_from_views

#: Termination reasons of the baselines (besides "budget", "verified", "no_feasible_view").
REASON_FIXED_VIEW = "fixed_view"
REASON_UNOCCLUDED = "target_unoccluded"
REASON_LOW_GAIN = "low_gain"

#: GraspDecision.affordance_source values the baselines add to ATAP's "verified" / "best-hypothesis" / "none".
SOURCE_IMAGINED = "imagined"                      # A^(k*) of the best hypothesis, no verification (no-active)
SOURCE_VISIBLE_AFFORDANCE = "visible-affordance"  # observed points labelled affordance (fixed-view)
SOURCE_GROUNDED = "grounded"                      # affordance grounded on every observed point (semantic-nbv)
SOURCE_VISIBLE_TARGET = "visible-target"          # fallback: nothing grounded, best grasp on the visible target


@dataclass(frozen=True)
class GroundingConfig(DictConfig):
    """AffordGrasp-style grounding of the affordance on observed points (fixed-view, semantic-nbv)."""

    label_tol: float = 0.01
    """An observed point takes the part label of its nearest registered-completion point only when
    that point is within this distance (m); farther points stay unlabelled (not explained by the model)."""
    max_target_occlusion: float = 0.2
    """semantic-nbv stops once the target is unoccluded in the latest view: at most this share of the
    completed target surface the camera faces (self-occlusion removed) lies behind an observed surface
    (:func:`target_occlusion`)."""
    max_surface_points: int = 1500
    """semantic-nbv: the completion is subsampled (fixed stride) to at most this many points for scoring."""

    def __post_init__(self) -> None:
        if not self.label_tol > 0:
            raise ConfigError(f"GroundingConfig: label_tol must be > 0, got {self.label_tol!r}")
        if not 0.0 <= self.max_target_occlusion <= 1.0:
            raise ConfigError(f"GroundingConfig: max_target_occlusion must be in [0, 1], got {self.max_target_occlusion!r}")
        if not (isinstance(self.max_surface_points, int) and self.max_surface_points >= 10):
            raise ConfigError(f"GroundingConfig: max_surface_points must be an int >= 10, got {self.max_surface_points!r}")


@dataclass
class BaselinePlanDecision(PlanDecision):
    """A :class:`PlanDecision` with a baseline's own per-candidate score terms.

    scores: arrays over V_t (M,) — e.g. "gain", "q_sem", "new_visible", "c_move", "total" — plus
    "candidate_index" (M,).
    """

    method: str = ""

    def chosen_scores(self) -> dict | None:
        """All 1-D score terms of v* (floats), or None."""
        if self.scores is None or self.next_index is None:
            return None
        j = int(np.nonzero(self.scores["candidate_index"] == self.next_index)[0][0])
        return {k: float(v[j]) for k, v in self.scores.items()
                if k != "candidate_index" and np.ndim(v) == 1 and len(v) > j}

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["method"] = self.method
        if self.grasp_affordance is not None:
            d["grasp_affordance"] = {"n": int(len(self.grasp_affordance.points)), "source": self.grasp_affordance.source}
        return d


def as_baseline_decision(dec: PlanDecision, **extra) -> BaselinePlanDecision:
    """Copy a ViewPlanner decision into a :class:`BaselinePlanDecision` (extra fields set)."""
    return BaselinePlanDecision(**{**{f.name: getattr(dec, f.name) for f in fields(PlanDecision)}, **extra})


def atap_partition(hypotheses: Sequence[Hypothesis], weights: np.ndarray, frames: Sequence[Observation],
                   cfg: PlannerConfig, H_t: float | None = None
                   ) -> tuple[list[np.ndarray], list[np.ndarray], float, int, float]:
    """ATAP's verification state for the trace and the shared grasp pipeline: (S, U, r_t, k*, H_t)
    (H_t: perception's, else H(w))."""
    if len(hypotheses) == 0:
        return [], [], 1.0, 0, 0.0
    w = np.asarray(weights, float).reshape(-1)
    parts = [partition_affordance(h, frames, cfg.eps_d) for h in hypotheses]
    S, U = [p[0] for p in parts], [p[1] for p in parts]
    r_t, k = unverified_ratio(S, U, w, cfg.eps)
    return S, U, float(r_t), int(k), float(hypothesis_entropy(w) if H_t is None else H_t)


def open_step(ctx: PlanContext, cfg: PlannerConfig, method: str) -> BaselinePlanDecision:
    """The baselines' (and the oracle's) common first part of a step: check the inputs and compute ATAP's
    verification state (timed as "verification") into a not-yet-terminated decision."""
    check_plan_inputs(ctx.hypotheses, ctx.weights, ctx.frames)
    timings = {"verification": 0.0, "feasibility": 0.0, "view_scoring": 0.0}
    t0 = time.perf_counter()
    S, U, r_t, k, H = atap_partition(ctx.hypotheses, ctx.weights, ctx.frames, cfg, ctx.H_t)
    timings["verification"] = time.perf_counter() - t0
    return BaselinePlanDecision(t=int(ctx.t), terminate=False, reason=None, r_t=r_t, H_t=H, k_star=k, S=S, U=U,
                                timings=timings, method=method)


def feasible_candidates(target_centroid: np.ndarray, frames: Sequence[Observation], checker, cfg: PlannerConfig
                        ) -> tuple[np.ndarray, np.ndarray, list]:
    """ATAP's V and V_t: (candidates (|V|, 4, 4), feasible indices minus visited views, ReachResults)."""
    cands = view_candidates(target_centroid, cfg)
    feas, reach = feasible_views(cands, checker)
    if len(feas):
        feas = feas[~visited_views(cands[feas], frames, cfg)]
    return cands, feas, reach


def stop_at_budget_or_sample_views(dec, ctx: PlanContext, cfg: PlannerConfig) -> bool:
    """Shared tail of the baselines' stop checks: stop at t ≥ T ("budget"); else sample V and V_t into
    ``dec`` (timed as "feasibility") and stop when V_t is empty ("no_feasible_view"). True = stop."""
    if ctx.t >= cfg.T:
        dec.terminate, dec.reason = True, REASON_BUDGET
        return True
    t0 = time.perf_counter()
    cands, feas, reach = feasible_candidates(ctx.centroid, ctx.frames, ctx.checker, cfg)
    dec.timings["feasibility"] = time.perf_counter() - t0
    dec.candidates, dec.feasible, dec.reach = cands, feas, reach
    if len(feas) == 0:
        dec.terminate, dec.reason = True, REASON_NO_FEASIBLE_VIEW
        dec.message = f"none of {len(cands)} candidates is reachable {feasibility_summary(reach)}"
        return True
    return False


def affordance_membership(hyp: Hypothesis) -> np.ndarray:
    """(N,) bool over ``hyp.points``: the registered completion points that belong to A^(k)
    (A^(k) is an exact subset of the registered points)."""
    P = np.asarray(hyp.points, float).reshape(-1, 3)
    A = np.asarray(hyp.affordance_points, float).reshape(-1, 3)
    if len(P) == 0 or len(A) == 0:
        return np.zeros(len(P), bool)
    d, _ = cKDTree(A).query(P)
    return d < 1e-7


def ground_affordance(points: np.ndarray, hyp: Hypothesis | None, label_tol: float) -> np.ndarray:
    """(N,) bool: observed points (N, 3) labelled affordance by nearest-neighbour label transfer from
    the registered completion ``hyp.points`` (label = that of the nearest completion point, kept only
    when it is within ``label_tol`` m). The AffordGrasp-style prediction on the visible points only."""
    p = np.asarray(points, float).reshape(-1, 3)
    if hyp is None or len(p) == 0 or len(hyp.points) == 0:
        return np.zeros(len(p), bool)
    member = affordance_membership(hyp)
    if not member.any():
        return np.zeros(len(p), bool)
    d, idx = cKDTree(np.asarray(hyp.points, float)).query(p)
    return member[idx] & (d <= label_tol)


def check_plan_inputs(hypotheses, weights, frames) -> None:
    """Raise PlanningInputError when there is no frame or the weights do not match the hypotheses."""
    if len(frames) == 0:
        raise PlanningInputError("no frames: pass at least the initial observation")
    if len(hypotheses) != len(np.asarray(weights).reshape(-1)):
        raise PlanningInputError(f"{np.size(weights)} weights for {len(hypotheses)} hypotheses")


class RandomViewPlanner(ViewPlanner):
    """``random-nbv``: a uniformly random feasible candidate each step; ATAP's termination rule and grasp."""

    method_id = "random-nbv"

    def __init__(self, cfg: PlannerConfig | None = None, rng: np.random.Generator | None = None) -> None:
        super().__init__(cfg)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def plan(self, ctx: PlanContext) -> PlanDecision:
        dec = super().plan(ctx)
        if dec.terminate or dec.feasible is None or len(dec.feasible) == 0:
            return dec
        j = int(self.rng.integers(len(dec.feasible)))
        dec.next_index = int(dec.feasible[j])
        dec.next_view = dec.candidates[dec.next_index].copy()
        return dec


class NoActivePlanner(ViewPlanner):
    """``atap-no-active`` (ablation "w/o active perception"): ATAP's perception at t = 0, no view change
    (T = 0), grasp ranked with the imagined affordance A^(k*) of the best-supported hypothesis — the
    whole predicted set, verified or not (the paper: "imagined affordance geometry alone")."""

    method_id = "atap-no-active"

    def __init__(self, cfg: PlannerConfig | None = None) -> None:
        super().__init__(replace(PlannerConfig() if cfg is None else cfg, T=0))

    def plan(self, ctx: PlanContext) -> PlanDecision:
        dec = super().plan(ctx)
        A = ctx.hypotheses[dec.k_star].affordance_points if ctx.hypotheses else np.zeros((0, 3))
        note = "" if len(A) else "fallback: A^(k*) is empty; grasp ranked by quality only"
        return as_baseline_decision(dec, method=self.method_id,
                                    grasp_affordance=GraspAffordance(A, SOURCE_IMAGINED, note))


class FixedViewPlanner(ViewPolicy):
    """``fixed-view`` (AffordGrasp-style, the paper's "AffordGrasp" row): affordance reasoning on the
    initial observation only. No view change (terminates at t = 0 with reason "fixed_view") and no
    imagination of hidden geometry in the grasp target: the affordance is predicted on the observed
    target points (:func:`ground_affordance` with the best-supported registration), and grasps are
    ranked with that *visible* predicted affordance. If no observed point is labelled affordance, the
    grasp is the best-quality grasp on the visible target (source "visible-target", noted)."""

    method_id = "fixed-view"

    def __init__(self, cfg: PlannerConfig | None = None, grounding: GroundingConfig | None = None) -> None:
        self.cfg = PlannerConfig() if cfg is None else cfg
        self.grounding = GroundingConfig() if grounding is None else grounding

    def plan(self, ctx: PlanContext) -> BaselinePlanDecision:
        t0 = time.perf_counter()
        dec = open_step(ctx, self.cfg, self.method_id)
        P = np.asarray(ctx.target_points, float)
        lab = ground_affordance(P, ctx.hypotheses[dec.k_star] if ctx.hypotheses else None, self.grounding.label_tol)
        if lab.any():
            dec.grasp_affordance = GraspAffordance(P[lab], SOURCE_VISIBLE_AFFORDANCE,
                                                   f"fixed-view: {int(lab.sum())} observed points labelled affordance")
        else:
            dec.grasp_affordance = GraspAffordance(
                np.zeros((0, 3)), SOURCE_VISIBLE_TARGET,
                "fallback: no visible affordance in the initial view; best grasp on the visible target")
        dec.terminate, dec.reason = True, REASON_FIXED_VIEW
        dec.timings = {"verification": time.perf_counter() - t0}
        return dec


def target_occlusion(surface: np.ndarray, hyp: Hypothesis | None, frame, cfg: PlannerConfig,
                     margin: float = 0.02) -> float:
    """Share of the target surface (N, 3) that ``frame``'s camera faces (in the frustum and not hidden
    by the completion mesh itself) with an observed surface more than ``margin`` (m) in front of it:
    what other objects hide. Pixels without valid depth are left out; 0 when none remains."""
    if len(surface) == 0:
        return 0.0
    faces = visible_from_views(surface, np.asarray(frame.T_base_cam, float)[None], np.asarray(frame.K, float),
                               tuple(frame.shape), build_occlusion_scene((), hyp), cfg.visibility_tol, cfg.near,
                               cfg.far)[0]
    res = depth_residual(surface[faces], frame)
    res = res[np.isfinite(res)]
    return float(np.mean(res > margin)) if len(res) else 0.0


class SemanticNBVPlanner(ViewPolicy):
    """``semantic-nbv`` (APeG-like target-visibility NBV, the paper's "Semantic NBV" row).

    Stop rule: the target is unoccluded in the latest view, i.e. :func:`target_occlusion` of the
    best-supported completion P̂ ≤ ``max_target_occlusion`` ("target_unoccluded"), or t ≥ T
    ("budget"). Like APeG it moves while the target is partly hidden and knows nothing of the
    affordance while choosing views. At the stop, the affordance is grounded (:func:`ground_affordance`)
    on all observed target points and the grasp is ranked on it (source "grounded"; none grounded:
    the best grasp on the visible target, a recorded fallback).
    View objective (target, not affordance): q_sem(v) = |{p ∈ P̂ not yet observed : visible(p, v, B_t)}| / |P̂|,
    "observed" = depth-consistent in an acquired frame (ATAP's verification test), visible = ATAP's
    visibility (FoV + boxes B_t + the completion's own mesh); v* = argmax_{V_t} q_sem(v) − w_c c_move(v)
    with ATAP's w_c and c_move.
    """

    method_id = "semantic-nbv"

    def __init__(self, cfg: PlannerConfig | None = None, grounding: GroundingConfig | None = None) -> None:
        self.cfg = PlannerConfig() if cfg is None else cfg
        self.grounding = GroundingConfig() if grounding is None else grounding

    def plan(self, ctx: PlanContext) -> BaselinePlanDecision:
        cfg, gcfg, frames = self.cfg, self.grounding, ctx.frames
        t0 = time.perf_counter()
        dec = open_step(ctx, cfg, self.method_id)
        timings = dec.timings
        hyp = ctx.hypotheses[dec.k_star] if ctx.hypotheses else None
        P = np.asarray(ctx.target_points, float)
        lab_all = ground_affordance(P, hyp, gcfg.label_tol)
        surf = np.asarray(hyp.points, float) if hyp is not None else np.zeros((0, 3))
        if len(surf) > gcfg.max_surface_points:
            surf = surf[:: int(np.ceil(len(surf) / gcfg.max_surface_points))]
        last = frames[-1]
        occlusion = target_occlusion(surf, hyp, last, cfg)
        timings["verification"] = time.perf_counter() - t0
        dec.message = f"target occlusion in the latest view {occlusion:.2f} (stop at ≤ {gcfg.max_target_occlusion:.2f})"
        if lab_all.any():
            dec.grasp_affordance = GraspAffordance(P[lab_all], SOURCE_GROUNDED,
                                                   f"semantic-nbv: {int(lab_all.sum())} observed points grounded as "
                                                   "affordance")
        else:
            dec.grasp_affordance = GraspAffordance(np.zeros((0, 3)), SOURCE_VISIBLE_TARGET,
                                                   "fallback: affordance never grounded; best grasp on the visible target")
        if occlusion <= gcfg.max_target_occlusion:
            dec.terminate, dec.reason = True, REASON_UNOCCLUDED
            return dec
        if stop_at_budget_or_sample_views(dec, ctx, cfg):
            return dec
        cands, feas = dec.candidates, dec.feasible
        t0 = time.perf_counter()
        T_feas = cands[feas]
        unseen = surf[~verify_points(surf, frames, cfg.eps_d)] if len(surf) else surf
        if len(unseen):
            vis = visible_from_views(unseen, T_feas, np.asarray(last.K, float), tuple(last.shape),
                                     build_occlusion_scene(ctx.boxes, hyp), cfg.visibility_tol, cfg.near, cfg.far)
            n_new = vis.sum(axis=1)
        else:
            n_new = np.zeros(len(T_feas), int)
        q_sem = n_new / max(len(surf), 1)
        c = motion_cost(np.asarray(last.T_base_cam, float), T_feas, cfg).reshape(-1)
        total = q_sem - cfg.w_c * c
        j = int(np.argmax(total))
        timings["view_scoring"] = time.perf_counter() - t0
        dec.scores = {"q_sem": q_sem, "new_visible": n_new.astype(float), "c_move": c, "total": total,
                      "candidate_index": feas, "target_occlusion": np.full(len(feas), occlusion)}
        dec.next_index, dec.next_view = int(feas[j]), cands[feas[j]].copy()
        return dec


class ReconNBVPlanner(ViewPolicy):
    """``recon-nbv`` (Breyer et al. 2022 / active_grasp volumetric IG, the paper's "Recon. NBV" row).

    Each step: TSDF of all frames (40³ over 0.3 m around the target centroid), IG g(v) of every
    feasible candidate (:func:`atap.planning.recon.information_gain`, target box = observed target
    cloud's AABB + padding), v* = argmax of active_grasp's utility g/Σg − c/Σc (unit cost by default:
    v* = argmax g). Stops when max g < ``min_gain`` ("low_gain"), at t ≥ T ("budget") or when no view
    is feasible. The grasp then uses ATAP's own affordance pipeline on the accumulated cloud:
    A_ver = S^(k*) (verified points of the best hypothesis), falling back to A^(k*) when nothing is
    verified — exactly what the session does for ATAP (no grasp_affordance override).
    """

    method_id = "recon-nbv"

    def __init__(self, cfg: PlannerConfig | None = None, recon: ReconConfig | None = None) -> None:
        self.cfg = PlannerConfig() if cfg is None else cfg
        self.recon = ReconConfig() if recon is None else recon

    def plan(self, ctx: PlanContext) -> BaselinePlanDecision:
        cfg, rc, frames = self.cfg, self.recon, ctx.frames
        dec = open_step(ctx, cfg, self.method_id)
        timings = dec.timings
        if len(ctx.target_points) == 0:
            raise PlanningInputError("recon-nbv needs the observed target points (PlanContext.target_points) for "
                                     "the target box")
        if stop_at_budget_or_sample_views(dec, ctx, cfg):
            return dec
        cands, feas = dec.candidates, dec.feasible
        t0 = time.perf_counter()
        last = frames[-1]
        grid = integrate_tsdf(frames, ctx.centroid, rc, depth_trunc=cfg.far)
        lo, hi = target_box(ctx.target_points, rc.bbox_padding)
        lo, hi = np.maximum(lo, grid.origin), np.minimum(hi, grid.origin + rc.length)
        T_feas = cands[feas]
        gains = information_gain(grid, T_feas, np.asarray(last.K, float), tuple(last.shape), lo, hi, rc)
        c_move = motion_cost(np.asarray(last.T_base_cam, float), T_feas, cfg).reshape(-1)
        costs = np.ones(len(T_feas)) if rc.cost == "unit" else c_move
        util = view_utility(gains, costs, rc.cost_weight)
        j = int(np.argmax(util))
        timings["view_scoring"] = time.perf_counter() - t0   # TSDF integration + IG ray marching
        dec.scores = {"gain": gains.astype(float), "cost": costs.astype(float), "c_move": c_move, "total": util,
                      "candidate_index": feas}
        if float(gains.max()) < rc.min_gain:
            dec.terminate, dec.reason = True, REASON_LOW_GAIN
            dec.message = f"recon-nbv: best information gain {int(gains.max())} < min_gain {rc.min_gain:g} voxels"
            return dec
        dec.next_index, dec.next_view = int(feas[j]), cands[feas[j]].copy()
        return dec


__all__ = [
    "BaselinePlanDecision", "GroundingConfig", "RandomViewPlanner", "NoActivePlanner", "FixedViewPlanner",
    "SemanticNBVPlanner", "ReconNBVPlanner", "ground_affordance", "affordance_membership", "atap_partition",
    "feasible_candidates", "as_baseline_decision", "check_plan_inputs", "open_step", "REASON_FIXED_VIEW", "REASON_UNOCCLUDED", "REASON_LOW_GAIN",
    "SOURCE_IMAGINED", "SOURCE_VISIBLE_AFFORDANCE", "SOURCE_GROUNDED", "SOURCE_VISIBLE_TARGET",
]
