"""Ground-truth isolation enforced at run time (atap.episode.gt_guard), not by reading source text."""

from __future__ import annotations

import pytest

from atap.episode import methods as registry
from atap.episode.config import ATAPConfig
from atap.episode.gt_guard import GroundTruthGuard, guarded
from atap.episode.methods import METHODS, ORACLE_METHODS, effective_config
from atap.episode.session import ATAP
from atap.episode.sim_episode import run_episode, run_session_in_world
from atap.errors import GroundTruthAccessError
from atap.sim.scenes import sample_scene

TASKS = ("mug-pour", "knife-cut", "scissors-cut")
NON_ORACLE = sorted(m for m in METHODS if m not in ORACLE_METHODS)


@pytest.fixture(scope="module", params=TASKS)
def scene(request):
    world, sc = sample_scene(request.param, 0)
    yield world, sc
    world.close()


def test_guard_allows_only_the_declared_attributes(scene):
    world, sc = scene
    gw, gs = guarded(world, sc, "atap")
    assert gs.seed == sc.seed
    for handle, attr in ((gw, "object_ids"), (gw, "model"), (gw, "client"), (gs, "target_id"), (gs, "o_aff")):
        with pytest.raises(GroundTruthAccessError, match=attr):
            getattr(handle, attr)
    with pytest.raises(GroundTruthAccessError):
        gw.cfg = None


@pytest.mark.parametrize("method", NON_ORACLE)
def test_every_non_oracle_method_runs_under_the_guard(scene, method):
    """One episode (one view step, no execution) of each non-oracle method on each task: it reaches a
    grasp decision although its world and scene handles raise on any ground-truth read."""
    world, sc = scene
    cfg = effective_config(method, ATAPConfig().with_overrides(["planner.T=1"]))
    res = run_episode(world, sc, method, cfg, execute=False)
    assert res.grasp, f"{method}: no grasp decision ({res.notes})"
    world.move_to_initial_view()


def test_a_method_that_reads_ground_truth_fails_loudly(scene, monkeypatch):
    world, sc = scene

    def peeking(config, robot, world, scene):
        """A 'method' that reads the target's pose from the simulator."""
        world.object_pose(scene.target_id)
        return ATAP(config, robot=robot)

    monkeypatch.setitem(METHODS, "peeking", peeking)
    with pytest.raises(GroundTruthAccessError, match="object_pose"):
        run_session_in_world(world, sc, "peeking", ATAPConfig())
    monkeypatch.setitem(METHODS, "peeking-oracle", peeking)
    monkeypatch.setattr(registry, "ORACLE_METHODS", ORACLE_METHODS | {"peeking-oracle"})
    session, _, _ = run_session_in_world(world, sc, "peeking-oracle", ATAPConfig().with_overrides(["planner.T=0"]))
    assert session is not None          # declared oracle: the real handles
    assert not isinstance(world, GroundTruthGuard)
