"""PerceivedSceneChecker: reachability from the Panda model and the *observed* points only."""

from __future__ import annotations

import numpy as np
import pytest

from atap.episode.methods import perceived_checker
from atap.geometry.transforms import make_T
from atap.sim.grasp_exec import hand_pose_for_grasp, pregrasp_pose

#: top-down grasp 5 cm above the table: approach (+z of the grasp frame) points down, fingers close along y.
T_GRASP = make_T(np.diag([1.0, -1.0, -1.0]), np.array([0.5, 0.0, 0.05]))


def cube(centre, edge=0.04, step=0.005) -> np.ndarray:
    """(N, 3) points filling a cube (an observed obstacle)."""
    g = np.arange(-edge / 2, edge / 2 + 1e-9, step)
    return np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3) + centre


@pytest.fixture()
def checker():
    c = perceived_checker()
    yield c
    c.update_scene(np.zeros((0, 3)), np.zeros((0, 3)))


def test_observed_points_at_the_forearm_make_the_grasp_infeasible(checker):
    checker.update_scene(cube(T_GRASP[:3, 3], 0.02), np.zeros((0, 3)))
    assert checker.check_grasp_pose(T_GRASP, 0.02).ok        # the target between the fingers is expected
    world = checker.kinematic._world
    res = world.solve_hand_pose(hand_pose_for_grasp(pregrasp_pose(T_GRASP, 0.10)), check_collision=False,
                                pos_tol=0.005, ang_tol_deg=3.0)
    snap = world.panda.snapshot()
    world.panda.reset_arm(np.array(res.joints))
    forearm = np.array(world.client.getLinkState(world.panda.body, 4)[4])
    world.panda.restore(snap)
    assert np.linalg.norm(forearm - T_GRASP[:3, 3]) > 0.25      # far from the hand: only the arm model sees it
    checker.update_scene(cube(T_GRASP[:3, 3], 0.02), cube(forearm))
    res = checker.check_grasp_pose(T_GRASP, 0.02)
    assert not res.ok and res.reason == "collision"


def test_clutter_in_the_finger_gap_is_a_collision_but_distant_clutter_is_not(checker):
    target = cube(T_GRASP[:3, 3], 0.02)
    checker.update_scene(target, cube(T_GRASP[:3, 3] + [0.0, 0.0, 0.09]))    # right behind the palm
    assert checker.check_grasp_pose(T_GRASP, 0.02).reason == "collision"
    checker.update_scene(target, cube([0.75, 0.35, 0.02]))
    assert checker.check_grasp_pose(T_GRASP, 0.02).ok


def test_the_robot_base_seen_by_the_wrist_camera_is_not_an_obstacle(checker):
    """Self-filter: points on panda_link0/1 (the wrist camera sees the base when it looks back) are
    the robot itself; a clutter point just outside the envelope stays."""
    radius, top = checker.base_envelope
    assert 0.08 < radius < 0.2 and 0.3 < top < 0.5
    base = np.array([[0.06, 0.0, 0.10], [0.0, -0.09, 0.05], [-0.05, 0.05, 0.30]])
    outside = np.array([[radius + 0.01, 0.0, 0.10]])
    checker.update_scene(cube(T_GRASP[:3, 3], 0.02), np.concatenate([base, outside]))
    np.testing.assert_allclose(checker._obstacles, outside)


def test_the_checkers_test_the_hand_open_to_width_plus_the_configured_margin():
    """feasibility_open_margin reaches both checkers; clutter 3.6–4.6 cm off the centre of a 2 cm grasp is
    clear of the fingers opened to 3 cm (the default margin; their outer faces at about 3 cm) and hit by
    fingers opened to 6 cm (inner faces at 3 cm)."""
    from atap.episode.config import ATAPConfig
    from atap.episode.methods import build_method

    for feasibility in ("perceived", "gt"):            # gt: the simulator checker (SimRobot)
        for margin in (0.01, 0.04):
            cfg = ATAPConfig(feasibility=feasibility, feasibility_open_margin=margin)
            assert build_method("atap", cfg, None, None).robot.open_margin == margin
    side = cube(T_GRASP[:3, 3] + np.array([0.0, 0.041, 0.0]), 0.01, 0.002)   # y in [3.6, 4.6] cm
    wide = perceived_checker(0.04)
    try:
        wide.update_scene(cube(T_GRASP[:3, 3], 0.02), side)
        assert not wide.check_grasp_pose(T_GRASP, 0.02).ok
    finally:
        wide.update_scene(np.zeros((0, 3)), np.zeros((0, 3)))
    narrow = perceived_checker(0.01)
    narrow.update_scene(cube(T_GRASP[:3, 3], 0.02), side)
    assert narrow.check_grasp_pose(T_GRASP, 0.02).ok
    narrow.update_scene(np.zeros((0, 3)), np.zeros((0, 3)))


def test_hand_hits_name_what_the_hand_meets_and_the_arm_voxels_can_be_resized(checker):
    from atap.errors import ConfigError

    target = cube(T_GRASP[:3, 3], 0.02)
    behind = cube(T_GRASP[:3, 3] + [0.0, 0.0, 0.09])                   # right behind the palm
    checker.update_scene(target, behind)
    hits = checker.hand_hits(T_GRASP[None], 0.02, checker.approach_clearance)
    assert hits["obstacle"][0] and not hits["target"][0]
    assert checker._hands_hit(T_GRASP[None], 0.02, checker.approach_clearance)[0]
    checker.update_scene(target, np.zeros((0, 3)))
    assert not any(h[0] for h in checker.hand_hits(T_GRASP[None], 0.02, 0.0).values())
    assert checker.hand_hits(T_GRASP[None], 0.001, 0.0)["target"][0]   # a closed hand holds the target
    world = checker.kinematic._world
    counts = []
    for size in (0.02, 0.005):
        checker.set_arm_voxel(size)
        counts.append(sum(world.client.getNumJoints(b) + 1 for b in world._occupancy[0]))   # link shapes
    assert checker.arm_voxel == 0.005 and counts[0] < counts[1]       # the same points, finer cubes
    with pytest.raises(ConfigError):
        checker.set_arm_voxel(0.0)
    assert perceived_checker(arm_voxel=0.004).arm_voxel == 0.004
