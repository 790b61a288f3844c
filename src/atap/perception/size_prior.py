"""Size plausibility of a point cluster for an object category (the geometric segmenter's and the
target score's shared prior)."""

from __future__ import annotations

import numpy as np


#: Plausible (length, width, height) ranges in metres of a resting object's visible points:
#: length >= width are the horizontal extents along the principal axes, height is above the
#: support plane. Loose on purpose (partial views shrink extents). Unknown categories use "*".
SIZE_PRIORS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "mug": ((0.06, 0.16), (0.04, 0.12), (0.05, 0.14)),
    "cup": ((0.05, 0.15), (0.04, 0.11), (0.04, 0.13)),
    "knife": ((0.10, 0.36), (0.008, 0.05), (0.002, 0.04)),
    "scissors": ((0.08, 0.26), (0.03, 0.12), (0.002, 0.04)),
    "hammer": ((0.18, 0.40), (0.03, 0.14), (0.015, 0.06)),
    "spatula": ((0.18, 0.38), (0.03, 0.11), (0.002, 0.05)),
    "pan": ((0.25, 0.55), (0.15, 0.32), (0.02, 0.10)),
    "screwdriver": ((0.09, 0.30), (0.01, 0.05), (0.01, 0.05)),
    "*": ((0.01, 0.60), (0.005, 0.45), (0.002, 0.45)),
}


def cluster_extents(points_base: np.ndarray, support_z: float | None = None) -> np.ndarray:
    """(3,) [length, width, height] of a cluster (N, 3) in the base frame (z up).

    Length/width: extents along the principal axes of the xy projection (length >= width).
    Height: max z above ``support_z`` (the table), or the z range when it is not known.
    """
    p = np.asarray(points_base, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(3)
    xy = p[:, :2] - p[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    proj = xy @ vecs
    ext = np.sort(proj.max(axis=0) - proj.min(axis=0))[::-1]
    h = p[:, 2].max() - (p[:, 2].min() if support_z is None else support_z)
    return np.array([ext[0], ext[1], max(h, 0.0)])


def size_plausibility(points_base: np.ndarray, category: str, support_z: float | None = None) -> float:
    """Score in (0, 1] of a cluster (N, 3) being a resting ``category`` object, from SIZE_PRIORS.

    exp(-0.5 Σ_i (d_i / s_i)²) with d_i the distance of extent i outside its range and
    s_i = max(0.005, 0.1 · hi_i) a tolerance; 1 inside all ranges.
    """
    ranges = np.array(SIZE_PRIORS.get(category.strip().lower(), SIZE_PRIORS["*"]), float)  # (3, 2)
    f = cluster_extents(points_base, support_z)
    d = np.maximum(ranges[:, 0] - f, 0.0) + np.maximum(f - ranges[:, 1], 0.0)
    s = np.maximum(0.005, 0.1 * ranges[:, 1])
    return float(np.exp(-0.5 * np.sum((d / s) ** 2)))
