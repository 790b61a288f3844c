"""Sight lines from the initial camera to the GT affordance, measured for placing occluders (GT meshes;
scene sampling only): where they cross a height, whether a solid could hide affordance points, which
points a placed model hides, and o_aff's reference set V_ref (:mod:`atap.sim.gt_visibility`)."""

from __future__ import annotations

import numpy as np

from atap.geometry.transforms import apply
from atap.sim.model import ObjectModel
from atap.sim.world import World


def ray_xy_at(points: np.ndarray, z: float, eye: np.ndarray) -> np.ndarray:
    """(N, 2) where the segments eye → points (N, 3) cross height z (points below z < eye z)."""
    s = (eye[2] - z) / np.maximum(eye[2] - points[:, 2], 1e-6)
    return eye[:2] + s[:, None] * (points[:, :2] - eye[:2])


def shadows(xy: np.ndarray, r: float, height: float, aff: np.ndarray, eye: np.ndarray) -> bool:
    """Could a solid of footprint disc (xy, r) and ``height`` hide any of the points aff (N, 3)
    from the eye? (Tests the sight lines at 8 heights from the points up to ``height``.)"""
    for z in np.linspace(0.0, height, 8):
        below = aff[:, 2] < z
        if below.any() and np.min(np.linalg.norm(ray_xy_at(aff[below], z, eye) - xy, axis=1)) < r + 0.01:
            return True
    return False


def reference_visible(world: World, target_id: int) -> np.ndarray:
    """(M,) bool: GT affordance points seen by the initial camera with the affordance rendered alone
    (o_aff's V_ref set)."""
    from atap.sim.gt_visibility import affordance_scene, visible_points

    return visible_points(world.affordance_points_world(target_id), affordance_scene(world, target_id),
                          world.camera_pose(), world.K, (world.cfg.height, world.cfg.width))


def hidden_by(points: np.ndarray, model: ObjectModel, T: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """(N,) bool: the sight line eye → point is blocked by ``model`` at pose T (GT mesh ray cast)."""
    from atap.geometry.raycast import RayScene

    scene = RayScene()
    scene.add_mesh(apply(T, model.mesh.vertices), model.mesh.faces)
    return ~scene.unoccluded(points, eye, tol=0.003)
