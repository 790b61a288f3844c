"""Solvability by repeated GT trials, and the scene cache: a cached scene is the scene drawn without it."""

from __future__ import annotations

import json

import numpy as np

import atap.sim.gt_grasps as gt_grasps
from atap.sim.gt_antipodal import GTGrasp
from atap.sim.scene_cache import SceneCache, scene_key
from atap.sim.scene_types import SceneConfig
from atap.sim.scenes import sample_scene


class _Outcome:
    def __init__(self, fgs: bool, reason: str):
        self.fgs, self.reason = fgs, reason

    def to_dict(self) -> dict:
        return {"fgs": self.fgs, "reason": self.reason}


class _World:
    def __init__(self):
        self.restored = 0

    def save_state(self) -> int:
        return 7

    def restore_state(self, state: int) -> None:
        assert state == 7
        self.restored += 1


def _grasp(x: float) -> GTGrasp:
    T = np.eye(4)
    T[0, 3] = x
    return GTGrasp(T, 0.01, np.zeros((2, 3)), 0.5)


def test_a_grasp_must_win_every_trial_and_the_next_candidate_is_tried(monkeypatch):
    g1, g2 = _grasp(0.1), _grasp(0.2)
    script = {0.1: [True, False], 0.2: [True, True]}       # g1 wins its first trial and slips in the second
    calls = []

    def fake_execute(world, T, width, target_id, cfg=None):
        x = float(T[0, 3])
        ok = script[x][sum(c == x for c in calls)]
        calls.append(x)
        return _Outcome(ok, "ok" if ok else "slip")

    monkeypatch.setattr(gt_grasps, "gt_affordance_grasps", lambda *a, **k: [g1, g2])
    monkeypatch.setattr(gt_grasps, "execute_grasp", fake_execute)
    world = _World()
    grasp, out = gt_grasps.executed_gt_grasp(world, 3, 0, 30, None, candidates=2, trials=2)
    assert grasp is g2 and out["fgs"] and calls == [0.1, 0.1, 0.2, 0.2]
    assert world.restored == 4                               # every execution is undone
    calls.clear()
    grasp, _ = gt_grasps.executed_gt_grasp(_World(), 3, 0, 30, None, candidates=2, trials=1)
    assert grasp is g1                                       # one trial would have accepted the knife-edge grasp
    calls.clear()
    monkeypatch.setattr(gt_grasps, "gt_affordance_grasps", lambda *a, **k: [g1])
    grasp, out = gt_grasps.executed_gt_grasp(_World(), 3, 0, 30, None, candidates=2, trials=2)
    assert grasp is None and out["reason"] == "slip"         # the first failure names the rejection


def test_scene_key_covers_seed_config_and_objects(tmp_path):
    base = {"scene": SceneConfig().to_dict()}
    k = scene_key("mug-pour", 0, base, None)
    assert k == scene_key("mug-pour", 0, base, None)
    assert k != scene_key("mug-pour", 1, base, None)
    assert k != scene_key("knife-cut", 0, base, None)
    assert k != scene_key("mug-pour", 0, {"scene": SceneConfig(gt_trials=1).to_dict()}, None)
    f = tmp_path / "objects.yaml"
    f.write_text("objects: []\n")
    assert k != scene_key("mug-pour", 0, base, str(f))


def _state(world, scene) -> tuple:
    g = scene.gt_grasp
    return (scene.attempt, scene.rejected, round(scene.o_aff, 12), world.object_pose(scene.target_id).tobytes(),
            g.T_base_grasp.tobytes(), g.width, g.contacts.tobytes(), g.quality, world.observe().depth.tobytes())


def test_cached_scene_is_the_scene_drawn_without_a_cache(tmp_path):
    states = []
    for cache in ("", tmp_path, tmp_path):                   # no cache, miss, hit
        world, scene = sample_scene("knife-cut", 1, cache_dir=cache)
        try:
            states.append(_state(world, scene))
        finally:
            world.close()
    assert states[0] == states[1] == states[2]
    entries = list(tmp_path.glob("knife-cut-1-*.json"))
    assert len(entries) == 1
    d = json.loads(entries[0].read_text())
    assert d["attempt"] == states[0][0] and d["gt_grasp"]["width"] == states[0][5]
    entries[0].write_text("{not json")                       # a broken entry is a miss, redrawn and rewritten
    world, scene = sample_scene("knife-cut", 1, cache_dir=tmp_path)
    try:
        assert _state(world, scene) == states[0]
    finally:
        world.close()
    assert SceneCache(tmp_path).load("knife-cut", 1, d["key"]) is not None


def test_the_environment_names_the_default_cache(tmp_path, monkeypatch):
    import atap.sim.scenes as scenes
    from atap.sim.scene_cache import CACHE_ENV, default_cache_dir

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert default_cache_dir() == str(tmp_path)
    world, scene = sample_scene("knife-cut", 1)                 # a miss: drawn into $ATAP_SCENE_CACHE
    world.close()
    assert len(list(tmp_path.glob("knife-cut-1-*.json"))) == 1

    def no_draw(*a, **k):
        raise AssertionError("a cached scene was drawn again")
    monkeypatch.setattr(scenes, "_accepted_draw", no_draw)
    world, again = sample_scene("knife-cut", 1)                 # a hit: not drawn
    world.close()
    assert again.attempt == scene.attempt
    try:
        sample_scene("knife-cut", 1, cache_dir="")              # "": no cache, whatever the environment says
    except AssertionError as exc:
        assert "drawn again" in str(exc)
    else:
        raise AssertionError('cache_dir="" read the cache')


def test_the_committed_test_scene_cache_is_current():
    """tests/data/scene_cache (the fast suite's scenes, tests/conftest.py) was written by today's sampler."""
    from pathlib import Path

    import os

    import pytest

    from atap.sim.scene_cache import sampler_code_hash

    if os.environ.get("ATAP_TEST_SCENE_CACHE") == "write":
        pytest.skip("this session (make test-cache) is writing the cache")
    entries = sorted((Path(__file__).parent / "data" / "scene_cache").glob("*.json"))
    assert entries, "tests/data/scene_cache is empty: run `make test-cache`"
    stale = [e.name for e in entries if json.loads(e.read_text()).get("code") != sampler_code_hash()]
    assert not stale, (f"{len(stale)} of {len(entries)} test scenes were drawn by another sampler (atap.sim / "
                       f"atap.geometry changed), so the suite draws them again: run `make test-cache`")
