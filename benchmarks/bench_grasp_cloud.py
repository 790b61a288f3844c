"""Benchmark: which grasp sampling cloud gives ATAP the most functional grasps, at one perception state.

Run: .venv/bin/python benchmarks/bench_grasp_cloud.py [--tasks mug-pour,knife-cut,scissors-cut]
     [--seeds 100-105] [--variant NAME=OVERRIDE[,OVERRIDE...]]...

Per scene, ATAP runs once up to its grasp decision. Then, for each variant (a list of ATAPConfig
overrides of the grasp stage), the grasp is re-selected from that same final state and executed from
the same saved simulator state. Default variants: "observed" (observed cloud only, the paper),
"completion" (+ completion within 2 cm of A_ver, no gap), and "gapped" (the default: completion
points within grasp_completion_gap = 8 mm of an observed point dropped). Prints per scene and in
total: a grasp found / its centre within 1.5 cm of the GT affordance / GS / FGS. Figures, not asserts.
Use seeds outside the benchmark's 0-99 when choosing a default.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from atap.episode.config import ATAPConfig
from atap.episode.session import StepRecord, grasp_generator_for
from atap.episode.sim_episode import GRASP_ON_AFF_TOL, run_session_in_world
from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import sample_scene

DEFAULT_VARIANTS = {
    "observed": ["grasp_completion_radius=0"],
    "completion": ["grasp_completion_gap=0"],
    "gapped": [],
}


def _seeds(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def reselect(session, config: ATAPConfig):
    """The grasp decision of ``session``'s final state under ``config``'s grasp stage."""
    session.config = config
    session.grasp_generator = grasp_generator_for(config)
    session.rng = np.random.default_rng(config.seed)
    rec = StepRecord(t=session.t, n_frames=len(session.frames), hypotheses=[], H_t=0.0, r_t=0.0, decision="")
    return session._select_grasp(session.last_plan, rec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="mug-pour,knife-cut,scissors-cut")
    ap.add_argument("--seeds", default="100-105")
    ap.add_argument("--variant", action="append", default=[], help="NAME=override[,override...]")
    args = ap.parse_args()
    variants = {n: o.split(",") if o else [] for n, _, o in (v.partition("=") for v in args.variant)} \
        or DEFAULT_VARIANTS
    totals = {v: np.zeros(4, int) for v in variants}
    n = 0
    for task in args.tasks.split(","):
        for seed in _seeds(args.seeds):
            world, scene = sample_scene(task, seed)
            try:
                gt = cKDTree(world.affordance_points_world(scene.target_id))
                session, _, poses = run_session_in_world(world, scene, "atap", ATAPConfig())
                state = world.client.saveState()
                line = f"{task} s{seed} steps={len(poses) - 1}"
                for name, overrides in variants.items():
                    d = reselect(session, ATAPConfig().with_overrides(overrides))
                    on = d.ok and gt.query(d.T_base_grasp[:3, 3])[0] < GRASP_ON_AFF_TOL
                    out = execute_grasp(world, d.T_base_grasp, d.width, scene.target_id) if d.ok else None
                    world.client.restoreState(stateId=state)
                    r = np.array([d.ok, on, bool(out and out.gs), bool(out and out.fgs)], int)
                    totals[name] += r
                    line += f" | {name}: found={r[0]} on_aff={r[1]} gs={r[2]} fgs={r[3]}"
                print(line, flush=True)
                n += 1
            finally:
                world.close()
    print(f"\n{n} scenes; found / on affordance / GS / FGS:")
    for name, t in totals.items():
        print(f"  {name:12s} {t[0]:3d} / {t[1]:3d} / {t[2]:3d} / {t[3]:3d}   ({', '.join(variants[name]) or 'defaults'})")


if __name__ == "__main__":
    main()
