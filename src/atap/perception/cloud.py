"""Observed target cloud P_obs (paper Eq. 1) and coarse occluder boxes B_t.

* :func:`backproject_target` – Eq. (1): masked depth → base-frame points.
* :class:`TargetCloud` – accumulates P_obs over views (voxel downsampled, per-point view ids).
* :func:`boxes_from_masks` – non-target masks → boxes B_i (one per mask).
* :class:`OccluderMap` – merges the boxes of the same object seen in several views.

Box convention: boxes are z-up. With ``oriented=True`` (default) a box is yaw-oriented by a PCA of
its points' xy coordinates (R = R_z(yaw), the box x axis along the major horizontal direction);
with ``oriented=False`` it is axis-aligned in the base frame. Faces sit at robust percentiles of
the points. With ``extend_to_table=True`` the bottom face is moved down to the support plane:
a camera sees the top and sides of clutter, and what lies below the seen part is occupied too.

The table/support plane is excluded by the mask provider; in addition target points below a
known table height (+ margin) are clipped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from atap.errors import EmptyMaskError, InvalidObservationError
from atap.geometry.camera import backproject
from atap.geometry.sampling import voxel_downsample
from atap.geometry.transforms import apply
from atap.observation import Observation
from atap.perception.config import CloudConfig
from atap.perception.frame_points import per_frame
from atap.perception.types import Box


def _check_mask(obs: Observation, mask: np.ndarray, what: str = "mask") -> np.ndarray:
    m = np.asarray(mask)
    if m.shape != obs.depth.shape:
        raise InvalidObservationError(
            f"{what} has shape {m.shape} but the depth image is {obs.depth.shape}; pass one (H, W) bool mask per frame")
    return m.astype(bool)


def _valid_depth(obs: Observation, max_depth: float) -> np.ndarray:
    d = np.asarray(obs.depth, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(d) & (d > 0) & (d <= max_depth), d, np.nan)


def backproject_target(obs: Observation, mask: np.ndarray, config: CloudConfig | None = None) -> np.ndarray:
    """Eq. (1): P_obs,t = {T_cam · K⁻¹ [u, v, 1]ᵀ D_t(u, v) | (u, v) ∈ M_t}.

    obs: one frame; mask: (H, W) bool target mask M_t. Invalid depth (NaN, ≤ 0, > max_depth) is
    dropped and, if ``config.table_height`` is set, points below table_height + table_margin.
    Returns (N, 3) base-frame points.
    Raises EmptyMaskError when the mask is empty or yields fewer than ``config.min_valid_pixels``
    (default 10) valid points.
    """
    cfg = config or CloudConfig()
    m = _check_mask(obs, mask, "target mask")
    if not m.any():
        raise EmptyMaskError("target mask is empty: the target is not visible in this frame; "
                             "check the segmentation/grounding or skip the frame")
    depth = _valid_depth(obs, cfg.max_depth)
    pc, _ = backproject(depth, np.asarray(obs.K, float), m)
    p = apply(np.asarray(obs.T_base_cam, float), pc)
    if cfg.table_height is not None and len(p):
        p = p[p[:, 2] >= cfg.table_height + cfg.table_margin]
    if len(p) < cfg.min_valid_pixels:
        raise EmptyMaskError(
            f"target mask has {int(m.sum())} pixels but only {len(p)} valid depth points above the table "
            f"(need >= {cfg.min_valid_pixels}); the target is too small, too far or its depth is invalid — "
            "move the camera closer or lower CloudConfig.min_valid_pixels")
    return p


class TargetCloud:
    """Accumulated observed target cloud P_obs over views, voxel downsampled.

    ``points`` (N, 3) base frame; ``view_ids`` (N,) int: index of the view that contributed the
    point (the first view to fill its voxel, so earlier views win; deterministic).
    """

    def __init__(self, config: CloudConfig | None = None) -> None:
        self.config = config or CloudConfig()
        self.points = np.zeros((0, 3))
        self.view_ids = np.zeros(0, dtype=int)
        self.n_views = 0

    def add(self, obs: Observation, mask: np.ndarray, view_id: int | None = None) -> int:
        """Back-project ``mask`` of ``obs`` (Eq. 1), merge it in and return its view id.

        view_id: the id to record (default: the number of views added so far).
        Raises EmptyMaskError (the cloud is left unchanged) when the mask gives too few points.
        """
        p = backproject_target(obs, mask, self.config)
        vid = self.n_views if view_id is None else int(view_id)
        pts = np.concatenate([self.points, p])
        ids = np.concatenate([self.view_ids, np.full(len(p), vid, dtype=int)])
        self.points, self.view_ids = voxel_downsample(pts, self.config.voxel_size, ids)
        self.n_views += 1
        return vid

    def __len__(self) -> int:
        return len(self.points)


def fit_box(points: np.ndarray, config: CloudConfig | None = None, label: str = "",
            table_height: float | None = None) -> Box:
    """Coarse z-up box of (N, 3) base-frame points (see the module docstring for the convention)."""
    cfg = config or CloudConfig()
    p = np.asarray(points, float)
    R = np.eye(3)
    if cfg.occluder_oriented and len(p) >= 3:
        xy = p[:, :2] - p[:, :2].mean(0)
        cov = xy.T @ xy / len(xy)
        evals, evecs = np.linalg.eigh(cov)
        major = evecs[:, 1]
        if evals[1] > 1.05 * evals[0] + 1e-12:  # a clear major direction; else keep axis-aligned
            yaw = np.arctan2(major[1], major[0])
            yaw = (yaw + np.pi / 2) % np.pi - np.pi / 2  # canonical: yaw in [-90°, 90°)
            c, s = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    local = p @ R  # coordinates in the box frame
    q = cfg.occluder_percentile
    lo = np.percentile(local, q, axis=0)
    hi = np.percentile(local, 100.0 - q, axis=0)
    th = cfg.table_height if table_height is None else table_height
    if cfg.occluder_extend_to_table and th is not None:
        lo[2] = min(lo[2], th)
    hi = np.maximum(hi, lo + 1e-3)  # a flat patch still gets a 1 mm thick box
    center_local = 0.5 * (lo + hi)
    return Box(center=R @ center_local, extent=hi - lo, R=R, label=label)


def _mask_points(obs: Observation, mask: np.ndarray, cfg: CloudConfig) -> np.ndarray:
    m = _check_mask(obs, mask, "non-target mask")
    pc, _ = backproject(_valid_depth(obs, cfg.max_depth), np.asarray(obs.K, float), m)
    return apply(np.asarray(obs.T_base_cam, float), pc)


def occluder_observations(obs: Observation, masks: Sequence[np.ndarray], config: CloudConfig | None = None,
                          labels: Sequence[str] | None = None) -> list[tuple[np.ndarray, Box]]:
    """(points (N, 3), box B_i) of each non-target mask (H, W) bool of one frame, in mask order.

    Masks with fewer than ``occluder_min_pixels`` valid depth pixels are skipped (nothing usable
    was seen of that object). Unlabelled masks are named "other_<mask index>".
    """
    cfg = config or CloudConfig()
    out = []
    for i, m in enumerate(masks):
        p = _mask_points(obs, m, cfg)
        if len(p) < cfg.occluder_min_pixels:
            continue
        out.append((p, fit_box(p, cfg, label=(labels[i] if labels is not None and i < len(labels) else f"other_{i}"))))
    return out


def boxes_from_masks(obs: Observation, masks: Sequence[np.ndarray], config: CloudConfig | None = None,
                     labels: Sequence[str] | None = None) -> list[Box]:
    """B_t of one frame: one coarse box per non-target mask (:func:`occluder_observations`)."""
    return [box for _, box in occluder_observations(obs, masks, config, labels)]


def _box_corners_xy(b: Box, inflate: float) -> np.ndarray:
    h = 0.5 * np.asarray(b.extent)[:2] + inflate
    c = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * h
    return c @ np.asarray(b.R)[:2, :2].T + np.asarray(b.center)[:2]


def boxes_overlap(a: Box, b: Box, gap: float = 0.0) -> bool:
    """True when z-up boxes ``a`` and ``b`` inflated by ``gap`` intersect (separating-axis test)."""
    za = (a.center[2] - a.extent[2] / 2 - gap, a.center[2] + a.extent[2] / 2 + gap)
    zb = (b.center[2] - b.extent[2] / 2 - gap, b.center[2] + b.extent[2] / 2 + gap)
    if za[1] < zb[0] or zb[1] < za[0]:
        return False
    ca, cb = _box_corners_xy(a, gap), _box_corners_xy(b, gap)
    axes = np.concatenate([np.asarray(a.R)[:2, :2].T, np.asarray(b.R)[:2, :2].T])  # (4, 2) edge normals
    pa, pb = ca @ axes.T, cb @ axes.T  # (4 corners, 4 axes)
    return bool(np.all((pa.max(0) >= pb.min(0)) & (pb.max(0) >= pa.min(0))))


class OccluderMap:
    """Occluder boxes B_t accumulated over views.

    Each occluder keeps its (voxel-downsampled) base-frame points. A new frame's mask points are
    merged into every stored occluder whose box overlaps the new box (inflated by
    ``occluder_merge_gap``); if several overlap they are fused into one (an object seen in pieces).
    The box is refit on the pooled points, so a union of views grows the box to what all views saw.
    """

    def __init__(self, config: CloudConfig | None = None) -> None:
        self.config = config or CloudConfig()
        self._points: list[np.ndarray] = []
        self._labels: list[str] = []
        self.boxes: list[Box] = []

    def add(self, obs: Observation, masks: Sequence[np.ndarray], labels: Sequence[str] | None = None) -> None:
        """Merge the non-target masks (H, W) bool of one frame."""
        cfg = self.config
        for p, new in occluder_observations(obs, masks, cfg, labels):      # the frame's boxes (boxes_from_masks)
            label = new.label
            hit = [j for j, b in enumerate(self.boxes) if boxes_overlap(b, new, cfg.occluder_merge_gap)]
            if hit:
                pts = np.concatenate([p] + [self._points[j] for j in hit])
                label = self._labels[hit[0]]
                for j in sorted(hit, reverse=True):
                    del self._points[j], self._labels[j], self.boxes[j]
            else:
                pts = p
            (pts,) = voxel_downsample(pts, cfg.voxel_size * 2.0)
            self._points.append(pts)
            self._labels.append(label)
            self.boxes.append(fit_box(pts, cfg, label))

    def __len__(self) -> int:
        return len(self.boxes)


class FreeSpace:
    """Observed free space of a set of frames, for ghost-point tests.

    A base-frame point is a free-space conflict when, in some frame, it projects inside the image
    onto valid measured depth D and lies in front of it by more than ``margin``: z < D − margin
    (the camera saw through it). D is the minimum depth over a ``window`` × ``window`` pixel
    neighbourhood (invalid pixels count as unknown and block the test), so points next to depth
    edges are not flagged.
    """

    def __init__(self, frames: Sequence[Observation], window: int = 3, max_depth: float = 3.0) -> None:
        from scipy.ndimage import minimum_filter

        def seen_depth(obs):
            d = _valid_depth(obs, max_depth)
            d = np.where(np.isnan(d), -np.inf, d)  # unknown: never "seen through"
            return (minimum_filter(d, size=window, mode="nearest") if window > 1 else d,)

        self._frames = []
        for obs in frames:
            d = per_frame(obs, ("free_space", window, max_depth), lambda: seen_depth(obs))[0]
            T = np.asarray(obs.T_base_cam, float)
            R, t = T[:3, :3], T[:3, 3]
            self._frames.append((np.asarray(obs.K, float), R.T, -R.T @ t, d))

    def __len__(self) -> int:
        return len(self._frames)

    def conflict(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(N,) bool: free-space conflict in at least one frame. points: (N, 3) or (M, N, 3) base frame."""
        p = np.asarray(points, float)
        out = np.zeros(p.shape[:-1], dtype=bool)
        for K, Rcb, tcb, dmin in self._frames:
            h, w = dmin.shape
            pc = p @ Rcb.T + tcb
            z = pc[..., 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.floor(K[0, 0] * pc[..., 0] / z + K[0, 2])
                v = np.floor(K[1, 1] * pc[..., 1] / z + K[1, 2])
            inside = (z > 1e-6) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
            ui = np.where(inside, u, 0).astype(np.int64)
            vi = np.where(inside, v, 0).astype(np.int64)
            D = dmin[vi, ui]
            out |= inside & (z < D - margin)
        return out
