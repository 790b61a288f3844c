"""Multi-view depth-consistency verification: A^(k) = S^(k) ∪ U^(k) (paper Sec. IV.C)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from atap.geometry.camera import depth_residual as camera_depth_residual
from atap.observation import Observation
from atap.perception.types import Hypothesis
from atap.planning.config import PlanningInputError


def _as_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    p = np.asarray(points, float)
    if p.size == 0:
        return p.reshape(0, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PlanningInputError(f"{name} must be an (N, 3) array, got shape {p.shape}")
    return p


def depth_residual(points: np.ndarray, frame: Observation) -> np.ndarray:
    """(N,) z_proj − D(u, v) of each point's projection into ``frame``; NaN where the projection is
    not valid (behind the camera, outside the image, or D(u, v) not finite and > 0).

    points: (N, 3) base frame. < 0: the camera saw past the point (free space); > 0: occluded."""
    return camera_depth_residual(_as_points(points), frame.depth, frame.K, frame.T_base_cam)


def depth_consistent(points: np.ndarray, frame: Observation, eps_d: float) -> np.ndarray:
    """(N,) bool: point's valid projection into ``frame`` satisfies |z_proj − D(u, v)| <= ε_d.

    points: (N, 3) base frame. A projection is valid when in front of the camera, inside the image
    and the pixel's depth D(u, v) is finite and > 0 (NaN never verifies).
    """
    with np.errstate(invalid="ignore"):
        return np.abs(depth_residual(points, frame)) <= eps_d


def depth_evidence(points: np.ndarray, frames: Sequence[Observation], eps_d: float, name: str = "points"
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(verified, seen_through), (N,) bool each, from one projection of points (N, 3) per frame.

    verified: |z_proj − D(u, v)| <= ε_d in at least one frame; seen_through: z_proj < D − ε_d in at
    least one frame (the camera saw past the point, so no later view can verify it).
    """
    p = _as_points(points, name)
    verified, seen_through = np.zeros(len(p), bool), np.zeros(len(p), bool)
    for f in frames:
        r = depth_residual(p, f)
        with np.errstate(invalid="ignore"):
            verified |= np.abs(r) <= eps_d
            seen_through |= r < -eps_d
    return verified, seen_through


def verify_points(points: np.ndarray, frames: Sequence[Observation], eps_d: float) -> np.ndarray:
    """(N,) bool: verified in at least one acquired frame (∃ frame: |z_proj − D(u, v)| <= ε_d).

    points: (N, 3) base frame; frames: the frames acquired up to step t. Vectorised per frame.
    """
    return depth_evidence(points, frames, eps_d)[0]


def contradicted_points(points: np.ndarray, frames: Sequence[Observation], eps_d: float) -> np.ndarray:
    """(N,) bool: some frame saw through the point (z_proj < D − ε_d; see :func:`depth_evidence`)."""
    return depth_evidence(points, frames, eps_d)[1]


def partition_affordance(hypothesis: Hypothesis, frames: Sequence[Observation], eps_d: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(S, U) masks (|A^(k)|,) over ``hypothesis.affordance_points`` A^(k)_t.

    S^(k)_t: verified points; U^(k)_t = A^(k)_t \\ S^(k)_t.
    """
    S = depth_evidence(hypothesis.affordance_points, frames, eps_d, "hypothesis.affordance_points")[0]
    return S, ~S
