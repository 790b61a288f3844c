"""Single-view grasp proposals: one observed contact region, not two opposite faces (Sec. IV.D slot).

The offline stand-in for AnyGrasp in the spirit of AnyGrasp / GPD / Contact-GraspNet: every grasp is
anchored at one observed (or imagined) target point, its *seed* p with outward normal n:

1. approach a: the inward normal -n (head-on, from the side the camera saw, so from observed-free
   space), and tilts of it by ``tilt_deg`` at 4 azimuths; closing axes b ⊥ a at ``n_closing_angles``
   angles over 180°; the fingertip centre goes ``depths`` past p along a;
2. cross-section: the target points in the finger slab (|x| ≤ finger_width/2, z within the finger
   length) are binned along b; the run of occupied bins around p, ended by an empty run of ``gap``,
   is the part's cross-section [y_lo, y_hi] (a handle's width, a ring's wire). The grasp is centred
   on it, width = y_hi - y_lo + ``width_margin``; the contacts are the run's extreme points;
3. collision: finger boxes, palm and the swept approach volume (:mod:`atap.grasping.gripper`) must
   hold no observed point (target outside the closing region, clutter, occluders) and stay above the
   table plane;
4. unknown space: sample points of the finger boxes are *known free* when some depth frame saw past
   them (z_proj < D − ``free_eps``). The rest is unknown: never assumed free, it lowers the score,
   and above ``max_unknown`` the grasp is rejected. Without frames everything unobserved is unknown.

Quality s ∈ [0, 1] (the paper's s_AG slot):
    s = w_k·q_known + w_s·q_sup + w_a·q_head + w_n·q_narrow + w_p·q_antipodal + w_o·q_overlap
    q_known = share of finger samples seen free; q_sup = min(1, n_closing / support_points_ref);
    q_overlap = min(1, overlap / overlap_ref), overlap = the extent along the approach of the target
    points in the closing run (how far the part fills the fingers; weight 0 by default, recorded);
    minus ``imagined_contact_penalty`` per contact on an imagined (unobserved) point;
    q_head = |a · n| (head-on approach); q_narrow = the narrowest section over the closing angles of the
    grasp's (seed, approach, depth) / its own section (1 across the part, < 1 for oblique cuts), the
    minimum taken over every cut with a section before the collision tests: where only oblique cuts
    fit between the clutter, they keep their low score; q_antipodal = per contact, the best |n · b| of
    the observed (or imagined) target points within ``contact_band`` of that end of the section, the
    worse contact counted (:func:`contact_alignment`: walls square to the closing axis, GPD's friction
    cone with the normals the views saw; a rim or top face seen at an end scores near 0).
With ``success_model`` set, s is instead a learned p(success) of these terms, the width and the pose
(:mod:`atap.grasping.success_model`).
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from scipy.spatial import cKDTree

from atap.errors import ConfigError, PerceptionError
from atap.geometry.camera import depth_residual
from atap.geometry.sampling import voxel_downsample
from atap.grasping.antipodal import estimate_normals, grasp_frames
from atap.grasping.config import SingleViewConfig
from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, hand_collision, hand_min_height
from atap.grasping.points import as_points, unit
from atap.grasping.success_model import GraspSuccessModel, feature_matrix, pose_features
from atap.grasping.types import GraspCandidate


def seen_free(points: np.ndarray, frames: Sequence | None, eps: float) -> np.ndarray:
    """(N,) bool: some frame (``.depth`` (H, W), ``.K``, ``.T_base_cam``) saw past the point by > eps."""
    P = np.asarray(points, float).reshape(-1, 3)
    free = np.zeros(len(P), bool)
    for f in frames or ():
        r = depth_residual(P, f.depth, f.K, f.T_base_cam)
        with np.errstate(invalid="ignore"):
            free |= r < -eps
    return free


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


class SingleViewGraspGenerator:
    """Grasps anchored at one observed contact region (see the module docstring). Deterministic given rng."""

    kind = "single-view"

    def __init__(self, config: SingleViewConfig | None = None, hand: PandaHandGeometry = PANDA_HAND) -> None:
        self.config = config if config is not None else SingleViewConfig()
        self.hand = hand
        self.success_model = GraspSuccessModel.load(self.config.success_model) if self.config.success_model else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (id + config) for results rows."""
        return {"kind": self.kind, "config": self.config.to_dict()}

    def generate(self, target_points: np.ndarray, scene_points: np.ndarray | None, rng: np.random.Generator, *,
                 camera_positions: np.ndarray | None = None, view_ids: np.ndarray | None = None,
                 frames: Sequence | None = None, focus_points: np.ndarray | None = None,
                 imagined_points: np.ndarray | None = None) -> list[GraspCandidate]:
        """Grasps (base frame, sorted by s, descending) on the observed target_points (N, 3).

        scene_points (M, 3): other observed points, for collision. frames: depth frames (``.depth``,
        ``.K``, ``.T_base_cam``) for free-space evidence. focus_points (F, 3): where most seeds go
        (the affordance the grasp will be ranked with). imagined_points (I, 3): the completed shape's
        surface where no view saw it; it bounds cross-sections and blocks fingers like observed
        target points, is never a seed, and each contact on it costs ``imagined_contact_penalty``.
        Raises PerceptionError when fewer than ``min_target_points`` finite target points are given.
        """
        return self.generate_with_info(target_points, scene_points, rng, camera_positions=camera_positions,
                                       view_ids=view_ids, frames=frames, focus_points=focus_points,
                                       imagined_points=imagined_points)[0]

    def _seeds(self, P: np.ndarray, valid: np.ndarray, focus: np.ndarray | None, rng: np.random.Generator
               ) -> np.ndarray:
        cfg = self.config
        n = min(cfg.n_seeds, len(valid))
        if focus is None or len(focus) == 0 or cfg.focus_fraction == 0:
            return np.sort(rng.choice(valid, size=n, replace=False))
        near = valid[cKDTree(focus).query(P[valid], distance_upper_bound=cfg.focus_radius)[0] <= cfg.focus_radius]
        k = min(len(near), int(round(cfg.focus_fraction * n)))
        chosen = rng.choice(near, size=k, replace=False) if k else near[:0]
        rest = np.setdiff1d(valid, chosen)
        extra = rng.choice(rest, size=min(n - k, len(rest)), replace=False) if n > k else rest[:0]
        return np.sort(np.concatenate([chosen, extra]))

    def generate_with_info(self, target_points, scene_points, rng, *, camera_positions=None, view_ids=None,
                           frames=None, focus_points=None, imagined_points=None
                           ) -> tuple[list[GraspCandidate], dict[str, Any]]:
        """Like :meth:`generate`, plus per-stage counts, timings and, when empty, ``reason``."""
        cfg, hand = self.config, self.hand
        t0 = time.perf_counter()
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed))")
        P = as_points(target_points, "target_points")
        keep = np.all(np.isfinite(P), axis=1)
        cams = None if camera_positions is None else as_points(camera_positions, "camera_positions")
        vids = None if view_ids is None else np.asarray(view_ids).reshape(-1)
        if vids is not None and (cams is None or len(vids) != len(P)):
            raise ConfigError("view_ids must be (N,) ints matching target_points, given with camera_positions")
        P = P[keep]
        vids = None if vids is None else vids[keep]
        if len(P) < cfg.min_target_points:
            raise PerceptionError(f"single-view grasping needs >= {cfg.min_target_points} finite target points, "
                                  f"got {len(P)}; observe the target from more views")
        if cfg.voxel_size > 0:
            P, *rest = voxel_downsample(P, cfg.voxel_size, *(() if vids is None else (vids,)))
            vids = rest[0] if rest else None
        info: dict[str, Any] = {"generator": self.kind, "n_target_points": int(len(P))}
        n_obs = len(P)
        if imagined_points is not None and len(imagined_points):
            Ig = as_points(imagined_points, "imagined_points")
            Ig = Ig[np.all(np.isfinite(Ig), axis=1)]
            if cfg.voxel_size > 0 and len(Ig):
                (Ig,) = voxel_downsample(Ig, cfg.voxel_size)
            P = np.concatenate([P, Ig])
            if vids is not None:
                vids = np.concatenate([vids, np.argmin(np.linalg.norm(Ig[:, None] - cams[None], axis=2), axis=1)])
        info["n_imagined_points"] = int(len(P) - n_obs)
        normals = estimate_normals(P, cfg.normal_radius, 30, cams, vids)
        valid = np.flatnonzero(np.linalg.norm(normals[:n_obs], axis=1) > 0.5)
        focus = None if focus_points is None else np.asarray(focus_points, float).reshape(-1, 3)
        seeds = self._seeds(P, valid, focus, rng)
        info["n_seeds"] = int(len(seeds))
        if len(seeds) == 0:
            info.update(n_grasps=0, t_total_s=time.perf_counter() - t0,
                        reason="no observed target point has a usable normal (degenerate cloud)")
            return [], info
        tangents = (principal_axes(P, P[seeds], cfg.local_frame_radius) if cfg.azimuth_frame == "local"
                    else None)
        A, B, head = orientation_set(normals[seeds], cfg.tilt_deg, cfg.n_closing_angles, tangents)
        O, D = A.shape[1], len(cfg.depths)
        # candidate g = (seed s, orientation o, depth d), flattened
        a = np.repeat(A.reshape(-1, 3), D, axis=0)
        b = np.repeat(B.reshape(-1, 3), D, axis=0)
        hd = np.repeat(head.reshape(-1), D)
        seed_of = np.repeat(seeds, O * D)
        depth = np.tile(np.asarray(cfg.depths, float), len(seeds) * O)
        origin0 = P[seed_of] + depth[:, None] * a
        info["n_tested"] = int(len(a))
        # table pre-test with the narrowest opening (the lowest hand corner only drops as it widens)
        w_min = cfg.min_section + cfg.width_margin
        floor = cfg.table_height + cfg.table_margin
        z_low = hand_min_height(grasp_frames(origin0, b, a), np.full(len(a), w_min), hand, cfg.approach_clearance)
        if cfg.table_depth_clamp:
            depth, z_low = table_clamped_depths(depth, z_low, a[:, 2], floor, min(cfg.depths), D)
            origin0 = P[seed_of] + depth[:, None] * a
        up = z_low >= floor
        info["n_table_pre_rejected"] = int((~up).sum())
        a, b, hd, seed_of, origin0 = a[up], b[up], hd[up], seed_of[up], origin0[up]
        cand = np.flatnonzero(up)
        if len(cand) == 0:
            info.update(n_grasps=0, t_total_s=time.perf_counter() - t0,
                        reason="every hand pose at the seeds goes below the table plane (part too low)")
            return [], info

        S = np.zeros((0, 3)) if scene_points is None else as_points(scene_points, "scene_points")
        S = S[np.all(np.isfinite(S), axis=1)]
        lo_b, hi_b = P.min(0) - cfg.scene_crop_radius, P.max(0) + cfg.scene_crop_radius
        S = S[np.all((S >= lo_b) & (S <= hi_b), axis=1) & (S[:, 2] >= cfg.table_height + cfg.table_point_tolerance)]
        if cfg.collision_voxel_size > 0 and len(S):
            (S,) = voxel_downsample(S, cfg.collision_voxel_size)
        C = np.concatenate([P, S]).astype(np.float32)
        info["n_collision_points"] = int(len(C))
        nt = len(P)
        t1 = time.perf_counter()
        out = self._evaluate(C, nt, origin0, a, b, hd, seed_of, frames, info, D, n_obs, cand,
                             normals.astype(np.float32))
        info["t_evaluate_s"] = time.perf_counter() - t1
        if out is None:
            info["t_total_s"] = time.perf_counter() - t0
            return [], info
        T, width, s, terms, contacts, g_seed = out
        order = np.lexsort((-s, g_seed))                # per seed, best first
        keep_idx, count = [], {}
        for o in order:
            c = count.get(int(g_seed[o]), 0)
            if c < cfg.max_per_seed:
                keep_idx.append(o)
                count[int(g_seed[o])] = c + 1
        keep_idx = np.array(keep_idx, dtype=int)
        keep_idx = keep_idx[np.argsort(-s[keep_idx], kind="stable")]
        grasps = [GraspCandidate(T_base_grasp=T[o], width=float(width[o]), quality=float(np.clip(s[o], 0, 1)),
                                 contacts=contacts[o],
                                 info={"generator": self.kind, **{k: float(v[o]) for k, v in terms.items()},
                                       "seed": [round(float(c), 5) for c in P[g_seed[o]]]})
                  for o in keep_idx]
        info["n_grasps"] = len(grasps)
        info["t_total_s"] = time.perf_counter() - t0
        return grasps, info

    def _evaluate(self, C, nt, origin0, a, b, head, seed_of, frames, info, n_depths, n_obs, cand, normals):
        """Cross-section, collision, table and free-space tests for all candidates; None when none survives."""
        cfg, hand = self.config, self.hand
        G, M = len(a), len(C)
        t0 = time.perf_counter()
        fw, L, tip = hand.finger_width / 2, hand.finger_length, hand.tip_extension
        pad = cfg.collision_padding
        half = cfg.max_opening / 2 + cfg.bin_size
        R = np.stack([np.cross(b, a), b, a], axis=2).astype(np.float32)            # (G, 3, 3): columns x, y, z
        o_loc = np.einsum("gk,gkj->gj", origin0.astype(np.float32), R)              # origin in grasp axes
        res = {k: [] for k in ("g", "shift", "w", "nsup", "ovl", "c1", "c2", "imag", "anti")}
        stats = dict(no_section=0, too_wide=0, collision=0)
        Pt = C[:nt]
        # stage 1, target points only: the cross-section (batched GEMM for grasp-frame coordinates)
        sec_ok, sec_lo, sec_hi = np.zeros(G, bool), np.zeros(G), np.zeros(G)
        step = max(1, cfg.chunk_elements // max(nt, 1))
        for s0 in range(0, G, step):
            g = np.arange(s0, min(G, s0 + step))
            x, y, z = grasp_coordinates(Pt, R[g], o_loc[g])                        # (nt, g) each
            slab = (np.abs(x) <= fw) & (z >= -L) & (z <= tip)
            lo, hi, ok = cross_section_runs(y, slab, cfg.bin_size, cfg.gap, half)
            sec = hi - lo
            stats["no_section"] += int((~ok).sum())
            wide = ok & (sec + cfg.width_margin > cfg.max_opening)
            stats["too_wide"] += int(wide.sum())
            sec_ok[g], sec_lo[g], sec_hi[g] = ok & ~wide & (sec >= cfg.min_section), lo, hi
        info["t_section_s"] = time.perf_counter() - t0
        # q_narrow from the part's geometry: every cut with a section, before any collision test
        live = np.flatnonzero(sec_ok)
        q_narrow = np.zeros(G)
        q_narrow[live] = narrowest_share(sec_hi[live] - sec_lo[live], cand[live] // (cfg.n_closing_angles * n_depths),
                                         cand[live] % n_depths)
        # stage 2, survivors against every collision point: fingers, palm and approach sweep
        if len(live):       # per seed, the most promising cuts only (head-on, across the part) go on
            pre = head[live] + q_narrow[live]
            order = np.lexsort((-pre, seed_of[live]))
            srt = seed_of[live][order]
            rank = np.arange(len(order)) - np.searchsorted(srt, srt, side="left")
            live = np.sort(live[order[rank < cfg.collision_checks_per_seed]])
        step = max(1, cfg.chunk_elements // max(M, 1))
        for s0 in range(0, len(live), step):
            g = live[s0:s0 + step]
            x, y, z = grasp_coordinates(C, R[g], o_loc[g])                         # (M, g) each
            lo, hi = sec_lo[g], sec_hi[g]
            yc = 0.5 * (lo + hi)
            w = hi - lo + cfg.width_margin
            finger, palm = hand_collision(x, y - yc, z, w / 2, hand, pad, cfg.approach_clearance)
            ok = ~(finger | palm).any(axis=0)
            stats["collision"] += int((~ok).sum())
            sel = np.flatnonzero(ok)                    # the survivors' target points in their run: the contacts
            xt, yt, zt, lo, hi = x[:nt, sel], y[:nt, sel], z[:nt, sel], lo[sel], hi[sel]
            inrun = (np.abs(xt) <= fw) & (zt >= -L) & (zt <= tip) & (yt >= lo - 1e-6) & (yt <= hi + 1e-6)
            yl = np.where(inrun, yt, np.inf).argmin(axis=0)
            yh = np.where(inrun, yt, -np.inf).argmax(axis=0)
            res["g"].append(g[sel]); res["shift"].append(yc[sel]); res["w"].append(w[sel])
            res["nsup"].append(inrun.sum(axis=0)); res["c1"].append(C[yl]); res["c2"].append(C[yh])
            res["ovl"].append(np.where(inrun, zt, -np.inf).max(axis=0) - np.where(inrun, zt, np.inf).min(axis=0))
            res["imag"].append((yl >= n_obs).astype(int) + (yh >= n_obs))
            res["anti"].append(contact_alignment(yt, inrun, lo, hi, normals, b[g[sel]], cfg.contact_band))
        info.update({f"n_{k}_rejected": v for k, v in stats.items()}, t_collision_s=time.perf_counter() - t0)
        gsel = np.concatenate(res["g"]) if res["g"] else np.zeros(0, int)
        if len(gsel) == 0:
            info["reason"] = ("no seed has a cross-section the hand can close on without touching observed points "
                              "(part too wide, or clutter around it)")
            return None
        shift = np.concatenate(res["shift"]); width = np.concatenate(res["w"])
        nsup = np.concatenate(res["nsup"])
        ovl = np.where(nsup > 0, np.concatenate(res["ovl"]), 0.0)     # no point in the run: no overlap
        imag = np.concatenate(res["imag"])
        anti = np.concatenate(res["anti"])
        contacts = np.stack([np.concatenate(res["c1"]), np.concatenate(res["c2"])], axis=1).astype(float)
        ga, gb = a[gsel], b[gsel]
        origin = origin0[gsel] + shift[:, None] * gb
        g = {"T": grasp_frames(origin, gb, ga), "width": width, "nsup": nsup, "ovl": ovl, "contacts": contacts,
             "gsel": gsel, "imag": imag, "anti": anti}                   # per-grasp arrays, filtered together
        above = hand_min_height(g["T"], width, hand, cfg.approach_clearance) >= cfg.table_height + cfg.table_margin
        info["n_table_rejected"] = int((~above).sum())
        g = {k: v[above] for k, v in g.items()}
        if len(g["gsel"]) == 0:
            info["reason"] = "every collision-free grasp puts the hand below the table plane"
            return None
        g["known"] = self._known_free(g["T"], g["width"], frames)
        info["n_unknown_rejected"] = int((1 - g["known"] > cfg.max_unknown).sum())
        g = {k: v[1 - g["known"] <= cfg.max_unknown] for k, v in g.items()}
        if len(g["gsel"]) == 0:
            info["reason"] = ("every collision-free grasp puts its fingers into unobserved space "
                              f"(> {cfg.max_unknown:.0%} unknown); observe the part's sides")
            return None
        T, width, nsup, ovl, contacts, gsel, imag, anti, known = (g[k] for k in (
            "T", "width", "nsup", "ovl", "contacts", "gsel", "imag", "anti", "known"))
        wk, ws, wa, wn, wp, wo = cfg.quality_weights
        q_sup = np.minimum(1.0, nsup / cfg.support_points_ref)
        q_overlap = np.minimum(1.0, ovl / cfg.overlap_ref)
        q_head = head[gsel]
        q_narrow = q_narrow[gsel]
        s = (wk * known + ws * q_sup + wa * q_head + wn * q_narrow + wp * anti + wo * q_overlap
             - cfg.imagined_contact_penalty * imag)
        terms = {"q_known": known, "q_support": q_sup, "q_head": q_head, "q_narrow": q_narrow, "q_antipodal": anti,
                 "q_overlap": q_overlap, "n_support": nsup.astype(float), "overlap": ovl.astype(float),
                 "imagined_contacts": imag.astype(float)}
        if self.success_model is not None:          # s := the learned p(success) of the same terms
            tilt, closing_z = pose_features(T)
            terms["s_weighted"] = s
            s = self.success_model.predict(feature_matrix({**terms, "width": width, "tilt_deg": tilt,
                                                           "closing_z": closing_z}))
        return T, width, s, terms, contacts, seed_of[gsel]

    def _known_free(self, T: np.ndarray, width: np.ndarray, frames) -> np.ndarray:
        """(G,) share of finger-box sample points (both fingers, 2 × 2 × 5 each) seen free in some frame."""
        hand = self.hand
        if not frames:
            return np.zeros(len(T))
        fx = np.array([-0.5, 0.5]) * hand.finger_width * 0.8
        fy = np.array([0.25, 0.75]) * hand.finger_thickness
        fz = np.linspace(-hand.finger_length * 0.9, hand.tip_extension * 0.5, 5)
        gx, gy, gz = np.meshgrid(fx, fy, fz, indexing="ij")
        base = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)            # (20, 3), y offset past the pad
        samples = []
        for side in (-1.0, 1.0):
            loc = np.broadcast_to(base, (len(T),) + base.shape).copy()
            loc[..., 1] = side * (width[:, None] / 2 + loc[..., 1])
            samples.append(loc)
        loc = np.concatenate(samples, axis=1)                                     # (G, 40, 3)
        world = np.einsum("gij,gnj->gni", T[:, :3, :3], loc) + T[:, None, :3, 3]
        free = seen_free(world.reshape(-1, 3), frames, self.config.free_eps).reshape(len(T), -1)
        return free.mean(axis=1)
