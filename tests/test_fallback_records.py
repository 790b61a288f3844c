"""A broken setup fails loudly, an episode error keeps what ran, and every fallback reaches the trace."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from atap.episode.config import ATAPConfig
from atap.episode.decisions import NextView
from atap.episode.gt_guard import guarded
from atap.episode.methods import METHODS, describe_method
from atap.episode.recording import load_recording
from atap.episode.session import ATAP, Session
from atap.episode.sim_episode import gt_grasp_decision, run_episode
from atap.errors import ConfigError, GroundTruthAccessError, InvalidObservationError, PerceptionError
from atap.perception.shape_prior import ParametricShapePrior
from atap.sim.scenes import sample_scene


@pytest.fixture(scope="module")
def mug_scene():
    world, scene = sample_scene("mug-pour", 2)
    yield world, scene
    world.close()


def test_a_config_error_while_building_a_method_is_raised_not_scored(mug_scene, monkeypatch):
    world, scene = mug_scene

    def broken(config, robot, world, scene):
        raise ConfigError("synthetic: a bad generator id")

    monkeypatch.setitem(METHODS, "broken", broken)
    with pytest.raises(ConfigError, match="synthetic"):
        run_episode(world, scene, "broken", execute=False)


def test_an_error_mid_episode_keeps_the_trace_and_the_views(mug_scene, monkeypatch):
    world, scene = mug_scene
    real_step, calls = Session.step, []

    def step(self, obs=None):
        calls.append(obs)
        if len(calls) == 2:
            self.add_observation(obs)
            raise PerceptionError("synthetic: registration diverged")
        return real_step(self, obs)

    monkeypatch.setattr(Session, "step", step)
    state = world.save_state()
    try:
        res = run_episode(world, scene, "recon-nbv", execute=False)
    finally:
        world.restore_state(state)
        world.move_to_initial_view()
    assert len(calls) == 2, "recon-nbv should take a view before the injected failure"
    assert len(res.trace) == 1 and res.trace[0]["decision"] == "view"
    assert res.steps == 1                                   # the view it moved to is counted
    assert res.failure_stage == "target_localisation"
    assert "synthetic: registration diverged" in res.failure_reason
    assert any(n.startswith("episode stopped: PerceptionError") for n in res.notes)


def test_gt_feasibility_marks_a_method_as_oracle():
    assert not describe_method("atap")["oracle"]
    row = describe_method("atap", ATAPConfig().replace(feasibility="gt"))
    assert row["oracle"] and "ORACLE" in row["doc"]
    assert describe_method("oracle-nbv")["oracle"]


def test_gt_grasp_says_when_its_grasp_was_re_planned(mug_scene):
    world, scene = mug_scene
    assert scene.gt_grasp is not None
    assert not gt_grasp_decision(world, scene).reason.startswith("fallback")
    replanned = gt_grasp_decision(world, replace(scene, gt_grasp=None))
    assert replanned.reason.startswith("fallback") and "not verified" in replanned.reason


def test_the_guard_hides_the_wrapped_handle(mug_scene):
    gw, gs = guarded(*mug_scene, "atap")
    for attr in ("_target", "_allowed"):
        with pytest.raises(GroundTruthAccessError):
            getattr(gw, attr)
    assert gs.seed == mug_scene[1].seed


@pytest.mark.parametrize("override, match", [
    ("seed=abc", "seed='abc'"), ("planner.T=true", "PlannerConfig.T=True"), ("planner.T=2.5", "T=2.5"),
    ("planner.T=[1,", "not valid YAML"), ("grasp_generator_options=[1, 2]", "must be a mapping"),
    ("grasp_generator_options={n_seeds: 9}", "single_view"),
])
def test_mistyped_overrides_are_config_errors(override, match):
    with pytest.raises(ConfigError, match=match):
        ATAPConfig().with_overrides([override])


def test_yaml_exponent_strings_are_numbers():
    assert ATAPConfig().with_overrides(["feasibility_open_margin=1e-3"]).feasibility_open_margin == 0.001


def test_a_malformed_frame_is_an_observation_error_before_segmentation(mug_scene):
    world, _ = mug_scene
    obs = world.observe()
    bad = type(obs)(rgb=obs.rgb, depth=obs.depth[..., None], K=obs.K, T_base_cam=obs.T_base_cam, sim=obs.sim)
    with pytest.raises(InvalidObservationError, match="depth must be"):
        ATAP().start("pour some water", bad)


def _recording(tmp_path, meta):
    (tmp_path / "episode.json").write_text(meta if isinstance(meta, str) else json.dumps(meta))
    return tmp_path


def test_broken_recordings_get_typed_errors(tmp_path):
    from PIL import Image

    with pytest.raises(ConfigError, match="not valid JSON"):
        load_recording(_recording(tmp_path, "{frames: ["))
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "rgb.png")
    np.save(tmp_path / "depth.npy", np.ones((4, 4), np.float32))
    frame = {"rgb": "rgb.png", "depth": "depth.npy", "K": [[1, 0, 2], [0, 1, 2], [0, 0]],
             "T_base_cam": np.eye(4).tolist()}
    with pytest.raises(ConfigError, match="instruction"):
        load_recording(_recording(tmp_path, {"frames": [frame]}))
    with pytest.raises(InvalidObservationError, match="malformed K"):
        load_recording(_recording(tmp_path, {"instruction": "pour some water", "frames": [frame]}))
    frame = dict(frame, K=[[1, 0, 2], [0, 1, 2], [0, 0, 1]], masks="missing.png")
    with pytest.raises(ConfigError, match="frame 0"):
        load_recording(_recording(tmp_path, {"instruction": "pour some water", "frames": [frame]}))


def test_a_prior_mean_stand_in_is_named_in_the_completion():
    rng = np.random.default_rng(0)
    flat = np.column_stack([rng.uniform(0.40, 0.46, 400), rng.uniform(-0.03, 0.03, 400), np.full(400, 0.01)])
    (comp,) = ParametricShapePrior().complete(flat, None, "mug")
    assert "prior mean" in comp.params["fallback"]


class _EmptyGenerator:
    """A grasp generator that finds nothing and says why."""

    kind = "empty"

    def generate_with_info(self, *args, **kwargs):
        return [], {"reason": "synthetic: the part is too thin"}


def test_an_empty_generator_says_why_in_the_trace(mug_scene):
    world, _ = mug_scene
    session = ATAP(ATAPConfig().with_overrides(["planner.T=0"])).start("pour some water", world.observe())
    session.grasp_generator = _EmptyGenerator()
    decision = session.step()
    assert not isinstance(decision, NextView) and not decision.ok
    assert any("synthetic: the part is too thin" in n for n in session.trace[-1].notes)
    assert session.predicted_affordance() is not None


def test_the_evaluated_affordance_is_the_one_the_grasp_was_ranked_with(mug_scene):
    world, _ = mug_scene
    session = ATAP(ATAPConfig().with_overrides(["planner.T=0"])).start("pour some water", world.observe())
    session.step()
    session._grasp_affordance = np.zeros((0, 3))          # a baseline that ranked by quality alone
    assert session.predicted_affordance().shape == (0, 3)



@pytest.mark.parametrize("override", ["mask_provider=bogus", "grasp_generator=bogus", "task_parser=bogus"])
def test_a_benchmark_with_a_bad_component_id_fails_before_any_episode(override):
    from atap.eval.bench import plan_episodes

    with pytest.raises(ConfigError, match="bogus"):
        plan_episodes(["mug-pour"], [0], ["fixed-view", "atap"], ATAPConfig().with_overrides([override]))
