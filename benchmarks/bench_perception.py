"""Time one perception update (target cloud → completion → affordance → registration), split by stage.

Representative synthetic scene (tests/synthetic.py): a procedural mug on the table under a
floating occluder slab that hides its handle, seen top-down (240×180, 90° HFoV), then a second
update after a side view that shows the handle. Prints median / min seconds per stage over
``--repeats`` fresh pipelines, and the hypothesis count and entropy of each update.

Run: ``.venv/bin/python benchmarks/bench_perception.py [--repeats 5] [--seed 0]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from synthetic import mug_trial  # noqa: E402

from atap.perception.pipeline import PerceptionPipeline  # noqa: E402
from atap.perception.types import TaskSpec  # noqa: E402

STAGES = ("cloud", "completion", "affordance", "registration", "total")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    trial = mug_trial(rng)
    top, side = trial.top(), trial.side(rng)
    task = TaskSpec("mug", "handle", "mug-pour")
    rows: dict[str, dict[str, list[float]]] = {"top view (1 frame)": {s: [] for s in STAGES},
                                               "+ side view (2 frames)": {s: [] for s in STAGES}}
    info = {}
    for _ in range(args.repeats):
        pp = PerceptionPipeline()
        for name, f in zip(rows, (top, side)):
            t0 = time.perf_counter()
            st = pp.step(f.obs, f.target, f.others, task)
            wall = time.perf_counter() - t0
            for s in STAGES[:-1]:
                rows[name][s].append(st.timings[s])
            rows[name]["total"].append(wall)
            info[name] = (len(st.points), len(st.hypotheses), st.entropy, st.registration.dropped)
    print(f"# perception update benchmark  python {platform.python_version()}  cpus {os.cpu_count()}  "
          f"repeats {args.repeats}  image {top.obs.depth.shape[1]}x{top.obs.depth.shape[0]}")
    print(f"{'update':<24}" + "".join(f"{s:>14}" for s in STAGES) + f"{'points':>8}{'K':>3}{'H_t':>7}")
    for name, r in rows.items():
        cells = "".join(f"{statistics.median(r[s]):>8.3f}/{min(r[s]):<5.3f}" for s in STAGES)
        n, k, h, _ = info[name]
        print(f"{name:<24}{cells}{n:>8}{k:>3}{h:>7.3f}")
    print("# cells: median/min seconds; 'total' is the wall time of PerceptionPipeline.step")
    for name, (_, _, _, dropped) in info.items():
        print(f"# {name}: dropped {dropped}")


if __name__ == "__main__":
    main()
