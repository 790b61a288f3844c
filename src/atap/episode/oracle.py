"""``oracle-nbv``: the upper bound of our grasp pipeline. EXPLICITLY ORACLE — reads simulator ground truth.

This is the only planner-side module that reads the simulated world's GT (the target's GT affordance
points, the GT meshes and poses of every object). It exists to bound what better views and a perfect
affordance could buy the shared grasp generator / ranking / execution; its results are not a method
a robot could run.

Views: among ATAP's feasible candidates V_t (same generator, feasibility checks and visited-view
removal), v* maximises the number of GT affordance points that become visible (``sim.gt_visibility``
test: inside the image, segment camera → point unoccluded by the GT meshes within VIS_TOL) and were
not visible in any acquired frame; ties go to the lower ATAP motion cost c_move.
Stop: when ≥ ``seen_fraction`` (default 80 %) of the GT affordance points have been visible in some
acquired frame ("oracle_seen"), when no feasible view reveals a new point ("no_gain"), when no view
is feasible, or at t ≥ T ("budget"). Grasp: ranked with A_ver = all GT affordance points at the
target's current pose (source "oracle-gt").
"""

from __future__ import annotations

import time

import numpy as np

from atap.episode.config import OracleConfig
from atap.geometry.raycast import RayScene
from atap.planning.baselines import BaselinePlanDecision, open_step, stop_at_budget_or_sample_views
from atap.planning.config import PlannerConfig
from atap.planning.nbv import motion_cost
from atap.planning.policy import GraspAffordance, PlanContext, ViewPolicy
from atap.sim.gt_visibility import full_scene, visible_points

REASON_ORACLE_SEEN = "oracle_seen"
REASON_NO_GAIN = "no_gain"
SOURCE_ORACLE = "oracle-gt"


def gt_visible_from(world, target_id: int, T_base_cams, scene: RayScene | None = None) -> np.ndarray:
    """(M, N) bool: GT affordance point n of the target visible from camera m (full scene). ORACLE."""
    pts = world.affordance_points_world(target_id)
    scene = full_scene(world) if scene is None else scene
    K, shape = world.K, (world.cfg.height, world.cfg.width)
    T = np.asarray(T_base_cams, float).reshape(-1, 4, 4)
    return np.array([visible_points(pts, scene, Tm, K, shape) for Tm in T]).reshape(len(T), len(pts))


class OracleViewPlanner(ViewPolicy):
    """``oracle-nbv``: views by newly visible GT affordance, grasp ranked with the GT affordance (ORACLE)."""

    method_id = "oracle-nbv"

    def __init__(self, world, target_id: int, cfg: PlannerConfig | None = None,
                 oracle: OracleConfig | None = None) -> None:
        self.world = world
        self.target_id = int(target_id)
        self.cfg = PlannerConfig() if cfg is None else cfg
        self.oracle = OracleConfig() if oracle is None else oracle

    def plan(self, ctx: PlanContext) -> BaselinePlanDecision:
        cfg, frames = self.cfg, ctx.frames
        t0 = time.perf_counter()
        dec = open_step(ctx, cfg, self.method_id)
        timings = dec.timings
        scene = full_scene(self.world)
        gt = self.world.affordance_points_world(self.target_id)
        seen = gt_visible_from(self.world, self.target_id, [f.T_base_cam for f in frames], scene).any(axis=0)
        frac = float(seen.mean()) if len(gt) else 0.0
        timings["verification"] = time.perf_counter() - t0
        dec.grasp_affordance = GraspAffordance(gt, SOURCE_ORACLE, f"oracle: grasp ranked with the {len(gt)} GT "
                                                                  f"affordance points ({frac:.0%} seen)")
        if frac >= self.oracle.seen_fraction:
            dec.terminate, dec.reason = True, REASON_ORACLE_SEEN
            return dec
        if stop_at_budget_or_sample_views(dec, ctx, cfg):
            return dec
        cands, feas = dec.candidates, dec.feasible
        t0 = time.perf_counter()
        T_feas = cands[feas]
        vis = gt_visible_from(self.world, self.target_id, T_feas, scene)
        n_new = (vis & ~seen[None, :]).sum(axis=1)
        c = motion_cost(np.asarray(frames[-1].T_base_cam, float), T_feas, cfg).reshape(-1)
        j = int(np.lexsort((c, -n_new))[0])            # most new points, then least motion
        timings["view_scoring"] = time.perf_counter() - t0
        dec.scores = {"new_visible": n_new.astype(float), "new_fraction": n_new / max(len(gt), 1),
                      "seen_fraction": np.full(len(feas), frac), "c_move": c,
                      "total": n_new / max(len(gt), 1), "candidate_index": feas}
        if int(n_new[j]) == 0:
            dec.terminate, dec.reason = True, REASON_NO_GAIN
            dec.message = "oracle: no feasible view reveals a GT affordance point not seen yet"
            return dec
        dec.next_index, dec.next_view = int(feas[j]), cands[feas[j]].copy()
        return dec
