"""Benchmark: grasp generation time and candidate counts on synthetic clouds.

Run: .venv/bin/python benchmarks/bench_grasps.py [--repeats 5]
Prints, per cloud (~5k-point mug = thick cylinder shell + handle torus; ~5k-point 5x3x10 cm box;
both with and without a table + neighbour scene cloud), the median wall and CPU time of
``AntipodalGraspGenerator.generate`` and of the benchmark default ``SingleViewGraspGenerator``
(with its cross-section and collision stage times; its seen-free test off, as the clouds come
without camera frames), and their per-stage counts. Figures, not asserts.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from atap.grasping import AntipodalConfig, AntipodalGraspGenerator, rank_grasps
from atap.grasping.config import SingleViewConfig
from atap.grasping.single_view import SingleViewGraspGenerator


def _clouds():
    """Synthetic cloud builders shared with tests/test_antipodal.py (loaded by path)."""
    path = Path(__file__).resolve().parents[1] / "tests" / "test_antipodal.py"
    spec = importlib.util.spec_from_file_location("_atap_grasp_clouds", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n-points", type=int, default=5000)
    args = ap.parse_args()
    c = _clouds()
    rng = np.random.default_rng(0)
    mug, handle = c.make_mug_cloud(args.n_points, rng=rng, with_labels=True)
    box = c.make_box_cloud(args.n_points, rng=rng)
    neighbour = c.make_box_cloud(3000, extent=(0.04, 0.08, 0.12), center_xy=(0.0, 0.11), rng=rng)
    scene = np.concatenate([neighbour, c.make_table_cloud()])
    gen = AntipodalGraspGenerator(AntipodalConfig())
    print(f"# antipodal grasp benchmark  python {platform.python_version()}  cpus {os.cpu_count()}  "
          f"repeats {args.repeats}")
    print(f"{'cloud':<16}{'points':>7}{'scene':>7}{'median_s':>10}{'min_s':>8}{'grasps':>8}{'pairs':>7}"
          f"{'poses':>7}{'t_norm':>8}{'t_pair':>8}{'t_coll':>8}")
    for name, P, S in [("mug", mug, None), ("mug+scene", mug, scene), ("box", box, None), ("box+scene", box, scene)]:
        times, info = [], {}
        for r in range(args.repeats):
            t0 = time.perf_counter()
            out, info = gen.generate_with_info(P, S, np.random.default_rng(r))
            times.append(time.perf_counter() - t0)
        print(f"{name:<16}{len(P):>7}{0 if S is None else len(S):>7}{statistics.median(times):>10.3f}"
              f"{min(times):>8.3f}{info['n_grasps']:>8}{info['n_pairs']:>7}{info['n_poses_tested']:>7}"
              f"{info['t_normals_s']:>8.3f}{info['t_pairs_s']:>8.3f}{info['t_collision_s']:>8.3f}")
    sv = SingleViewGraspGenerator(SingleViewConfig(max_unknown=1.0))   # synthetic clouds have no camera frames
    print("\n# single-view generator (max_unknown=1: the clouds come without the frames of the seen-free test)")
    print(f"{'single-view':<16}{'points':>7}{'scene':>7}{'median_s':>10}{'cpu_s':>8}{'grasps':>8}{'tested':>8}"
          f"{'t_sect':>8}{'t_coll':>8}")
    for name, P, S in [("mug", mug, None), ("mug+scene", mug, scene), ("box", box, None), ("box+scene", box, scene)]:
        times, cpu, info = [], [], {}
        for r in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            out, info = sv.generate_with_info(P, S, np.random.default_rng(r))
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        print(f"{name:<16}{len(P):>7}{0 if S is None else len(S):>7}{statistics.median(times):>10.3f}"
              f"{statistics.median(cpu):>8.3f}{info.get('n_grasps', 0):>8}{info.get('n_tested', 0):>8}"
              f"{info.get('t_section_s', 0.0):>8.3f}{info.get('t_collision_s', 0.0):>8.3f}  {info.get('reason', '')}")
    out = gen.generate(mug, None, np.random.default_rng(0))
    t0 = time.perf_counter()
    ranked = rank_grasps(out, mug[handle])
    print(f"rank_grasps on {len(out)} mug grasps with {int(handle.sum())} handle affordance points: "
          f"{1e3 * (time.perf_counter() - t0):.2f} ms, top Q {ranked[0].Q:.3f} (s {ranked[0].terms['s']:.3f}, "
          f"d_near {ranked[0].terms['d_near'] * 100:.1f} cm)")


if __name__ == "__main__":
    main()
