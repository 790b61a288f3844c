"""Benchmark: where an ``atap`` episode spends its time, two code versions or configs side by side.

Each variant (a git ref, or the working tree, times an optional config) runs in its own warm worker
process with that version's ``src`` first on ``sys.path``. Every episode (task × seed × world) runs
on every variant in turn, the order rotating per episode, so machine load falls on all alike; the
medians of each variant and their ratios against the first are printed side by side:

- view decision: the wall time of one ``Session.step`` (timed from outside, alike in every version:
  ingesting its frame — conditioning, segmentation — fusion, registration, completion, affordance,
  termination, view feasibility, view scoring, the grasp-aware probe) less its grasp decision; the
  first frame, ingested by ``ATAP.start``, counts to the first step, which is also reported alone
  (it holds the first frame's target choice);
- grasp decision: grasp generation + ranking (with its IK/collision checks), per episode;
- loop (the closed loop: rendering, arm motion, every decision), execution (the simulated grasp),
  episode = loop + execution, per episode (the scene draw excluded);
- scene draw: a fresh ``sample_scene`` (no cache; solvability check included) for the first
  ``--scene-draws`` (task, seed) pairs of each world.

Worlds: ``default`` (the benchmark default: L515 model, perception-only masks) and ``ideal``
(``world.sensor=ideal``, ``mask_provider=sim``). Rows (one per variant × episode) go to
``--out DIR/episodes.jsonl`` and the table to ``DIR/bench_episode.md``; ``--from DIR`` re-prints the
table from committed rows. The decisions are compared too: a speed-up that changes an episode's
outcome (FGS, steps, grasp position) is listed.

Run: .venv/bin/python benchmarks/bench_episode.py --refs 98be9bc,WORKTREE --seeds 0-4 \
        [--tasks mug-pour,knife-cut,scissors-cut] [--worlds default,ideal] [--scene-draws 3] \
        [--scene-cache DIR] [--set key=value ...] [--out DIR] | --from DIR
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

MARK = "@@bench_episode "
WORLDS = {"default": [], "ideal": ["world.sensor=ideal", "mask_provider=sim"]}
GRASP_KEYS = ("grasp_generation", "grasp_ranking")
STEP_PARTS = ("perception_update", "cloud", "registration", "completion", "feasibility", "view_scoring",
              "grasp_aware")
# (metric, label, target) in print order; a target is seconds, or "0.5x" of the first variant
METRICS = (("view_decision", "view decision (per step)", 0.3),
           ("first_view_decision", "first view decision (with the target choice)", None),
           ("grasp_decision", "grasp decision", 0.5),
           ("loop", "loop", None), ("execution", "execution", None), ("episode", "loop + execution", "0.5x"),
           ("scene_draw", "fresh scene draw", 4.0)) + tuple((f"step.{k}", f"  {k} (per step)", None)
                                                              for k in STEP_PARTS)
REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------- worker (one per variant)
def _instrument() -> None:
    """Time every ``Session.step`` call from outside (wall, the frame it ingests included), the same way
    in every atap version; a frame ingested before the first step (``ATAP.start``) counts to that step."""
    from atap.episode.session import Session

    add, step = Session.add_observation, Session.step

    def timed_add(self, obs):
        t0 = time.perf_counter()
        try:
            return add(self, obs)
        finally:
            if not getattr(self, "_bench_in_step", False):
                self._bench_pending = getattr(self, "_bench_pending", 0.0) + time.perf_counter() - t0

    def timed_step(self, obs=None):
        self._bench_in_step, t0 = True, time.perf_counter()
        try:
            return step(self, obs)
        finally:
            self._bench_in_step = False
            wall = time.perf_counter() - t0 + getattr(self, "_bench_pending", 0.0)
            self._bench_pending = 0.0
            self._bench_walls = getattr(self, "_bench_walls", []) + [wall]

    Session.add_observation, Session.step = timed_add, timed_step


def _episode(job: dict) -> dict:
    """One job in this worker's atap version: a fresh scene draw (``job["draw"]``) or an episode."""
    from atap.eval.bench import load_study_config
    from atap.episode.sim_episode import run_episode
    from atap.sim.scenes import sample_scene

    cfg, sim = load_study_config(None, job["overrides"])
    if job["draw"]:
        t0 = time.perf_counter()
        world, _ = sample_scene(job["task"], job["seed"], sim.world, sim.scene, None, sim.execution)
        world.close()
        return {"scene_draw": time.perf_counter() - t0}
    world, scene = sample_scene(job["task"], job["seed"], sim.world, sim.scene, None, sim.execution,
                                cache_dir=job["scene_cache"])
    try:
        r = run_episode(world, scene, "atap", cfg, exec_cfg=sim.execution)
    finally:
        world.close()
    steps = [rec.to_dict()["timings"] for rec in r.session.trace] if r.session is not None else []
    walls = getattr(r.session, "_bench_walls", [])
    g = r.grasp.get("T_base_grasp")
    return {"fgs": bool(r.fgs), "gs": bool(r.gs), "steps": int(r.steps),
            "grasp_xyz": np.asarray(g)[:3, 3].round(4).tolist() if g is not None else None,
            "loop": r.timings["loop"], "execution": r.timings["execution"],
            "step_walls": walls, "step_timings": steps}


def worker() -> None:
    """Serve jobs from stdin (one JSON per line), answer each on stdout behind MARK."""
    _instrument()
    for line in sys.stdin:
        job = json.loads(line)
        try:
            out = _episode(job)
        except Exception as e:        # reported to the parent, which records and prints it
            out = {"error": f"{type(e).__name__}: {e}"}
        sys.stdout.write(MARK + json.dumps(out) + "\n")
        sys.stdout.flush()


class Worker:
    """A warm worker process running ``src`` (a directory holding the ``atap`` package)."""

    def __init__(self, src: Path):
        env = dict(os.environ, PYTHONPATH=str(src))
        self.p = subprocess.Popen([sys.executable, __file__, "--worker"], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=env, cwd=REPO)

    def run(self, job: dict) -> dict:
        self.p.stdin.write(json.dumps(job) + "\n")
        self.p.stdin.flush()
        for line in self.p.stdout:
            if line.startswith(MARK):
                return json.loads(line[len(MARK):])
        raise RuntimeError(f"bench worker exited (rc {self.p.wait()})")

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait()


def _source(ref: str, tmp: Path) -> tuple[Path, str]:
    """(src dir, commit label) of a git ref (its ``src`` tree extracted) or of WORKTREE."""
    if ref == "WORKTREE":
        dirty = subprocess.run(["git", "status", "--porcelain", "src"], cwd=REPO, capture_output=True,
                               text=True).stdout.strip()
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True).stdout.strip()
        return REPO / "src", f"worktree@{head}" + ("+changes" if dirty else "")
    sha = subprocess.run(["git", "rev-parse", "--short", ref], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.strip()
    dest = tmp / sha
    archive = subprocess.run(["git", "archive", "--format=tar", sha, "src"], cwd=REPO, capture_output=True,
                             check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tf:
        tf.extractall(dest, filter="data")
    return dest / "src", sha


# ---------------------------------------------------------------------------- figures
def figures(row: dict) -> dict[str, list[float]]:
    """The metric samples of one row (lists: a row gives one value per step for the per-step metrics)."""
    if "scene_draw" in row:
        return {"scene_draw": [row["scene_draw"]]}
    if "error" in row:
        return {}
    steps = row["step_timings"]
    view = [w - sum(s.get(k, 0.0) for k in GRASP_KEYS) for w, s in zip(row["step_walls"], steps)]
    out = {"view_decision": view, "first_view_decision": view[:1],
           "grasp_decision": [sum(s.get(k, 0.0) for k in GRASP_KEYS) for s in steps if "grasp_generation" in s],
           "loop": [row["loop"]], "execution": [row["execution"]], "episode": [row["loop"] + row["execution"]]}
    for k in STEP_PARTS:
        out[f"step.{k}"] = [s[k] for s in steps if k in s]
    return out


def table(rows: list[dict]) -> str:
    """Markdown: per world, each metric's median per variant and its ratio against the first variant."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    lines = []
    for world in dict.fromkeys(r["world"] for r in rows):
        samples = {v: {} for v in variants}
        for r in rows:
            if r["world"] == world:
                for k, xs in figures(r).items():
                    samples[r["variant"]].setdefault(k, []).extend(xs)
        head = " | ".join(f"`{v}` median s" + ("" if i == 0 else " | ratio") for i, v in enumerate(variants))
        lines += [f"### world `{world}`", "", f"| stage | {head} | target |",
                  "|---" * (2 * len(variants) + 1) + "|"]
        for key, label, target in METRICS:
            meds = [float(np.median(samples[v][key])) if samples[v].get(key) else None for v in variants]
            if all(m is None for m in meds):
                continue
            cells = []
            for i, m in enumerate(meds):
                cells.append("–" if m is None else f"{m:.3f}")
                if i:
                    cells.append(f"{m / meds[0]:.2f}×" if m is not None and meds[0] else "–")
            n = len(samples[variants[0]].get(key, []))
            tgt = "" if target is None else (f"≤ {target} s" if not isinstance(target, str) else f"≤ {target}")
            lines.append(f"| {label} (n={n}) | " + " | ".join(cells) + f" | {tgt} |")
        lines.append("")
    lines += _agreement(rows, variants)
    return "\n".join(lines)


def _agreement(rows: list[dict], variants: list[str]) -> list[str]:
    """Episodes whose outcome (FGS, steps, grasp position within 1 mm) differs from the first variant."""
    by = {}
    for r in rows:
        if "fgs" in r:
            by.setdefault((r["world"], r["task"], r["seed"]), {})[r["variant"]] = r
    diffs, errors = [], [r for r in rows if "error" in r]
    for key, vs in sorted(by.items()):
        a = vs.get(variants[0])
        for v in variants[1:]:
            b = vs.get(v)
            if a is None or b is None:
                continue
            same = a["fgs"] == b["fgs"] and a["steps"] == b["steps"] and (
                (a["grasp_xyz"] is None) == (b["grasp_xyz"] is None) and
                (a["grasp_xyz"] is None or np.allclose(a["grasp_xyz"], b["grasp_xyz"], atol=1e-3)))
            if not same:
                diffs.append(f"- {key[0]} {key[1]} seed {key[2]}: `{v}` FGS {b['fgs']} steps {b['steps']} "
                             f"against FGS {a['fgs']} steps {a['steps']}")
    fgs = {v: [r["fgs"] for r in rows if r["variant"] == v and "fgs" in r] for v in variants}
    out = ["FGS: " + ", ".join(f"`{v}` {100 * np.mean(x):.1f}% of {len(x)}" for v, x in fgs.items() if x),
           "", f"episodes with another outcome than `{variants[0]}`: {len(diffs)}"] + diffs
    out += [f"- error in `{r['variant']}` {r['world']} {r['task']} seed {r['seed']}: {r['error']}" for r in errors]
    return out


# ---------------------------------------------------------------------------- driver
def _seeds(s: str) -> list[int]:
    from atap.cli import _seeds as parse

    return parse(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--refs", default="WORKTREE", help="comma-separated git refs; WORKTREE = the checkout")
    ap.add_argument("--variant-set", dest="variant_sets", action="append", default=[],
                    help="NAME:key=value;key=value, a config variant run on every ref")
    ap.add_argument("--tasks", default="mug-pour,knife-cut,scissors-cut")
    ap.add_argument("--seeds", type=_seeds, default=[0, 1, 2, 3, 4])
    ap.add_argument("--worlds", default="default,ideal")
    ap.add_argument("--scene-draws", type=int, default=3)
    ap.add_argument("--scene-cache", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", default=None)
    ap.add_argument("--from", dest="from_dir", default=None)
    args = ap.parse_args()
    if args.worker:
        return worker()
    if args.from_dir:
        rows = [json.loads(x) for x in (Path(args.from_dir) / "episodes.jsonl").read_text().splitlines() if x]
        print(table(rows))
        return
    configs = [("", [])] + [(v.split(":", 1)[0], [s for s in v.split(":", 1)[1].split(";") if s])
                            for v in args.variant_sets]
    with tempfile.TemporaryDirectory() as tmp:
        variants, workers = [], []
        for ref in args.refs.split(","):
            src, label = _source(ref, Path(tmp))
            for name, over in configs:
                variants.append((f"{label}{' ' + name if name else ''}", over))
                workers.append(Worker(src))
        jobs = []
        for world in args.worlds.split(","):
            pairs = [(t, s) for t in args.tasks.split(",") for s in args.seeds]
            jobs += [dict(world=world, task=t, seed=s, draw=True) for t, s in pairs[:args.scene_draws]]
            jobs += [dict(world=world, task=t, seed=s, draw=False) for t, s in pairs]
        rows = []
        out = Path(args.out) if args.out else None
        if out:
            if (out / "episodes.jsonl").exists():
                sys.exit(f"{out / 'episodes.jsonl'} exists: choose a new --out (or --from {out} to print it)")
            out.mkdir(parents=True, exist_ok=True)
        for i, job in enumerate(jobs):
            order = list(range(len(variants)))
            order = order[i % len(order):] + order[:i % len(order)]
            for j in order:
                (label, over), w = variants[j], workers[j]
                res = w.run(dict(job, overrides=WORLDS[job["world"]] + args.overrides + over,
                                 scene_cache=args.scene_cache))
                rows.append(dict(variant=label, **job, **res))
                if out:
                    with open(out / "episodes.jsonl", "a") as f:
                        f.write(json.dumps(rows[-1]) + "\n")
            print(f"[{i + 1}/{len(jobs)}] {job['world']} {job['task']} seed {job['seed']}"
                  f"{' (scene draw)' if job['draw'] else ''}", file=sys.stderr, flush=True)
        for w in workers:
            w.close()
    text = table(rows)
    print(text)
    if out:
        (out / "bench_episode.md").write_text(f"# bench_episode\n\n`{' '.join(sys.argv)}`\n\n{text}\n")


if __name__ == "__main__":
    main()
