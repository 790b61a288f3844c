"""ManiSkill3 (SAPIEN 3) world: the face of :class:`atap.sim.world.World` on the paper's platform.

Built from a :class:`~atap.sim.scene_spec.SceneSpec` (the scene PyBullet drew and settled): the
objects' convex pieces become PhysX convex meshes, their visual meshes SAPIEN render shapes, and the
wrist camera is the environment's camera sensor, posed from the hand at every frame. Images come from
SAPIEN's rasteriser (shader pack "default": float depth from the position texture, per-actor
segmentation) and pass through the same sensor model as PyBullet's (:func:`atap.sim.sensors.apply_sensor`).

Physics is ManiSkill3's CPU PhysX at the world's time step with ManiSkill3's solver settings (15
position iterations; ``WorldConfig.solver_iterations`` is PyBullet's, docs/maniskill.md says why).
Camera moves teleport the arm to the IK solution, as in PyBullet. Arm collision checks run PhysX's own
narrow phase: the state is packed, the arm teleported, one step taken to collect contacts within the
contact offset, and the state unpacked. Since a PhysX snapshot leaves out contact caches and warm starts,
the first real step after any unpack runs in a rebuilt PhysX scene: a state always evolves the same way.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np
import sapien
import torch

from atap.errors import ConfigError
from atap.geometry.camera import intrinsics_from_fov
from atap.observation import Observation, SimExtras
from atap.sim import bodies
from atap.sim.arm_world import ArmWorld, check_transform
from atap.sim.maniskill import vulkan_error
from atap.sim.maniskill.env import CAMERA_UID, R_CV_SAPIEN, AtapTabletopEnv, sapien_pose
from atap.sim.maniskill.panda import LINK_INDEX, ManiSkillPanda, pose_T
from atap.sim.panda import SELF_COLLISION_PAIRS
from atap.sim.scene_spec import SceneSpec
from atap.sim.sensors import apply_sensor
from atap.sim.world import T_HAND_CAM


#: One SAPIEN render system per process and render device, kept alive across worlds: when the last one is
#: garbage-collected, SAPIEN drops its Vulkan context and the next world recompiles its shaders (~6 s).
_RENDER_KEEPALIVE: dict[str, object] = {}


def _keep_renderer_alive(device) -> None:
    if str(device) not in _RENDER_KEEPALIVE:
        _RENDER_KEEPALIVE[str(device)] = sapien.render.RenderSystem(device)


class ManiSkillWorld(ArmWorld):
    """Table + ManiSkill3 Panda with the wrist RGB-D camera + the spec's objects (CPU physics). Import this
    module after :func:`atap.sim.maniskill.require_maniskill` (as :func:`atap.sim.backends.build_in_backend` does).

    cfg: atap's WorldConfig (backend "maniskill3"); spec: the scene. Body ids are the spec's, so a
    Scene drawn in PyBullet addresses the same objects here. Use as a context manager or :meth:`close`.
    """

    def __init__(self, cfg, spec: SceneSpec):
        self.cfg, self.spec = cfg, spec
        self.rng = np.random.default_rng(0 if cfg.seed is None else cfg.seed)
        self.sensor = cfg.profile()
        self.K = intrinsics_from_fov(cfg.width, cfg.height, cfg.hfov_deg)
        self.T_hand_cam = T_HAND_CAM.copy()
        self.table_id, self.robot_id = spec.table_id, spec.robot_id
        self._models = {o.body_id: o.model for o in spec.objects}
        self.labels = {self.table_id: "table", self.robot_id: "robot", **{o.body_id: o.model.category for o in spec.objects}}
        self._mesh_dir = tempfile.mkdtemp(prefix="atap-maniskill-")
        self._mesh_files = self._write_meshes(spec)
        self.env, self.panda = None, None
        self._build()
        self._states: dict[int, bytes] = {}

    def _build(self) -> None:
        """(Re)build the ManiSkill3 environment from the spec; the panda keeps its drive targets."""
        cfg = self.cfg
        freq = int(round(1.0 / cfg.time_step))
        if self.env is not None:
            self.env.close()
        try:
            self.env = AtapTabletopEnv(obs_mode="none", sim_backend="physx_cpu", render_backend=cfg.render_device,
                                       control_mode="pd_joint_pos", spec=self.spec, world_cfg=cfg,
                                       mesh_files=self._mesh_files,
                                       sim_config=dict(sim_freq=freq, control_freq=freq,
                                                       scene_config=dict(gravity=[0.0, 0.0, cfg.gravity])))
            self.env.reset(seed=0)
            self.env.agent.robot.set_root_pose(sapien.Pose())
            _keep_renderer_alive(self.env._render_device)
        except RuntimeError as exc:
            shutil.rmtree(self._mesh_dir, ignore_errors=True)
            raise vulkan_error(exc) from exc
        self.scene = self.env.scene
        self.px = self.scene.px
        if self.panda is None:
            self.panda = ManiSkillPanda(self.env.agent, cfg.time_step)   # at the spec's joints (the env's episode start)
        else:
            self.panda.bind(self.env.agent)
        self._actors = dict(self.env.actors)
        self._entity_body = {a._objs[0]: b for b, a in self._actors.items()}
        self._entity_body[self.env.table._objs[0]] = self.table_id
        self._seg_body = {int(a.per_scene_id[0]): b for b, a in self._actors.items()}
        self._seg_body[int(self.env.table.per_scene_id[0])] = self.table_id
        self._link_of = {}
        for link in self.env.agent.robot.get_links():
            self._link_of[link._objs[0].entity] = LINK_INDEX.get(link.name, -2)
            self._seg_body[int(link.per_scene_id[0])] = self.robot_id
        self._history = False

    def _fresh_physics(self) -> None:
        """Give the current state a PhysX scene with no history: rebuilt, with the state unpacked into it.

        pack() leaves out PhysX's contact caches and solver warm starts, so after an unpack (a snapshot
        restored, a collision probe) the same state stepped twice can evolve differently, and a grasp on
        a thin part can hold in one run and slip in the next. A rebuilt scene steps the same state the
        same way every time (bit for bit). Costs about a second; :meth:`step` calls it only after an unpack."""
        state = self.px.pack()
        self._build()
        self._unpack(state)
        self._history = False

    def _unpack(self, state: bytes) -> None:
        """Unpack a PhysX state and put the arm's fixed base back at the origin: each pack/unpack round trip
        moves the base by ~1e-8 m (float32), and grasps on thin parts amplify that into another outcome.
        The next real step then runs in a rebuilt scene (:meth:`_without_history`)."""
        self.px.unpack(state)
        self.env.agent.robot.set_root_pose(sapien.Pose())
        self._history = True

    def _without_history(self) -> None:
        """:meth:`_fresh_physics` when an unpack or an object teleport came after the last real step."""
        if self._history:
            self._fresh_physics()

    def _write_meshes(self, spec: SceneSpec) -> dict:
        """body id -> ([convex piece .obj], visual .obj) under the world's temporary mesh directory."""
        files = {}
        for o in spec.objects:
            pieces = []
            for i, piece in enumerate(bodies.collision_pieces(o.model)):
                pieces.append(os.path.join(self._mesh_dir, f"{o.body_id}_c{i}.obj"))
                piece.export(pieces[-1])
            visual = os.path.join(self._mesh_dir, f"{o.body_id}_v.obj")
            o.model.mesh.export(visual)
            files[o.body_id] = (pieces, visual)
        return files

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Close the ManiSkill3 environment and remove the exported meshes (idempotent)."""
        if getattr(self, "env", None) is not None:
            self.env.close()
            self.env = None
        shutil.rmtree(getattr(self, "_mesh_dir", ""), ignore_errors=True)

    # ------------------------------------------------------------------ objects
    def add_object(self, model, T_world_obj, fixed: bool = False) -> int:
        """Not offered: a ManiSkill3 world is built whole from its SceneSpec (draw scenes in PyBullet)."""
        raise ConfigError("a ManiSkill3 world is built from a SceneSpec; add objects to the PyBullet draw "
                          "(atap.sim.scenes.sample_scene) or to the spec before building")

    def is_fixed(self, body_id: int) -> bool:
        """True for a static object."""
        return self.spec.object(body_id).fixed

    def object_pose(self, body_id: int) -> np.ndarray:
        """(4, 4) T_world_obj of an object."""
        self._require_object(body_id)
        return pose_T(self._actors[body_id].pose)

    def set_object_pose(self, body_id: int, T_world_obj: np.ndarray) -> None:
        """Teleport an object so its object frame is at T_world_obj (4, 4), with zero velocity."""
        self._require_object(body_id)
        actor = self._actors[body_id]
        actor.set_pose(sapien_pose(check_transform(T_world_obj, "T_world_obj")))
        self._history = True            # its contact caches are stale
        if not self.is_fixed(body_id):
            actor.set_linear_velocity(torch.zeros(1, 3))
            actor.set_angular_velocity(torch.zeros(1, 3))

    # ------------------------------------------------------------------ physics
    def step(self, n: int = 1) -> None:
        """Advance the simulation by n fixed time steps (from a history-free PhysX scene after an unpack)."""
        self._without_history()
        for _ in range(int(n)):
            self.px.step()

    def settle(self, max_steps: int = 2000, lin_tol: float = 2e-3, ang_tol: float = 2e-2,
               quiet_steps: int = 10) -> int:
        """Step until every free object is slower than lin_tol (m/s) and ang_tol (rad/s) for
        ``quiet_steps`` steps, or max_steps; returns steps taken."""
        self.panda.command_arm(self.panda.arm_q())
        self._without_history()
        free = [self._actors[b] for b in self._models if not self.is_fixed(b)]
        quiet = 0
        for k in range(1, int(max_steps) + 1):
            self.px.step()
            lin = max((float(torch.linalg.norm(a.linear_velocity)) for a in free), default=0.0)
            ang = max((float(torch.linalg.norm(a.angular_velocity)) for a in free), default=0.0)
            quiet = quiet + 1 if lin < lin_tol and ang < ang_tol else 0
            if quiet >= quiet_steps:
                return k
        return int(max_steps)

    def save_state(self) -> int:
        """Snapshot the whole PhysX scene in memory; returns a state id."""
        self._states[len(self._states)] = self.px.pack()
        return len(self._states) - 1

    def restore_state(self, state_id: int) -> None:
        """Return to a :meth:`save_state` snapshot; the drives then hold the restored joints."""
        self._unpack(self._states[state_id])
        self.panda.command_arm(self.panda.arm_q())
        self.panda.command_fingers(width=self.panda.finger_width())

    # ------------------------------------------------------------------ sensing
    def render(self, T_base_cam: np.ndarray, visible_bodies=None, noise: bool = False) -> Observation:
        """Render from an arbitrary camera pose (4, 4) without moving the arm; visible_bodies: body ids
        to draw (None = all; the others' visuals are hidden for this frame); noise: the sensor model."""
        T_base_cam = check_transform(T_base_cam, "T_base_cam")
        cfg = self.cfg
        hidden = [] if visible_bodies is None else [b for b in self._actors if b not in set(visible_bodies)]
        for b in hidden:
            self._actors[b].hide_visual()
        try:
            cam = self.env._sensors[CAMERA_UID]
            T = T_base_cam.copy()
            T[:3, :3] = T_base_cam[:3, :3] @ R_CV_SAPIEN
            cam.camera.set_local_pose(sapien_pose(T))
            self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
            cam.capture()
            img = cam.get_obs(rgb=True, depth=True, position=True, segmentation=True, apply_texture_transforms=False)
        finally:
            for b in hidden:
                self._actors[b].show_visual()
        pos = img["Position"][0].numpy()
        ids = img["Segmentation"][0, ..., 1].numpy().astype(np.int64)
        seg = np.full(ids.shape, -1, np.int32)
        for sid, body in self._seg_body.items():
            seg[ids == sid] = body
        depth = (-pos[..., 2]).astype(np.float64)
        depth[(seg < 0) | ~(depth >= cfg.near) | (depth > cfg.far)] = np.nan
        rgb = np.clip(img["Color"][0, ..., :3].numpy() * 255.0 + 0.5, 0, 255).astype(np.uint8)
        if noise:
            depth, rgb = apply_sensor(depth.astype(np.float32), rgb, self.K, self.sensor, cfg.noise_scale, self.rng)
        labels = {b: lab for b, lab in self.labels.items() if b not in hidden}
        return Observation(rgb=rgb, depth=depth, K=self.K.copy(), T_base_cam=T_base_cam, T_base_ee=None,
                           sim=SimExtras(segmentation=seg, labels=labels))

    # ------------------------------------------------------------------ contacts
    def _contacts(self):
        """(robot link, other: body id or ("robot", link), separation m, force N, world point (3,)) per
        contact point with the robot, from the last step."""
        dt = self.cfg.time_step
        out = []
        for c in self.px.get_contacts():
            ea, eb = c.bodies[0].entity, c.bodies[1].entity
            la, lb = self._link_of.get(ea), self._link_of.get(eb)
            if la is None and lb is None:
                continue
            if la is None:
                ea, eb, la, lb = eb, ea, lb, la
            other = ("robot", lb) if lb is not None else self._entity_body.get(eb)
            for p in c.points:
                out.append((la, other, float(p.separation), float(np.linalg.norm(p.impulse)) / dt,
                            np.asarray(p.position, float)))
        return out

    def robot_contact_force(self, bodies) -> tuple[float, int, int]:
        """(force N, robot link, body) of the strongest robot contact with one of ``bodies`` in the last step."""
        wanted = set(bodies)
        hits = [(f, link, other) for link, other, _, f, _ in self._contacts() if other in wanted]
        return max(hits, default=(0.0, -1, -1))

    def finger_contact_points(self, target_id: int) -> list[np.ndarray]:
        """Per finger (left, right): (K_i, 3) points touching ``target_id`` in the last step (world frame)."""
        pts = {9: [], 10: []}
        for link, other, sep, f, p in self._contacts():
            if other == target_id and link in pts and (f > 0.0 or sep <= 0.0):
                pts[link].append(p)
        return [np.array(pts[k], float).reshape(-1, 3) for k in (9, 10)]

    def _probe_contacts(self):
        """:meth:`_contacts` of one PhysX step from the current state, which is then restored."""
        state = self.px.pack()
        try:
            self.px.step()
            return self._contacts()
        finally:
            self._unpack(state)

    def robot_penetration(self, body_id: int) -> float:
        """Deepest penetration (m, >= 0) of any robot link into body ``body_id`` at the current joints."""
        return max([0.0] + [-sep for _, other, sep, _, _ in self._probe_contacts() if other == body_id])

    def _arm_in_collision(self, exclude=()) -> bool:
        """True when an arm link (base excluded) is within arm_clearance of the table, an object or a
        non-adjacent link, by PhysX's contacts of one step from the current joints (state restored)."""
        contacts = self._probe_contacts()
        pairs = set(SELF_COLLISION_PAIRS)
        skip = set(exclude)
        for link, other, sep, _, _ in contacts:
            if link < 0 or sep > self.cfg.arm_clearance:
                continue
            if isinstance(other, tuple):
                if tuple(sorted((link, other[1]))) in pairs:
                    return True
            elif other is not None and other not in skip:
                return True
        return False
