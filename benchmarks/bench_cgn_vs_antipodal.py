"""Benchmark: ATAP with each grasp generator (single-view, antipodal, Contact-GraspNet) on the same scenes.

Run: .venv/bin/python benchmarks/bench_cgn_vs_antipodal.py [--tasks mug-pour knife-cut scissors-cut]
         [--seeds 0-4] [--generators single-view antipodal contact-graspnet] [--json out/bench_cgn.json]

Per (task, seed) the scene is sampled once per generator (atap.sim.scenes.sample_scene, same seed
= same scene) and one ``atap`` episode is run (atap.episode.sim_episode.run_episode) with
``ATAPConfig().replace(grasp_generator=...)``. Prints GS (grasp success), FGS (functional grasp
success), the failure stage and the grasp generation time per episode, then a summary table with
GS / FGS rates, the median / max generation time and the median candidate count. Figures, not
asserts. Needs the cgn extra for "contact-graspnet" (docs/learned_backends.md); the default
--seeds 0-4 takes about 5 min on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

from atap.episode.config import ATAPConfig
from atap.episode.sim_episode import run_episode
from atap.sim.scenes import sample_scene

def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def _gen_time(res) -> float:
    """Grasp generation time (s) of the episode (stage timing summed over the trace)."""
    return float(res.timings.get("stage.grasp_generation", float("nan")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["mug-pour", "knife-cut", "scissors-cut"])
    ap.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 1,3,5")
    ap.add_argument("--generators", nargs="+", default=["single-view", "antipodal", "contact-graspnet"])
    ap.add_argument("--json", default=None, help="also write the per-episode rows here")
    args = ap.parse_args()
    seeds = _seeds(args.seeds)
    try:
        import torch
        threads = f"torch {torch.__version__} threads {torch.get_num_threads()}"
    except ImportError:
        threads = "torch not installed"
    print(f"# atap: grasp generators {args.generators}  python {platform.python_version()}  cpus {os.cpu_count()}  "
          f"{threads}")
    if "contact-graspnet" in args.generators:
        from atap.grasping.contact_graspnet import load_cgn_model

        t0 = time.perf_counter()
        load_cgn_model()
        print(f"# contact-graspnet: network + weights loaded once in {time.perf_counter() - t0:.1f} s "
              "(excluded from gen_s)")
    print(f"{'task':<14}{'seed':>5}  {'generator':<18}{'GS':>3}{'FGS':>4}  {'gen_s':>7}  {'n_cand':>6}  "
          f"{'episode_s':>9}  failure")
    rows = []
    for task in args.tasks:
        for seed in seeds:
            for gen in args.generators:
                cfg = ATAPConfig().replace(grasp_generator=gen, seed=seed)
                try:
                    world, scene = sample_scene(task, seed)
                except RuntimeError as e:          # the sampler found no valid scene for this seed
                    print(f"{task:<14}{seed:>5}  {gen:<18} scene unavailable: {str(e)[:80]}", flush=True)
                    continue
                t0 = time.perf_counter()
                try:
                    res = run_episode(world, scene, "atap", cfg)
                finally:
                    world.close()
                wall = time.perf_counter() - t0
                n_cand = res.grasp.get("terms", {}).get("n_candidates", 0) if isinstance(res.grasp, dict) else 0
                row = {"task": task, "seed": seed, "generator": gen, "gs": res.gs, "fgs": res.fgs,
                       "gen_s": _gen_time(res), "n_candidates": n_cand, "episode_s": wall,
                       "failure_stage": res.failure_stage, "failure_reason": res.failure_reason}
                rows.append(row)
                if args.json:
                    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                    Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
                print(f"{task:<14}{seed:>5}  {gen:<18}{int(res.gs):>3}{int(res.fgs):>4}  {row['gen_s']:>7.2f}  "
                      f"{n_cand:>6}  {wall:>9.1f}  {res.failure_stage or 'ok'}: {res.failure_reason[:60]}", flush=True)

    print()
    print(f"{'generator':<18}{'task':<14}{'n':>3}{'GS':>7}{'FGS':>7}{'gen_s med':>11}{'gen_s max':>11}{'cand med':>10}")
    for gen in args.generators:
        for task in args.tasks + ["all"]:
            sel = [r for r in rows if r["generator"] == gen and (task == "all" or r["task"] == task)]
            if not sel:
                continue
            times = [r["gen_s"] for r in sel if r["gen_s"] == r["gen_s"]]
            med = statistics.median(times) if times else float("nan")
            mx = max(times) if times else float("nan")
            print(f"{gen:<18}{task:<14}{len(sel):>3}{sum(r['gs'] for r in sel) / len(sel):>7.2f}"
                  f"{sum(r['fgs'] for r in sel) / len(sel):>7.2f}{med:>11.2f}{mx:>11.2f}"
                  f"{statistics.median(r['n_candidates'] for r in sel):>10.1f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
        print(f"rows written to {args.json}")


if __name__ == "__main__":
    main()
