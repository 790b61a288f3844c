"""Multi-hypothesis registration of the completed shape under ambiguity (paper Sec. IV.B–C).

Pipeline of :meth:`MultiHypothesisRegistration.register` for each completion:

1. **Coarse poses.** The prior's initial guess ``T_base_canon_init`` composed with a sweep of
   ``n_yaw`` rotations about the canonical z axis through ``pivot`` (yaw of an upright mug or a
   flat tool; roll about the axis of a lying mug) and, with ``flips``, each of them turned 180°
   about the canonical x axis (upside down / open end reversed / tool flipped about its long axis).
2. **Coarse score with ghost penalty.** ρ (Eq. 3) of every coarse pose on fixed subsamples.
3. **Fine ICP with scale** from the ``n_fine`` best coarse poses with distinct affordance
   placements, after EXCLUDING the start pose's ghost points (a correspondence whose nearest
   completion point is a ghost is discarded): point-to-point ICP whose correspondences go from
   each OBSERVED point to its nearest completion point (the right direction for a partial view:
   every observed point should lie on the completion, not vice versa), with the closed-form
   similarity (Umeyama) step and α clamped to [scale_min, scale_max]. All starts are refined
   together (one batched KD-tree query per iteration; scipy cKDTree, deterministic).
4. **Scores** at the refined pose: F_k, G_k, R_k → ρ_k (Eq. 3).
5. **Refute, merge, keep top-K** (:mod:`atap.perception.hypotheses`) → weights w (Eq. 4) and
   entropy H_t (Eq. 5).

Definitions (τ = ``inlier_dist``):

* F_k – inlier ratio: fraction of OBSERVED points with a registered completion point within τ.
* R_k – inlier RMSE (m): RMS of those observed points' nearest-completion distances.
* G_k – ghost ratio: fraction of registered completion points that are ghosts.
* ghost point – a completed point with neither 3D support (no observed point within
  ``ghost_support_radius``) nor consistency with observed free space (in some acquired frame it
  projects onto valid measured depth D with z < D − ``ghost_depth_margin``: the camera saw
  through it; or it lies below the known support plane, which is solid). Both margins are at least
  ``ghost_sigma_k`` σ of the depth noise the pipeline measures on the table (:class:`ObservedScene`),
  so they follow the sensor (5 mm up to σ = 2.5 mm; the L515 at 0.5 m has σ ≈ 1.3 mm).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import entr
from scipy.spatial import cKDTree

from atap.errors import PerceptionError
from atap.observation import Observation
from atap.perception.affordance import affordance_hypotheses
from atap.perception.cloud import FreeSpace
from atap.perception.config import RegistrationConfig
from atap.perception.hypotheses import RawHypothesis, coarse_poses, select_hypotheses
from atap.perception.types import Completion, Hypothesis


# --------------------------------------------------------------------------------------------
# Eqs. (3)–(5).

def registration_reliability(F, G, R, lambda_G: float, lambda_R: float):
    """Eq. (3): ρ_k = −[(1 − F_k) + λ_G G_k + λ_R R_k].

    F: inlier ratio in [0, 1]; G: ghost ratio in [0, 1]; R: inlier RMSE (m); λ_R in 1/m (λ_G, λ_R:
    ``RegistrationConfig.lambda_G`` / ``lambda_R``).
    Scalars or arrays (broadcast); larger ρ = better agreement.
    """
    return -((1.0 - np.asarray(F, float)) + lambda_G * np.asarray(G, float) + lambda_R * np.asarray(R, float))


def adaptive_temperature(rho, sigma_scale: float, sigma_floor: float) -> float:
    """σ_ρ = max{sigma_scale (max_j ρ_j − min_j ρ_j), sigma_floor} (Eq. 4's temperature; paper 0.5 and
    0.01, ``RegistrationConfig.sigma_scale`` / ``sigma_floor``)."""
    r = np.asarray(rho, float).reshape(-1)
    if len(r) == 0:
        raise PerceptionError("adaptive_temperature needs at least one ρ")
    return float(max(sigma_scale * (r.max() - r.min()), sigma_floor))


def hypothesis_weights(rho, sigma_scale: float, sigma_floor: float) -> np.ndarray:
    """Eq. (4): w_k = exp(ρ_k / σ_ρ) / Σ_j exp(ρ_j / σ_ρ), σ_ρ = :func:`adaptive_temperature`.

    rho: (K,) → w: (K,) summing to 1 (K = 1 gives w = [1]).
    """
    r = np.asarray(rho, float).reshape(-1)
    s = adaptive_temperature(r, sigma_scale, sigma_floor)
    e = np.exp((r - r.max()) / s)  # shift for stability; the ratio is unchanged
    return e / e.sum()


def hypothesis_entropy(w) -> np.ndarray | float:
    """Eq. (5): H(w) = −Σ_k w_k log w_k (nats; 0 log 0 := 0). w: (K,) -> float, or (K, M) -> (M,).

    The one implementation of H: H_t here, and the planner's posterior entropies Ĥ (atap.planning.nbv)."""
    h = entr(np.asarray(w, float)).sum(axis=0) + 0.0   # + 0.0: no "-0.0" for a single hypothesis
    return float(h) if np.ndim(h) == 0 else h


# --------------------------------------------------------------------------------------------
# Ghost points and inlier statistics.

@dataclass
class ObservedScene:
    """What registration compares against: observed points (N, 3) + their KD-tree + free space, and the
    ghost test's margins (m): ``support_radius`` and ``depth_margin`` are the config's, raised by :meth:`build`
    to ``ghost_sigma_k`` × its ``depth_sigma``, the frames' depth noise σ (m; the pipeline measures it on the
    table: :func:`~atap.perception.depth_noise.frames_depth_sigma`; 0 when unknown)."""

    points: np.ndarray
    tree: cKDTree
    free_space: FreeSpace
    support_height: float | None = None
    support_radius: float = 0.005
    depth_margin: float = 0.005

    @classmethod
    def build(cls, points: np.ndarray, frames: Sequence[Observation], config: RegistrationConfig,
              support_height: float | None = None, max_points: int | None = None,
              depth_sigma: float = 0.0) -> "ObservedScene":
        p = np.asarray(points, float).reshape(-1, 3)
        n = max_points or config.max_obs_points
        if len(p) > n:
            idx = np.sort(np.random.default_rng(config.seed).choice(len(p), n, replace=False))
            p = p[idx]
        floor = config.ghost_sigma_k * float(depth_sigma)
        return cls(p, cKDTree(p), FreeSpace(frames, window=config.ghost_window), support_height,
                   max(config.ghost_support_radius, floor), max(config.ghost_depth_margin, floor))


def ghost_points(points: np.ndarray, scene: ObservedScene, support_radius: float, margin: float) -> np.ndarray:
    """Ghost flags of completed base-frame points (..., 3) → bool (...).

    ghost = ¬support ∧ free-space conflict, where support = an observed point within
    ``support_radius`` and conflict = seen through in some frame (z < D − margin) or below the
    support plane by more than ``margin``.
    """
    p = np.asarray(points, float)
    flat = p.reshape(-1, 3)
    conflict = scene.free_space.conflict(flat, margin)
    if scene.support_height is not None:
        conflict |= flat[:, 2] < scene.support_height - margin
    ghost = np.zeros(len(flat), bool)
    if conflict.any():
        d, _ = scene.tree.query(flat[conflict], distance_upper_bound=support_radius)
        ghost[np.flatnonzero(conflict)] = ~np.isfinite(d)
    return ghost.reshape(p.shape[:-1])


def _sim_apply(S: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply (…, 4, 4) similarity transforms to (…, N, 3) points."""
    return p @ np.swapaxes(S[..., :3, :3], -1, -2) + S[..., None, :3, 3]


def _sim_inverse(S: np.ndarray) -> np.ndarray:
    """Inverse of (…, 4, 4) similarities sR|t."""
    A = S[..., :3, :3]
    s2 = np.einsum("...ij,...ij->...", A, A) / 3.0  # ||sR||_F² = 3 s²
    Ai = np.swapaxes(A, -1, -2) / s2[..., None, None]
    out = np.zeros_like(S)
    out[..., :3, :3] = Ai
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Ai, S[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def sim_scale(S: np.ndarray) -> np.ndarray:
    """Scale α of (…, 4, 4) similarities."""
    return np.sqrt(np.einsum("...ij,...ij->...", S[..., :3, :3], S[..., :3, :3]) / 3.0)


def inlier_stats(obs: np.ndarray, comp_tree: cKDTree, S: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """F and R of observed points (N, 3) against a canonical completion tree under similarities S (M, 4, 4).

    Observed points are mapped into the canonical frame, matched to their nearest completion point
    and the distance scaled back by α. Returns F (M,), R (M,) (R = 0 when there is no inlier).
    """
    S = np.asarray(S, float).reshape(-1, 4, 4)
    q = _sim_apply(_sim_inverse(S), np.broadcast_to(obs, (len(S),) + obs.shape))
    alpha = sim_scale(S)
    d, _ = comp_tree.query(q.reshape(-1, 3), distance_upper_bound=tau / alpha.min())
    d = d.reshape(len(S), -1) * alpha[:, None]
    inl = d < tau
    n = inl.sum(1)
    F = n / max(obs.shape[0], 1)
    R = np.sqrt((np.where(inl, d, 0.0) ** 2).sum(1) / np.maximum(n, 1))
    return F, R


def scaled_icp(obs: np.ndarray, comp: np.ndarray, S0: np.ndarray, config: RegistrationConfig,
               comp_tree: cKDTree | None = None, exclude: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Point-to-point ICP with scale, batched over B starts: observed (N, 3) base → completion (M, 3) canonical.

    S0: (B, 4, 4) (or (4, 4)) initial canonical → base similarities. exclude: (B, M) bool
    completion points left out of the fit (the start pose's ghost points): a correspondence whose
    nearest completion point is excluded is discarded. Correspondences go from each observed
    point to its nearest completion point within a distance that shrinks geometrically from
    ``icp_start_dist`` to ``inlier_dist`` over 6 iterations; the step is the closed-form
    similarity (Umeyama) with α clamped to [scale_min, scale_max].
    Returns refined S (B, 4, 4) (or (4, 4)) and the iterations used per start (B,).
    """
    cfg = config
    single = np.asarray(S0).ndim == 2
    S = np.array(S0, float).reshape(-1, 4, 4)
    B, N = len(S), len(obs)
    tree = comp_tree or cKDTree(comp)
    ex = None if exclude is None else np.asarray(exclude, bool).reshape(B, -1)
    n_shrink = 6
    extent = float(np.linalg.norm(comp.max(0) - comp.min(0))) + 1e-9
    active = np.ones(B, bool)
    iters = np.zeros(B, int)
    comp_pad = np.concatenate([comp, np.zeros((1, 3))])  # index M = "no neighbour"
    for it in range(1, cfg.icp_max_iter + 1):
        act = np.flatnonzero(active)
        if len(act) == 0:
            break
        iters[act] = it
        tau = cfg.icp_start_dist * (cfg.inlier_dist / cfg.icp_start_dist) ** min((it - 1) / n_shrink, 1.0)
        Sa = S[act]
        alpha = sim_scale(Sa)
        q = _sim_apply(_sim_inverse(Sa), np.broadcast_to(obs, (len(act), N, 3)))
        d, j = tree.query(q.reshape(-1, 3), distance_upper_bound=tau / alpha.min())
        d, j = d.reshape(len(act), N) * alpha[:, None], j.reshape(len(act), N)
        w = d < tau
        if ex is not None:
            w &= ~np.take_along_axis(np.pad(ex[act], ((0, 0), (0, 1))), j, axis=1)
        n = w.sum(1).astype(float)
        ok = n >= 6
        if not ok.all():
            active[act[~ok]] = False
            act, w, j, n, Sa = act[ok], w[ok], j[ok], n[ok], Sa[ok]
            if len(act) == 0:
                break
        sc, R, t = weighted_umeyama(comp_pad[j], obs, w.astype(float), (cfg.scale_min, cfg.scale_max))
        S_new = np.zeros_like(Sa)
        S_new[:, :3, :3] = sc[:, None, None] * R
        S_new[:, :3, 3] = t
        S_new[:, 3, 3] = 1.0
        delta = (np.abs(S_new[:, :3, :3] - Sa[:, :3, :3]).max((1, 2)) * extent
                 + np.abs(S_new[:, :3, 3] - Sa[:, :3, 3]).max(1))
        S[act] = S_new
        if it > n_shrink:
            active[act[delta < cfg.icp_tol]] = False
    return (S[0], iters[0]) if single else (S, iters)


def weighted_umeyama(src: np.ndarray, dst: np.ndarray, w: np.ndarray,
                     scale_bounds: tuple[float, float] = (0.0, np.inf)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted least-squares similarity dst ≈ s R src + t (Umeyama 1991), batched over B fits.

    src: (B, N, 3); dst: (N, 3), shared by the fits; w: (B, N) weights (0/1: the correspondences).
    Returns s (B,) clipped to scale_bounds ((1, 1): rigid), R (B, 3, 3) proper rotations, t (B, 3).
    The one implementation: :func:`scaled_icp`'s step and :func:`umeyama`."""
    n = w.sum(1)
    mu_s = (w[:, None, :] @ src)[:, 0] / n[:, None]
    mu_d = w @ dst / n[:, None]
    xs, xd = src - mu_s[:, None], dst[None] - mu_d[:, None]
    C = np.swapaxes(w[..., None] * xd, 1, 2) @ xs / n[:, None, None]
    U, D, Vt = np.linalg.svd(C)
    e = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    e = np.where(e == 0, 1.0, e)
    E = np.ones((len(src), 3))
    E[:, 2] = e
    R = (U * E[:, None, :]) @ Vt
    var_s = (w * (xs ** 2).sum(-1)).sum(1) / n
    sc = np.clip((D * E).sum(1) / np.maximum(var_s, 1e-18), *scale_bounds)
    t = mu_d - sc[:, None] * (R @ mu_s[:, :, None])[:, :, 0]
    return sc, R, t


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity dst ≈ s R src + t (:func:`weighted_umeyama` with unit weights).
    src, dst: (N, 3) → s, R (3, 3), t (3,)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    s, R, t = weighted_umeyama(src[None], dst, np.ones((1, len(src))), (0.0, np.inf) if with_scale else (1.0, 1.0))
    return float(s[0]), R[0], t[0]


# --------------------------------------------------------------------------------------------
# Multi-hypothesis registration.

@dataclass
class RegistrationResult:
    """Output of :meth:`MultiHypothesisRegistration.register`.

    hypotheses: kept h_k sorted by ρ (best first); weights: w (K,) (Eq. 4); entropy: H_t (Eq. 5);
    raw: every refined hypothesis before refutation/merging; dropped: reason → count;
    notes: degraded-result messages.
    """

    hypotheses: list[Hypothesis]
    weights: np.ndarray
    entropy: float
    raw: list[RawHypothesis] = field(default_factory=list)
    dropped: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def distinct_starts(rho0: np.ndarray, aff_c: np.ndarray, min_dist: float, n: int) -> np.ndarray:
    """Indices of up to n coarse poses, best coarse ρ (M,) first, whose affordance centroids aff_c
    (M, 3) lie at least min_dist apart (NMS on where each pose puts the affordance)."""
    starts: list[int] = []
    for i in np.argsort(-rho0, kind="stable"):
        if all(np.linalg.norm(aff_c[i] - aff_c[j]) >= min_dist for j in starts):
            starts.append(int(i))
        if len(starts) >= n:
            break
    return np.array(starts)


def _as_hypothesis(h: RawHypothesis, completions: Sequence[Completion], merged: int) -> Hypothesis:
    """The kept RawHypothesis as a Hypothesis: its similarity S split into the rigid T_reg and scale α."""
    alpha = float(sim_scale(h.S))
    T = np.eye(4)
    T[:3, :3] = h.S[:3, :3] / alpha
    T[:3, 3] = h.S[:3, 3]
    return Hypothesis(T_reg=T, alpha=alpha, F=h.F, G=h.G, R=h.R, rho=h.rho, points=h.points,
                      affordance_points=h.aff_points, completion=completions[h.completion_index], merged=merged)


class MultiHypothesisRegistration:
    """Registers completions to the observed cloud and keeps top-K affordance-placement hypotheses."""

    def __init__(self, config: RegistrationConfig | None = None) -> None:
        self.config = config or RegistrationConfig()

    def _score(self, S: np.ndarray, comp_pts: np.ndarray, comp_tree: cKDTree, obs: np.ndarray,
               scene: ObservedScene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """F, G, R, ρ (M,) and ghost flags (M, N) of poses S (M, 4, 4) for completion points (N, 3)."""
        cfg = self.config
        X = _sim_apply(S, np.broadcast_to(comp_pts, (len(S),) + comp_pts.shape))
        ghost = ghost_points(X, scene, scene.support_radius, scene.depth_margin)
        F, R = inlier_stats(obs, comp_tree, S, cfg.inlier_dist)
        G = ghost.mean(1)
        rho = registration_reliability(F, G, R, cfg.lambda_G, cfg.lambda_R)
        return F, G, R, rho, ghost

    def _refined_hypotheses(self, ci: int, comp: Completion, P: np.ndarray, amask: np.ndarray, obs: np.ndarray,
                            obs_coarse: np.ndarray, scene: ObservedScene, rng: np.random.Generator
                            ) -> list[RawHypothesis]:
        """Coarse poses of completion ``ci`` (points P (N, 3), affordance mask (N,)), scored on a
        subsample; the ``n_fine`` best distinct starts refined by scaled ICP (ghost points left out),
        then scored on all points: one RawHypothesis per start."""
        cfg = self.config
        tree = cKDTree(P)
        sub = np.sort(rng.choice(len(P), min(cfg.coarse_points, len(P)), replace=False))
        S0 = coarse_poses(comp, cfg.n_yaw, cfg.flips, obs.mean(0))
        _, _, _, rho0, _ = self._score(S0, P[sub], tree, obs_coarse, scene)
        aff_c = _sim_apply(S0, np.broadcast_to(P[amask].mean(0, keepdims=True), (len(S0), 1, 3)))[:, 0]
        starts = distinct_starts(rho0, aff_c, 0.5 * cfg.merge_tol, cfg.n_fine)
        ghost0 = ghost_points(_sim_apply(S0[starts], np.broadcast_to(P, (len(starts),) + P.shape)), scene,
                              scene.support_radius, scene.depth_margin)      # (B, N)
        ghost0[ghost0.sum(1) > len(P) - 10] = False  # (nearly) all ghosts: fit with all points
        S, iters = scaled_icp(obs, P, S0[starts], cfg, tree, exclude=ghost0)
        F, G, R, rho, ghost = self._score(S, P, tree, obs, scene)
        X = _sim_apply(S, np.broadcast_to(P, (len(S),) + P.shape))
        A = affordance_hypotheses(X, amask)                                                 # Eq. (2)
        return [RawHypothesis(S=S[b], F=float(F[b]), G=float(G[b]), R=float(R[b]), rho=float(rho[b]),
                              aff_ghost=float(ghost[b][amask].mean()), completion_index=ci,
                              aff_points=A[b], points=X[b], icp_iters=int(iters[b]), coarse_rho=float(rho0[i]))
                for b, i in enumerate(starts)]

    def register(self, completions: Sequence[Completion], affordance_masks: Sequence[np.ndarray],
                 observed: np.ndarray, frames: Sequence[Observation], depth_sigma: float = 0.0) -> RegistrationResult:
        """Hypotheses h_k for ``completions`` against the observed cloud (N, 3) and frames.

        affordance_masks: per completion, (N_c,) bool s_j ≥ γ (the points of A^(k), Eq. 2).
        depth_sigma: the frames' depth noise σ (m), which widens the ghost margins (:class:`ObservedScene`).
        """
        cfg = self.config
        if len(completions) == 0:
            raise PerceptionError("registration got no completion; the shape prior returned nothing")
        if len(affordance_masks) != len(completions):
            raise PerceptionError("one affordance mask per completion is required")
        obs_all = np.asarray(observed, float).reshape(-1, 3)
        if len(obs_all) < 6:
            raise PerceptionError(f"registration needs >= 6 observed points, got {len(obs_all)}; add views of the target")
        support = completions[0].params.get("support_height")
        scene = ObservedScene.build(obs_all, frames, cfg, support, depth_sigma=depth_sigma)
        rng = np.random.default_rng(cfg.seed)
        obs = scene.points
        obs_coarse = obs if len(obs) <= cfg.coarse_points else obs[np.sort(rng.choice(len(obs), cfg.coarse_points, replace=False))]
        notes: list[str] = []
        raw: list[RawHypothesis] = []
        for ci, (comp, amask) in enumerate(zip(completions, affordance_masks)):
            P = np.asarray(comp.points, float)
            amask = np.asarray(amask, bool)
            if amask.shape != (len(P),):
                raise PerceptionError(f"affordance mask {ci} must have shape ({len(P)},), got {amask.shape}")
            if not amask.any():
                notes.append(f"completion {ci}: no point reaches γ; hypotheses merged by the whole shape")
                amask = np.ones(len(P), bool)
            raw += self._refined_hypotheses(ci, comp, P, amask, obs, obs_coarse, scene, rng)
        order, counts, dropped, sel_notes = select_hypotheses(raw, cfg)
        notes += sel_notes
        hyps = [_as_hypothesis(raw[i], completions, m) for i, m in zip(order, counts)]
        w = hypothesis_weights([h.rho for h in hyps], cfg.sigma_scale, cfg.sigma_floor)
        return RegistrationResult(hyps, w, hypothesis_entropy(w), raw, dropped, notes)
