"""Benchmark: is a backend gap in perception or in execution? Each backend's grasps, executed in both backends.

Run: .venv/bin/python benchmarks/bench_backend_cross.py docs/results/backends_dev --method atap \
        [--tasks mug-pour,knife-cut] --scene-cache DIR --out results/cross.jsonl
     .venv/bin/python benchmarks/bench_backend_cross.py --summarise results/cross*.jsonl

For every (task, seed) with a grasp of ``--method`` in both backends' rows of the results directory, the
scene is built afresh in each backend, and both grasps are executed there from the same state. Each
execution is one JSON row: where the grasp was planned, where it ran, FGS and the failure reason. At the
end it prints the 2×2 table of FGS counts, planned × executed. A grasp planned in one backend that holds
in the other, but not in its own, points at execution. A grasp that fails in both points at perception
or planning. Grasp poses are read from the rows; the worlds use the rows' world config.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import sample_scene
from atap.sim.sim_config import SimConfig


def grasps_by_scene(rows: list[dict], method: str) -> dict:
    """(task, seed) -> {backend: (T_base_grasp (4, 4), width, sim config dict)} for scenes with a grasp in
    every backend of the rows."""
    out: dict = {}
    for r in rows:
        g = r.get("grasp") or {}
        if r.get("method") != method or g.get("T_base_grasp") is None:
            continue
        backend = r["sim"]["world"].get("backend", "pybullet")
        out.setdefault((r["task"], r["seed"]), {})[backend] = (np.array(g["T_base_grasp"]), float(g["width"]), r["sim"])
    backends = {b for grasps in out.values() for b in grasps}
    return {k: v for k, v in sorted(out.items()) if set(v) == backends}


def print_table(records: list[dict]) -> None:
    """Print the planned × executed table of FGS counts of execution records."""
    counts, n = Counter(), Counter()
    for r in records:
        counts[(r["planned"], r["executed"])] += r["fgs"]
        n[(r["planned"], r["executed"])] += 1
    backends = sorted({b for b, _ in n})
    methods = sorted({r["method"] for r in records})
    print(f"{', '.join(methods)}: FGS of each backend's grasps (rows) executed in each backend (columns), "
          f"{len({(r['task'], r['seed']) for r in records})} scenes")
    print("| planned in \\ executed in | " + " | ".join(backends) + " |")
    print("|---|" + "---|" * len(backends))
    for p in backends:
        print(f"| {p} | " + " | ".join(f"{counts[(p, e)]}/{n[(p, e)]}" for e in backends) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", help="a results directory with rows of the method in two or more backends")
    ap.add_argument("--method", default="atap")
    ap.add_argument("--tasks", default=None, help="comma-separated tasks (default: all in the rows)")
    ap.add_argument("--scene-cache", default=None)
    ap.add_argument("--out", help="JSONL of the executions (appended)")
    ap.add_argument("--summarise", nargs="+", metavar="JSONL", help="print the table of these executions and stop")
    args = ap.parse_args()
    if args.summarise:
        print_table([json.loads(line) for f in args.summarise for line in open(f)])
        return
    if not (args.results and args.out):
        ap.error("give a results directory and --out (or --summarise JSONL ...)")

    rows = [json.loads(line) for line in open(Path(args.results) / "results.jsonl")]
    scenes = grasps_by_scene(rows, args.method)
    if args.tasks:
        scenes = {k: v for k, v in scenes.items() if k[0] in args.tasks.split(",")}
    records = []
    with open(args.out, "a") as out:
        for (task, seed), grasps in scenes.items():
            sim = SimConfig.from_dict(next(iter(grasps.values()))[2])
            for backend in grasps:
                world, scene = sample_scene(task, seed, replace(sim.world, backend=backend), sim.scene,
                                            exec_cfg=sim.execution, cache_dir=args.scene_cache)
                try:
                    state = world.save_state()
                    for planned, (T, width, _) in grasps.items():
                        world.restore_state(state)
                        o = execute_grasp(world, T, width, scene.target_id, cfg=sim.execution)
                        records.append({"task": task, "seed": seed, "method": args.method, "planned": planned,
                                        "executed": backend, "fgs": o.fgs, "reason": o.reason})
                        out.write(json.dumps(records[-1]) + "\n")
                        out.flush()
                finally:
                    world.close()
    print_table(records)


if __name__ == "__main__":
    main()
