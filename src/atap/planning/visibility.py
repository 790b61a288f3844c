"""visible(p, v, B_t): field of view + ray occlusion by the clutter boxes and the target geometry.

Under hypothesis h_k the target geometry is that hypothesis's completed mesh
``hyp.transform(hyp.completion.mesh_vertices)`` / ``hyp.completion.mesh_faces``; one
:class:`~atap.geometry.raycast.RayScene` (boxes B_t + that mesh) is built per hypothesis per
planning step, and the rays of all candidates × points are cast in a single call.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from atap.geometry.raycast import RayScene
from atap.perception.types import Box, Hypothesis
from atap.planning.config import PlanningInputError


def build_occlusion_scene(boxes: Sequence[Box], hyp: Hypothesis | None) -> RayScene:
    """RayScene of the occluder boxes B_t plus the target mesh under hypothesis ``hyp``.

    When ``hyp`` is None or carries no completion mesh, only the boxes occlude (no self-occlusion).
    """
    scene = RayScene()
    for b in boxes:
        scene.add_box(b.center, b.extent, b.R)
    comp = None if hyp is None else hyp.completion
    if comp is not None and len(comp.mesh_faces) > 0:
        scene.add_mesh(hyp.transform(comp.mesh_vertices), np.asarray(comp.mesh_faces))
    return scene


def _check_poses(T_base_cams: np.ndarray) -> np.ndarray:
    T = np.asarray(T_base_cams, float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise PlanningInputError(f"camera poses must be (M, 4, 4), got {T.shape}")
    return T


def _frustum(p: np.ndarray, T: np.ndarray, K: np.ndarray, shape: tuple[int, int], near: float, far: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """In-frustum mask (M, N) and base-frame offsets p_n − t_m (M, N, 3) of points p (N, 3), poses T (M, 4, 4)."""
    d = p[None, :, :] - T[:, None, :3, 3]                      # (M, N, 3) eye -> point, base frame
    p_cam = d @ T[:, :3, :3]                                    # rows R_m^T (p_n - t_m)
    x, y, z = p_cam[..., 0], p_cam[..., 1], p_cam[..., 2]
    h, w = shape
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * x / z + K[0, 2]                           # as atap.geometry.camera.project
        v = K[1, 1] * y / z + K[1, 2]
        ok = (z >= near) & (z <= far) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    return ok, d


def in_frustum(points: np.ndarray, T_base_cams: np.ndarray, K: np.ndarray, shape: tuple[int, int],
               near: float = 0.05, far: float = 2.0) -> np.ndarray:
    """(M, N) bool: point n projects inside the (H, W) image of camera m with depth z in [near, far].

    points: (N, 3) base frame; T_base_cams: (M, 4, 4) OpenCV camera poses; K: (3, 3).
    """
    return _frustum(np.asarray(points, float).reshape(-1, 3), _check_poses(T_base_cams), K, shape, near, far)[0]


def visible_from_views(points: np.ndarray, T_base_cams: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                       occluders: RayScene, tol: float = 0.004, near: float = 0.05, far: float = 2.0
                       ) -> np.ndarray:
    """visible(p_n, v_m, B_t) for all views × points: (M, N) bool.

    In the frustum (:func:`in_frustum`) and the first hit along the ray camera centre → point is
    no more than ``tol`` before the point (so a point on the target mesh does not occlude itself,
    while a point on the mesh's far side is occluded by its front). All in-frustum rays of all
    views are cast in one RayScene call.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    T = _check_poses(T_base_cams)
    vis, d_all = _frustum(p, T, K, shape, near, far)
    m_idx = np.nonzero(vis)[0]
    if len(m_idx) == 0:
        return vis
    d = d_all[vis]                                              # (R, 3) in np.nonzero's order
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    t_hit = occluders.hit_distance(T[m_idx, :3, 3], d / np.maximum(dist, 1e-12)[:, None])
    out = np.zeros_like(vis)
    out[vis] = t_hit >= dist - tol
    return out


def visible(points: np.ndarray, T_base_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int],
            occluders: RayScene, tol: float = 0.004, near: float = 0.05, far: float = 2.0) -> np.ndarray:
    """visible(p, v, B_t) for one view: (N,) bool (see :func:`visible_from_views`).

    points: (N, 3) base frame; T_base_cam: (4, 4); K: (3, 3); shape: (H, W).
    """
    T = np.asarray(T_base_cam, float)
    if T.shape != (4, 4):
        raise PlanningInputError(f"T_base_cam must be (4, 4), got {T.shape}")
    return visible_from_views(points, T[None], K, shape, occluders, tol, near, far)[0]
