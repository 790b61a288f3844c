"""Seeded cluttered scenes for the three benchmark tasks (paper Sec. V.A).

``sample_scene(task, seed)`` builds a :class:`~atap.sim.world.World` with the task's target at a
random pose (mugs may lie on their side; knives and scissors rest on a 5 cm support rail) and
4–8 clutter objects, settles the physics, and rejects scenes no method could solve.

Occlusion. The paper's affordances are "occluded by surrounding clutter or the object's own
pose". Each seed draws one *occlusion mode* (``SceneConfig.mode_weights``, per target category):

* ``"none"``  — the affordance faces the initial camera's ground point and the clutter is kept off
  its sight lines (and 6 cm away from it): fully visible from the initial top-down view (low o_aff);
* ``"stand"`` — a cake stand (plate of radius 8–11 cm on a central column, 12–18 cm high) stands
  beside the target, its plate overhanging the affordance so that it hides a drawn share (40–100 %)
  of it from above; the affordance faces the robot and the column stands beside it, so it stays
  visible and graspable from the side, under the plate (mostly high, some moderate o_aff);
* ``"pose"``  — mugs only: the handle is turned away from the camera's ground point (the mug at
  least 15 cm off it, half of them lying on their side with the handle down at the table), so the
  mug's own body hides it (own-pose occlusion, moderate to high o_aff);
* ``"boxes"`` — 1–2 tall boxes / bottles stand next to the affordance (3 cm off), each where it
  hides the most of it (moderate to high where the target is far from the image centre, low near it);
* ``"bin"``   — the target stands in a deep bin (:mod:`atap.sim.walls`: four fixed boards 22–30 cm
  high, 3–5 cm beyond it along its long axis and 9–12 cm, room for the open hand, along its short
  one), its affordance turned toward the initial camera (±45°) behind the near board: only views
  looking down the opening see it. Not in the default weights (opt in with ``scene.mode_weights``);
* ``"shaft"`` — the narrowest well a grasp allows (:mod:`atap.sim.shaft`): fixed boards close around the
  corridor of the most vertical feasible GT grasp, slotted where the target passes and cut down where
  the arm passes. Opt-in, as "bin".

Occluders leave the affordance reachable: the scene is rejected unless the solvability check finds
a grasp the simulated hand can execute. ``atap scene stats --task T --seeds 0-99`` prints a task's
low / moderate / high o_aff mix; the slow test ``test_o_aff_distribution_over_seeds_0_99`` requires
at least 25 % high and 20 % low per task.

The mode is drawn from ``default_rng([seed])`` once per seed; rejected draws are resampled within
the same mode, so the modes' shares do not depend on which scenes happen to be rejected.

Rejection (``Scene.rejected`` counts the reasons): anything left moving or off the table after
settling, the target not visible in the initial view, no feasible grasp on the GT affordance
(:func:`~atap.sim.gt_grasps.gt_affordance_grasps`, the simulator's own planner on the GT meshes:
``no_affordance_grasp``), or, with ``SceneConfig.verify_by_execution`` (default), none of the
``gt_candidates`` best of them giving GS and FGS in each of ``gt_trials`` executions from the
saved state (``gt_grasp_slip``, ``gt_grasp_missed``, ... for the first failure). A scene counts as
solvable only when its GT grasp really works; it is kept as ``Scene.gt_grasp``. The accepted draw
is then rebuilt afresh (or from :mod:`atap.sim.scene_cache`), so no trial's physics history stays.
Every random draw of attempt ``a`` comes from ``numpy.random.default_rng([seed, a])``, so a seed
always gives the same scene.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from atap.errors import ConfigError
from atap.geometry.transforms import apply, make_T
from atap.sim import layout
from atap.sim.backends import build_in_backend
from atap.sim.clutter import box_model, make_cake_stand, make_occluder
from atap.sim.grasp_exec import GraspExecConfig
from atap.sim.gt_antipodal import GTGrasp
from atap.sim.gt_grasps import executed_gt_grasp, gt_affordance_grasps
from atap.sim.gt_visibility import occlusion_o_aff
from atap.sim.model import ObjectModel
from atap.sim.objects import make_clutter, make_target
from atap.sim.occlusion import hidden_by, ray_xy_at, reference_visible, shadows
from atap.sim.scene_cache import SceneCache, default_cache_dir, scene_key
from atap.sim.scene_types import TASKS, Scene, SceneConfig, TaskDef
from atap.sim.placer import Placer
from atap.sim.shaft import pick_grasp, place_shaft
from atap.sim.walls import place_bin
from atap.sim.world import World, WorldConfig

#: (width, height) in whose pixels SceneConfig.min_target_pixels is counted (the camera of the scene set's
#: first pinning; other resolutions scale the count by their image area).
REFERENCE_IMAGE = (360, 240)
#: WorldConfig fields of the sensor model, which no draw reads (see :func:`scene_world_dict`).
SENSOR_FIELDS = ("sensor", "sensor_params", "noise_scale", "seed")
BACKEND_FIELDS = ("backend", "render_device")   #: scenes are drawn in PyBullet whatever the backend


class SceneRejected(Exception):
    """Internal: the drawn scene is unusable; the reason names why (counted in Scene.rejected)."""


# ============================================================================ models
def _footprint_radius(model: ObjectModel, R: np.ndarray) -> float:
    v = model.mesh.vertices @ R.T
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def _rest_on(model: ObjectModel, R: np.ndarray, xy: np.ndarray, z_surface: float) -> np.ndarray:
    """Pose with rotation R whose lowest vertex sits 1 mm above z_surface at (x, y)."""
    zmin = float(np.min((model.mesh.vertices @ R.T)[:, 2]))
    return make_T(R, np.array([xy[0], xy[1], z_surface - zmin + 0.001]))


# ============================================================================ placement
def _draw_mode(task: TaskDef, seed: int, cfg: SceneConfig) -> str:
    w = cfg.weights_for(task.category)
    modes = list(w)
    return modes[int(np.random.default_rng([seed]).choice(len(modes), p=[w[m] for m in modes]))]


def _affordance_heading(model: ObjectModel) -> float:
    """Direction (rad, object frame xy) from the object's centre to its affordance's centre."""
    d = model.affordance_points[:, :2].mean(axis=0) - model.mesh.vertices[:, :2].mean(axis=0)
    return float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-4 else 0.0


def _target_rotation(task: TaskDef, model: ObjectModel, mode: str, rng: np.random.Generator, cfg: SceneConfig,
                     xy: np.ndarray) -> np.ndarray:
    """Target orientation: a yaw that turns the affordance (its heading from the object's centre)

    * "none": toward the initial camera's ground point (±80°), so the body does not hide it;
    * "pose": away from it (±30°), so the body hides it (own-pose occlusion);
    * "stand": toward the robot (±60°), where the hand can come in under the plate (a hand reaching
      back toward the robot is out of the Panda's reach);
    * "boxes": anywhere.

    Mugs lie on their side with probability p_mug_on_side in the "boxes" mode and 0.5 in the "pose"
    mode: the handle then points along (cos ρ, 0, sin ρ) before the yaw, ρ = -(30–40)°, close to the
    rest pose of a lying mug, which rolls until its handle's end touches the table (a lying mug never
    keeps its handle up, so lying mugs always hide part of their handle under the body)."""
    eye = _camera_eye()
    heading = _affordance_heading(model) if len(model.affordance_points) else 0.0
    to_camera = np.arctan2(eye[1] - xy[1], eye[0] - xy[0])
    if mode == "none":
        yaw = to_camera + rng.uniform(-np.deg2rad(80), np.deg2rad(80)) - heading
    elif mode == "bin":
        yaw = to_camera + rng.uniform(-np.deg2rad(45), np.deg2rad(45)) - heading
    elif mode == "pose":
        yaw = to_camera + np.pi + rng.uniform(-np.pi / 6, np.pi / 6) - heading
    elif mode == "stand":
        yaw = np.arctan2(-xy[1], -xy[0]) + rng.uniform(-np.deg2rad(60), np.deg2rad(60)) - heading
    else:
        yaw = rng.uniform(-np.pi, np.pi)
    R_yaw = Rotation.from_euler("z", yaw)
    p_side = {"pose": 0.5, "boxes": cfg.p_mug_on_side}.get(mode, 0.0)
    if task.category != "mug" or rng.random() >= p_side:
        return R_yaw.as_matrix()
    roll = -rng.uniform(np.deg2rad(30), np.deg2rad(40))
    return (R_yaw * Rotation.from_euler("x", np.pi / 2) * Rotation.from_euler("z", roll)).as_matrix()


def _support_for(model: ObjectModel) -> ObjectModel:
    """A rail of height SUPPORT_HEIGHT and 1 cm width under the object's long (x) axis, 80 % of its
    length, centred under it. Fingers closing on a handle, or through a scissors loop, pass beside it."""
    length = float(np.ptp(model.mesh.vertices[:, 0]))
    return box_model("support", np.array([0.8 * length, 0.010, layout.SUPPORT_HEIGHT]))


def _place_target(world: World, task: TaskDef, model: ObjectModel, mode: str, rng: np.random.Generator,
                  placer: Placer, cfg: SceneConfig) -> tuple[int, int | None]:
    """Target at a random xy with its whole footprint inside the workspace box (5 cm slack)."""
    eye = _camera_eye()
    lo_ws, hi_ws = layout.WORKSPACE_MIN[:2] - 0.05, layout.WORKSPACE_MAX[:2] + 0.05
    for _ in range(100):
        xy = rng.uniform(layout.WORKSPACE_MIN[:2], layout.WORKSPACE_MAX[:2])
        if mode != "pose" or np.linalg.norm(xy - eye[:2]) >= 0.15:   # own-pose occlusion needs an oblique view
            break
    R = _target_rotation(task, model, mode, rng, cfg, xy)
    v = (model.mesh.vertices @ R.T)[:, :2]
    lo, hi = lo_ws - v.min(axis=0), hi_ws - v.max(axis=0)
    xy = np.where(lo <= hi, np.clip(xy, lo, hi), (lo + hi) / 2)
    placer.add_footprint((model.mesh.vertices @ R.T)[:, :2] + xy)
    support_id = None
    z = 0.0
    if task.category in ("knife", "scissors"):
        rail = _support_for(model)
        v = model.mesh.vertices
        centre_x = float((v[:, 0].max() + v[:, 0].min()) / 2)
        rail_xy = apply(make_T(R, np.r_[xy, 0.0]), np.array([[centre_x, 0.0, 0.0]]))[0, :2]
        support_id = world.add_object(rail, make_T(R, np.r_[rail_xy, 0.0]), fixed=True)
        z = layout.SUPPORT_HEIGHT
    target_id = world.add_object(model, _rest_on(model, R, xy, z))
    return target_id, support_id


def _camera_eye() -> np.ndarray:
    return np.asarray(layout.INITIAL_CAMERA_EYE, float)


def _place_stand(world: World, target_id: int, rng: np.random.Generator, placer: Placer,
                 cfg: SceneConfig) -> int:
    """A cake stand whose plate hides a drawn share of the affordance (of its V_ref points) from the
    initial camera while part of the target stays in view; its base and column keep clear of the
    target. Raises SceneRejected("stand_unplaceable") when no such spot is found."""
    eye = world.camera_pose()[:3, 3]
    aff = world.affordance_points_world(target_id)
    ref = aff[reference_visible(world, target_id)]
    tm = world.model(target_id)
    T_tgt = world.object_pose(target_id)
    tgt = apply(T_tgt, tm.mesh.vertices)
    top = float(tgt[:, 2].max())
    lo_h = max(cfg.stand_height[0], top + 0.03)
    h = float(rng.uniform(lo_h, max(cfg.stand_height[1], lo_h + 0.02)))
    R = float(rng.uniform(*cfg.stand_radius))
    model = make_cake_stand(rng, h, R)
    rb = model.params["base_radius"]
    if len(ref) == 0:
        raise SceneRejected("stand_unplaceable")
    c_aff = aff.mean(axis=0)
    aff_at_plate = ray_xy_at(ref, h, eye)              # sight lines of the affordance at the plate's height
    body = [p.visual for p in tm.parts if not p.is_affordance] or [tm.mesh]
    sample = apply(T_tgt, trimesh.sample.sample_surface(trimesh.util.concatenate(body), 400, seed=0)[0])
    tgt_at_plate = ray_xy_at(sample[sample[:, 2] < h], h, eye)   # the rest of the target, seen past the plate
    whole = apply(T_tgt, trimesh.sample.sample_surface(tm.mesh, 400, seed=1)[0])
    whole_at_plate = ray_xy_at(whole[whole[:, 2] < h], h, eye)
    pixels = _reference_pixels(world, target_id)
    heading = c_aff[:2] - tgt[:, :2].mean(axis=0)      # target centre → affordance: the hand's way in
    heading = heading / max(np.linalg.norm(heading), 1e-6)
    want = float(rng.uniform(*cfg.stand_cover))        # share of V_ref the stand is to hide
    for _ in range(150):
        # the plate's centre beside the affordance (40-140° off its heading): the column stays out of
        # the way of a hand coming in under the plate from the affordance's open side
        ang = rng.choice([-1.0, 1.0]) * rng.uniform(np.deg2rad(40), np.deg2rad(140))
        d = np.array([np.cos(ang) * heading[0] - np.sin(ang) * heading[1],
                      np.sin(ang) * heading[0] + np.cos(ang) * heading[1]])
        centre = aff_at_plate.mean(axis=0) + d * rng.uniform(0.3, 1.3) * R
        approx = np.mean(np.linalg.norm(aff_at_plate - centre, axis=1) < R)
        if not (want - 0.2 <= approx <= want + 0.35) or not placer.free(centre, rb, margin=0.01):
            continue
        seen = np.mean(np.linalg.norm(tgt_at_plate - centre, axis=1) > R + 0.005) if len(tgt_at_plate) else 1.0
        seen_px = pixels * np.mean(np.linalg.norm(whole_at_plate - centre, axis=1) > R + 0.005)
        if seen < 0.15 or seen_px < 1.1 * cfg.min_target_pixels:    # the target must stay recognisable
            continue
        T = make_T(t=np.r_[centre, 0.001])
        hidden = float(np.mean(hidden_by(ref, model, T, eye)))
        if want <= hidden <= want + 0.15:
            placer.add(centre, rb)
            return world.add_object(model, T)
    raise SceneRejected("stand_unplaceable")


def _place_boxes(world: World, target_id: int, n: int, rng: np.random.Generator, placer: Placer,
                 gap: float = 0.03) -> list[int]:
    """Up to ``n`` tall boxes / bottles right next to the target, each where it hides the most of the
    affordance (not yet hidden) from the initial camera among 16 random free spots around it. Each
    keeps ``gap`` (m) from the affordance, room for a finger."""
    eye = _camera_eye()
    aff = world.affordance_points_world(target_id)
    aff_xy = cKDTree(aff[:, :2])
    c = aff.mean(axis=0)[:2]
    toward = eye[:2] - c
    base = np.arctan2(toward[1], toward[0]) if np.linalg.norm(toward) > 0.02 else rng.uniform(-np.pi, np.pi)
    hidden = np.zeros(len(aff), bool)
    ids = []
    for _ in range(n):
        m = make_occluder(rng)
        best = None
        for _ in range(16):
            R = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
            r = _footprint_radius(m, R)
            ang = base + rng.normal(0.0, 0.9)
            d = np.array([np.cos(ang), np.sin(ang)])
            for step in np.arange(0.0, 0.10, 0.004):         # slide out from the affordance until free
                xy = c + d * (r + step)
                if placer.free(xy, r, margin=0.006) and aff_xy.query(xy)[0] >= r + gap:
                    T = _rest_on(m, R, xy, 0.0)
                    gain = int(np.sum(hidden_by(aff, m, T, eye) & ~hidden))
                    if best is None or gain > best[0]:
                        best = (gain, T, xy, r)
                    break
        if best is None:
            continue
        gain, T, xy, r = best
        placer.add(xy, r)
        hidden |= hidden_by(aff, m, T, eye)
        ids.append(world.add_object(m, T))
    return ids


def _place_clutter(world: World, models, n_wanted: int, target_id: int,
                   rng: np.random.Generator, placer: Placer, keep_out: float) -> list[int]:
    """The non-occluding clutter: anywhere free on the table around the workspace, ``keep_out`` from
    the affordance and off its sight lines to the initial camera (so only the designated occluders
    occlude). Objects that find no place are skipped; stops once ``n_wanted`` are placed."""
    eye = _camera_eye()
    aff = world.affordance_points_world(target_id)
    tree = cKDTree(aff[:, :2])
    ids = []
    lo, hi = layout.WORKSPACE_MIN[:2] - 0.10, layout.WORKSPACE_MAX[:2] + 0.10
    for m in models:                                   # an iterable of ObjectModels, consumed lazily
        if len(ids) >= n_wanted:
            break
        R = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
        r = _footprint_radius(m, R)
        height = float(np.ptp(m.mesh.vertices[:, 2]))
        for _ in range(80):
            xy = rng.uniform(lo, hi)
            if tree.query(xy)[0] < r + keep_out or not placer.free(xy, r):
                continue
            if shadows(xy, r, height, aff, eye):
                continue
            placer.add(xy, r)
            ids.append(world.add_object(m, _rest_on(m, R, xy, 0.0)))
            break
    return ids


# ============================================================================ sampling
def _try_scene(task: TaskDef, seed: int, attempt: int, mode: str, world_cfg: WorldConfig, cfg: SceneConfig,
               user_objects: list[ObjectModel], exec_cfg: GraspExecConfig, known: dict | None = None
               ) -> tuple[World, Scene]:
    """Draw attempt ``attempt``; known: {"gt_grasp": ...} of an accepted draw to rebuild (check skipped)."""
    rng = np.random.default_rng([seed, attempt])
    world = World(world_cfg)
    try:
        world.move_to_initial_view()
        pool = [m for m in user_objects if m.category == task.category]
        model = pool[int(rng.integers(len(pool)))] if pool else make_target(task.category, rng)
        placer = Placer()
        target_id, support_id = _place_target(world, task, model, mode, rng, placer, cfg)
        if not np.allclose(world.object_pose(target_id)[2, :3], [0.0, 0.0, 1.0], atol=1e-6):
            world.settle(cfg.settle_steps)      # a lying mug rolls onto its rest pose before clutter goes in
            _check_target_placed(world, target_id)
            placer.footprint = apply(world.object_pose(target_id), model.mesh.vertices)[:, :2]
        n = int(rng.integers(cfg.n_clutter[0], cfg.n_clutter[1] + 1))
        occluder_ids: list[int] = []
        if mode == "stand":
            occluder_ids = [_place_stand(world, target_id, rng, placer, cfg)]
        elif mode == "bin":
            occluder_ids = place_bin(world, target_id, rng, placer, cfg.bin_margin_long, cfg.bin_margin_short,
                                     cfg.bin_height, cfg.bin_wall_thickness) or []
            if not occluder_ids:
                raise SceneRejected("bin_unplaceable")
        elif mode == "shaft":
            grasp = pick_grasp(gt_affordance_grasps(world, target_id, seed, max_checked=30, max_feasible=6,
                                                    exec_cfg=exec_cfg))
            if grasp is None:
                raise SceneRejected("no_affordance_grasp")
            occluder_ids = place_shaft(world, target_id, support_id, grasp, rng, placer, cfg, exec_cfg) or []
            if not occluder_ids:
                raise SceneRejected("shaft_unplaceable")
        elif mode == "boxes":
            k = min(n, int(rng.integers(cfg.n_box_occluders[0], cfg.n_box_occluders[1] + 1)))
            occluder_ids = _place_boxes(world, target_id, k, rng, placer)
            if not occluder_ids:
                raise SceneRejected("boxes_unplaceable")
        clutter_pool = [m for m in user_objects if m.category != task.category]

        def rest():                               # drawn on demand; two spares for objects that find no place
            for _ in range(n - len(occluder_ids) + 2):
                if clutter_pool and rng.random() < 0.5:
                    yield clutter_pool[int(rng.integers(len(clutter_pool)))]
                else:
                    yield make_clutter(rng)
        clutter_ids = occluder_ids + _place_clutter(world, rest(), n - len(occluder_ids), target_id, rng, placer,
                                                    cfg.keep_out)
        if len(clutter_ids) < cfg.n_clutter[0]:
            raise SceneRejected("clutter_unplaceable")
        world.settle(cfg.settle_steps)
        gt_grasp = _check_scene(world, target_id, seed, cfg, exec_cfg, known)
        o_aff, _, _ = occlusion_o_aff(world, target_id, world.camera_pose())
        scene = Scene(task, seed, attempt, target_id, clutter_ids, support_id, o_aff, mode != "none",
                      mode=mode, occluder_ids=occluder_ids, gt_grasp=gt_grasp)
        return world, scene
    except BaseException:
        world.close()
        raise


def _check_target_placed(world: World, target_id: int) -> None:
    T = world.object_pose(target_id)
    if not (layout.WORKSPACE_MIN[0] - 0.08 <= T[0, 3] <= layout.WORKSPACE_MAX[0] + 0.08
            and abs(T[1, 3]) <= layout.WORKSPACE_MAX[1] + 0.08 and T[2, 3] > -0.02):
        raise SceneRejected("target_left_workspace")


def _check_at_rest(world: World, lin_tol: float = 0.01, ang_tol: float = 0.1) -> None:
    """Everything free is still and on the table top (nothing flying, falling or off the edge)."""
    cx, cy = layout.TABLE_CENTER_XY
    sx, sy = layout.TABLE_SIZE
    for b in world.object_ids:
        lin, ang = world.client.getBaseVelocity(b)
        if np.linalg.norm(lin) > lin_tol or np.linalg.norm(ang) > ang_tol:
            raise SceneRejected("not_at_rest")
        v = apply(world.object_pose(b), world.model(b).mesh.vertices)
        if (v[:, 2].min() < -0.005 or v[:, 0].mean() < cx - sx / 2 or v[:, 0].mean() > cx + sx / 2
                or abs(v[:, 1].mean() - cy) > sy / 2):
            raise SceneRejected("off_table")


def scene_world_dict(world_cfg: WorldConfig) -> dict:
    """The world fields a draw depends on: all but the sensor model's (the sampler reads noise-free
    renders only), so the worlds of a noise sweep share their scenes."""
    return {k: v for k, v in world_cfg.to_dict().items() if k not in SENSOR_FIELDS + BACKEND_FIELDS}


def _reference_pixels(world: World, target_id: int) -> float:
    """The target's pixels in the initial (noise-free) view, in units of the REFERENCE_IMAGE's pixels, so
    the scene set does not depend on the camera resolution or the sensor profile."""
    cfg = world.cfg
    seg = world.render(world.camera_pose()).sim.segmentation
    return float(np.sum(seg == target_id)) * (REFERENCE_IMAGE[0] * REFERENCE_IMAGE[1]) / (cfg.width * cfg.height)


def _check_scene(world: World, target_id: int, seed: int, cfg: SceneConfig, exec_cfg: GraspExecConfig,
                 known: dict | None) -> GTGrasp | None:
    """Rejects the draw (SceneRejected) or returns the GT grasp that proved it solvable (None when
    the solvability check is off; known["gt_grasp"] without any check when rebuilding an accepted draw)."""
    _check_target_placed(world, target_id)
    _check_at_rest(world)
    if _reference_pixels(world, target_id) < cfg.min_target_pixels:
        raise SceneRejected("target_not_visible")
    if known is not None or not cfg.check_solvable:
        return None if known is None else known["gt_grasp"]
    if not cfg.verify_by_execution:
        grasps = gt_affordance_grasps(world, target_id, seed, max_checked=30, max_feasible=1, exec_cfg=exec_cfg)
        if not grasps:
            raise SceneRejected("no_affordance_grasp")
        return grasps[0]
    grasp, outcome = executed_gt_grasp(world, target_id, seed, max_checked=30, exec_cfg=exec_cfg,
                                       candidates=cfg.gt_candidates, trials=cfg.gt_trials)
    if grasp is None:
        raise SceneRejected("no_affordance_grasp" if not outcome else f"gt_grasp_{outcome['reason']}")
    return grasp


def sample_scene(task: str, seed: int, world_cfg: WorldConfig | None = None, scene_cfg: SceneConfig | None = None,
                 objects_file: str | None = None, exec_cfg: GraspExecConfig | None = None,
                 cache_dir: str | None = None) -> tuple[World, Scene]:
    """Sample the scene of ``task`` ("mug-pour", "knife-cut", "scissors-cut") for ``seed``.

    objects_file: YAML user-object spec; its objects of the task's category become the targets,
    the others join the clutter. world_cfg.seed None (the default) takes ``seed``; exec_cfg: the grasp
    execution the solvability check plans for (GraspExecConfig defaults when None); cache_dir: a
    :class:`~atap.sim.scene_cache.SceneCache` directory (None: ``$ATAP_SCENE_CACHE`` when set, else no
    cache; ``""``: no cache; the result is the same).
    The accepted draw is built afresh after its check, so its physics carries no trial history.
    Returns the world (camera at the initial top-down view) and the Scene; the caller owns the world
    (close it). Raises ConfigError for an unknown task and RuntimeError when no valid scene is found
    in ``max_attempts`` draws.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}")
    world_cfg = world_cfg or WorldConfig()
    if world_cfg.seed is None:
        world_cfg = replace(world_cfg, seed=seed)
    cfg = scene_cfg or SceneConfig()
    exec_cfg = exec_cfg or GraspExecConfig()
    user_objects: list[ObjectModel] = []
    if objects_file:
        from atap.sim.user_objects import load_user_objects

        user_objects = load_user_objects(objects_file)
    mode = _draw_mode(TASKS[task], seed, cfg)
    if cache_dir is None:
        cache_dir = default_cache_dir()
    if cache_dir:
        cache = SceneCache(cache_dir)
        key = scene_key(task, seed, {"world": scene_world_dict(world_cfg), "scene": cfg.to_dict(),
                                     "exec": exec_cfg.to_dict()}, objects_file)
        with cache.locked(task, seed, key):
            known = cache.load(task, seed, key)
            if known is None:
                known = _accepted_draw(TASKS[task], seed, mode, world_cfg, cfg, user_objects, exec_cfg)
                cache.store(task, seed, key, known["attempt"], known["rejected"], known["gt_grasp"])
    else:
        known = _accepted_draw(TASKS[task], seed, mode, world_cfg, cfg, user_objects, exec_cfg)
    world, scene = _try_scene(TASKS[task], seed, known["attempt"], mode, world_cfg, cfg, user_objects, exec_cfg,
                              known)
    scene.rejected = dict(known["rejected"])
    return build_in_backend(world, scene)


def _accepted_draw(task: TaskDef, seed: int, mode: str, world_cfg: WorldConfig, cfg: SceneConfig,
                   user_objects: list[ObjectModel], exec_cfg: GraspExecConfig) -> dict:
    """{"attempt", "rejected", "gt_grasp"} of the first draw that passes every check."""
    rejected: dict[str, int] = {}
    for attempt in range(cfg.max_attempts):
        try:
            world, scene = _try_scene(task, seed, attempt, mode, world_cfg, cfg, user_objects, exec_cfg)
        except SceneRejected as e:
            rejected[str(e)] = rejected.get(str(e), 0) + 1
            continue
        world.close()
        return {"attempt": attempt, "rejected": rejected, "gt_grasp": scene.gt_grasp}
    raise RuntimeError(f"no valid {task.task_id} scene for seed {seed} ({mode} mode) in {cfg.max_attempts} "
                       f"attempts; rejections: {rejected}")
