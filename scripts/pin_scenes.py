"""Pin the benchmark's scene set: per task and seed, the accepted attempt, mode, o_aff and target pose.

    .venv/bin/python scripts/pin_scenes.py --seeds 0-29 --out tests/data/scene_fixture.json

``tests/test_scene_fixture.py`` checks that ``sample_scene`` still reproduces the pinned scenes, so a
change to the grasp code, the world or the sampler that moves the scene set fails a test instead of
silently changing which scenes a seed means.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from atap.cli import _seeds
from atap.sim.scenes import TASKS, sample_scene


def pin(task: str, seed: int, cache_dir: str | None = None) -> dict:
    """The pinned record of one scene: attempt, mode, o_aff and T_base_target (rounded to 0.1 mm / 1e-4)."""
    world, scene = sample_scene(task, seed, cache_dir=cache_dir)
    try:
        T = world.object_pose(scene.target_id)
        return {"task": task, "seed": seed, "attempt": scene.attempt, "mode": scene.mode,
                "o_aff": round(float(scene.o_aff), 4), "T_base_target": np.round(T, 4).tolist()}
    finally:
        world.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-29"))
    ap.add_argument("--out", default="tests/data/scene_fixture.json")
    ap.add_argument("--scene-cache", default=None, metavar="DIR", help="reuse a benchmark's scene cache")
    a = ap.parse_args()
    rows = [pin(t, s, a.scene_cache) for t in a.tasks.split(",") for s in a.seeds]
    with open(a.out, "w") as f:
        json.dump({"scenes": rows}, f, indent=1)
    print(f"pinned {len(rows)} scenes to {a.out}")


if __name__ == "__main__":
    main()
