"""Simulated grasp execution and the GS / FGS metrics (headless, deterministic)."""

import numpy as np
import pytest
import trimesh

from atap.errors import ConfigError
from atap.geometry.transforms import apply, make_T
from atap.sim.grasp_exec import GraspExecConfig, execute_grasp
from atap.sim.model import ObjectModel, Part
from atap.sim.objects import make_mug
from atap.sim.world import World

#: top-down grasp frame: approach (z) = -Z world, closing axis (y) = -Y world, x = y × z = +X.
R_TOP_Y = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
#: top-down, closing along world X.
R_TOP_X = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def box_model(extents, category="box") -> ObjectModel:
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation([0.0, 0.0, extents[2] / 2])
    return ObjectModel(name=category, category=category, parts=[Part("body", mesh, [mesh.copy()], True)],
                       rgba=(0.2, 0.6, 0.8, 1.0), mass=0.2)


def world_with(model, xy=(0.5, 0.0)) -> tuple[World, int]:
    world = World()
    body = world.add_object(model, make_T(t=[*xy, 0.0]))
    world.settle(500)
    world.move_to_initial_view()
    return world, body


@pytest.fixture(scope="module")
def bar():
    """A 22 x 3 x 3 cm bar along x at (0.5, 0); affordance = its +x end (x_obj > 7 cm)."""
    world, body = world_with(box_model((0.22, 0.03, 0.03), "bar"))
    surface = trimesh.sample.sample_surface_even(world.model(body).mesh, 20000, seed=0)[0]
    aff_world = apply(world.object_pose(body), surface[surface[:, 0] > 0.07])
    yield world, body, aff_world, world.save_state()
    world.close()


def test_box_across_narrow_side_is_grasped():
    world, body = world_with(box_model((0.05, 0.035, 0.10)))
    with world:
        out = execute_grasp(world, make_T(R_TOP_Y, [0.5, 0.0, 0.075]), 0.035, body)
        assert out.gs and out.fgs and out.reason == "ok", out.detail   # affordance = whole box
        assert out.lift_height > 0.1
        assert 0.03 < out.finger_width < 0.04
        assert len(out.contact_points) >= 2 and np.all(out.contact_distances <= 0.015)
        assert world.object_pose(body)[2, 3] > 0.1


def test_grasp_in_empty_space_misses(bar):
    world, body, aff, state = bar
    world.restore_state(state)
    out = execute_grasp(world, make_T(R_TOP_Y, [0.5, 0.25, 0.03]), 0.03, body, aff)
    assert not out.gs and not out.fgs and out.reason == "missed"
    assert out.finger_width < 0.002


@pytest.mark.parametrize("x, fgs", [(0.58, True), (0.42, False)])
def test_fgs_against_bar_end_affordance(bar, x, fgs):
    world, body, aff, state = bar
    world.restore_state(state)
    out = execute_grasp(world, make_T(R_TOP_Y, [x, 0.0, 0.02]), 0.03, body, aff)
    assert out.gs, out.detail
    assert out.fgs is fgs
    assert out.reason == ("ok" if fgs else "off_affordance")
    if fgs:
        assert np.all(out.contact_distances <= 0.015)
    else:
        assert np.min(out.contact_distances) > 0.1


def test_callable_affordance_and_determinism(bar):
    world, body, aff, state = bar
    world.restore_state(state)
    aff_obj = apply(np.linalg.inv(world.object_pose(body)), aff)
    results = []
    for _ in range(2):
        world.restore_state(state)
        results.append(execute_grasp(world, make_T(R_TOP_Y, [0.58, 0.0, 0.02]), 0.03, body,
                                     lambda T: apply(T, aff_obj)))
    a, b = results
    assert a.fgs and b.fgs
    assert a.lift_height == b.lift_height
    np.testing.assert_array_equal(a.contact_points, b.contact_points)


def test_grasp_into_table_is_a_collision(bar):
    world, body, aff, state = bar
    world.restore_state(state)
    out = execute_grasp(world, make_T(R_TOP_Y, [0.5, 0.0, -0.01]), 0.03, body, aff)
    assert not out.gs and out.reason == "collision"
    assert out.max_contact_force > GraspExecConfig().contact_force_limit


def test_unreachable_grasp_is_ik_failure(bar):
    world, body, aff, state = bar
    world.restore_state(state)
    q0 = world.panda.arm_q()
    out = execute_grasp(world, make_T(R_TOP_Y, [1.4, 0.0, 0.02]), 0.03, body, aff)
    assert not out.gs and out.reason == "ik"
    np.testing.assert_array_equal(world.panda.arm_q(), q0)


def test_bad_grasp_inputs_raise(bar):
    world, body, aff, _ = bar
    with pytest.raises(ConfigError):
        execute_grasp(world, np.eye(3), 0.03, body, aff)
    with pytest.raises(ConfigError):
        execute_grasp(world, make_T(R_TOP_Y, [0.5, 0.0, 0.02]), -0.01, body, aff)
    with pytest.raises(ConfigError):
        GraspExecConfig(hold_time=-1.0)


@pytest.fixture(scope="module")
def mug():
    model = make_mug(np.random.default_rng(0))
    world, body = world_with(model)
    yield world, body, model.params, world.save_state()
    world.close()


def test_mug_handle_grasp_is_functional(mug):
    world, body, p, state = mug
    world.restore_state(state)
    x = 0.5 + p["outer_radius"] + p["handle_gap_x"] + p["handle_thickness"] / 2 - 0.0025   # outer handle bar
    out = execute_grasp(world, make_T(R_TOP_Y, [x, 0.0, p["handle_center_z"]]), p["handle_width"], body)
    assert out.gs and out.fgs and out.reason == "ok", out.detail


def test_mug_rim_grasp_is_not_functional(mug):
    world, body, p, state = mug
    world.restore_state(state)
    x = 0.5 - p["outer_radius"] + p["wall"] / 2          # wall opposite the handle
    out = execute_grasp(world, make_T(R_TOP_X, [x, 0.0, p["height"] - 0.015]), p["wall"], body)
    assert out.gs and not out.fgs and out.reason == "off_affordance", out.detail
    assert np.min(out.contact_distances) > 0.015
