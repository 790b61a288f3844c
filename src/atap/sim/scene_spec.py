"""A scene described once, with no physics backend in it: the objects' models (meshes, GT parts and
affordance points), their poses, fixed or free, mass and friction, the table's friction and the arm's
start. :func:`scene_spec` reads it off a built world; each backend builds a world from it
(:func:`atap.sim.backends.build_in_backend`), so the same (task, seed) gives the same scene in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atap.sim import bodies
from atap.sim.model import ObjectModel


@dataclass(frozen=True)
class SceneObject:
    """One object: body id (the id every Scene field uses), model, pose T_world_obj (4, 4), fixed
    (static) or free, lateral friction, and the uniform density (kg/m^3) that gives ``model.mass``."""

    body_id: int
    model: ObjectModel
    T_world_obj: np.ndarray
    fixed: bool
    friction: float
    density: float


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene: objects in insertion order, the table's friction, the arm's joints (7,) and the
    finger opening (m), plus the ids the table and the robot carry in segmentations."""

    objects: tuple[SceneObject, ...]
    table_friction: float
    arm_q: np.ndarray
    finger_width: float
    table_id: int
    robot_id: int

    def object(self, body_id: int) -> SceneObject:
        """The SceneObject of ``body_id``."""
        return next(o for o in self.objects if o.body_id == body_id)


def scene_spec(world) -> SceneSpec:
    """The SceneSpec of a built PyBullet :class:`~atap.sim.world.World` at its current state."""
    friction = bodies.LATERAL_FRICTION if world.cfg.object_friction is None else float(world.cfg.object_friction)
    objects = []
    for b in world.object_ids:
        model = world.model(b)
        objects.append(SceneObject(b, model, world.object_pose(b), world.is_fixed(b), friction,
                                   float(model.mass / bodies.mass_properties(model).volume)))
    return SceneSpec(tuple(objects), float(world.cfg.table_friction), world.panda.arm_q(),
                     world.panda.finger_width(), int(world.table_id), int(world.robot_id))
