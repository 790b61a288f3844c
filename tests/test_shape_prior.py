"""Category-parametric shape prior: fits, completions, determinism, isolation from atap.sim."""

import json
import subprocess
import sys

import numpy as np
import pytest

from atap.errors import ConfigError, PerceptionError
from scipy.spatial import cKDTree

from atap.perception.category_models import MugModel, ransac_circle
from atap.perception.cloud import FreeSpace, TargetCloud
from atap.perception.config import ShapePriorConfig
from atap.perception.shape_prior import (SHAPE_PRIORS, ParametricShapePrior, ShapePrior, estimate_support_height,
                                         make_shape_prior)

from synthetic import flat_tool_trial, mug_trial, render, top_view_pose


def _cloud(frames):
    tc = TargetCloud()
    for f in frames:
        tc.add(f.obs, f.target)
    return tc.points


def test_perception_never_imports_sim():
    code = ("import sys, atap.perception.pipeline, atap.perception.shape_prior, atap.perception.registration; "
            "bad = [m for m in sys.modules if m.startswith('atap.sim')]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_mug_completion_fits_radius_height_and_is_well_formed():
    prior = ParametricShapePrior()
    assert isinstance(prior, ShapePrior) and "parametric" in SHAPE_PRIORS
    errs = []
    for s in range(4):
        tr = mug_trial(np.random.default_rng(s))
        top = tr.top()
        (c,) = prior.complete(_cloud([top]), [top.obs], "mug")
        errs.append((c.params["radius"] - tr.params["outer_radius"], c.params["height"] - tr.params["height"]))
        assert c.points.shape == (2500, 3) and c.normals.shape == (2500, 3)
        assert np.allclose(np.linalg.norm(c.normals, axis=1), 1.0, atol=1e-6)
        assert c.part_names == ("body", "handle") and set(np.unique(c.part_labels)) == {0, 1}
        assert c.mesh_faces.max() < len(c.mesh_vertices)
        assert c.params["pose_family"] == "upright" and abs(c.params["support_height"]) < 0.002
        json.dumps(c.params)
        # initial guess: the canonical axis goes through the mug's axis
        T0 = np.asarray(c.params["T_base_canon_init"])
        assert np.linalg.norm(T0[:2, 3] - tr.T_base_obj[:2, 3]) < 0.004
        # handle sits outside the body, at the +x side of the canonical frame
        h = c.points[c.part_labels == 1]
        assert h[:, 0].min() > c.params["radius"] - c.params["wall"] - 1e-3 and h[:, 0].max() < 0.12
    errs = np.abs(errs)
    assert errs[:, 0].max() < 0.003 and errs[:, 1].max() < 0.003


def test_normals_face_outwards_on_the_body():
    tr = mug_trial(np.random.default_rng(0))
    top = tr.top()
    (c,) = ParametricShapePrior().complete(_cloud([top]), [top.obs], "mug")
    r = np.hypot(c.points[:, 0], c.points[:, 1])
    outer = (c.part_labels == 0) & (r > c.params["radius"] - 1e-4) & (c.points[:, 2] > 0.01) & (c.points[:, 2] < c.params["height"] - 0.005)
    radial = (c.normals[outer, :2] * c.points[outer, :2]).sum(1) / r[outer]
    assert (radial > 0.9).mean() > 0.99


def test_completion_is_deterministic_and_draws_add_completions():
    tr = mug_trial(np.random.default_rng(1))
    top = tr.top()
    P = _cloud([top])
    a = ParametricShapePrior().complete(P, [top.obs], "mug")[0]
    b = ParametricShapePrior().complete(P, [top.obs], "mug")[0]
    assert np.array_equal(a.points, b.points)
    many = ParametricShapePrior(ShapePriorConfig(n_draws=3)).complete(P, [top.obs], "mug")
    assert len(many) == 3 and len({m.params["handle_reach"] for m in many}) == 3


def test_free_space_shrinks_an_oversized_radius():
    """A cloud from only a narrow arc of the rim tempts a too-large circle; free space forbids it."""
    tr = mug_trial(np.random.default_rng(2))
    top = tr.top()
    P = _cloud([top])
    prior_fs = ParametricShapePrior(ShapePriorConfig(free_space_check=True))
    cen = tr.T_base_obj[:2, 3]
    r_big = tr.params["outer_radius"] + 0.012
    r = MugModel._shrink_to_free_space(cen, r_big, 0.0, tr.params["height"], FreeSpace([top.obs]), cKDTree(P))
    assert r < r_big - 0.005
    r_ok = MugModel._shrink_to_free_space(cen, tr.params["outer_radius"], 0.0, tr.params["height"],
                                          FreeSpace([top.obs]), cKDTree(P))
    assert r_ok == pytest.approx(tr.params["outer_radius"])
    assert prior_fs.complete(P, [top.obs], "mug")[0].params["radius"] < tr.params["outer_radius"] + 0.003


def test_ransac_circle_robust_to_outliers():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1.5 * np.pi, 200)
    xy = np.column_stack([0.4 + 0.04 * np.cos(a), 0.1 + 0.04 * np.sin(a)])
    xy = np.concatenate([xy, rng.uniform([0.42, 0.1], [0.5, 0.2], (60, 2))])
    c, r, inl = ransac_circle(xy, 0.003, rng)
    assert np.allclose(c, [0.4, 0.1], atol=1e-3) and r == pytest.approx(0.04, abs=1e-3)
    assert inl[:200].mean() > 0.95


@pytest.mark.parametrize("category", ["knife", "scissors"])
def test_flat_tools_fit_length_and_support(category):
    from atap.sim.objects import make_knife, make_scissors

    make = {"knife": make_knife, "scissors": make_scissors}[category]
    f, _, m = flat_tool_trial(make, np.random.default_rng(0))
    (c,) = ParametricShapePrior().complete(_cloud([f]), [f.obs], category)
    assert abs(c.params["length"] - m.params["extents"][0]) < 0.025
    assert abs(c.params["width"] - m.params["extents"][1]) < 0.008
    assert c.params["pose_family"] == "flat"
    assert set(c.part_names) == ({"blade", "handle"} if category == "knife" else {"blade", "loop"})


def test_support_height_from_frames():
    from atap.geometry.raycast import box_mesh

    # an object resting on a 5 cm block: the block top around it is the support
    obj = box_mesh([0.45, 0.0, 0.06], [0.1, 0.03, 0.02])
    block = box_mesh([0.45, 0.0, 0.025], [0.3, 0.2, 0.05])
    f = render(obj, top_view_pose(), [block])
    z, how = estimate_support_height(_cloud([f]), [f.obs])
    assert how == "frames" and z == pytest.approx(0.05, abs=1e-3)
    z2, how2 = estimate_support_height(_cloud([f]), None)
    assert how2 == "lowest target point" and z2 == pytest.approx(0.07, abs=1e-3)


def test_unknown_category_and_method_errors():
    with pytest.raises(PerceptionError, match="available"):
        ParametricShapePrior().complete(np.random.default_rng(0).random((50, 3)), None, "teapot")
    with pytest.raises(PerceptionError, match=">= 5"):
        ParametricShapePrior().complete(np.zeros((3, 3)), None, "mug")
    with pytest.raises(ConfigError, match="available"):
        make_shape_prior(ShapePriorConfig(method="sam3d"))



def test_flat_prior_rests_on_an_unseen_support_not_the_table():
    """Scissors on a hidden 1 cm wide, 5 cm high rail (as in the sim): the completion must rest at
    the observed height, not on the table seen around it."""
    import numpy as np

    from atap.geometry.raycast import box_mesh
    from atap.geometry.transforms import apply, make_T
    from atap.perception.cloud import backproject_target
    from atap.perception.shape_prior import ParametricShapePrior
    from atap.sim.objects import make_scissors
    from synthetic import render, top_view_pose

    m = make_scissors(np.random.default_rng(3), n_points=300)
    T = make_T(t=[0.45, 0.0, 0.05])
    rail = box_mesh([0.45, 0.0, 0.025], [0.06, 0.01, 0.05])
    f = render((apply(T, np.asarray(m.mesh.vertices)), np.asarray(m.mesh.faces)), top_view_pose(), [rail])
    P = backproject_target(f.obs, f.target)
    (c, *_) = ParametricShapePrior().complete(P, [f.obs], "scissors")
    assert c.params["support_height"] > 0.04, c.params["support_source"]


def test_a_flat_tool_cut_off_by_an_occluder_is_also_imagined_whole():
    """A knife whose handle end lies under a lid: besides the observed blade as a whole (short) knife,
    the prior offers the full-length knife with the hidden part under the lid, never out over the table
    the camera sees."""
    from atap.geometry.raycast import box_mesh
    from atap.geometry.transforms import apply, make_T
    from atap.perception.cloud import backproject_target
    from atap.sim.objects import make_knife

    m = make_knife(np.random.default_rng(0), n_points=300)
    L = m.params["extents"][0]
    T = make_T(t=[0.45, 0.0, 0.0])
    V = apply(T, np.asarray(m.mesh.vertices))
    lid = box_mesh([0.45 - L / 2 + 0.03, 0.0, 0.06], [0.12, 0.08, 0.01])   # over the −x end (0.09 m of it)
    f = render((V, np.asarray(m.mesh.faces)), top_view_pose(), [lid])
    P = backproject_target(f.obs, f.target)
    comps = ParametricShapePrior().complete(P, [f.obs], "knife")
    families = [c.params["pose_family"] for c in comps]
    assert families[0] == "flat" and len(comps) > 1, families
    for c in comps[1:]:
        T0 = np.asarray(c.params["T_base_canon_init"])
        pts = apply(T0, c.points)
        hidden = pts[np.linalg.norm(pts[:, :2] - P[:, :2].mean(0), axis=1) > (np.ptp(P[:, 0]) / 2 + 0.01)]
        assert hidden[:, 0].mean() < P[:, 0].mean(), "the hidden part goes under the lid, not over the seen table"
        assert c.params["length"] > np.ptp(P[:, 0]) + 0.02
    assert max(c.params["length"] for c in comps) > L - 0.02     # the unseen space covers the true handle
    never = ParametricShapePrior(ShapePriorConfig(truncation_sigma=None)).complete(P, [f.obs], "knife")
    assert [c.params["pose_family"] for c in never] == ["flat"]
    with pytest.raises(ConfigError, match="truncation_sigma"):
        ShapePriorConfig(truncation_sigma=-1.0)
