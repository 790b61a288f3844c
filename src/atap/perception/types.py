"""Data types shared by perception, planning and grasping."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atap.geometry.transforms import apply


@dataclass(frozen=True)
class TaskSpec:
    """What the instruction asks for: grasp ``affordance`` of a ``target_category`` object.

    task_id: knowledge-base task name (e.g. "mug-pour"), stable across paraphrases.
    """

    target_category: str
    affordance: str
    task_id: str

    def to_dict(self) -> dict:
        return {"target_category": self.target_category, "affordance": self.affordance, "task_id": self.task_id}


@dataclass(frozen=True)
class Box:
    """Coarse occluder box B_i in the base frame: centre (3,), full extent (3,), rotation R (3, 3)."""

    center: np.ndarray
    extent: np.ndarray
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    label: str = ""


@dataclass(frozen=True)
class SceneMasks:
    """Masks of one frame: the target (H, W) bool and the non-target objects (list of (H, W) bool).

    The table/support plane is in neither.
    """

    target: np.ndarray
    others: list[np.ndarray]
    other_labels: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Fallbacks the mask provider took on this frame (the session copies them into the episode notes)."""


@dataclass(frozen=True)
class Completion:
    """An imagined complete target surface in the prior's canonical frame.

    points: (N, 3) uniform surface samples; normals: (N, 3); part_labels: (N,) int index into
    part_names; params: the generative parameters that produced it (JSON-able).
    mesh_vertices (V, 3) / mesh_faces (F, 3): the completed surface mesh (canonical frame), used
    for ray casting self-occlusion under a hypothesis.
    """

    points: np.ndarray
    normals: np.ndarray
    part_labels: np.ndarray
    part_names: tuple[str, ...]
    category: str
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    params: dict = field(default_factory=dict)


@dataclass
class Hypothesis:
    """One registration hypothesis h_k: p -> T_reg (alpha p).

    T_reg: (4, 4) rigid; alpha: scale; F: inlier ratio; G: ghost ratio; R: RMSE (m);
    rho: reliability (Eq. 3). affordance_points: (M, 3) A_t^(k) in the base frame;
    points: (N, 3) the whole registered completion in the base frame; completion: the canonical
    completion it registers (mesh for self-occlusion: ``transform(completion.mesh_vertices)``).
    merged: how many raw hypotheses with the same affordance placement were merged into this one.
    """

    T_reg: np.ndarray
    alpha: float
    F: float
    G: float
    R: float
    rho: float
    points: np.ndarray
    affordance_points: np.ndarray
    completion: Completion | None = None
    merged: int = 1

    @property
    def normals(self) -> np.ndarray | None:
        """(N, 3) unit normals of ``points`` in the base frame (the completion's, rotated by T_reg), or
        None without a completion."""
        if self.completion is None or len(self.completion.normals) != len(self.points):
            return None
        return np.asarray(self.completion.normals, float) @ self.T_reg[:3, :3].T

    def transform(self, points_canonical: np.ndarray) -> np.ndarray:
        """Map canonical (N, 3) points into the base frame: T_reg (alpha p)."""
        return apply(self.T_reg, self.alpha * np.asarray(points_canonical, float))
