"""The simulator's own GT grasp proposals on a target's GT collision pieces (evaluation only).

Independent of the method's grasp code (atap.grasping): tuning the method cannot move which scenes
exist. Exact geometry replaces the method's sampling on clouds:

1. contacts: stratified samples on the outer surface of the affordance parts' convex collision
   pieces (what the physics touches), each with its piece's face normal n1; rays from them along
   -n1 and tilts of it by ``tilt_deg`` are traced through the union of the target's convex pieces
   (exact slab intersection); where a ray leaves the solid is the second contact, with the normal
   n2 of the face it leaves through. A pair is antipodal when both normals lie within
   ``cone_deg`` of the closing axis b, its width fits the hand and both contacts lie within
   ``contact_tol`` of the GT affordance points.
2. poses: the fingertip-pad centre at the pair's midpoint (and ``depths`` along the approach), the
   approach a ⊥ b at ``n_approach`` angles about b.
3. hand pre-filter: box fingers (opened as execution opens them), palm and the approach sweep back
   to the pre-grasp hold none of the samples on the collision pieces of the other bodies (4 mm) and
   of the target (dense), and stay above the table. The boxes are the pads, not the whole finger
   hull: a loose, cheap filter; the simulator's exact check (:mod:`atap.sim.gt_grasps`) judges.
4. quality q = 0.4·q_cone + 0.35·q_top + 0.25·q_centre: q_cone = worst normal alignment mapped to
   [0, 1] over the cone, q_top = how much the approach points down (-z, the arm's easiest
   reach), q_centre = exp(-d / 2 cm), d the centre's distance to the affordance's centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from atap.robot import PANDA_FINGER_LENGTH, PANDA_MAX_OPENING
from atap.sim.mesh_kernels import inside_convex, sample_surface
from atap.sim.model import ObjectModel


@dataclass(frozen=True)
class GTGraspParams:
    """Settings of the GT proposals (fixed: they define which scenes are solvable)."""

    n_contacts: int = 600
    """Surface samples on the affordance pieces (first contacts)."""
    tilt_deg: float = 12.0
    """Closing-axis tilts (deg) away from -n1, at 4 azimuths, besides -n1 itself."""
    cone_deg: float = 20.0
    """Friction-cone half angle (deg) both contact normals must lie in (GPD: 20°)."""
    contact_tol: float = 0.004
    """Both contacts within this (m) of a GT affordance point."""
    min_width: float = 0.003
    """Narrowest closing distance (m)."""
    n_approach: int = 12
    """Approach directions ⊥ the closing axis, evenly over 360°."""
    depths: tuple[float, ...] = (0.0, -0.008)
    """Fingertip-pad centre offsets (m) along the approach from the contacts' midpoint."""
    finger_width: float = 0.020
    """The sim Panda finger's extent across the pad (x) over its last 1.5 cm (m)."""
    finger_thickness: float = 0.012
    """Finger extent along the closing axis outside the opening (m): the pad's 1.2 cm; the sim finger's
    hull reaches further out toward its base, which the simulator check judges."""
    finger_length: float = PANDA_FINGER_LENGTH
    """Finger extent behind the pad centre along -approach (m)."""
    tip_extension: float = 0.010
    """Finger extent in front of the pad centre (m)."""
    palm_extent: tuple[float, float, float] = (0.06, 0.20, 0.06)
    """Hand body (x, y, z) extent behind the fingers (m)."""


GT_PARAMS = GTGraspParams()


@dataclass(frozen=True)
class GTGrasp:
    """A GT-planned grasp. T_base_grasp (4, 4) in the atap.robot convention (+z approach, +y
    closing); width: contact distance (m); contacts (2, 3) world; quality in [0, 1]."""

    T_base_grasp: np.ndarray
    width: float
    contacts: np.ndarray
    quality: float

    @property
    def center(self) -> np.ndarray:
        return self.T_base_grasp[:3, 3]

    @property
    def approach(self) -> np.ndarray:
        return self.T_base_grasp[:3, 2]


def _planes(pieces: list[trimesh.Trimesh]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per convex piece: outward face normals (F, 3) and plane offsets (F,)."""
    return [(p.face_normals, np.einsum("ij,ij->i", p.face_normals, p.triangles[:, 0])) for p in pieces]


def exit_points(origins: np.ndarray, dirs: np.ndarray, pieces: list[trimesh.Trimesh]
                ) -> tuple[np.ndarray, np.ndarray]:
    """Where rays (origins (R, 3) inside the solid, unit dirs (R, 3)) leave the union of the convex
    pieces: distance t (R,) (NaN when an origin is in no piece) and the exit face normal (R, 3)."""
    R = len(origins)
    t_in, t_out, n_out = [], [], []
    for N, D in _planes(pieces):
        num = D[None, :] - origins @ N.T                         # (R, F) >= 0 inside each plane
        den = dirs @ N.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        lo = np.where(den < 0, t, -np.inf).max(axis=1)
        hi_all = np.where(den > 0, t, np.inf)
        k = hi_all.argmin(axis=1)
        hi = hi_all[np.arange(R), k]
        empty = np.any((den == 0) & (num < 0), axis=1) | (lo > hi)
        t_in.append(np.where(empty, np.inf, lo))
        t_out.append(np.where(empty, -np.inf, hi))
        n_out.append(N[k])
    t_in, t_out, n_out = np.array(t_in), np.array(t_out), np.array(n_out)   # (P, R), (P, R, 3)
    end = np.where((t_in <= 0) & (t_out > 0), t_out, -np.inf).max(axis=0)
    for _ in range(len(pieces)):                                  # merge overlapping pieces
        nxt = np.where((t_in <= end + 1e-6) & (t_out > end), t_out, -np.inf).max(axis=0)
        grow = nxt > end
        if not grow.any():
            break
        end = np.where(grow, nxt, end)
    which = np.argmax(np.isclose(t_out, end[None, :]) & np.isfinite(end)[None, :], axis=0)
    normal = n_out[which, np.arange(R)]
    return np.where(np.isfinite(end), end, np.nan), normal


def _outer_samples(model: ObjectModel, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) points and (S, 3) outward normals on the affordance pieces' outer surface (object frame)."""
    aff = [c for p in model.parts if p.is_affordance for c in p.collision]
    every = [c for p in model.parts for c in p.collision]
    area = np.array([c.area for c in aff])
    counts = np.maximum(1, np.round(n * area / area.sum()).astype(int))
    pts, nrm = [], []
    for piece, k in zip(aff, counts):
        x = sample_surface(piece, int(k), rng)
        _, _, tri = trimesh.proximity.closest_point(piece, x)
        keep = ~inside_convex(x, [c for c in every if c is not piece], 0.0005)
        pts.append(x[keep])
        nrm.append(piece.face_normals[tri][keep])
    return np.concatenate(pts), np.concatenate(nrm)


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit axes (S, 3) ⊥ the unit vectors n (S, 3) and to each other."""
    e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(n, e)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _closing_dirs(n1: np.ndarray, tilt_deg: float) -> np.ndarray:
    """(S, 5, 3) closing axes: -n1 and 4 tilts of it by tilt_deg."""
    t1, t2 = _tangents(n1)
    th = np.deg2rad(tilt_deg)
    dirs = [-n1] + [-(np.cos(th) * n1 + np.sin(th) * (np.cos(p) * t1 + np.sin(p) * t2))
                    for p in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)]
    return np.stack(dirs, axis=1)


def antipodal_pairs(model: ObjectModel, aff_points_obj: np.ndarray, open_margin: float, seed: int,
                    params: GTGraspParams = GT_PARAMS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Antipodal contact pairs on the GT affordance (object frame): p1 (M, 3), p2 (M, 3), q_cone (M,)."""
    if not any(p.is_affordance for p in model.parts) or len(aff_points_obj) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    p, n1 = _outer_samples(model, params.n_contacts, np.random.default_rng(seed))
    B = _closing_dirs(n1, params.tilt_deg)                          # (S, 5, 3)
    S, K = B.shape[:2]
    P1 = np.repeat(p, K, axis=0)
    N1 = np.repeat(n1, K, axis=0)
    B = B.reshape(-1, 3)
    t, n2 = exit_points(P1 - 1e-5 * N1, B, [c for part in model.parts for c in part.collision])
    P2 = P1 + np.nan_to_num(t)[:, None] * B
    cos_lim = np.cos(np.deg2rad(params.cone_deg))
    align = np.minimum(np.einsum("ij,ij->i", -N1, B), np.einsum("ij,ij->i", n2, B))
    tree = cKDTree(aff_points_obj)
    ok = (np.isfinite(t) & (t >= params.min_width) & (t <= PANDA_MAX_OPENING - open_margin) & (align >= cos_lim)
          & (tree.query(P1)[0] <= params.contact_tol) & (tree.query(P2)[0] <= params.contact_tol))
    q_cone = (align[ok] - cos_lim) / (1.0 - cos_lim)
    return P1[ok], P2[ok], q_cone


def grasp_poses(p1: np.ndarray, p2: np.ndarray, params: GTGraspParams = GT_PARAMS
                ) -> tuple[np.ndarray, np.ndarray]:
    """(G, 4, 4) grasp frames (+z approach, +y closing = p1 -> p2) over the approach angles and
    depths, and (G,) the index of the contact pair each one grasps."""
    b = (p2 - p1) / np.linalg.norm(p2 - p1, axis=1, keepdims=True)
    u, v = _tangents(b)
    c = 0.5 * (p1 + p2)
    Ts, idx = [], []
    for th in np.arange(params.n_approach) * 2 * np.pi / params.n_approach:
        a = np.cos(th) * u + np.sin(th) * v
        for d in params.depths:
            T = np.tile(np.eye(4), (len(b), 1, 1))
            T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = np.cross(b, a), b, a
            T[:, :3, 3] = c + d * a
            Ts.append(T)
            idx.append(np.arange(len(b)))
    return np.concatenate(Ts), np.concatenate(idx)


def hand_collides(T: np.ndarray, opening: np.ndarray, points: np.ndarray, pregrasp_offset: float,
                  params: GTGraspParams = GT_PARAMS) -> np.ndarray:
    """(G,) bool: the hand boxes at grasp frames T (G, 4, 4), fingers opened to ``opening`` (G,) and
    swept back to the pre-grasp, hold a point (N, 3)."""
    g = params
    fx, L, tip, th = g.finger_width / 2, g.finger_length, g.tip_extension, g.finger_thickness
    px, py, pz = g.palm_extent[0] / 2, g.palm_extent[1] / 2, g.palm_extent[2]
    R, t = T[:, :3, :3], T[:, :3, 3]
    hit = np.zeros(len(T), bool)
    for c in np.array_split(np.arange(len(T)), max(1, len(T) // 32)):
        local = points[None] @ R[c] - t[c][:, None, :] @ R[c]             # (C, N, 3) grasp frames
        x, y, z = np.abs(local[..., 0]), np.abs(local[..., 1]), local[..., 2]     # (C, N)
        w = opening[c, None] / 2
        finger = (x < fx) & (y > w) & (y < w + th) & (z > -L - pregrasp_offset) & (z < tip)
        palm = (x < px) & (y < py) & (z > -L - pz - pregrasp_offset) & (z < -L)
        hit[c] = np.any(finger | palm, axis=1)
    return hit


def below_table(T: np.ndarray, opening: np.ndarray, table_z: float = 0.0, margin: float = 0.002,
                params: GTGraspParams = GT_PARAMS) -> np.ndarray:
    """(G,) bool: a corner of the fingers or the palm at the grasp frames T (G, 4, 4) lies within
    ``margin`` of the table plane or below it."""
    g = params
    fx, L, tip = g.finger_width / 2, g.finger_length, g.tip_extension
    fingers = np.broadcast_to(_box_corners(fx, 1.0, -L, tip), (len(T), 8, 3)).copy()
    fingers[:, :, 1] *= opening[:, None] / 2 + g.finger_thickness
    palm = _box_corners(g.palm_extent[0] / 2, g.palm_extent[1] / 2, -L - g.palm_extent[2], -L)
    corners = np.concatenate([fingers, np.broadcast_to(palm, (len(T), 8, 3))], axis=1)   # (G, 16, 3)
    z_world = T[:, 2:3, 3] + np.einsum("gk,gnk->gn", T[:, 2, :3], corners)
    return z_world.min(axis=1) < table_z + margin


def _box_corners(hx: float, hy: float, z0: float, z1: float) -> np.ndarray:
    """(8, 3) corners of the box |x| <= hx, |y| <= hy, z in [z0, z1]."""
    return np.stack(np.meshgrid([-hx, hx], [-hy, hy], [z0, z1], indexing="ij"), -1).reshape(-1, 3)


def quality(T: np.ndarray, q_cone: np.ndarray, aff_centroid: np.ndarray) -> np.ndarray:
    """(G,) q = 0.4·q_cone + 0.35·q_top + 0.25·q_centre (module docstring)."""
    q_top = np.clip(-T[:, 2, 2], 0.0, 1.0)
    q_centre = np.exp(-np.linalg.norm(T[:, :3, 3] - aff_centroid, axis=1) / 0.02)
    return 0.4 * q_cone + 0.35 * q_top + 0.25 * q_centre
