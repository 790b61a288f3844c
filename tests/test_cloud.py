"""Target cloud (Eq. 1), occluder boxes, free space, perception config and input robustness."""

import json

import numpy as np
import pytest

from atap.errors import ConfigError, EmptyMaskError, InvalidObservationError
from atap.geometry.raycast import box_mesh
from atap.geometry.transforms import look_at
from atap.observation import Observation
from atap.perception.cloud import (FreeSpace, OccluderMap, TargetCloud, backproject_target, boxes_from_masks,
                                   boxes_overlap, fit_box)
from atap.perception.config import (AffordanceConfig, CloudConfig, PerceptionConfig, RegistrationConfig,
                                    ShapePriorConfig)
from atap.perception.types import Box

from synthetic import render, rot_z, top_view_pose


def _box_frame(center=(0.45, 0.0, 0.03), extent=(0.1, 0.06, 0.06), yaw=0.3, T=None, occluders=()):
    R = rot_z(yaw)
    return render(box_mesh(center, extent, R), T if T is not None else top_view_pose(), list(occluders))


# ------------------------------------------------------------------ Eq. (1)

def test_backproject_top_face_of_box_lies_on_it():
    f = _box_frame()
    p = backproject_target(f.obs, f.target)
    assert p.shape[1] == 3 and len(p) > 100
    # seen from above: the top face at z = 0.06 inside the rotated footprint
    assert np.allclose(p[:, 2], 0.06, atol=1e-4)
    local = (p[:, :2] - [0.45, 0.0]) @ rot_z(0.3)[:2, :2]
    assert np.all(np.abs(local) <= np.array([0.05, 0.03]) + 1e-3)


def test_backproject_drops_invalid_depth_and_clips_table():
    f = _box_frame()
    d = f.obs.depth.copy()
    v, u = np.nonzero(f.target)
    d[v[:50], u[:50]] = np.nan
    obs = Observation(f.obs.rgb, d, f.obs.K, f.obs.T_base_cam)
    assert len(backproject_target(obs, f.target)) == f.target.sum() - 50
    # a mask covering the table too: table points are clipped at table_height + margin
    everything = np.ones_like(f.target)
    p = backproject_target(f.obs, everything, CloudConfig(table_height=0.0))
    assert p[:, 2].min() >= 0.003 - 1e-9
    assert len(p) == f.target.sum() - 0  # only the box remains


def test_backproject_empty_and_tiny_masks_raise_with_hint():
    f = _box_frame()
    with pytest.raises(EmptyMaskError, match="empty"):
        backproject_target(f.obs, np.zeros_like(f.target))
    m = np.zeros_like(f.target)
    v, u = np.nonzero(f.target)
    m[v[:3], u[:3]] = True
    with pytest.raises(EmptyMaskError, match="need >= 10"):
        backproject_target(f.obs, m)
    with pytest.raises(InvalidObservationError, match="shape"):
        backproject_target(f.obs, f.target[:-1])


def test_target_cloud_accumulates_views_with_ids():
    f1 = _box_frame()
    f2 = _box_frame(T=look_at([0.75, 0.2, 0.3], [0.45, 0.0, 0.03]))
    tc = TargetCloud(CloudConfig(voxel_size=0.004))
    assert tc.add(f1.obs, f1.target) == 0
    n1 = len(tc)
    assert tc.add(f2.obs, f2.target) == 1
    assert len(tc) > n1 and set(np.unique(tc.view_ids)) == {0, 1}
    # voxel downsampling: at most one point per 4 mm voxel
    keys = np.floor(tc.points / 0.004).astype(int)
    assert len(np.unique(keys, axis=0)) == len(tc)
    # points of the second view include the box's side faces (x or y at the box boundary)
    assert np.any(tc.points[tc.view_ids == 1, 2] < 0.05)


# ------------------------------------------------------------------ occluder boxes

def test_boxes_from_masks_oriented_and_extended_to_table():
    occ = box_mesh([0.5, 0.1, 0.05], [0.12, 0.05, 0.1], rot_z(0.5))
    f = render(box_mesh([0.35, -0.1, 0.02], [0.04, 0.04, 0.04]), top_view_pose(), [occ])
    (b,) = boxes_from_masks(f.obs, f.others, CloudConfig(occluder_extend_to_table=True))
    yaw = np.arctan2(b.R[1, 0], b.R[0, 0])
    assert abs(yaw - 0.5) < 0.05
    # seen from above only the top is visible; the box still reaches down to the table
    assert abs((b.center[2] - b.extent[2] / 2) - 0.0) < 1e-6
    assert abs((b.center[2] + b.extent[2] / 2) - 0.1) < 2e-3
    assert np.allclose(b.extent[:2], [0.12, 0.05], atol=0.01)
    assert np.allclose(b.center[:2], [0.5, 0.1], atol=0.006)
    (aa,) = boxes_from_masks(f.obs, f.others, CloudConfig(occluder_oriented=False, occluder_extend_to_table=True))
    assert np.allclose(aa.R, np.eye(3))
    assert aa.extent[0] * aa.extent[1] > 1.3 * 0.12 * 0.05  # the axis-aligned box of a rotated box is larger


def test_occluder_map_merges_views_of_one_object_and_keeps_two_apart():
    occ1 = box_mesh([0.55, 0.12, 0.05], [0.08, 0.08, 0.1])
    occ2 = box_mesh([0.35, -0.15, 0.04], [0.06, 0.06, 0.08])
    tgt = box_mesh([0.45, 0.0, 0.02], [0.04, 0.04, 0.04])
    om = OccluderMap()
    for T in (top_view_pose(), look_at([0.9, 0.3, 0.3], [0.45, 0.0, 0.03])):
        f = render(tgt, T, [occ1, occ2])
        om.add(f.obs, f.others, ["box_a", "box_b"])
    assert len(om) == 2
    a = [b for b in om.boxes if b.label == "box_a"][0]
    assert np.allclose(a.center[:2], [0.55, 0.12], atol=0.01)
    assert not boxes_overlap(om.boxes[0], om.boxes[1])


def test_boxes_overlap_separating_axis():
    a = Box(np.array([0, 0, 0.05]), np.array([0.1, 0.1, 0.1]))
    b = Box(np.array([0.12, 0, 0.05]), np.array([0.1, 0.1, 0.1]))
    assert not boxes_overlap(a, b) and boxes_overlap(a, b, gap=0.011)
    c = Box(np.array([0.08, 0.08, 0.05]), np.array([0.1, 0.02, 0.1]), rot_z(np.pi / 4))
    assert boxes_overlap(a, c)  # its corner reaches (0.045, 0.045), inside a
    d = Box(np.array([0.1, 0.1, 0.05]), np.array([0.1, 0.02, 0.1]), rot_z(np.pi / 4))
    assert not boxes_overlap(a, d)  # nearest corner (0.065, 0.065): outside, though the AABBs overlap
    e = Box(np.array([0.0, 0.0, 0.2]), np.array([0.1, 0.1, 0.05]))
    assert not boxes_overlap(a, e)  # separated in z


def test_fit_box_single_point_cloud_is_safe():
    b = fit_box(np.array([[0.4, 0.0, 0.05]] * 12))
    assert np.all(b.extent > 0)


# ------------------------------------------------------------------ free space

def test_free_space_conflict_in_front_not_behind():
    f = _box_frame()
    fs = FreeSpace([f.obs], window=3)
    above_table = np.array([[0.30, 0.15, 0.05], [0.60, -0.15, 0.10]])    # camera saw the table through these
    under_box = np.array([[0.45, 0.0, 0.02]])                              # behind the seen top face
    below_table = np.array([[0.30, 0.15, -0.02]])
    assert fs.conflict(above_table, 0.01).all()
    assert not fs.conflict(under_box, 0.01).any()
    assert not fs.conflict(below_table, 0.01).any()
    # NaN depth is unknown, never "seen through"
    obs = Observation(f.obs.rgb, np.full_like(f.obs.depth, np.nan), f.obs.K, f.obs.T_base_cam)
    assert not FreeSpace([obs]).conflict(above_table, 0.01).any()
    # (M, N, 3) batches
    assert FreeSpace([f.obs]).conflict(np.stack([above_table, above_table]), 0.01).shape == (2, 2)


# ------------------------------------------------------------------ config

def test_perception_config_defaults_round_trip_and_validate():
    cfg = PerceptionConfig()
    r = cfg.registration
    assert (r.K, r.lambda_G, r.lambda_R, r.sigma_scale, r.sigma_floor) == (3, 0.3, 0.5, 0.5, 0.01)
    assert cfg.affordance.gamma == {"mug": 0.4, "knife": 0.2, "scissors": 0.05}
    d = json.loads(json.dumps(cfg.to_dict()))
    assert PerceptionConfig.from_dict(d) == cfg
    r2 = RegistrationConfig(prune_delta_rho=float("inf"))
    assert RegistrationConfig.from_dict(json.loads(json.dumps(r2.to_dict()))) == r2


@pytest.mark.parametrize("cls,kw,field", [
    (RegistrationConfig, {"K": 0}, "K"),
    (RegistrationConfig, {"lambda_G": -1.0}, "lambda_G"),
    (RegistrationConfig, {"ghost_window": 4}, "ghost_window"),
    (RegistrationConfig, {"scale_min": 1.5}, "scale_min"),
    (CloudConfig, {"voxel_size": 0.0}, "voxel_size"),
    (CloudConfig, {"min_valid_pixels": 2}, "min_valid_pixels"),
    (ShapePriorConfig, {"n_points": 10}, "n_points"),
    (AffordanceConfig, {"gamma": {"mug": 1.5}}, "gamma"),
])
def test_config_errors_name_field_and_range(cls, kw, field):
    with pytest.raises(ConfigError, match=field):
        cls(**kw)


def test_config_from_dict_rejects_unknown_keys():
    with pytest.raises(ConfigError, match="valid keys"):
        RegistrationConfig.from_dict({"KK": 3})
    with pytest.raises(ConfigError, match="valid keys"):
        PerceptionConfig.from_dict({"registrations": {}})


def test_boxes_not_extended_by_default_leave_space_under_a_seen_top():
    occ = box_mesh([0.5, 0.1, 0.05], [0.12, 0.05, 0.1], rot_z(0.5))
    f = render(box_mesh([0.35, -0.1, 0.02], [0.04, 0.04, 0.04]), top_view_pose(), [occ])
    (b,) = boxes_from_masks(f.obs, f.others)
    assert b.center[2] - b.extent[2] / 2 > 0.01  # only seen surfaces: no fill down to the table (z = 0)
