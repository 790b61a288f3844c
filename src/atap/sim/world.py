"""PyBullet world: table, Franka Panda with a wrist RGB-D camera, objects with GT affordance.

Everything runs in one ``BulletClient`` in DIRECT mode (headless, no module-global state), with
gravity and a fixed time step (default 1/240 s). Images come from ``ER_TINY_RENDERER`` using the
camera matrices of :mod:`atap.geometry.camera` (the single OpenCV/OpenGL conversion point).

Camera moves (:meth:`World.move_camera_to`) teleport the arm to the IK solution (joint reset);
they are perception moves, not physically simulated trajectories. Grasps are simulated
physically by :mod:`atap.sim.grasp_exec`.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field, fields, replace

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.geometry.camera import (intrinsics_from_fov, opengl_depth_to_metric, opengl_projection_matrix,
                                  opengl_view_matrix)
from atap.geometry.transforms import make_T
from atap.observation import Observation, SimExtras
from atap.sim import bodies, layout
from atap.sim.arm_world import BACKENDS, ArmWorld, check_transform
from atap.sim.model import ObjectModel
from atap.sim.panda import FINGER_LINKS, Panda
from atap.sim.sensors import SensorProfile, apply_sensor, sensor_profile

#: panda_hand -> wrist camera (OpenCV axes). The camera sits 7 cm behind the hand's +x side and
#: 5 cm up the hand (z), looking along the hand's approach axis (+z_hand). Image right (+x_cam) is
#: the hand's -y axis, image down (+y_cam) the hand's +x axis, so the fingers (at +x relative to the
#: camera, 6-11 cm ahead) stay below the bottom edge of a 3:2, 90° HFoV image (vertical half-FoV 33.7°).
#: In the ready posture / initial view, image down is +x_base (away from the robot).
T_HAND_CAM = make_T(np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                    np.array([-0.07, 0.0, 0.05]))

#: Light direction (towards the light, base frame) of the rendered images, and the table top's colour.
LIGHT_DIRECTION = (0.4, -0.3, 1.0)
TABLE_RGBA = (0.72, 0.6, 0.45, 1.0)


@dataclass(frozen=True)
class WorldConfig(DictConfig):
    """Simulation and sensor settings of :class:`World`."""

    width: int = 1080
    """Image width (px): the paper's simulated camera, 1080x720 (360x240 keeps its 3:2 aspect at 1/9 the cost)."""
    height: int = 720
    """Image height (px)."""
    hfov_deg: float = 90.0
    """Horizontal field of view (deg), as in the paper."""
    near: float = 0.02
    """Near clipping plane (m); closer surfaces are not seen."""
    far: float = 3.0
    """Far clipping plane (m); pixels with nothing closer are background (depth NaN)."""
    sensor: str = "l515"
    """Depth sensor profile (:data:`atap.sim.sensors.SENSOR_PROFILES`): "l515" (the paper's real camera,
    the default), "d435" (active stereo) or "ideal" (exact depth and colour, an ablation)."""
    sensor_params: dict = field(default_factory=dict)
    """Overrides of the named profile's fields (:class:`atap.sim.sensors.SensorProfile`), e.g.
    ``--set "world.sensor_params={sigma_b: 0.002}"``; the resolved profile enters a row's config hash."""
    noise_scale: float = 1.0
    """Multiplies the profile's stochastic artefacts (depth noise σ, flying / dropped pixels, RGB noise);
    0 leaves only its deterministic ones (range limits, quantisation, stereo occlusion band)."""
    time_step: float = 1.0 / 240.0
    """Fixed physics time step (s)."""
    solver_iterations: int = 60
    """Constraint solver iterations per step (contacts of grasped objects need many)."""
    gravity: float = -9.81
    """Gravity along base z (m/s^2)."""
    seed: int | None = None
    """Seed of the world's numpy Generator (sensor noise); physics itself is deterministic. None: the
    scene seed when :func:`~atap.sim.scenes.sample_scene` builds the world, 0 otherwise."""
    cam_pos_tol: float = 0.01
    """Max camera position error (m) for a reached pose to count as the requested one."""
    cam_ang_tol_deg: float = 3.0
    """Max camera orientation error (deg) for a reached pose to count as the requested one."""
    arm_clearance: float = 0.003
    """Arm links (base excluded) closer than this (m) to the table, an object or themselves = collision."""
    object_friction: float | None = None
    """Lateral friction set on every added object (None keeps atap.sim.bodies' value, 1.0)."""
    table_friction: float = 0.8
    """Lateral friction of the table top."""
    backend: str = "pybullet"
    """Physics and rendering backend (:data:`atap.sim.arm_world.BACKENDS`): "pybullet" (embedded, the
    default) or "maniskill3" (ManiSkill3 / SAPIEN 3, the paper's platform; the extra ``atap[maniskill]``,
    docs/maniskill.md). Scenes are drawn in PyBullet either way, then built in the chosen backend."""
    render_device: str = "cpu"
    """maniskill3 only: SAPIEN's render device, "cpu" (lavapipe, Vulkan on the CPU) or "gpu" (a Vulkan GPU)."""

    def profile(self) -> SensorProfile:
        """The sensor model: the named profile with ``sensor_params`` applied."""
        base = sensor_profile(self.sensor)
        if not isinstance(self.sensor_params, dict):
            raise ConfigError(f"WorldConfig.sensor_params={self.sensor_params!r}: must be a mapping of SensorProfile fields")
        known = {f.name for f in fields(SensorProfile)} - {"name"}
        bad = sorted(set(self.sensor_params) - known)
        if bad:
            raise ConfigError(f"WorldConfig.sensor_params: unknown SensorProfile field(s) {bad}; known: {sorted(known)}")
        return replace(base, **self.sensor_params) if self.sensor_params else base

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"image size {self.width}x{self.height} is too small; use at least 8x8 pixels")
        if not 1.0 < self.hfov_deg < 170.0:
            raise ConfigError(f"hfov_deg={self.hfov_deg} out of range; use a value in (1, 170) degrees")
        if not 0.0 < self.near < self.far:
            raise ConfigError(f"need 0 < near < far, got near={self.near}, far={self.far}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"WorldConfig.backend={self.backend!r} is unknown; backends: {list(BACKENDS)}")
        if self.render_device not in ("cpu", "gpu"):
            raise ConfigError(f"WorldConfig.render_device={self.render_device!r}: use 'cpu' or 'gpu'")
        self.profile()                  # unknown profile or field -> ConfigError naming the known ones
        if not (isinstance(self.noise_scale, (int, float)) and math.isfinite(self.noise_scale) and self.noise_scale >= 0):
            raise ConfigError(f"WorldConfig.noise_scale={self.noise_scale!r}: must be a finite number >= 0 "
                              "(1 = the profile's datasheet noise, 0 = its deterministic effects only)")
        if not 0.0 < self.time_step <= 0.05:
            raise ConfigError(f"time_step={self.time_step} s out of range; use (0, 0.05], e.g. 1/240")


class World(ArmWorld):
    """Table + Panda with a wrist RGB-D camera + objects; implements ``atap.robot.ReachabilityChecker``.

    The base frame is the world frame (robot base at the origin, table top at z = 0, see
    :mod:`atap.sim.layout`). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, cfg: WorldConfig = WorldConfig()):
        self.cfg = cfg
        self.rng = np.random.default_rng(0 if cfg.seed is None else cfg.seed)
        self.sensor = cfg.profile()
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        c = self.client
        c.setGravity(0.0, 0.0, cfg.gravity)
        c.setPhysicsEngineParameter(fixedTimeStep=cfg.time_step, numSolverIterations=cfg.solver_iterations,
                                    numSubSteps=0, deterministicOverlappingPairs=1)
        self.K = intrinsics_from_fov(cfg.width, cfg.height, cfg.hfov_deg)
        self.T_hand_cam = T_HAND_CAM.copy()
        self.table_id = self._make_table()
        self.panda = Panda(c)
        self.robot_id = self.panda.body
        self._models: dict[int, ObjectModel] = {}
        self._fixed: dict[int, bool] = {}
        self._shape_cache = bodies.ShapeCache()
        self._occupancy: tuple[list[int], frozenset] = ([], frozenset())   # (bodies, Panda links they ignore)
        self.labels: dict[int, str] = {self.table_id: "table", self.robot_id: "robot"}
        """Body id -> category label of everything in the scene (the segmentation's vocabulary)."""

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if getattr(self, "client", None) is not None:
            try:
                self.client.disconnect()
            except pybullet.error:
                pass
            self.client = None

    def _make_table(self) -> int:
        c = self.client
        half = [layout.TABLE_SIZE[0] / 2, layout.TABLE_SIZE[1] / 2, layout.TABLE_THICKNESS / 2]
        col = c.createCollisionShape(c.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(c.GEOM_BOX, halfExtents=half, rgbaColor=list(TABLE_RGBA))
        pos = [layout.TABLE_CENTER_XY[0], layout.TABLE_CENTER_XY[1], -layout.TABLE_THICKNESS / 2]
        body = c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                 basePosition=pos)
        c.changeDynamics(body, -1, lateralFriction=self.cfg.table_friction)
        return body

    # ------------------------------------------------------------------ objects
    def add_object(self, model: ObjectModel, T_world_obj: np.ndarray, fixed: bool = False) -> int:
        """Spawn ``model`` at pose T_world_obj (4, 4); returns its body id (labelled model.category)."""
        T = check_transform(T_world_obj, "T_world_obj")
        body = bodies.spawn_object(self.client, model, T, fixed=fixed, cache=self._shape_cache)
        if self.cfg.object_friction is not None:
            for link in range(-1, self.client.getNumJoints(body)):
                self.client.changeDynamics(body, link, lateralFriction=self.cfg.object_friction)
        self._models[body] = model
        self._fixed[body] = bool(fixed)
        self.labels[body] = model.category
        return body

    def remove_object(self, body_id: int) -> None:
        """Remove an object added with :meth:`add_object`."""
        self._require_object(body_id)
        self.client.removeBody(body_id)
        del self._models[body_id], self._fixed[body_id], self.labels[body_id]

    def is_fixed(self, body_id: int) -> bool:
        """True for an object added with ``fixed=True`` (static)."""
        self._require_object(body_id)
        return self._fixed[body_id]

    def object_pose(self, body_id: int) -> np.ndarray:
        """(4, 4) T_world_obj of a body's object frame (PyBullet's COM offset undone)."""
        return bodies.object_pose(self.client, body_id)

    def set_object_pose(self, body_id: int, T_world_obj: np.ndarray) -> None:
        """Teleport an object so its object frame is at T_world_obj (4, 4), with zero velocity."""
        self._require_object(body_id)
        bodies.set_object_pose(self.client, body_id, check_transform(T_world_obj, "T_world_obj"))

    # ------------------------------------------------------------------ physics
    def step(self, n: int = 1) -> None:
        """Advance the simulation by n fixed time steps."""
        for _ in range(int(n)):
            self.client.stepSimulation()

    def settle(self, max_steps: int = 2000, lin_tol: float = 2e-3, ang_tol: float = 2e-2,
               quiet_steps: int = 10) -> int:
        """Step until every free object moves slower than lin_tol (m/s) and ang_tol (rad/s) for
        ``quiet_steps`` consecutive steps, or max_steps; the arm holds its joints. Returns steps taken."""
        self.panda.command_arm(self.panda.arm_q())
        free = [b for b in self._models if not self._fixed[b]]
        quiet = 0
        for k in range(1, int(max_steps) + 1):
            self.client.stepSimulation()
            v = np.array([self.client.getBaseVelocity(b) for b in free]).reshape(-1, 2, 3)   # (B, lin/ang, 3)
            speed = np.linalg.norm(v, axis=2)
            at_rest = bool(np.all(speed[:, 0] < lin_tol) and np.all(speed[:, 1] < ang_tol))
            quiet = quiet + 1 if at_rest else 0
            if quiet >= quiet_steps:
                return k
        return int(max_steps)

    def save_state(self) -> int:
        """Snapshot the whole simulation in memory (PyBullet saveState); returns a state id.

        Restore it only while the same bodies exist (no objects added or removed since)."""
        return self.client.saveState()

    def restore_state(self, state_id: int) -> None:
        """Return to a :meth:`save_state` snapshot; the arm and finger motors then hold the restored joints."""
        self.client.restoreState(stateId=state_id)
        self.panda.command_arm(self.panda.arm_q())
        self.panda.command_fingers(width=self.panda.finger_width())

    # ------------------------------------------------------------------ sensing
    def render(self, T_base_cam: np.ndarray, visible_bodies=None, noise: bool = False) -> Observation:
        """Render from an arbitrary camera pose (4, 4) without moving the arm.

        visible_bodies: body ids to draw (None = all); others are made transparent for this frame
        only (TinyRenderer skips alpha-0 shapes, also in the segmentation). noise: pass the frame through
        the sensor model (:func:`atap.sim.sensors.apply_sensor`). T_base_ee of the result is None.
        """
        T_base_cam = check_transform(T_base_cam, "T_base_cam")
        cfg = self.cfg
        hidden = [] if visible_bodies is None else [b for b in self.labels if b not in set(visible_bodies)]
        saved = self._hide(hidden)
        try:
            img = self.client.getCameraImage(
                cfg.width, cfg.height, viewMatrix=opengl_view_matrix(T_base_cam),
                projectionMatrix=opengl_projection_matrix(self.K, cfg.width, cfg.height, cfg.near, cfg.far),
                shadow=0, lightDirection=list(LIGHT_DIRECTION), renderer=pybullet.ER_TINY_RENDERER)
        finally:
            self._unhide(saved)
        h, w = cfg.height, cfg.width
        rgb = np.asarray(img[2], dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        depth = opengl_depth_to_metric(np.asarray(img[3], dtype=np.float64).reshape(h, w), cfg.near, cfg.far)
        seg = np.asarray(img[4], dtype=np.int32).reshape(h, w)  # body unique id, -1 = nothing
        depth[seg < 0] = np.nan
        if noise:
            depth, rgb = apply_sensor(depth.astype(np.float32), rgb, self.K, self.sensor, cfg.noise_scale, self.rng)
        labels = {b: l for b, l in self.labels.items() if b not in hidden}
        return Observation(rgb=rgb, depth=depth, K=self.K.copy(), T_base_cam=T_base_cam, T_base_ee=None,
                           sim=SimExtras(segmentation=seg, labels=labels))

    def _hide(self, body_ids) -> list[tuple[int, int, int, tuple]]:
        """Make all visual shapes of ``body_ids`` transparent; returns what :meth:`_unhide` restores."""
        saved = []
        for b in body_ids:
            shape_idx: dict[int, int] = defaultdict(int)
            for d in self.client.getVisualShapeData(b):
                saved.append((b, d[1], shape_idx[d[1]], d[7]))
                shape_idx[d[1]] += 1
            for link in {d[1] for d in self.client.getVisualShapeData(b)}:
                self.client.changeVisualShape(b, link, rgbaColor=[0.0, 0.0, 0.0, 0.0])
        return saved

    def _unhide(self, saved) -> None:
        for b, link, k, rgba in saved:
            self.client.changeVisualShape(b, link, shapeIndex=k, rgbaColor=list(rgba))

    # ------------------------------------------------------------------ contacts (grasp execution)
    def robot_contact_force(self, bodies) -> tuple[float, int, int]:
        """(normal force N, robot link, body) of the strongest robot contact with one of ``bodies`` now
        ((0, -1, -1) when none)."""
        c, robot = self.client, self.robot_id
        pts = [(pt[9], pt[3], b) for b in bodies for pt in c.getContactPoints(bodyA=robot, bodyB=b)]
        return max(pts, default=(0.0, -1, -1))

    def robot_penetration(self, body_id: int) -> float:
        """Deepest penetration (m, >= 0) of any robot link into body ``body_id`` at the current joints."""
        pts = self.client.getClosestPoints(self.robot_id, body_id, 0.0)
        return max([0.0] + [-float(pt[8]) for pt in pts])

    def finger_contact_points(self, target_id: int) -> list[np.ndarray]:
        """Per finger (left, right): (K_i, 3) contact points on body ``target_id`` now (world frame)."""
        c = self.client
        return [np.array([pt[6] for pt in c.getContactPoints(bodyA=self.robot_id, bodyB=target_id, linkIndexA=link)],
                         dtype=float).reshape(-1, 3) for link in FINGER_LINKS]

    def set_occupied_voxels(self, centres: np.ndarray, size: float, ignore_links=()) -> None:
        """Replace the static occupancy obstacle with cubes of edge ``size`` (m) at centres (N, 3) (N = 0
        removes it): known occupied space, e.g. a perception stack's voxelised point cloud. Arm
        collision checks treat it like an object, except for the Panda links in ``ignore_links``
        (a caller that checks the hand against the points itself passes the hand and finger links).
        It has no visual shape, so it never shows in rendered images. PyBullet cannot free a collision
        shape once a body has used it, so each call keeps about 30 kB per 1000 cubes."""
        for body in self._occupancy[0]:
            self.client.removeBody(body)
        self._occupancy = (bodies.spawn_voxel_obstacles(self.client, centres, size),
                           frozenset(int(k) for k in ignore_links))

    def _arm_in_collision(self, exclude=()) -> bool:
        """True when an arm link is within arm_clearance of the table, an object, the occupancy
        obstacle (:meth:`set_occupied_voxels`) or itself."""
        margin = self.cfg.arm_clearance
        others = [self.table_id] + [b for b in self._models if b not in set(exclude)]
        if self.panda.contacts_with(others, margin) or self.panda.self_collisions(margin):
            return True
        occupied, ignored = self._occupancy
        return any(link not in ignored for link, _, _ in self.panda.contacts_with(occupied, margin))

