"""Rigid and similarity transforms as 4x4 arrays named ``T_<to>_<from>``.

``p_to = T_to_from @ p_from``; quaternions are xyzw (scipy, PyBullet) and converted only here.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Build a (4, 4) transform from rotation R (3, 3) and translation t (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform."""
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points; returns a new (N, 3) array."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points @ T[:3, :3].T + T[:3, 3]


def similarity(R: np.ndarray, t: np.ndarray, scale: float) -> np.ndarray:
    """(4, 4) similarity transform p -> R (scale p) + t (Eq. 2 of the paper: T_reg(alpha p))."""
    return make_T(R * scale, t)


def T_from_pos_quat_xyzw(pos, quat_xyzw) -> np.ndarray:
    """(4, 4) transform from position (3,) and quaternion (4,) in xyzw order."""
    return make_T(Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix(), np.asarray(pos, float))


def pos_quat_xyzw_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and xyzw quaternion (4,) of a rigid (4, 4) transform."""
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3]).as_quat()


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle in radians between two rotations (3, 3)."""
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose T_base_cam (OpenCV axes: x right, y down, z forward) at ``eye`` looking at ``target``.

    ``up`` is the world direction that should appear upward in the image (image y = down). When
    the viewing direction is parallel to it (e.g. looking straight down), base -x (toward the
    robot) is image-up, so the image's down direction points away from the robot.
    """
    return look_at_many(np.asarray(eye, float).reshape(1, 3), target, up)[0]


def look_at_many(eyes: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """:func:`look_at` for eyes (N, 3) and one target (3,): (N, 4, 4), row by row the same floats."""
    eyes = np.asarray(eyes, float).reshape(-1, 3)
    z = np.asarray(target, float) - eyes
    n = np.array([np.linalg.norm(v) for v in z])
    if np.any(n < 1e-9):
        raise ValueError("look_at: eye and target coincide")
    z = z / n[:, None]
    up = np.asarray(up, float)
    ups = np.repeat(up[None], len(z), axis=0)
    along = np.abs(z @ up / np.linalg.norm(up)) > 0.999
    ups[along] = np.where(np.abs(z[along, :1]) < 0.9, [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = np.cross(z, ups)  # right = forward x up, so that down = forward x right is opposite to up
    x = x / np.array([np.linalg.norm(v) for v in x])[:, None]
    y = np.cross(z, x)
    T = np.repeat(np.eye(4)[None], len(z), axis=0)
    T[:, :3, :3] = np.stack([x, y, z], axis=2)
    T[:, :3, 3] = eyes
    return T
