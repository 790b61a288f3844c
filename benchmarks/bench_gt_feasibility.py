"""Benchmark: does a method's own feasibility model accept the scene's GT grasp at its grasp decision?

Run: .venv/bin/python benchmarks/bench_gt_feasibility.py --tasks knife-cut --seeds 0-9
     .venv/bin/python benchmarks/bench_gt_feasibility.py --seeds 0-9 --arm-voxels 0.01,0.005 \\
         --set "scene.mode_weights={mug: {shaft: 1}, knife: {shaft: 1}, scissors: {shaft: 1}}"

For each scene the method runs its closed loop to its grasp decision. Then the scene's GT grasp, the one whose
executions made the scene count as solvable (``Scene.gt_grasp``), goes through the checker the method ranked
its grasps with, on the perceived scene of that decision: the perceived-scene checker's hand-box tests against
the observed points (``wrist``, ``obstacle``, ``target``: :meth:`~atap.episode.robots.PerceivedSceneChecker.hand_hits`)
and its kinematic check with the arm links against those points voxelised (``arm``: IK, voxels, pre-grasp,
approach and lift), at each ``--arm-voxels`` cube size. A layout whose GT grasps this checker rejects cannot be
solved by any method that checks feasibility on what it perceived, whatever views it takes: it measures the
checker, not the views. Prints one line per scene and the share accepted per task; ``--out F`` writes the lines
as JSONL, and ``--from F`` re-prints the summary of such a file. Figures, not asserts; evaluation only (reads the GT grasp).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from atap.cli import _seeds
from atap.episode.robots import PerceivedSceneChecker
from atap.episode.sim_episode import run_session_in_world
from atap.eval.bench import load_study_config
from atap.sim.scenes import TASKS, sample_scene


def gt_grasp_verdicts(task: str, seed: int, method: str, arm_voxels: list[float], study, cache_dir=None) -> dict:
    """{"task", "seed", "hand": {wrist, obstacle, target}, "arm": {voxel: reason}} for the scene's GT grasp under
    ``method``'s perceived-scene checker at its grasp decision; {"skipped": why} when there is none to check."""
    config, sim = study
    world, scene = sample_scene(task, seed, sim.world, sim.scene, None, sim.execution, cache_dir=cache_dir)
    try:
        session, _, _ = run_session_in_world(world, scene, method, config)
        checker, g = session.robot, scene.gt_grasp
        if not isinstance(checker, PerceivedSceneChecker) or g is None:
            return {"task": task, "seed": seed, "skipped": "no perceived-scene checker or no GT grasp"}
        T = np.asarray(g.T_base_grasp, float)
        hits = checker.hand_hits(T[None], g.width, checker.approach_clearance)
        arm = {}
        for v in arm_voxels:
            checker.set_arm_voxel(v)
            arm[str(v)] = checker.kinematic.check_grasp_pose(T, g.width).reason
        return {"task": task, "seed": seed, "hand": {k: bool(h[0]) for k, h in hits.items()}, "arm": arm}
    finally:
        world.close()


def summary(rows: list[dict], method: str) -> str:
    """Per task, the share of scenes whose GT grasp passes the hand tests, the arm check at each cube size, and both."""
    per = defaultdict(lambda: defaultdict(int))
    for r in rows:
        if "skipped" in r:
            continue
        hand_ok = not any(r["hand"].values())
        s = per[r["task"]]
        s["n"] += 1
        s["hand ok"] += hand_ok
        for v, reason in r["arm"].items():
            s[f"arm ok @{v}"] += reason == "ok"
            s[f"accepted @{v}"] += hand_ok and reason == "ok"
    lines = [f"GT grasp under `{method}`'s perceived-scene checker, at its grasp decision (share of scenes):"]
    lines += [f"  {task}: n={s['n']}, " + ", ".join(f"{k} {s[k] / s['n']:.2f}" for k in s if k != "n")
              for task, s in per.items()]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--method", default="fixed-view", help="whose grasp decision (a perceived-feasibility method)")
    ap.add_argument("--arm-voxels", default="0.005", help="comma-separated cube sizes (m) of the arm-link check")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE", help="config override")
    ap.add_argument("--scene-cache", default=None, metavar="DIR", help="reuse a benchmark's scene cache")
    ap.add_argument("--out", default=None, metavar="F", help="also write the per-scene lines as JSONL")
    ap.add_argument("--from", dest="from_file", default=None, metavar="F", help="re-print the summary of a JSONL")
    a = ap.parse_args()
    if a.from_file:
        with open(a.from_file) as f:
            print(summary([json.loads(line) for line in f if line.strip()], a.method))
        return
    voxels = [float(v) for v in a.arm_voxels.split(",")]
    study = load_study_config(None, a.set)
    rows = []
    for task in a.tasks.split(","):
        for seed in a.seeds:
            rows.append(gt_grasp_verdicts(task, seed, a.method, voxels, study, a.scene_cache))
            print(json.dumps(rows[-1]), flush=True)
    if a.out:
        with open(a.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    print("\n" + summary(rows, a.method))


if __name__ == "__main__":
    main()
