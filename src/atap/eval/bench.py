"""The resumable benchmark runner behind ``atap bench`` (paper Sec. V: every method on the same scenes).

One episode = (task, seed, method, config hash): ``sample_scene(task, seed, objects_file)`` →
``run_episode(world, scene, method, config)`` → one results row (schema: :mod:`atap.eval.results`).
Episodes are independent: each builds and closes its own World inside a worker process, and
everything random is seeded from the spec, so a row does not depend on the executor, the worker
count or the order of completion.

Resume: rows already in ``results.jsonl`` (ok or error) are skipped; ``retry_errors=True`` first
removes the planned error rows (atomic rewrite), then re-runs them. A run killed with SIGKILL
loses only the episodes in flight (at most ``2 × workers``); a torn last line is ignored on read.

    specs = plan_episodes(["knife-cut"], [1, 2], ["atap-no-active"], ATAPConfig())
    summary = run_bench(specs, "results/smoke", executor="local", workers=2)
"""

from __future__ import annotations

import hashlib
import os
import socket
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from atap.config_io import dict_hash
from atap.errors import ConfigError
from atap.eval.executors import Guarded, make_executor, run_all
from atap.eval.results import (EPISODES_DIR, RESULTS_FILE, SCHEMA_VERSION, ResultsWriter, append_run_record,
                               code_version, drop_rows, read_results, row_key, write_json_atomic)

TRACE_FIELDS = ("t", "decision", "termination", "H_t", "r_t", "n_candidates", "n_feasible")
DEFAULT_RETRIES = 1  #: re-runs of a failed / lost episode before its error row is written (2 attempts)


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything an episode depends on (picklable; sent to the worker)."""

    task: str
    seed: int
    method: str
    config: dict = field(hash=False, compare=False)
    """ATAPConfig.to_dict() of the method's effective config (``effective_config``)."""
    config_hash: str = ""
    """Hash of the effective config and ``sim`` together (:func:`study_hash`)."""
    sim: dict = field(default_factory=dict, hash=False, compare=False)
    """SimConfig.to_dict() of the world (camera, physics, scene sampling, grasp execution)."""
    objects: str | None = None
    """Absolute path of the --objects YAML (workers may run in another directory)."""
    objects_sha: str | None = None
    """sha1 (10 hex) of the objects file's content: part of the key, so edited objects re-run."""
    with_trace: bool = False
    """Return the full episode dict with its trace (for --artifacts)."""
    rrd_dir: str | None = None
    """Absolute directory for a rerun recording of the episode (--rrd-dir); not part of the key."""
    scene_cache: str | None = None
    """Absolute :class:`~atap.sim.scene_cache.SceneCache` directory (None: ``$ATAP_SCENE_CACHE`` if set;
    ``""``: none); not part of the key (a cached scene is the scene drawn without one)."""

    @property
    def key(self) -> str:
        return row_key(self.task, self.seed, self.method, self.config_hash, self.objects_sha)


def _file_sha(path: str) -> str:
    try:
        with open(path, "rb") as f:
            return hashlib.sha1(f.read()).hexdigest()[:10]
    except OSError as e:
        raise ConfigError(f"cannot read objects file {path!r}: {e}") from e


def study_hash(config: dict, sim: dict) -> str:
    """Short stable hash (10 hex) of a method's effective ATAPConfig dict and the SimConfig dict, with the
    named sensor profile's parameters (``atap.sim.sensors``), so a changed profile never resumes old rows."""
    world = sim.get("world") or {}
    if "sensor" not in world:          # rows written before the sensor profiles keep their hashes
        return dict_hash({"atap": config, "sim": sim})
    from atap.sim.world import WorldConfig

    return dict_hash({"atap": config, "sim": sim, "sensor_profile": WorldConfig.from_dict(world).profile().to_dict()})


def load_study_config(path: str | None, overrides: list[str] | None = None):
    """(ATAPConfig, SimConfig) of a study from a YAML file (any subset of the ATAP sections and of
    ``world`` / ``scene`` / ``execution``) plus ``section.field=value`` overrides of either."""
    from atap.config_io import read_yaml_mapping
    from atap.episode.config import ATAPConfig
    from atap.sim.sim_config import SIM_SECTIONS, SimConfig

    data = read_yaml_mapping(path) if path else {}
    sim_data = {k: data.pop(k) for k in SIM_SECTIONS if k in data}
    sim_over, atap_over = [], []
    for o in overrides or []:
        (sim_over if o.split("=", 1)[0].strip().split(".")[0] in SIM_SECTIONS else atap_over).append(o)
    return (ATAPConfig.from_dict(data).with_overrides(atap_over),
            SimConfig.from_dict(sim_data).with_overrides(sim_over))


def plan_episodes(tasks: list[str], seeds: list[int], methods: list[str], config=None,
                  objects_file: str | None = None, with_trace: bool = False,
                  rrd_dir: str | None = None, sim=None, scene_cache: str | None = None) -> list[EpisodeSpec]:
    """The episodes of a study in a fixed order (task, seed, method); validates ids and each method's
    components (:func:`atap.episode.session.check_setup`) up front. Each
    episode carries its method's effective config (:func:`atap.episode.methods.effective_config`) and
    the world ``sim`` (SimConfig, defaults when None), hashed together, so an override of one
    baseline's section re-runs only that baseline and a changed world re-runs everything. scene_cache:
    a directory where the methods of one (task, seed) share its drawn scene (same rows, drawn once)."""
    from atap.episode.config import ATAPConfig
    from atap.episode.methods import METHODS, effective_config
    from atap.episode.session import check_setup
    from atap.sim.backends import check_backend
    from atap.sim.scene_types import TASKS
    from atap.sim.sim_config import SimConfig

    config = config or ATAPConfig()
    sim_dict = (sim or SimConfig()).to_dict()
    check_backend((sim or SimConfig()).world)
    bad = [t for t in tasks if t not in TASKS]
    if bad:
        raise ConfigError(f"unknown task(s) {bad}; known: {list(TASKS)}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ConfigError(f"unknown method(s) {bad}; registered: {list(METHODS)}")
    if not tasks or not seeds or not methods:
        raise ConfigError("a benchmark needs at least one task, seed and method")
    objects = os.path.abspath(objects_file) if objects_file else None
    sha = _file_sha(objects) if objects else None
    rrd_dir = os.path.abspath(rrd_dir) if rrd_dir else None
    scene_cache = os.path.abspath(scene_cache) if scene_cache else scene_cache    # "": no cache at all
    effective = {m: effective_config(m, config) for m in methods}
    for cfg in {c.hash(): c for c in effective.values()}.values():
        check_setup(cfg)            # a bad generator / provider id or a missing extra fails here, not per episode
    dicts = {m: c.to_dict() for m, c in effective.items()}
    cfgs = {m: (d, study_hash(d, sim_dict)) for m, d in dicts.items()}
    seen, specs = set(), []
    for task in tasks:
        for seed in seeds:
            for method in methods:
                spec = EpisodeSpec(task, int(seed), method, *cfgs[method], sim_dict, objects, sha, with_trace,
                                   rrd_dir, scene_cache)
                if spec.key not in seen:
                    seen.add(spec.key)
                    specs.append(spec)
    return specs


# ---------------------------------------------------------------------------------------- rows
def base_row(spec: EpisodeSpec) -> dict:
    """A row of ``spec`` with every schema key present (values null / false until filled)."""
    return {
        "schema": SCHEMA_VERSION, "key": spec.key, "status": "ok", "error": None,
        "task": spec.task, "seed": spec.seed, "method": spec.method,
        "config": spec.config, "sim": spec.sim, "config_hash": spec.config_hash, "objects": spec.objects,
        "objects_sha": spec.objects_sha,
        "gs": False, "fgs": False, "steps": None, "o_aff": None, "o_aff_bin": None,
        "v_aff": None, "v_aff_bin": None,
        "failure_stage": None, "failure_reason": "", "affordance_visibility": None,
        "affordance_precision": None, "affordance_loose_ok": None, "target_iou": None,
        "scene": None, "grasp": None, "execution": None, "trace_summary": [], "notes": [], "artifact": None,
        "timings": {}, "runtime": {"worker": f"{socket.gethostname()}:{os.getpid()}"},
    }


def error_row(spec: EpisodeSpec, exc: BaseException | str, tb: str = "", where: str = "episode",
              row: dict | None = None) -> dict:
    """``row`` (or a fresh base row) turned into an error row: status "error", error {type, message, ...}."""
    row = dict(row) if row is not None else base_row(spec)
    etype = type(exc).__name__ if isinstance(exc, BaseException) else "LostTask"
    row.update(status="error", gs=False, fgs=False, failure_stage=None,
               error={"type": etype, "message": str(exc)[:1000], "traceback": tb, "where": where})
    row["failure_reason"] = f"error ({where}): {etype}: {str(exc)[:200]}"
    return row


def _guard_error(spec: EpisodeSpec, exc: BaseException, tb: str) -> dict:
    return error_row(spec, exc, tb, where="episode")


def trace_summary(trace: list[dict]) -> list[dict]:
    """Compact per-step trace for a results row (no timings: those live in row["timings"])."""
    out = []
    for rec in trace:
        s = {k: rec.get(k) for k in TRACE_FIELDS}
        s["n_hypotheses"] = len(rec.get("hypotheses") or [])
        view = rec.get("view") or {}
        scores = view.get("scores", view) if isinstance(view, dict) else {}
        s["view_score"] = scores.get("total") if isinstance(scores, dict) else None
        out.append(s)
    return out


def run_episode_spec(spec: EpisodeSpec) -> dict:
    """Worker function: build the scene, run the method, return the row (never raises for the episode:
    a scene or episode exception becomes an error row; the runner re-runs it per its retry rule)."""
    from atap.eval.executors import traceback_tail

    row = base_row(spec)
    t0 = time.perf_counter()
    try:
        from atap.sim.scenes import sample_scene
        from atap.sim.sim_config import SimConfig

        from atap.episode.config import ATAPConfig
        from atap.eval.view_space import view_space_exposure

        sim = SimConfig.from_dict(spec.sim)
        world, scene = sample_scene(spec.task, spec.seed, sim.world, sim.scene, spec.objects, sim.execution,
                                    cache_dir=spec.scene_cache)
        t_scene = time.perf_counter() - t0
        try:      # before the episode moves anything; the arm's joint state is left as it was
            exposure = view_space_exposure(world, scene.target_id, ATAPConfig.from_dict(spec.config).planner)
        except Exception:
            world.close()
            raise
    except Exception as e:  # noqa: BLE001
        row["timings"] = {"scene": time.perf_counter() - t0, "episode": time.perf_counter() - t0}
        return error_row(spec, e, traceback_tail(), where="scene", row=row)
    t_vaff = time.perf_counter() - t0 - t_scene
    row.update(o_aff=float(scene.o_aff), o_aff_bin=scene.o_aff_bin, v_aff=exposure.v_aff, v_aff_bin=exposure.bin,
               scene={**scene.summary(), "view_space": exposure.summary()})
    recorder = None
    try:
        from atap.episode.sim_episode import run_episode

        if spec.rrd_dir:
            from atap.eval.viewer import RerunRecorder

            recorder = RerunRecorder(Path(spec.rrd_dir) / Path(artifact_path(spec.key, ".rrd")).name, name=spec.key)
            recorder.log_ground_truth(world, scene)
        result = run_episode(world, scene, spec.method, ATAPConfig.from_dict(spec.config),
                             observers=[recorder] if recorder is not None else (), exec_cfg=sim.execution)
        if recorder is not None:
            recorder.log_outcome(result)
        d = result.to_dict(with_trace=True)
    except Exception as e:  # noqa: BLE001
        row["timings"] = {"scene": t_scene, "v_aff": t_vaff, "episode": time.perf_counter() - t0}
        return error_row(spec, e, traceback_tail(), where="episode", row=row)
    finally:
        if recorder is not None:
            recorder.close()
        world.close()
    trace = d.pop("trace", [])
    timings = {"scene": t_scene, "v_aff": t_vaff, **{k: float(v) for k, v in d.pop("timings").items()},
               "episode": time.perf_counter() - t0}
    if recorder is not None:
        timings["rrd_logging"] = recorder.seconds
    row.update(gs=bool(d["gs"]), fgs=bool(d["fgs"]), steps=int(d["steps"]),
               failure_stage=d["failure_stage"], failure_reason=d["failure_reason"],
               affordance_visibility=float(d["affordance_visibility"]),
               affordance_precision=d["affordance_precision"], affordance_loose_ok=bool(d["affordance_loose_ok"]),
               target_iou=d["target_iou"], grasp=d["grasp"],
               execution=d["execution"], notes=list(d["notes"]), trace_summary=trace_summary(trace),
               timings=timings)
    if spec.with_trace:
        row["_full"] = {**d, "trace": trace, "timings": timings, "scene": row["scene"], "key": spec.key}
    return row


def scene_interleaved(specs: list[EpisodeSpec], width: int) -> list[EpisodeSpec]:
    """The run order: scenes (task, seed) in plan order, ``width`` at a time, each window's episodes
    method by method, so the ``width`` episodes in flight draw different scenes (with a scene cache,
    the first episode of a scene draws it and the others wait for it)."""
    scenes: dict[tuple[str, int], list[EpisodeSpec]] = {}
    for s in specs:
        scenes.setdefault((s.task, s.seed), []).append(s)
    groups, out = list(scenes.values()), []
    for i in range(0, len(groups), max(1, int(width))):
        window = groups[i:i + max(1, int(width))]
        for j in range(max(len(g) for g in window)):
            out += [g[j] for g in window if j < len(g)]
    return out


def artifact_path(key: str, suffix: str = ".json") -> str:
    """Relative path of an episode's artifact JSON (or, with ``suffix``, of another per-episode file)."""
    return f"{EPISODES_DIR}/{key.replace('/', '__')}{suffix}"


# ---------------------------------------------------------------------------------------- runner
@dataclass
class BenchSummary:
    """What one ``run_bench`` call did."""

    out: str
    planned: int
    skipped: int
    ran: int
    ok: int
    error: int
    retried_errors: int
    wall_s: float
    executor: str
    workers: int

    @property
    def episodes_per_min(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else 0.0

    def to_dict(self) -> dict:
        return {**asdict(self), "episodes_per_min": round(self.episodes_per_min, 3)}


class _RunningFGS:
    """Per-method FGS counts for the progress bar's postfix."""

    def __init__(self):
        self.n: dict[str, int] = {}
        self.fgs: dict[str, int] = {}
        self.err = 0

    def add(self, row: dict) -> None:
        m = row["method"]
        self.n[m] = self.n.get(m, 0) + 1
        self.fgs[m] = self.fgs.get(m, 0) + int(bool(row.get("fgs")))
        self.err += int(row.get("status") != "ok")

    def postfix(self) -> str:
        parts = [f"{m} {100.0 * self.fgs[m] / self.n[m]:.0f}%" for m in self.n]
        return "FGS " + " | ".join(parts) + (f" | err {self.err}" if self.err else "")


def run_bench(specs: list[EpisodeSpec], out_dir: str | Path, executor: str = "local", workers: int | None = None,
              ray_address: str | None = None, retries: int = DEFAULT_RETRIES, artifacts: bool = False,
              retry_errors: bool = False, progress: bool = True, episode_fn: Callable | None = None,
              argv: dict | list | None = None) -> BenchSummary:
    """Run the episodes of ``specs`` not yet in ``out_dir/results.jsonl`` and append their rows.

    episode_fn: ``spec -> row`` (default :func:`run_episode_spec`; must be picklable for the local
    and ray executors — a module-level function). Its exceptions become error rows."""
    t_start = time.perf_counter()
    started_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    code = code_version()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / RESULTS_FILE
    workers = int(workers or os.cpu_count() or 1)
    if artifacts:
        specs = [s if s.with_trace else replace(s, with_trace=True) for s in specs]
    planned = {s.key for s in specs}
    existing = read_results(results_path)
    retried = 0
    if retry_errors:
        retried = drop_rows(results_path, existing.error_keys() & planned)
        existing = read_results(results_path)
    done_keys = set(existing.rows) & planned
    todo = [s for s in specs if s.key not in done_keys]
    running = _RunningFGS()
    for k in sorted(done_keys):
        running.add(existing.rows[k])

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs), initial=len(done_keys), unit="ep", desc="bench", dynamic_ncols=True,
                   file=sys.stderr, smoothing=0.1)
        bar.set_postfix_str(running.postfix(), refresh=False)
    n_ok = n_err = 0
    fn = Guarded(episode_fn or run_episode_spec, _guard_error)

    def on_lost(spec, message, attempts):
        return error_row(spec, message, "", where="lost")

    try:
        with ResultsWriter(results_path) as writer:
            if todo:
                with make_executor(executor, workers, ray_address) as ex:
                    workers = getattr(ex, "cluster_cpus", ex.workers)
                    todo = scene_interleaved(todo, workers)
                    for spec, row, attempts in run_all(ex, fn, todo, retries, on_lost, key=lambda s: s.key):
                        full = row.pop("_full", None)
                        if artifacts and full is not None:
                            rel = artifact_path(spec.key)
                            write_json_atomic(out / rel, full)
                            row["artifact"] = rel
                        row["runtime"] = {**(row.get("runtime") or {}), "executor": ex.name, "attempts": attempts,
                                          "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds")}
                        writer.append(row)
                        n_ok += row["status"] == "ok"
                        n_err += row["status"] != "ok"
                        running.add(row)
                        if bar is not None:
                            bar.update(1)
                            bar.set_postfix_str(running.postfix())
    finally:
        if bar is not None:
            bar.close()
        wall = time.perf_counter() - t_start
        summary = BenchSummary(str(out), len(specs), len(done_keys), n_ok + n_err, n_ok, n_err, retried, wall,
                               executor, workers)
        append_run_record(out, {"started_at": started_at, "argv": argv, "code": code, "host": socket.gethostname(),
                                "cpu_count": os.cpu_count(), "retries": retries, "complete":
                                n_ok + n_err == len(todo), **summary.to_dict()})
    return summary
