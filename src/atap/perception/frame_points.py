"""Per-frame products computed once: base-frame points of the valid depth, free-space depth maps.

Segmentation, the support-height estimate of every completion, the grasp stage's scene points and every
free-space test need them; a frame is kept for the whole episode, so each step used to recompute them
for every frame.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable

import numpy as np

from atap.geometry.camera import backproject
from atap.geometry.transforms import apply

_CACHE_SIZE = 48          # entries: an episode keeps a few per frame (points, free-space maps); about 3 MB each
_cache: OrderedDict[tuple[int, Hashable], tuple[object, tuple[np.ndarray, ...]]] = OrderedDict()


def per_frame(obs, key: Hashable, compute: Callable[[], tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """``compute()`` for the frame object ``obs`` and ``key``, once: later calls return the same read-only
    arrays (the latest _CACHE_SIZE entries are kept; an entry holds its frame, so the frame's id is not reused)."""
    k = (id(obs), key)
    hit = _cache.get(k)
    if hit is not None and hit[0] is obs:
        _cache.move_to_end(k)
        return hit[1]
    out = compute()
    for a in out:
        a.flags.writeable = False
    _cache[k] = (obs, out)
    if len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return out


def frame_points(obs) -> tuple[np.ndarray, np.ndarray]:
    """((N, 3) base-frame points, (N, 2) their (v, u) pixels) of the valid depth of ``obs`` (an
    Observation): :func:`~atap.geometry.camera.backproject` then ``T_base_cam``; computed once per frame."""
    def compute():
        pts_cam, pix = backproject(np.asarray(obs.depth), np.asarray(obs.K, float))
        return apply(np.asarray(obs.T_base_cam, float), pts_cam), pix

    return per_frame(obs, "points", compute)
