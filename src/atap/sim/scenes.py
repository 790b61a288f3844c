"""Seeded cluttered scenes for the three benchmark tasks (paper Sec. V.A).

``sample_scene(task, seed)`` builds a :class:`~atap.sim.world.World` with the task's target at a
random pose (mugs may lie on their side; knives and scissors rest on a 5 cm support rail), 4–8
clutter objects of which a random share is placed on the camera side of the affordance to
occlude it from the initial top-down view, settles the physics, and rejects scenes no method
could solve (target not visible from the initial view, or no collision-free reachable grasp on
the GT affordance — checked with GT, as active_grasp does). Every random draw comes from
``numpy.random.default_rng([seed, attempt])``, so a seed always gives the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from atap.errors import ConfigError
from atap.geometry.transforms import apply, invert, make_T
from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP
from atap.sim import layout
from atap.sim.gt_visibility import o_aff_bin, occlusion_o_aff
from atap.sim.model import ObjectModel, Part
from atap.sim.objects import make_bottle, make_clutter, make_target
from atap.sim.world import World, WorldConfig


@dataclass(frozen=True)
class TaskDef:
    """A benchmark task: the target category, its affordance part and a canonical instruction."""

    task_id: str
    category: str
    affordance: str
    instruction: str


TASKS: dict[str, TaskDef] = {
    "mug-pour": TaskDef("mug-pour", "mug", "handle", "pour some water"),
    "knife-cut": TaskDef("knife-cut", "knife", "handle", "cut the bread"),
    "scissors-cut": TaskDef("scissors-cut", "scissors", "loop", "cut the paper"),
}


@dataclass(frozen=True)
class SceneConfig:
    """How scenes are drawn."""

    n_clutter: tuple[int, int] = (4, 8)
    """Inclusive range of the number of clutter objects."""
    p_occlude: float = 0.55
    """Probability that a scene places occluders on the camera side of the affordance."""
    n_occluders: tuple[int, int] = (1, 3)
    """Inclusive range of occluders in such a scene (taken from the clutter count)."""
    p_mug_on_side: float = 0.25
    """Probability that a mug lies on its side (random roll about its axis)."""
    min_target_pixels: int = 150
    """The target must cover at least this many pixels of the initial view."""
    check_solvable: bool = True
    """Reject scenes without a collision-free, reachable grasp on the GT affordance."""
    max_attempts: int = 25
    """Attempts (each a fresh draw) before giving up with an error."""
    settle_steps: int = 1500
    """Maximum physics steps to let the scene come to rest."""

    def __post_init__(self):
        lo, hi = self.n_clutter
        if not 0 <= lo <= hi:
            raise ConfigError(f"n_clutter={self.n_clutter}: need 0 <= low <= high")
        if not 0.0 <= self.p_occlude <= 1.0 or not 0.0 <= self.p_mug_on_side <= 1.0:
            raise ConfigError("p_occlude and p_mug_on_side must lie in [0, 1]")
        if self.max_attempts < 1:
            raise ConfigError("max_attempts must be >= 1")


@dataclass
class Scene:
    """What was sampled: ids, the target's model and GT, and the initial occlusion o_aff."""

    task: TaskDef
    seed: int
    attempt: int
    target_id: int
    clutter_ids: list[int]
    support_id: int | None
    o_aff: float
    occluded_mode: bool
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def o_aff_bin(self) -> str:
        return o_aff_bin(self.o_aff)

    def summary(self) -> dict:
        """JSON-able summary."""
        return {"task": self.task.task_id, "seed": self.seed, "attempt": self.attempt, "o_aff": round(self.o_aff, 4),
                "o_aff_bin": self.o_aff_bin, "n_clutter": len(self.clutter_ids), "occluded_mode": self.occluded_mode,
                "rejected": dict(self.rejected)}


class SceneRejected(Exception):
    """Internal: the drawn scene is unusable; the reason names why (counted in Scene.rejected)."""


def _footprint_radius(model: ObjectModel, R: np.ndarray) -> float:
    v = model.mesh.vertices @ R.T
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def _rest_on(model: ObjectModel, R: np.ndarray, xy: np.ndarray, z_surface: float) -> np.ndarray:
    """Pose with rotation R whose lowest vertex sits 1 mm above z_surface at (x, y)."""
    zmin = float(np.min((model.mesh.vertices @ R.T)[:, 2]))
    return make_T(R, np.array([xy[0], xy[1], z_surface - zmin + 0.001]))


def _box_model(name: str, extent: np.ndarray, rgba=(0.55, 0.55, 0.6, 1.0), category: str = "support") -> ObjectModel:
    box = trimesh.creation.box(extents=extent)
    box.apply_translation([0.0, 0.0, extent[2] / 2])
    return ObjectModel(name=name, category=category, parts=[Part("body", box, [box.copy()])], rgba=rgba, mass=1.0)


def _tall_box(rng: np.random.Generator) -> ObjectModel:
    """Packaging box (cereal/tea box) 12–24 cm tall: a typical occluder."""
    ext = np.array([rng.uniform(0.05, 0.14), rng.uniform(0.03, 0.07), rng.uniform(0.12, 0.24)])
    rgba = tuple(float(c) for c in np.r_[rng.uniform(0.2, 0.95, 3), 1.0])
    m = _box_model("tall_box", ext, rgba, category="box")
    m.mass = float(rng.uniform(0.15, 0.5))
    return m


def _occluder(rng: np.random.Generator) -> ObjectModel:
    return _tall_box(rng) if rng.random() < 0.6 else make_bottle(rng)


class _Placer:
    """Non-overlapping placement: clutter as discs, the target as its exact xy footprint points."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        self.lo, self.hi = lo, hi
        self.discs: list[tuple[np.ndarray, float]] = []
        self.footprint = np.zeros((0, 2))

    def free(self, xy: np.ndarray, r: float, margin: float = 0.008) -> bool:
        if np.any(xy < self.lo[:2] - 0.08) or np.any(xy > self.hi[:2] + 0.08):
            return False
        if len(self.footprint) and np.min(np.linalg.norm(self.footprint - xy, axis=1)) < r + margin:
            return False
        return all(np.linalg.norm(xy - c) >= r + rc + margin for c, rc in self.discs)

    def add(self, xy: np.ndarray, r: float) -> None:
        self.discs.append((np.asarray(xy, float), r))

    def add_footprint(self, points_xy: np.ndarray) -> None:
        self.footprint = np.concatenate([self.footprint, points_xy])


def _target_rotation(task: TaskDef, rng: np.random.Generator, cfg: SceneConfig) -> tuple[np.ndarray, bool]:
    yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))
    if task.category == "mug" and rng.random() < cfg.p_mug_on_side:
        roll = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi))   # handle direction about the axis
        return (yaw * Rotation.from_euler("x", np.pi / 2) * roll).as_matrix(), True
    return yaw.as_matrix(), False


def _support_for(model: ObjectModel, R: np.ndarray) -> tuple[ObjectModel, np.ndarray]:
    """A rail of height SUPPORT_HEIGHT under the object's long axis (narrower than its handle),
    and the rail's yaw rotation. Fingers closing on the handle pass beside the rail."""
    v = model.mesh.vertices
    length = float(np.ptp(v[:, 0]))
    width = 0.010
    rail = _box_model("support", np.array([0.8 * length, width, layout.SUPPORT_HEIGHT]))
    return rail, R


def _place_target(world: World, task: TaskDef, model: ObjectModel, rng: np.random.Generator, placer: _Placer,
                  cfg: SceneConfig) -> tuple[int, int | None, bool]:
    R, on_side = _target_rotation(task, rng, cfg)
    r = _footprint_radius(model, R)
    lo, hi = layout.WORKSPACE_MIN[:2] + r, layout.WORKSPACE_MAX[:2] - r
    xy = rng.uniform(lo, np.maximum(hi, lo + 1e-3))
    placer.add_footprint((model.mesh.vertices @ R.T)[:, :2] + xy)
    support_id = None
    z = 0.0
    if task.category in ("knife", "scissors"):
        rail, R_rail = _support_for(model, R)
        v = model.mesh.vertices
        centre_x = float((v[:, 0].max() + v[:, 0].min()) / 2)
        T_obj = make_T(R, np.r_[xy, 0.0])
        rail_xy = apply(T_obj, np.array([[centre_x, 0.0, 0.0]]))[0, :2]
        support_id = world.add_object(rail, make_T(R_rail, np.r_[rail_xy, 0.0]), fixed=True)
        z = layout.SUPPORT_HEIGHT
    target_id = world.add_object(model, _rest_on(model, R, xy, z))
    return target_id, support_id, on_side


def _place_clutter(world: World, models: list[ObjectModel], occluders: list[ObjectModel], aff_xy: np.ndarray,
                   rng: np.random.Generator, placer: _Placer) -> list[int]:
    """Occluders go on the camera side of the affordance (between it and the camera's ground
    point, a few cm away); the rest anywhere free in the workspace."""
    ids = []
    cam_xy = layout.INITIAL_CAMERA_EYE[:2]
    toward = cam_xy - aff_xy
    toward = toward / max(np.linalg.norm(toward), 1e-6)
    for m in occluders:
        R = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
        r = _footprint_radius(m, R)
        for k in range(40):
            lateral = np.array([-toward[1], toward[0]]) * rng.uniform(-0.04, 0.04)
            xy = aff_xy + toward * (r + 0.005 + 0.002 * k + rng.uniform(0.0, 0.02)) + lateral
            if placer.free(xy, r, margin=0.004):
                placer.add(xy, r)
                ids.append(world.add_object(m, _rest_on(m, R, xy, 0.0)))
                break
    for m in models:
        R = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
        r = _footprint_radius(m, R)
        for _ in range(60):
            xy = rng.uniform(layout.WORKSPACE_MIN[:2] - 0.08, layout.WORKSPACE_MAX[:2] + 0.08)
            if placer.free(xy, r):
                placer.add(xy, r)
                ids.append(world.add_object(m, _rest_on(m, R, xy, 0.0)))
                break
    return ids


def _surface_points(world: World, body: int, n: int, seed: int) -> np.ndarray:
    mesh = world.model(body).mesh
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return apply(world.object_pose(body), np.asarray(pts))


def gt_affordance_grasps(world: World, target_id: int, seed: int = 0, max_checked: int = 25) -> list:
    """Collision-free, reachable grasps on the GT affordance (GT meshes; evaluation/oracle only).

    Antipodal grasps on the GT target surface whose centre and both contacts lie within 1.5 cm of
    the GT affordance, with the hand's IK pose (and a 10 cm pre-grasp) reachable and collision-free.
    Returns the feasible GraspCandidates (at most ``max_checked`` are IK-checked).
    """
    from atap.grasping.antipodal import AntipodalGraspGenerator

    target = _surface_points(world, target_id, 4000, seed)
    others = [b for b in world.object_ids if b != target_id]
    scene = [_surface_points(world, b, 1500, seed) for b in others]
    c = target.mean(axis=0)
    gx, gy = np.meshgrid(np.linspace(-0.2, 0.2, 41), np.linspace(-0.2, 0.2, 41))
    scene.append(np.stack([gx.ravel() + c[0], gy.ravel() + c[1], np.zeros(gx.size)], axis=1))
    grasps = AntipodalGraspGenerator().generate(target, np.concatenate(scene), np.random.default_rng(seed))
    aff = cKDTree(world.affordance_points_world(target_id))
    on_aff = []
    for g in grasps:
        pts = np.vstack([g.center[None], g.contacts]) if g.contacts is not None else g.center[None]
        if np.all(aff.query(pts)[0] <= 0.015):
            on_aff.append(g)
    feasible = []
    for g in on_aff[:max_checked]:
        T_hand = g.T_base_grasp @ invert(T_HAND_GRASP)
        width = min(g.width + 0.01, PANDA_MAX_OPENING)
        pre = T_hand.copy()
        pre[:3, 3] -= 0.10 * g.approach
        ok = world.solve_hand_pose(T_hand, finger_width=width, exclude=(target_id,), pos_tol=0.005, ang_tol_deg=3.0).ok
        if ok and world.solve_hand_pose(pre, finger_width=width, pos_tol=0.005, ang_tol_deg=3.0).ok:
            feasible.append(g)
    return feasible


def _try_scene(task: TaskDef, seed: int, attempt: int, world_cfg: WorldConfig, cfg: SceneConfig,
               user_objects: list[ObjectModel]) -> tuple[World, Scene]:
    rng = np.random.default_rng([seed, attempt])
    world = World(world_cfg)
    try:
        world.move_to_initial_view()
        pool = [m for m in user_objects if m.category == task.category]
        model = pool[int(rng.integers(len(pool)))] if pool else make_target(task.category, rng)
        placer = _Placer(layout.WORKSPACE_MIN, layout.WORKSPACE_MAX)
        target_id, support_id, _ = _place_target(world, task, model, rng, placer, cfg)
        n = int(rng.integers(cfg.n_clutter[0], cfg.n_clutter[1] + 1))
        occluded = bool(rng.random() < cfg.p_occlude)
        n_occ = min(n, int(rng.integers(cfg.n_occluders[0], cfg.n_occluders[1] + 1))) if occluded else 0
        clutter_pool = [m for m in user_objects if m.category != task.category]
        rest = []
        for _ in range(n - n_occ):
            if clutter_pool and rng.random() < 0.5:
                rest.append(clutter_pool[int(rng.integers(len(clutter_pool)))])
            else:
                rest.append(make_clutter(rng))
        aff_xy = world.affordance_points_world(target_id).mean(axis=0)[:2]
        clutter_ids = _place_clutter(world, rest, [_occluder(rng) for _ in range(n_occ)], aff_xy, rng, placer)
        world.settle(cfg.settle_steps)
        _check_scene(world, target_id, cfg)
        o_aff, _, _ = occlusion_o_aff(world, target_id, world.camera_pose())
        return world, Scene(task, seed, attempt, target_id, clutter_ids, support_id, o_aff, occluded)
    except BaseException:
        world.close()
        raise


def _check_scene(world: World, target_id: int, cfg: SceneConfig) -> None:
    T = world.object_pose(target_id)
    if not (layout.WORKSPACE_MIN[0] - 0.08 <= T[0, 3] <= layout.WORKSPACE_MAX[0] + 0.08
            and abs(T[1, 3]) <= layout.WORKSPACE_MAX[1] + 0.08 and T[2, 3] > -0.02):
        raise SceneRejected("target_left_workspace")
    seg = world.observe().sim.segmentation
    if int(np.sum(seg == target_id)) < cfg.min_target_pixels:
        raise SceneRejected("target_not_visible")
    if cfg.check_solvable and not gt_affordance_grasps(world, target_id, max_checked=10):
        raise SceneRejected("no_affordance_grasp")


def sample_scene(task: str, seed: int, world_cfg: WorldConfig | None = None, scene_cfg: SceneConfig | None = None,
                 objects_file: str | None = None) -> tuple[World, Scene]:
    """Sample the scene of ``task`` ("mug-pour", "knife-cut", "scissors-cut") for ``seed``.

    objects_file: YAML user-object spec; its objects of the task's category become the targets,
    the others join the clutter. Returns the world (camera at the initial top-down view) and the
    Scene; the caller owns the world (close it). Raises ConfigError for an unknown task and
    RuntimeError when no valid scene is found in ``max_attempts`` draws.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}")
    world_cfg = world_cfg or WorldConfig(seed=seed)
    cfg = scene_cfg or SceneConfig()
    user_objects: list[ObjectModel] = []
    if objects_file:
        from atap.sim.user_objects import load_user_objects

        user_objects = load_user_objects(objects_file)
    rejected: dict[str, int] = {}
    for attempt in range(cfg.max_attempts):
        try:
            world, scene = _try_scene(TASKS[task], seed, attempt, world_cfg, cfg, user_objects)
        except SceneRejected as e:
            rejected[str(e)] = rejected.get(str(e), 0) + 1
            continue
        scene.rejected = rejected
        return world, scene
    raise RuntimeError(f"no valid {task} scene for seed {seed} in {cfg.max_attempts} attempts; rejections: {rejected}")
