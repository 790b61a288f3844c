"""Benchmark runner: resume (incl. SIGKILL), retries → error rows, lost workers, executors agree, Ray.

The pure-logic tests use a fake episode function (module level, so spawned workers can import it);
the resume and Ray tests run real episodes (knife-cut seeds 1-3, atap-no-active: a few seconds each).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from atap.cli import main as cli_main
from atap.episode.config import ATAPConfig
from atap.episode.methods import effective_config
from atap.errors import ConfigError
from atap.eval.bench import base_row, load_study_config, plan_episodes, run_bench, scene_interleaved, study_hash
from atap.eval.executors import InlineExecutor, run_all
from atap.eval.results import (RESULTS_FILE, ResultsWriter, dumps_row, read_results, read_runs,
                               strip_nondeterministic)
from atap.sim.sim_config import SimConfig

REPO = Path(__file__).resolve().parents[1]
RAISES_SEED = 13     #: the fake episode raises for this seed
DIES_SEED = 66       #: the fake episode kills its worker process for this seed


def fake_episode(spec) -> dict:
    """Deterministic stand-in for run_episode_spec: FGS on even seeds, steps = seed % 3."""
    if spec.seed == RAISES_SEED:
        raise ValueError(f"boom on seed {spec.seed}")
    if spec.seed >= 60:                  # the dead-worker test: episodes long enough to be in flight together
        time.sleep(0.2 if spec.seed == DIES_SEED else 0.6)
    if spec.seed == DIES_SEED and multiprocessing.parent_process() is not None:
        os._exit(7)          # a worker dying mid-episode (segfault, OOM kill)
    row = base_row(spec)
    row.update(gs=True, fgs=spec.seed % 2 == 0, steps=spec.seed % 3, o_aff=(spec.seed % 10) / 10.0,
               o_aff_bin="low", failure_stage=None if spec.seed % 2 == 0 else "grasp_execution",
               failure_reason="ok" if spec.seed % 2 == 0 else "slipped",
               timings={"episode": 0.01, "worker_clock": time.time()})
    return row


def _specs(seeds, methods=("atap-no-active",), task="knife-cut", config=None):
    return plan_episodes([task], list(seeds), list(methods), config or ATAPConfig())


def _raw_keys(path: Path) -> list[str]:
    keys = []
    for line in path.read_bytes().splitlines():
        try:
            keys.append(json.loads(line)["key"])
        except (ValueError, KeyError):
            pass
    return keys


# ---------------------------------------------------------------------------------------- planning
def test_plan_validates_and_keys_include_config_hash():
    specs = _specs([0, 1], methods=("atap", "atap-no-active"))
    assert [(s.seed, s.method) for s in specs] == [(0, "atap"), (0, "atap-no-active"), (1, "atap"),
                                                   (1, "atap-no-active")]
    other = _specs([0], methods=("atap", "atap-no-active"), config=ATAPConfig().with_overrides(["planner.T=3"]))
    assert other[0].key != specs[0].key and other[0].config["planner"]["T"] == 3
    # atap-no-active runs with T = 0 whatever T is asked for: same effective config, same key
    assert other[1].key == specs[1].key and other[1].config["planner"]["T"] == 0
    sim = SimConfig().to_dict()
    assert specs[0].key == f"knife-cut/0/atap/{study_hash(ATAPConfig().to_dict(), sim)}"
    assert specs[1].config_hash == study_hash(effective_config("atap-no-active", ATAPConfig()).to_dict(), sim) \
        != specs[0].config_hash
    cached = plan_episodes(["knife-cut"], [0, 1], ["atap", "atap-no-active"], scene_cache="results/x/scene_cache")
    assert [s.key for s in cached] == [s.key for s in specs]          # a cached scene is the same scene
    assert cached[0].scene_cache == os.path.abspath("results/x/scene_cache") and specs[0].scene_cache is None
    assert plan_episodes(["knife-cut"], [0], ["atap"], scene_cache="")[0].scene_cache == ""   # --no-scene-cache


def test_world_configs_are_in_the_row_and_its_hash(tmp_path):
    """World, scene and execution configs enter the key: a changed world never resumes into old rows."""
    base = _specs([0], methods=("atap",))[0]
    for override in ("world.noise_scale=2", "scene.keep_out=0.05", "execution.grasp_force=30"):
        config, sim = load_study_config(None, [override, "planner.T=2"])
        spec = plan_episodes(["knife-cut"], [0], ["atap"], config, sim=sim)[0]
        section, rest = override.split(".", 1)
        field_name, value = rest.split("=")
        assert spec.sim[section][field_name] == float(value) and spec.config["planner"]["T"] == 2
        assert spec.key != base.key and base_row(spec)["sim"] == spec.sim
    cfg_file = tmp_path / "study.yaml"
    cfg_file.write_text("planner: {T: 2}\nworld: {noise_scale: 2}\n")
    config, sim = load_study_config(str(cfg_file))
    assert config.planner.T == 2 and sim.world.noise_scale == 2 and sim.scene == SimConfig().scene
    assert SimConfig.from_dict(json.loads(json.dumps(sim.to_dict()))) == sim
    with pytest.raises(ConfigError, match="unknown field"):
        load_study_config(None, ["world.nope=1"])


def test_baseline_section_override_changes_only_that_baselines_key():
    base = plan_episodes(["knife-cut"], [0], ["atap", "recon-nbv", "fixed-view"], ATAPConfig())
    over = plan_episodes(["knife-cut"], [0], ["atap", "recon-nbv", "fixed-view"],
                         ATAPConfig().with_overrides(["recon.min_gain=5"]))
    same = [a.key == b.key for a, b in zip(base, over)]
    assert same == [True, False, True]
    assert over[1].config["recon"]["min_gain"] == 5 and over[0].config["recon"]["min_gain"] != 5
    with pytest.raises(ConfigError):
        _specs([0], methods=("no-such-method",))
    with pytest.raises(ConfigError):
        plan_episodes(["juggle"], [0], ["atap"])
    assert cli_main(["bench", "--tasks", "knife-cut", "--seeds", "0", "--methods", "nope", "--out", "/tmp/x"]) == 2
    assert cli_main(["bench", "--tasks", "knife-cut", "--seeds", "0", "--set", "planner.nope=1", "--out", "/tmp/x"]) == 2
    assert cli_main(["bench", "--split", "test", "--seeds", "0", "--out", "/tmp/x"]) == 2


def test_run_order_keeps_the_episodes_in_flight_on_different_scenes():
    specs = _specs([0, 1, 2], methods=("atap", "atap-no-active", "fixed-view"))
    order = scene_interleaved(specs, 2)
    assert sorted(s.key for s in order) == sorted(s.key for s in specs)
    assert [(s.seed, s.method) for s in order[:6]] == [(0, "atap"), (1, "atap"), (0, "atap-no-active"),
                                                       (1, "atap-no-active"), (0, "fixed-view"), (1, "fixed-view")]
    assert [s.seed for s in order[6:]] == [2, 2, 2]
    assert scene_interleaved(specs, 1) == specs


def test_splits_are_disjoint_dev_and_held_out_test_seeds():
    from atap.cli import SPLITS, _seeds

    splits = {k: set(_seeds(v)) for k, v in SPLITS.items()}
    assert splits["dev"] == set(range(100)) and splits["test"] == set(range(1000, 1100))
    assert splits["test2"] == set(range(1100, 1200)) and splits["test3"] == set(range(1200, 1300))
    assert splits["test4"] == set(range(1300, 1400)) and splits["test5"] == set(range(1400, 1500))
    assert splits["test6"] == set(range(1500, 1600)) and splits["test7"] == set(range(1600, 1700))
    assert splits["test8"] == set(range(1700, 2000))
    names = sorted(splits)
    assert all(not splits[a] & splits[b] for i, a in enumerate(names) for b in names[i + 1:])


def test_objects_file_is_part_of_the_key(tmp_path):
    f = tmp_path / "objs.yaml"
    f.write_text("objects: []\n")
    a = plan_episodes(["knife-cut"], [0], ["atap"], objects_file=str(f))[0]
    f.write_text("objects: [] # edited\n")
    b = plan_episodes(["knife-cut"], [0], ["atap"], objects_file=str(f))[0]
    assert a.objects == str(f) and a.key != b.key and a.key.startswith(_specs([0], methods=("atap",))[0].key)


# ---------------------------------------------------------------------------------------- results file
def test_writer_reader_handle_torn_lines(tmp_path):
    path = tmp_path / RESULTS_FILE
    spec_a, spec_b = _specs([0, 2])
    with ResultsWriter(path) as w:
        w.append(fake_episode(spec_a))
    with open(path, "ab") as f:                       # a write cut by SIGKILL: half a line, no newline
        f.write(dumps_row(fake_episode(spec_b))[:50].encode())
    res = read_results(path)
    assert list(res.rows) == [spec_a.key] and res.torn_lines == 1
    with ResultsWriter(path) as w:                    # the next writer starts on a fresh line
        w.append(fake_episode(spec_b))
    res = read_results(path)
    assert sorted(res.rows) == sorted([spec_a.key, spec_b.key]) and res.torn_lines == 1
    assert json.loads(dumps_row({"x": float("nan"), "key": "k"}))["x"] is None


# ---------------------------------------------------------------------------------------- runner logic
def test_resume_skips_finished_and_reruns_torn(tmp_path):
    specs = _specs(range(4))
    s1 = run_bench(specs[:2], tmp_path, executor="inline", progress=False, episode_fn=fake_episode)
    assert (s1.ran, s1.skipped) == (2, 0)
    path = tmp_path / RESULTS_FILE
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 30])          # tear the last row
    s2 = run_bench(specs, tmp_path, executor="inline", progress=False, episode_fn=fake_episode)
    assert (s2.skipped, s2.ran) == (1, 3)
    s3 = run_bench(specs, tmp_path, executor="inline", progress=False, episode_fn=fake_episode)
    assert (s3.skipped, s3.ran) == (4, 0)
    keys = _raw_keys(path)
    assert sorted(keys) == sorted(s.key for s in specs)           # every episode exactly once
    runs = read_runs(tmp_path)
    assert [r["ran"] for r in runs] == [2, 3, 0] and all(r["complete"] for r in runs)
    assert all(set(r["code"]) == {"atap", "commit", "dirty"} for r in runs)   # which code made the rows


def test_run_record_names_the_git_commit_of_the_imported_code():
    import subprocess
    from pathlib import Path

    import atap
    from atap.eval.results import code_version

    root = Path(atap.__file__).resolve().parents[2]
    if not (root / ".git").exists():
        pytest.skip("atap is not imported from a git checkout")
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    code = code_version()
    assert code["commit"] == head and len(head) == 40 and isinstance(code["dirty"], bool)


def test_raising_episode_becomes_error_row_after_retries(tmp_path):
    specs = _specs([12, RAISES_SEED, 14])
    s = run_bench(specs, tmp_path, executor="inline", retries=2, progress=False, episode_fn=fake_episode)
    assert (s.ran, s.ok, s.error) == (3, 2, 1)
    rows = read_results(tmp_path / RESULTS_FILE).rows
    bad = rows[specs[1].key]
    assert bad["status"] == "error" and bad["error"]["type"] == "ValueError"
    assert "boom on seed 13" in bad["error"]["message"] and "ValueError" in bad["error"]["traceback"]
    assert bad["error"]["where"] == "episode" and bad["runtime"]["attempts"] == 3
    assert bad["fgs"] is False and bad["gs"] is False
    assert all(rows[k]["status"] == "ok" and rows[k]["runtime"]["attempts"] == 1 for k in (specs[0].key, specs[2].key))
    # resume keeps the error row (no duplicate); --retry-errors replaces it in place
    assert run_bench(specs, tmp_path, executor="inline", progress=False, episode_fn=fake_episode).ran == 0
    s2 = run_bench(specs, tmp_path, executor="inline", progress=False, retry_errors=True, retries=0,
                   episode_fn=fake_episode)
    assert (s2.retried_errors, s2.ran, s2.error) == (1, 1, 1)
    assert sorted(_raw_keys(tmp_path / RESULTS_FILE)) == sorted(x.key for x in specs)


def test_driver_retries_lost_tasks_then_records_them():
    class Flaky(InlineExecutor):
        """Loses every task of seed 1 (as if its worker died) — attributable, like Ray."""

        attributable_loss = True

        def result(self, handle):
            if handle.spec.seed == 1:
                from atap.eval.executors import LostTask

                raise LostTask("worker died")
            return super().result(handle)

    specs = _specs([0, 1, 2])
    out = list(run_all(Flaky(), fake_episode, specs, retries=2,
                       on_lost=lambda spec, msg, n: {"status": "error", "key": spec.key, "msg": msg}, key=lambda s: s.key))
    assert sorted(s.key for s, _, _ in out) == sorted(s.key for s in specs)
    lost = [(row, n) for s, row, n in out if s.seed == 1]
    assert lost == [({"status": "error", "key": specs[1].key, "msg": "worker died"}, 3)]


def test_local_pool_dead_worker_is_isolated_and_recorded(tmp_path):
    """A worker that dies breaks the whole pool: the innocent episodes in flight are re-run (not
    charged) and complete; the killer is charged only when it dies alone, then recorded."""
    specs = _specs([64, DIES_SEED, 68, 70])
    s = run_bench(specs, tmp_path, executor="local", workers=2, retries=1, progress=False, episode_fn=fake_episode)
    rows = read_results(tmp_path / RESULTS_FILE).rows
    assert (s.ran, s.ok, s.error) == (4, 3, 1)
    dead = rows[specs[1].key]
    assert dead["status"] == "error" and dead["error"]["where"] == "lost" and dead["runtime"]["attempts"] == 2
    assert all(rows[x.key]["status"] == "ok" for x in specs if x.seed != DIES_SEED)


def test_same_rows_inline_and_process_pool(tmp_path):
    specs = _specs(range(6), methods=("atap", "atap-no-active"))
    run_bench(specs, tmp_path / "a", executor="inline", progress=False, episode_fn=fake_episode)
    run_bench(specs, tmp_path / "b", executor="local", workers=2, progress=False, episode_fn=fake_episode)
    a = {k: strip_nondeterministic(r) for k, r in read_results(tmp_path / "a" / RESULTS_FILE).rows.items()}
    b = {k: strip_nondeterministic(r) for k, r in read_results(tmp_path / "b" / RESULTS_FILE).rows.items()}
    assert a == b and len(a) == 12
    rows_b = read_results(tmp_path / "b" / RESULTS_FILE).rows.values()
    assert {r["runtime"]["executor"] for r in rows_b} == {"local"}


WORKER_THREADS_MAIN = """
import numpy  # a main module that loads numpy before the pool exists (as benchmarks/bench_workers.py does)
import json
import os
from atap.eval.executors import THREAD_ENV, LocalExecutor

def threads(_spec):
    import threadpoolctl
    return {p["internal_api"]: p["num_threads"] for p in threadpoolctl.threadpool_info()}

if __name__ == "__main__":
    before = dict(os.environ)
    ex = LocalExecutor(workers=2)
    print(json.dumps({"pools": ex.result(ex.submit(threads, None)), "env_kept": dict(os.environ) == before}))
    ex.close()
"""


def test_local_workers_start_with_one_thread_per_numeric_library(tmp_path):
    """Pool workers inherit THREAD_ENV when they spawn, so numpy's OpenBLAS runs one thread in each even
    when the parent's main module had loaded numpy; the parent's own environment is left as it was."""
    pytest.importorskip("threadpoolctl")
    main = tmp_path / "main.py"
    main.write_text(WORKER_THREADS_MAIN)
    out = subprocess.run([sys.executable, str(main)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["env_kept"] and set(got["pools"].values()) == {1}, got


# ---------------------------------------------------------------------------------------- real episodes
REAL_ARGS = ["--tasks", "knife-cut", "--seeds", "1-3", "--methods", "atap-no-active"]


def _bench_cmd(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "atap", "bench", *REAL_ARGS, "--out", str(out), "--quiet", *extra]


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory):
    """Run the real 3-episode bench as a subprocess, SIGKILL it after its first row, re-run it."""
    out = tmp_path_factory.mktemp("resume")
    path = out / RESULTS_FILE
    proc = subprocess.Popen(_bench_cmd(out, "--workers", "1"), cwd=REPO, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and read_results(path).rows:
                break
            time.sleep(0.1)
        rows_at_kill = len(read_results(path).rows) if path.exists() else 0
        os.kill(proc.pid, signal.SIGKILL)            # the runner only; its worker exits on its own
        proc.wait(timeout=30)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)      # clean up a worker still alive
        except ProcessLookupError:
            pass
    killed_rc = proc.returncode
    done = subprocess.run(_bench_cmd(out, "--workers", "2"), cwd=REPO, capture_output=True, text=True, timeout=400)
    return {"out": out, "rows_at_kill": rows_at_kill, "killed_rc": killed_rc, "resume": done}


def test_resume_after_sigkill_has_every_episode_once(killed_and_resumed):
    r = killed_and_resumed
    assert r["killed_rc"] == -signal.SIGKILL, "the runner finished before it could be killed"
    assert 1 <= r["rows_at_kill"] < 3
    assert r["resume"].returncode == 0, r["resume"].stderr[-2000:]
    summary = json.loads(r["resume"].stdout.strip().splitlines()[-1])
    assert summary["skipped"] >= r["rows_at_kill"] and summary["skipped"] + summary["ran"] == 3
    keys = _raw_keys(r["out"] / RESULTS_FILE)
    expected = sorted(s.key for s in _specs([1, 2, 3]))
    assert sorted(keys) == expected, "each episode exactly once"
    rows = read_results(r["out"] / RESULTS_FILE).rows
    assert any(row["status"] == "ok" for row in rows.values()), [row["error"] for row in rows.values()]
    for row in rows.values():
        if row["status"] == "ok":
            assert row["steps"] == 0 and row["o_aff_bin"] in ("low", "moderate", "high")
            assert 0.0 <= row["v_aff"] <= 1.0 and row["v_aff_bin"] in ("hard", "moderate", "easy")
            assert row["scene"]["view_space"]["n_candidates"] == 128 and row["timings"]["v_aff"] > 0
            assert row["timings"]["episode"] > 0
            assert row["config_hash"] == study_hash(effective_config("atap-no-active", ATAPConfig()).to_dict(),
                                                      SimConfig().to_dict())


def test_ray_cluster_gives_the_same_rows_as_local(killed_and_resumed, tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install -r requirements-bench.lock)")
    assert not ray.is_initialized()
    s = run_bench(_specs([1, 2, 3]), tmp_path, executor="ray", workers=2, progress=False)
    assert not ray.is_initialized(), "the executor shuts down the local cluster it started"
    assert s.ran == 3
    local = read_results(killed_and_resumed["out"] / RESULTS_FILE).rows
    remote = read_results(tmp_path / RESULTS_FILE).rows
    assert sorted(local) == sorted(remote)
    for k in local:
        a, b = strip_nondeterministic(local[k]), strip_nondeterministic(remote[k])
        assert dumps_row(a) == dumps_row(b), (k, sorted(f for f in set(a) | set(b) if a.get(f) != b.get(f)))
    assert {r["runtime"]["executor"] for r in remote.values()} == {"ray"}
