"""Behaviour on named pinned scenes (tests/data/scene_fixture.json), not just types and ranges.

* easy scenes (no clutter, affordance unoccluded in the initial view): ATAP must reach FGS with the
  grasp ranked on the verified affordance, after views that lowered the unverified ratio r_t (it may
  stop on the budget: the handle's inner side stays unverified, r_t plateaus near τ_r);
* hard scenes (affordance fully or mostly hidden at t = 0): ATAP must move the camera;
* the central claim, fast: on occluded mugs, ATAP's views expose more GT affordance than as many
  random feasible views (the large version is tests/test_active_vs_random.py, marked slow).
The scenes are chosen by their fixture properties, never by outcome.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from atap.episode.config import ATAPConfig
from atap.episode.decisions import NextView
from atap.episode.methods import build_method
from atap.episode.sim_episode import run_episode
from atap.eval.active_vs_random import compare_visibility
from atap.sim.scenes import sample_scene

FIXTURE = json.loads((Path(__file__).parent / "data" / "scene_fixture.json").read_text())["scenes"]
TASKS = ("mug-pour", "knife-cut", "scissors-cut")


def easy_seed(task: str) -> int:
    """The lowest pinned seed with no occluder placement (mode "none") and o_aff = 0."""
    return min(r["seed"] for r in FIXTURE if r["task"] == task and r["mode"] == "none" and r["o_aff"] == 0.0)


def hard_seeds(task: str, n: int = 2) -> list[int]:
    """The n lowest pinned seeds whose initial affordance occlusion o_aff is at least 0.8."""
    return sorted(r["seed"] for r in FIXTURE if r["task"] == task and r["o_aff"] >= 0.8)[:n]


@pytest.mark.parametrize("task", TASKS)
def test_atap_succeeds_on_the_easy_scene(task):
    world, scene = sample_scene(task, easy_seed(task))
    try:
        res = run_episode(world, scene, "atap", ATAPConfig())
    finally:
        world.close()
    assert res.fgs and res.failure_stage is None, (res.failure_stage, res.failure_reason, res.notes)
    decisions = [r["decision"] for r in res.trace]
    assert decisions[-1] == "grasp" and set(decisions[:-1]) <= {"view"}
    assert res.trace[-1]["termination"] in ("verified", "budget")
    assert res.grasp["affordance_source"] == "verified"          # ranked on A_ver = S^(k*), no fallback
    assert res.trace[-1]["r_t"] < res.trace[0]["r_t"]            # the views verified more of the affordance


@pytest.mark.parametrize("task", TASKS)
def test_atap_moves_the_camera_on_hard_scenes(task):
    for seed in hard_seeds(task):
        world, scene = sample_scene(task, seed)
        try:
            session = build_method("atap", ATAPConfig(), world, scene).start(scene.task.instruction, world.observe())
            decision = session.step()
        finally:
            world.close()
        assert isinstance(decision, NextView), f"{task} seed {seed} (o_aff {scene.o_aff:.2f}): {decision}"


def test_atap_views_expose_more_affordance_than_random_views_fast():
    mugs = sorted((r for r in FIXTURE if r["task"] == "mug-pour"), key=lambda r: (-r["o_aff"], r["seed"]))
    seeds = [r["seed"] for r in mugs[:3]]          # the three most occluded pinned mugs
    out = compare_visibility(seeds, task="mug-pour", min_o_aff=0.8, max_scenes=3, progress=None)
    assert len(out["rows"]) == 3
    assert out["atap_mean"] > out["random_mean"] + 0.1, out["rows"]
