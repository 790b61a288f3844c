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


def footprint_axes(points_base: np.ndarray) -> np.ndarray:
    """(2, 2) principal axes of the xy projection of points (N, 3) as columns, major axis first."""
    xy = np.asarray(points_base, float).reshape(-1, 3)[:, :2]
    xy = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    return vecs[:, ::-1]


def cluster_extents(points_base: np.ndarray, support_z: float | None = None) -> np.ndarray:
    """(3,) [length, width, height] of a cluster (N, 3) in the base frame (z up).

    Length/width: extents along the principal axes of the xy projection (length >= width).
    Height: the robust vertical extent (98th minus 2nd percentile of z, the lower end no lower than
    ``support_z``, the table, when known), so an object resting on something other than the table (a
    rail, a board) is measured by itself and stray points at the rim do not count.
    """
    p = np.asarray(points_base, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(3)
    proj = p[:, :2] @ footprint_axes(p)
    ext = np.sort(proj.max(axis=0) - proj.min(axis=0))[::-1]
    lo, hi = np.percentile(p[:, 2], [2.0, 98.0])
    h = hi - (lo if support_z is None else max(lo, support_z))
    return np.array([ext[0], ext[1], max(h, 0.0)])


def resting_extents(points_base: np.ndarray, support_z: float) -> np.ndarray:
    """(3,) extents of a cluster (N, 3) read as the top of an object standing on the support at ``support_z``
    whose lower part is hidden (a mug seen over an occluder's rim): the height runs from the support to
    the cluster's top (98th percentile of z)."""
    ext = cluster_extents(points_base)
    ext[2] = max(float(np.percentile(np.asarray(points_base, float)[:, 2], 98.0)) - support_z, 0.0)
    return ext


def top_layer(points_base: np.ndarray, cell: float = 0.01, depth: float = 0.01) -> np.ndarray:
    """The points (M, 3) within ``depth`` below the highest point of their ``cell``-sized xy cell: the
    cluster's upper surface, without what holds it up (the visible side of a rail or a stand's column)."""
    p = np.asarray(points_base, float).reshape(-1, 3)
    keys = np.floor(p[:, :2] / cell).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    top = np.full(inv.max() + 1, -np.inf)
    np.maximum.at(top, inv, p[:, 2])
    return p[p[:, 2] >= top[inv] - depth]


def size_plausibility(points_base: np.ndarray, category: str, support_z: float | None = None) -> float:
    """Score in (0, 1] of a cluster (N, 3) being a resting ``category`` object, from SIZE_PRIORS.

    exp(-0.5 Σ_i (d_i / s_i)²) with d_i the distance of extent i outside its range and
    s_i = max(0.005, 0.1 · hi_i) a tolerance; 1 inside all ranges. Readings of the cluster are
    scored and the best one kept: its points as they are (no lower than ``support_z``); only its
    :func:`top_layer` (the object lies on something the segmentation could not split off, such as
    a rail of similar colour); and, with ``support_z``, :func:`resting_extents` (the top of an object
    standing on the support, its lower part hidden by an occluder).
    """
    ranges = np.array(SIZE_PRIORS.get(category.strip().lower(), SIZE_PRIORS["*"]), float)  # (3, 2)
    s = np.maximum(0.005, 0.1 * ranges[:, 1])

    def score(f: np.ndarray) -> float:
        d = np.maximum(ranges[:, 0] - f, 0.0) + np.maximum(f - ranges[:, 1], 0.0)
        return float(np.exp(-0.5 * np.sum((d / s) ** 2)))

    p = np.asarray(points_base, float).reshape(-1, 3)
    full = score(cluster_extents(p, support_z))
    if not len(p):
        return full
    readings = [full, score(cluster_extents(top_layer(p)))]
    if support_z is not None:
        readings.append(score(resting_extents(p, support_z)))
    return max(readings)
