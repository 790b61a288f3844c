"""Antipodal grasp generator and Panda hand collision model (synthetic clouds, seeded)."""

from __future__ import annotations

import numpy as np
import trimesh
import pytest

from atap.errors import ConfigError, InvalidObservationError, PerceptionError
from atap.geometry.sampling import voxel_downsample
from atap.grasping import (AntipodalConfig, AntipodalGraspGenerator, GraspCandidate, GraspGenerator,
                           friction_cone_ok, make_grasp_generator, points_in_gripper)
from atap.grasping.gripper import PANDA_HAND, hand_min_height
from atap.robot import PANDA_MAX_OPENING

# ---------------------------------------------------------------------------------------------
# Synthetic clouds (also used by test_grasp_ranking.py and benchmarks/bench_grasps.py)

BOX_EXTENT = (0.05, 0.03, 0.10)  # x, y, z (m), resting on the table z = 0, centred at x = y = 0
MUG_R_OUT, MUG_R_IN, MUG_H = 0.04, 0.036, 0.10
HANDLE_R, HANDLE_TUBE, HANDLE_CENTER = 0.03, 0.006, (0.04, 0.0, 0.05)  # torus ring in the xz-plane


def make_box_cloud(n: int = 4000, extent=BOX_EXTENT, center_xy=(0.0, 0.0), rng=None,
                   bottom: bool = False) -> np.ndarray:
    """(n, 3) points uniform on an axis-aligned box surface standing on z = 0 (bottom face optional)."""
    rng = np.random.default_rng(0) if rng is None else rng
    ex, ey, ez = extent
    faces = [(0, +1, ey * ez), (0, -1, ey * ez), (1, +1, ex * ez), (1, -1, ex * ez), (2, +1, ex * ey)]
    if bottom:
        faces.append((2, -1, ex * ey))
    area = np.array([f[2] for f in faces])
    which = rng.choice(len(faces), size=n, p=area / area.sum())
    u = rng.uniform(-0.5, 0.5, size=(n, 3)) * np.array(extent)
    for fi, (ax, sgn, _) in enumerate(faces):
        u[which == fi, ax] = sgn * extent[ax] / 2
    u[:, 2] += ez / 2
    u[:, :2] += np.asarray(center_xy, float)
    return u


def make_mug_cloud(n: int = 5000, rng=None, with_labels: bool = False):
    """(n, 3) points on a mug: thick-walled cylinder shell (outer r 4 cm, inner 3.6 cm, h 10 cm),
    rim annulus, inner bottom, and a handle torus ring (R 3 cm, tube 6 mm) in the xz-plane outside the
    body. with_labels: also return (n,) bool, True on the handle."""
    rng = np.random.default_rng(0) if rng is None else rng
    t_bot = 0.006
    a_out = 2 * np.pi * MUG_R_OUT * MUG_H
    a_in = 2 * np.pi * MUG_R_IN * (MUG_H - t_bot)
    a_rim = np.pi * (MUG_R_OUT ** 2 - MUG_R_IN ** 2)
    a_bot = np.pi * MUG_R_IN ** 2
    a_handle = 2 * np.pi * HANDLE_TUBE * np.pi * HANDLE_R  # about half the ring is outside the body
    areas = np.array([a_out, a_in, a_rim, a_bot, a_handle])
    part = rng.choice(5, size=4 * n, p=areas / areas.sum())
    th = rng.uniform(0, 2 * np.pi, 4 * n)
    zz = rng.uniform(0, 1, 4 * n)
    pts = np.zeros((4 * n, 3))
    r = np.where(part == 0, MUG_R_OUT, MUG_R_IN)
    rr = np.sqrt(rng.uniform(MUG_R_IN ** 2, MUG_R_OUT ** 2, 4 * n))
    rb = MUG_R_IN * np.sqrt(rng.uniform(0, 1, 4 * n))
    pts[:, 0], pts[:, 1] = r * np.cos(th), r * np.sin(th)
    pts[:, 2] = np.where(part == 0, zz * MUG_H, t_bot + zz * (MUG_H - t_bot))
    m = part == 2
    pts[m] = np.stack([rr[m] * np.cos(th[m]), rr[m] * np.sin(th[m]), np.full(m.sum(), MUG_H)], 1)
    m = part == 3
    pts[m] = np.stack([rb[m] * np.cos(th[m]), rb[m] * np.sin(th[m]), np.full(m.sum(), t_bot)], 1)
    m = part == 4
    phi = rng.uniform(0, 2 * np.pi, m.sum())  # around the tube
    ring = rng.uniform(-np.pi / 2, np.pi / 2, m.sum())  # outer half of the ring (x > centre)
    cx, cy, cz = HANDLE_CENTER
    rad = HANDLE_R + HANDLE_TUBE * np.cos(phi)
    pts[m] = np.stack([cx + rad * np.cos(ring), cy + HANDLE_TUBE * np.sin(phi), cz + rad * np.sin(ring)], 1)
    handle = part == 4
    keep = ~handle | (np.hypot(pts[:, 0], pts[:, 1]) > MUG_R_OUT)  # drop handle points inside the body
    pts, handle = pts[keep][:n], handle[keep][:n]
    return (pts, handle) if with_labels else pts


def make_table_cloud(half: float = 0.25, step: float = 0.005) -> np.ndarray:
    """(n, 3) grid of table-top points at z = 0."""
    g = np.arange(-half, half + 1e-9, step)
    X, Y = np.meshgrid(g, g)
    return np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1)


def _hand_corners_base(c: GraspCandidate) -> np.ndarray:
    """(40, 3) base-frame corners of the finger, finger-base and palm boxes, built here from PANDA_HAND's numbers
    (independent of atap.grasping.gripper's box code)."""
    h, w = PANDA_HAND, c.width
    L, tip, th, tb = h.finger_length, h.tip_extension, h.finger_thickness, h.finger_base_thickness
    zb = -L + h.finger_base_length
    px, py, pz = h.palm_extent
    clear = AntipodalConfig().approach_clearance
    fx = h.finger_width / 2
    boxes = [((-fx, w / 2, -L), (fx, w / 2 + th, tip)), ((-fx, -w / 2 - th, -L), (fx, -w / 2, tip)),
             ((-fx, w / 2, -L), (fx, w / 2 + tb, zb)), ((-fx, -w / 2 - tb, -L), (fx, -w / 2, zb)),
             ((-px / 2, -py / 2, -h.palm_start - pz - clear), (px / 2, py / 2, -h.palm_start))]
    pts = [[(lo[0], hi[0])[i], (lo[1], hi[1])[j], (lo[2], hi[2])[k]]
           for lo, hi in boxes for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    pts = np.asarray(pts)
    return pts @ c.T_base_grasp[:3, :3].T + c.T_base_grasp[:3, 3]


def _assert_frames_valid(cands):
    for c in cands:
        R = c.T_base_grasp[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)            # right-handed
        np.testing.assert_allclose(R[:, 0], np.cross(R[:, 1], R[:, 2]), atol=1e-9)
        d = c.contacts[1] - c.contacts[0]
        np.testing.assert_allclose(R[:, 1], d / np.linalg.norm(d), atol=1e-9)  # y = closing axis
        assert abs(R[:, 1] @ R[:, 2]) < 1e-9                                  # z ⊥ y
        assert 0.0 <= c.quality <= 1.0
        assert c.width == pytest.approx(np.linalg.norm(d) + AntipodalConfig().width_margin)
        assert c.width <= PANDA_MAX_OPENING + 1e-12


@pytest.fixture(scope="module")
def box_result():
    P = make_box_cloud(rng=np.random.default_rng(1))
    gen = AntipodalGraspGenerator()
    out, info = gen.generate_with_info(P, None, np.random.default_rng(7))
    return P, out, info


def test_box_best_grasp_closes_across_short_sides(box_result):
    P, out, info = box_result
    assert len(out) >= 20, info
    q = [c.quality for c in out]
    assert q == sorted(q, reverse=True)
    _assert_frames_valid(out)
    ex, ey, _ = BOX_EXTENT
    for c in out:  # every grasp closes between opposite side faces (3 or 5 cm apart), never top/bottom
        assert abs(c.closing_axis[2]) < 0.5
        (x1, y1, _), (x2, y2, _) = c.contacts
        across_x = abs(abs(x1) - ex / 2) < 0.004 and abs(abs(x2) - ex / 2) < 0.004 and x1 * x2 < 0
        across_y = abs(abs(y1) - ey / 2) < 0.004 and abs(abs(y2) - ey / 2) < 0.004 and y1 * y2 < 0
        assert across_x or across_y, c.contacts
    best = out[0]
    assert max(abs(best.closing_axis[0]), abs(best.closing_axis[1])) > 0.95
    assert best.width == pytest.approx(min(ex, ey) + AntipodalConfig().width_margin, abs=0.003) or \
        best.width == pytest.approx(max(ex, ey) + AntipodalConfig().width_margin, abs=0.003)
    assert best.quality > 0.9
    # the generator's lean collision kernel agrees exactly with the public reference model on the
    # generator's (voxel-downsampled) collision set, and no raw point is inside the unpadded hand
    cfg = AntipodalConfig()
    (Pd,) = voxel_downsample(P, cfg.voxel_size)
    for c in out[:: max(1, len(out) // 60)]:
        m = points_in_gripper(Pd, c.T_base_grasp, c.width, padding=cfg.collision_padding,
                              approach_clearance=cfg.approach_clearance)
        assert not m["collision"].any()
        assert int(m["closing"].sum()) == c.info["n_support"]
        assert not points_in_gripper(P, c.T_base_grasp, c.width)["collision"].any()


def test_box_obstacle_and_table_respected(box_result):
    P, free_out, _ = box_result
    # obstacle block 4 x 8 x 12 cm, 12 mm from the box's +x face
    obstacle = make_box_cloud(3000, extent=(0.04, 0.08, 0.12), center_xy=(0.057, 0.0), rng=np.random.default_rng(2))
    scene = np.concatenate([obstacle, make_table_cloud()])
    out, info = AntipodalGraspGenerator().generate_with_info(P, scene, np.random.default_rng(7))
    assert len(out) > 0, info
    _assert_frames_valid(out)
    for c in out:
        assert not points_in_gripper(obstacle, c.T_base_grasp, c.width)["collision"].any()
        assert _hand_corners_base(c)[:, 2].min() >= 0.0                  # no part of the hand below the table
        assert hand_min_height(c.T_base_grasp, c.width, approach_clearance=0.05) >= 0.005 - 1e-9
        assert abs(c.closing_axis[0]) < 0.5   # closing along x would put a finger into the 12 mm gap
    # the checks can fail: without the scene, some grasps do hit the obstacle, and some poses hit the table
    hits = sum(points_in_gripper(obstacle, c.T_base_grasp, c.width)["collision"].any() for c in free_out)
    assert hits > 0
    assert info["n_table_rejected"] > 0


def test_mug_grasps_on_handle_and_body():
    P, handle = make_mug_cloud(with_labels=True, rng=np.random.default_rng(3))
    out, info = AntipodalGraspGenerator().generate_with_info(P, None, np.random.default_rng(0))
    assert len(out) > 0, info
    _assert_frames_valid(out)
    from scipy.spatial import cKDTree
    centers = np.stack([c.center for c in out])
    d_handle, _ = cKDTree(P[handle]).query(centers)
    on_handle = (d_handle < 0.015) & (centers[:, 0] > MUG_R_OUT + 0.005)
    r = np.hypot(centers[:, 0], centers[:, 1])
    on_body = (d_handle > 0.03) & (r > MUG_R_IN - 0.005) & (r < MUG_R_OUT + 0.005)   # rim / wall pinch
    assert on_handle.sum() >= 2, info
    assert on_body.sum() >= 5, info


def test_friction_cone_rejects_60_degrees():
    p1, p2 = np.zeros((1, 3)), np.array([[0.03, 0.0, 0.0]])
    line = np.array([1.0, 0.0, 0.0])

    def normal(deg):  # unit vector `deg` off the contact line
        a = np.deg2rad(deg)
        return np.array([[np.cos(a), np.sin(a), 0.0]])

    n2 = line[None]  # p2's outward normal along the line
    assert not friction_cone_ok(p1, p2, -normal(60), n2, 0.5)[0]
    assert not friction_cone_ok(p1, p2, -line[None], normal(60), 0.5)[0]
    assert not friction_cone_ok(p1, p2, -normal(28), n2, 0.5)[0]        # atan(0.5) = 26.57 deg
    assert friction_cone_ok(p1, p2, -normal(25), normal(-20), 0.5)[0]
    assert friction_cone_ok(p1, p2, -normal(60), n2, 2.0)[0]             # atan(2) = 63.4 deg


def test_generator_honours_friction_coefficient():
    P = make_mug_cloud(rng=np.random.default_rng(4))
    res = {}
    for mu in (0.5, 0.15):
        out, info = AntipodalGraspGenerator(AntipodalConfig(friction_coef=mu)).generate_with_info(
            P, None, np.random.default_rng(0))
        assert all(c.info["friction_cos"] >= np.cos(np.arctan(mu)) - 1e-9 for c in out)
        res[mu] = info["n_friction_ok"]
    assert res[0.15] < res[0.5]


def test_points_in_gripper_boxes():
    w = 0.04
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.2, 0.3)
    local = np.array([
        [0.0, 0.0, -0.01],           # between the pads: closing
        [0.0, w / 2 + 0.005, -0.02],  # inside the +y finger
        [0.0, -w / 2 - 0.005, 0.0],   # inside the -y finger
        [0.0, 0.09, -0.08],           # palm
        [0.05, 0.0, 0.0],             # beside the hand
        [0.0, 0.0, 0.05],             # in front of the fingertips
    ])
    m = points_in_gripper(local + T[:3, 3], T, w)
    assert m["closing"].tolist() == [True, False, False, False, False, False]
    assert m["right_finger"].tolist() == [False, True, False, False, False, False]
    assert m["left_finger"].tolist() == [False, False, True, False, False, False]
    assert m["palm"].tolist() == [False, False, False, True, False, False]
    assert m["collision"].tolist() == [False, True, True, True, False, False]
    # batch form (G, M)
    mb = points_in_gripper(local + T[:3, 3], np.stack([T, T]), np.array([w, 0.08]))
    assert mb["collision"].shape == (2, 6)
    assert not mb["collision"][1, 1]  # with an 8 cm opening that point is between the fingers


def test_hand_model_covers_the_urdf_collision_meshes():
    """Every vertex of the PyBullet Panda's hand and finger collision hulls, placed by the URDF joints at
    a 4 cm opening, lies in the box model (fingers, finger bases, palm) or between the fingers."""
    import os

    import pybullet_data

    from atap.robot import T_HAND_GRASP

    root = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    w, z_hand = 0.04, -T_HAND_GRASP[2, 3]                  # grasp frame z = hand frame z - 0.1034
    hand = trimesh.load(os.path.join(root, "hand.obj"), force="mesh").vertices + [0.0, 0.0, z_hand]
    finger = trimesh.load(os.path.join(root, "finger.obj"), force="mesh").vertices + [0.0, w / 2, 0.0584 + z_hand]
    pts = np.concatenate([hand, finger, finger * [1.0, -1.0, 1.0]])    # the right finger is the left one mirrored
    nudge = -1e-4 * np.sign(pts)                        # vertices on a box face count as inside
    nudge[len(hand):, 1] *= -3                         # the fingers' inner faces (0.1 mm proud): into the finger
    m = points_in_gripper(pts + nudge, np.eye(4), w)
    inside = m["collision"] | m["closing"]
    assert inside.all(), f"{(~inside).sum()} hull vertices outside the model, e.g. {pts[~inside][:3]}"
    assert m["palm"][:len(hand)].all()
    below_palm = np.arange(len(pts)) >= len(hand)
    below_palm &= pts[:, 2] > -PANDA_HAND.palm_start + 1e-4
    assert m["fingers"][below_palm].all()              # in front of the hand body, the finger boxes hold them


def test_hand_boxes_and_collision_masks_are_one_model():
    """The box corners (table test, corner heights) and the point masks (collision tests) come from one
    definition: a point is in a mask exactly when it lies in one of hand_boxes' boxes."""
    from atap.grasping.gripper import hand_boxes, hand_collision

    rng = np.random.default_rng(3)
    P = rng.uniform(-0.16, 0.05, (50000, 3)) * [0.5, 1.0, 1.0]
    for w, pad, clear in ((0.0, 0.0, 0.0), (0.03, 0.002, 0.05), (0.08, 0.001, 0.0)):
        fingers, palm = hand_collision(P[:, 0], P[:, 1], P[:, 2], w / 2, padding=pad, approach_clearance=clear)
        boxes = hand_boxes(w, padding=pad, approach_clearance=clear)
        assert set(boxes) == {"left_finger", "right_finger", "left_base", "right_base", "palm"}
        inside = {k: np.all((P >= lo[0]) & (P <= hi[0]), axis=1) for k, (lo, hi) in boxes.items()}
        np.testing.assert_array_equal(palm, inside["palm"])
        np.testing.assert_array_equal(fingers, np.any([v for k, v in inside.items() if k != "palm"], axis=0))
        assert fingers.any() and palm.any()


def test_deterministic_given_rng():
    P = make_box_cloud(rng=np.random.default_rng(1))
    gen = make_grasp_generator("antipodal")
    a = gen.generate(P, None, np.random.default_rng(5))
    b = gen.generate(P, None, np.random.default_rng(5))
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.T_base_grasp, y.T_base_grasp)
        assert x.quality == y.quality


def test_grasp_depth_and_camera_side_preference():
    P = make_box_cloud(rng=np.random.default_rng(1))
    out = AntipodalGraspGenerator(AntipodalConfig(grasp_depths=(-0.01,))).generate(P, None, np.random.default_rng(0))
    assert len(out) > 0
    for c in out[:20]:  # the contact midpoint sits 1 cm deeper than the frame origin (toward the palm)
        mid_local = (c.contacts.mean(axis=0) - c.center) @ c.T_base_grasp[:3, :3]
        np.testing.assert_allclose(mid_local, [0.0, 0.0, -0.01], atol=1e-9)
    cam = np.array([[0.6, 0.0, 0.05]])  # a camera on the +x side, at box height
    gen = AntipodalGraspGenerator(AntipodalConfig(camera_approach_weight=3.0))
    side = gen.generate(P, None, np.random.default_rng(0), camera_positions=cam)
    top = AntipodalGraspGenerator().generate(P, None, np.random.default_rng(0))
    # among grasps closing along y (whose approach may point along x), approaches come from the camera side
    ax_side = np.mean([c.approach[0] for c in side if abs(c.closing_axis[1]) > 0.9])
    ax_top = np.mean([c.approach[0] for c in top if abs(c.closing_axis[1]) > 0.9])
    assert ax_side < -0.5 and abs(ax_top) < 0.2


def test_camera_view_ids_orient_normals():
    from atap.grasping import orient_normals
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    n = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    cams = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -1.0]])
    out = orient_normals(pts, n, cams, np.array([0, 1]))
    np.testing.assert_array_equal(out, [[0, 0, 1], [0, 0, -1]])
    out = orient_normals(pts, n)  # away from the centroid (0.5, 0, 0): ambiguous in z, signs kept
    assert out.shape == (2, 3)
    P = make_box_cloud(rng=np.random.default_rng(1))
    cams = np.array([[0.4, 0.0, 0.4], [-0.4, 0.0, 0.4], [0.0, 0.4, 0.4], [0.0, -0.4, 0.4]])
    got = AntipodalGraspGenerator().generate(P, None, np.random.default_rng(0), camera_positions=cams)
    assert len(got) > 0
    vids = np.argmin(np.linalg.norm(P[:, None] - cams[None], axis=2), axis=1)
    got2 = AntipodalGraspGenerator().generate(P, None, np.random.default_rng(0), camera_positions=cams,
                                              view_ids=vids)
    assert len(got2) > 0
    with pytest.raises(ConfigError, match="view_ids"):
        AntipodalGraspGenerator().generate(P, None, np.random.default_rng(0), camera_positions=cams,
                                           view_ids=vids[:10])


def test_errors_and_registry():
    gen = make_grasp_generator("antipodal", n_contacts=200)
    assert isinstance(gen, GraspGenerator)
    assert gen.config.n_contacts == 200
    with pytest.raises(PerceptionError, match="min_target_points"):
        gen.generate(np.zeros((5, 3)), None, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="antipodal"):
        make_grasp_generator("anygrasp")
    with pytest.raises(ConfigError, match="valid keys"):
        make_grasp_generator("antipodal", nope=1)
    with pytest.raises(ConfigError):
        AntipodalConfig(friction_coef=-1.0)
    with pytest.raises(ConfigError):
        AntipodalConfig(max_opening=0.1)
    with pytest.raises(ConfigError):
        AntipodalConfig(quality_weights=(0.5, 0.5, 0.5))
    with pytest.raises(InvalidObservationError):
        gen.generate(np.zeros((50, 2)), None, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="Generator"):
        gen.generate(make_box_cloud(), None, 0)
    assert AntipodalConfig.from_dict(AntipodalConfig().to_dict()) == AntipodalConfig()


def test_unreachable_target_returns_empty_with_reason():
    # a 12 cm cube is wider than the Panda opening on every side
    P = make_box_cloud(3000, extent=(0.12, 0.12, 0.12), rng=np.random.default_rng(0))
    out, info = AntipodalGraspGenerator().generate_with_info(P, None, np.random.default_rng(0))
    assert out == []
    assert info["n_grasps"] == 0 and ("opening" in info["reason"] or "table" in info["reason"])
    assert info["n_pairs"] <= 0.01 * info["n_contacts"]  # only stray edge pairs, which the hand model rejects
