"""Pinhole camera model (OpenCV convention) and the single OpenGL/PyBullet conversion point."""

from __future__ import annotations

import numpy as np

from atap.geometry.transforms import apply, invert

# OpenCV camera (x right, y down, z forward) -> OpenGL camera (x right, y up, z backward).
T_GL_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics_from_fov(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """(3, 3) K for square pixels, principal point at the image centre, given horizontal FoV."""
    fx = (width / 2.0) / np.tan(np.deg2rad(hfov_deg) / 2.0)
    return np.array([[fx, 0.0, width / 2.0], [0.0, fx, height / 2.0], [0.0, 0.0, 1.0]])


def backproject(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid depth pixels to camera-frame points.

    depth: (H, W) metres, NaN invalid. mask: optional (H, W) bool.
    Returns points (N, 3) in the camera frame and pixel indices (N, 2) as (v, u) rows/cols.
    """
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        valid &= mask.astype(bool)
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(float)
    x = (u + 0.5 - K[0, 2]) * z / K[0, 0]
    y = (v + 0.5 - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1), np.stack([v, u], axis=1)


def project(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) camera-frame points. Returns continuous pixel coords (N, 2) as (u, v) and depth z (N,).

    Pixel (u, v) integer cell i covers [i, i+1); points behind the camera get z <= 0.
    """
    p = np.asarray(points_cam, float).reshape(-1, 3)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[:, 0] / z + K[0, 2]
        v = K[1, 1] * p[:, 1] / z + K[1, 2]
    return np.stack([u, v], axis=1), z


def project_to_pixels(points_base: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray, shape: tuple[int, int]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project base-frame points (N, 3) into an image of ``shape`` (H, W).

    Returns integer pixel indices (N, 2) as (v, u), depth z (N,), and a bool mask (N,) of points in
    front of the camera and inside the image.
    """
    uv, z = project(apply(invert(T_base_cam), points_base), K)
    h, w = shape
    with np.errstate(invalid="ignore"):
        inside = (z > 1e-6) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    iu = np.where(inside, np.floor(np.nan_to_num(uv[:, 0])), 0).astype(int)
    iv = np.where(inside, np.floor(np.nan_to_num(uv[:, 1])), 0).astype(int)
    return np.stack([iv, iu], axis=1), z, inside


def depth_residual(points_base: np.ndarray, depth: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """(N,) z_proj − D(u, v) of base-frame points (N, 3) projected into a depth image (H, W).

    NaN where the projection is not valid (behind the camera, outside the image, or D(u, v) not
    finite and > 0). < 0: the camera saw past the point (free space); > 0: hidden behind a surface.
    """
    p = np.asarray(points_base, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0)
    depth = np.asarray(depth)
    vu, z, inside = project_to_pixels(p, np.asarray(K, float), np.asarray(T_base_cam, float), depth.shape)
    D = depth[vu[:, 0], vu[:, 1]].astype(float)
    with np.errstate(invalid="ignore"):
        valid = inside & np.isfinite(D) & (D > 0)
    return np.where(valid, z - D, np.nan)


def opengl_view_matrix(T_base_cam: np.ndarray) -> list[float]:
    """PyBullet viewMatrix (column-major 16 floats) for an OpenCV camera pose."""
    T_glcam_base = T_GL_CV @ invert(T_base_cam)
    return T_glcam_base.T.reshape(-1).tolist()


def opengl_projection_matrix(K: np.ndarray, width: int, height: int, near: float, far: float) -> list[float]:
    """PyBullet projectionMatrix (column-major) matching intrinsics K (principal point honoured)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.array([
        [2 * fx / width, 0.0, 1.0 - 2 * cx / width, 0.0],
        [0.0, 2 * fy / height, 2 * cy / height - 1.0, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return P.T.reshape(-1).tolist()


def opengl_depth_to_metric(zbuffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Convert PyBullet's non-linear depth buffer (H, W) in [0, 1] to metric z depth (float32).

    Pixels at the far plane (background) become NaN.
    """
    zb = np.asarray(zbuffer, dtype=np.float64)
    depth = far * near / (far - (far - near) * zb)
    depth[zb >= 1.0 - 1e-7] = np.nan
    return depth.astype(np.float32)
