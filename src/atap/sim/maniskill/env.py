"""The ManiSkill3 task that holds one atap scene: the table, ManiSkill3's Panda, the scene's objects
(their convex collision pieces and visual meshes, loaded as actors) and the wrist camera sensor with
the world's intrinsics (1080x720, 90° HFoV by default, as in the paper).

Built by :class:`atap.sim.maniskill.world.ManiSkillWorld` from a backend-free
:class:`~atap.sim.scene_spec.SceneSpec`; nothing here samples or moves anything by itself.
"""

from __future__ import annotations

import numpy as np
import sapien
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda as ManiSkillPandaAgent
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.registration import register_env

from atap.geometry.camera import intrinsics_from_fov
from atap.geometry.transforms import pos_quat_xyzw_from_T
from atap.sim import layout
from atap.sim.bodies import COLLISION_MARGIN
from atap.sim.world import LIGHT_DIRECTION, TABLE_RGBA
from atap.sim.scene_spec import SceneSpec

ENV_ID = "AtapTabletop-v1"
CAMERA_UID = "wrist_camera"
#: OpenCV camera axes (x right, y down, z forward) -> SAPIEN camera axes (x forward, y left, z up).
R_CV_SAPIEN = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def linear_rgba(rgba) -> list[float]:
    """sRGB colour (as PyBullet draws it) -> the linear base colour SAPIEN's shader expects (alpha kept)."""
    c = np.asarray(rgba, float)
    rgb = np.where(c[:3] <= 0.04045, c[:3] / 12.92, ((c[:3] + 0.055) / 1.055) ** 2.4)
    return [*map(float, rgb), float(c[3])]


def sapien_pose(T: np.ndarray) -> sapien.Pose:
    """sapien.Pose of a (4, 4) transform (SAPIEN quaternions are wxyz)."""
    p, (x, y, z, w) = pos_quat_xyzw_from_T(T)
    return sapien.Pose(p=np.asarray(p, np.float32), q=np.array([w, x, y, z], np.float32))


@register_agent()
class AtapPanda(ManiSkillPandaAgent):
    """ManiSkill3's Panda (panda_v2.urdf: its link geometry, finger pads and friction material, PD joint
    drives). Its kinematic chain is the PyBullet world's, so IK is shared; its finger geometry differs
    (docs/maniskill.md). The wrist camera is the environment's sensor, posed from the hand every frame."""

    uid = "atap_panda"


@register_env(ENV_ID, max_episode_steps=10 ** 9)
class AtapTabletopEnv(BaseEnv):
    """One atap scene in ManiSkill3. spec: the scene; world_cfg: atap's WorldConfig (camera, friction);
    mesh_files: body id -> ([convex piece .obj paths], visual .obj path), written by the world.

    Each object's collision shapes rest COLLISION_MARGIN (1 mm) proud of what they touch (PhysX's rest
    offset), as PyBullet's convex margin makes them in the draw. With PhysX's default of 0, every
    object of the PyBullet-settled scene dropped 1-2 mm at the first steps, and a part balanced on its
    rail landed differently depending on the solver's history."""

    SUPPORTED_ROBOTS = [AtapPanda.uid]

    def __init__(self, *args, spec: SceneSpec, world_cfg, mesh_files: dict, **kwargs):
        self.spec, self.world_cfg, self.mesh_files = spec, world_cfg, mesh_files
        self.actors: dict[int, object] = {}
        super().__init__(*args, robot_uids=AtapPanda.uid, **kwargs)

    @property
    def _default_sensor_configs(self):
        c = self.world_cfg
        K = intrinsics_from_fov(c.width, c.height, c.hfov_deg)
        return [CameraConfig(CAMERA_UID, sapien.Pose(), c.width, c.height, intrinsic=K, near=c.near, far=c.far,
                             shader_pack="default")]

    def _load_lighting(self, options: dict):
        """Ambient light plus one sun along PyBullet's light direction (world.py renders with it), no shadows."""
        self.scene.set_ambient_light([0.45, 0.45, 0.45])
        self.scene.add_directional_light(-np.array(LIGHT_DIRECTION), [0.75, 0.75, 0.75], shadow=False)

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose())

    def _load_scene(self, options: dict):
        half = [layout.TABLE_SIZE[0] / 2, layout.TABLE_SIZE[1] / 2, layout.TABLE_THICKNESS / 2]
        b = self.scene.create_actor_builder()
        f = self.spec.table_friction
        b.add_box_collision(half_size=half, material=sapien.physx.PhysxMaterial(f, f, 0.0))
        b.add_box_visual(half_size=half, material=sapien.render.RenderMaterial(base_color=linear_rgba(TABLE_RGBA)))
        b.initial_pose = sapien.Pose(p=[layout.TABLE_CENTER_XY[0], layout.TABLE_CENTER_XY[1], -layout.TABLE_THICKNESS / 2])
        self.table = b.build_static("table")
        for obj in self.spec.objects:
            pieces, visual = self.mesh_files[obj.body_id]
            b = self.scene.create_actor_builder()
            mat = sapien.physx.PhysxMaterial(obj.friction, obj.friction, 0.0)
            for path in pieces:
                b.add_convex_collision_from_file(path, material=mat, density=obj.density)
            b.add_visual_from_file(visual, material=sapien.render.RenderMaterial(base_color=linear_rgba(obj.model.rgba)))
            b.initial_pose = sapien_pose(obj.T_world_obj)
            name = f"body{obj.body_id}_{obj.model.name}"
            actor = b.build_static(name) if obj.fixed else b.build(name)
            for shape in actor._objs[0].find_component_by_type(sapien.physx.PhysxRigidBaseComponent).collision_shapes:
                shape.set_rest_offset(COLLISION_MARGIN)
            self.actors[obj.body_id] = actor

    def _initialize_episode(self, env_idx, options: dict):
        q = np.concatenate([self.spec.arm_q, [self.spec.finger_width / 2] * 2])[None].astype(np.float32)
        self.agent.robot.set_qpos(q)
        self.agent.robot.set_qvel(np.zeros_like(q))
        for body_id, actor in self.actors.items():
            actor.set_pose(sapien_pose(self.spec.object(body_id).T_world_obj))
