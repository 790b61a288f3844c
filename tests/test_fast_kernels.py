"""The speed-ups of issue 36 that must not change a row: each fast kernel equals the plain reference
it replaced, on inputs with the awkward cases (NaN blocks, even counts, negative coordinates, stopped IK seeds)."""

import warnings

import numpy as np

from atap.geometry.sampling import voxel_downsample
from atap.observation import Observation
from atap.sim.panda import panda_kinematics


def test_voxel_downsample_keeps_the_first_point_of_each_voxel_like_a_row_unique():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(5000, 3)) * [0.3, 0.05, 2.0] - [1.0, 0.0, 3.0]
    keys = np.floor(p / 0.004).astype(np.int64)
    ref = np.sort(np.unique(keys, axis=0, return_index=True)[1])
    out, ids = voxel_downsample(p, 0.004, np.arange(len(p)))
    np.testing.assert_array_equal(ids, ref)
    np.testing.assert_array_equal(out, p[ref])


def test_decimated_depth_is_numpys_nanmedian_of_each_block():
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.3, 1.2, (60, 90)).astype(np.float32)
    depth[rng.uniform(size=depth.shape) < 0.4] = np.nan         # odd and even valid counts per block
    depth[:6, :6] = np.nan                                       # blocks without a valid pixel
    obs = Observation(rgb=np.zeros((60, 90, 3), np.uint8), depth=depth, K=np.eye(3), T_base_cam=np.eye(4))
    blocks = depth.reshape(20, 3, 30, 3).transpose(0, 2, 1, 3).reshape(20, 30, 9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = np.nanmedian(blocks, axis=2).astype(np.float32)
    np.testing.assert_array_equal(obs.decimated(3).depth, ref)


def _ik_reference(k, q, p_t, R_t, group, iters, patience, min_ratio, per_seed, damping, rot_weight, max_step):
    """The DLS loop before it skipped the forward kinematics of stopped seeds (every row, every iteration)."""
    from atap.sim.panda import _EYE6, _cross

    q, history, active = q.copy(), [], np.ones(len(q), bool)
    for it in range(iters + 1):
        T, axes, origins = k.fk(q)
        e = np.concatenate([p_t - T[:, :3, 3], rot_weight * k._rot_error(T[:, :3, :3], R_t)], axis=1)
        err = np.linalg.norm(e, axis=1)
        best = np.repeat(err.reshape(-1, group).min(axis=1), group)
        history.append(err if per_seed else best)
        stalled = history[-1] > min_ratio * history[-1 - patience] if it >= patience else np.zeros(len(q), bool)
        active &= (err >= 1e-4) & ~stalled
        if not per_seed:
            active &= best >= 1e-4
        if it == iters or not active.any():
            break
        J = np.concatenate([_cross(axes, T[:, None, :3, 3] - origins), rot_weight * axes], axis=2)
        lam = damping * np.minimum(1.0, err / 0.05) + 1e-3
        eye6 = lam[:, None, None] ** 2 * _EYE6
        dq = k._dls_step(J, e, eye6)
        blocked = ((q <= k.lower + 1e-9) & (dq < 0)) | ((q >= k.upper - 1e-9) & (dq > 0))
        if blocked.any():
            dq = k._dls_step(J * ~blocked[..., None], e, eye6)
        dq *= np.minimum(1.0, max_step / np.maximum(np.abs(dq).max(axis=1, keepdims=True), 1e-12))
        q[active] = np.clip(q + dq, k.lower, k.upper)[active]
    return q, err


def test_ik_iterations_match_the_all_rows_reference():
    k = panda_kinematics()
    rng = np.random.default_rng(0)
    T = k.fk(rng.uniform(k.lower, k.upper, (12, 7)))[0]
    T[:, :3, 3] += rng.normal(scale=0.05, size=(12, 3))        # some poses out of reach: seeds stall
    q0 = np.clip(rng.uniform(k.lower, k.upper, (12 * 4, 7)), k.lower, k.upper)
    p_t, R_t = np.repeat(T[:, :3, 3], 4, axis=0), np.repeat(T[:, :3, :3], 4, axis=0)
    for group, per_seed in ((4, False), (1, True)):
        args = (q0, p_t, R_t, group, 60, 10, 0.97, per_seed, 0.05, 0.3, 0.3)
        q, err = k._iterate(*args)
        q_ref, err_ref = _ik_reference(k, *args)
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_array_equal(err, err_ref)


def test_frame_points_are_back_projected_once_per_frame():
    from dataclasses import replace

    from atap.geometry.camera import backproject, intrinsics_from_fov
    from atap.geometry.transforms import apply
    from atap.perception.frame_points import frame_points

    rng = np.random.default_rng(3)
    depth = rng.uniform(0.4, 0.9, (24, 36)).astype(np.float32)
    depth[rng.uniform(size=depth.shape) < 0.2] = np.nan
    T = np.eye(4)
    T[:3, 3] = [0.3, -0.1, 0.8]
    obs = Observation(rgb=np.zeros((24, 36, 3), np.uint8), depth=depth, K=intrinsics_from_fov(36, 24, 90.0),
                      T_base_cam=T)
    pts, pix = frame_points(obs)
    ref_cam, ref_pix = backproject(np.asarray(depth, float), obs.K)
    np.testing.assert_array_equal(pts, apply(T, ref_cam))
    np.testing.assert_array_equal(pix, ref_pix)
    assert frame_points(obs)[0] is pts and not pts.flags.writeable
    moved = replace(obs, T_base_cam=np.eye(4))                  # another frame: computed afresh
    np.testing.assert_array_equal(frame_points(moved)[0], ref_cam)


def test_hand_min_height_is_the_lowest_of_the_hand_box_corners():
    from scipy.spatial.transform import Rotation

    from atap.grasping.gripper import PANDA_HAND, PANDA_V2_HAND, hand_boxes, hand_min_height

    rng = np.random.default_rng(3)
    G = 4000
    T = np.repeat(np.eye(4)[None], G, axis=0)
    T[:, :3, :3] = Rotation.random(G, random_state=4).as_matrix()
    T[:G // 4, :3, :3] = np.eye(3)                                  # axis-aligned frames: ties between corners
    T[:, :3, 3] = rng.normal(size=(G, 3)) * 0.3
    width = rng.uniform(0.0, 0.08, G)
    sel = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    for hand, clearance in ((PANDA_HAND, 0.0), (PANDA_V2_HAND, 0.03)):
        corners = np.concatenate([np.stack([np.stack([lo, hi], 1)[:, sel[:, a], a] for a in range(3)], -1)
                                  for lo, hi in hand_boxes(width, hand, 0.0, clearance).values()], axis=1)
        ref = (np.einsum("gck,gk->gc", corners, T[:, 2, :3]) + T[:, 2, 3][:, None]).min(axis=1)
        np.testing.assert_allclose(hand_min_height(T, width, hand, clearance), ref, rtol=0, atol=1e-15)
    assert hand_min_height(T[0], width[0]) == hand_min_height(T[:1], width[:1])[0]


def _look_at_reference(eye, target, up=(0.0, 0.0, 1.0)):
    """look_at before it was batched: one eye at a time."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, float)
    if abs(np.dot(z, up) / np.linalg.norm(up)) > 0.999:
        up = np.array([-1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.stack([x, np.cross(z, x), z], axis=1), eye
    return T


def test_look_at_many_is_the_one_eye_look_at_row_by_row():
    from atap.geometry.transforms import look_at, look_at_many

    rng = np.random.default_rng(5)
    target = np.array([0.5, -0.1, 0.05])
    eyes = target + rng.normal(size=(300, 3)) * 0.4
    eyes[:20] = target + [0.0, 0.0, 0.45]                            # straight down: the fallback "up"
    eyes[20:40, :2] = target[:2] + rng.normal(size=(20, 2)) * 1e-5
    for e, T in zip(eyes, look_at_many(eyes, target)):
        np.testing.assert_array_equal(T, _look_at_reference(e, target))
        np.testing.assert_array_equal(look_at(e, target), T)


def test_perceived_checker_tests_camera_poses_in_one_batch_as_it_did_one_by_one():
    """The batched hand test of the camera poses equals the per-pose test it replaced (wrist box, then the
    obstacles in or between the fingers, then the target points in them)."""
    from atap.episode.robots import PerceivedSceneChecker, PandaKinematicChecker
    from atap.grasping.gripper import points_in_gripper
    from atap.planning import PlannerConfig, view_candidates
    from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP
    from atap.geometry.transforms import invert

    kin = PandaKinematicChecker()
    try:
        checker = PerceivedSceneChecker(kin)
        rng = np.random.default_rng(6)
        target = np.array([0.5, 0.05, 0.06]) + rng.normal(size=(400, 3)) * 0.03
        scene = np.array([0.5, 0.05, 0.1]) + rng.normal(size=(3000, 3)) * [0.15, 0.15, 0.08]
        checker.update_scene(target, scene)
        cams = view_candidates(target.mean(0), PlannerConfig())
        T = cams @ invert(kin.T_hand_cam) @ T_HAND_GRASP
        o = min(PANDA_MAX_OPENING + checker.open_margin, PANDA_MAX_OPENING)

        def one_by_one(Tg):
            loc = (np.concatenate([checker._obstacles, checker._target]) - Tg[:3, 3]) @ Tg[:3, :3]
            back = checker.hand.palm_start + checker.hand.palm_extent[2]
            wx, wy, wz = checker.wrist_extent
            if np.any((np.abs(loc[:, 0]) <= wx / 2) & (np.abs(loc[:, 1]) <= wy / 2) & (loc[:, 2] <= -back)
                      & (loc[:, 2] >= -back - wz)):
                return True
            m = points_in_gripper(checker._obstacles, Tg, o, checker.hand, padding=checker.padding, closing_travel=o / 2)
            if m["collision"].any() or m["between"].any():
                return True
            return bool(points_in_gripper(checker._target, Tg, o, checker.hand, padding=checker.padding)["collision"].any())

        ref = np.array([one_by_one(Tg) for Tg in T])
        assert 0 < ref.sum() < len(ref)
        np.testing.assert_array_equal(checker._hands_hit(T, PANDA_MAX_OPENING, 0.0), ref)
        kin_ok = np.array([r.ok for r in kin.check_camera_poses(cams)])
        got = np.array([r.ok for r in checker.check_camera_poses(cams)])
        np.testing.assert_array_equal(got, kin_ok & ~ref)
    finally:
        kin.close()


def test_decimated_colour_is_the_float_mean_of_each_block():
    rng = np.random.default_rng(7)
    for step, (h, w) in ((2, (41, 63)), (3, (60, 90)), (5, (52, 77)), (17, (40, 40))):
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        rgb[: 2 * step, : 2 * step] = 255                          # the largest sums
        obs = Observation(rgb=rgb, depth=np.ones((h, w), np.float32), K=np.eye(3), T_base_cam=np.eye(4))
        hh, ww = (h // step) * step, (w // step) * step
        ref = rgb[:hh, :ww].astype(float).reshape(hh // step, step, ww // step, step, 3).mean(axis=(1, 3))
        np.testing.assert_array_equal(obs.decimated(step).rgb, ref.round().astype(np.uint8))
