"""Geometry of one-contact grasp candidates (:mod:`atap.grasping.single_view` builds on it).

- :func:`orientation_set`: approach and closing axes at each seed (head-on and tilted approaches);
- :func:`principal_axes`: a local frame to start the azimuths from (along a handle or a ring's wire);
- :func:`grasp_coordinates`: points in many grasp frames at once;
- :func:`cross_section_runs`: the part's cross-section along the closing axis, per grasp;
- :func:`narrowest_share`: how square a cut is to the part (q_narrow);
- :func:`contact_alignment`: how square the seen contact faces are to the closing axis (q_antipodal);
- :func:`table_clamped_depths`: approach depths drawn back until the hand clears the table.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from atap.grasping.points import unit


def orientation_set(normals: np.ndarray, tilts_deg: Sequence[float], n_closing: int,
                    tangents: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Approach / closing axes per seed. normals: (S, 3) outward unit normals. tangents: (S, 3) axes
    the tilt azimuths and closing angles start from (projected ⊥ n; e.g. :func:`principal_axes`,
    GPD's local frame), None for a world axis ⊥ n.

    Returns a (S, O, 3), b (S, O, 3) unit and ⊥, and head (S, O) = |a · n|, O = n_tilt_dirs · n_closing.
    """
    n = np.asarray(normals, float)
    e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1, _ = unit(np.cross(n, e))
    if tangents is not None:
        tl, norm = unit(tangents - np.einsum("sk,sk->s", tangents, n)[:, None] * n)
        t1 = np.where((norm > 1e-6)[:, None], tl, t1)       # a tangent along n keeps the world axis
    t2 = np.cross(n, t1)
    dirs = []
    for tilt in tilts_deg:
        th = np.deg2rad(float(tilt))
        phis = [0.0] if th == 0 else [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi]
        for ph in phis:
            dirs.append(-(np.cos(th) * n + np.sin(th) * (np.cos(ph) * t1 + np.sin(ph) * t2)))
    A = np.stack(dirs, axis=1)                                            # (S, D, 3)
    e1, _ = unit(np.cross(A, t1[:, None, :] + 0.37 * t2[:, None, :]))   # any axis ⊥ a
    e2 = np.cross(A, e1)
    psi = np.arange(n_closing) * np.pi / n_closing
    B = np.cos(psi)[None, None, :, None] * e1[:, :, None] + np.sin(psi)[None, None, :, None] * e2[:, :, None]
    A = np.repeat(A[:, :, None, :], n_closing, axis=2)
    S = len(n)
    A, B = A.reshape(S, -1, 3), B.reshape(S, -1, 3)
    head = np.abs(np.einsum("sok,sk->so", A, n))
    return A, B, head


def top_down_set(normals: np.ndarray, n_closing: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The top-down family per seed: a (S, n, 3) straight down (base -z), b (S, n, 3) horizontal closing axes
    evenly over 180°, head (S, n) = |a · n| for the seeds' normals (S, 3) (as :func:`orientation_set`)."""
    S = len(normals)
    psi = np.arange(n_closing) * np.pi / n_closing
    A = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (S, n_closing, 3)).copy()
    B = np.broadcast_to(np.stack([np.cos(psi), np.sin(psi), np.zeros(n_closing)], axis=1), (S, n_closing, 3)).copy()
    head = np.repeat(np.abs(np.asarray(normals, float)[:, 2])[:, None], n_closing, axis=1)
    return A, B, head


def principal_axes(points: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """(S, 3) unit principal axis (largest-variance direction) of the points (N, 3) within ``radius``
    of each centre (S, 3): along a handle or a ring's wire. Zero rows where fewer than 3 points are near."""
    tree = cKDTree(points)
    out = np.zeros((len(centres), 3))
    for i, nb in enumerate(tree.query_ball_point(centres, radius)):
        if len(nb) >= 3:
            X = points[nb] - points[nb].mean(axis=0)
            out[i] = np.linalg.eigh(X.T @ X)[1][:, -1]
    return out


def cross_section_runs(y: np.ndarray, in_slab: np.ndarray, bin_size: float, gap: float, half_range: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Occupied run around y = 0 along the closing axis, per grasp.

    y: (M, G) closing-axis coordinates of M points in G grasp frames (point-major, as
    :func:`grasp_coordinates` gives them); in_slab: (M, G) bool. Returns (lo, hi) (G,) run bounds (m)
    and ok (G,) (bin 0 occupied and the run ends inside ±half_range).
    """
    nb = int(np.ceil(half_range / bin_size))
    mi, gi = np.nonzero(in_slab)
    idx = np.clip(np.floor(y[mi, gi] / bin_size).astype(np.int64) + nb, 0, 2 * nb - 1)
    occ = np.zeros((y.shape[1], 2 * nb), bool)
    occ[gi, idx] = True
    occ[:, nb - 1] |= occ[:, nb]                       # the seed sits on the boundary of bins nb-1 / nb
    occ[:, nb] |= occ[:, nb - 1]
    g = max(1, int(round(gap / bin_size)))
    empty = ~occ
    run = np.ones_like(empty)                           # run[j]: bins j .. j+g-1 all empty (towards +y)
    for k in range(g):
        run[:, :2 * nb - k] &= empty[:, k:]
        if k:
            run[:, 2 * nb - k:] = False                 # the profile's end never ends a run
    right = run[:, nb:]
    has_r = right.any(axis=1)
    j_r = nb + np.argmax(right, axis=1)                 # first empty bin after the run (+y)
    runl = np.ones_like(empty)                          # runl[j]: bins j-g+1 .. j all empty (towards -y)
    for k in range(g):
        runl[:, k:] &= empty[:, :2 * nb - k]
        if k:
            runl[:, :k] = False
    left = runl[:, :nb][:, ::-1]
    has_l = left.any(axis=1)
    j_l = nb - 1 - np.argmax(left, axis=1)              # first empty bin before the run (-y)
    hi = (j_r - nb) * bin_size
    lo = (j_l + 1 - nb) * bin_size
    ok = occ[:, nb] & has_r & has_l
    return lo, hi, ok


def grasp_coordinates(points: np.ndarray, R: np.ndarray, o_loc: np.ndarray) -> tuple[np.ndarray, ...]:
    """Coordinates (x, y, z) of points (N, 3) in G grasp frames, each (N, G) and contiguous
    (point-major, so the box tests run on contiguous memory): points @ R[g] - o_loc[g], with R (G, 3, 3)
    the frames' axes as columns and o_loc (G, 3) their origins in those axes (one GEMM per axis)."""
    return tuple(points @ R[:, :, k].T - o_loc[:, k] for k in range(3))


def contact_alignment(y: np.ndarray, inrun: np.ndarray, lo: np.ndarray, hi: np.ndarray, normals: np.ndarray,
                      b: np.ndarray, band: float) -> np.ndarray:
    """(G,) how well each contact face is seen to face the closing axis: per side of the run, the best
    |n · b| of the target points within ``band`` of that end, the worse side counted.

    y, inrun: (N, G) closing-axis coordinates and in-run mask of the N target points; lo, hi: (G,) run
    ends; normals: (N, 3) unit (zero: unknown); b: (G, 3) closing axes. 1 for two walls square to the
    closing axis (antipodal, GPD's friction-cone test with the normals the views saw), near 0 where
    an end was seen only as a rim or a top face.
    """
    align = np.abs(normals @ b.T.astype(normals.dtype))                          # (N, G)
    left = inrun & (y <= lo + band)
    right = inrun & (y >= hi - band)
    return np.minimum(np.where(left, align, 0).max(axis=0, initial=0.0),
                      np.where(right, align, 0).max(axis=0, initial=0.0)).astype(float)


def table_clamped_depths(depth: np.ndarray, z_low: np.ndarray, a_z: np.ndarray, floor: float, shallowest: float,
                         n_depths: int) -> tuple[np.ndarray, np.ndarray]:
    """Depths (G,) drawn back along the approach until the hand's lowest corner z_low (G,) reaches
    ``floor``, and the new z_low (-inf where that needs a depth above ``shallowest``, or where a shallower
    slot of the same (seed, orientation) group of ``n_depths`` consecutive poses ends at the same depth).

    The lowest corner rises by -a_z per metre drawn back (a_z (G,): the approach's z component)."""
    back = np.where((z_low < floor) & (a_z < -1e-6), (floor - z_low) / np.maximum(-a_z, 1e-6) + 1e-6, 0.0)  # 1 µm: clears it
    new = depth - back
    z = np.where(back > 0, floor, z_low)
    z[new < shallowest - 1e-9] = -np.inf
    grp, orig, kept = (v.reshape(-1, n_depths) for v in (new, depth, z > -np.inf))
    # (groups, slot j, slot k): a slot j that ends where a kept shallower slot k ends adds nothing
    dup = ((orig[:, None, :] < orig[:, :, None]) & (np.abs(grp[:, None, :] - grp[:, :, None]) < 1e-4)
           & kept[:, None, :]).any(axis=2)
    z[dup.reshape(-1)] = -np.inf
    return new, z


def narrowest_share(section: np.ndarray, approach_group: np.ndarray, depth_group: np.ndarray) -> np.ndarray:
    """(G,) min section of the grasp's (seed, approach, depth) group / its own section, in (0, 1].

    section: (G,) cross-section widths (m); the groups are (G,) ints. 1 for the closing axis across the
    part's narrowest extent (a handle's width, a ring's wire), lower for oblique cuts along it.
    """
    _, inv = np.unique(np.stack([approach_group, depth_group], axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    best = np.full(inv.max(initial=-1) + 1, np.inf)
    np.minimum.at(best, inv, section)
    return np.clip(best[inv] / np.maximum(section, 1e-9), 0.0, 1.0)
