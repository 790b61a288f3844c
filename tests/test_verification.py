"""Depth-consistency verification: S^(k) / U^(k) partition of A^(k)."""

import numpy as np

from atap.geometry.camera import backproject, intrinsics_from_fov
from atap.geometry.raycast import RayScene
from atap.geometry.transforms import apply, look_at
from atap.observation import Observation
from atap.perception.types import Hypothesis
from atap.planning import depth_consistent, partition_affordance, verify_points

K = intrinsics_from_fov(160, 120, 90.0)
SHAPE = (120, 160)


def render_depth(scene: RayScene, T_base_cam: np.ndarray, K: np.ndarray, shape) -> np.ndarray:
    """(H, W) float32 z-depth of ``scene`` through pixel centres (NaN where nothing is hit)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w]
    d = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    d = d.reshape(-1, 3) / np.linalg.norm(d.reshape(-1, 3), axis=1, keepdims=True)
    t = scene.hit_distance(np.broadcast_to(T_base_cam[:3, 3], d.shape), d @ T_base_cam[:3, :3].T)
    z = np.where(np.isfinite(t), t * d[:, 2], np.nan)
    return z.reshape(h, w).astype(np.float32)


def frame(depth, T):
    return Observation(rgb=np.zeros(depth.shape + (3,), np.uint8), depth=depth, K=K, T_base_cam=T)


def wall_scene():
    """A 1 m wall (box) whose front face is the plane x = 1."""
    s = RayScene()
    s.add_box(np.array([1.05, 0.0, 0.5]), np.array([0.1, 1.0, 1.0]))
    return s


def surface_points(depth, T, n=50):
    """n points exactly on the rendered surface (back-projected pixel centres), base frame."""
    p_cam, _ = backproject(depth, K)
    return apply(T, p_cam[:: max(1, len(p_cam) // n)])


def test_surface_point_verified_point_in_front_not():
    T = look_at(np.array([0.3, 0.1, 0.6]), np.array([1.0, 0.0, 0.5]))
    depth = render_depth(wall_scene(), T, K, SHAPE)
    p = surface_points(depth, T)
    assert verify_points(p, [frame(depth, T)], 0.005).all()
    # 2 cm toward the camera along the viewing ray: |z_proj - D| ~ 2 cm * cos > 5 mm
    ray = p - T[:3, 3]
    p_front = p - 0.02 * ray / np.linalg.norm(ray, axis=1, keepdims=True)
    assert not verify_points(p_front, [frame(depth, T)], 0.005).any()
    # ... and 2 cm behind the surface is not verified either
    assert not verify_points(p + 0.02 * ray / np.linalg.norm(ray, axis=1, keepdims=True),
                             [frame(depth, T)], 0.005).any()


def test_nan_depth_never_verifies():
    T = look_at(np.array([0.3, 0.0, 0.5]), np.array([1.0, 0.0, 0.5]))
    depth = render_depth(wall_scene(), T, K, SHAPE)
    p = surface_points(depth, T)
    assert verify_points(p, [frame(depth, T)], 0.005).all()
    holes = np.full_like(depth, np.nan)
    assert not verify_points(p, [frame(holes, T)], 1e9).any()      # even with a huge tolerance
    # a point whose projection has depth 0 (invalid) is not verified either
    assert not depth_consistent(np.array([[1.0, 0, 0.5]]), frame(np.zeros_like(depth), T), 1e9).any()


def test_outside_image_or_behind_camera_not_verified():
    T = look_at(np.array([0.3, 0.0, 0.5]), np.array([1.0, 0.0, 0.5]))
    depth = np.full(SHAPE, 0.7, np.float32)
    behind = np.array([[-0.4, 0.0, 0.5]])               # z = -0.7 behind the camera
    aside = np.array([[0.3, 5.0, 0.5]])                 # far outside the FoV
    assert not verify_points(np.vstack([behind, aside]), [frame(depth, T)], 10.0).any()


def test_verified_in_at_least_one_frame():
    T1 = look_at(np.array([0.3, -0.2, 0.5]), np.array([1.0, 0.0, 0.5]))
    T2 = look_at(np.array([0.3, 0.2, 0.5]), np.array([1.0, 0.3, 0.5]))
    d1 = render_depth(wall_scene(), T1, K, SHAPE)
    d2 = render_depth(wall_scene(), T2, K, SHAPE)
    p = surface_points(d1, T1)
    f_wrong = frame(d2 + np.float32(0.05), T2)           # a frame that disagrees everywhere by 5 cm
    assert not verify_points(p, [f_wrong], 0.005).any()
    assert verify_points(p, [f_wrong, frame(d1, T1)], 0.005).all()
    assert verify_points(np.zeros((0, 3)), [frame(d1, T1)], 0.005).shape == (0,)


def test_partition_affordance():
    T = look_at(np.array([0.3, 0.0, 0.5]), np.array([1.0, 0.0, 0.5]))
    depth = render_depth(wall_scene(), T, K, SHAPE)
    on = surface_points(depth, T, 20)
    off = on + np.array([-0.03, 0.0, 0.0])
    A = np.vstack([on, off])
    h = Hypothesis(T_reg=np.eye(4), alpha=1.0, F=1.0, G=0.0, R=0.0, rho=0.0, points=A, affordance_points=A)
    S, U = partition_affordance(h, [frame(depth, T)], 0.005)
    assert S.tolist() == [True] * len(on) + [False] * len(off)
    np.testing.assert_array_equal(U, ~S)
