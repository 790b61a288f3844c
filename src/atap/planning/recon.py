"""``recon-nbv``: reconstruction-driven next-best-view (Breyer et al., IROS 2022, "Closed-loop
next-best-view planning for target-driven grasping"; reference implementation ethz-asl/active_grasp,
``NextBestView.ig_fn``), the paper's "Recon. NBV" baseline (Sec. V).

State: an Open3D TSDF (``o3d.pipelines.integration.UniformTSDFVolume``, 40³ voxels over a 0.3 m cube
centred at the target centroid, truncation 4 voxels as in VGN) integrated from the *full* depth of
every frame acquired so far (clutter surfaces stop rays too). It is rebuilt from the frames at
every planning step, so the planner is stateless between calls.

Information gain of a view v (active_grasp's IG): cast one ray per pixel of the image downsampled
by ``downsample`` (default 1/4: 90 × 60 rays for the 360 × 240 camera, see ReconConfig), restricted to the pixels
covered by the projection of the target box; march each ray through the grid in steps of
``step_voxels`` voxels; a ray stops when it crosses an observed surface (sign change from a
front-side to a rear-side TSDF value, ``tsdf · tsdf_prev < 0`` with ``tsdf_prev > −1``); the gain is
the number of distinct traversed voxels inside the target box whose value lies in (−1, 0), i.e.
observed *rear-side* voxels behind an observed surface (the occluded side of the target). The grid
values follow VGN's ``TSDFVolume.get_grid``: observed voxels with |tsdf| < 0.98 keep their tsdf,
all others (unobserved, or far in front of a surface) read −1.

View selection: utility u(v) = g(v) / Σ g − cost_weight · c(v) / Σ c over the feasible candidates,
as in active_grasp; with ``cost="unit"`` (active_grasp's ``cost_fn`` returns 1) the cost term is a
constant and v* = argmax g(v); ``cost="motion"`` uses ATAP's c_move instead (documented option).
Termination: max_v g(v) < ``min_gain`` (active_grasp's ``min_gain``: 10 voxels) → "low_gain",
t ≥ T → "budget", no feasible candidate → "no_feasible_view". Deviations from active_grasp: the
candidate set is ATAP's (|V| = 128 on the r = 0.5 m sphere, same feasibility checks and
visited-view removal) instead of 16 views on two rings; rays are clipped to the image (active_grasp
does not clip the box projection); rays start where they enter the cube and stop where they leave
the target box (no voxel outside either can count); the step is 1 voxel instead of √3 voxels (fewer
skipped voxels). The grasp then uses the same affordance prediction and grasp pipeline as ATAP on
the accumulated cloud (:class:`atap.planning.baselines.ReconNBVPlanner`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import open3d as o3d

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.observation import Observation
from atap.planning.config import PlanningInputError


@dataclass(frozen=True)
class ReconConfig(DictConfig):
    """Parameters of the volumetric information gain (defaults: active_grasp / VGN)."""

    length: float = 0.3
    """Edge (m) of the TSDF cube centred at the target centroid."""
    resolution: int = 40
    """Voxels per edge (40³ as in VGN / active_grasp)."""
    trunc_voxels: float = 4.0
    """TSDF truncation distance in voxels (VGN: 4 voxels = 3 cm)."""
    downsample: int = 4
    """Ray image = camera image downsampled by this factor (one ray per downsampled pixel). active_grasp
    uses 1/10 of a 640 × 480 image with f ≈ 540 px (≈ 54 rays per radian); our camera is 360 × 240
    with a 90° FoV (f = 180 px), so 1/4 (45 rays per radian) keeps a similar ray density — at 1/8 an
    8 cm object at 0.5 m is crossed by only ≈ 4 × 4 rays."""
    step_voxels: float = 1.0
    """Ray-marching step in voxels (active_grasp: √3 ≈ 1.73)."""
    min_gain: float = 10.0
    """Stop when the best feasible view's gain (voxels) is below this (active_grasp ``min_gain``)."""
    bbox_padding: float = 0.02
    """Target box = axis-aligned box of the observed target cloud grown by this (m) on every side
    (active_grasp uses the target's bounding box; ours comes from the observed points only)."""
    cost: str = "unit"
    """"unit" (active_grasp: every view costs 1, v* = argmax gain) or "motion" (ATAP's c_move)."""
    cost_weight: float = 1.0
    """Weight of the normalised cost in u(v) = g/Σg − cost_weight · c/Σc."""
    max_samples: int = 1_000_000
    """Ray samples evaluated per batch of views (bounds memory, not the result)."""

    def __post_init__(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ConfigError(f"ReconConfig: {msg}")

        need(self.length > 0 and math.isfinite(self.length), f"length must be > 0, got {self.length!r}")
        need(isinstance(self.resolution, int) and self.resolution >= 2, f"resolution must be an int >= 2, got {self.resolution!r}")
        need(self.trunc_voxels > 0, f"trunc_voxels must be > 0, got {self.trunc_voxels!r}")
        need(isinstance(self.downsample, int) and self.downsample >= 1, f"downsample must be an int >= 1, got {self.downsample!r}")
        need(self.step_voxels > 0, f"step_voxels must be > 0, got {self.step_voxels!r}")
        need(self.min_gain >= 0, f"min_gain must be >= 0, got {self.min_gain!r}")
        need(self.bbox_padding >= 0, f"bbox_padding must be >= 0, got {self.bbox_padding!r}")
        need(self.cost in ("unit", "motion"), f"cost must be 'unit' or 'motion', got {self.cost!r}")
        need(self.cost_weight >= 0, f"cost_weight must be >= 0, got {self.cost_weight!r}")
        need(self.max_samples >= 1000, f"max_samples must be >= 1000, got {self.max_samples!r}")

    @property
    def voxel_size(self) -> float:
        """Voxel edge (m): length / resolution (7.5 mm by default)."""
        return self.length / self.resolution


@dataclass(frozen=True)
class TSDFGrid:
    """A dense TSDF: tsdf (R, R, R) in [−1, 1] (truncated, normalised), weight (R, R, R) (0 = unobserved).

    Voxel (i, j, k) has centre origin + (i + ½, j + ½, k + ½) · voxel_size (base frame).
    """

    origin: np.ndarray
    voxel_size: float
    tsdf: np.ndarray
    weight: np.ndarray

    @property
    def resolution(self) -> int:
        return int(self.tsdf.shape[0])

    def vgn_grid(self) -> np.ndarray:
        """(R, R, R) grid as VGN's ``TSDFVolume.get_grid`` mapped to [−1, 1] by active_grasp:
        observed voxels with |tsdf| < 0.98 keep their value, every other voxel is −1."""
        keep = (self.weight > 0) & (self.tsdf < 0.98) & (self.tsdf >= -0.98)
        return np.where(keep, self.tsdf, -1.0)

    def centers(self) -> np.ndarray:
        """(R³, 3) voxel centres in index order (i, j, k) (C order)."""
        r = np.arange(self.resolution)
        ijk = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
        return self.origin + (ijk + 0.5) * self.voxel_size


def integrate_tsdf(frames: Sequence[Observation], center: np.ndarray, cfg: ReconConfig | None = None,
                   depth_trunc: float = 2.0) -> TSDFGrid:
    """Open3D UniformTSDFVolume of the cube of edge cfg.length centred at ``center`` (3,), fed with
    the full depth image (NaN → no measurement, beyond ``depth_trunc`` m ignored) of every frame."""
    cfg = ReconConfig() if cfg is None else cfg
    c = np.asarray(center, float).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise PlanningInputError(f"center must be a finite (3,) point, got {center!r}")
    origin = c - cfg.length / 2.0
    I = o3d.pipelines.integration
    vol = I.UniformTSDFVolume(float(cfg.length), int(cfg.resolution), float(cfg.trunc_voxels * cfg.voxel_size),
                              I.TSDFVolumeColorType.NoColor, origin.reshape(3, 1))
    for f in frames:
        depth = np.nan_to_num(np.asarray(f.depth, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        depth[depth < 0] = 0.0
        h, w = depth.shape
        color = np.zeros((h, w, 3), np.uint8)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(color), o3d.geometry.Image(np.ascontiguousarray(depth)), depth_scale=1.0,
            depth_trunc=float(depth_trunc), convert_rgb_to_intensity=False)
        K = np.asarray(f.K, float)
        # Open3D rounds projections to the nearest pixel index; our pixel i spans [i, i+1), so shift cx, cy by ½.
        intr = o3d.camera.PinholeCameraIntrinsic(w, h, K[0, 0], K[1, 1], K[0, 2] - 0.5, K[1, 2] - 0.5)
        vol.integrate(rgbd, intr, np.linalg.inv(np.asarray(f.T_base_cam, float)))
    a = np.asarray(vol.extract_volume_tsdf())              # (R³, 2): tsdf, weight; flat index i R² + j R + k
    r = cfg.resolution
    return TSDFGrid(origin=origin, voxel_size=cfg.voxel_size, tsdf=a[:, 0].reshape(r, r, r),
                    weight=a[:, 1].reshape(r, r, r))


def target_box(points: np.ndarray, padding: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned target box (min (3,), max (3,)) of the observed target cloud (N, 3) grown by ``padding``."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) == 0:
        raise PlanningInputError("the target box needs at least one observed target point")
    return p.min(axis=0) - padding, p.max(axis=0) + padding


def _ray_box(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: entry / exit distances (N,) of rays origin (3,) + t dirs (N, 3) with the AABB [lo, hi]
    (t_in > t_out when the ray misses)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - origin) * inv
        t1 = (hi - origin) * inv
    t0 = np.nan_to_num(t0, nan=-np.inf)
    t1 = np.nan_to_num(t1, nan=np.inf)
    t_in = np.max(np.minimum(t0, t1), axis=1)
    t_out = np.min(np.maximum(t0, t1), axis=1)
    return np.maximum(t_in, 0.0), t_out


def view_rays(T_base_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int], downsample: int,
              box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
    """Unit ray directions (N, 3) (base frame) through the centres of the downsampled pixels covered by
    the projection of the box [box_lo, box_hi], clipped to the image; (0, 3) when the box is not in front."""
    T = np.asarray(T_base_cam, float)
    K = np.asarray(K, float)
    h, w = shape
    corners = np.array([[x, y, z] for x in (box_lo[0], box_hi[0]) for y in (box_lo[1], box_hi[1])
                        for z in (box_lo[2], box_hi[2])])
    pc = (corners - T[:3, 3]) @ T[:3, :3]                  # camera frame
    if np.any(pc[:, 2] <= 1e-6):                            # box straddles the image plane: use the whole image
        u_lo, u_hi, v_lo, v_hi = 0, math.ceil(w / downsample), 0, math.ceil(h / downsample)
    else:
        u = (K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]) / downsample
        v = (K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]) / downsample
        u_lo, u_hi = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())), math.ceil(w / downsample))
        v_lo, v_hi = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())), math.ceil(h / downsample))
    if u_lo >= u_hi or v_lo >= v_hi:
        return np.zeros((0, 3))
    uu, vv = np.meshgrid(np.arange(u_lo, u_hi), np.arange(v_lo, v_hi), indexing="xy")
    x = ((uu.ravel() + 0.5) * downsample - K[0, 2]) / K[0, 0]
    y = ((vv.ravel() + 0.5) * downsample - K[1, 2]) / K[1, 1]
    d = np.stack([x, y, np.ones_like(x)], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d @ T[:3, :3].T


def information_gain(grid: TSDFGrid, T_base_cams: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                     box_lo: np.ndarray, box_hi: np.ndarray, cfg: ReconConfig | None = None) -> np.ndarray:
    """Breyer et al. / active_grasp IG for M views (M, 4, 4): (M,) int number of distinct rear-side
    voxels (grid value in (−1, 0)) inside the target box [box_lo, box_hi] traversed by the view's rays
    before they cross an observed surface. Vectorised over views × rays × samples (numpy)."""
    cfg = ReconConfig() if cfg is None else cfg
    T = np.asarray(T_base_cams, float).reshape(-1, 4, 4)
    G = grid.vgn_grid()
    R = grid.resolution
    vs = grid.voxel_size
    cube_lo, cube_hi = grid.origin, grid.origin + R * vs
    blo, bhi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    # active_grasp compares integer voxel indices against the box bounds in voxel units (strict)
    b_idx_lo, b_idx_hi = (blo - grid.origin) / vs, (bhi - grid.origin) / vs
    step = cfg.step_voxels * vs
    gains = np.zeros(len(T), dtype=int)

    # Per view: rays and their [t0, t1] inside cube ∩ (up to the exit of the target box).
    per_view = []
    for m in range(len(T)):
        d = view_rays(T[m], K, shape, cfg.downsample, blo, bhi)
        if len(d) == 0:
            per_view.append(None)
            continue
        o = T[m, :3, 3]
        t_in, t_out = _ray_box(o, d, cube_lo, cube_hi)
        _, tb_out = _ray_box(o, d, np.maximum(blo, cube_lo), np.minimum(bhi, cube_hi))
        t_end = np.minimum(t_out, tb_out)
        keep = t_end > t_in
        per_view.append((o, d[keep], t_in[keep], t_end[keep]))

    def run(batch: list[int]) -> None:
        origins, dirs, t0s, ns, owners = [], [], [], [], []
        for m in batch:
            o, d, t0, t1 = per_view[m]
            origins.append(np.broadcast_to(o, d.shape))
            dirs.append(d)
            t0s.append(t0)
            ns.append(np.floor((t1 - t0) / step).astype(int) + 1)
            owners.append(np.full(len(d), m))
        if not dirs:
            return
        O, D, T0, N, own = (np.concatenate(x) for x in (origins, dirs, t0s, ns, owners))
        S = int(N.max())
        k = np.arange(S)
        tk = T0[:, None] + k[None, :] * step                 # (Nr, S)
        valid = k[None, :] < N[:, None]
        P = O[:, None, :] + tk[..., None] * D[:, None, :]      # (Nr, S, 3)
        idx = np.floor((P - grid.origin) / vs).astype(np.int64)
        inside = valid & np.all((idx >= 0) & (idx < R), axis=2)
        idc = np.clip(idx, 0, R - 1)
        val = np.where(inside, G[idc[..., 0], idc[..., 1], idc[..., 2]], -1.0)
        # tsdf_prev: the previous in-grid sample's value (samples between t_in and t_end are contiguous)
        prev = np.concatenate([np.full((len(val), 1), -1.0), val[:, :-1]], axis=1)
        cross = inside & (val * prev < 0) & (prev > -1.0)
        first = np.where(cross.any(axis=1), np.argmax(cross, axis=1), S)
        before = k[None, :] < first[:, None]
        in_box = np.all((idx > b_idx_lo) & (idx < b_idx_hi), axis=2)
        count = inside & before & in_box & (val > -1.0) & (val < 0.0)
        r_i, s_i = np.nonzero(count)
        if len(r_i) == 0:
            return
        lin = idx[r_i, s_i] @ np.array([R * R, R, 1], dtype=np.int64)
        key = np.unique(own[r_i].astype(np.int64) * (R ** 3) + lin)
        np.add.at(gains, key // (R ** 3), 1)

    batch, n_samples = [], 0
    for m, pv in enumerate(per_view):
        if pv is None or len(pv[1]) == 0:
            continue
        est = int(np.sum(np.floor((pv[3] - pv[2]) / step) + 1))
        if batch and n_samples + est > cfg.max_samples:
            run(batch)
            batch, n_samples = [], 0
        batch.append(m)
        n_samples += est
    if batch:
        run(batch)
    return gains


def view_utility(gains: np.ndarray, costs: np.ndarray, cost_weight: float) -> np.ndarray:
    """active_grasp's utility u(v) = g(v) / Σ g − cost_weight · c(v) / Σ c: (M,) (0 / 0 terms read 0)."""
    g = np.asarray(gains, float)
    c = np.asarray(costs, float)
    gs, cs = g.sum(), c.sum()
    return (g / gs if gs > 0 else np.zeros_like(g)) - cost_weight * (c / cs if cs > 0 else np.zeros_like(c))

