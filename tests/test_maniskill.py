"""The backend seam and the ManiSkill3 backend (world.backend=maniskill3).

The config and error tests run everywhere. The rest need the extra ``atap[maniskill]`` and a Vulkan
driver (``ATAP_EXTRAS=1 make setup`` installs both as root); without them they skip and say why.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from atap.errors import ConfigError, MissingDependencyError
from atap.sim.world import WorldConfig


def _maniskill_missing() -> str | None:
    """Why the ManiSkill3 tests cannot run here, or None: the extra, and a Vulkan device for SAPIEN."""
    try:
        import mani_skill  # noqa: F401
        import sapien
    except ImportError as exc:
        return f"atap[maniskill] is not installed ({exc}); ATAP_EXTRAS=1 make setup installs it"
    try:
        sapien.render.RenderSystem()
    except RuntimeError as exc:
        return f"SAPIEN found no Vulkan device ({exc}); ATAP_EXTRAS=1 make setup installs Mesa's lavapipe as root"
    return None


_WHY = _maniskill_missing()
needs_maniskill = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))


def test_unknown_backend_is_a_config_error_listing_the_backends():
    with pytest.raises(ConfigError, match=r"backend='bullet3'.*\['pybullet', 'maniskill3'\]"):
        WorldConfig(backend="bullet3")
    with pytest.raises(ConfigError, match="render_device"):
        WorldConfig(backend="maniskill3", render_device="tpu")


def test_backend_without_the_extra_names_the_extra_and_the_mesa_step(monkeypatch):
    from atap.sim.maniskill import require_maniskill

    monkeypatch.setitem(sys.modules, "mani_skill", None)        # import mani_skill -> ImportError
    with pytest.raises(MissingDependencyError, match="requirements-maniskill.lock") as err:
        require_maniskill()
    assert "bookworm-backports" in str(err.value) and "mesa-vulkan-drivers" in str(err.value)


def test_no_vulkan_device_quotes_sapien_and_says_how_to_install_lavapipe():
    from atap.sim.maniskill import vulkan_error

    err = vulkan_error(RuntimeError("failed to find a rendering device"))
    assert isinstance(err, MissingDependencyError)
    assert "failed to find a rendering device" in str(err) and "lavapipe" in str(err)
    other = RuntimeError("something else")
    assert vulkan_error(other) is other


def test_the_draw_does_not_depend_on_the_backend():
    """Both backends share one PyBullet draw: the scene cache key leaves the backend out."""
    from atap.sim.scenes import scene_world_dict

    assert scene_world_dict(WorldConfig()) == scene_world_dict(WorldConfig(backend="maniskill3", render_device="gpu"))


@pytest.fixture(scope="module")
def both_worlds():
    from atap.sim.scenes import sample_scene

    pb, pb_scene = sample_scene("mug-pour", 0, WorldConfig(sensor="ideal"))
    ms, ms_scene = sample_scene("mug-pour", 0, WorldConfig(sensor="ideal", backend="maniskill3"))
    yield pb, pb_scene, ms, ms_scene
    pb.close()
    ms.close()


@needs_maniskill
def test_same_task_and_seed_give_the_same_scene_in_both_backends(both_worlds):
    pb, pb_scene, ms, ms_scene = both_worlds
    assert type(ms).__name__ == "ManiSkillWorld"
    assert ms.object_ids == pb.object_ids and ms_scene.target_id == pb_scene.target_id
    for b in pb.object_ids:
        assert ms.model(b).name == pb.model(b).name
        np.testing.assert_allclose(ms.object_pose(b), pb.object_pose(b), atol=1e-5)
    assert ms_scene.o_aff == pytest.approx(pb_scene.o_aff, abs=1e-6)
    np.testing.assert_allclose(ms.camera_pose(), pb.camera_pose(), atol=1e-5)


@needs_maniskill
def test_the_wrist_cameras_see_the_same_depth_and_segmentation(both_worlds):
    pb, _, ms, ms_scene = both_worlds
    a, b = pb.observe(), ms.observe()
    assert b.rgb.shape == (720, 1080, 3) and b.rgb.dtype == np.uint8 and b.depth.shape == (720, 1080)
    np.testing.assert_allclose(b.K, a.K)
    both = np.isfinite(a.depth) & np.isfinite(b.depth)
    assert both.mean() > 0.99
    assert np.median(np.abs(a.depth[both] - b.depth[both])) < 1e-3
    seg_a, seg_b = a.sim.segmentation, b.sim.segmentation
    assert (seg_a == seg_b).mean() > 0.99
    t = ms_scene.target_id
    assert abs(int((seg_b == t).sum()) - int((seg_a == t).sum())) < 0.05 * (seg_a == t).sum()


@needs_maniskill
def test_reachability_and_collision_checks_in_maniskill(both_worlds):
    from atap.geometry.transforms import look_at

    _, _, ms, _ = both_worlds
    q0, T0 = ms.panda.arm_q(), ms.camera_pose()
    assert ms.check_camera_pose(T0).ok
    below = look_at(np.array([0.5, 0.0, -0.05]), np.array([0.5, 0.0, -0.5]))   # under the table top
    res = ms.check_camera_pose(below)
    assert not res.ok and res.reason in ("collision", "ik", "pose_error", "joint_limits")
    far = look_at(np.array([2.0, 0.0, 0.5]), np.array([2.5, 0.0, 0.0]))
    assert ms.check_camera_pose(far).reason == "workspace"
    np.testing.assert_allclose(ms.panda.arm_q(), q0, atol=1e-6)     # checks never move the arm
    # a hand pose pressed into the table is a collision by PhysX's contacts
    T_hand = ms.panda.hand_pose().copy()
    T_hand[2, 3] = 0.05
    assert ms.solve_hand_pose(T_hand, pos_tol=0.01).reason == "collision"


@needs_maniskill
def test_state_snapshots_restore_the_physx_scene(both_worlds):
    _, scene, ms, _ = both_worlds
    t = scene.target_id
    T0, state = ms.object_pose(t), ms.save_state()
    lifted = T0.copy()
    lifted[2, 3] += 0.1
    ms.set_object_pose(t, lifted)
    ms.step(24)
    assert ms.object_pose(t)[2, 3] < lifted[2, 3] - 1e-3                # it falls
    ms.restore_state(state)
    np.testing.assert_allclose(ms.object_pose(t), T0, atol=1e-6)


@needs_maniskill
def test_objects_rest_where_pybullet_settled_them(both_worlds):
    """Shapes rest 1 mm proud (PyBullet's convex margin), so the PyBullet-settled scene is at rest in PhysX."""
    _, _, ms, _ = both_worlds
    T0, state = {b: ms.object_pose(b) for b in ms.object_ids}, ms.save_state()
    ms.settle(max_steps=240)
    moved = max(np.linalg.norm(ms.object_pose(b)[:3, 3] - T[:3, 3]) for b, T in T0.items())
    ms.restore_state(state)
    assert moved < 2e-4, moved


@needs_maniskill
def test_a_state_evolves_the_same_way_whatever_came_before(both_worlds):
    """A snapshot leaves out PhysX's contact caches; the world steps a restored or probed state in a rebuilt
    scene, so the same grasp from the same state ends the same, bit for bit."""
    from atap.sim.grasp_exec import execute_grasp

    _, _, ms, scene = both_worlds
    g, t, state = scene.gt_grasp, scene.target_id, ms.save_state()
    ends = []
    for probes in (0, 3):
        ms.restore_state(state)
        for _ in range(probes):                              # collision probes step and unpack PhysX
            ms.check_camera_pose(ms.camera_pose())
        out = execute_grasp(ms, g.T_base_grasp, g.width, t)
        ends.append((out.reason, ms.object_pose(t), ms.panda.finger_width()))
    ms.restore_state(state)
    assert ends[0][0] == ends[1][0] == "ok"
    np.testing.assert_array_equal(ends[0][1], ends[1][1])
    assert ends[0][2] == ends[1][2]
    seen = ms.observe()                                       # the rebuilt scenes' camera still renders
    assert np.isfinite(seen.depth).mean() > 0.9 and (seen.sim.segmentation == t).any()


@needs_maniskill
def test_the_gt_grasp_executes_in_maniskill_with_gs_and_fgs(monkeypatch):
    from atap.sim import grasp_exec
    from atap.sim.scenes import sample_scene

    world, scene = sample_scene("mug-pour", 0, WorldConfig(sensor="ideal", backend="maniskill3"))
    squeeze = {}

    def close_and_measure(w, q_hold, cfg):
        width = close(w, q_hold, cfg)
        for link, other, _, force, _ in w._contacts():
            if other == scene.target_id and link in (9, 10):
                squeeze[link] = squeeze.get(link, 0.0) + force
        return width

    close = grasp_exec._close_fingers
    monkeypatch.setattr(grasp_exec, "_close_fingers", close_and_measure)
    try:
        g = scene.gt_grasp
        out = grasp_exec.execute_grasp(world, g.T_base_grasp, g.width, scene.target_id)
        assert out.gs and out.fgs, out.to_dict()
        assert out.lift_height > 0.1
        # the Franka Hand's grasp action: once the part blocks the fingers, each squeezes with the grasp force
        force = grasp_exec.GraspExecConfig().grasp_force
        assert len(squeeze) == 2 and min(squeeze.values()) > 0.8 * force, squeeze
        # and a grasp in empty air misses: the fingers close on nothing
        T = g.T_base_grasp.copy()
        T[:3, 3] += np.array([0.0, 0.0, 0.25])
        assert not grasp_exec.execute_grasp(world, T, 0.02, scene.target_id).gs
    finally:
        world.close()


@needs_maniskill
def test_the_gt_grasp_bound_proves_its_grasp_in_maniskill(both_worlds):
    """gt-grasp in another backend executes the GT planner's candidates there (state restored) and takes
    the first with FGS, as the sampler proves a draw in PyBullet."""
    from atap.episode.sim_episode import gt_grasp_decision

    _, _, ms, scene = both_worlds
    T0 = {b: ms.object_pose(b) for b in ms.object_ids}
    d = gt_grasp_decision(ms, scene)
    assert d.ok and "maniskill3" in d.reason
    for b, T in T0.items():                                   # the trial executions left no trace
        np.testing.assert_allclose(ms.object_pose(b), T, atol=1e-6)


def test_a_missing_extra_stops_the_benchmark_before_any_episode(monkeypatch):
    from atap.eval.bench import load_study_config, plan_episodes

    monkeypatch.setitem(sys.modules, "mani_skill", None)
    config, sim = load_study_config(None, ["world.backend=maniskill3"])
    with pytest.raises(MissingDependencyError, match="atap\\[maniskill\\]|requirements-maniskill.lock"):
        plan_episodes(["mug-pour"], [0], ["atap"], config, sim=sim)


def test_backend_flag_is_short_for_the_world_override():
    from atap.cli import _with_backend, build_parser

    args = build_parser().parse_args(["bench", "--seeds", "0", "--backend", "maniskill3", "--set", "planner.T=2",
                                      "--out", "x"])
    assert _with_backend(args) == ["planner.T=2", "world.backend=maniskill3"]
    args = build_parser().parse_args(["demo", "--backend", "maniskill3"])
    assert _with_backend(args) == ["world.backend=maniskill3"]


@needs_maniskill
def test_one_render_system_outlives_the_worlds_of_a_process(both_worlds):
    """SAPIEN drops its Vulkan context (and compiled shaders) with its last render system; the backend
    keeps one per device so that a benchmark worker compiles them once, not once per episode."""
    from atap.sim.maniskill import world as msworld

    _, _, ms, _ = both_worlds
    assert str(ms.env._render_device) in msworld._RENDER_KEEPALIVE
