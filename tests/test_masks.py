"""Mask providers: simulator segmentation and geometric segmentation on ray-cast depth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from atap.errors import ConfigError, InvalidObservationError, PerceptionError
from atap.geometry.camera import intrinsics_from_fov
from atap.geometry.raycast import RayScene, box_mesh
from atap.geometry.transforms import look_at
from atap.observation import Observation, SimExtras
from atap.perception.masks import GeometricSegmenter, MaskProvider, SimSegmentationMasks, make_mask_provider
from atap.perception.size_prior import cluster_extents, size_plausibility
from atap.perception.types import TaskSpec

MUG = TaskSpec("mug", "handle", "mug-pour")
KNIFE = TaskSpec("knife", "handle", "knife-cut")
SHAPE = (192, 256)

# Scene: table top at z = 0, a mug-sized cylinder and a knife-sized flat box on it.
TABLE = box_mesh(np.array([0.45, 0.0, -0.025]), np.array([0.8, 1.0, 0.05]))
_cyl = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
CYLINDER = (np.asarray(_cyl.vertices) + [0.50, 0.10, 0.05], np.asarray(_cyl.faces))
KNIFE_BOX = box_mesh(np.array([0.45, -0.10, 0.01]), np.array([0.22, 0.025, 0.02]))


def render(meshes, eye, target, shape=SHAPE, hfov=70.0):
    """Ray-cast depth (H, W) and per-mesh GT masks (list of (H, W) bool) for a pinhole camera."""
    h, w = shape
    K = intrinsics_from_fov(w, h, hfov)
    T = look_at(np.asarray(eye, float), np.asarray(target, float))
    v, u = np.mgrid[0:h, 0:w]
    d_cam = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones((h, w))], -1).reshape(-1, 3)
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    d_base = d_cam @ T[:3, :3].T
    origins = np.broadcast_to(T[:3, 3], d_base.shape)

    def cast(ms):
        scene = RayScene()
        for m in ms:
            scene.add_mesh(*m)
        return scene.hit_distance(origins, d_base)

    t = cast(meshes)
    depth = np.where(np.isfinite(t), t * d_cam[:, 2], np.nan).reshape(h, w).astype(np.float32)
    with np.errstate(invalid="ignore"):
        gts = [(np.isfinite(ti) & (np.abs(ti - t) < 1e-5)).reshape(h, w) for ti in (cast([m]) for m in meshes)]
    obs = Observation(rgb=np.zeros((h, w, 3), np.uint8), depth=depth, K=K, T_base_cam=T)
    return obs, gts


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.fixture(scope="module")
def oblique():
    return render([TABLE, CYLINDER, KNIFE_BOX], eye=(0.05, 0.0, 0.45), target=(0.47, 0.0, 0.0))


@pytest.fixture(scope="module")
def side():
    return render([TABLE, CYLINDER, KNIFE_BOX], eye=(0.50, -0.35, 0.40), target=(0.47, 0.0, 0.0))


# --- geometric ---------------------------------------------------------------------------------

def _match(masks, gt_obj):
    """Best IoU of any mask in ``masks`` with the GT object mask."""
    return max(iou(m, gt_obj) for m in masks)


@pytest.mark.parametrize("view", ["oblique", "side"])
def test_geometric_recovers_both_objects_and_excludes_table(view, request):
    obs, (gt_table, gt_cyl, gt_knife) = request.getfixturevalue(view)
    assert gt_cyl.sum() > 300 and gt_knife.sum() > 150  # the scene is really in view
    sm = GeometricSegmenter().masks(obs, MUG)
    allm = [sm.target] + sm.others
    assert iou(sm.target, gt_cyl) >= 0.9
    assert _match(sm.others, gt_knife) >= 0.9
    assert len(sm.others) == 1
    union = np.logical_or.reduce(allm)
    assert (union & gt_table).sum() <= 0.01 * gt_table.sum()


def test_geometric_robust_to_noise_and_dropouts(oblique):
    obs, (gt_table, gt_cyl, gt_knife) = oblique
    rng = np.random.default_rng(0)
    d = obs.depth + rng.normal(0.0, 0.001, obs.depth.shape).astype(np.float32)  # 1 mm noise
    d[rng.random(d.shape) < 0.05] = np.nan                                      # 5 % dropouts
    noisy = Observation(rgb=obs.rgb, depth=d, K=obs.K, T_base_cam=obs.T_base_cam)
    valid = np.isfinite(d)
    sm = GeometricSegmenter().masks(noisy, KNIFE)
    assert iou(sm.target, gt_knife & valid) >= 0.9
    assert len(sm.others) == 1 and iou(sm.others[0], gt_cyl & valid) >= 0.9
    assert not ((sm.target | sm.others[0]) & gt_table).any()


def test_geometric_default_scorer_follows_category(oblique):
    obs, (_, gt_cyl, gt_knife) = oblique
    assert iou(GeometricSegmenter().masks(obs, KNIFE).target, gt_knife) >= 0.9
    assert iou(GeometricSegmenter().masks(obs, MUG).target, gt_cyl) >= 0.9


def test_geometric_injected_scorer(oblique):
    obs, (_, gt_cyl, gt_knife) = oblique
    seen = []

    def flattest(points):
        seen.append(points.shape)
        return -float(np.ptp(points[:, 2]))

    sm = make_mask_provider("geometric", score_fn=flattest).masks(obs, MUG)
    assert iou(sm.target, gt_knife) >= 0.9            # the scorer overrides the category prior
    assert len(seen) == 2 and all(s[1] == 3 for s in seen)
    # min_score: nothing qualifies -> empty target, both objects are "others"
    sm = GeometricSegmenter(score_fn=lambda p: 0.0, min_score=1.0).masks(obs, MUG)
    assert not sm.target.any() and len(sm.others) == 2


def test_geometric_tracks_target_across_views(oblique, side):
    seg = GeometricSegmenter(score_fn=lambda p: -float(np.ptp(p[:, 2])))  # picks the knife first
    assert iou(seg.masks(oblique[0], MUG).target, oblique[1][2]) >= 0.9
    assert iou(seg.masks(side[0], MUG).target, side[1][2]) >= 0.9    # tracked, still the knife
    seg.reset()
    seg.score_fn = None
    assert iou(seg.masks(side[0], MUG).target, side[1][1]) >= 0.9   # scored afresh: the mug


def test_geometric_deterministic(oblique):
    a = GeometricSegmenter().masks(oblique[0], MUG)
    b = GeometricSegmenter().masks(oblique[0], MUG)
    assert np.array_equal(a.target, b.target)
    assert all(np.array_equal(x, y) for x, y in zip(a.others, b.others))
    # the support plane itself repeats to the bit on a noisy frame (Open3D's RANSAC did not: isl-org/Open3D#5647)
    obs = oblique[0]
    d = obs.depth + np.random.default_rng(0).normal(0.0, 0.003, obs.depth.shape).astype(np.float32)
    noisy = Observation(rgb=obs.rgb, depth=d, K=obs.K, T_base_cam=obs.T_base_cam)
    planes = [GeometricSegmenter().segment(noisy).plane for _ in range(6)]
    assert all(np.array_equal(p, planes[0]) for p in planes)


def test_geometric_empty_table_and_bad_depth():
    obs, _ = render([TABLE], eye=(0.05, 0.0, 0.45), target=(0.47, 0.0, 0.0))
    sm = GeometricSegmenter().masks(obs, MUG)
    assert not sm.target.any() and sm.others == []
    nan = Observation(rgb=obs.rgb, depth=np.full(SHAPE, np.nan, np.float32), K=obs.K, T_base_cam=obs.T_base_cam)
    with pytest.raises(InvalidObservationError, match="no valid pixel"):
        GeometricSegmenter().masks(nan, MUG)


def test_geometric_needs_horizontal_plane():
    wall = box_mesh(np.array([1.0, 0.0, 0.3]), np.array([0.05, 2.0, 2.0]))  # vertical wall, no table
    obs, _ = render([wall], eye=(0.3, 0.0, 0.3), target=(1.0, 0.0, 0.3))
    with pytest.raises(PerceptionError, match="support plane"):
        GeometricSegmenter().masks(obs, MUG)
    sm = GeometricSegmenter(require_plane=False).masks(obs, MUG)  # the wall is then one cluster
    assert len(sm.others) + int(sm.target.any()) == 1


def test_size_prior_features():
    rng = np.random.default_rng(0)
    p = rng.uniform([-0.11, -0.0125, 0.0], [0.11, 0.0125, 0.02], size=(2000, 3))
    np.testing.assert_allclose(cluster_extents(p, support_z=0.0), [0.22, 0.025, 0.02], atol=2e-3)
    assert size_plausibility(p, "knife", 0.0) == pytest.approx(1.0)
    assert size_plausibility(p, "mug", 0.0) < 0.01
    assert 0 < size_plausibility(p, "no-such-category", 0.0) <= 1


# --- sim ---------------------------------------------------------------------------------------

def _sim_obs(seg, labels):
    h, w = seg.shape
    return Observation(rgb=np.zeros((h, w, 3), np.uint8), depth=np.ones((h, w), np.float32),
                       K=intrinsics_from_fov(w, h, 90.0), T_base_cam=np.eye(4),
                       sim=SimExtras(segmentation=seg.astype(np.int32), labels=labels))


LABELS = {0: "table", 1: "robot", 3: "mug", 4: "mug", 5: "box", 6: "support", 7: "knife"}


def test_sim_picks_largest_and_tracks():
    seg = np.full((20, 30), 0)
    seg[2:6, 2:6] = 3            # mug 3: 16 px
    seg[10:18, 10:18] = 4        # mug 4: 64 px -> target
    seg[0:3, 20:30] = 5          # box
    seg[15:20, 25:30] = 6        # support (excluded)
    seg[19, 0:5] = 1             # robot (excluded)
    seg[5:7, 20:22] = 9          # unlabelled body (ignored)
    prov = SimSegmentationMasks()
    sm = prov.masks(_sim_obs(seg, LABELS), MUG)
    assert prov.target_id == 4 and np.array_equal(sm.target, seg == 4)
    assert sm.other_labels == ["mug", "box"]
    assert np.array_equal(sm.others[0], seg == 3) and np.array_equal(sm.others[1], seg == 5)
    # Later frame: mug 3 now larger, but the target stays body 4.
    seg2 = np.full((20, 30), 0)
    seg2[0:15, 0:15] = 3
    seg2[16:18, 16:18] = 4
    sm2 = prov.masks(_sim_obs(seg2, LABELS), MUG)
    assert prov.target_id == 4 and sm2.target.sum() == 4
    # Target fully hidden: empty target mask, identity kept.
    seg3 = np.where(seg2 == 4, 0, seg2)
    sm3 = prov.masks(_sim_obs(seg3, LABELS), MUG)
    assert not sm3.target.any() and prov.target_id == 4 and sm3.other_labels == ["mug"]
    prov.reset()
    assert prov.masks(_sim_obs(seg2, LABELS), MUG).target.sum() == 225 and prov.target_id == 3


def test_sim_not_visible_then_found_and_link_bits():
    prov = SimSegmentationMasks()
    seg = np.full((10, 10), -1)
    seg[0:5, 0:5] = 5
    sm = prov.masks(_sim_obs(seg, LABELS), KNIFE)
    assert not sm.target.any() and prov.target_id is None and sm.other_labels == ["box"]
    seg[6:9, 6:9] = 7 + (2 << 24)  # PyBullet object+link encoding
    sm = prov.masks(_sim_obs(seg, LABELS), KNIFE)
    assert prov.target_id == 7 and sm.target.sum() == 9
    assert prov.masks(_sim_obs(seg, LABELS), MUG).target.sum() == 0  # new category: re-chosen
    assert prov.target_id is None


def test_sim_errors_and_registry():
    obs = Observation(rgb=np.zeros((4, 4, 3), np.uint8), depth=np.ones((4, 4), np.float32),
                      K=intrinsics_from_fov(4, 4, 90.0), T_base_cam=np.eye(4))
    with pytest.raises(PerceptionError, match="geometric"):
        SimSegmentationMasks().masks(obs, MUG)
    assert isinstance(make_mask_provider("sim"), MaskProvider)
    assert isinstance(make_mask_provider("geometric", cluster_eps=0.02), MaskProvider)
    with pytest.raises(ConfigError, match="sim"):
        make_mask_provider("sam2")
    with pytest.raises(ConfigError, match="unknown GeometricSegmenter option"):
        make_mask_provider("geometric", eps=0.02)
    with pytest.raises(ConfigError):
        GeometricSegmenter(voxel_size=0.0)


def test_the_segmenter_is_configured_by_the_session_config():
    from atap.episode.config import ATAPConfig

    cfg = ATAPConfig().with_overrides(["segmenter.max_chroma=0.04", "segmenter.track_radius=0.08"])
    seg = make_mask_provider(cfg.mask_provider, cfg.perception, cfg.segmenter)
    assert (seg.params.max_chroma, seg.params.track_radius) == (0.04, 0.08)
    assert cfg.hash() != ATAPConfig().hash(), "the segmenter's parameters are part of a row's config"
    with pytest.raises(ConfigError, match="cluster_eps"):
        ATAPConfig().with_overrides(["segmenter.cluster_eps=-1"])


def test_perception_never_imports_sim():
    import pathlib

    import atap.perception.masks as m
    import atap.perception.task as t

    for mod in (m, t):
        src = pathlib.Path(mod.__file__).read_text()
        assert "atap.sim" not in src and "from atap import sim" not in src


# --- fragments of one object across an occluder -------------------------------------------------

# A 24 cm knife-like bar (2 cm high) under a box held 4-6 cm above its middle 14 cm: from above, the camera
# sees two 5 cm pieces 14 cm apart (farther than merge_gap), with the gap between them hidden by the box.
BAR = box_mesh(np.array([0.45, 0.0, 0.01]), np.array([0.24, 0.025, 0.02]))
LID = box_mesh(np.array([0.45, 0.0, 0.05]), np.array([0.14, 0.08, 0.02]))
ABOVE = dict(eye=(0.45, 0.0, 0.60), target=(0.45, 0.0, 0.0))


def _flat_length(points):
    """Score: the cluster's length when it is low and flat (the bar or its pieces), else 0."""
    ext = cluster_extents(points)
    return float(ext[0]) if np.percentile(points[:, 2], 98) < 0.03 else 0.0


def test_hidden_gap_needs_the_gap_hidden():
    from scipy.spatial import cKDTree

    from atap.perception.fragments import hidden_gap

    pieces = [np.array([[0.36, 0.0, 0.02], [0.37, 0.0, 0.02]]), np.array([[0.53, 0.0, 0.02], [0.54, 0.0, 0.02]])]
    tree = cKDTree(pieces[1])
    covered, _ = render([TABLE, BAR, LID], **ABOVE)
    open_gap, _ = render([TABLE, BAR], **ABOVE)          # the camera sees the bar's middle: not seen through
    bare, _ = render([TABLE], **ABOVE)                   # only the table in the gap: seen through
    assert hidden_gap(pieces[0], tree, covered, max_gap=0.3, margin=0.01)
    assert not hidden_gap(pieces[0], tree, bare, max_gap=0.3, margin=0.01)
    assert not hidden_gap(pieces[0], tree, open_gap, max_gap=0.3, margin=0.01)   # visible at its own depth
    assert not hidden_gap(pieces[0], tree, covered, max_gap=0.1, margin=0.01)     # farther than max_gap


def test_first_frame_joins_fragments_across_a_hidden_gap():
    obs, (_, gt_bar, gt_lid) = render([TABLE, BAR, LID], **ABOVE)
    assert gt_lid.sum() > 0 and gt_bar.sum() > 200
    seg = GeometricSegmenter(score_fn=_flat_length)
    assert len(seg.segment(obs).clusters) == 3           # two pieces and the lid
    assert iou(seg.masks(obs, KNIFE).target, gt_bar) >= 0.9
    alone = GeometricSegmenter(score_fn=_flat_length, bridge_hidden=False).masks(obs, KNIFE).target
    assert iou(alone, gt_bar) < 0.6                      # without the bridge, one piece wins
    # the same two pieces with the table visible between them stay apart
    apart = [box_mesh(np.array([x, 0.0, 0.01]), np.array([0.05, 0.025, 0.02])) for x in (0.355, 0.545)]
    obs2, (_, gt_a, gt_b) = render([TABLE, *apart], **ABOVE)
    target = GeometricSegmenter(score_fn=_flat_length).masks(obs2, KNIFE).target
    assert max(iou(target, gt_a), iou(target, gt_b)) >= 0.9 and iou(target, gt_a | gt_b) < 0.6


class _PieceScore:
    """Scores the left piece highest (its union with the right piece lower) and registers a model of the whole bar."""

    def __init__(self, model):
        self.model = model

    def __call__(self, points):
        return 1.0 if points[:, 0].max() < 0.45 else 0.5

    def model_for(self, points):
        return self.model


def test_first_frame_target_grows_by_the_clusters_its_model_explains():
    obs, (_, gt_bar, _) = render([TABLE, BAR, LID], **ABOVE)
    model = trimesh.sample.sample_surface(trimesh.Trimesh(*BAR), 4000, seed=0)[0]
    grown = GeometricSegmenter(score_fn=_PieceScore(np.asarray(model)), bridge_hidden=False).masks(obs, KNIFE)
    assert iou(grown.target, gt_bar) >= 0.9              # the right piece lies on the model: it joins
    assert len(grown.others) == 1                        # the lid stays a non-target
    alone = GeometricSegmenter(score_fn=_PieceScore(None), bridge_hidden=False).masks(obs, KNIFE)
    assert iou(alone.target, gt_bar) < 0.6


def test_a_wall_merged_into_the_tracked_target_is_cut_off_at_the_model():
    """A wall 5 mm from the mug, of the same colour, merges with it in clustering; the tracked target keeps only
    what lies near the registered model and the wall becomes a non-target object (track_crop None: kept whole)."""
    wall = box_mesh(np.array([0.50, 0.155, 0.10]), np.array([0.30, 0.02, 0.20]))   # 5 mm beside the cylinder
    first, _ = render([TABLE, CYLINDER], eye=(0.05, 0.0, 0.45), target=(0.47, 0.0, 0.0))
    later, (_, gt_cyl, gt_wall) = render([TABLE, CYLINDER, wall], eye=(0.50, -0.35, 0.40), target=(0.47, 0.0, 0.0))
    model = trimesh.sample.sample_surface(_cyl, 3000, seed=0)[0] + [0.50, 0.10, 0.05]
    out = {}
    for crop in (0.03, None):
        seg = GeometricSegmenter(track_crop=crop)
        seg.masks(first, MUG)
        seg.hint_target(model)
        out[crop] = seg.masks(later, MUG)
    kept, whole = out[0.03], out[None]
    assert iou(whole.target, gt_cyl) < 0.5 and (whole.target & gt_wall).sum() > 0.5 * gt_wall.sum()   # merged
    # all of the mug stays; of the wall, only a band within track_crop (3 cm) of the model's surface
    assert (kept.target & gt_cyl).sum() >= 0.95 * gt_cyl.sum() and (kept.target & gt_wall).sum() < 0.1 * gt_wall.sum()
    assert iou(kept.target, gt_cyl) >= 0.6 and any("near the model" in n for n in kept.notes)
    assert _match(kept.others, gt_wall) >= 0.85
    with pytest.raises(ConfigError, match="track_crop"):
        GeometricSegmenter(track_crop=0.0)
