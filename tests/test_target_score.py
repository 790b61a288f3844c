"""Geometric segmenter on real-style data: the target cluster is chosen by the shape prior's fit."""

import numpy as np
import trimesh

from atap.perception.masks import make_mask_provider
from atap.perception.target_score import ShapePriorFitScore
from atap.perception.types import TaskSpec
from synthetic import get_mug, render, rot_z, top_view_pose

MUG = TaskSpec("mug", "handle", "mug-pour")


def _scene(seed: int):
    rng = np.random.default_rng(seed)
    V, F, _, params = get_mug(rng)
    R = params["outer_radius"]
    mug = (V @ rot_z(rng.uniform(-np.pi, np.pi)).T + [0.45 + rng.uniform(-0.03, 0.03), 0.09, 0.0], F)
    box = trimesh.creation.box(extents=[2 * R, 2 * R, params["height"]])   # same size, wrong shape
    box.apply_transform(trimesh.transformations.rotation_matrix(rng.uniform(0, np.pi / 2), [0, 0, 1]))
    box.apply_translation([0.45, -0.09, params["height"] / 2])
    look = np.array([0.2, 0.0, 0.45])
    return render(mug, top_view_pose(eye=look, target=[0.45, 0.0, 0.0]), [(box.vertices, box.faces)])


def test_shape_prior_fit_prefers_the_mug_over_a_same_size_box():
    hits = 0
    for seed in range(4):
        f = _scene(seed)
        sm = make_mask_provider("geometric").masks(f.obs, MUG)
        inter = (sm.target & f.target).sum() / max(f.target.sum(), 1)
        hits += inter > 0.8
    assert hits >= 3


def test_score_is_category_aware_and_zero_for_implausible_sizes():
    score = ShapePriorFitScore()
    assert score.needs_category
    assert score(np.random.default_rng(0).uniform(0, 0.5, size=(300, 3)), "mug") == 0.0
