"""Grasp quality across the K registration hypotheses (imagination in the grasp, multi-hypothesis).

Each hypothesis h_k places the completed shape differently; a grasp that only works for one
placement is a gamble. For candidate g and hypothesis k, with h_k's completion points between
the fingers (the closing region),

    q_k(g) = 1[no point of h_k inside the fingers or palm] · min(1, n_k(g) / n_ref) · a_k(g),

n_k(g) = completion points between the fingers, a_k(g) = the worse of the two contact faces' best
|n · b| over the completion's normals within ``contact_band`` of the outermost points along the
closing axis b (the generator's q_antipodal on the imagined shape: the completion supplies the
unseen contact face and its normal). The hypothesis-weighted quality is

    q_H(g) = Σ_k w_k q_k(g) − β · sqrt(Σ_k w_k (q_k(g) − Σ_j w_j q_j(g))²),

the weighted mean minus β times the weighted spread (Lundell et al. 2019: generate on one
completion, score on all). The observed cloud already rejected collisions with what was seen;
q_H adds what each imagined placement predicts for the unseen side.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, points_in_gripper
from atap.grasping.section_geometry import contact_alignment
from atap.grasping.types import GraspCandidate


def hypothesis_grasp_quality(candidates: list[GraspCandidate], completions: list[np.ndarray], weights: np.ndarray,
                             beta: float = 0.5, support_ref: int = 10, padding: float = 0.0,
                             hand: PandaHandGeometry = PANDA_HAND, crop: float = 0.15,
                             normals: Sequence[np.ndarray | None] | None = None,
                             contact_band: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """(q_H (G,), q (G, K)) for G candidates and K hypotheses' completion points (N_k, 3) with weights (K,).

    normals: per hypothesis, (N_k, 3) unit normals of its completion points in the base frame, or None
    (then a_k = 1: the term is collision and support only). Completion points farther than ``crop`` (m)
    from every grasp centre are ignored (they cannot touch the hand). Empty candidates → empty arrays.
    """
    G, K = len(candidates), len(completions)
    if G == 0 or K == 0:
        return np.zeros(G), np.zeros((G, K))
    normals = list(normals) if normals is not None else [None] * K
    if len(normals) != K:
        raise ValueError(f"normals: one entry per hypothesis ({K}), got {len(normals)}")
    w = np.asarray(weights, float)
    w = w / w.sum() if w.sum() > 0 else np.full(K, 1.0 / K)
    T = np.stack([c.T_base_grasp for c in candidates])
    width = np.array([c.width for c in candidates])
    centres = T[:, :3, 3]
    lo, hi = centres.min(0) - crop, centres.max(0) + crop
    q = np.zeros((G, K))
    for k, pts in enumerate(completions):
        P = np.asarray(pts, float).reshape(-1, 3)
        keep = np.all((P >= lo) & (P <= hi), axis=1)
        P = P[keep]
        N = None if normals[k] is None else np.asarray(normals[k], float).reshape(-1, 3)[keep]
        if len(P) == 0:
            continue
        for s in range(0, G, 64):
            Tc = T[s:s + 64]
            m = points_in_gripper(P, Tc, width[s:s + 64], hand, padding=padding)
            free = ~m["collision"].any(axis=1)
            support = np.minimum(1.0, m["closing"].sum(axis=1) / support_ref)
            if N is None:
                align = 1.0
            else:
                b = Tc[:, :3, 1]                                       # closing axes (G, 3)
                y = P @ b.T - np.einsum("gk,gk->g", Tc[:, :3, 3], b)      # (M, G) grasp-frame y
                inrun = m["closing"].T
                y_lo = np.where(inrun, y, np.inf).min(axis=0)             # the outermost points between the fingers
                y_hi = np.where(inrun, y, -np.inf).max(axis=0)
                align = contact_alignment(y, inrun, y_lo, y_hi, N, b, contact_band)
            q[s:s + 64, k] = free * support * align
    mean = q @ w
    spread = np.sqrt(np.maximum(((q - mean[:, None]) ** 2) @ w, 0.0))
    return np.clip(mean - beta * spread, 0.0, 1.0), q
