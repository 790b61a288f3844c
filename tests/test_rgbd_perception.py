"""Depth pre-filter (flying pixels, speckles), colour-conditioned clustering and the segmenter's model hint."""

from __future__ import annotations

import numpy as np
import pytest

from atap.errors import ConfigError
from atap.perception.depth_filter import DepthFilterConfig, filter_depth, support
from atap.perception.masks import GeometricSegmenter
from atap.perception.rgbd_clustering import chromaticity, color_clusters
from atap.perception.target_score import ShapePriorFitScore
from atap.perception.types import TaskSpec
from test_masks import CYLINDER, KNIFE_BOX, TABLE, iou, render


def _step_depth():
    """(120, 160) plane at 0.5 m with a box face at 0.4 m in columns 60-99, rows 40-79."""
    d = np.full((120, 160), 0.5, np.float32)
    d[40:80, 60:100] = 0.4
    return d


def test_flying_pixels_and_speckles_are_removed_interiors_kept():
    d = _step_depth()
    d[40:80:2, 100] = 0.45                   # mixed returns between the box edge and the plane
    d[41:80:2, 100] = 0.47
    d[10, 10:12] = 0.3                       # a 2-pixel speckle in front of the plane
    d[100, 20:22] = np.nan                   # a hole does not unsettle its neighbours
    before = d.copy()
    out, n = filter_depth(d, DepthFilterConfig())
    assert np.isnan(out[40:80, 100]).all() and np.isnan(out[10, 10:12]).all()
    assert np.isfinite(out[40:80, 60:100]).all()          # the box face keeps its edges
    assert np.isfinite(out[95:105, 15:30][np.isfinite(d[95:105, 15:30])]).all()
    assert n == int(np.isnan(out).sum() - np.isnan(d).sum()) and n < 0.1 * d.size
    np.testing.assert_array_equal(filter_depth(d, DepthFilterConfig(enabled=False))[0], d)
    np.testing.assert_array_equal(d, before)  # the input is not mutated


def test_support_holds_on_noisy_and_steep_surfaces():
    rng = np.random.default_rng(0)
    d = (_step_depth() + rng.normal(0, 0.002, (120, 160))).astype(np.float32)
    d[:, :5] = np.nan                                      # no return beside the image edge
    d[:, 130:] = 0.5 + 0.006 * np.arange(30)               # a steep surface: 6 mm per pixel at 0.5 m
    s = support(d, 0.02)
    assert (s[1:-1, 6:129] >= 2).all() and (s[1:-1, 131:-1] >= 5).all()   # a noisy box corner keeps 2


@pytest.mark.parametrize("field,value", [("support_jump", 0.0), ("min_support", 9), ("speckle_fraction", 0.5),
                                         ("speckle_min_px", -2)])
def test_depth_filter_config_errors_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        DepthFilterConfig(**{field: value})


def test_colour_splits_touching_objects_depth_does_not():
    g = np.mgrid[0:20, 0:10].reshape(2, -1).T * 0.004
    pts = np.c_[g, np.zeros(len(g))]                         # a 8 x 4 cm sheet, 4 mm spacing
    colors = np.where(pts[:, :1] < 0.04, [[0.8, 0.2, 0.2]], [[0.2, 0.3, 0.8]])   # red half, blue half
    two = color_clusters(pts, colors, 0.01, 4, 0.06)
    assert len(set(two.tolist())) == 2 and len(set(two[pts[:, 0] < 0.035].tolist())) == 1
    assert len(set(color_clusters(pts, colors, 0.01, 4, None).tolist())) == 1
    shaded = colors * np.where(pts[:, 1:2] < 0.02, 1.0, 0.6)   # shading changes brightness, not chromaticity
    assert len(set(color_clusters(pts, shaded, 0.01, 4, 0.06).tolist())) == 2
    far = np.r_[pts, [[1.0, 1.0, 1.0]]]
    assert color_clusters(far, np.r_[colors, [[0.5, 0.5, 0.5]]], 0.01, 4, 0.06)[-1] == -1
    np.testing.assert_allclose(chromaticity(np.array([[0.0, 0.0, 0.0], [0.2, 0.2, 0.6]])),
                               [[1 / 3, 1 / 3, 1 / 3], [0.2, 0.2, 0.6]])


def test_model_hint_keeps_the_target_identity():
    obs, gts = render([TABLE, CYLINDER, KNIFE_BOX], eye=(0.05, 0.0, 0.45), target=(0.47, 0.0, 0.0))
    seg = GeometricSegmenter()
    mug = TaskSpec("mug", "handle", "mug-pour")
    # hinting the knife box as the registered model makes it the target, whatever the score says
    knife_pts = np.c_[np.random.default_rng(0).uniform([0.34, -0.112, 0.0], [0.56, -0.088, 0.02], (3000, 3))]
    seg.hint_target(knife_pts)
    m = seg.masks(obs, mug)
    assert iou(m.target, gts[2]) > 0.7 and iou(m.target, gts[1]) < 0.05
    seg.reset()
    assert iou(GeometricSegmenter().masks(obs, mug).target, gts[1]) > 0.7


def test_size_prior_reads_an_object_on_a_rail_by_its_top_layer():
    """A knife lying on a 5 cm rail that segmentation could not split off is still a plausible knife;
    a 6 cm tall block of the same footprint is not."""
    from atap.perception.size_prior import size_plausibility, top_layer

    rng = np.random.default_rng(0)
    knife = np.c_[rng.uniform(0.0, 0.22, 2000), rng.uniform(0.0, 0.025, 2000), rng.uniform(0.05, 0.055, 2000)]
    rail_side = np.c_[rng.uniform(0.02, 0.2, 800), np.full(800, 0.008), rng.uniform(0.0, 0.05, 800)]
    assert size_plausibility(np.r_[knife, rail_side], "knife", 0.0) > 0.9
    assert len(top_layer(np.r_[knife, rail_side])) < len(knife) + 100
    block = np.c_[rng.uniform(0.0, 0.22, 3000), rng.uniform(0.0, 0.07, 3000), rng.uniform(0.0, 0.06, 3000)]
    block[:1000, 2] = 0.06                                     # too wide for a knife in either reading
    assert size_plausibility(block, "knife", 0.0) < 0.1


def test_first_frame_target_joins_its_split_pieces():
    """A target seen in two pieces becomes one when their union scores higher than either piece; a far
    cluster and a neighbour that lowers the score stay out."""
    from atap.perception.masks import Cluster

    rng = np.random.default_rng(0)

    def cluster(lo, hi, n, col):
        pts = rng.uniform(lo, hi, (n, 3))
        mask = np.zeros((10, 10), bool)
        mask[:, col] = True
        return Cluster(mask=mask, points=pts, centroid=pts.mean(axis=0))

    pieces = [cluster([0.0, 0, 0], [0.05, 0.05, 0.05], 1000, 0), cluster([0.06, 0, 0], [0.1, 0.05, 0.05], 800, 1),
              cluster([0.5, 0, 0], [0.55, 0.05, 0.05], 900, 2), cluster([-0.05, 0, 0], [-0.01, 0.05, 0.05], 3000, 3)]
    score = lambda p: 1.0 - abs(len(p) / 1800.0 - 1.0)     # noqa: E731 -- the whole target has 1800 points
    seg = GeometricSegmenter(score_fn=score, merge_gap=0.03)
    chosen, best = seg._choose(pieces, TaskSpec("mug", "handle", "mug-pour"), None)
    assert sorted(chosen) == [0, 1] and best == pytest.approx(1.0)
    assert GeometricSegmenter(score_fn=score, max_merges=0)._choose(pieces, TaskSpec("mug", "handle", "mug-pour"),
                                                                    None)[0] == [0]


def test_decimation_keeps_the_geometry_and_medians_the_noise():
    """A decimated frame back-projects block centres onto the same surface; its depth is the block median."""
    from atap.geometry.camera import backproject, intrinsics_from_fov
    from atap.observation import Observation, decimate_mask

    K = intrinsics_from_fov(90, 60, 90.0)
    rng = np.random.default_rng(1)
    depth = (0.5 + rng.normal(0, 0.002, (60, 90))).astype(np.float32)
    depth[:3, :3] = np.nan
    obs = Observation(rgb=np.full((60, 90, 3), 100, np.uint8), depth=depth, K=K, T_base_cam=np.eye(4))
    low = obs.decimated(3)
    assert low.shape == (20, 30) and low.sim is None and np.isnan(low.depth[0, 0])
    assert low.depth[5, 7] == pytest.approx(float(np.median(depth[15:18, 21:24])))
    assert np.std(low.depth[1:]) < 0.8 * np.std(depth[3:])
    flat = Observation(rgb=obs.rgb, depth=np.full((60, 90), 0.5, np.float32), K=K, T_base_cam=np.eye(4))
    p_full, _ = backproject(flat.depth, K)
    p_low, _ = backproject(flat.decimated(3).depth, flat.decimated(3).K)
    # block (v', u') = (5, 7) is the mean of its 3x3 full-resolution pixels' rays
    centre = p_full.reshape(60, 90, 3)[15:18, 21:24].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(p_low.reshape(20, 30, 3)[5, 7], centre, atol=1e-9)
    m = np.zeros((60, 90), bool)
    m[15:17, 21:24] = True                     # 6 of the 9 pixels of block (5, 7)
    m[18, 21] = True                           # 1 of 9 of block (6, 7)
    low_m = decimate_mask(m, 3)
    assert low_m[5, 7] and not low_m[6, 7] and low_m.sum() == 1


def test_the_scene_draw_ignores_the_sensor():
    """Every sensor, noise scale and sensor override shares the scene draw (and its cache entry)."""
    from atap.sim.scenes import scene_world_dict
    from atap.sim.world import WorldConfig

    base = scene_world_dict(WorldConfig())
    for other in (WorldConfig(sensor="ideal"), WorldConfig(sensor="d435", noise_scale=2.0),
                  WorldConfig(sensor_params={"sigma_b": 0.003}), WorldConfig(seed=5)):
        assert scene_world_dict(other) == base
    assert scene_world_dict(WorldConfig(width=360, height=240)) != base


def test_veil_pixels_are_the_mixed_returns_not_the_edges():
    """Mixed returns between a box face and the plane behind it form a veil along the rays: removed.
    The face and the plane keep their pixels up to their edges; a 60° surface stays, an 86° one goes."""
    from atap.geometry.camera import intrinsics_from_fov
    from atap.perception.depth_filter import veil_pixels

    K = intrinsics_from_fov(160, 120, 60.0)
    d = _step_depth()
    d[40:80, 100] = np.random.default_rng(0).uniform(0.41, 0.49, 40)   # mixed returns beside the face
    veil = veil_pixels(d, K, 80.0)
    assert veil[40:80, 100].mean() > 0.7              # (the support filter at full resolution takes others)
    assert not veil[41:79, 61:99].any() and not veil[:, 110:150].any()
    x_n = (np.arange(160) + 0.5 - K[0, 2]) / K[0, 0]
    for deg, gone in ((60.0, False), (86.0, True)):
        # the plane through (0, 0, 0.5) turned by deg about the camera's y axis: the central rays meet it at deg
        z = 0.5 / (1.0 - np.tan(np.deg2rad(deg)) * x_n)
        tilted = np.where(z > 0, z, np.nan)[None, :].repeat(120, 0).astype(np.float32)
        assert veil_pixels(tilted, K, 80.0)[10:-10, 77:83].mean() == (1.0 if gone else 0.0)


def test_a_target_without_valid_depth_is_an_empty_mask_error_not_a_crash():
    """A frame whose target has no valid depth: the session's step raises EmptyMaskError (the benchmark
    records it as a target-localisation failure); a frame with no support plane is a PerceptionError."""
    from atap.episode.config import ATAPConfig
    from atap.episode.session import ATAP
    from atap.errors import EmptyMaskError, PerceptionError
    from atap.observation import Observation

    obs, gts = render([TABLE, CYLINDER], eye=(0.05, 0.0, 0.45), target=(0.47, 0.0, 0.0))
    depth = obs.depth.copy()
    depth[gts[1]] = np.nan
    blind = Observation(rgb=obs.rgb, depth=depth, K=obs.K, T_base_cam=obs.T_base_cam)
    session = ATAP(ATAPConfig()).start("pour some water", blind)
    with pytest.raises(EmptyMaskError):
        session.step()
    from atap.geometry.raycast import box_mesh

    wall, _ = render([box_mesh(np.array([1.0, 0.0, 0.3]), np.array([0.05, 2.0, 2.0]))], eye=(0.3, 0.0, 0.3),
                     target=(1.0, 0.0, 0.3))
    with pytest.raises(PerceptionError, match="support plane"):
        ATAP(ATAPConfig()).start("pour some water", wall)


def test_model_hint_leaves_out_the_support_under_the_target():
    """A knife on a same-coloured rail clusters with it; the target mask keeps the knife and drops the rail's
    side below the model's base: on the first frame by the fit score's own registered knife, later by the
    hinted model of the session."""
    from atap.geometry.raycast import box_mesh

    knife = box_mesh(np.array([0.45, -0.10, 0.06]), np.array([0.22, 0.025, 0.02]))
    rail = box_mesh(np.array([0.45, -0.10, 0.025]), np.array([0.14, 0.012, 0.05]))
    obs, gts = render([TABLE, knife, rail], eye=(0.2, 0.25, 0.25), target=(0.45, -0.1, 0.03))
    seg = GeometricSegmenter()
    task = TaskSpec("knife", "handle", "knife-cut")
    merged = seg.masks(obs, task).target
    assert (merged & gts[2]).sum() > 0.8 * gts[2].sum(), "the rail's side merges with the knife without a model"
    model = np.random.default_rng(0).uniform([0.34, -0.1125, 0.05], [0.56, -0.0875, 0.07], (4000, 3))
    seg.hint_target(model)
    m = seg.masks(obs, task).target
    assert (m & gts[1]).sum() == gts[1].sum() and (m & gts[2]).sum() < 0.1 * gts[2].sum()
    # the first frame trims by the fit score's own model, registered from at most fit_points (600) of the
    # cluster's points: its base may sit a hair off, so a few knife pixels (< 1 %) may go with the rail
    first = GeometricSegmenter(score_fn=ShapePriorFitScore()).masks(obs, task).target
    assert (first & gts[1]).sum() >= 0.99 * gts[1].sum() and (first & gts[2]).sum() < 0.3 * (merged & gts[2]).sum()
    full = GeometricSegmenter(score_fn=ShapePriorFitScore(fit_points=None, fit_starts=None)).masks(obs, task).target
    assert (full & gts[1]).sum() == gts[1].sum() and (full & gts[2]).sum() < 0.3 * (merged & gts[2]).sum()


def test_size_prior_reads_an_object_seen_over_an_occluder_from_its_support():
    """The rim of a mug behind a taller occluder (its top 2 cm seen) is a plausible mug when the table
    height is known, and not from the rim alone; a floating flat piece stays a flat piece."""
    from atap.perception.size_prior import resting_extents, size_plausibility

    rng = np.random.default_rng(0)
    a = rng.uniform(0, 2 * np.pi, 1500)
    rim = np.c_[0.45 + 0.04 * np.cos(a), 0.04 * np.sin(a), rng.uniform(0.08, 0.10, 1500)]
    assert size_plausibility(rim, "mug") < 0.1
    assert size_plausibility(rim, "mug", 0.0) > 0.9
    assert resting_extents(rim, 0.0)[2] == pytest.approx(0.1, abs=0.002)
    assert size_plausibility(rim, "mug", 0.09) < 0.1          # the support right under it: a flat ring
