"""The "bin" occlusion layout (issue 33): a closed ring of fixed boards around the target, clear of it, that
cuts the view space down (v_aff) against the same scene without it; unknown layouts are config errors."""

from __future__ import annotations

import numpy as np
import pytest

from atap.errors import ConfigError
from atap.eval.view_space import view_space_exposure
from atap.geometry.transforms import apply
from atap.sim.scene_types import OCCLUSION_MODES, TASKS, SceneConfig
from atap.sim.scenes import sample_scene
from atap.sim.walls import bin_boards, target_frame


def _scene(task: str, mode: str, seed: int = 3):
    cfg = SceneConfig(n_clutter=(0, 0), check_solvable=False, mode_weights={TASKS[task].category: {mode: 1.0}})
    return sample_scene(task, seed, scene_cfg=cfg)


def test_bin_boards_close_a_rectangle_around_the_footprint():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.1, -0.02], [0.1, 0.02], size=(200, 2)) @ np.array([[0.6, 0.8], [-0.8, 0.6]])
    centre, axes, half = target_frame(pts)
    assert half[0] > half[1] and np.allclose(np.abs(axes @ axes.T), np.eye(2), atol=1e-9)
    boards = bin_boards(centre, axes, half + [0.04, 0.1], 0.25, 0.015)
    assert len(boards) == 4 and all(ext[2] == 0.25 for ext, _ in boards)
    local = np.array([(T[:2, 3] - centre) @ axes.T for _, T in boards])
    # two boards across the long axis at ±(a + t/2), two across the short one at ±(b + t/2)
    a, b = half + [0.04, 0.1]
    assert sorted(np.round(np.abs(local).max(axis=1), 4)) == sorted(np.round([a + 0.0075] * 2 + [b + 0.0075] * 2, 4))


@pytest.mark.parametrize("task", ["knife-cut", "mug-pour"])
def test_the_bin_surrounds_the_target_and_narrows_the_view_space(task):
    world, scene = _scene(task, "bin")
    try:
        assert scene.mode == "bin" and len(scene.occluder_ids) == 4
        tgt = apply(world.object_pose(scene.target_id), world.model(scene.target_id).mesh.vertices)
        for b in scene.occluder_ids:
            assert world.model(b).name == "bin_wall"
            wall = apply(world.object_pose(b), world.model(b).mesh.vertices)
            assert wall[:, 2].max() >= 0.22 and wall[:, 2].min() >= -1e-6
            # no board overlaps the target's footprint
            lo, hi = wall[:, :2].min(axis=0), wall[:, :2].max(axis=0)
            assert not np.any(np.all((tgt[:, :2] > lo + 0.005) & (tgt[:, :2] < hi - 0.005), axis=1))
        binned = view_space_exposure(world, scene.target_id)
    finally:
        world.close()
    world, scene = _scene(task, "none")
    try:
        open_ = view_space_exposure(world, scene.target_id)
    finally:
        world.close()
    assert binned.v_aff < open_.v_aff - 0.2, (binned.summary(), open_.summary())


def test_an_unknown_layout_is_a_config_error_that_lists_the_layouts():
    with pytest.raises(ConfigError) as e:
        SceneConfig(mode_weights={"mug": {"cubby": 1.0}})
    assert all(m in str(e.value) for m in OCCLUSION_MODES)
    with pytest.raises(ConfigError, match="bin_height"):
        SceneConfig(bin_height=(0.3, 0.2))
