"""Acceptance of the shared grasp stage on pinned dev scenes whose affordance is visible in the first
view: the single-view generator proposes an on-affordance candidate that passes the perceived
feasibility check (Panda IK + observed-scene collisions) in at least 9 of 10 scenes per task."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from atap.episode.config import ATAPConfig
from atap.episode.methods import perceived_checker
from atap.episode.session import ATAP
from atap.sim.scenes import sample_scene

FIXTURE = json.loads((Path(__file__).parent / "data" / "scene_fixture.json").read_text())["scenes"]
ON_AFF_TOL = 0.015          # the FGS contact tolerance (m)


def visible_scenes(task: str, n: int = 10) -> list[int]:
    """The n pinned seeds of ``task`` with the least initial affordance occlusion o_aff."""
    recs = sorted((r for r in FIXTURE if r["task"] == task), key=lambda r: (r["o_aff"], r["seed"]))
    return [r["seed"] for r in recs[:n]]


def has_feasible_on_affordance_grasp(task: str, seed: int) -> bool:
    world, scene = sample_scene(task, seed)
    try:
        checker = perceived_checker()
        cfg = ATAPConfig().with_overrides(["planner.T=0"])
        session = ATAP(cfg, robot=checker).start(scene.task.instruction, world.observe())
        session.step()
        cands, _ = session.grasp_candidates()
        gt = cKDTree(world.affordance_points_world(scene.target_id))
        on = [c for c in cands if c.contacts is not None and np.all(gt.query(c.contacts)[0] <= ON_AFF_TOL)]
        return any(checker.check_grasp_pose(c.T_base_grasp, c.width).ok for c in on[:40])
    finally:
        world.close()


@pytest.mark.parametrize("task", ["mug-pour", "knife-cut", "scissors-cut"])
def test_on_affordance_feasible_candidate_in_9_of_10_visible_scenes(task):
    seeds = visible_scenes(task)
    assert len(seeds) == 10
    ok = [s for s in seeds if has_feasible_on_affordance_grasp(task, s)]
    assert len(ok) >= 9, f"{task}: only seeds {ok} of {seeds} have a feasible on-affordance candidate"
