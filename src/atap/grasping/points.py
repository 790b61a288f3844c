"""Small array helpers shared by the grasp generators."""

from __future__ import annotations

import numpy as np

from atap.errors import InvalidObservationError


def as_points(a, name: str) -> np.ndarray:
    """``a`` as a float (N, 3) array of base-frame points; InvalidObservationError naming ``name`` otherwise."""
    P = np.asarray(a, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidObservationError(f"{name} must be an (N, 3) array of base-frame points (m), got shape "
                                      f"{P.shape}; reshape with .reshape(-1, 3)")
    return P


def unit(v: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(v / |v| (..., 3), |v| (...,)) over the last axis; zero vectors stay (near) zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps), n[..., 0]
