"""Benchmark: does a view change verify the share of the affordance that the planner predicted?

Run: .venv/bin/python benchmarks/bench_verification_gain.py --tasks mug-pour,knife-cut,scissors-cut --seeds 0-9 \
        [--set planner.r_t_scope=reachable] [--scene-cache DIR] [--md FILE.md]

For each scene, ATAP's closed loop runs to its grasp decision (nothing executed). At every view change t → t+1
the script compares
  * predicted: q̄(v*), the expected share of A^(k*) the chosen view verifies (the planner's own term);
  * realised: the share of A^(k*)_{t+1} (the best hypothesis after the update) that the new frame verifies
    (|z_proj − D| ≤ ε_d) and no earlier frame had;
and splits the points that stay unverified by what the new frame measured at their pixel: a surface more
than ε_d in front ("behind a surface"; "within 2 cm" of it), seen through (z_proj < D − ε_d), or no valid
pixel. Prints one line per task with the means (``--md`` also writes them, fenced, for the README).
Reads no ground truth: it uses only the session's own snapshots; dev seeds only (it exists to
understand the stop rule).
"""

from __future__ import annotations

import argparse

import numpy as np

from atap.cli import _seeds
from atap.eval.bench import load_study_config
from atap.episode.sim_episode import run_session_in_world
from atap.planning.verification import depth_evidence, depth_residual
from atap.sim.scenes import TASKS, sample_scene


def view_changes(task: str, seed: int, config, cache_dir: str | None) -> list[dict]:
    """One dict per view change of ATAP's loop on the scene (see the module docstring)."""
    world, scene = sample_scene(task, seed, cache_dir=cache_dir)
    snaps = []
    try:
        run_session_in_world(world, scene, "atap", config, observers=[snaps.append])
    finally:
        world.close()
    eps, frames, out = config.planner.eps_d, [s.observation for s in snaps], []
    for t, (s, s1) in enumerate(zip(snaps[:-1], snaps[1:])):
        if s.views is None or s.views.chosen not in s.views.feasible:
            continue
        j = int(np.flatnonzero(s.views.feasible == s.views.chosen)[0])
        A = s1.hypotheses[s1.k_star].affordance
        old = depth_evidence(A, frames[:t + 1], eps)[0]                # verified by an earlier frame
        with np.errstate(invalid="ignore"):
            r = depth_residual(A, frames[t + 1])
            new, front, through = np.abs(r) <= eps, r > eps, r < -eps
        still = ~old & ~new
        out.append({"predicted": float(s.views.terms["q_bar"][j]), "realised": float((new & ~old).mean()),
                    "unverified": float(still.mean()), "behind": float((still & front).mean()),
                    "behind_2cm": float((still & front & (r < 0.02)).mean()),
                    "through": float((still & through).mean()), "no_pixel": float((still & ~np.isfinite(r)).mean())})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--scene-cache", default=None, metavar="DIR", help="reuse a benchmark's scene cache")
    ap.add_argument("--md", default=None, metavar="FILE.md", help="also write the lines to this markdown file")
    a = ap.parse_args()
    config, _ = load_study_config(None, a.set)
    lines = [f"r_t_scope={config.planner.r_t_scope}, seeds {a.seeds[0]}-{a.seeds[-1]}; shares of |A^(k*)|, "
             "means over view changes"]
    print(lines[0], flush=True)
    for task in a.tasks.split(","):
        rows = [r for seed in a.seeds for r in view_changes(task, seed, config, a.scene_cache)]
        m = {k: np.mean([r[k] for r in rows]) if rows else float("nan") for k in
             ("predicted", "realised", "unverified", "behind", "behind_2cm", "through", "no_pixel")}
        lines.append(f"{task}: {len(rows)} view changes; verified by the view: predicted {m['predicted']:.2f}, "
                     f"realised {m['realised']:.2f}; still unverified {m['unverified']:.2f} = behind a surface "
                     f"{m['behind']:.2f} (within 2 cm {m['behind_2cm']:.2f}) + seen through {m['through']:.2f} "
                     f"+ no pixel {m['no_pixel']:.2f}")
        print(lines[-1], flush=True)
    if a.md:
        with open(a.md, "w") as f:
            f.write("```\n" + "\n".join(lines) + "\n```\n")


if __name__ == "__main__":
    main()
