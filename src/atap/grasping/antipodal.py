"""Antipodal grasp sampler: the default, offline GraspGenerator (stand-in for AnyGrasp, Sec. IV.D).

Pipeline on the accumulated target cloud (base frame, metres):

1. voxel-downsample; estimate PCA normals with Open3D (``KDTreeSearchParamHybrid``) and orient them
   outward (:func:`orient_normals`);
2. sample first contacts p1 (rng); cast the ray p1 - t·n1 through the cloud: the first surface
   patch within ``cast_radius`` of the line, at min_contact_distance ≤ t ≤ max_opening - width_margin,
   gives the hit point q (the patch point closest to the line); the closing line from p1 runs along
   -n1 (``closing_axis="normal"``) or along the bisector of -n1 and q's normal (``"bisector"``, the
   default: it centres the line in both friction cones and halves the effect of one noisy normal),
   and p2 = that line's intersection with q's tangent plane (independent of the cloud's spacing);
3. friction cone: both |n_i · (p2 - p1)/|p2 - p1|| ≥ cos(atan μ) (normals are used unsigned, so a
   wrongly oriented normal cannot reject a good pair; inside-out pairs fail the collision test);
4. grasp centre = midpoint (at the frame origin for depth 0), closing axis y = (p2 - p1)/|·|,
   width = |p1 - p2| + width_margin; approaches z ⊥ y: the preferred approach (from above, blended
   toward the camera side when cameras are given) projected onto the plane ⊥ y, then rotated about y
   by ±k·step up to max_approach_angle (most preferred first);
5. reject poses whose hand boxes (:mod:`atap.grasping.gripper`) go below the table plane or contain
   target or scene points; keep up to ``max_grasps_per_pair`` approaches per pair.

Quality (the paper's s_AG slot), documented and in [0, 1]:
    s = w_f·q_fric + w_s·q_sup + w_w·q_width, (w_f, w_s, w_w) = ``quality_weights`` (0.6, 0.25, 0.15)
    q_fric  = clip((min(cos α1, cos α2) - cos θ_μ) / (1 - cos θ_μ), 0, 1), θ_μ = atan μ, α_i the
              angle between the contact line and normal n_i (1 = perfectly antipodal, 0 = cone edge)
    q_sup   = min(1, n_between / support_points_ref), n_between = target points between the pads
    q_width = clip((max_opening - width) / width_headroom_ref, 0, 1)  (opening headroom)
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from atap.errors import ConfigError, PerceptionError
from atap.geometry.sampling import voxel_downsample
from atap.grasping.config import AntipodalConfig
from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, hand_collision, hand_min_height
from atap.grasping.points import as_points, unit
from atap.grasping.types import GraspCandidate


def orient_normals(points: np.ndarray, normals: np.ndarray, camera_positions: np.ndarray | None = None,
                   view_ids: np.ndarray | None = None) -> np.ndarray:
    """Flip normals (N, 3) to point outward; returns a new (N, 3) array.

    * ``camera_positions`` (C, 3) and ``view_ids`` (N,): each normal faces the camera that observed
      its point (exact for a depth sensor: a visible surface faces its camera).
    * ``camera_positions`` only: each normal faces its nearest camera (right when each point was
      seen by the nearest of the views, typical for views spread around the target).
    * neither: each normal points away from the cloud centroid (right for convex parts; wrong for
      inner walls of cavities, whose pairs the unsigned friction test and the collision test cope with).
    """
    P = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float).copy()
    if camera_positions is not None:
        cams = np.asarray(camera_positions, dtype=float).reshape(-1, 3)
        if view_ids is not None:
            ref = cams[np.asarray(view_ids, dtype=int)]
        else:
            _, nearest = cKDTree(cams).query(P)
            ref = cams[nearest]
        outward = ref - P
    else:
        outward = P - P.mean(axis=0)
    flip = np.einsum("ij,ij->i", n, outward) < 0
    n[flip] *= -1.0
    return n


def estimate_normals(points: np.ndarray, radius: float | tuple[float, ...], max_nn: int,
                     camera_positions: np.ndarray | None = None, view_ids: np.ndarray | None = None) -> np.ndarray:
    """Unit PCA normals (N, 3) of points (N, 3) from Open3D hybrid KD-tree neighbourhoods, oriented by
    :func:`orient_normals`. Points with a degenerate neighbourhood get a zero normal.

    radius: one radius (Open3D ``estimate_normals`` with ``KDTreeSearchParamHybrid``) or several
    (multi-scale: Open3D ``estimate_covariances`` per radius; each point keeps the scale of lowest
    surface variation λ0 / (λ0 + λ1 + λ2), so thin tubes get the small scale and two-sheet walls the
    large one).
    """
    P = np.asarray(points, dtype=float)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    radii = tuple(np.atleast_1d(np.asarray(radius, dtype=float)))
    if len(radii) == 1:
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=float(radii[0]), max_nn=int(max_nn)))
        n = np.asarray(pcd.normals).copy()
    else:
        best_var = np.full(len(P), np.inf)
        n = np.zeros((len(P), 3))
        for r in radii:
            pcd.estimate_covariances(o3d.geometry.KDTreeSearchParamHybrid(radius=float(r), max_nn=int(max_nn)))
            w, v = np.linalg.eigh(np.asarray(pcd.covariances))      # ascending eigenvalues
            tot = w.sum(axis=1)
            var = np.where(tot > 1e-18, w[:, 0] / np.maximum(tot, 1e-18), np.inf)
            better = var < best_var
            best_var[better] = var[better]
            n[better] = v[better, :, 0]
    n, norm = unit(n)
    n[~(norm > 0.5)] = 0.0
    return orient_normals(P, n, camera_positions, view_ids)


def refine_opposite_contacts(p1: np.ndarray, d: np.ndarray, q: np.ndarray, n2: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Intersect the lines p1 + t·d with the tangent planes (q, n2) of the hit points.

    p1, d (unit), q, n2: (K, 3). Returns p2 (K, 3) on the line and t (K,) (nan where the plane is
    nearly parallel to the line, |d·n2| < 0.2). The contact line p2 - p1 is then exactly along d.
    """
    den = np.einsum("ij,ij->i", d, n2)
    num = np.einsum("ij,ij->i", q - p1, n2)
    ok = np.abs(den) >= 0.2
    t = np.where(ok, num / np.where(ok, den, 1.0), np.nan)
    return p1 + t[:, None] * d, t


def find_opposite_points(points: np.ndarray, normals: np.ndarray, contact_idx: np.ndarray, min_dist: float,
                         max_dist: float, cast_radius: float, chunk_elements: int = 2_000_000) -> np.ndarray:
    """Cast p1 - t·n1 from each contact through the cloud; return the opposite index j (K,), -1 if none.

    points, normals: (N, 3); contact_idx: (K,) indices of p1. A point q hits when its distance to
    the line is ≤ cast_radius and min_dist ≤ t ≤ max_dist (t = (q - p1)·(-n1)). The first surface
    patch (hits with t ≤ t_first + cast_radius) is taken and its point closest to the line returned.
    Dense and vectorised: K·N work in chunks of ``chunk_elements``.
    """
    P = np.asarray(points, dtype=float)
    idx = np.asarray(contact_idx, dtype=int)
    out = np.full(len(idx), -1, dtype=int)
    if len(idx) == 0 or len(P) == 0:
        return out
    Pc = (P - P.mean(axis=0)).astype(np.float32)                    # centred: float32 is then exact enough
    PcT = np.ascontiguousarray(Pc.T)
    sq = np.einsum("ij,ij->i", Pc, Pc)
    r2 = np.float32(cast_radius ** 2)
    step = max(1, chunk_elements // len(P))
    for s in range(0, len(idx), step):
        c = idx[s:s + step]
        p1, d = Pc[c], (-normals[c]).astype(np.float32)             # (k, 3)
        t = d @ PcT - np.einsum("ij,ij->i", p1, d)[:, None]          # (k, N) signed depth along the ray
        perp2 = sq[None, :] + sq[c][:, None] - 2.0 * (p1 @ PcT) - t * t
        hit = (t >= min_dist) & (t <= max_dist) & (perp2 <= r2)
        t_first = np.where(hit, t, np.inf).min(axis=1)               # (k,)
        patch = hit & (t <= t_first[:, None] + cast_radius)
        j = np.where(patch, perp2, np.inf).argmin(axis=1)
        out[s:s + step] = np.where(np.isfinite(t_first), j, -1)
    return out


def friction_cone_cosines(p1: np.ndarray, p2: np.ndarray, n1: np.ndarray, n2: np.ndarray) -> np.ndarray:
    """min(|cos α1|, |cos α2|) (K,): α_i = angle between the contact line p2 - p1 and normal n_i."""
    d, _ = unit(np.asarray(p2, float) - np.asarray(p1, float))
    c1 = np.abs(np.einsum("ij,ij->i", d, n1))
    c2 = np.abs(np.einsum("ij,ij->i", d, n2))
    return np.minimum(c1, c2)


def friction_cone_ok(p1: np.ndarray, p2: np.ndarray, n1: np.ndarray, n2: np.ndarray, mu: float) -> np.ndarray:
    """(K,) bool: both normals (unsigned) within the friction cone half-angle atan(μ) of the contact line."""
    return friction_cone_cosines(p1, p2, n1, n2) >= np.cos(np.arctan(mu)) - 1e-12


def approach_angle_sequence(step_deg: float, max_deg: float) -> np.ndarray:
    """Rotation angles (rad) about y, most preferred first: 0, +s, -s, +2s, -2s, ... within ±max."""
    out = [0.0]
    k = 1
    while k * step_deg <= max_deg + 1e-9:
        a = k * step_deg
        out.append(a)
        if a < 180.0 - 1e-9:
            out.append(-a)
        k += 1
    return np.deg2rad(np.array(out))


def base_approach_directions(y: np.ndarray, preferred: np.ndarray) -> np.ndarray:
    """(P, 3) unit approach z0 ⊥ y closest to the preferred directions (P, 3) (or (3,)).

    When y is within ~11.5° of the preferred direction, a deterministic perpendicular is used (the
    base axis least aligned with y, projected onto the plane ⊥ y).
    """
    y = np.asarray(y, float)
    pref = np.broadcast_to(np.asarray(preferred, float), y.shape)
    z0 = pref - np.einsum("ij,ij->i", pref, y)[:, None] * y
    z0, nz = unit(z0)
    bad = nz < 0.2
    if np.any(bad):
        e = np.eye(3)[np.argmin(np.abs(y[bad]), axis=1)]
        alt, _ = unit(e - np.einsum("ij,ij->i", e, y[bad])[:, None] * y[bad])
        z0[bad] = alt
    return z0


def grasp_frames(origins: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(P, 4, 4) right-handed grasp poses: columns x = y × z, y (closing), z (approach); origin (P, 3)."""
    P = len(origins)
    T = np.zeros((P, 4, 4))
    T[:, :3, 0] = np.cross(y, z)
    T[:, :3, 1] = y
    T[:, :3, 2] = z
    T[:, :3, 3] = origins
    T[:, 3, 3] = 1.0
    return T


def closing_directions(n1: np.ndarray, n2: np.ndarray, closing_axis: str) -> np.ndarray:
    """Unit closing lines d (K, 3) from p1 for normals n1, n2 (K, 3) of p1 and its hit point q: -n1
    (``"normal"``) or the bisector of -n1 and n2 flipped to face -n1 (``"bisector"``; -n1 where they cancel)."""
    ray = -n1
    if closing_axis == "bisector":
        n2s = n2 * np.where(np.einsum("ij,ij->i", n2, ray) < 0, -1.0, 1.0)[:, None]
        ray, nr = unit(ray + n2s)
        ray[nr < 1e-6] = -n1[nr < 1e-6]
    return ray


def grasp_quality(cmin: np.ndarray, n_support: np.ndarray, width: np.ndarray, cfg: AntipodalConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quality s and its terms q_fric, q_sup, q_width (each (G,), module docstring) from the friction
    cosines cmin, the support counts n_between and the widths (G,)."""
    cos_mu = float(np.cos(np.arctan(cfg.friction_coef)))
    wf, ws, ww = cfg.quality_weights
    q_fric = np.clip((cmin - cos_mu) / (1.0 - cos_mu), 0.0, 1.0)
    q_sup = np.minimum(1.0, n_support / cfg.support_points_ref)
    q_width = np.clip((cfg.max_opening - width) / cfg.width_headroom_ref, 0.0, 1.0)
    return np.clip(wf * q_fric + ws * q_sup + ww * q_width, 0.0, 1.0), q_fric, q_sup, q_width


class AntipodalGraspGenerator:
    """Antipodal parallel-jaw grasp sampler for the Panda hand (see the module docstring).

    Deterministic given ``rng`` (only the contact sampling draws from it).
    """

    kind = "antipodal"

    def __init__(self, config: AntipodalConfig | None = None, hand: PandaHandGeometry = PANDA_HAND) -> None:
        self.config = config if config is not None else AntipodalConfig()
        self.hand = hand

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (id + config) for results rows."""
        return {"kind": self.kind, "config": self.config.to_dict()}

    def _hand_test(self, ay: np.ndarray, u: np.ndarray, v: np.ndarray, ca: float, sa: float, depth: float,
                   width: np.ndarray, n_target: int) -> tuple[np.ndarray, np.ndarray]:
        """:func:`points_in_gripper` in pair coordinates (the boxes of :func:`hand_collision`).

        ay, u, v: (G, M) |y|, z0- and (y × z0)-coordinates of the collision points relative to each
        pair's midpoint; (ca, sa) = (cos θ, sin θ) of the approach rotation; width (G,).
        Returns collision-free (G,) bool and the number of the first ``n_target`` points in the closing region (G,).
        """
        cfg, g = self.config, self.hand
        pad = cfg.collision_padding
        x = np.abs(ca * v - sa * u)
        z = ca * u + sa * v + depth
        hw = (width / 2.0).astype(np.float32)[:, None]
        reach, tip = g.contact_depth, g.tip_extension
        finger, palm = hand_collision(x, ay, z, hw, g, pad, cfg.approach_clearance, cfg.width_margin / 2)
        free = ~(finger | palm).any(axis=1)
        xt, zt, ayt = x[:, :n_target], z[:, :n_target], ay[:, :n_target]
        closing = (xt <= g.finger_width / 2) & (ayt < hw) & (zt >= -reach) & (zt <= tip)
        return free, closing.sum(axis=1)

    def _checked_inputs(self, target_points: np.ndarray, rng: np.random.Generator, camera_positions: np.ndarray | None,
                        view_ids: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Validated inputs: the finite target points P (N, 3), cameras (C, 3) | None, view_ids (N,) | None."""
        cfg = self.config
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("rng must be a numpy.random.Generator (e.g. np.random.default_rng(seed))")
        P = as_points(target_points, "target_points")
        finite = np.all(np.isfinite(P), axis=1)
        vids = cams = None
        if camera_positions is not None:
            cams = as_points(camera_positions, "camera_positions")
            if len(cams) == 0 or not np.all(np.isfinite(cams)):
                raise ConfigError("camera_positions must be a non-empty, finite (C, 3) array or None")
        if view_ids is not None:
            if cams is None:
                raise ConfigError("view_ids given without camera_positions; pass both or neither")
            vids = np.asarray(view_ids).reshape(-1)
            if len(vids) != len(P) or not np.issubdtype(vids.dtype, np.integer) \
                    or vids.min(initial=0) < 0 or vids.max(initial=0) >= len(cams):
                raise ConfigError(f"view_ids must be (N,) ints in [0, {len(cams)}) matching target_points")
        P = P[finite]
        if vids is not None:
            vids = vids[finite]
        if len(P) < cfg.min_target_points:
            raise PerceptionError(
                f"antipodal grasping needs >= {cfg.min_target_points} finite target points, got {len(P)}; "
                "observe the target from more views or lower AntipodalConfig.min_target_points")
        return P, cams, vids

    def _sample_contacts(self, P: np.ndarray, cams: np.ndarray | None, vids: np.ndarray | None,
                         rng: np.random.Generator, info: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step 1 and the draw of step 2: downsampled points (N', 3), their oriented normals (N', 3) and
        the sorted indices (K,) of the first contacts p1 (the only rng call)."""
        cfg = self.config
        if cfg.voxel_size > 0:
            if vids is not None:
                P, vids = voxel_downsample(P, cfg.voxel_size, vids)
            else:
                (P,) = voxel_downsample(P, cfg.voxel_size)
        info["n_downsampled"] = int(len(P))
        normals = estimate_normals(P, cfg.normal_radii, cfg.normal_max_nn, cams, vids)
        valid = np.flatnonzero(np.linalg.norm(normals, axis=1) > 0.5)
        k = min(cfg.n_contacts, len(valid))
        contacts = np.sort(rng.choice(valid, size=k, replace=False)) if k > 0 else valid[:0]
        info["n_contacts"] = int(k)
        return P, normals, contacts

    def _contact_pairs(self, P: np.ndarray, normals: np.ndarray, contacts: np.ndarray, info: dict[str, Any]
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Steps 2-3: ray cast, tangent-plane p2, opening range, friction cone, (i, j) / (j, i) dedup.
        Returns i1, i2 (K,) point indices of p1 and the hit point q, p2 (K, 3) and min |cos α_i| (K,)."""
        cfg = self.config
        j = find_opposite_points(P, normals, contacts, cfg.min_contact_distance, cfg.max_contact_distance,
                                 cfg.cast_radius, cfg.chunk_elements)
        i1, i2 = contacts[j >= 0], j[j >= 0]
        i2_ok = np.linalg.norm(normals[i2], axis=1) > 0.5
        i1, i2 = i1[i2_ok], i2[i2_ok]
        info["n_hits"] = int(len(i1))
        ray = closing_directions(normals[i1], normals[i2], cfg.closing_axis)
        p2, t = refine_opposite_contacts(P[i1], ray, P[i2], normals[i2])
        in_range = np.isfinite(t) & (t >= cfg.min_contact_distance) & (t <= cfg.max_contact_distance)
        i1, i2, p2 = i1[in_range], i2[in_range], p2[in_range]
        cmin = friction_cone_cosines(P[i1], p2, normals[i1], normals[i2])
        fok = cmin >= float(np.cos(np.arctan(cfg.friction_coef))) - 1e-12
        i1, i2, cmin, p2 = i1[fok], i2[fok], cmin[fok], p2[fok]
        info["n_friction_ok"] = int(len(i1))
        # (i, j) and (j, i) are (nearly) the same physical grasp for the symmetric hand: keep one.
        key = np.stack([np.minimum(i1, i2), np.maximum(i1, i2)], axis=1)
        if len(key):
            _, first = np.unique(key, axis=0, return_index=True)
            first = np.sort(first)
            i1, i2, cmin, p2 = i1[first], i2[first], cmin[first], p2[first]
        info["n_pairs"] = int(len(i1))
        return i1, i2, p2, cmin

    def _preferred_approaches(self, mid: np.ndarray, cams: np.ndarray | None) -> np.ndarray:
        """Preferred approach (P, 3) per grasp centre mid (P, 3): ``preferred_approach``, blended toward
        the direction from the nearest camera when cameras are given."""
        cfg = self.config
        pref, _ = unit(np.asarray(cfg.preferred_approach, float))
        pref = np.broadcast_to(pref, mid.shape).copy()
        if cams is not None and cfg.camera_approach_weight > 0:
            _, nc = cKDTree(cams).query(mid)
            cam_dir, _ = unit(mid - cams[nc])
            blend, nb = unit(pref + cfg.camera_approach_weight * cam_dir)
            pref = np.where((nb > 1e-3)[:, None], blend, pref)
        return pref

    def _collision_points(self, P: np.ndarray, scene_points: np.ndarray | None) -> np.ndarray:
        """Collision set (M, 3): target points P (N, 3) first, then the finite scene points cropped to
        the target's box and above the table (the plane test handles the table), voxel-downsampled."""
        cfg = self.config
        if scene_points is None:
            return P
        S = as_points(scene_points, "scene_points")
        S = S[np.all(np.isfinite(S), axis=1)]
        lo, hi = P.min(0) - cfg.scene_crop_radius, P.max(0) + cfg.scene_crop_radius
        S = S[np.all((S >= lo) & (S <= hi), axis=1) & (S[:, 2] >= cfg.table_height + cfg.table_point_tolerance)]
        if cfg.collision_voxel_size > 0 and len(S):
            (S,) = voxel_downsample(S, cfg.collision_voxel_size)
        return np.concatenate([P, S], axis=0)

    def _pose_filter(self, T: np.ndarray, width: np.ndarray, coords: tuple[np.ndarray, ...], rows: np.ndarray,
                     ca: float, sa: float, depth: float, n_t: int, stats: dict[str, int]
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Step 5 for poses T (g, 4, 4), widths (g,): table plane, then hand boxes and support; rows (g,)
        pick the poses' pair coordinates from coords = (ay, u, v), each (G, M). Adds rejection counts
        to stats; returns the indices (k,) of the kept poses and their support counts n_between (k,)."""
        cfg = self.config
        stats["n_poses_tested"] += len(rows)
        tab = hand_min_height(T, width, self.hand, cfg.approach_clearance) >= cfg.table_height + cfg.table_margin
        stats["n_table_rejected"] += int((~tab).sum())
        keep = np.flatnonzero(tab)
        ay, u, v = (c[rows[keep]] for c in coords)
        free, sup = self._hand_test(ay, u, v, ca, sa, depth, width[keep], n_t)
        enough = sup >= cfg.min_support_points
        stats["n_collision_rejected"] += int((~free).sum())
        stats["n_support_rejected"] += int((free & ~enough).sum())
        good = free & enough
        return keep[good], sup[good]

    def _search_approaches(self, mid: np.ndarray, y: np.ndarray, z0: np.ndarray, width: np.ndarray,
                           C: np.ndarray, n_t: int, info: dict[str, Any]) -> list[np.ndarray]:
        """Steps 4-5: lazy search over approaches (most preferred first) and depths for pairs (centres mid,
        closing axes y, base approaches z0 (P, 3), widths (P,)) against C (M, 3), whose first n_t points are
        the target's. Pair coordinates (along y, z0, y × z0) are computed once per pair; a rotation θ about y
        and a depth d give x = cosθ v - sinθ u, z = cosθ u + sinθ v + d. Adds the rejection counts to info;
        returns per kept pose: pair index (G,), T (G, 4, 4), support count, approach angle (rad), depth."""
        cfg = self.config
        yz0 = np.cross(y, z0)
        angles = approach_angle_sequence(cfg.approach_step_deg, cfg.max_approach_angle_deg)
        count = np.zeros(len(mid), dtype=int)
        acc: list[list[np.ndarray]] = [[], [], [], [], []]
        stats = dict.fromkeys(("n_poses_tested", "n_table_rejected", "n_collision_rejected", "n_support_rejected"), 0)
        step = max(1, cfg.chunk_elements // max(len(C), 1))
        C32T = np.ascontiguousarray(C.T.astype(np.float32))
        for s0 in range(0, len(mid), step):
            ch = np.arange(s0, min(len(mid), s0 + step))
            ay, u, v = (a[ch].astype(np.float32) @ C32T          # (g, M) each, relative to the midpoints
                        - np.einsum("ij,ij->i", mid[ch], a[ch])[:, None].astype(np.float32) for a in (y, z0, yz0))
            coords = (np.abs(ay), u, v)
            for ang in angles:
                ca, sa = float(np.cos(ang)), float(np.sin(ang))
                for depth in cfg.grasp_depths:
                    rows = np.flatnonzero(count[ch] < cfg.max_grasps_per_pair)
                    if len(rows) == 0:
                        break
                    pi = ch[rows]
                    zz = ca * z0[pi] + sa * yz0[pi]
                    T = grasp_frames(mid[pi] - depth * zz, y[pi], zz)
                    keep, sup = self._pose_filter(T, width[pi], coords, rows, ca, sa, float(depth), n_t, stats)
                    for a, x in zip(acc, (pi[keep], T[keep], sup, np.full(len(keep), ang), np.full(len(keep), depth))):
                        a.append(x)
                    count[pi[keep]] += 1
        info.update(stats)
        return [np.concatenate(a) if a else np.zeros(0, int) for a in acc]

    def _candidates(self, pair: np.ndarray, Ts: np.ndarray, sup: np.ndarray, angs: np.ndarray, depths: np.ndarray,
                    p1: np.ndarray, p2: np.ndarray, width: np.ndarray, cmin: np.ndarray) -> list[GraspCandidate]:
        """GraspCandidates by quality s (descending, stable; at most ``max_grasps``) from the kept poses'
        pair, sup, angs, depths (G,), Ts (G, 4, 4) and the pairs' p1, p2 (P, 3), width, cmin (P,)."""
        s, q_fric, q_sup, q_width = grasp_quality(cmin[pair], sup, width[pair], self.config)
        order = np.argsort(-s, kind="stable")
        if self.config.max_grasps is not None:
            order = order[:self.config.max_grasps]
        out = []
        for o in order:
            pi = pair[o]
            out.append(GraspCandidate(
                T_base_grasp=Ts[o], width=float(width[pi]), quality=float(s[o]),
                contacts=np.stack([p1[pi], p2[pi]]),
                info={"generator": self.kind, "friction_cos": float(cmin[pi]), "q_friction": float(q_fric[o]),
                      "q_support": float(q_sup[o]), "q_width": float(q_width[o]), "n_support": int(sup[o]),
                      "approach_angle_deg": float(np.rad2deg(angs[o])), "depth": float(depths[o]), "pair": int(pi)}))
        return out

    def generate(self, target_points: np.ndarray, scene_points: np.ndarray | None, rng: np.random.Generator, *,
                 camera_positions: np.ndarray | None = None, view_ids: np.ndarray | None = None,
                 frames=None, focus_points=None) -> list[GraspCandidate]:
        """Grasps (base frame, sorted by quality s, descending) on target_points (N, 3).

        scene_points (M, 3) | None: other observed points (objects, table) for collision only.
        camera_positions (C, 3) / view_ids (N,): optional, for normal orientation and approach preference.
        frames / focus_points: accepted for the GraspGenerator protocol and not used (pairs need both faces).
        Returns [] when no pair survives; :meth:`generate_with_info` says at which stage.
        Raises PerceptionError when fewer than ``min_target_points`` finite points are given,
        InvalidObservationError for arrays that are not (N, 3), ConfigError for a bad rng / view_ids.
        """
        return self.generate_with_info(target_points, scene_points, rng, camera_positions=camera_positions,
                                       view_ids=view_ids)[0]

    def generate_with_info(self, target_points: np.ndarray, scene_points: np.ndarray | None,
                           rng: np.random.Generator, *, camera_positions: np.ndarray | None = None,
                           view_ids: np.ndarray | None = None, frames=None, focus_points=None
                           ) -> tuple[list[GraspCandidate], dict[str, Any]]:
        """Like :meth:`generate`, plus a dict of per-stage counts, timings and, when empty, ``reason``."""
        t0 = time.perf_counter()
        P, cams, vids = self._checked_inputs(target_points, rng, camera_positions, view_ids)
        info: dict[str, Any] = {"n_target_points": int(len(P))}
        P, normals, contacts = self._sample_contacts(P, cams, vids, rng, info)
        t1 = time.perf_counter()
        i1, i2, p2, cmin = self._contact_pairs(P, normals, contacts, info)
        t2 = time.perf_counter()
        info.update(t_normals_s=t1 - t0, t_pairs_s=t2 - t1)
        if len(i1) == 0:
            info.update(n_grasps=0, t_total_s=time.perf_counter() - t0,
                        reason="no antipodal contact pair within the opening and friction cone "
                               "(target too thin/wide for the hand, or normals too noisy)")
            return [], info
        p1 = P[i1]
        y, dist = unit(p2 - p1)
        mid = 0.5 * (p1 + p2)
        width = dist + self.config.width_margin
        z0 = base_approach_directions(y, self._preferred_approaches(mid, cams))
        C = self._collision_points(P, scene_points)
        info["n_collision_points"] = int(len(C))
        pair, Ts, sup, angs, depths = self._search_approaches(mid, y, z0, width, C, len(P), info)
        info["t_collision_s"] = time.perf_counter() - t2
        if len(pair) == 0:
            info.update(n_grasps=0, t_total_s=time.perf_counter() - t0,
                        reason="every antipodal pair's hand pose hits the table or observed points "
                               "(cluttered target or too few approach directions)")
            return [], info
        out = self._candidates(pair, Ts, sup, angs, depths, p1, p2, width, cmin)
        info["n_grasps"] = len(out)
        info["t_total_s"] = time.perf_counter() - t0
        return out, info
