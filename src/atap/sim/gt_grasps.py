"""GT grasps on the affordance that the simulated Panda can execute (GT meshes; evaluation / oracle
only): the scene sampler's solvability check and the ``gt-grasp`` bound.

The proposals are the simulator's own (:mod:`atap.sim.gt_antipodal`, exact antipodal pairs on the GT
collision pieces); nothing of the method's grasp code (atap.grasping) is used, so tuning the method
cannot change which scenes exist.
"""

from __future__ import annotations

import numpy as np
import trimesh

from atap.geometry.transforms import apply, invert
from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP
from atap.sim.grasp_exec import GraspExecConfig, check_grasp_motion, execute_grasp
from atap.sim.gt_antipodal import GTGrasp, antipodal_pairs, below_table, grasp_poses, hand_collides, quality
from atap.sim.arm_world import ArmWorld as World


def _surface_points(world: World, body: int, n: int, seed: int) -> np.ndarray:
    """(n, 3) world samples on the body's convex collision pieces (what the physics touches: a
    ring's pieces are chords that reach into its hole)."""
    mesh = trimesh.util.concatenate([c for part in world.model(body).parts for c in part.collision])
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return apply(world.object_pose(body), np.asarray(pts))


def _diverse(grasps: list, min_dist: float = 0.008, min_angle_deg: float = 25.0) -> list:
    """Grasps in the given (quality) order, skipping near-duplicates of an earlier one (centre closer
    than min_dist and approach within min_angle_deg)."""
    out, cos_lim = [], np.cos(np.deg2rad(min_angle_deg))
    for g in grasps:
        if all(np.linalg.norm(g.center - h.center) >= min_dist or float(g.approach @ h.approach) < cos_lim
               for h in out):
            out.append(g)
    return out


def _grasp_pose_clear(world: World, target_id: int, T_hand: np.ndarray, opening: float) -> bool:
    """IK at the hand pose with the fingers opened to ``opening``: no arm / hand link within the
    world's arm clearance of the table or another object, and no link penetrating the target by more
    than 1 mm (the fingers may pass close to it, e.g. through a loop). Joint state is restored."""
    res = world.solve_hand_pose(T_hand, finger_width=opening, exclude=(target_id,), pos_tol=0.004,
                                ang_tol_deg=2.0)
    if not res.ok:
        return False
    panda = world.panda
    saved = panda.snapshot()
    try:
        panda.reset_fingers(opening)
        panda.reset_arm(np.array(res.joints))
        return world.robot_penetration(target_id) <= 0.001
    finally:
        panda.restore(saved)


def _proposals(world: World, target_id: int, seed: int, exec_cfg: GraspExecConfig, max_candidates: int = 2000
               ) -> list[GTGrasp]:
    """Antipodal GT proposals that pass the hand pre-filter, best quality first, near-duplicates
    skipped (world frame): the ``max_candidates`` best poses are pre-filtered, in blocks, until 40
    diverse ones passed."""
    model = world.model(target_id)
    T_obj = world.object_pose(target_id)
    aff_world = world.affordance_points_world(target_id)
    p1, p2, q_cone = antipodal_pairs(model, apply(invert(T_obj), aff_world), exec_cfg.open_margin, seed)
    if len(p1) == 0:
        return []
    p1, p2 = apply(T_obj, p1), apply(T_obj, p2)
    T, pair = grasp_poses(p1, p2)
    width = np.linalg.norm(p2 - p1, axis=1)[pair]
    q = quality(T, q_cone[pair], aff_world.mean(axis=0))
    order = np.argsort(-q, kind="stable")[:max_candidates]
    obstacles = _obstacle_points(world, target_id, aff_world.mean(axis=0), seed)
    opening = np.minimum(width + exec_cfg.open_margin, PANDA_MAX_OPENING)
    order = order[~below_table(T[order], opening[order])]
    out: list[GTGrasp] = []
    for chunk in np.array_split(order, max(1, len(order) // 256)):
        free = ~hand_collides(T[chunk], opening[chunk], obstacles, exec_cfg.pregrasp_offset)
        out = _diverse(out + [GTGrasp(T[i], float(width[i]), np.stack([p1[pair[i]], p2[pair[i]]]), float(q[i]))
                              for i in chunk[free]])
        if len(out) >= 40:
            break
    return out


def _obstacle_points(world: World, target_id: int, centre: np.ndarray, seed: int, radius: float = 0.3
                     ) -> np.ndarray:
    """(N, 3) GT surface samples: the target's, dense, then the other bodies' within ``radius`` of
    ``centre``, one per 4 mm voxel."""
    target = _surface_points(world, target_id, 4000, seed)
    others = [_surface_points(world, b, 1500, seed) for b in world.object_ids if b != target_id]
    others = np.concatenate(others) if others else np.zeros((0, 3))
    others = others[np.all(np.abs(others - centre) <= radius, axis=1)]
    _, first = np.unique(np.floor(others / 0.004).astype(np.int64), axis=0, return_index=True)
    return np.concatenate([target, others[np.sort(first)]])


def gt_affordance_grasps(world: World, target_id: int, seed: int = 0, max_checked: int = 25,
                         max_feasible: int | None = None, exec_cfg: GraspExecConfig | None = None) -> list[GTGrasp]:
    """Grasps on the GT affordance that the simulated Panda can execute (GT meshes; evaluation /
    oracle only).

    Proposals: :mod:`atap.sim.gt_antipodal` (antipodal pairs on the GT collision pieces, both
    contacts on the GT affordance, hand boxes clear of every GT surface sample), best quality first,
    near-duplicates skipped. Up to ``max_checked`` are verified in the simulator with execute_grasp's
    settings (``exec_cfg``, GraspExecConfig defaults when None): at the grasp pose, with the fingers
    opened as execution opens them, the hand is reachable and clear of everything
    (:func:`_grasp_pose_clear`), and :func:`~atap.sim.grasp_exec.check_grasp_motion` finds the
    pre-grasp, approach and lift paths. Stops after ``max_feasible`` feasible ones (None: all
    checked). Returns the feasible :class:`~atap.sim.gt_antipodal.GTGrasp`.
    """
    exec_cfg = exec_cfg or GraspExecConfig()
    feasible = []
    for g in _proposals(world, target_id, seed, exec_cfg)[:max_checked]:
        opening = min(g.width + exec_cfg.open_margin, PANDA_MAX_OPENING)
        if not _grasp_pose_clear(world, target_id, g.T_base_grasp @ invert(T_HAND_GRASP), opening):
            continue
        if check_grasp_motion(world, g.T_base_grasp, g.width, exec_cfg).ok:
            feasible.append(g)
            if max_feasible is not None and len(feasible) >= max_feasible:
                break
    return feasible


def executed_gt_grasp(world: World, target_id: int, seed: int, max_checked: int, exec_cfg: GraspExecConfig,
                      candidates: int = 1, trials: int = 1) -> tuple[GTGrasp | None, dict]:
    """The first of up to ``candidates`` feasible GT grasps (:func:`gt_affordance_grasps`, best first)
    whose ``trials`` executions all give GS and FGS, each execution from the current state, which is
    restored afterwards. Returns (that grasp, its last outcome as a dict), or (None, the first failed
    outcome; empty when no grasp was feasible).

    Several trials catch grasps on a knife edge of the physics: PyBullet's restoreState does not
    restore the contact caches, so executions from one state differ slightly, as episodes do."""
    grasps = gt_affordance_grasps(world, target_id, seed, max_checked=max_checked, max_feasible=candidates,
                                  exec_cfg=exec_cfg)
    first_failure: dict = {}
    state = world.save_state()
    for g in grasps:
        for _ in range(trials):
            try:
                outcome = execute_grasp(world, g.T_base_grasp, g.width, target_id, cfg=exec_cfg)
            finally:
                world.restore_state(state)
            if not outcome.fgs:
                first_failure = first_failure or outcome.to_dict()
                break
        else:
            return g, outcome.to_dict()
    return None, first_failure
