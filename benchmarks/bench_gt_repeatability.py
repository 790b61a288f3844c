"""Benchmark: is the scene sampler's verified GT grasp repeatable in the physics?

Run: .venv/bin/python benchmarks/bench_gt_repeatability.py --tasks scissors-cut --seeds 0-9 --repeats 3

For each scene, the GT grasp whose trial executions (``SceneConfig.gt_trials``) made the scene
count as solvable (``Scene.gt_grasp``) is executed ``--repeats`` more times, each from the same
saved simulator state (``World.save_state`` / ``restore_state``). Prints each repeat's outcome and lift height, then per
task the share of scenes where every repeat gave FGS. Where that share is below 1, the grasp sits
on a knife edge of the physics (or the restored state is not the trial's): ``gt-grasp`` then loses
episodes the trial won. Figures, not asserts; evaluation only (reads GT).
"""

from __future__ import annotations

import argparse

from atap.cli import _seeds
from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import TASKS, sample_scene


def repeats(task: str, seed: int, n: int, cache_dir: str | None = None) -> list:
    """The GraspOutcomes of n executions of the scene's verified GT grasp, each from the same state."""
    world, scene = sample_scene(task, seed, cache_dir=cache_dir)
    try:
        g, state, out = scene.gt_grasp, world.save_state(), []
        for _ in range(n):
            world.restore_state(state)
            out.append(execute_grasp(world, g.T_base_grasp, g.width, scene.target_id))
        return out
    finally:
        world.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scene-cache", default=None, metavar="DIR", help="reuse a benchmark's scene cache")
    a = ap.parse_args()
    for task in a.tasks.split(","):
        stable = 0
        for seed in a.seeds:
            outs = repeats(task, seed, a.repeats, a.scene_cache)
            stable += all(o.fgs for o in outs)
            print(f"{task} seed {seed}: " + ", ".join(f"{o.reason} (lift {o.lift_height:+.3f} m)" for o in outs),
                  flush=True)
        print(f"{task}: every repeat FGS in {stable} of {len(a.seeds)} scenes")


if __name__ == "__main__":
    main()
