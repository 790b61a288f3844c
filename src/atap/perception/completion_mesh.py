"""Part-labelled triangle meshes of the imagined shape, and their uniform sampling into P^comp.

The category models (:mod:`atap.perception.category_models`) build their canonical meshes from these
primitives; the shape prior samples the generated mesh uniformly by area to obtain the completed
cloud (paper Sec. IV.B). A mesh is vertices (V, 3) and faces (F, 3) with outward-facing winding;
a part-labelled mesh adds face labels (F,); samples are points (n, 3), unit normals (n, 3) and
part labels (n,).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from atap.errors import PerceptionError


# --------------------------------------------------------------------------------------------
# Mesh primitives (pure numpy; outward-facing winding).

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3), faces (F, 3)


def _grid_faces(n_rows: int, n_cols: int, closed_cols: bool) -> np.ndarray:
    """Faces of a (n_rows × n_cols) vertex grid, rows along a path, cols around it.

    Winding (a, c, b), (a, d, c) gives normal ≈ cross(col direction, row direction).
    """
    i = np.arange(n_rows - 1)[:, None]
    j = np.arange(n_cols if closed_cols else n_cols - 1)[None, :]
    jn = (j + 1) % n_cols
    a, b = i * n_cols + j, (i + 1) * n_cols + j
    c, d = (i + 1) * n_cols + jn, i * n_cols + jn
    f = np.stack([np.stack([a, c, b], -1), np.stack([a, d, c], -1)], axis=2)
    return f.reshape(-1, 3)


def revolve(profile_rz: np.ndarray, n_seg: int = 48) -> Mesh:
    """Surface of revolution about z of a profile (P, 2) of (r, z) points.

    The normal is cross(e_φ, profile tangent): traverse the profile with the solid on the left
    (e.g. bottom centre → outer rim → inner bottom centre for a cup) to face outwards.
    """
    phi = np.linspace(0.0, 2 * np.pi, n_seg, endpoint=False)
    r, z = profile_rz[:, 0], profile_rz[:, 1]
    V = np.stack([r[:, None] * np.cos(phi), r[:, None] * np.sin(phi), np.broadcast_to(z[:, None], (len(r), n_seg))], -1)
    F = _grid_faces(len(profile_rz), n_seg, closed_cols=True)
    # rows along the profile, cols around: normal = cross(e_phi, tangent)
    return V.reshape(-1, 3), F


def tube(path: np.ndarray, a: float, b: float, closed: bool = False, n_c: int = 12,
         plane_normal: np.ndarray | None = None) -> Mesh:
    """Tube of elliptic cross-section along a planar path (M, 3).

    a: semi-axis in the path's plane; b: semi-axis along the plane normal ``plane_normal``.
    """
    path = np.asarray(path, float)
    if closed:
        T = np.roll(path, -1, 0) - np.roll(path, 1, 0)
    else:
        T = np.gradient(path, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    n = np.array([0.0, 1.0, 0.0]) if plane_normal is None else np.asarray(plane_normal, float)
    N = np.cross(n, T)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    B = np.cross(T, N)  # (N, B, T) right-handed
    th = np.linspace(0.0, 2 * np.pi, n_c, endpoint=False)
    V = path[:, None, :] + a * np.cos(th)[None, :, None] * N[:, None, :] + b * np.sin(th)[None, :, None] * B[:, None, :]
    F = _grid_faces(len(path) + (1 if closed else 0), n_c, closed_cols=True)
    if closed:
        F = F % (len(path) * n_c)
    return V.reshape(-1, 3), F


def prism(poly_xy: np.ndarray, z0: float, z1: float) -> Mesh:
    """Closed prism of a CONVEX counter-clockwise polygon (P, 2) between heights z0 < z1."""
    P = len(poly_xy)
    bot = np.column_stack([poly_xy, np.full(P, z0)])
    top = np.column_stack([poly_xy, np.full(P, z1)])
    V = np.concatenate([bot, top])
    k = np.arange(1, P - 1)
    top_f = np.stack([np.full_like(k, P), P + k, P + k + 1], 1)
    bot_f = np.stack([np.zeros_like(k), k + 1, k], 1)
    i = np.arange(P)
    j = (i + 1) % P
    side = np.concatenate([np.stack([i, j, P + j], 1), np.stack([i, P + j, P + i], 1)])
    return V, np.concatenate([top_f, bot_f, side])


def concat(parts: Sequence[tuple[np.ndarray, np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate (V, F, label) parts → vertices (V, 3), faces (F, 3), face labels (F,)."""
    Vs, Fs, Ls, off = [], [], [], 0
    for V, F, lab in parts:
        Vs.append(V)
        Fs.append(F + off)
        Ls.append(np.full(len(F), lab, dtype=np.int64))
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Fs).astype(np.int64), np.concatenate(Ls)


def sample_surface(V: np.ndarray, F: np.ndarray, face_labels: np.ndarray, n: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform (area-weighted) surface samples: points (n, 3), unit normals (n, 3), labels (n,)."""
    tri = V[F]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    if area.sum() <= 0:
        raise PerceptionError("completion mesh has zero area; check the fitted parameters")
    fi = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w0, w1, w2 = 1 - s, s * (1 - r2), s * r2
    t = tri[fi]
    pts = w0[:, None] * t[:, 0] + w1[:, None] * t[:, 1] + w2[:, None] * t[:, 2]
    nrm = cr[fi] / np.maximum(2 * area[fi], 1e-18)[:, None]
    return pts, nrm, face_labels[fi]
