"""ATAP's views vs the same number of random feasible views: GT affordance visibility afterwards."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from atap.episode.config import ATAPConfig
from atap.episode.sim_episode import run_episode
from atap.sim.scenes import sample_scene


def compare_visibility(seeds, task: str = "mug-pour", min_o_aff: float = 0.3, max_scenes: int = 10,
                       config: ATAPConfig | None = None, progress=print) -> dict:
    """Over scenes whose initial o_aff ≥ min_o_aff (affordance occluded), run ATAP, then random-nbv
    with exactly as many views (budget = ATAP's steps, termination only by budget); return the
    per-scene GT affordance visibility after the views for both."""
    config = config or ATAPConfig()
    rows = []
    for seed in seeds:
        world, scene = sample_scene(task, seed)
        try:
            if scene.o_aff < min_o_aff:
                continue
            state = world.save_state()
            q0 = world.panda.arm_q()
            a = run_episode(world, scene, "atap", config, execute=False)
            world.restore_state(state)
            world.panda.set_arm_q(q0)
            n = max(a.steps, 1)
            rcfg = config.replace(planner=replace(config.planner, T=n, tau_r=0.0))
            r = run_episode(world, scene, "random-nbv", rcfg, execute=False)
            rows.append({"seed": seed, "o_aff": scene.o_aff, "steps": n, "atap": a.affordance_visibility,
                         "random": r.affordance_visibility})
            if progress:
                progress(f"seed {seed}: o_aff={scene.o_aff:.2f} views={n} visibility atap={a.affordance_visibility:.3f} "
                         f"random={r.affordance_visibility:.3f}")
        finally:
            world.close()
        if len(rows) >= max_scenes:
            break
    return {"rows": rows, "atap_mean": float(np.mean([r["atap"] for r in rows])) if rows else float("nan"),
            "random_mean": float(np.mean([r["random"] for r in rows])) if rows else float("nan")}
