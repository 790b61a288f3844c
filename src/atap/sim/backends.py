"""The backend seam: a drawn scene, rebuilt in the physics backend that ``WorldConfig.backend`` names.

Scenes are drawn, settled and checked for solvability in PyBullet (:mod:`atap.sim.scenes`), so both
backends see the same objects at the same poses for a (task, seed). :func:`build_in_backend` reads the
backend-free :class:`~atap.sim.scene_spec.SceneSpec` off that world and builds it in the chosen backend.
o_aff is measured again there; it is a ray cast against the GT meshes at the objects' poses, so it
agrees whenever the poses do.
"""

from __future__ import annotations

from atap.sim.gt_visibility import occlusion_o_aff
from atap.sim.scene_spec import scene_spec
from atap.sim.scene_types import Scene


#: The hand model (``atap.grasping.gripper.HANDS``) of each backend's Panda, which ``ATAPConfig.hand="auto"``
#: plans for: pybullet_data's ``panda.urdf`` and ManiSkill3's ``panda_v2.urdf``.
BACKEND_HANDS = {"pybullet": "panda", "maniskill3": "panda_v2"}


def check_backend(world_cfg) -> None:
    """Raise MissingDependencyError now, before any episode, when ``world_cfg.backend`` needs an extra
    that is not installed (it names the extra and the system step)."""
    if world_cfg.backend == "maniskill3":
        from atap.sim.maniskill import require_maniskill

        require_maniskill()


def build_in_backend(world, scene: Scene):
    """(world, scene) in ``world.cfg.backend``: the PyBullet world itself, or the same scene built in
    ManiSkill3 (the PyBullet world is closed). Raises MissingDependencyError when the backend's extra
    or its Vulkan driver is missing."""
    if world.cfg.backend == "pybullet":
        return world, scene
    check_backend(world.cfg)
    from atap.sim.maniskill.world import ManiSkillWorld

    try:
        spec = scene_spec(world)
    finally:
        world.close()
    built = ManiSkillWorld(world.cfg, spec)
    scene.o_aff = occlusion_o_aff(built, scene.target_id, built.camera_pose())[0]
    return built, scene
