"""Registration hypotheses: coarse poses; refutation, merging and top-K of refined ones (Sec. IV.B–C).

:func:`coarse_poses` gives the (M, 4, 4) canonical → base start poses of one completion;
:class:`RawHypothesis` is one refined registration (similarity S (4, 4), F, G, R, ρ, registered
completion (N, 3), affordance points A^(k) (M, 3)); :func:`select_hypotheses` keeps the top-K of
them for :class:`~atap.perception.registration.MultiHypothesisRegistration`.

Why refute and merge (the entropy trap). With the adaptive temperature σ_ρ = max(0.5 Δρ, 0.01),
K ≥ 2 distinct hypotheses always keep H_t ≳ 0.36 (K = 2) or ≳ 0.6 (K = 3) whatever their scores,
because the best and worst weights differ by at most e². So H_t < τ_H = 0.1 is reachable only if
the hypothesis set itself shrinks when the observation settles the affordance location:

* **Refutation by free space** – a hypothesis with more than ``prune_affordance_ghost`` (25%) of
  its affordance points A^(k) in observed free space is dropped: the camera has looked through
  the place where it puts the handle, which is direct evidence against it (not a score
  comparison). Applied first; if it would drop every hypothesis, the best one is kept (noted).
* **Refutation by fit** – a hypothesis with ρ_best − ρ_k > ``prune_delta_rho`` (0.03: e.g. 3% more
  of the observed points left unexplained) is dropped. Under a per-point inlier model the
  log-likelihood ratio of two poses grows as N_obs · ΔF, so a 3% gap over hundreds of points
  is decisive; the margin is kept well above ICP noise (< 1%) so that equally good placements
  are never pruned against each other.
* **Merge** – hypotheses whose affordance sets coincide (A^(k) centroids within ``merge_tol``
  AND mean symmetric nearest-neighbour distance within ``merge_tol``) are one placement: greedy
  (order below), the first member of a cluster represents it and ``merged`` counts its members.
  Placements that differ (e.g. handle on opposite sides) never merge.
* **Top-K** – the first K distinct representatives are kept. Merging runs over the hypotheses
  tied with the best (ρ within ``tie_rho``: the data cannot tell them apart, e.g. a handle
  anywhere in an occluder's shadow) first, most central placement first (smallest summed distance
  of its A^(k) centroid to the other tied ones), then over the rest by ρ. So a cluster is
  represented by its best member, among equals by its central one, and when more than K
  equally plausible placements exist the kept ones cover that region from its centre outwards
  instead of being an arbitrary pick by ρ noise.

When one placement survives, w = (1) and H_t = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from atap.perception.config import RegistrationConfig
from atap.perception.types import Completion


# --------------------------------------------------------------------------------------------
# Hypothesis generation, refutation and merging.

def _rot_x_pi() -> np.ndarray:
    return np.diag([1.0, -1.0, -1.0])


def coarse_poses(completion: Completion, n_yaw: int, flips: bool,
                 observed_centroid: np.ndarray | None = None) -> np.ndarray:
    """(M, 4, 4) canonical → base initial poses: T_init · [pivot] · flip · R_z(θ) · [−pivot].

    T_init = ``params['T_base_canon_init']``; a prior that gives none is centred on the observed
    cloud (the completion's centroid moved onto ``observed_centroid``), pivot = its centroid.
    """
    p = completion.params
    centroid = np.asarray(completion.points, float).mean(0)
    if "T_base_canon_init" in p:
        T0 = np.asarray(p["T_base_canon_init"], float)
    else:
        T0 = np.eye(4)
        if observed_centroid is not None:
            T0[:3, 3] = np.asarray(observed_centroid, float) - centroid
    pivot = np.asarray(p.get("pivot", centroid), float)
    th = 2 * np.pi * np.arange(n_yaw) / n_yaw
    c, s = np.cos(th), np.sin(th)
    Rz = np.zeros((n_yaw, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    Rs = [Rz] + ([np.einsum("ij,njk->nik", _rot_x_pi(), Rz)] if flips else [])
    R = np.concatenate(Rs)
    L = np.zeros((len(R), 4, 4))
    L[:, :3, :3] = R
    L[:, :3, 3] = pivot - np.einsum("nij,j->ni", R, pivot)
    L[:, 3, 3] = 1.0
    return np.einsum("ij,njk->nik", T0, L)


@dataclass
class RawHypothesis:
    """A refined registration before refutation/merging, with its diagnostics."""

    S: np.ndarray              # (4, 4) canonical → base similarity
    F: float
    G: float
    R: float
    rho: float
    aff_ghost: float           # fraction of A^(k) points that are ghosts
    completion_index: int
    aff_points: np.ndarray     # (M, 3) A^(k), base frame
    points: np.ndarray         # (N, 3) registered completion
    icp_iters: int = 0
    coarse_rho: float = float("nan")


def same_placement(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    """Affordance sets (Ma, 3), (Mb, 3) coincide: centroids within tol AND mean symmetric NN distance within tol."""
    if np.linalg.norm(a.mean(0) - b.mean(0)) >= tol:
        return False
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return bool(0.5 * (da.mean() + db.mean()) < tol)


def select_hypotheses(raw: Sequence[RawHypothesis], config: RegistrationConfig
                      ) -> tuple[list[int], list[int], dict, list[str]]:
    """Refute, merge and keep top-K (see the module docstring).

    Returns kept indices (ρ order), merged counts per kept index, drop counts by reason, notes.
    """
    cfg = config
    notes: list[str] = []
    dropped = {"free_space": 0, "delta_rho": 0, "merged": 0, "beyond_K": 0}
    idx = list(np.argsort([-h.rho for h in raw], kind="stable"))
    if not idx:
        return [], [], dropped, notes
    alive = [i for i in idx if raw[i].aff_ghost <= cfg.prune_affordance_ghost]
    dropped["free_space"] = len(idx) - len(alive)
    if not alive:
        alive = [idx[0]]
        dropped["free_space"] -= 1
        notes.append("every hypothesis puts > {:.0%} of the affordance in observed free space; kept the best "
                     "(completion or segmentation may be wrong)".format(cfg.prune_affordance_ghost))
    best = raw[alive[0]].rho
    survivors = [i for i in alive if best - raw[i].rho <= cfg.prune_delta_rho]
    dropped["delta_rho"] = len(alive) - len(survivors)
    # Merge order: the hypotheses tied with the best (ρ within tie_rho: the data cannot tell them
    # apart) come first, most central placement first (centrality = summed distance of its A^(k)
    # centroid to the other tied centroids), then the rest by ρ. A cluster is thus represented
    # by its best member, and among equals by its central one; the kept set covers an equally
    # plausible region (e.g. an occluder's shadow) from its centre outwards.
    tied = [i for i in survivors if best - raw[i].rho <= cfg.tie_rho]
    if len(tied) > 1:
        c = np.array([raw[i].aff_points.mean(0) for i in tied])
        central = np.linalg.norm(c[:, None] - c[None], axis=2).sum(1)
        tied = [tied[j] for j in np.argsort(central, kind="stable")]
    reps, counts = _merge(raw, tied + [i for i in survivors if i not in tied], cfg.merge_tol)
    dropped["merged"] = len(survivors) - len(reps)
    order = reps[:cfg.K]
    dropped["beyond_K"] = len(reps) - len(order)
    order.sort(key=lambda i: -raw[i].rho)
    return order, [counts[i] for i in order], dropped, notes


def _merge(raw: Sequence[RawHypothesis], order: Sequence[int], tol: float) -> tuple[list[int], dict[int, int]]:
    """Greedy merge in the given order: each hypothesis joins the first earlier representative with
    the same affordance placement, else becomes one. Returns representatives and member counts."""
    reps: list[int] = []
    counts: dict[int, int] = {}
    for i in order:
        for r in reps:
            if same_placement(raw[i].aff_points, raw[r].aff_points, tol):
                counts[r] += 1
                break
        else:
            reps.append(i)
            counts[i] = 1
    return reps, counts
