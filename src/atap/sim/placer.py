"""Non-overlapping placement of scene objects on the table (:mod:`atap.sim.scenes`)."""

from __future__ import annotations

import numpy as np

from atap.sim import layout


class Placer:
    """Non-overlapping placement on the table: clutter as discs, the target (and its support) as its
    exact xy footprint points. Discs must lie on the table top, ``edge`` (m) inside its border."""

    def __init__(self, edge: float = 0.03):
        cx, cy = layout.TABLE_CENTER_XY
        sx, sy = layout.TABLE_SIZE
        self.lo = np.array([cx - sx / 2 + edge, cy - sy / 2 + edge])
        self.hi = np.array([cx + sx / 2 - edge, cy + sy / 2 - edge])
        self.discs: list[tuple[np.ndarray, float]] = []
        self.footprint = np.zeros((0, 2))

    def free(self, xy: np.ndarray, r: float, margin: float = 0.008) -> bool:
        if np.any(xy - r < self.lo) or np.any(xy + r > self.hi):
            return False
        if len(self.footprint) and np.min(np.linalg.norm(self.footprint - xy, axis=1)) < r + margin:
            return False
        return all(np.linalg.norm(xy - c) >= r + rc + margin for c, rc in self.discs)

    def add(self, xy: np.ndarray, r: float) -> None:
        self.discs.append((np.asarray(xy, float), r))

    def add_footprint(self, points_xy: np.ndarray) -> None:
        self.footprint = np.concatenate([self.footprint, points_xy])
