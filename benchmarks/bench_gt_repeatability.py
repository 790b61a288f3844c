"""Benchmark: is the scene sampler's verified GT grasp (or a method's grasp) repeatable in the physics?

Run: .venv/bin/python benchmarks/bench_gt_repeatability.py --tasks scissors-cut --seeds 0-9 --repeats 3
     .venv/bin/python benchmarks/bench_gt_repeatability.py --method atap --tasks scissors-cut --seeds 60-99

For each scene, the GT grasp whose trial executions (``SceneConfig.gt_trials``) made the scene
count as solvable (``Scene.gt_grasp``) is executed ``--repeats`` more times, each from the same
saved simulator state (``World.save_state`` / ``restore_state``). Prints each repeat's outcome and lift height, then per
task the share of scenes where every repeat gave FGS. Where that share is below 1, the grasp sits
on a knife edge of the physics (or the restored state is not the trial's): ``gt-grasp`` then loses
episodes the trial won.

With ``--method M`` the grasp repeated is the one method M decides on after its closed loop (the grasp
its benchmark episode executes), and the summary splits the scenes into every repeat FGS, none, and
mixed: where a method's grasp is mixed, whether the episode counts as won is the physics' coin flip, a
noise floor for comparing methods scene by scene. Figures, not asserts; evaluation only (reads GT).
"""

from __future__ import annotations

import argparse

from atap.cli import _seeds
from atap.episode.sim_episode import run_session_in_world
from atap.eval.bench import load_study_config
from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import TASKS, sample_scene


def repeats(task: str, seed: int, n: int, cache_dir: str | None = None, method: str | None = None,
            study=None) -> list:
    """The GraspOutcomes of n executions, each from the same state, of the scene's verified GT grasp or,
    with ``method``, of the grasp that method decides on; [] when the method decides on no grasp.
    study: (ATAPConfig, SimConfig) of :func:`load_study_config` (default: the study defaults)."""
    config, sim = study if study is not None else load_study_config(None)
    world, scene = sample_scene(task, seed, sim.world, sim.scene, None, sim.execution, cache_dir=cache_dir)
    try:
        if method is None:
            T, width = scene.gt_grasp.T_base_grasp, scene.gt_grasp.width
        else:
            _, decision, _ = run_session_in_world(world, scene, method, config)
            if not decision.ok:
                return []
            T, width = decision.T_base_grasp, decision.width
        state, out = world.save_state(), []
        for _ in range(n):
            world.restore_state(state)
            out.append(execute_grasp(world, T, width, scene.target_id, cfg=sim.execution))
        return out
    finally:
        world.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scene-cache", default=None, metavar="DIR", help="reuse a benchmark's scene cache")
    ap.add_argument("--method", default=None, help="repeat this method's grasp instead of the GT grasp")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="config override, as for atap bench (repeatable)")
    a = ap.parse_args()
    study = load_study_config(None, a.set)
    for task in a.tasks.split(","):
        split = {"every": 0, "none": 0, "mixed": 0, "no grasp": 0}
        for seed in a.seeds:
            outs = repeats(task, seed, a.repeats, a.scene_cache, a.method, study)
            n_fgs = sum(o.fgs for o in outs)
            split["no grasp" if not outs else "every" if n_fgs == len(outs) else "none" if n_fgs == 0 else "mixed"] += 1
            print(f"{task} seed {seed}: " + (", ".join(f"{o.reason} (lift {o.lift_height:+.3f} m)" for o in outs)
                                             or "no grasp decided"), flush=True)
        print(f"{task}: every repeat FGS in {split['every']} of {len(a.seeds)} scenes"
              + ("" if a.method is None else f"; none in {split['none']}, mixed in {split['mixed']}, "
                                             f"no grasp in {split['no grasp']} ({a.method}, {a.repeats} repeats)"),
              flush=True)


if __name__ == "__main__":
    main()
