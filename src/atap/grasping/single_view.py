"""Single-view grasp proposals: one observed contact region, not two opposite faces (Sec. IV.D slot).

The offline stand-in for AnyGrasp in the spirit of AnyGrasp / GPD / Contact-GraspNet: every grasp is
anchored at one observed (or imagined) target point, its *seed* p with outward normal n:

1. approach a: the inward normal -n (head-on, from the side the camera saw, so from observed-free
   space), and tilts of it by ``tilt_deg`` at 4 azimuths; closing axes b ⊥ a at ``n_closing_angles``
   angles over 180°; the fingertip centre goes ``depths`` past p along a;
2. cross-section: the target points in the finger slab (|x| ≤ finger_width/2, z within the part of
   the finger that touches, ``contact_depth``) are binned along b; the run of occupied bins around p,
   ended by an empty run of ``gap``, is the part's cross-section [y_lo, y_hi] (a handle's width, a ring's wire). The grasp is centred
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
    worse contact counted (:func:`~atap.grasping.section_geometry.contact_alignment`: walls square to
    the closing axis, GPD's friction cone with the normals the views saw; a rim or top face seen at an
    end scores near 0).
With ``success_model`` set, s is instead a learned p(success) of these terms, the width and the pose
(:mod:`atap.grasping.success_model`).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple, Sequence

import numpy as np
from scipy.spatial import cKDTree

from atap.errors import ConfigError, PerceptionError
from atap.geometry.camera import depth_residual
from atap.geometry.sampling import voxel_downsample
from atap.grasping.antipodal import estimate_normals, grasp_frames
from atap.grasping.config import SingleViewConfig
from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, hand_collision, hand_min_height
from atap.grasping.points import as_points
from atap.grasping.ranking import on_affordance
from atap.grasping.section_geometry import (contact_alignment, cross_section_runs, grasp_coordinates,
                                           narrowest_share, orientation_set, principal_axes, top_down_set,
                                           table_clamped_depths)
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


class _Poses(NamedTuple):
    """Candidate hand poses, flattened over (seed, orientation, depth), G of them: approach a (G, 3),
    closing axis b (G, 3), q_head (G,), the seed's point index (G,), the fingertip-pad origin (G, 3),
    each pose's (seed, approach) group (G,) and depth slot (G,), and whether it is of the top-down
    family (G,)."""

    a: np.ndarray
    b: np.ndarray
    head: np.ndarray
    seed_of: np.ndarray
    origin: np.ndarray
    group: np.ndarray
    depth_slot: np.ndarray
    top: np.ndarray


def most_promising(live: np.ndarray, pre: np.ndarray, seed_of: np.ndarray, per_seed: int) -> np.ndarray:
    """The indices ``live`` (sorted) whose ``pre`` score (head-on + across the part) is among the
    ``per_seed`` best of their seed: only those go on to the collision tests."""
    if len(live) == 0:
        return live
    order = np.lexsort((-pre[live], seed_of[live]))
    srt = seed_of[live][order]
    rank = np.arange(len(order)) - np.searchsorted(srt, srt, side="left")
    return np.sort(live[order[rank < per_seed]])


def best_per_seed(s: np.ndarray, seed_of: np.ndarray, per_seed: int) -> np.ndarray:
    """Indices of the ``per_seed`` highest s (G,) of each seed, ordered by s descending (stable)."""
    keep, count = [], {}
    for o in np.lexsort((-s, seed_of)):             # per seed, best first
        c = count.get(int(seed_of[o]), 0)
        if c < per_seed:
            keep.append(o)
            count[int(seed_of[o])] = c + 1
    keep = np.array(keep, dtype=int)
    return keep[np.argsort(-s[keep], kind="stable")]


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

    def _n_focus(self, n_valid: int) -> int:
        """Focus seeds per round: ``focus_fraction`` of the seeds."""
        return int(round(self.config.focus_fraction * min(self.config.n_seeds, n_valid)))

    def _focus_region(self, P: np.ndarray, valid: np.ndarray, focus: np.ndarray | None) -> np.ndarray | None:
        """The seedable points (indices into P) within ``focus_radius`` of a focus point (F, 3); None without
        focus points (or with ``focus_fraction`` 0)."""
        cfg = self.config
        if focus is None or len(focus) == 0 or cfg.focus_fraction == 0:
            return None
        return valid[cKDTree(focus).query(P[valid], distance_upper_bound=cfg.focus_radius)[0] <= cfg.focus_radius]

    def _seeds(self, valid: np.ndarray, near: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
        """``n_seeds`` of the seedable points ``valid``: ``focus_fraction`` of them from ``near`` (the focus
        region, :meth:`_focus_region`; None without focus points), the rest from all."""
        cfg = self.config
        n = min(cfg.n_seeds, len(valid))
        if near is None:
            return np.sort(rng.choice(valid, size=n, replace=False))
        k = min(len(near), self._n_focus(len(valid)))
        chosen = rng.choice(near, size=k, replace=False) if k else near[:0]
        rest = np.setdiff1d(valid, chosen)
        extra = rng.choice(rest, size=min(n - k, len(rest)), replace=False) if n > k else rest[:0]
        return np.sort(np.concatenate([chosen, extra]))

    def generate_with_info(self, target_points, scene_points, rng, *, camera_positions=None, view_ids=None,
                           frames=None, focus_points=None, imagined_points=None
                           ) -> tuple[list[GraspCandidate], dict[str, Any]]:
        """Like :meth:`generate`, plus per-stage counts, timings and, when empty, ``reason``."""
        cfg = self.config
        t0 = time.perf_counter()
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed))")
        P, cams, vids, n_obs = self._target_cloud(target_points, camera_positions, view_ids, imagined_points)
        info: dict[str, Any] = {"generator": self.kind, "n_target_points": int(n_obs),
                                "n_imagined_points": int(len(P) - n_obs)}
        normals = estimate_normals(P, cfg.normal_radius, 30, cams, vids)
        valid = np.flatnonzero(np.linalg.norm(normals[:n_obs], axis=1) > 0.5)
        focus = None if focus_points is None else np.asarray(focus_points, float).reshape(-1, 3)
        near = self._focus_region(P, valid, focus)
        seeds = self._seeds(valid, near, rng)
        info["n_seeds"] = int(len(seeds))
        if len(seeds) == 0:
            info.update(n_grasps=0, t_total_s=time.perf_counter() - t0,
                        reason="no observed target point has a usable normal (degenerate cloud)")
            return [], info
        C = np.concatenate([P, self._scene_cloud(scene_points, P)]).astype(np.float32)
        info["n_collision_points"] = int(len(C))
        normals32 = normals.astype(np.float32)
        grasps = self._grasps_at(P, seeds, normals, normals32, C, frames, info, n_obs)
        rounds = 1
        while (near is not None and rounds < cfg.focus_rounds and len(near) and
               on_affordance(grasps, focus, cfg.focus_gate).sum() < cfg.focus_min_grasps):
            unused = np.setdiff1d(near, seeds)
            if len(unused) == 0:
                break
            more = np.sort(rng.choice(unused, size=min(len(unused), self._n_focus(len(valid))), replace=False))
            grasps += self._grasps_at(P, more, normals, normals32, C, frames, info, n_obs)
            seeds, rounds = np.union1d(seeds, more), rounds + 1
        grasps.sort(key=lambda g: -g.quality)
        info.update(n_seeds=int(len(seeds)), n_focus_rounds=rounds, n_grasps=len(grasps),
                    t_total_s=time.perf_counter() - t0)
        if grasps:
            info.pop("reason", None)
        return grasps, info

    def _grasps_at(self, P, seeds, normals, normals32, C, frames, info, n_obs) -> list[GraspCandidate]:
        """The grasps anchored at ``seeds`` (S,) of P (N, 3) (normals (N, 3), and as float32), up to ``max_per_seed`` each, against
        the collision points C (M, 3) float32. Adds this round's counts and times to ``info``; sets
        ``info["reason"]`` when none survives."""
        cfg, t1 = self.config, time.perf_counter()
        step: dict[str, Any] = {}
        poses = self._candidate_poses(P, seeds, normals[seeds], step)
        out = None if poses is None else self._evaluate(C, len(P), poses, frames, step, n_obs, normals32)
        step["t_evaluate_s"] = time.perf_counter() - t1
        if poses is None:
            step["reason"] = "every hand pose at the seeds goes below the table plane (part too low)"
        for k, v in step.items():
            info[k] = v if isinstance(v, str) else info.get(k, 0) + v
        if out is None:
            return []
        T, width, s, terms, contacts, g_seed = out
        return [GraspCandidate(T_base_grasp=T[o], width=float(width[o]), quality=float(np.clip(s[o], 0, 1)),
                               contacts=contacts[o],
                               info={"generator": self.kind, **{k: float(v[o]) for k, v in terms.items()},
                                     "seed": [round(float(c), 5) for c in P[g_seed[o]]]})
                for o in best_per_seed(s, g_seed, cfg.max_per_seed)]

    def _target_cloud(self, target_points, camera_positions, view_ids, imagined_points
                      ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, int]:
        """P (N, 3): the finite observed target points (voxelised), then the imagined ones; the camera
        positions (C, 3) and per-point view ids (N,) for normal orientation (None if not given); and
        n_obs, the number of observed rows."""
        cfg = self.config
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
        n_obs = len(P)
        if imagined_points is not None and len(imagined_points):
            Ig = as_points(imagined_points, "imagined_points")
            Ig = Ig[np.all(np.isfinite(Ig), axis=1)]
            if cfg.voxel_size > 0 and len(Ig):
                (Ig,) = voxel_downsample(Ig, cfg.voxel_size)
            P = np.concatenate([P, Ig])
            if vids is not None:          # an imagined point counts as seen from the nearest camera
                vids = np.concatenate([vids, np.argmin(np.linalg.norm(Ig[:, None] - cams[None], axis=2), axis=1)])
        return P, cams, vids, n_obs

    def _candidate_poses(self, P: np.ndarray, seeds: np.ndarray, seed_normals: np.ndarray,
                         info: dict[str, Any]) -> _Poses | None:
        """Every (seed, orientation, depth) pose whose hand clears the table with the narrowest opening
        (its lowest corner only drops as it widens); None when none does. seed_normals: (S, 3)."""
        cfg, hand = self.config, self.hand
        tangents = (principal_axes(P, P[seeds], cfg.local_frame_radius) if cfg.azimuth_frame == "local"
                    else None)
        A, B, head = orientation_set(seed_normals, cfg.tilt_deg, cfg.n_closing_angles, tangents)
        n_groups = A.shape[1] // cfg.n_closing_angles          # one group per approach direction
        og = np.arange(A.shape[1]) // cfg.n_closing_angles
        if cfg.n_top_down:
            At, Bt, ht = top_down_set(seed_normals, cfg.n_top_down)
            A, B, head = np.concatenate([A, At], 1), np.concatenate([B, Bt], 1), np.concatenate([head, ht], 1)
            og = np.concatenate([og, np.full(cfg.n_top_down, n_groups)])
            n_groups += 1
        O, D = A.shape[1], len(cfg.depths)
        group = np.repeat((np.arange(len(seeds))[:, None] * n_groups + og[None]).reshape(-1), D)
        top = np.repeat(np.tile(np.arange(O) >= O - cfg.n_top_down, len(seeds)), D)   # the family comes last
        a = np.repeat(A.reshape(-1, 3), D, axis=0)              # flattened over (seed, orientation, depth)
        b = np.repeat(B.reshape(-1, 3), D, axis=0)
        hd = np.repeat(head.reshape(-1), D)
        seed_of = np.repeat(seeds, O * D)
        depth = np.tile(np.asarray(cfg.depths, float), len(seeds) * O)
        origin = P[seed_of] + depth[:, None] * a
        info["n_tested"] = int(len(a))
        floor = cfg.table_height + cfg.table_margin
        z_low = hand_min_height(grasp_frames(origin, b, a), np.full(len(a), cfg.min_section + cfg.width_margin),
                                hand, cfg.approach_clearance)
        if cfg.table_depth_clamp:
            depth, z_low = table_clamped_depths(depth, z_low, a[:, 2], floor, min(cfg.depths), D)
            origin = P[seed_of] + depth[:, None] * a
        up = z_low >= floor
        info["n_table_pre_rejected"] = int((~up).sum())
        if not up.any():
            return None
        return _Poses(a[up], b[up], hd[up], seed_of[up], origin[up], group[up], np.flatnonzero(up) % D, top[up])

    def _scene_cloud(self, scene_points: np.ndarray | None, P: np.ndarray) -> np.ndarray:
        """(M, 3) the finite scene points near the target's box and above the table, voxelised."""
        cfg = self.config
        S = np.zeros((0, 3)) if scene_points is None else as_points(scene_points, "scene_points")
        S = S[np.all(np.isfinite(S), axis=1)]
        lo_b, hi_b = P.min(0) - cfg.scene_crop_radius, P.max(0) + cfg.scene_crop_radius
        S = S[np.all((S >= lo_b) & (S <= hi_b), axis=1) & (S[:, 2] >= cfg.table_height + cfg.table_point_tolerance)]
        if cfg.collision_voxel_size > 0 and len(S):
            (S,) = voxel_downsample(S, cfg.collision_voxel_size)
        return S

    def _evaluate(self, C, nt, poses: _Poses, frames, info, n_obs, normals):
        """Cross-section, collision, table and free-space tests of every pose, then s; None when no
        pose survives (``info["reason"]`` says why). C: (M, 3) float32 collision points, the nt target
        points first (of them the n_obs observed first); normals: (nt, 3)."""
        cfg = self.config
        a, b, head, seed_of = poses.a, poses.b, poses.head, poses.seed_of
        t0 = time.perf_counter()
        R = np.stack([np.cross(b, a), b, a], axis=2).astype(np.float32)            # (G, 3, 3): columns x, y, z
        o_loc = np.einsum("gk,gkj->gj", poses.origin.astype(np.float32), R)         # origin in grasp axes
        stats = dict(no_section=0, too_wide=0, collision=0)
        sec_ok, sec_lo, sec_hi = self._cross_sections(C[:nt], R, o_loc, stats)
        info["t_section_s"] = time.perf_counter() - t0
        # q_narrow from the part's geometry: every cut with a section, before any collision test
        live = np.flatnonzero(sec_ok)
        q_narrow = np.zeros(len(a))
        q_narrow[live] = narrowest_share(sec_hi[live] - sec_lo[live], poses.group[live], poses.depth_slot[live])
        top = poses.top[live]
        live = np.sort(np.concatenate([
            most_promising(live[~top], head + q_narrow, seed_of, cfg.collision_checks_per_seed),
            most_promising(live[top], q_narrow, seed_of, cfg.top_down_checks_per_seed)]))
        g = self._collision_free(C, nt, R, o_loc, live, sec_lo, sec_hi, b, normals, n_obs, stats)
        info.update({f"n_{k}_rejected": v for k, v in stats.items()}, t_collision_s=time.perf_counter() - t0)
        if g is None:
            info["reason"] = ("no seed has a cross-section the hand can close on without touching observed points "
                              "(part too wide, or clutter around it)")
            return None
        g["T"] = grasp_frames(poses.origin[g["gsel"]] + g.pop("shift")[:, None] * b[g["gsel"]], b[g["gsel"]],
                              a[g["gsel"]])
        above = (hand_min_height(g["T"], g["width"], self.hand, cfg.approach_clearance)
                 >= cfg.table_height + cfg.table_margin)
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
        s, terms = self._quality(g, head[g["gsel"]], q_narrow[g["gsel"]])
        return g["T"], g["width"], s, terms, g["contacts"], seed_of[g["gsel"]]

    def _cross_sections(self, Pt: np.ndarray, R: np.ndarray, o_loc: np.ndarray, stats: dict[str, int]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pose (G,): ok (a cross-section the hand can close on), and its bounds lo, hi (m) along the
        closing axis, from the target points Pt (nt, 3) in the finger slab (batched GEMMs)."""
        cfg, hand = self.config, self.hand
        fw, reach, tip = hand.finger_width / 2, hand.contact_depth, hand.tip_extension
        half = cfg.max_opening / 2 + cfg.bin_size
        G = len(R)
        sec_ok, sec_lo, sec_hi = np.zeros(G, bool), np.zeros(G), np.zeros(G)
        step = max(1, cfg.chunk_elements // max(len(Pt), 1))
        for s0 in range(0, G, step):
            g = np.arange(s0, min(G, s0 + step))
            x, y, z = grasp_coordinates(Pt, R[g], o_loc[g])                        # (nt, g) each
            slab = (np.abs(x) <= fw) & (z >= -reach) & (z <= tip)
            lo, hi, ok = cross_section_runs(y, slab, cfg.bin_size, cfg.gap, half)
            sec = hi - lo
            stats["no_section"] += int((~ok).sum())
            wide = ok & (sec + cfg.width_margin > cfg.max_opening)
            stats["too_wide"] += int(wide.sum())
            sec_ok[g], sec_lo[g], sec_hi[g] = ok & ~wide & (sec >= cfg.min_section), lo, hi
        return sec_ok, sec_lo, sec_hi

    def _collision_free(self, C, nt, R, o_loc, live, sec_lo, sec_hi, b, normals, n_obs, stats
                        ) -> dict[str, np.ndarray] | None:
        """The poses ``live`` whose fingers, palm and approach sweep hold no point of C (M, 3), with
        per grasp: gsel (pose index), shift (the section's centre along b), width, contacts (2, 3) (the
        run's extreme target points), nsup (target points in the run), ovl (their extent along the
        approach), imag (contacts on imagined points) and anti (q_antipodal). None when none is free."""
        cfg, hand = self.config, self.hand
        fw, reach, tip = hand.finger_width / 2, hand.contact_depth, hand.tip_extension
        res = {k: [] for k in ("gsel", "shift", "width", "nsup", "ovl", "c1", "c2", "imag", "anti")}
        step = max(1, cfg.chunk_elements // max(len(C), 1))
        for s0 in range(0, len(live), step):
            g = live[s0:s0 + step]
            x, y, z = grasp_coordinates(C, R[g], o_loc[g])                         # (M, g) each
            lo, hi = sec_lo[g], sec_hi[g]
            yc = 0.5 * (lo + hi)
            w = hi - lo + cfg.width_margin
            finger, palm = hand_collision(x, y - yc, z, w / 2, hand, cfg.collision_padding, cfg.approach_clearance,
                                          cfg.width_margin / 2)
            ok = ~(finger | palm).any(axis=0)
            stats["collision"] += int((~ok).sum())
            sel = np.flatnonzero(ok)                    # the survivors' target points in their run: the contacts
            xt, yt, zt, lo, hi = x[:nt, sel], y[:nt, sel], z[:nt, sel], lo[sel], hi[sel]
            inrun = (np.abs(xt) <= fw) & (zt >= -reach) & (zt <= tip) & (yt >= lo - 1e-6) & (yt <= hi + 1e-6)
            yl = np.where(inrun, yt, np.inf).argmin(axis=0)
            yh = np.where(inrun, yt, -np.inf).argmax(axis=0)
            res["gsel"].append(g[sel]); res["shift"].append(yc[sel]); res["width"].append(w[sel])
            res["nsup"].append(inrun.sum(axis=0)); res["c1"].append(C[yl]); res["c2"].append(C[yh])
            res["ovl"].append(np.where(inrun, zt, -np.inf).max(axis=0) - np.where(inrun, zt, np.inf).min(axis=0))
            res["imag"].append((yl >= n_obs).astype(int) + (yh >= n_obs))
            res["anti"].append(contact_alignment(yt, inrun, lo, hi, normals, b[g[sel]], cfg.contact_band))
        if sum(len(v) for v in res["gsel"]) == 0:
            return None
        out = {k: np.concatenate(v) for k, v in res.items()}
        out["ovl"] = np.where(out["nsup"] > 0, out["ovl"], 0.0)           # no point in the run: no overlap
        out["contacts"] = np.stack([out.pop("c1"), out.pop("c2")], axis=1).astype(float)
        return out

    def _quality(self, g: dict[str, np.ndarray], q_head: np.ndarray, q_narrow: np.ndarray
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """s (G,) and its terms (the module docstring) for the surviving grasps g."""
        cfg = self.config
        wk, ws, wa, wn, wp, wo = cfg.quality_weights
        q_sup = np.minimum(1.0, g["nsup"] / cfg.support_points_ref)
        q_overlap = np.minimum(1.0, g["ovl"] / cfg.overlap_ref)
        s = (wk * g["known"] + ws * q_sup + wa * q_head + wn * q_narrow + wp * g["anti"] + wo * q_overlap
             - cfg.imagined_contact_penalty * g["imag"])
        terms = {"q_known": g["known"], "q_support": q_sup, "q_head": q_head, "q_narrow": q_narrow,
                 "q_antipodal": g["anti"], "q_overlap": q_overlap, "n_support": g["nsup"].astype(float),
                 "overlap": g["ovl"].astype(float), "imagined_contacts": g["imag"].astype(float)}
        if self.success_model is not None:          # s := the learned p(success) of the same terms
            tilt, closing_z = pose_features(g["T"])
            terms["s_weighted"] = s
            s = self.success_model.predict(feature_matrix({**terms, "width": g["width"], "tilt_deg": tilt,
                                                           "closing_z": closing_z}))
        return s, terms

    def _known_free(self, T: np.ndarray, width: np.ndarray, frames) -> np.ndarray:
        """(G,) share of finger-box sample points (both fingers, 2 × 2 × 5 each) seen free in some frame:
        in the pad over the contact region, in the (recessed) base behind it."""
        hand = self.hand
        if not frames:
            return np.zeros(len(T))
        fx = np.array([-0.5, 0.5]) * hand.finger_width * 0.8
        fy = np.array([0.25, 0.75]) * hand.finger_thickness
        fz = np.linspace(-hand.finger_length * 0.9, hand.tip_extension * 0.5, 5)
        gx, gy, gz = np.meshgrid(fx, fy, fz, indexing="ij")
        behind = gz < -hand.contact_depth                                        # the base, not the pad
        gy = np.where(behind, hand.base_recess + gy / hand.finger_thickness * (hand.finger_base_thickness
                                                                             - hand.base_recess), gy)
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
