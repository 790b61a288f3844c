"""Which clusters may join the first frame's target (:meth:`atap.perception.masks.GeometricSegmenter._choose`).

An occluder splits a target into fragments: a knife under a box shows its handle and its tip, a mug under a
cake stand's plate its rim and its base. A fragment may join the target when it lies within the merge gap,
or, farther away, when the gap between them is hidden from the camera: the straight segment between their
nearest points lies behind nearer surfaces, so the camera could not have seen the object there. A gap the
camera saw through (the table beyond it) separates two objects. Whether a candidate joins is then the
target score's decision (the union must score higher).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from atap.geometry.camera import depth_residual


def hidden_gap(points: np.ndarray, tree: cKDTree, obs, max_gap: float, margin: float, step: float = 0.01) -> bool:
    """True when the segment between the nearest points of ``points`` (N, 3) and the points of ``tree``
    (base frame), at most ``max_gap`` (m) long, is hidden in ``obs`` (:func:`segment_hidden`)."""
    d, p, q = _nearest_pair(points, tree, max_gap)
    return bool(np.isfinite(d)) and segment_hidden(p, q, obs, margin, step)


def segment_hidden(p: np.ndarray, q: np.ndarray, obs, margin: float, step: float = 0.01) -> bool:
    """True when the segment p-q (3,) each, base frame, is hidden in ``obs``: at least half of its samples
    (every ``step`` m, endpoints excluded) lie more than ``margin`` behind the measured depth, and none more
    than ``margin`` in front of it (seen through). Invalid depth counts as neither."""
    n = max(2, int(np.ceil(np.linalg.norm(q - p) / step)))
    t = (np.arange(n) + 0.5) / n
    r = depth_residual(p + t[:, None] * (q - p), obs.depth, obs.K, obs.T_base_cam)   # > 0: behind a surface
    with np.errstate(invalid="ignore"):
        return bool(np.mean(r > margin) >= 0.5 and not np.any(r < -margin))


def _nearest_pair(points: np.ndarray, tree: cKDTree, bound: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(distance, point of ``points``, point of ``tree``) of their nearest pair; distance inf beyond ``bound``."""
    d, idx = tree.query(points, distance_upper_bound=bound)
    i = int(np.argmin(d))
    return (float(d[i]), points[i], tree.data[idx[i]]) if np.isfinite(d[i]) else (np.inf, points[i], points[i])


def merge_candidates(union: np.ndarray, trees: list[cKDTree], chosen: list[int], gap: float,
                     bridge_gap: float | None, obs, margin: float) -> list[int]:
    """Indices of the clusters (their point trees ``trees``) not in ``chosen`` that may join the target
    ``union`` (N, 3): within ``gap`` (m) of it, or within ``bridge_gap`` across a hidden gap
    (:func:`segment_hidden`; None, or no frame ``obs``: the gap rule alone). One tree query per cluster."""
    bridge = bridge_gap if bridge_gap is not None and obs is not None else None
    bound = gap if bridge is None else max(gap, bridge)
    near = []
    for j, tree in enumerate(trees):
        if j in chosen:
            continue
        d, p, q = _nearest_pair(union, tree, bound)
        if d <= gap or (bridge is not None and d <= bridge and segment_hidden(p, q, obs, margin)):
            near.append(j)
    return near
