"""Vectorised ray casting over triangle meshes (Open3D RaycastingScene)."""

from __future__ import annotations

import numpy as np
import open3d as o3d

# Unit cube corners/triangles used to turn oriented boxes into meshes.
_BOX_VERTS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_BOX_TRIS = np.array([
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
], dtype=np.uint32)


def box_mesh(center: np.ndarray, extent: np.ndarray, R: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of an oriented box: vertices (8, 3), triangles (12, 3)."""
    R = np.eye(3) if R is None else np.asarray(R, float)
    v = (_BOX_VERTS * np.asarray(extent, float)) @ R.T + np.asarray(center, float)
    return v, _BOX_TRIS.copy()


class RayScene:
    """A set of triangle meshes to cast rays against.

    Build once per planning step, then query many rays at once with :meth:`hit_distance`.
    """

    def __init__(self) -> None:
        self._scene = o3d.t.geometry.RaycastingScene()
        self.n_geometries = 0

    def add_mesh(self, vertices: np.ndarray, triangles: np.ndarray) -> int:
        """Add a mesh (V, 3) / (F, 3); returns its geometry id."""
        self.n_geometries += 1
        return int(self._scene.add_triangles(
            o3d.core.Tensor(np.asarray(vertices, np.float32)),
            o3d.core.Tensor(np.asarray(triangles, np.uint32))))

    def add_box(self, center: np.ndarray, extent: np.ndarray, R: np.ndarray | None = None) -> int:
        """Add an oriented box; returns its geometry id."""
        return self.add_mesh(*box_mesh(center, extent, R))

    def hit_distance(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance (N,) along unit ``directions`` (N, 3) from ``origins`` (N, 3) to the first hit (inf if none)."""
        if self.n_geometries == 0:
            return np.full(len(origins), np.inf)
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        return ans["t_hit"].numpy().astype(float)

    def unoccluded(self, points: np.ndarray, eye: np.ndarray, tol: float = 0.005) -> np.ndarray:
        """(N,) bool: segment eye -> point hits nothing more than ``tol`` metres before the point."""
        points = np.asarray(points, float).reshape(-1, 3)
        d = points - np.asarray(eye, float)
        dist = np.linalg.norm(d, axis=1)
        dirs = d / np.maximum(dist, 1e-12)[:, None]
        t = self.hit_distance(np.broadcast_to(np.asarray(eye, float), points.shape), dirs)
        return t >= dist - tol
