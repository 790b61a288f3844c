"""Grasp-aware verification (atap.episode.grasp_aware): support of the best on-affordance grasps by
observed geometry, and the view term for their unobserved contacts."""

from __future__ import annotations

import numpy as np

from atap.episode.config import ATAPConfig
from atap.episode.grasp_aware import add_grasp_view_term, grasp_support
from atap.episode.methods import effective_config
from atap.geometry.raycast import box_mesh
from atap.geometry.transforms import make_T
from atap.grasping.types import GraspCandidate
from atap.planning.candidates import view_candidates
from atap.planning.config import PlannerConfig
from atap.perception.types import Box
from atap.planning.policy import PlanDecision
from synthetic import orbit_pose, render

C = np.array([0.45, 0.0, 0.04])
E = np.array([0.08, 0.08, 0.08])
# the box seen from -x: its -x face is observed, its +x face is not
FRAME = render(box_mesh(C, E), orbit_pose(C, np.pi, np.deg2rad(20), 0.5)).obs
NEAR_FACE = C + [-0.04, 0.0, 0.0]
FAR_FACE = C + [0.04, 0.0, 0.0]


def candidate(contacts, quality: float) -> GraspCandidate:
    c = np.asarray(contacts, float)
    return GraspCandidate(make_T(t=c.mean(axis=0)), 0.03, quality, contacts=c)


def affordance() -> np.ndarray:
    """A_ver: points on both x faces."""
    g = np.linspace(-0.02, 0.02, 5)
    face = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    return np.concatenate([np.c_[np.full(25, x), face[:, 0], face[:, 1] + C[2]] for x in (C[0] - 0.04, C[0] + 0.04)])


def test_support_needs_every_contact_of_a_top_grasp_observed():
    seen = candidate([NEAR_FACE + [0, -0.01, 0], NEAR_FACE + [0, 0.01, 0]], 0.9)    # both on the observed face
    half = candidate([NEAR_FACE, FAR_FACE], 0.95)                                     # far contact never seen
    A = affordance()
    sup = grasp_support([half, seen], A, 0.01, 5, [FRAME], 0.005)
    assert sup.n_on_affordance == 2 and sup.supported
    sup1 = grasp_support([half, seen], A, 0.01, 1, [FRAME], 0.005)                    # only the best (half) counts
    assert sup1.n_on_affordance == 1 and not sup1.supported
    np.testing.assert_allclose(sup1.contacts, [FAR_FACE])
    off = candidate([C + [0, 0, 0.2], C + [0, 0.01, 0.2]], 1.0)                      # not on A_ver: ignored
    assert grasp_support([off], A, 0.01, 5, [FRAME], 0.005).n_on_affordance == 0


def test_min_quality_stop_needs_an_observed_grasp_of_that_quality():
    seen = candidate([NEAR_FACE + [0, -0.01, 0], NEAR_FACE + [0, 0.01, 0]], 0.8)    # every contact observed
    A = affordance()
    assert grasp_support([seen], A, 0.01, 5, [FRAME], 0.005, min_quality=0.8).supported
    low = grasp_support([seen], A, 0.01, 5, [FRAME], 0.005, min_quality=0.85)
    assert low.n_on_affordance == 1 and not low.supported and len(low.contacts) == 0    # nothing left unseen
    half = candidate([NEAR_FACE, FAR_FACE], 0.95)                                     # good but half unseen
    assert not grasp_support([half, seen], A, 0.01, 5, [FRAME], 0.005, min_quality=0.85).supported


def test_view_term_turns_the_camera_to_the_unobserved_contacts():
    cfg = PlannerConfig(w_c=0.0)
    cands = view_candidates(C, cfg)
    dec = PlanDecision(t=0, terminate=False, reason=None, r_t=1.0, H_t=0.0, k_star=0, S=[], U=[],
                       candidates=cands, feasible=np.arange(len(cands)),
                       scores={"total": np.zeros(len(cands)), "candidate_index": np.arange(len(cands))})
    contacts = FAR_FACE + np.array([[0.002, y, z] for y in (-0.01, 0.0, 0.01) for z in (-0.025, -0.015)])
    body = Box(center=C, extent=E)                                  # the box hides its own +x face from -x
    add_grasp_view_term(dec, contacts, None, [body], FRAME, cfg, 0.5)
    q, eyes = dec.scores["q_grasp"], cands[:, 0, 3]
    assert q.max() == 1.0 and np.all(q[eyes < C[0] - 0.1] == 0.0)  # views from the -x side see none of them
    assert dec.next_view[0, 3] > C[0]                              # v* looks at them from the +x side
    assert dec.scores["total"].max() == 0.5


def test_grasp_aware_verification_is_on_in_atap_and_off_in_its_ablation():
    cfg = effective_config("atap-no-grasp-aware", ATAPConfig())
    assert ATAPConfig().grasp_aware_verification and not cfg.grasp_aware_verification
    assert cfg.replace(grasp_aware_verification=True) == ATAPConfig() == effective_config("atap", ATAPConfig())
