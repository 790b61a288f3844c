"""Seeded benchmark scenes (atap.sim.scenes), GT grasp solvability and o_aff (atap.sim.gt_visibility)."""

from __future__ import annotations

import collections

import numpy as np
import pytest
import trimesh

from atap.errors import ConfigError
from atap.geometry.transforms import apply, make_T
from atap.sim import layout
from atap.sim.grasp_exec import execute_grasp
from atap.sim.gt_grasps import gt_affordance_grasps
from atap.sim.gt_visibility import o_aff_bin, occlusion_o_aff
from atap.sim.model import ObjectModel, Part
from atap.sim.objects import make_mug
from atap.sim.scene_types import OCCLUSION_MODES, TASKS, SceneConfig
from atap.sim.scenes import _draw_mode, make_cake_stand, sample_scene
from atap.sim.world import World

TASK_SEEDS = {"mug-pour": 3, "knife-cut": 1, "scissors-cut": 2}


def _poses(world):
    return np.array([world.object_pose(b) for b in world.object_ids])


@pytest.fixture(scope="module")
def scenes():
    """task -> (world, scene), built once; closed at the end."""
    out = {task: sample_scene(task, seed, cache_dir="") for task, seed in TASK_SEEDS.items()}   # drawn, not cached
    yield out
    for world, _ in out.values():
        world.close()


# ---------------------------------------------------------------------- determinism
def test_same_seed_same_scene_different_seed_different_scene(scenes):
    world_a, scene_a = scenes["mug-pour"]
    world_b, scene_b = sample_scene("mug-pour", TASK_SEEDS["mug-pour"], cache_dir="")
    world_c, scene_c = sample_scene("mug-pour", TASK_SEEDS["mug-pour"] + 1, cache_dir="")
    try:
        assert scene_a.attempt == scene_b.attempt and scene_a.mode == scene_b.mode
        names = [[w.model(b).name for b in w.object_ids] for w in (world_a, world_b)]
        assert names[0] == names[1]
        np.testing.assert_allclose(_poses(world_a), _poses(world_b), atol=1e-6)
        assert scene_a.o_aff == pytest.approx(scene_b.o_aff, abs=1e-9)
        d_a, d_b = world_a.observe().depth, world_b.observe().depth
        np.testing.assert_array_equal(np.isnan(d_a), np.isnan(d_b))
        np.testing.assert_allclose(d_a[~np.isnan(d_a)], d_b[~np.isnan(d_b)], atol=1e-6)
        d_c = world_c.observe().depth
        assert not np.array_equal(np.nan_to_num(d_a), np.nan_to_num(d_c))
        assert not np.allclose(world_c.object_pose(scene_c.target_id), world_a.object_pose(scene_a.target_id),
                               atol=1e-3)
    finally:
        world_b.close()
        world_c.close()


def test_mode_is_drawn_per_seed_with_the_configured_shares():
    cfg = SceneConfig()
    for task in TASKS.values():
        modes = [_draw_mode(task, seed, cfg) for seed in range(600)]
        assert modes == [_draw_mode(task, seed, cfg) for seed in range(600)]
        count = collections.Counter(modes)
        for mode, p in cfg.weights_for(task.category).items():
            assert abs(count[mode] / 600 - p) < 0.07, (task.task_id, mode, count)
        assert set(count) <= set(OCCLUSION_MODES)
    assert "pose" not in {_draw_mode(TASKS["knife-cut"], s, cfg) for s in range(200)}


# ---------------------------------------------------------------------- scene contents
@pytest.mark.parametrize("task", list(TASK_SEEDS))
def test_scene_contents_visibility_and_solvability(scenes, task):
    world, scene = scenes[task]
    cfg = SceneConfig()
    assert cfg.n_clutter[0] <= len(scene.clutter_ids) <= cfg.n_clutter[1]
    assert set(scene.occluder_ids) <= set(scene.clutter_ids)
    assert world.model(scene.target_id).category == TASKS[task].category
    assert (scene.support_id is not None) == (task != "mug-pour")
    seg = world.observe().sim.segmentation
    assert np.sum(seg == scene.target_id) >= cfg.min_target_pixels
    assert 0.0 <= scene.o_aff <= 1.0 and scene.o_aff_bin in ("low", "moderate", "high")
    o_aff, _, v_ref = occlusion_o_aff(world, scene.target_id, world.camera_pose())
    assert o_aff == pytest.approx(scene.o_aff) and v_ref > 0
    assert scene.gt_grasp is not None        # executed with GS and FGS by the sampler
    assert gt_affordance_grasps(world, scene.target_id, scene.seed, max_checked=30, max_feasible=1)


@pytest.mark.parametrize("task", list(TASK_SEEDS))
def test_everything_rests_on_the_table(scenes, task):
    """Nothing below the table top or past its edges, and nothing moves in 0.5 s of further physics."""
    world, _ = scenes[task]
    cx, cy = layout.TABLE_CENTER_XY
    sx, sy = layout.TABLE_SIZE
    for b in world.object_ids:
        v = apply(world.object_pose(b), world.model(b).mesh.vertices)
        assert v[:, 2].min() > -0.004, (world.model(b).name, v[:, 2].min())
        assert np.all(v[:, 0] > cx - sx / 2) and np.all(v[:, 0] < cx + sx / 2), world.model(b).name
        assert np.all(np.abs(v[:, 1] - cy) < sy / 2), world.model(b).name
    state = world.save_state()
    before = _poses(world)
    world.step(120)
    moved = np.linalg.norm(_poses(world)[:, :3, 3] - before[:, :3, 3], axis=1)
    world.restore_state(state)
    assert moved.max() < 0.003, moved


def test_config_and_task_errors():
    with pytest.raises(ConfigError):
        sample_scene("cup-drink", 0)
    with pytest.raises(ConfigError):
        SceneConfig(n_clutter=(5, 3))
    with pytest.raises(ConfigError):
        SceneConfig(mode_weights={"knife": {"pose": 1.0}})
    with pytest.raises(ConfigError):
        SceneConfig(mode_weights={"mug": {"shelf": 1.0}})


# ---------------------------------------------------------------------- o_aff
def _mug_facing_camera(world: World) -> int:
    """An upright mug at (0.55, 0.10) whose handle points at the initial camera's ground point."""
    mug = make_mug(np.random.default_rng(4))
    xy = np.array([0.55, 0.10])
    to_cam = layout.INITIAL_CAMERA_EYE[:2] - xy
    yaw = np.arctan2(to_cam[1], to_cam[0])
    R = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])[:3, :3]
    return world.add_object(mug, make_T(R, np.r_[xy, 0.0]), fixed=True)


def _shelf(size=(0.14, 0.14, 0.01)) -> ObjectModel:
    box = trimesh.creation.box(extents=size)
    return ObjectModel("shelf", "box", [Part("body", box, [box.copy()])], mass=0.5)


def test_o_aff_planted_unoccluded_stand_and_shelf():
    with World() as world:
        world.move_to_initial_view()
        mug = _mug_facing_camera(world)
        T_cam = world.camera_pose()
        o_free, v_full, v_ref = occlusion_o_aff(world, mug, T_cam)
        assert v_ref > 100 and o_free < 0.3 and o_aff_bin(o_free) == "low"

        # a far-away tall object does not change it
        far = world.add_object(_shelf((0.05, 0.05, 0.25)), make_T(t=[0.40, -0.22, 0.125]), fixed=True)
        assert occlusion_o_aff(world, mug, T_cam)[0] == pytest.approx(o_free, abs=0.02)
        world.remove_object(far)

        # a cake stand beside the mug whose plate is over the handle's sight lines
        aff = world.affordance_points_world(mug)
        c = aff.mean(axis=0)
        h = 0.16
        s = (T_cam[2, 3] - h) / (T_cam[2, 3] - c[2])            # where the sight line of c crosses z = h
        plate_xy = T_cam[:2, 3] + s * (c[:2] - T_cam[:2, 3])
        heading = c[:2] - world.object_pose(mug)[:2, 3]
        lateral = np.array([-heading[1], heading[0]]) / np.linalg.norm(heading)
        stand = world.add_object(make_cake_stand(np.random.default_rng(0), h, 0.11),
                                 make_T(t=np.r_[plate_xy + 0.06 * lateral, 0.0]), fixed=True)
        o_stand = occlusion_o_aff(world, mug, T_cam)[0]
        assert o_stand >= 0.6 and o_aff_bin(o_stand) == "high", o_stand
        world.remove_object(stand)

        # a shelf board straight over the handle
        world.add_object(_shelf(), make_T(t=np.r_[c[:2], 0.17]), fixed=True)
        o_shelf = occlusion_o_aff(world, mug, T_cam)[0]
        assert o_shelf >= 0.9, o_shelf


def test_cake_stand_stands():
    stand = make_cake_stand(np.random.default_rng(1), 0.15, 0.10)
    assert stand.mesh.bounds[1, 2] == pytest.approx(0.15 + stand.params["plate_thickness"], abs=1e-6)
    assert np.ptp(stand.mesh.vertices[:, 0]) == pytest.approx(0.20, abs=1e-3)
    with World() as world:
        body = world.add_object(stand, make_T(t=[0.5, 0.0, 0.001]))
        world.settle(600)
        T = world.object_pose(body)
        assert T[2, 2] > 0.999 and abs(T[2, 3]) < 0.003


# ---------------------------------------------------------------------- GT grasps execute
@pytest.mark.parametrize("task", ["scissors-cut", "knife-cut"])
def test_gt_affordance_grasp_executes_with_gs_and_fgs(task):
    """On an isolated target (no clutter) a GT affordance grasp — through a scissors loop, on the knife
    handle — yields GS and FGS when executed."""
    cfg = SceneConfig(n_clutter=(0, 0), check_solvable=False, mode_weights={TASKS[task].category: {"none": 1.0}})
    world, scene = sample_scene(task, 5, scene_cfg=cfg)
    try:
        grasps = gt_affordance_grasps(world, scene.target_id, max_checked=30, max_feasible=2)
        assert grasps
        state = world.save_state()
        outcomes = []
        for g in grasps:
            world.restore_state(state)
            outcomes.append(execute_grasp(world, g.T_base_grasp, g.width, scene.target_id))
            if outcomes[-1].fgs:
                break
        assert any(o.gs and o.fgs for o in outcomes), [o.to_dict() for o in outcomes]
    finally:
        world.close()


# ---------------------------------------------------------------------- distribution (slow)
@pytest.mark.slow
@pytest.mark.parametrize("task", list(TASKS))
def test_o_aff_distribution_over_seeds_0_99(task):
    """The benchmark's occlusion mix: at least 25 % high and 20 % low o_aff over seeds 0-99."""
    bins = collections.Counter()
    for seed in range(100):
        world, scene = sample_scene(task, seed)
        bins[scene.o_aff_bin] += 1
        world.close()
    assert bins["high"] >= 25 and bins["low"] >= 20, dict(bins)
