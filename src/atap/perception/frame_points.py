"""Base-frame points of a frame's valid depth pixels, back-projected once per frame.

Segmentation, the support-height estimate of every completion and the target scorer's completions all
need them; a frame is kept for the whole episode, so each step used to back-project every frame again.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from atap.geometry.camera import backproject
from atap.geometry.transforms import apply

_CACHE_SIZE = 64
_cache: OrderedDict[int, tuple[object, np.ndarray, np.ndarray]] = OrderedDict()


def frame_points(obs) -> tuple[np.ndarray, np.ndarray]:
    """((N, 3) base-frame points, (N, 2) their (v, u) pixels) of the valid depth of ``obs`` (an
    Observation): :func:`~atap.geometry.camera.backproject` then ``T_base_cam``. Cached per frame
    object (the latest 64; the cache holds the frame, so its id is not reused); read-only arrays."""
    hit = _cache.get(id(obs))
    if hit is not None and hit[0] is obs:
        _cache.move_to_end(id(obs))
        return hit[1], hit[2]
    pts_cam, pix = backproject(np.asarray(obs.depth), np.asarray(obs.K, float))
    pts = apply(np.asarray(obs.T_base_cam, float), pts_cam)
    pts.flags.writeable = pix.flags.writeable = False
    _cache[id(obs)] = (obs, pts, pix)
    if len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return pts, pix
