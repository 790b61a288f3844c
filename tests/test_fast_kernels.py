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
