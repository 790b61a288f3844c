"""Ground-truth visibility of the affordance surface (evaluation only: reads GT meshes and poses).

Used for the paper's initial-occlusion measure o_aff (TARGO-style) and for the "affordance
visibility after the views" metric. A GT affordance point p is *visible* from a camera when it
projects inside the image in front of the camera and the segment camera → p hits no GT mesh
more than ``tol`` before p.
"""

from __future__ import annotations

import numpy as np

from atap.geometry.camera import project_to_pixels
from atap.geometry.raycast import RayScene
from atap.geometry.transforms import apply

OAFF_BINS = {"low": (0.0, 0.3), "moderate": (0.3, 0.6), "high": (0.6, 1.0 + 1e-9)}  #: paper's o_aff bins
VIS_TOL = 0.003  #: a hit closer than this to the point (m) does not occlude it


def full_scene(world) -> RayScene:
    """RayScene of every object's GT mesh at its current pose (target, clutter, supports). GT."""
    scene = RayScene()
    for b in world.object_ids:
        mesh = world.model(b).mesh
        scene.add_mesh(apply(world.object_pose(b), mesh.vertices), mesh.faces)
    return scene


def affordance_scene(world, target_id: int) -> RayScene:
    """RayScene of the target's GT affordance part alone, at its pose (o_aff's V_ref). GT."""
    scene = RayScene()
    mesh = world.model(target_id).affordance_mesh
    scene.add_mesh(apply(world.object_pose(target_id), mesh.vertices), mesh.faces)
    return scene


def visible_points(points: np.ndarray, scene: RayScene, T_base_cam: np.ndarray, K: np.ndarray,
                   shape: tuple[int, int]) -> np.ndarray:
    """(N,) bool: points (N, 3) inside the image of camera T_base_cam and unoccluded in ``scene``."""
    _, _, inside = project_to_pixels(points, K, T_base_cam, shape)
    vis = np.zeros(len(points), bool)
    if inside.any():
        vis[inside] = scene.unoccluded(points[inside], T_base_cam[:3, 3], tol=VIS_TOL)
    return vis


def occlusion_o_aff(world, target_id: int, T_base_cam: np.ndarray) -> tuple[float, int, int]:
    """o_aff = 1 − V_full / V_ref for the camera T_base_cam.

    V_ref: GT affordance points visible with the affordance part rendered alone; V_full: those
    also visible in the full scene (target body, clutter, support). Returns (o_aff, V_full, V_ref);
    o_aff is 1 when V_ref is 0 (nothing of the affordance faces the camera).
    """
    pts = world.affordance_points_world(target_id)
    K, shape = world.K, (world.cfg.height, world.cfg.width)
    ref = visible_points(pts, affordance_scene(world, target_id), T_base_cam, K, shape)
    full = ref.copy()
    if ref.any():
        full[ref] = visible_points(pts[ref], full_scene(world), T_base_cam, K, shape)
    v_ref, v_full = int(ref.sum()), int(full.sum())
    return (1.0 - v_full / v_ref if v_ref else 1.0), v_full, v_ref


def o_aff_bin(o_aff: float) -> str:
    """Name of the paper's occlusion bin of o_aff: "low", "moderate" or "high"."""
    for name, (lo, hi) in OAFF_BINS.items():
        if lo <= o_aff < hi:
            return name
    raise ValueError(f"o_aff={o_aff} outside [0, 1]")


def affordance_visibility(world, target_id: int, camera_poses: list[np.ndarray]) -> float:
    """Fraction of GT affordance points visible (full scene) in at least one of the camera poses."""
    pts = world.affordance_points_world(target_id)
    scene = full_scene(world)
    K, shape = world.K, (world.cfg.height, world.cfg.width)
    seen = np.zeros(len(pts), bool)
    for T in camera_poses:
        seen |= visible_points(pts, scene, np.asarray(T), K, shape)
    return float(seen.mean()) if len(pts) else 0.0
