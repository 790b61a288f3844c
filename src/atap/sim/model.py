"""Object models: meshes in the object frame with part labels and ground-truth affordance."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass
class Part:
    """One named part of an object.

    visual: triangle mesh in the object frame (metres).
    collision: convex pieces (each a convex trimesh) whose union approximates ``visual``; a
        parallel-jaw gripper can close around them (never one hull over a loop or handle).
    is_affordance: True when this part is (part of) the functional region.
    """

    name: str
    visual: trimesh.Trimesh
    collision: list[trimesh.Trimesh]
    is_affordance: bool = False


@dataclass
class ObjectModel:
    """A rigid object: parts, colour, mass and its GT affordance.

    The object frame has z up and its origin at the centre of the bottom face's footprint
    when resting upright (the pose sampler places it on the table/support from there).
    affordance_points: (M, 3) points sampled on the affordance surface, object frame.
    params: generator parameters (JSON-able) for provenance.
    """

    name: str
    category: str
    parts: list[Part]
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    mass: float = 0.2
    affordance_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    params: dict = field(default_factory=dict)

    @property
    def mesh(self) -> trimesh.Trimesh:
        """All visual parts concatenated (object frame)."""
        return trimesh.util.concatenate([p.visual for p in self.parts])

    @property
    def affordance_mesh(self) -> trimesh.Trimesh | None:
        """Visual mesh of the affordance parts, or None when there are none."""
        parts = [p.visual for p in self.parts if p.is_affordance]
        return trimesh.util.concatenate(parts) if parts else None
