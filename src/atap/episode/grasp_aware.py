"""Grasp-aware verification: look at, and stop on, the contacts of the grasp that will be executed.

ATAP's loop stops once the affordance is verified (r_t < τ_r ∧ H_t < τ_H). A verified handle can still
have no graspable support: the best on-affordance grasp may close on surface that no view has seen
(its far contact is imagined or missing). With ``ATAPConfig.grasp_aware_verification`` the session
proposes grasps on A_ver at every step and

* stops on "verified" only when one of the ``grasp_aware_top`` best on-affordance candidates
  (:func:`atap.grasping.ranking.on_affordance`) has every contact depth-verified in some frame
  (Breyer et al. 2022 stop on the best grasp's quality; here its support by observed geometry) and,
  with ``grasp_aware_min_quality`` > 0, a quality s of at least that;
* adds ``grasp_aware_weight`` × q_grasp(v) to every candidate view's NBV score, q_grasp(v) the
  share of those candidates' unverified contacts visible from v through the occluder boxes and the
  best hypothesis' mesh (Arruda et al. 2016: views that reconstruct the planned contacts;
  Gualtieri & Platt: looking at the grasp).

The budget T still bounds the loop. It is on in ``atap``; method ``atap-no-grasp-aware`` runs ATAP with it off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from atap.grasping.ranking import on_affordance
from atap.grasping.types import GraspCandidate
from atap.observation import Observation
from atap.perception.types import Box, Hypothesis
from atap.planning.config import PlannerConfig
from atap.planning.policy import PlanDecision
from atap.planning.verification import verify_points
from atap.planning.visibility import build_occlusion_scene, visible_from_views


@dataclass(frozen=True)
class GraspSupport:
    """How well the best on-affordance grasps are supported by observed geometry.

    n_on_affordance: candidates whose contacts all lie on A_ver (of the ``top`` best by quality);
    supported: one of them has every contact depth-verified; contacts: (N, 3) their contacts no
    frame has verified (what a next view should see).
    """

    n_on_affordance: int
    supported: bool
    contacts: np.ndarray


def grasp_support(candidates: Sequence[GraspCandidate], A_ver: np.ndarray, gate: float | None, top: int,
                  frames: Sequence[Observation], eps_d: float, min_quality: float = 0.0) -> GraspSupport:
    """:class:`GraspSupport` of the ``top`` best (by quality) candidates whose contacts lie within
    ``gate`` (m) of A_ver (M, 3), contacts verified against ``frames`` with tolerance ``eps_d``. A
    candidate supports the stop only with quality >= ``min_quality`` (Breyer et al. 2022's stop rule)."""
    on = on_affordance(list(candidates), np.asarray(A_ver, float).reshape(-1, 3), gate)
    best = sorted((c for c, o in zip(candidates, on) if o and c.contacts is not None), key=lambda c: -c.quality)[:top]
    if not best:
        return GraspSupport(0, False, np.zeros((0, 3)))
    pts = np.concatenate([np.asarray(c.contacts, float).reshape(-1, 3) for c in best])
    seen = verify_points(pts, frames, eps_d)
    ends = np.cumsum([len(np.asarray(c.contacts).reshape(-1, 3)) for c in best])
    supported = any(seg.all() and c.quality >= min_quality for seg, c in zip(np.split(seen, ends[:-1]), best))
    return GraspSupport(len(best), bool(supported), pts[~seen])


def add_grasp_view_term(dec: PlanDecision, contacts: np.ndarray, hyp: Hypothesis | None, boxes: Sequence[Box],
                        frame: Observation, cfg: PlannerConfig, weight: float) -> None:
    """Re-select v* in ``dec`` (which scored its feasible views) with total + weight · q_grasp(v);
    q_grasp (|V_t|,) = share of ``contacts`` (N, 3) visible from each view. Stored in dec.scores."""
    T_feas = dec.candidates[dec.feasible]
    vis = visible_from_views(contacts, T_feas, np.asarray(frame.K, float), tuple(frame.shape),
                             build_occlusion_scene(boxes, hyp), cfg.visibility_tol, cfg.near, cfg.far)
    q = vis.mean(axis=1) if len(contacts) else np.zeros(len(T_feas))
    total = dec.scores["total"] + weight * q
    j = int(np.argmax(total))
    dec.scores = {**dec.scores, "q_grasp": q, "total": total}
    dec.next_index, dec.next_view = int(dec.feasible[j]), dec.candidates[dec.feasible[j]].copy()
