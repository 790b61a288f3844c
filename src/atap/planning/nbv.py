"""Affordance-targeted next-best-view scoring (paper Sec. IV.C) and the :class:`ViewPlanner`.

Arrays over hypotheses × candidates are (K, M); over candidates (M,). Entropies use the natural
log (τ_H is in nats) with 0 log 0 = 0.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from atap.errors import UnreachableViewError
from atap.observation import Observation
from atap.perception.registration import hypothesis_entropy
from atap.perception.types import Box, Hypothesis
from atap.planning.candidates import feasibility_summary, feasible_views, view_candidates
from atap.planning.config import PlannerConfig, PlanningInputError
from atap.planning.policy import PlanContext, PlanDecision, ViewPolicy
from atap.planning.termination import REASON_VERIFIED, should_terminate, unverified_ratio
from atap.planning.verification import depth_evidence, depth_residual
from atap.planning.visibility import build_occlusion_scene, visible, visible_from_views


# ----------------------------------------------------------------------------------------------
# Equations
# ----------------------------------------------------------------------------------------------

def check_weights(w: np.ndarray, atol: float = 1e-6) -> np.ndarray:
    """Validate hypothesis weights w (K,): finite, >= 0, Σ w_k = 1. Returns them as float (K,)."""
    w = np.asarray(w, float).reshape(-1)
    if len(w) == 0 or not np.all(np.isfinite(w)) or np.any(w < 0) or abs(w.sum() - 1.0) > atol:
        raise PlanningInputError(
            f"hypothesis weights must be K >= 1 finite non-negative numbers summing to 1, got {w}; "
            "normalise the reliabilities rho_k with the softmax of Eq. (hypothesis_weights)")
    return w


def q_ver(n_visible_unverified: np.ndarray, n_affordance: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """q_ver^(k)(v) = 1/(|A^(k)| + ε) Σ_{p ∈ U^(k)} 1[visible(p, v, B_t)]: (K, M).

    n_visible_unverified: (K, M) counts of unverified points visible from each candidate;
    n_affordance: (K,) |A^(k)_t|.
    """
    n = np.asarray(n_visible_unverified, float)
    a = np.asarray(n_affordance, float).reshape(-1)
    if n.ndim != 2 or n.shape[0] != len(a):
        raise PlanningInputError(f"counts must be (K, M) with K = len(n_affordance) = {len(a)}, got {n.shape}")
    return n / (a[:, None] + eps)


def count_visible_unverified(hypotheses: Sequence[Hypothesis], U: Sequence[np.ndarray], boxes: Sequence[Box],
                             T_base_cams: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                             cfg: PlannerConfig) -> np.ndarray:
    """Σ_{p ∈ U^(k)} 1[visible(p, v, B_t)] for every hypothesis and candidate: (K, M) int.

    See :func:`visible_unverified` (this is its first output)."""
    return visible_unverified(hypotheses, U, boxes, T_base_cams, K, shape, cfg)[0]


def visible_unverified(hypotheses: Sequence[Hypothesis], U: Sequence[np.ndarray], boxes: Sequence[Box],
                       T_base_cams: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                       cfg: PlannerConfig) -> tuple[np.ndarray, list[np.ndarray]]:
    """(counts (K, M) int, reachable: per hypothesis a (|A^(k)|,) bool mask).

    counts[k, m] = Σ_{p ∈ U^(k)} 1[visible(p, v_m, B_t)]; reachable[k] marks the unverified points
    of A^(k) that at least one of the M candidates would see. One RayScene per hypothesis (boxes B_t
    + that hypothesis's completed mesh); all M candidates' rays to the points of U^(k) are cast in one
    call. U: per-hypothesis (|A^(k)|,) bool masks.
    """
    T = np.asarray(T_base_cams, float)
    out = np.zeros((len(hypotheses), len(T)), dtype=int)
    reachable = []
    for k, (hyp, u) in enumerate(zip(hypotheses, U, strict=True)):
        u = np.asarray(u, bool)
        reach = np.zeros(len(u), bool)
        reachable.append(reach)
        pts = np.asarray(hyp.affordance_points, float).reshape(-1, 3)[u]
        if len(pts) == 0 or len(T) == 0:
            continue
        scene = build_occlusion_scene(boxes, hyp)
        vis = visible_from_views(pts, T, K, shape, scene, cfg.visibility_tol, cfg.near, cfg.far)
        out[k] = vis.sum(axis=1)
        reach[np.flatnonzero(u)] = vis.any(axis=0)
    return out, reachable


def reachable_unverified_ratio(S: np.ndarray, reachable: np.ndarray, eps: float = 1e-6) -> float:
    """r_t over the verifiable part of A^(k*): |U ∩ R| / (|S| + |U ∩ R| + ε).

    S: (|A^(k*)|,) verified mask; reachable: (|A^(k*)|,) unverified points some feasible, unvisited
    candidate would see (:func:`visible_unverified`), minus those a frame already saw through
    (the seen-through mask of :func:`~atap.planning.verification.depth_evidence`). Points no candidate can observe (the
    underside on the table, faces behind fixed clutter) or already refuted are excluded: no view can
    verify them. Nothing verified gives 1: an affordance with no verified point is not verified."""
    n_s, n_r = int(np.sum(S)), int(np.sum(reachable))
    return n_r / (n_s + n_r + eps) if n_s else 1.0


def occluded_against_model(points: np.ndarray, frames: Sequence[Observation], occluders, cfg: PlannerConfig
                           ) -> np.ndarray:
    """(N,) bool: points (N, 3) that an acquired frame should have seen under the model (visible from
    its pose through ``occluders``, the RayScene of B_t and the hypothesis' mesh) but whose pixel shows
    a surface more than ε_d in front of them. Like a point the camera saw past, the depth there
    contradicts the hypothesis, so no later view verifies it under that hypothesis."""
    p = np.asarray(points, float).reshape(-1, 3)
    out = np.zeros(len(p), bool)
    for f in frames:
        r = depth_residual(p, f)
        with np.errstate(invalid="ignore"):
            idx = np.flatnonzero(~out & (r > cfg.eps_d))
        if len(idx):
            seen = visible(p[idx], f.T_base_cam, f.K, f.shape, occluders, cfg.visibility_tol, cfg.near, cfg.far)
            out[idx[seen]] = True
    return out


def expected_verification_gain(w: np.ndarray, q: np.ndarray) -> np.ndarray:
    """q̄(v) = Σ_k w_k q_ver^(k)(v): (M,). w: (K,); q: (K, M)."""
    return np.asarray(w, float) @ np.asarray(q, float)


def conditional_weights(w: np.ndarray, q: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """w⁺_k(v) = w_k q_ver^(k)(v) / q̄(v),  w⁻_k(v) = w_k (1 − q_ver^(k)(v)) / (1 − q̄(v)): (K, M) each.

    q̄ is clipped to [ε, 1 − ε] in the denominators only (so q̄ = 0 gives w⁺ = 0, and q̄ = 1
    gives w⁻ = 0, instead of 0/0).
    """
    w = np.asarray(w, float).reshape(-1, 1)
    q = np.asarray(q, float)
    qbar = np.clip(expected_verification_gain(w[:, 0], q), eps, 1.0 - eps)
    return w * q / qbar, w * (1.0 - q) / (1.0 - qbar)


def expected_posterior_entropy(w: np.ndarray, q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Ĥ_{t+1}(v) = q̄(v) H(w⁺) + (1 − q̄(v)) H(w⁻): (M,). w: (K,); q: (K, M)."""
    qbar = expected_verification_gain(w, q)
    w_plus, w_minus = conditional_weights(w, q, eps)
    return qbar * hypothesis_entropy(w_plus) + (1.0 - qbar) * hypothesis_entropy(w_minus)


def disambiguation_gain(H_t: float, H_hat: np.ndarray) -> np.ndarray:
    """ΔH(v) = H_t − Ĥ_{t+1}(v): (M,)."""
    return float(H_t) - np.asarray(H_hat, float)


def motion_cost(T_cur: np.ndarray, T_cand: np.ndarray, cfg: PlannerConfig | None = None) -> np.ndarray:
    """c_move(v) = w_trans ||t_v − t_cur|| / s_trans + w_rot θ(R_cur, R_v) / s_rot: (M,) (or float for one pose).

    T_cur: (4, 4) current camera pose v_t; T_cand: (M, 4, 4) or (4, 4); θ is the geodesic angle.
    Defaults (cfg): weights 0.5 / 0.5, s_trans = 2 r, s_rot = π, so c_move ∈ [0, 1] between views
    on the candidate sphere (it can exceed 1 if the current pose is far off the sphere).
    """
    cfg = PlannerConfig() if cfg is None else cfg
    Tc = np.asarray(T_cur, float)
    Tv = np.asarray(T_cand, float)
    single = Tv.ndim == 2
    Tv = Tv.reshape(-1, 4, 4)
    if Tc.shape != (4, 4):
        raise PlanningInputError(f"T_cur must be (4, 4), got {Tc.shape}")
    trans = np.linalg.norm(Tv[:, :3, 3] - Tc[:3, 3], axis=1)
    cos = (np.einsum("ij,mij->m", Tc[:3, :3], Tv[:, :3, :3]) - 1.0) / 2.0   # (tr(R_cur^T R_v) - 1) / 2
    theta = np.arccos(np.clip(cos, -1.0, 1.0))
    c = cfg.motion_w_trans * trans / cfg.trans_scale + cfg.motion_w_rot * theta / cfg.motion_rot_scale
    return float(c[0]) if single else c


def nbv_score(delta_H: np.ndarray, q_bar: np.ndarray, c_move: np.ndarray, w_c: float) -> np.ndarray:
    """ΔH(v) + q̄(v) − w_c c_move(v): (M,)."""
    return np.asarray(delta_H, float) + np.asarray(q_bar, float) - w_c * np.asarray(c_move, float)


def nbv_scores(q: np.ndarray, w: np.ndarray, T_cur: np.ndarray, T_cands: np.ndarray, cfg: PlannerConfig,
               H_t: float | None = None) -> dict[str, np.ndarray]:
    """All NBV terms for M candidates given q_ver (K, M) and weights w (K,).

    Returns a dict of arrays: "q_ver" (K, M), "q_bar" (M,), "w_plus" / "w_minus" (K, M),
    "H_hat" (M,), "delta_H" (M,), "c_move" (M,), "total" (M,). H_t defaults to H(w). With K = 1
    there is no ambiguity to resolve: ΔH = 0 exactly (Ĥ = H_t).
    """
    w = check_weights(w)
    q = np.asarray(q, float)
    T = np.asarray(T_cands, float).reshape(-1, 4, 4)
    if q.shape != (len(w), len(T)):
        raise PlanningInputError(f"q_ver must be (K, M) = ({len(w)}, {len(T)}), got {q.shape}")
    H_t = hypothesis_entropy(w) if H_t is None else float(H_t)
    q_bar = expected_verification_gain(w, q)
    w_plus, w_minus = conditional_weights(w, q, cfg.eps)
    if len(w) == 1:
        H_hat = np.full(len(T), H_t)
    else:
        H_hat = expected_posterior_entropy(w, q, cfg.eps)
    delta_H = disambiguation_gain(H_t, H_hat)
    c_move = motion_cost(T_cur, T, cfg).reshape(-1)
    return {"q_ver": q, "q_bar": q_bar, "w_plus": w_plus, "w_minus": w_minus, "H_hat": H_hat,
            "delta_H": delta_H, "c_move": c_move, "total": nbv_score(delta_H, q_bar, c_move, cfg.w_c)}


def select_next_best_view(q: np.ndarray, w: np.ndarray, T_cur: np.ndarray, T_cands: np.ndarray,
                          cfg: PlannerConfig, H_t: float | None = None, feasible: np.ndarray | None = None
                          ) -> tuple[int, dict[str, np.ndarray]]:
    """v* = argmax_{v ∈ V_t} [ΔH(v) + q̄(v) − w_c c_move(v)]; returns (index into T_cands, scores).

    feasible: optional (M,) bool mask of V_t within T_cands (default: all feasible); infeasible
    candidates get total = −inf in the returned scores. Ties go to the lowest index. Raises
    UnreachableViewError when V_t is empty.
    """
    scores = nbv_scores(q, w, T_cur, T_cands, cfg, H_t)
    total = scores["total"].copy()
    if feasible is not None:
        f = np.asarray(feasible, bool).reshape(-1)
        if f.shape != total.shape:
            raise PlanningInputError(f"feasible mask must be ({len(total)},), got {f.shape}")
        total[~f] = -np.inf
        scores["total"] = total
    if len(total) == 0 or not np.any(np.isfinite(total)):
        raise UnreachableViewError(
            "no feasible candidate view (V_t is empty): the checker rejected every camera pose; "
            "check the target centroid, the candidate radius r / min elevation, or the robot's workspace")
    return int(np.argmax(total)), scores


# ----------------------------------------------------------------------------------------------
# Planner
# ----------------------------------------------------------------------------------------------

#: Extra termination reasons of :class:`ViewPlanner` beyond "verified" / "budget".
REASON_NO_AFFORDANCE = "no_affordance"
REASON_NO_FEASIBLE_VIEW = "no_feasible_view"


def visited_views(T_cands: np.ndarray, frames: Sequence[Observation], cfg: PlannerConfig) -> np.ndarray:
    """(M,) bool: candidates within cfg.visited_tol_m and cfg.visited_tol_deg of a frame already
    acquired. Such a view adds no new depth evidence, so it is removed from V_t."""
    if len(T_cands) == 0:
        return np.zeros(0, bool)
    P = np.array([f.T_base_cam[:3, 3] for f in frames])
    Z = np.array([f.T_base_cam[:3, 2] for f in frames])
    d = np.linalg.norm(T_cands[:, None, :3, 3] - P[None], axis=2)
    cos = np.einsum("mi,fi->mf", T_cands[:, :3, 2], Z)
    near = (d < cfg.visited_tol_m) & (cos > np.cos(np.deg2rad(cfg.visited_tol_deg)))
    return near.any(axis=1)


class ViewPlanner(ViewPolicy):
    """ATAP's affordance-targeted NBV planner: verify → terminate? → V → V_t → v*.

    Stateless between calls apart from its config; the session passes everything per step.
    """

    method_id = "atap"

    def __init__(self, cfg: PlannerConfig | None = None) -> None:
        self.cfg = PlannerConfig() if cfg is None else cfg

    def plan(self, ctx: PlanContext) -> PlanDecision:
        """One planning step at view count ctx.t (:class:`~atap.planning.policy.PlanContext`); with
        ``ctx.stop_on_verified`` False it reports the verification condition in ``PlanDecision.verified``
        and keeps planning (it still stops at the budget T)."""
        cfg = self.cfg
        hypotheses, frames, boxes, t = ctx.hypotheses, ctx.frames, ctx.boxes, ctx.t
        stop_on_verified = ctx.stop_on_verified
        if len(hypotheses) == 0:
            raise PlanningInputError("no hypotheses: run registration first (K >= 1 hypotheses are needed)")
        if len(frames) == 0:
            raise PlanningInputError("no frames: pass at least the initial observation")
        w = check_weights(ctx.weights)
        if len(w) != len(hypotheses):
            raise PlanningInputError(f"{len(w)} weights for {len(hypotheses)} hypotheses; pass one weight per hypothesis")
        last = frames[-1]
        T_cur = np.asarray(last.T_base_cam if ctx.T_base_cam is None else ctx.T_base_cam, float)
        K_cam = np.asarray(last.K if ctx.K is None else ctx.K, float)
        shape = tuple(last.shape if ctx.image_shape is None else ctx.image_shape)
        H = hypothesis_entropy(w) if ctx.H_t is None else float(ctx.H_t)
        timings = {"verification": 0.0, "feasibility": 0.0, "view_scoring": 0.0}

        t0 = time.perf_counter()
        evidence = [depth_evidence(h.affordance_points, frames, cfg.eps_d, "hypothesis.affordance_points")
                    for h in hypotheses]
        S, U = [e[0] for e in evidence], [~e[0] for e in evidence]
        r_t, k_star = unverified_ratio(S, U, w, cfg.eps)
        timings["verification"] = time.perf_counter() - t0

        dec = PlanDecision(t=int(t), terminate=False, reason=None, r_t=r_t, H_t=H, k_star=k_star, S=S, U=U,
                           timings=timings)
        if len(S[k_star]) == 0:   # r_t = 0 by the formula, but nothing was verified: do not call it "verified"
            dec.terminate, dec.reason = True, REASON_NO_AFFORDANCE
            dec.message = ("A^(k*) is empty: no point reaches the affordance threshold gamma, so there is nothing "
                           "to verify or look for; check the affordance predictor / gamma")
            return dec
        dec.r_t_all = r_t
        stop, reason = should_terminate(r_t, H, t, cfg)
        dec.verified = reason == REASON_VERIFIED
        if stop and (stop_on_verified or not dec.verified or t >= cfg.T):
            dec.terminate, dec.reason = True, reason
            return dec

        t0 = time.perf_counter()
        cands = view_candidates(ctx.centroid, cfg)
        feas, reach = feasible_views(cands, ctx.checker)
        feas = feas[~visited_views(cands[feas], frames, cfg)]
        timings["feasibility"] = time.perf_counter() - t0
        dec.candidates, dec.feasible, dec.reach = cands, feas, reach
        if len(feas) == 0:
            dec.terminate, dec.reason = True, REASON_NO_FEASIBLE_VIEW
            dec.message = (f"none of {len(cands)} candidates is reachable {feasibility_summary(reach)}; check the "
                           "target centroid, radius r / min elevation, or the robot workspace")
            return dec

        t0 = time.perf_counter()
        T_feas = cands[feas]
        counts, reachable = visible_unverified(hypotheses, U, boxes, T_feas, K_cam, shape, cfg)
        if cfg.r_t_scope in ("reachable", "consistent"):
            refuted = evidence[k_star][1].copy()                   # seen through
            if cfg.r_t_scope == "consistent":
                u = np.flatnonzero(U[k_star] & ~refuted)
                hyp = hypotheses[k_star]
                refuted[u] = occluded_against_model(hyp.affordance_points[u], frames,
                                                 build_occlusion_scene(boxes, hyp), cfg)
            dec.r_t = reachable_unverified_ratio(S[k_star], reachable[k_star] & ~refuted, cfg.eps)
            dec.verified = dec.verified or should_terminate(dec.r_t, H, t, cfg) == (True, REASON_VERIFIED)
            if dec.verified and stop_on_verified:
                timings["view_scoring"] = time.perf_counter() - t0
                dec.terminate, dec.reason = True, REASON_VERIFIED
                return dec
        q = q_ver(counts, np.array([len(h.affordance_points) for h in hypotheses]), cfg.eps)
        j, scores = select_next_best_view(q, w, T_cur, T_feas, cfg, H)
        timings["view_scoring"] = time.perf_counter() - t0
        scores["candidate_index"] = feas
        dec.scores, dec.next_index, dec.next_view = scores, int(feas[j]), cands[feas[j]].copy()
        return dec
