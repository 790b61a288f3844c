"""GT grasps on the affordance that the simulated Panda can execute (GT meshes; evaluation / oracle
only): the scene sampler's solvability check and the oracle's grasps.

:func:`gt_affordance_grasps` plans with atap.grasping's antipodal generator (imported inside it), a known
exception to the layer rule that sim imports no grasping; it is kept to this one module.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from atap.geometry.transforms import apply, invert
from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP
from atap.sim.grasp_exec import GraspExecConfig, check_grasp_motion
from atap.sim.world import World


def _surface_points(world: World, body: int, n: int, seed: int) -> np.ndarray:
    mesh = world.model(body).mesh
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


#: Finger width (m) of the hand model behind the GT grasp proposals: the sim Panda finger's extent
#: across the pad over its last 1.5 cm (1.8–2.1 cm), where it enters a loop. The default planning
#: model (atap.grasping.gripper.PANDA_HAND) is wider (2.4 cm, the finger's base) plus 2 mm padding:
#: conservative for noisy clouds, but it can never put a finger through a scissors loop.
GT_FINGER_WIDTH = 0.020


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
        pts = world.client.getClosestPoints(panda.body, target_id, 0.0)
        return all(pt[8] >= -0.001 for pt in pts)
    finally:
        panda.restore(saved)


def gt_affordance_grasps(world: World, target_id: int, seed: int = 0, max_checked: int = 25,
                         max_feasible: int | None = None, exec_cfg: GraspExecConfig | None = None) -> list:
    """Grasps on the GT affordance that the simulated Panda can execute (GT meshes; evaluation /
    oracle only — the scene sampler's solvability check).

    Proposals: antipodal grasps (:class:`~atap.grasping.antipodal.AntipodalGraspGenerator`, default
    config but no collision padding and the finger width GT_FINGER_WIDTH) on GT surface samples of
    the target; the samples within 4 cm of the GT affordance are its target cloud, the rest of the
    target, the other objects and the table its collision cloud. Kept: both contacts on the GT
    affordance (within 4 mm of a GT affordance point), the centre within 1.5 cm of it. Verified in
    the simulator with execute_grasp's settings (``exec_cfg``, GraspExecConfig defaults when None): at
    the grasp pose, with
    the fingers opened as execution opens them (planned width + open_margin), the hand is reachable
    and clear of everything (see :func:`_grasp_pose_clear`), and
    :func:`~atap.sim.grasp_exec.check_grasp_motion` finds the pre-grasp, approach and lift paths.
    Up to ``max_checked`` proposals (best quality first, near-duplicates skipped) are verified;
    stops after ``max_feasible`` feasible ones (None: all checked). Returns the feasible
    GraspCandidates.
    """
    from dataclasses import replace

    from atap.grasping.antipodal import AntipodalGraspGenerator
    from atap.grasping.config import AntipodalConfig
    from atap.grasping.gripper import PANDA_HAND

    exec_cfg = exec_cfg or GraspExecConfig()
    target = _surface_points(world, target_id, 4000, seed)
    aff_pts = world.affordance_points_world(target_id)
    aff = cKDTree(aff_pts)
    near = aff.query(target)[0] <= 0.04
    if near.sum() < 30:
        return []
    others = [b for b in world.object_ids if b != target_id]
    scene = [target[~near]] + [_surface_points(world, b, 1500, seed) for b in others]
    c = aff_pts.mean(axis=0)
    gx, gy = np.meshgrid(np.linspace(-0.2, 0.2, 41), np.linspace(-0.2, 0.2, 41))
    scene.append(np.stack([gx.ravel() + c[0], gy.ravel() + c[1], np.zeros(gx.size)], axis=1))
    generator = AntipodalGraspGenerator(AntipodalConfig(collision_padding=0.0),
                                        hand=replace(PANDA_HAND, finger_width=GT_FINGER_WIDTH))
    grasps = generator.generate(target[near], np.concatenate(scene), np.random.default_rng(seed))
    on_aff = [g for g in grasps if g.contacts is not None and aff.query(g.center)[0] <= 0.015
              and np.all(aff.query(g.contacts)[0] <= 0.004)]
    feasible = []
    for g in _diverse(on_aff)[:max_checked]:
        opening = min(g.width + exec_cfg.open_margin, PANDA_MAX_OPENING)
        if not _grasp_pose_clear(world, target_id, g.T_base_grasp @ invert(T_HAND_GRASP), opening):
            continue
        if check_grasp_motion(world, g.T_base_grasp, g.width, exec_cfg).ok:
            feasible.append(g)
            if max_feasible is not None and len(feasible) >= max_feasible:
                break
    return feasible
