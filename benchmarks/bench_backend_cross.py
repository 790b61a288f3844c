"""Benchmark: is a backend gap in perception or in execution? Each backend's grasps, executed in both backends.

Run: .venv/bin/python benchmarks/bench_backend_cross.py docs/results/backends_dev --method atap \
        [--tasks mug-pour,knife-cut] --scene-cache DIR --out results/cross.jsonl
     .venv/bin/python benchmarks/bench_backend_cross.py --summarise results/cross*.jsonl
     .venv/bin/python benchmarks/bench_backend_cross.py docs/results/backends_dev --grip results/grip.jsonl
     .venv/bin/python benchmarks/bench_backend_cross.py --summarise results/cross*.jsonl --grip results/grip.jsonl

For every (task, seed) with a grasp of ``--method`` in both backends' rows of the results directory, the
scene is built afresh in each backend, and both grasps are executed there from the same state. Each
execution is one JSON row: where the grasp was planned, where it ran, FGS and the failure reason. At the
end it prints the 2×2 table of FGS counts, planned × executed. A grasp planned in one backend that holds
in the other, but not in its own, points at execution. A grasp that fails in both points at perception
or planning. Grasp poses are read from the rows; the worlds use the rows' world config.

``--grip`` (EVALUATION: GT meshes) writes, per grasp of the rows, how much of the target lies between
ManiSkill3's finger pads (:data:`PAD_BOX`): GT surface samples in the box. With the execution records,
``--summarise ... --grip`` prints their median per outcome pair (held in both, in PyBullet only, ...).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

from atap.geometry.transforms import apply, invert
from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import sample_scene
from atap.sim.sim_config import SimConfig


#: ManiSkill3's finger pads in the grasp frame (m): panda_v2.urdf's "rubber tip" collision box
#: (17.5 x 15.2 x 18.5 mm, its centre 45.25 mm along the finger from the finger joint, which is 0.0584 m from
#: panda_hand; the grasp frame is 0.1034 m from it): |x| <= 8.75 mm, z in [-9.0, 9.5] mm; |y| < width/2 + 3 mm
#: (the pads close on what lies between them).
PAD_BOX = {"half_x": 0.00875, "z": (-0.0090, 0.0095), "y_margin": 0.003}
GRIP_SAMPLES = 20000     #: GT surface samples of the target per scene


def build_scene(task: str, seed: int, grasps: dict, backend: str, scene_cache: str | None):
    """(world, scene, SimConfig): the scene of ``task``/``seed`` in ``backend``, with the rows' sim config
    (``grasps`` as :func:`grasps_by_scene` gives them)."""
    sim = SimConfig.from_dict(next(iter(grasps.values()))[2])
    world, scene = sample_scene(task, seed, replace(sim.world, backend=backend), sim.scene,
                                exec_cfg=sim.execution, cache_dir=scene_cache)
    return world, scene, sim


def grip_points(points: np.ndarray, T_base_grasp: np.ndarray, width: float) -> int:
    """How many of the points (N, 3), base frame, lie between the pads (:data:`PAD_BOX`) of the grasp."""
    x, y, z = apply(invert(T_base_grasp), points).T
    z_lo, z_hi = PAD_BOX["z"]
    inside = ((np.abs(x) <= PAD_BOX["half_x"]) & (np.abs(y) < width / 2 + PAD_BOX["y_margin"])
              & (z >= z_lo) & (z <= z_hi))
    return int(inside.sum())


def write_grip(scenes: dict, method: str, out_path: str, scene_cache: str | None) -> None:
    """One JSON row per grasp of ``scenes`` (:func:`grasps_by_scene`): its GT grip points (PyBullet world)."""
    with open(out_path, "a") as out:
        for (task, seed), grasps in scenes.items():
            world, scene, _ = build_scene(task, seed, grasps, "pybullet", scene_cache)
            try:
                mesh = world.model(scene.target_id).mesh
                P = apply(world.object_pose(scene.target_id), trimesh.sample.sample_surface(mesh, GRIP_SAMPLES, seed=0)[0])
                for planned, (T, width, _) in grasps.items():
                    out.write(json.dumps({"task": task, "seed": seed, "method": method, "planned": planned,
                                          "grip_points": grip_points(P, T, width)}) + "\n")
                    out.flush()
            finally:
                world.close()


def print_grip(records: list[dict], grip: list[dict]) -> None:
    """Median grip points of each planned backend's grasps, per outcome in the executing backends."""
    pts = {(g["task"], g["seed"], g["planned"]): g["grip_points"] for g in grip}
    outcome: dict = {}
    for r in records:
        outcome.setdefault((r["task"], r["seed"], r["planned"]), {})[r["executed"]] = r["fgs"]
    backends = sorted({r["executed"] for r in records})
    groups: dict = {}
    for key, by in outcome.items():
        if key in pts and set(by) == set(backends):
            held = tuple(b for b in backends if by[b])
            groups.setdefault(held, []).append(pts[key])
    print(f"GT surface points between ManiSkill3's pads ({GRIP_SAMPLES} per target), by where the grasp held:")
    print("| held in | grasps | median grip points |")
    print("|---|---|---|")
    for held in sorted(groups, key=lambda h: (-len(h), h)):
        print(f"| {', '.join(held) or 'neither'} | {len(groups[held])} | {int(np.median(groups[held]))} |")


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
    ap.add_argument("--grip", metavar="JSONL", help="with a results directory: write each grasp's GT grip points "
                                                     "(no execution); with --summarise: read them")
    args = ap.parse_args()
    if args.summarise:
        records = [json.loads(line) for f in args.summarise for line in open(f)]
        print_table(records)
        if args.grip:
            print()
            print_grip(records, [json.loads(line) for line in open(args.grip)])
        return
    if not (args.results and (args.out or args.grip)):
        ap.error("give a results directory and --out or --grip (or --summarise JSONL ...)")

    rows = [json.loads(line) for line in open(Path(args.results) / "results.jsonl")]
    scenes = grasps_by_scene(rows, args.method)
    if args.tasks:
        scenes = {k: v for k, v in scenes.items() if k[0] in args.tasks.split(",")}
    if args.grip:
        write_grip(scenes, args.method, args.grip, args.scene_cache)
        return
    records = []
    with open(args.out, "a") as out:
        for (task, seed), grasps in scenes.items():
            for backend in grasps:
                world, scene, sim = build_scene(task, seed, grasps, backend, args.scene_cache)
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
