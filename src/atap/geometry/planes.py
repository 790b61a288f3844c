"""Plane fitting kernels."""

from __future__ import annotations

import numpy as np


def ransac_plane(points: np.ndarray, threshold: float, iterations: int, rng: np.random.Generator,
                 max_scored: int = 3000, chunk: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC plane of points (N, 3): ``iterations`` planes through 3 points drawn from ``rng``, the one
    with the most points within ``threshold`` kept (the first drawn on a tie), counted on at most
    ``max_scored`` points drawn from ``rng`` (the inlier share of a plane is estimated to ~1 %). Returns
    the unit-normal plane (4,) (n · p + d = 0; zeros when no draw spans a plane) and its inlier
    indices (M,) among all the points.

    Written here because Open3D's ``segment_plane`` is not reproducible under a fixed seed (its sampler
    is shared by its threads: isl-org/Open3D#5647); this one is, for a given ``rng`` state."""
    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) < 3:
        return np.zeros(4), np.zeros(0, int)
    tri = P[rng.integers(0, len(P), size=(int(iterations), 3))]            # (I, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n[ok] /= norm[ok, None]
    d = -np.einsum("ij,ij->i", n, tri[:, 0])
    Q = P if len(P) <= max_scored else P[np.sort(rng.choice(len(P), max_scored, replace=False))]
    counts = np.full(len(n), -1)
    for s in range(0, len(n), chunk):                                      # (Q, chunk) residuals at a time
        sl = slice(s, s + chunk)
        counts[sl] = np.where(ok[sl], (np.abs(Q @ n[sl].T + d[sl]) < threshold).sum(axis=0), -1)
    best = int(np.argmax(counts))
    if counts[best] < 0:
        return np.zeros(4), np.zeros(0, int)
    plane = np.append(n[best], d[best])
    return plane, np.flatnonzero(np.abs(P @ plane[:3] + plane[3]) < threshold)
