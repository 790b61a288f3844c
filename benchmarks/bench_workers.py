"""Throughput of `atap bench` with 1 and 2 workers on the same episodes (and whether the rows agree).

Run: .venv/bin/python benchmarks/bench_workers.py [--tasks knife-cut] [--seeds 1-4] [--methods atap-no-active]
                                                  [--workers 1,2] [--executor local|ray]

Each worker count runs the same episodes into a fresh temporary results directory; wall time
includes starting the worker processes (spawn) — as a user's run does.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from atap.cli import _csv, _seeds
from atap.episode.config import ATAPConfig
from atap.eval.bench import plan_episodes, run_bench
from atap.eval.results import RESULTS_FILE, dumps_row, read_results, strip_nondeterministic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=_csv, default=["knife-cut"])
    ap.add_argument("--seeds", type=_seeds, default=_seeds("1-4"))
    ap.add_argument("--methods", type=_csv, default=["atap-no-active"])
    ap.add_argument("--workers", type=lambda s: [int(x) for x in _csv(s)], default=[1, 2])
    ap.add_argument("--executor", default="local", choices=["local", "ray"])
    args = ap.parse_args()

    specs = plan_episodes(args.tasks, args.seeds, args.methods, ATAPConfig())
    print(f"{len(specs)} episodes: tasks={args.tasks} seeds={args.seeds} methods={args.methods} "
          f"executor={args.executor}", flush=True)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in args.workers:
            out = Path(tmp) / f"w{w}"
            s = run_bench(specs, out, executor=args.executor, workers=w, progress=False)
            res = read_results(out / RESULTS_FILE).rows
            rows[w] = {k: dumps_row(strip_nondeterministic(r)) for k, r in res.items()}
            med = sorted(r["timings"].get("episode", 0.0) for r in res.values() if r.get("timings"))
            print(f"workers={w}: {s.ran} episodes ({s.ok} ok, {s.error} error) in {s.wall_s:.1f} s = "
                  f"{s.episodes_per_min:.2f} episodes/min (median episode {med[len(med) // 2]:.2f} s)", flush=True)
    first = rows[args.workers[0]]
    same = all(rows[w] == first for w in args.workers)
    print(f"rows identical across worker counts (minus timings/runtime): {'yes' if same else 'NO'}")
    for w in args.workers[1:]:
        for k in sorted(first):
            a, b = json.loads(first[k]), json.loads(rows[w].get(k, "{}"))
            diff = sorted(f for f in set(a) | set(b) if a.get(f) != b.get(f))
            if diff:
                print(f"  {k}: workers={args.workers[0]} vs {w} differ in {diff}")


if __name__ == "__main__":
    main()
