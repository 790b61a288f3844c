"""The scene set is pinned (tests/data/scene_fixture.json, written by scripts/pin_scenes.py): later
changes to the grasp code, the world or the sampler cannot silently move which scenes a seed means."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from atap.sim.scenes import sample_scene

FIXTURE = json.loads((Path(__file__).parent / "data" / "scene_fixture.json").read_text())["scenes"]
FAST = [r for r in FIXTURE if r["seed"] in (0, 1)]


def _check(rec: dict) -> None:
    world, scene = sample_scene(rec["task"], rec["seed"], cache_dir="")      # the sampler itself, no cache
    try:
        assert (scene.attempt, scene.mode) == (rec["attempt"], rec["mode"]), rec
        assert scene.o_aff == pytest.approx(rec["o_aff"], abs=1e-3), rec
        T = world.object_pose(scene.target_id)
        assert np.allclose(T, np.array(rec["T_base_target"]), atol=1e-3), rec
    finally:
        world.close()


def test_fixture_covers_every_task_and_the_occlusion_mix():
    tasks = {r["task"] for r in FIXTURE}
    assert tasks == {"mug-pour", "knife-cut", "scissors-cut"}
    for t in tasks:
        o = np.array([r["o_aff"] for r in FIXTURE if r["task"] == t])
        assert len(o) >= 10 and (o > 0.5).any() and (o < 0.1).any()


@pytest.mark.parametrize("rec", FAST, ids=lambda r: f"{r['task']}-{r['seed']}")
def test_sample_scene_reproduces_pinned_scene(rec):
    _check(rec)


@pytest.mark.slow
@pytest.mark.parametrize("rec", FIXTURE, ids=lambda r: f"{r['task']}-{r['seed']}")
def test_sample_scene_reproduces_every_pinned_scene(rec):
    _check(rec)
