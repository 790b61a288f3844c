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
    (base frame), at most ``max_gap`` (m) long, is hidden in ``obs``: at least half of its samples (every
    ``step`` m, endpoints excluded) lie more than ``margin`` behind the measured depth, and none more than
    ``margin`` in front of it (seen through). Invalid depth counts as neither."""
    d, idx = tree.query(points, distance_upper_bound=max_gap)
    i = int(np.argmin(d))
    if not np.isfinite(d[i]):
        return False
    p, q = points[i], tree.data[idx[i]]
    n = max(2, int(np.ceil(d[i] / step)))
    t = (np.arange(n) + 0.5) / n
    r = depth_residual(p + t[:, None] * (q - p), obs.depth, obs.K, obs.T_base_cam)   # > 0: behind a surface
    with np.errstate(invalid="ignore"):
        return bool(np.mean(r > margin) >= 0.5 and not np.any(r < -margin))


def merge_candidates(union: np.ndarray, trees: list[cKDTree], chosen: list[int], gap: float,
                     bridge_gap: float | None, obs, margin: float) -> list[int]:
    """Indices of the clusters (their point trees ``trees``) not in ``chosen`` that may join the target
    ``union`` (N, 3): within ``gap`` (m) of it, or within ``bridge_gap`` across a :func:`hidden_gap`
    (None, or no frame ``obs``: the gap rule alone)."""
    near = []
    for j, tree in enumerate(trees):
        if j in chosen:
            continue
        if tree.query(union, distance_upper_bound=gap)[0].min() <= gap:
            near.append(j)
        elif bridge_gap is not None and obs is not None and hidden_gap(union, tree, obs, bridge_gap, margin):
            near.append(j)
    return near
