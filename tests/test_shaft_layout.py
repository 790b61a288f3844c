"""The "shaft" occlusion layout (issue 33): boards close around the corridor of a feasible GT grasp, slotted where
the target passes and cut down where the arm passes; the scene stays solvable and its view space narrows."""

from __future__ import annotations

import numpy as np
import pytest

from atap.eval.view_space import view_space_exposure
from atap.geometry.transforms import apply, invert, make_T
from atap.robot import PANDA_MAX_OPENING
from atap.sim.grasp_exec import GraspExecConfig
from atap.sim.gt_antipodal import GTGrasp
from atap.sim.scene_types import TASKS, SceneConfig
from atap.sim.scenes import sample_scene
from atap.sim.shaft import _slotted, hand_corridor, pick_grasp


def _top_grasp(z: float = 0.06) -> GTGrasp:
    T = make_T(np.diag([1.0, -1.0, -1.0]), np.array([0.5, 0.0, z]))      # approach straight down
    return GTGrasp(T, 0.02, np.array([[0.5, -0.01, z], [0.5, 0.01, z]]), 0.9)


def test_a_board_is_slotted_where_the_target_crosses_it():
    ext, T = np.array([0.30, 0.015, 0.25]), make_T(t=np.array([0.5, 0.1, 0.0]))
    blade = np.array([[0.48, y] for y in np.linspace(0.0, 0.2, 20)] + [[0.52, y] for y in np.linspace(0.0, 0.2, 20)])
    pieces = _slotted(ext, T, blade, 0.015)
    assert len(pieces) == 2
    (e1, T1), (e2, T2) = pieces
    gap = (T2[0, 3] - e2[0] / 2) - (T1[0, 3] + e1[0] / 2)
    assert gap == pytest.approx(0.04 + 2 * 0.015)                       # the crossing's width plus both margins
    assert e1[0] + e2[0] + gap == pytest.approx(0.30)
    assert _slotted(ext, T, blade + [0.0, 0.5], 0.015)[0][0] is ext       # nothing crosses: the board stays whole


def test_the_corridor_holds_the_open_hand_from_pregrasp_to_lift():
    g = _top_grasp()
    pts = hand_corridor(g, 0.04, 0.30, 0.10)
    assert pts[:, 2].max() <= 0.30 and pts[:, 2].min() < 0.06
    xy = pts[:, :2] - g.center[:2]
    assert np.abs(xy[:, 1]).max() == pytest.approx(0.10, abs=1e-6)       # the palm: 20 cm across the closing axis
    assert np.abs(xy[:, 0]).max() == pytest.approx(0.03, abs=1e-6)       # 6 cm across it
    tilted = GTGrasp(g.T_base_grasp @ make_T(np.array([[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)],
                                                      [0, np.sin(0.5), np.cos(0.5)]])), 0.02, g.contacts, 0.9)
    assert pick_grasp([tilted, g]) is g


@pytest.mark.parametrize("task", ["mug-pour", "knife-cut"])
def test_a_shaft_scene_is_solvable_and_narrows_the_view_space(task):
    cat = TASKS[task].category
    cfg = SceneConfig(n_clutter=(0, 0), mode_weights={cat: {"shaft": 1.0}})
    world, scene = sample_scene(task, 0, scene_cfg=cfg)
    try:
        assert scene.mode == "shaft" and scene.gt_grasp is not None and len(scene.occluder_ids) >= 3
        g = scene.gt_grasp
        opening = min(g.width + GraspExecConfig().open_margin, PANDA_MAX_OPENING)
        hand = hand_corridor(g, opening, float(g.center[2]) + 0.10, 0.10)      # grasp to pre-grasp height
        for b in scene.occluder_ids:
            assert world.model(b).name == "shaft_board"
            box = world.model(b).mesh.vertices                            # board frame: origin at its bottom centre
            lo, hi = box.min(axis=0), box.max(axis=0)
            assert hi[2] >= 0.05 and lo[2] == pytest.approx(0.0)
            local = apply(invert(world.object_pose(b)), hand)
            inside = np.all((local > lo + 0.003) & (local < hi - 0.003), axis=1)
            assert not inside.any(), f"board {b} stands in the GT grasp's corridor"
        shaft = view_space_exposure(world, scene.target_id)
        tgt = apply(world.object_pose(scene.target_id), world.model(scene.target_id).mesh.vertices)
        assert tgt[:, 2].min() > -0.005
    finally:
        world.close()
    world, scene = sample_scene(task, 0, scene_cfg=SceneConfig(n_clutter=(0, 0), check_solvable=False,
                                                                mode_weights={cat: {"none": 1.0}}))
    try:
        open_ = view_space_exposure(world, scene.target_id)
    finally:
        world.close()
    assert shaft.v_aff < open_.v_aff - 0.2, (shaft.summary(), open_.summary())
