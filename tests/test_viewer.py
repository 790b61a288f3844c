"""The rerun recording of an episode (atap.eval.viewer, issue 13): what is logged reads back as logged,
observing a session changes none of its decisions, and without rerun-sdk the flags fail with the hint."""

import sys

import numpy as np
import pytest

from atap.cli import main
from atap.episode.sim_episode import run_episode
from atap.errors import MissingDependencyError
from atap.sim.scenes import sample_scene

EXPECTED = {"/world/camera", "/world/camera/image", "/world/camera/image/rgb", "/world/camera/image/depth",
            "/world/target_cloud", "/world/scene_cloud", "/world/occluders", "/world/views/candidates",
            "/world/views/chosen", "/world/hypotheses/k0/completion", "/world/hypotheses/k0/affordance",
            "/world/grasp/candidates", "/world/grasp/chosen", "/scalars/H_t", "/scalars/hypotheses/k0/w",
            "/scalars/hypotheses/k0/rho", "/scalars/grasp/Q", "/text/step",
            "/eval/gt_mesh/target", "/eval/gt_affordance", "/eval/outcome"}


def _chunks(path, entity):
    import rerun.chunk as rc

    return [c for c in rc.RrdReader(str(path)).store().stream().to_chunks() if c.entity_path == entity]


def _column(path, entity, column):
    """[(step, value)] of one component column of an entity, in step order."""
    out = []
    for ch in _chunks(path, entity):
        rb = ch.to_record_batch()
        out += list(zip(rb.column("step").to_pylist(), rb.column(column).to_pylist()))
    return sorted(out, key=lambda sv: sv[0])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Mug seed 0 (the demo scene, which moves the camera): one episode recorded, one not."""
    pytest.importorskip("rerun")
    from atap.eval.viewer import RerunRecorder

    path = tmp_path_factory.mktemp("rrd") / "episode.rrd"
    world, scene = sample_scene("mug-pour", 0)
    snaps = []
    try:
        with RerunRecorder(path) as rec:
            rec.log_ground_truth(world, scene)
            result = run_episode(world, scene, "atap", observers=[rec, snaps.append])
            rec.log_outcome(result)
    finally:
        world.close()
    world, scene = sample_scene("mug-pour", 0)
    try:
        plain = run_episode(world, scene, "atap")
    finally:
        world.close()
    return path, snaps, result, plain, rec


def test_rrd_entities_steps_and_cloud_round_trip(recorded):
    import rerun.chunk as rc

    path, snaps, result, _, rec = recorded
    assert result.steps >= 1, "the demo scene should move the camera at least once"
    paths = set(rc.RrdReader(str(path)).store().schema().entity_paths())
    assert EXPECTED <= paths, f"missing entities: {sorted(EXPECTED - paths)}"
    H = _column(path, "/scalars/H_t", "Scalars:scalars")
    assert [s for s, _ in H] == list(range(len(result.trace))) == [s.t for s in snaps]
    assert np.allclose([v[0] for _, v in H], [s.H_t for s in snaps])
    cloud = _column(path, "/world/target_cloud", "Points3D:positions")
    assert len(cloud) == len(snaps)
    logged = np.array(cloud[-1][1], np.float32)
    assert np.array_equal(logged, snaps[-1].target_points.astype(np.float32))
    assert rec.n_steps == len(snaps)


def test_rrd_eval_entities_are_apart_from_the_planner(recorded):
    """GT lives under eval/ only: the static GT affordance is not any of the planner's clouds."""
    path, snaps, *_ = recorded
    gt = np.array(_chunks(path, "/eval/gt_affordance")[0].to_record_batch().column("Points3D:positions").to_pylist()[0])
    A = snaps[-1].hypotheses[snaps[-1].k_star].affordance
    assert gt.shape[1] == 3 and not (len(gt) == len(A) and np.allclose(gt, A))


def test_observing_a_session_changes_no_decision(recorded):
    _, snaps, result, plain, _ = recorded
    strip = [{k: v for k, v in r.items() if k != "timings"} for r in result.trace]
    assert strip == [{k: v for k, v in r.items() if k != "timings"} for r in plain.trace]
    assert result.grasp == plain.grasp and result.fgs == plain.fgs
    last = snaps[-1]
    assert last.grasps is not None and last.grasps.top, "the grasp step logs its top candidates"
    assert np.allclose(last.decision.T_base_grasp, np.array(result.grasp["T_base_grasp"]))
    assert [s.record["hypotheses"] for s in snaps] == [r["hypotheses"] for r in result.trace]


@pytest.fixture
def no_rerun(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)   # import rerun -> ImportError


def test_recorder_without_rerun_names_the_extra(no_rerun, tmp_path):
    from atap.eval.viewer import RerunRecorder

    with pytest.raises(MissingDependencyError, match=r"atap\[viewer\]"):
        RerunRecorder(tmp_path / "x.rrd")


@pytest.mark.parametrize("argv", [["demo", "--rrd", "{tmp}/d.rrd", "--out", "{tmp}/demo"],
                                  ["bench", "--tasks", "mug-pour", "--seeds", "0", "--methods", "fixed-view",
                                   "--out", "{tmp}/b", "--rrd-dir", "{tmp}/rrd", "--quiet"]])
def test_cli_rrd_flags_without_rerun_fail_before_running(no_rerun, tmp_path, capsys, argv):
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    assert "pip install 'atap[viewer]'" in capsys.readouterr().err
    assert not (tmp_path / "demo").exists() and not (tmp_path / "b").exists()


def test_plan_recording_writes_rrd(tmp_path):
    pytest.importorskip("rerun")
    from atap.episode.recording import record_episode

    rec = record_episode("mug-pour", 2, tmp_path / "rec", steps=2)
    assert main(["plan", str(rec), "--rrd", str(tmp_path / "plan.rrd")]) == 0
    H = _column(tmp_path / "plan.rrd", "/scalars/H_t", "Scalars:scalars")
    assert [s for s, _ in H] == [0, 1]


def test_bench_rrd_dir_writes_one_file_per_episode(tmp_path):
    pytest.importorskip("rerun")
    import json

    argv = ["bench", "--tasks", "mug-pour", "--seeds", "0", "--methods", "fixed-view", "--out", str(tmp_path / "b"),
            "--executor", "inline", "--rrd-dir", str(tmp_path / "rrd"), "--quiet"]
    assert main(argv) == 0
    files = list((tmp_path / "rrd").glob("*.rrd"))
    assert len(files) == 1 and files[0].name.startswith("mug-pour")
    row = json.loads((tmp_path / "b" / "results.jsonl").read_text().splitlines()[0])
    assert row["status"] == "ok" and row["timings"]["rrd_logging"] > 0
    assert _column(files[0], "/scalars/H_t", "Scalars:scalars")[0][0] == 0
