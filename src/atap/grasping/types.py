"""Grasp candidate type and the GraspGenerator protocol (the registry: :mod:`atap.grasping.registry`).

Grasp frame (see :mod:`atap.robot`): origin between the fingertip pads, +z the approach direction,
+y the closing axis, +x = y × z. The *grasp center* used by the ranking terms φ_cen / φ_near is
this frame's origin, ``T_base_grasp[:3, 3]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np



@dataclass(frozen=True, eq=False)
class GraspCandidate:
    """One 6-DoF parallel-jaw grasp g in the base frame.

    T_base_grasp: (4, 4) grasp pose (frame convention above).
    width: finger opening (m) to use before closing.
    quality: geometric grasp quality s ∈ [0, 1] (plays s_AG of the paper's Q(g)).
    contacts: (2, 3) contact points p1, p2 in the base frame, or None.
    info: generator-specific extras (JSON-able scalars), e.g. the quality's component terms.
    """

    T_base_grasp: np.ndarray
    width: float
    quality: float
    contacts: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        T = np.asarray(self.T_base_grasp, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"GraspCandidate.T_base_grasp must be a finite (4, 4) array, got shape {T.shape}")
        object.__setattr__(self, "T_base_grasp", T)
        if not (np.isfinite(self.width) and self.width > 0):
            raise ValueError(f"GraspCandidate.width={self.width!r}: must be a positive finite opening (m)")
        if not (0.0 <= self.quality <= 1.0):
            raise ValueError(f"GraspCandidate.quality={self.quality!r}: must lie in [0, 1]")
        if self.contacts is not None:
            c = np.asarray(self.contacts, dtype=float)
            if c.shape != (2, 3):
                raise ValueError(f"GraspCandidate.contacts must be (2, 3), got {c.shape}")
            object.__setattr__(self, "contacts", c)

    @property
    def center(self) -> np.ndarray:
        """(3,) grasp center = frame origin (between the fingertip pads), base frame."""
        return self.T_base_grasp[:3, 3].copy()

    @property
    def closing_axis(self) -> np.ndarray:
        """(3,) unit closing axis y in the base frame."""
        return self.T_base_grasp[:3, 1].copy()

    @property
    def approach(self) -> np.ndarray:
        """(3,) unit approach direction z in the base frame."""
        return self.T_base_grasp[:3, 2].copy()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able representation."""
        return {
            "T_base_grasp": self.T_base_grasp.tolist(),
            "width": float(self.width),
            "quality": float(self.quality),
            "contacts": None if self.contacts is None else self.contacts.tolist(),
            "info": dict(self.info),
        }


@runtime_checkable
class GraspGenerator(Protocol):
    """Anything that proposes grasps on a target cloud (antipodal sampler, Contact-GraspNet, ...).

    ``generate(target_points (N, 3), scene_points (M, 3) | None, rng)`` returns candidates in the
    base frame. ``scene_points`` is everything else observed (other objects, table) and is used
    only for collision checks. ``camera_positions`` (C, 3) and per-point ``view_ids`` (N,) are
    optional hints (normal orientation, approach preference) a generator may ignore, as are
    ``frames`` (the depth frames: free-space evidence) and ``focus_points`` (M, 3) (the affordance
    the grasp will be ranked with: where to put most proposals).
    """

    kind: str

    def generate(self, target_points: np.ndarray, scene_points: np.ndarray | None,
                 rng: np.random.Generator, *, camera_positions: np.ndarray | None = None,
                 view_ids: np.ndarray | None = None, frames=None, focus_points=None) -> list[GraspCandidate]:
        ...
