"""v_aff, the view-space difficulty (issue 33): its definition on real scenes, its bins, and the budget list
of `atap bench --budgets`."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from atap.cli import parse_budgets
from atap.errors import ConfigError
from atap.eval.view_space import EXPOSED_SHARE, VAFF_BINS, target_center, v_aff_bin, view_space_exposure
from atap.sim.model import ObjectModel, Part
from atap.sim.scene_types import TASKS, SceneConfig
from atap.sim.scenes import sample_scene


def _open_scene(task: str):
    """The target alone on the table (no clutter, no occluder)."""
    cfg = SceneConfig(n_clutter=(0, 0), check_solvable=False, mode_weights={TASKS[task].category: {"none": 1.0}})
    return sample_scene(task, 5, scene_cfg=cfg)


def _shell(inner: float, height: float) -> ObjectModel:
    """An open-bottomed box of 1 cm walls around a (inner × inner) footprint, ``height`` tall, with a lid."""
    t = 0.01
    walls = [trimesh.creation.box(extents=e, transform=trimesh.transformations.translation_matrix(c)) for e, c in (
        ((inner + 2 * t, t, height), (0, (inner + t) / 2, height / 2)),
        ((inner + 2 * t, t, height), (0, -(inner + t) / 2, height / 2)),
        ((t, inner, height), ((inner + t) / 2, 0, height / 2)),
        ((t, inner, height), (-(inner + t) / 2, 0, height / 2)),
        ((inner + 2 * t, inner + 2 * t, t), (0, 0, height + t / 2)))]
    mesh = trimesh.util.concatenate(walls)
    return ObjectModel(name="shell", category="box", parts=[Part("body", mesh, walls)], rgba=(0.5, 0.5, 0.5, 1.0),
                       mass=1.0)


@pytest.mark.parametrize("task", ["mug-pour", "scissors-cut"])
def test_an_unoccluded_target_is_easy_and_a_covered_one_is_hard(task):
    world, scene = _open_scene(task)
    try:
        q0 = world.panda.arm_q().copy()
        open_ = view_space_exposure(world, scene.target_id)
        assert np.array_equal(world.panda.arm_q(), q0), "v_aff must leave the arm where it was"
        s = open_.summary()
        assert s["n_candidates"] == 128 and 0 < s["n_exposing"] <= s["n_reachable"] < 128
        assert open_.ref_points > 0 and open_.bin == "easy"
        assert open_.v_aff == pytest.approx(s["n_exposing"] / s["n_reachable"])
        # exposing means at least half of what one view can see, so the best view itself exposes
        assert open_.visible.max() >= EXPOSED_SHARE * open_.ref_points

        c = target_center(world, scene.target_id)
        T = np.eye(4)
        T[:3, 3] = [c[0], c[1], 0.0]
        world.add_object(_shell(0.3, 0.3), T, fixed=True)      # a lidded box over the target: no view sees it
        covered = view_space_exposure(world, scene.target_id)
        assert covered.ref_points == open_.ref_points, "V_ref* renders the part alone: occluders do not change it"
        assert not covered.exposing.any() and covered.v_aff == 0.0 and covered.bin == "hard"
    finally:
        world.close()


def test_v_aff_bins_are_the_declared_thresholds():
    assert [v_aff_bin(x) for x in (0.0, 0.149, 0.15, 0.399, 0.4, 1.0)] == \
        ["hard", "hard", "moderate", "moderate", "easy", "easy"]
    assert VAFF_BINS["hard"][1] == 0.15 and VAFF_BINS["easy"][0] == 0.4
    with pytest.raises(ValueError):
        v_aff_bin(1.5)


def test_budget_lists_are_checked():
    assert parse_budgets("0,1,2,3,5") == [0, 1, 2, 3, 5]
    for bad in ("-1", "1.5", "a", "", "1,,2", "2,2"):
        with pytest.raises(ConfigError, match="budget|T twice"):
            parse_budgets(bad)


def test_bench_with_a_bad_budget_list_runs_nothing(tmp_path):
    from atap.cli import main

    assert main(["bench", "--seeds", "0", "--methods", "atap", "--budgets", "1,-2", "--out", str(tmp_path / "r"),
                 "--quiet"]) == 2
    assert not (tmp_path / "r").exists()
