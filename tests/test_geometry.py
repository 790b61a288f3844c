"""Geometry kernels: transforms, look_at orientation, projection round trip."""

import numpy as np

from atap.geometry.camera import backproject, intrinsics_from_fov, project_to_pixels
from atap.geometry.sampling import fibonacci_hemisphere, voxel_downsample
from atap.geometry.transforms import apply, invert, look_at, make_T, rotation_angle


def test_invert_and_apply_round_trip():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation
    T = make_T(Rotation.random(random_state=1).as_matrix(), rng.normal(size=3))
    p = rng.normal(size=(10, 3))
    assert np.allclose(apply(invert(T), apply(T, p)), p)
    assert rotation_angle(T[:3, :3], T[:3, :3]) < 1e-6


def test_look_at_keeps_world_up_at_image_top():
    T = look_at([0.0, 0.0, 0.3], [1.0, 0.0, 0.3])
    assert np.allclose(T[:3, 2], [1, 0, 0])           # optical axis toward the target
    assert np.dot(T[:3, 1], [0, 0, 1]) < -0.99         # image down = world down
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    top_down = look_at([0.45, 0.0, 0.5], [0.45, 0.0, 0.0])
    assert np.allclose(top_down[:3, 2], [0, 0, -1])
    assert np.allclose(top_down[:3, 1], [1, 0, 0])     # image down = away from the robot


def test_backproject_project_round_trip():
    K = intrinsics_from_fov(64, 48, 90.0)
    depth = np.full((48, 64), 0.5, np.float32)
    depth[0, 0] = np.nan
    pts, vu = backproject(depth, K)
    assert len(pts) == 64 * 48 - 1
    T = look_at([0, 0, 1.0], [0, 0, 0])
    pix, z, inside = project_to_pixels(apply(T, pts), K, T, (48, 64))
    assert inside.all() and np.array_equal(pix, vu) and np.allclose(z, 0.5)


def test_sampling_kernels():
    d = fibonacci_hemisphere(128, np.deg2rad(15))
    assert d.shape == (128, 3) and np.allclose(np.linalg.norm(d, axis=1), 1) and d[:, 2].min() >= np.sin(np.deg2rad(15)) - 1e-9
    pts = np.array([[0, 0, 0], [0.001, 0, 0], [0.02, 0, 0]], float)
    out, ids = voxel_downsample(pts, 0.01, np.arange(3))
    assert len(out) == 2 and list(ids) == [0, 2]


def test_ransac_plane_finds_the_table_and_repeats_itself():
    from atap.geometry.planes import ransac_plane

    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (3000, 2)), 0.7 + rng.normal(0, 0.002, 3000)]
    clutter = rng.uniform(-0.1, 0.1, (800, 3)) + [0.0, 0.0, 0.8]
    P = np.concatenate([table, clutter])
    runs = [ransac_plane(P, 0.006, 200, np.random.default_rng(3)) for _ in range(5)]
    plane, inl = runs[0]
    assert abs(abs(plane[2]) - 1) < 1e-3 and abs(abs(plane[3]) - 0.7) < 5e-3
    assert np.mean(inl < 3000) > 0.99 and len(inl) > 2800
    assert all(np.array_equal(p, plane) and np.array_equal(i, inl) for p, i in runs)
    assert ransac_plane(P[:2], 0.006, 10, np.random.default_rng(0))[1].size == 0
