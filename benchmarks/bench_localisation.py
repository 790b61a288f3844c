"""Benchmark: target localisation of the perception-only segmenter on the first frame, per fit sharpness.

For each dev scene the initial frame is rendered through the world's sensor model, conditioned as a
session would (depth filters, decimation), and segmented by the geometric segmenter with
:class:`~atap.perception.target_score.ShapePriorFitScore` at each ``--rho-scales`` value. Each cluster's
size plausibility and fit ρ are computed once and re-weighted per scale, so the scales are compared on
the same registrations. Prints, per task and scale, the share of scenes whose target mask has IoU ≥ 0.5
against the GT mask (the failure flow's target-localisation test) and the mean IoU, and per task the
median time of the first frame's segmentation with its target choice (every cluster registered). Reads GT for the
IoU only; dev seeds only (it exists to tune the segmenter on dev).

Run: .venv/bin/python benchmarks/bench_localisation.py --tasks knife-cut,scissors-cut --seeds 0-29 \
        --rho-scales 0.1,0.3,1 [--fit-points 0 --fit-starts 0] [--scene-cache DIR] [--set world.noise_scale=2]
        [--set segmenter.merge_gap=0.05] [--out ious.jsonl]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np

from atap.cli import _seeds
from atap.eval.bench import load_study_config
from atap.observation import decimate_mask
from atap.perception.masks import GeometricSegmenter
from atap.perception.pipeline import PerceptionPipeline
from atap.perception.size_prior import size_plausibility
from atap.perception.target_score import ShapePriorFitScore, _key
from atap.perception.task import make_task_parser
from atap.sim.scenes import sample_scene


class CachedFitScore(ShapePriorFitScore):
    """ShapePriorFitScore whose (size, ρ) per cluster is computed once; ``rho_scale`` may change between calls."""

    def __init__(self, config=None, **fit):
        super().__init__(config, rho_scale=1.0, **fit)
        self._terms: dict[bytes, tuple[float, float]] = {}

    def __call__(self, points, category, obs=None, support_z=None):
        k = _key(points)
        if k not in self._terms:
            scale, self.rho_scale = self.rho_scale, 1.0
            s1 = super().__call__(points, category, obs, support_z)    # size · exp(ρ)
            self.rho_scale = scale
            size = size_plausibility(points, category, support_z)
            self._terms[k] = (size, float(np.log(s1 / size)) if s1 > 0 else -np.inf)
        size, rho = self._terms[k]
        return float(size * np.exp(rho / self.rho_scale)) if size > 0 and np.isfinite(rho) else 0.0


def _gt_mask(world, obs, target_id: int, shape) -> np.ndarray:
    seg = np.asarray(world.render(obs.T_base_cam).sim.segmentation)
    gt = np.where(seg >= 0, seg & ((1 << 24) - 1), -1) == target_id
    return decimate_mask(gt, seg.shape[1] // shape[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="mug-pour,knife-cut,scissors-cut")
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-29"))
    ap.add_argument("--rho-scales", default="0.1,0.3,1")
    ap.add_argument("--scene-cache", default=None)
    ap.add_argument("--fit-points", type=int, default=None,
                    help="ShapePriorFitScore fit_points (default: its own; 0: the registration's max_obs_points)")
    ap.add_argument("--fit-starts", type=int, default=None,
                    help="ShapePriorFitScore fit_starts (default: its own; 0: the registration's n_fine)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", default=None, help="also write one JSON line per (task, seed, rho_scale) with its IoU")
    args = ap.parse_args()
    cfg, sim = load_study_config(None, args.overrides)
    scales = [float(s) for s in args.rho_scales.split(",")]
    parser = make_task_parser(cfg.task_parser)
    fit = {k: (v or None) for k, v in (("fit_points", args.fit_points), ("fit_starts", args.fit_starts)) if v is not None}
    ious: dict[tuple[str, float], list[float]] = defaultdict(list)
    seconds: dict[str, list[float]] = defaultdict(list)
    for task in args.tasks.split(","):
        for seed in args.seeds:
            world, scene = sample_scene(task, seed, sim.world, sim.scene, None, sim.execution,
                                        cache_dir=args.scene_cache)
            try:
                spec = parser.parse(scene.task.instruction)
                obs = PerceptionPipeline(cfg.perception).condition(world.observe())
                gt = _gt_mask(world, obs, scene.target_id, obs.shape)
                score = CachedFitScore(cfg.perception, **fit)
                for s in scales:
                    score.rho_scale = s
                    t0 = time.perf_counter()
                    m = GeometricSegmenter(cfg.segmenter, score_fn=score).masks(obs, spec).target
                    if s == scales[0]:       # the first scale registers every cluster; the others reuse it
                        seconds[task].append(time.perf_counter() - t0)
                    union = int(np.sum(m | gt))
                    ious[(task, s)].append(float(np.sum(m & gt) / union) if union else 0.0)
                    if args.out:
                        with open(args.out, "a") as f:
                            f.write(json.dumps({"task": task, "seed": seed, "rho_scale": s, "iou": ious[(task, s)][-1]}) + "\n")
            finally:
                world.close()
        for s in scales:
            v = np.array(ious[(task, s)])
            missed = [seed for seed, x in zip(args.seeds, v) if x < 0.5]
            print(f"{task:13s} rho_scale={s:<5g} IoU>=0.5 {100 * np.mean(v >= 0.5):5.1f} %  mean IoU {v.mean():.3f}  "
                  f"(n={len(v)}; IoU < 0.5 on seeds {missed})", flush=True)
        print(f"{task:13s} segmentation with the target choice: median {np.median(seconds[task]):.3f} s", flush=True)
    for s in scales:
        v = np.concatenate([ious[(t, s)] for t in args.tasks.split(",")])
        print(f"{'all':13s} rho_scale={s:<5g} IoU>=0.5 {100 * np.mean(v >= 0.5):5.1f} %  mean IoU {v.mean():.3f}  (n={len(v)})")


if __name__ == "__main__":
    main()
