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
