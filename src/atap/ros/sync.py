"""Approximate-time matching of image streams by header stamp (offline, over a whole bag).

Policy (documented in docs/ros.md): a pivot message (the colour image) and a message of another stream
(depth, masks) are partners when each is the other's nearest in time (mutual nearest neighbours; ties go to
the earlier message) and their stamps differ by at most ``tolerance``. A set is a pivot message with a partner
in every other stream whose stamps together span at most ``tolerance``. So each message is used at most once,
sets come out in time order, and a message without such partners is dropped. It is not ``message_filters``'
ApproximateTime (no queues, no age penalty): on steady streams both pair the images of one capture, but around
dropped or bursty messages this may drop a set ApproximateTime would emit with a wider spread.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def _nearest(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(len(src),) index into sorted ``dst`` (non-empty) of each sorted ``src`` stamp's nearest (ties: the earlier)."""
    j = np.searchsorted(dst, src, side="left")
    lo = np.clip(j - 1, 0, len(dst) - 1)
    hi = np.clip(j, 0, len(dst) - 1)
    return np.where(np.abs(src - dst[lo]) <= np.abs(dst[hi] - src), lo, hi)


def mutual_nearest(a: Sequence[int], b: Sequence[int], tolerance: int) -> dict[int, int]:
    """{index in a: index in b} of the mutual-nearest pairs of stamps (ints, any order) at most ``tolerance`` apart."""
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    if len(a) == 0 or len(b) == 0:
        return {}
    oa, ob = np.argsort(a, kind="stable"), np.argsort(b, kind="stable")
    sa, sb = a[oa], b[ob]
    ab, ba = _nearest(sa, sb), _nearest(sb, sa)
    out = {}
    for i, j in enumerate(ab):
        if ba[j] == i and abs(int(sa[i]) - int(sb[j])) <= tolerance:
            out[int(oa[i])] = int(ob[j])
    return out


def approximate_sync(streams: Mapping[str, Sequence[int]], tolerance: int, pivot: str) -> list[dict[str, int]]:
    """Sets {stream name: message index} of one message per stream, in the pivot's time order.

    streams: name -> header stamps (ints, e.g. ns) of its messages in any order; tolerance in the same unit.
    """
    pairs = {name: mutual_nearest(streams[pivot], s, tolerance) for name, s in streams.items() if name != pivot}
    order = np.argsort(np.asarray(streams[pivot], np.int64), kind="stable")
    sets = []
    for i in map(int, order):
        if all(i in p for p in pairs.values()):
            s = {pivot: i, **{name: p[i] for name, p in pairs.items()}}
            stamps = [int(streams[name][k]) for name, k in s.items()]
            if max(stamps) - min(stamps) <= tolerance:
                sets.append(s)
    return sets


def closest_spread(streams: Mapping[str, Sequence[int]], pivot: str) -> tuple[int, dict[str, int]] | None:
    """What the closest set would need, when :func:`approximate_sync` finds none: (the smallest spread over the
    pivot's messages of its stamp and its nearest stamp in every other stream, {stream: the smallest offset of
    a pivot stamp to its nearest stamp there}); None when a stream is empty."""
    if any(len(s) == 0 for s in streams.values()):
        return None
    p = np.sort(np.asarray(streams[pivot], np.int64))
    lo, hi = p.copy(), p.copy()
    offsets = {}
    for name, s in streams.items():
        if name == pivot:
            continue
        s = np.sort(np.asarray(s, np.int64))
        near = s[_nearest(p, s)]
        offsets[name] = int(np.abs(near - p).min())
        lo, hi = np.minimum(lo, near), np.maximum(hi, near)
    return int((hi - lo).min()), offsets
