"""The robot-agnostic observation type that perception and planning consume.

Everything the planner may use is in :class:`Observation`. Simulator-only data (segmentation
image, object ids and their category labels) lives in :class:`SimExtras`, which the planner never
needs; only mask providers named ``sim`` read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atap.errors import InvalidObservationError


@dataclass(frozen=True)
class SimExtras:
    """Simulator-only side channel.

    segmentation: (H, W) int32 PyBullet body id per pixel (-1 = none).
    labels: body id -> category name ("mug", "box", "table", ...), as an open-vocabulary
        detector would name them. Contains no poses or meshes.
    """

    segmentation: np.ndarray
    labels: dict[int, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Observation:
    """One RGB-D frame.

    rgb: (H, W, 3) uint8.
    depth: (H, W) float32 metric depth along the optical axis in metres; invalid = NaN.
    K: (3, 3) float64 pinhole intrinsics (OpenCV convention).
    T_base_cam: (4, 4) float64 camera pose in the robot base frame (OpenCV camera axes).
    T_base_ee: (4, 4) float64 end-effector pose, or None when not known.
    sim: simulator-only extras, or None on real data.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    T_base_ee: np.ndarray | None = None
    sim: SimExtras | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the image."""
        return self.depth.shape  # type: ignore[return-value]

    def decimated(self, step: int) -> "Observation":
        """The frame at 1/``step`` resolution, as librealsense's decimation filter makes it: the depth of
        each step x step block is the median of its valid pixels (NaN when it has none), its colour the
        mean; K is scaled so block centres project exactly; ``sim``'s label image keeps each block's centre
        pixel. step <= 1: unchanged."""
        if step <= 1:
            return self
        h, w = (self.shape[0] // step) * step, (self.shape[1] // step) * step
        blocks = lambda a: a[:h, :w].reshape(h // step, step, w // step, step, *a.shape[2:])  # noqa: E731
        d = blocks(np.asarray(self.depth, np.float32)).transpose(0, 2, 1, 3).reshape(h // step, w // step, -1)
        depth = _nanmedian_last(d)
        rgb = _block_mean_rgb(np.asarray(self.rgb, np.uint8)[:h, :w], step)
        K = np.array(self.K, dtype=float)
        K[:2] /= step                    # block (u', v') covers u in [u' step, (u' + 1) step): its centre maps
        K[2] = [0.0, 0.0, 1.0]
        sim = None
        if self.sim is not None:
            c = step // 2
            seg = np.asarray(self.sim.segmentation)[c:h:step, c:w:step]
            sim = SimExtras(segmentation=np.ascontiguousarray(seg), labels=dict(self.sim.labels))
        return Observation(rgb=rgb, depth=depth, K=K, T_base_cam=self.T_base_cam, T_base_ee=self.T_base_ee, sim=sim)

    def validate(self) -> "Observation":
        """Check shapes, dtypes and finiteness; raise InvalidObservationError with a fix hint."""
        d = np.asarray(self.depth)
        if d.ndim != 2:
            raise InvalidObservationError(f"depth must be (H, W), got shape {d.shape}")
        h, w = d.shape
        rgb = np.asarray(self.rgb)
        if rgb.shape != (h, w, 3):
            raise InvalidObservationError(
                f"rgb must be (H, W, 3) = ({h}, {w}, 3) to match depth, got {rgb.shape}")
        K = np.asarray(self.K, dtype=float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InvalidObservationError(f"K must be a finite (3, 3) intrinsics matrix with fx, fy > 0, got {K}")
        for name in ("T_base_cam", "T_base_ee"):
            T = getattr(self, name)
            if T is None and name == "T_base_ee":
                continue
            T = np.asarray(T, dtype=float)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise InvalidObservationError(f"{name} must be a finite (4, 4) transform, got {T}")
            R = T[:3, :3]
            if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or abs(np.linalg.det(R) - 1) > 1e-4:
                raise InvalidObservationError(f"{name} rotation is not orthonormal; pass a rigid transform")
        if not np.any(np.isfinite(d) & (d > 0)):
            raise InvalidObservationError(
                "depth has no valid pixel (all NaN/inf/<=0); check the depth stream and its units (metres)")
        return self


def _block_mean_rgb(rgb: np.ndarray, step: int) -> np.ndarray:
    """(H, W, 3) uint8 -> (H / step, W / step, 3) uint8: each step x step block's mean, rounded half to even.
    Integer sums, rows then columns, on contiguous slices; the same values as a float mean over the blocks."""
    h, w = rgb.shape[0] // step, rgb.shape[1] // step
    acc_t = np.uint16 if 255 * step * step <= np.iinfo(np.uint16).max else np.uint32
    rows = rgb.reshape(h, step, w * step, 3)
    acc = rows[:, 0].astype(acc_t)
    for i in range(1, step):
        acc += rows[:, i]
    cols = acc.reshape(h, w, step, 3)
    total = cols[:, :, 0].copy()
    for j in range(1, step):
        total += cols[:, :, j]
    return np.round(total / (step * step)).astype(np.uint8)


def _nanmedian_last(d: np.ndarray) -> np.ndarray:
    """(..., k) float32 -> (...) float32: ``np.nanmedian`` over the last axis (the same values, NaN where a
    row has no valid entry), by one sort instead of numpy's per-row masked path."""
    s = np.sort(d, axis=-1)                      # NaNs sort last
    n = np.sum(~np.isnan(d), axis=-1)
    k = d.shape[-1]
    lo = np.take_along_axis(s, np.maximum((n - 1) // 2, 0)[..., None], -1)[..., 0]
    hi = np.take_along_axis(s, np.minimum(n // 2, k - 1)[..., None], -1)[..., 0]
    out = np.where(n % 2 == 1, lo, (lo + hi) / np.float32(2)).astype(np.float32)
    out[n == 0] = np.nan
    return out


def decimate_mask(mask: np.ndarray, step: int) -> np.ndarray:
    """(H, W) bool mask -> (H // step, W // step) bool: the blocks that :meth:`Observation.decimated`
    makes, True where at least half of a block's pixels are."""
    m = np.asarray(mask, bool)
    if step <= 1:
        return m
    h, w = (m.shape[0] // step) * step, (m.shape[1] // step) * step
    return m[:h, :w].reshape(h // step, step, w // step, step).mean(axis=(1, 3)) >= 0.5
