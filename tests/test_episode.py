"""Closed loop in the simulator: session API, run_episode, demo report, recordings and CLI."""

import json

import numpy as np
import pytest

from atap.cli import main as cli_main
from atap.episode.config import ATAPConfig
from atap.episode.decisions import GraspDecision, NextView
from atap.episode.recording import plan_from_recording, record_episode
from atap.episode.session import ATAP
from atap.episode.robots import SimRobot
from atap.episode.sim_episode import run_episode
from atap.errors import AtapError, ConfigError, InvalidObservationError, UnknownInstructionError
from atap.sim.scenes import sample_scene


@pytest.fixture(scope="module")
def mug_scene():
    world, scene = sample_scene("mug-pour", 2)
    yield world, scene
    world.close()


def test_session_api_returns_views_then_a_grasp(mug_scene):
    world, scene = mug_scene
    state = world.save_state()
    q0 = world.panda.arm_q()
    try:
        session = ATAP(ATAPConfig(), robot=SimRobot(world, grasp_exclude=(scene.target_id,))).start(
            "Pour me some water!", world.observe())
        assert session.task.task_id == "mug-pour"
        decision = session.step()
        n_views = 0
        while isinstance(decision, NextView):
            assert decision.T_base_cam.shape == (4, 4)
            assert {"delta_H", "q_bar", "c_move", "total"} <= set(decision.scores)
            assert world.move_camera_to(decision.T_base_cam).ok
            n_views += 1
            decision = session.step(world.observe())
        assert isinstance(decision, GraspDecision)
        assert n_views <= session.config.planner.T
        rec = session.trace[0]
        assert rec.hypotheses and "w" in rec.hypotheses[0] and "perception_update" in rec.timings
        assert json.dumps([r.to_dict() for r in session.trace])  # JSON-able trace
        with pytest.raises(AtapError, match="already returned its grasp"):
            session.step()
    finally:
        world.restore_state(state)
        world.panda.set_arm_q(q0)


def test_session_rejects_bad_input(mug_scene):
    world, _ = mug_scene
    with pytest.raises(UnknownInstructionError):
        ATAP().start("fly to the moon", world.observe())
    obs = world.observe()
    bad = type(obs)(rgb=obs.rgb, depth=np.full_like(obs.depth, np.nan), K=obs.K, T_base_cam=obs.T_base_cam, sim=obs.sim)
    with pytest.raises(InvalidObservationError):
        ATAP().start("pour some water", bad)


def test_config_overrides_and_hash():
    cfg = ATAPConfig().with_overrides(["planner.T=3", "perception.registration.K=2"])
    assert cfg.planner.T == 3 and cfg.perception.registration.K == 2
    assert cfg.hash() != ATAPConfig().hash()
    assert ATAPConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError):
        ATAPConfig().with_overrides(["planner.nope=1"])
    with pytest.raises(ConfigError):
        ATAPConfig().with_overrides(["T3"])


@pytest.mark.parametrize("task,seed", [("mug-pour", 2), ("knife-cut", 1), ("scissors-cut", 3)])
def test_run_episode_end_to_end(task, seed):
    world, scene = sample_scene(task, seed)
    try:
        res = run_episode(world, scene, "atap")
    finally:
        world.close()
    d = res.to_dict()
    json.dumps(d, default=str)
    assert 0 <= res.steps <= 5 and res.trace
    assert res.failure_stage is None or res.failure_stage in (
        "target_localisation", "affordance_prediction", "grasp_selection", "grasp_execution")
    assert res.fgs <= res.gs
    assert 0.0 <= res.affordance_visibility <= 1.0


@pytest.mark.parametrize("task", ["mug-pour", "knife-cut", "scissors-cut"])
def test_demo_writes_report(tmp_path, task):
    assert cli_main(["demo", "--task", task, "--seed", "2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "result.json").read_text())["task"] == task


def test_plan_on_recording_matches_live_session(tmp_path):
    out = record_episode("mug-pour", 2, tmp_path / "rec", steps=2)
    live = json.loads((out / "live_decision.json").read_text())
    replayed = plan_from_recording(out).to_dict()
    assert replayed["decision"] == live["decision"]
    key = "T_base_cam" if live["decision"] == "view" else "T_base_grasp"
    assert np.allclose(np.array(replayed[key], float), np.array(live[key], float), atol=1e-6)


def test_cli_parse(capsys):
    assert cli_main(["parse", "pour some water"]) == 0
    spec = json.loads(capsys.readouterr().out)
    assert spec == {"target_category": "mug", "affordance": "handle", "task_id": "mug-pour"}
    assert cli_main(["parse", "fly to the moon"]) == 2
    assert "UnknownInstructionError" in capsys.readouterr().err


def test_imagined_surface_only_where_the_views_missed_it():
    """A completion sheet 2 mm off the observed face (misregistered duplicate) is dropped with the
    default gap; the unobserved far face 2 cm away is kept; gap 0 keeps both; radius 0 none."""
    from types import SimpleNamespace

    from atap.episode.session import Session, StepRecord

    g = np.stack(np.meshgrid(np.linspace(0, 0.04, 21), np.linspace(0, 0.04, 21)), -1).reshape(-1, 2)
    observed = np.c_[g, np.zeros(len(g))]
    duplicate = observed + [0.0, 0.0, 0.002]
    far_face = observed + [0.0, 0.0, 0.02]
    comp = np.concatenate([duplicate, far_face])

    def imagined(config):
        s = Session.__new__(Session)
        s.config = config
        s._state = SimpleNamespace(points=observed, view_ids=np.zeros(len(observed), int),
                                  hypotheses=[SimpleNamespace(points=comp)])
        rec = StepRecord(t=0, n_frames=1, hypotheses=[], H_t=0.0, r_t=0.0, decision="")
        return s._imagined_points(SimpleNamespace(k_star=0), comp, rec)

    pts = imagined(ATAPConfig())
    assert len(pts) == len(far_face) and np.isclose(pts[:, 2], 0.02).all()
    assert len(imagined(ATAPConfig(grasp_completion_gap=0.0))) == len(comp)
    assert len(imagined(ATAPConfig(grasp_completion_radius=0.0))) == 0


@pytest.mark.parametrize("override", ["grasp_completion_gap=-0.01", "grasp_completion_radius=.nan", "scene_crop=-1"])
def test_bad_grasp_cloud_config_is_a_config_error(override):
    with pytest.raises(ConfigError, match=override.split("=")[0]):
        ATAPConfig().with_overrides([override])


def test_an_unreachable_view_is_replaced_by_the_next_best_then_the_grasp(mug_scene):
    from atap.episode.session import MAX_VIEW_RETRIES

    world, scene = mug_scene
    session = ATAP(ATAPConfig(), robot=SimRobot(world, grasp_exclude=(scene.target_id,))).start(
        "Pour me some water!", world.observe())
    first = session.step()
    assert isinstance(first, NextView)
    offered = [first.T_base_cam]
    decision = session.view_unreachable("test: the arm is blocked")
    while isinstance(decision, NextView):
        assert decision.step == first.step and not any(np.allclose(decision.T_base_cam, T) for T in offered)
        offered.append(decision.T_base_cam)
        decision = session.view_unreachable("test: the arm is blocked")
    assert isinstance(decision, GraspDecision) and session.trace[-1].termination == "view_unreachable"
    assert len(offered) == MAX_VIEW_RETRIES + 1
    assert sum("unreachable" in n for n in session.notes) == MAX_VIEW_RETRIES + 1
    with pytest.raises(AtapError):
        session.view_unreachable()
