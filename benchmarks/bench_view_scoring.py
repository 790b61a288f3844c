"""Time one ATAP view-scoring step (|V| = 128 candidates × K = 3 hypotheses) vs casting its rays alone.

Synthetic scene: a mug-like completed mesh (closed cylinder + torus handle), three registration
hypotheses with the handle at yaw 0° / 120° / 240°, ~400 handle (affordance) points each, all
unverified, and four clutter boxes. Run: ``.venv/bin/python benchmarks/bench_view_scoring.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from atap.geometry.camera import intrinsics_from_fov
from atap.geometry.transforms import make_T
from atap.observation import Observation
from atap.perception.types import Box, Completion, Hypothesis
from atap.planning import (
    PlannerConfig,
    ViewPlanner,
    build_occlusion_scene,
    count_visible_unverified,
    in_frustum,
    q_ver,
    select_next_best_view,
    view_candidates,
)
from atap.planning.policy import PlanContext
from atap.robot import ReachResult


def mug_completion(n_handle: int = 400) -> Completion:
    body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=64, transform=make_T(t=[0, 0, 0.05]))
    R_x = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    handle = trimesh.creation.torus(0.025, 0.007, 64, 24, transform=make_T(t=[0.05, 0, 0.05]) @ R_x)
    pts, fi = trimesh.sample.sample_surface(handle, 4 * n_handle, seed=0)
    keep = np.nonzero(pts[:, 0] > 0.046)[0][:n_handle]
    mesh = trimesh.util.concatenate([body, handle])
    return Completion(points=pts[keep], normals=handle.face_normals[fi[keep]], part_labels=np.ones(len(keep), int),
                      part_names=("body", "handle"), category="mug",
                      mesh_vertices=np.asarray(mesh.vertices), mesh_faces=np.asarray(mesh.faces))


def hypothesis(yaw: float, comp: Completion, pos) -> Hypothesis:
    c, s = np.cos(yaw), np.sin(yaw)
    T = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), pos)
    h = Hypothesis(T_reg=T, alpha=1.0, F=1.0, G=0.0, R=0.0, rho=0.0, points=np.zeros((0, 3)),
                   affordance_points=np.zeros((0, 3)), completion=comp)
    h.affordance_points = h.transform(comp.points)
    return h


class AllReachable:
    def check_camera_pose(self, T):
        return ReachResult(ok=True)


def interleaved_times(fns, repeat: int) -> list[tuple[float, float]]:
    """(median, min) seconds of each function, timed alternately so machine load hits all alike."""
    ts = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            ts[i].append(time.perf_counter() - t0)
    return [(float(np.median(t)), float(np.min(t))) for t in ts]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    args = ap.parse_args()

    cfg = PlannerConfig()
    K = intrinsics_from_fov(args.width, args.height, 90.0)
    shape = (args.height, args.width)
    pos = np.array([0.5, 0.0, 0.0])
    centroid = pos + [0, 0, 0.05]
    comp = mug_completion()
    hyps = [hypothesis(np.deg2rad(a), comp, pos) for a in (0.0, 120.0, 240.0)]
    w = np.array([0.5, 0.3, 0.2])
    U = [np.ones(len(h.affordance_points), bool) for h in hyps]
    boxes = [Box(center=np.array(c), extent=np.array(e)) for c, e in [
        ((0.40, 0.10, 0.06), (0.05, 0.08, 0.12)), ((0.60, -0.12, 0.08), (0.06, 0.06, 0.16)),
        ((0.45, -0.10, 0.04), (0.04, 0.10, 0.08)), ((0.62, 0.12, 0.05), (0.08, 0.05, 0.10))]]
    cands = view_candidates(centroid, cfg)
    T_cur = cands[0]

    def view_scoring():
        counts = count_visible_unverified(hyps, U, boxes, cands, K, shape, cfg)
        q = q_ver(counts, np.array([len(h.affordance_points) for h in hyps]), cfg.eps)
        return select_next_best_view(q, w, T_cur, cands, cfg)

    # the same rays, prepared in advance, cast against prebuilt scenes (Open3D only)
    scenes = [build_occlusion_scene(boxes, h) for h in hyps]
    rays = []
    for h in hyps:
        m, n = np.nonzero(in_frustum(h.affordance_points, cands, K, shape, cfg.near, cfg.far))
        eyes = cands[m, :3, 3]
        d = h.affordance_points[n] - eyes
        rays.append((eyes, d / np.linalg.norm(d, axis=1, keepdims=True)))
    n_rays = sum(len(o) for o, _ in rays)

    def cast_only():
        for s, (o, d) in zip(scenes, rays):
            s.hit_distance(o, d)

    view_scoring(), cast_only()                                     # warm-up
    (t_score, t_score_min), (t_cast, t_cast_min) = interleaved_times([view_scoring, cast_only], args.repeat)
    planner = ViewPlanner(cfg)
    dec = planner.plan(PlanContext(hypotheses=hyps, weights=w, frames=[_blank_frame(K, shape, T_cur)], boxes=boxes,
                                   target_centroid=centroid, checker=AllReachable(), t=0))
    j, scores = view_scoring()
    print(f"scene: K={len(hyps)} hypotheses x {len(hyps[0].affordance_points)} affordance points, "
          f"{len(boxes)} boxes, mesh {len(comp.mesh_faces)} faces, |V|={len(cands)}, image {args.width}x{args.height}")
    print(f"rays cast per step (in-frustum view-point pairs): {n_rays}")
    print(f"view scoring step (frustum + 3 scene builds + ray casts + q_ver/q̄/ΔH/c_move/argmax): "
          f"{1e3 * t_score:.2f} ms median, {1e3 * t_score_min:.2f} ms min of {args.repeat}")
    print(f"ray casting alone (same rays, prebuilt scenes): {1e3 * t_cast:.2f} ms median, "
          f"{1e3 * t_cast_min:.2f} ms min ({100 * t_cast / t_score:.0f}% of the step's median)")
    print("ViewPlanner.plan timings (one call): " +
          ", ".join(f"{k}={1e3 * v:.2f} ms" for k, v in dec.timings.items()))
    print(f"v* = candidate {j}: q_ver={np.round(scores['q_ver'][:, j], 3).tolist()}, "
          f"ΔH={scores['delta_H'][j]:.3f}, q̄={scores['q_bar'][j]:.3f}, c_move={scores['c_move'][j]:.3f}")


def _blank_frame(K, shape, T):
    """A frame with no valid depth (nothing verified yet)."""
    return Observation(rgb=np.zeros(shape + (3,), np.uint8), depth=np.full(shape, np.nan, np.float32), K=K,
                       T_base_cam=T)


if __name__ == "__main__":
    main()
