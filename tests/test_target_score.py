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


def _scissors_fragment_and_box(seed: int):
    """Surface points (N, 3) of the blade end of a scissors (the rest hidden) and of a scissors-sized box
    (10 × 6.5 × 3.5 cm: its top and the two sides a camera sees), both resting on the table."""
    import trimesh

    from atap.sim.objects import make_scissors

    rng = np.random.default_rng(seed)
    m = make_scissors(rng, n_points=300)
    pts, _ = trimesh.sample.sample_surface_even(m.mesh, 3000, seed=seed)
    pts = pts[(pts[:, 2] > pts[:, 2].max() - 0.002) & (pts[:, 0] > np.percentile(pts[:, 0], 60))]   # top, blade end
    box = trimesh.creation.box(extents=[0.10, 0.065, 0.035])
    box.apply_translation([0.0, 0.0, 0.0175])
    b, _ = trimesh.sample.sample_surface_even(box, 3000, seed=seed)
    b = b[(b[:, 2] > 0.0349) | (b[:, 0] < -0.0499) | (b[:, 1] < -0.0324)]
    return pts + [0.45, 0.09, 0.0], b + [0.45, -0.09, 0.0]


def test_a_scissors_fragment_beats_a_box_of_the_right_size():
    """The box has the size of scissors, but the prior cannot explain its sides: a small rho_scale (0.1)
    sinks its score below the fragment's; with 1 the box would still score as plausible."""
    sharp = ShapePriorFitScore(support_z=0.0, rho_scale=0.1)
    flat = ShapePriorFitScore(support_z=0.0, rho_scale=1.0)
    for seed in range(3):
        frag, box = _scissors_fragment_and_box(seed)
        assert sharp(frag, "scissors") > 3 * sharp(box, "scissors") and sharp(box, "scissors") < 0.2, seed
        assert flat(box, "scissors") > 0.5, seed


def test_the_session_perception_config_reaches_the_target_scorer():
    """A perception override (here the flat tools' truncation test) is the one the first frame's target
    choice registers with, not the defaults."""
    from atap.episode.config import ATAPConfig
    from atap.episode.session import AnyPose, Session

    cfg = ATAPConfig().with_overrides(["perception.shape_prior.truncation_sigma=2.5"])
    session = Session(cfg, TaskSpec("knife", "handle", "knife-cut"), AnyPose())
    assert session.masks.score_fn.config.shape_prior.truncation_sigma == 2.5
    assert make_mask_provider("geometric").score_fn.config.shape_prior.truncation_sigma == 1.0


def test_fit_cost_bounds_reach_the_scorers_registration_and_bad_ones_are_refused():
    import pytest

    from atap.errors import ConfigError

    s = ShapePriorFitScore()
    assert (s.registration.config.max_obs_points, s.registration.config.n_fine) == (600, 4)
    full = ShapePriorFitScore(fit_points=None, fit_starts=None)
    assert (full.registration.config.max_obs_points, full.registration.config.n_fine) == (2000, 8)
    assert not full.registration.config.flips
    for bad in ({"fit_points": 0}, {"fit_starts": 2.5}):
        with pytest.raises(ConfigError, match="positive int"):
            ShapePriorFitScore(**bad)
    reg = s.registration.config        # the fit keeps 10 mm ghost margins; the episode's registration has 5 mm
    assert (reg.ghost_support_radius, reg.ghost_depth_margin) == (0.01, 0.01)
    assert ShapePriorFitScore(ghost_margin=0.0).registration.config.ghost_depth_margin == 0.005
    with pytest.raises(ConfigError, match="ghost_margin"):
        ShapePriorFitScore(ghost_margin=-0.01)
