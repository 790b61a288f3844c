"""Benchmark: which of a method's ranked grasps survive execution, and what tells them apart?

Run: .venv/bin/python benchmarks/bench_grasp_outcomes.py --method atap --tasks knife-cut --seeds 0-9 \
        --top 6 --out results/grasp_outcomes.jsonl [--set single_view.quality_weights=[...]]
     .venv/bin/python benchmarks/bench_grasp_outcomes.py --summarise results/grasp_outcomes.jsonl [--md FILE.md]

For each scene the method's closed loop runs to its grasp decision (nothing executed). Then the grasp
stage is re-run on the final perception state (``Session.grasp_candidates``), the first ``--top``
feasible candidates in ranking order are kept, and each is executed from the same saved simulator
state. Every execution is one JSON row: its rank, the generator's terms (section width, q_known,
q_support, q_head, q_narrow, overlap, depth along the approach, approach tilt from vertical) and GT
diagnostics of the pose (evaluation only, read after the decision: the true section of the target
between the finger pads, the part's overlap with the pad length, the pad centre's offset from it).
At the end it prints the success rate per feature tercile, which says which features predict
slips, misses and collisions. Dev seeds only: it reads GT and exists to tune on dev.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
from collections import defaultdict
from dataclasses import replace

import numpy as np
import trimesh

from atap.cli import _seeds
from atap.eval.bench import load_study_config
from atap.episode.sim_episode import run_session_in_world
from atap.grasping.ranking import rank_grasps_with_info
from atap.grasping.success_model import pose_features
from atap.sim.grasp_exec import execute_grasp
from atap.sim.scenes import sample_scene

FEATURES = ("rank", "width", "section_gt", "overlap_gt", "offset_gt", "tilt_deg", "closing_z", "q_known", "q_support",
            "q_head", "q_narrow", "n_support", "overlap", "depth_gt", "cone_gt_deg", "q_antipodal", "s_generator", "q_H", "Q")


def target_surface(world, target_id: int, n: int = 20000, seed: int = 0) -> tuple[trimesh.Trimesh, np.ndarray]:
    """The target's GT mesh at its world pose and n (n, 3) seeded samples on it (evaluation only)."""
    mesh = world.model(target_id).mesh.copy()
    mesh.apply_transform(world.object_pose(target_id))
    P = trimesh.sample.sample_surface(mesh, n, seed=seed)[0] if len(mesh.faces) else np.zeros((0, 3))
    return mesh, P


def gt_pose_diagnostics(mesh: trimesh.Trimesh, P: np.ndarray, T: np.ndarray, width: float, contacts=None,
                        finger_width: float = 0.02, pad_length: float = 0.045) -> dict:
    """GT geometry of the target (mesh and surface samples P (N, 3), :func:`target_surface`) between the
    pads of grasp T (4, 4) with opening width (m).

    section_gt: extent (m) along the closing axis of the target's surface samples inside the finger
    slab (|x| ≤ finger_width/2, -pad_length ≤ z ≤ 0.005, |y| ≤ width/2 + 5 mm); overlap_gt: their extent
    along the approach (z), how much of the pad the part fills; offset_gt: |y| of their mid-extent
    (the grasp's centring error); depth_gt: lowest z of the part in the slab (how far past the tips it
    reaches); cone_gt_deg: the worst angle between a contact's (K, 3) GT surface normal and the closing axis.
    """
    loc = (P - T[:3, 3]) @ T[:3, :3]
    x, y, z = loc.T
    sel = (np.abs(x) <= finger_width / 2) & (z >= -pad_length) & (z <= 0.005) & (np.abs(y) <= width / 2 + 0.005)
    if not sel.any():
        return {"section_gt": 0.0, "overlap_gt": 0.0, "offset_gt": float("nan"), "depth_gt": float("nan")}
    ys, zs = y[sel], z[sel]
    out = {"section_gt": float(ys.max() - ys.min()), "overlap_gt": float(zs.max() - zs.min()),
           "offset_gt": float(abs(0.5 * (ys.max() + ys.min()))), "depth_gt": float(zs.min())}
    if contacts is not None:      # worst angle between a contact's GT normal and the closing axis
        _, _, tri = trimesh.proximity.closest_point(mesh, np.asarray(contacts, float).reshape(-1, 3))
        cos = np.abs(mesh.face_normals[tri] @ T[:3, 1])
        out["cone_gt_deg"] = float(np.degrees(np.arccos(np.clip(cos.min(), 0, 1))))
    return out


def scene_rows(task: str, seed: int, method: str, top: int, cache_dir: str | None, config, sim) -> list[dict]:
    """One row per executed top candidate of the scene (config: ATAPConfig, sim: SimConfig)."""
    world, scene = sample_scene(task, seed, sim.world, sim.scene, None, sim.execution, cache_dir=cache_dir)
    try:
        session, decision, poses = run_session_in_world(world, scene, method, config)
        cands, A = session.grasp_candidates()
        check = session.robot.check_grasp_pose
        cfg = replace(config.ranking, top_k=top, max_feasibility_checks=200)
        ranked, _ = rank_grasps_with_info(cands, A, cfg, feasible_fn=lambda c: check(c.T_base_grasp, c.width))
        state, rows = world.save_state(), []
        mesh, P = target_surface(world, scene.target_id)       # every execution starts from this pose
        for i, rg in enumerate(ranked):
            world.restore_state(state)
            c = rg.candidate
            diag = gt_pose_diagnostics(mesh, P, c.T_base_grasp, c.width, c.contacts)
            out = execute_grasp(world, c.T_base_grasp, c.width, scene.target_id, cfg=sim.execution)
            tilt, closing_z = (float(v[0]) for v in pose_features(c.T_base_grasp))
            info = {k: v for k, v in c.info.items() if isinstance(v, float)}
            rows.append({"task": task, "seed": seed, "method": method, "steps": len(poses) - 1, "rank": i,
                         "width": c.width, "Q": rg.Q, "on_affordance": rg.terms["on_affordance"],
                         "tilt_deg": tilt, "closing_z": closing_z, **info, **diag, "reason": out.reason,
                         "fgs": out.fgs, "gs": out.gs, "lift": out.lift_height})
        return rows
    finally:
        world.close()


def tercile_lines(rows: list[dict]) -> list[str]:
    """FGS rate per tercile of every feature (below the 1/3 quantile, between, at or above the 2/3), per task."""
    by_task = defaultdict(list)
    for r in rows:
        by_task[r["task"]].append(r)
    out = []
    for task, rs in sorted(by_task.items()):
        first = [r["fgs"] for r in rs if r["rank"] == 0]
        out.append(f"{task}: {len(rs)} executions, FGS {np.mean([r['fgs'] for r in rs]):.2f}; the first ranked grasp "
                   f"FGS in {sum(first)} of {len(first)} scenes")
        for f in FEATURES:
            v = np.array([r.get(f, np.nan) for r in rs], float)
            ok = np.array([r["fgs"] for r in rs])
            m = np.isfinite(v)
            if m.sum() < 6 or len(np.unique(v[m])) < 3:      # too few or discrete values: no terciles
                continue
            q = np.quantile(v[m], [1 / 3, 2 / 3])
            bins = np.digitize(v[m], q)
            cells = [f"<{q[0]:.4g}: {ok[m][bins == 0].mean():.2f}" if (bins == 0).any() else "<: -",
                     f"mid: {ok[m][bins == 1].mean():.2f}" if (bins == 1).any() else "mid: -",
                     f"≥{q[1]:.4g}: {ok[m][bins == 2].mean():.2f}" if (bins == 2).any() else "≥: -"]
            out.append(f"  {f:12s} " + " | ".join(cells))
        out.append("")
    return out


def write_report(lines: list[str], jsonl: str, md: str) -> None:
    """The tercile summary ``lines`` of the rows in ``jsonl`` as the markdown report ``md`` (the README embeds it)."""
    stem = os.path.splitext(os.path.basename(jsonl))[0]
    with open(md, "w") as fh:
        fh.write(f"# Grasp outcomes: {stem}\n\n```\n" + "\n".join(lines).rstrip() + "\n```\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="atap")
    ap.add_argument("--tasks", default="mug-pour,knife-cut,scissors-cut")
    ap.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--scene-cache", default=None, metavar="DIR")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="config override, as for atap bench (repeatable)")
    ap.add_argument("--out", default=None, help="append the rows to this JSONL file")
    ap.add_argument("--summarise", default=None, metavar="JSONL", help="only print the terciles of these rows")
    ap.add_argument("--md", default=None, metavar="FILE", help="with --summarise: write them as this markdown report")
    a = ap.parse_args()
    if a.summarise:
        with (gzip.open if a.summarise.endswith(".gz") else open)(a.summarise, "rt") as fh:
            lines = tercile_lines([json.loads(line) for line in fh if line.strip()])
        if a.md:
            write_report(lines, a.summarise, a.md)
        else:
            print("\n".join(lines))
        return
    config, sim = load_study_config(None, a.set)
    rows = []
    for task in a.tasks.split(","):
        for seed in a.seeds:
            rs = scene_rows(task, seed, a.method, a.top, a.scene_cache, config, sim)
            rows += rs
            print(f"{task} {seed}: " + " ".join(f"{r['reason'][:4]}" for r in rs), flush=True)
            if a.out:
                with open(a.out, "a") as fh:
                    for r in rs:
                        fh.write(json.dumps(r) + "\n")
    print("\n".join(tercile_lines(rows)))


if __name__ == "__main__":
    main()
