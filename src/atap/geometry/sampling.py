"""Point sampling kernels."""

from __future__ import annotations

import numpy as np


def fibonacci_hemisphere(n: int, min_elevation_rad: float = 0.0) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the cap with elevation >= min_elevation_rad (z up)."""
    zmin = np.sin(min_elevation_rad)
    i = np.arange(n) + 0.5
    z = 1.0 - (1.0 - zmin) * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) int64: one key per voxel of edge ``voxel`` holding each point (N, 3), row-major over the
    occupied box (equal keys = same voxel)."""
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    return (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]


def voxel_downsample(points: np.ndarray, voxel: float, *extra: np.ndarray) -> tuple[np.ndarray, ...]:
    """Keep one point per voxel of edge ``voxel`` (the first seen, deterministic).

    points: (N, 3). extra: arrays of length N carried along. Returns (points', *extra').
    """
    if len(points) == 0:
        return (points, *extra)
    _, idx = np.unique(voxel_keys(points, voxel), return_index=True)
    idx = np.sort(idx)
    return (points[idx], *(e[idx] for e in extra))
