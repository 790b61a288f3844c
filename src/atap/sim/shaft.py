"""The shaft of the ``"shaft"`` occlusion mode (:mod:`atap.sim.scenes`): the narrowest well around a grasp.

The layout is built around a grasp the hand can really make. The sampler first plans the GT affordance
grasps on the target alone (:func:`~atap.sim.gt_grasps.gt_affordance_grasps`, the simulator's own
planner) and takes the most vertical of the feasible ones (:func:`pick_grasp`). Four fixed boards, as tall
as the ``"bin"`` mode's, then close around the *corridor* this grasp's hand sweeps: the Panda's finger and
palm boxes (:class:`~atap.sim.gt_antipodal.GTGraspParams`) from the pre-grasp down to the grasp and up
through the lift (:func:`hand_corridor`), plus a drawn margin, on the corridor's principal axes. So the
well is as narrow as the open hand allows (about 20 cm across the fingers' travel, 6 cm across the palm).
Two things keep the grasp executable, and both open the well:

* where a board would cross the rest of the target (a knife's blade, a mug's body) or its support rail,
  it leaves a slot that wide plus ``SLOT_MARGIN``, so the target lifts out;
* a board over which the arm or hand passes, along the grasp's planned approach and lift, is cut down
  to ``ARM_CLEARANCE`` below it (:func:`board_top`, PyBullet closest points): the wrist is wider than
  the palm.

The solvability check then executes a GT grasp, as for every scene. Every dimension comes from the
hand's geometry and the bin height, none from any method's results. The well is the tightest occluder
a top grasp allows: what a camera sees down it is what the hand needs to get in. Measured v_aff:
``docs/results/shaft_layout``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from atap.geometry.transforms import apply
from atap.robot import PANDA_MAX_OPENING
from atap.sim.clutter import box_model
from atap.sim.grasp_exec import grasp_motion_joints
from atap.sim.gt_antipodal import GT_PARAMS, GTGrasp, GTGraspParams
from atap.sim.walls import bin_boards, board_outline, target_frame

SLOT_MARGIN = 0.015   #: a slot is this much (m) wider, each side, than what passes through it
ARM_CLEARANCE = 0.005  #: a board keeps this far (m) from the arm and hand along the grasp motion
MIN_BOARD = 0.03      #: a board lower than this (m) is left out


def hand_corridor(grasp: GTGrasp, opening: float, top_z: float, pregrasp_offset: float,
                  params: GTGraspParams = GT_PARAMS, step: float = 0.005) -> np.ndarray:
    """(N, 3) world points filling the finger and palm boxes of ``grasp`` (fingers opened to ``opening``)
    swept back along its approach from the grasp to ``pregrasp_offset`` behind it and on until every
    point is above ``top_z``, and straight up from the grasp (the lift) to ``top_z``; only the points at
    or below ``top_z`` are returned."""
    g = params
    fx, L, tip, th = g.finger_width / 2, g.finger_length, g.tip_extension, g.finger_thickness
    px, py, pz = g.palm_extent[0] / 2, g.palm_extent[1] / 2, g.palm_extent[2]
    w = opening / 2
    boxes = []
    for x0, x1, y0, y1, z0, z1 in ((-fx, fx, w, w + th, -L, tip), (-fx, fx, -w - th, -w, -L, tip),
                                   (-px, px, -py, py, -L - pz, -L)):
        u, v, s = np.meshgrid(np.linspace(x0, x1, 5), np.linspace(y0, y1, 5), np.linspace(z0, z1, 5),
                              indexing="ij")
        boxes.append(np.stack([u, v, s], -1).reshape(-1, 3))
    local = np.concatenate(boxes)                                   # (K, 3) grasp frame
    T = grasp.T_base_grasp
    pts = apply(T, local)
    a = T[:3, 2]
    rise = max(-float(a[2]), 1e-3)                                  # height gained per metre swept back
    reach = max(pregrasp_offset, (top_z - float(pts[:, 2].min())) / rise)
    lift = max(0.0, top_z - float(pts[:, 2].min()))
    sweep = np.concatenate([pts - d * a for d in np.arange(0.0, reach + step, step)]
                           + [pts + [0.0, 0.0, d] for d in np.arange(0.0, lift + step, step)])
    return sweep[sweep[:, 2] <= top_z]


def pick_grasp(grasps: list[GTGrasp]) -> GTGrasp | None:
    """The most vertical (approach closest to straight down) of the feasible GT grasps, or None."""
    return min(grasps, key=lambda g: float(g.approach[2])) if grasps else None


def board_top(world, ext: np.ndarray, T: np.ndarray, joints: np.ndarray, height: float, every: int = 2,
              tol: float = 0.005) -> float:
    """Highest top (m, at most ``height``, within ``tol``) of a board (footprint ``ext[:2]``, pose T (4, 4) on
    the table) that keeps ``ARM_CLEARANCE`` from every Panda link at every ``every``-th of the joint waypoints
    (N, 7) (PyBullet closest points against a box shape); 0 when even a low board would not. The joint state
    is restored."""
    client, panda = world.client, world.panda
    quat = Rotation.from_matrix(T[:3, :3]).as_quat()
    saved = panda.snapshot()

    def clear(top: float) -> bool:
        shape = client.createCollisionShape(client.GEOM_BOX, halfExtents=[ext[0] / 2, ext[1] / 2, top / 2])
        pos = T[:3, 3] + [0.0, 0.0, top / 2]
        for q in joints[::every]:
            panda.reset_arm(q)
            if client.getClosestPoints(panda.body, -1, ARM_CLEARANCE, collisionShapeB=shape,
                                       collisionShapePositionB=pos, collisionShapeOrientationB=quat):
                return False
        return True
    try:
        if clear(height):
            return height
        lo, hi = 0.0, height
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if clear(mid) else (lo, mid)
        return lo
    finally:
        panda.restore(saved)


def _slotted(ext: np.ndarray, T: np.ndarray, crossing: np.ndarray, margin: float
             ) -> list[tuple[np.ndarray, np.ndarray]]:
    """A board (extent (3,), pose (4, 4)) split where points (N, 2, world xy) pass through it: the slot spans
    their extent along the board's length plus ``margin`` each side; pieces shorter than 1 cm are left out."""
    k = int(np.argmax(ext[:2]))                                    # the board's length axis (x or y)
    local = (crossing - T[:2, 3]) @ T[:2, :2]
    inside = (np.abs(local[:, 1 - k]) <= ext[1 - k] / 2 + margin) & (np.abs(local[:, k]) <= ext[k] / 2 + margin)
    if not inside.any():
        return [(ext, T)]
    half = ext[k] / 2
    lo, hi = float(local[inside, k].min()) - margin, float(local[inside, k].max()) + margin
    pieces = []
    for a, b in ((-half, min(lo, half)), (max(hi, -half), half)):
        if b - a >= 0.01:
            e, Tp = ext.copy(), T.copy()
            e[k] = b - a
            Tp[:3, 3] = T[:3, 3] + T[:3, k] * (a + b) / 2
            pieces.append((e, Tp))
    return pieces


def place_shaft(world, target_id: int, support_id: int | None, grasp: GTGrasp, rng: np.random.Generator, placer,
                cfg, exec_cfg) -> list[int] | None:
    """The shaft's boards (fixed) around ``grasp``'s corridor and the affordance, height and margin drawn from
    ``cfg``'s ``shaft_*`` ranges, or None when the grasp's motion cannot be planned or a board would leave the
    table or overlap what ``placer`` holds.

    Where a board would cross the target or its support rail it leaves a slot as wide as they are there plus
    ``SLOT_MARGIN``, so the grasped target lifts out (execution lifts it straight up). A board over which the
    arm passes along the grasp's planned approach and lift stops ``ARM_CLEARANCE`` below it
    (:func:`board_top`; exec_cfg: :class:`~atap.sim.grasp_exec.GraspExecConfig`)."""
    joints = grasp_motion_joints(world, grasp.T_base_grasp, grasp.width, exec_cfg)
    if joints is None:
        return None
    h = float(rng.uniform(*cfg.shaft_height))
    opening = min(grasp.width + exec_cfg.open_margin, PANDA_MAX_OPENING)
    corridor = hand_corridor(grasp, opening, h, exec_cfg.pregrasp_offset)
    aff = world.affordance_points_world(target_id)
    centre, axes, half = target_frame(np.vstack([corridor[:, :2], aff[:, :2]]))
    inner = half + float(rng.uniform(*cfg.shaft_margin))
    crossed = [b for b in (target_id, support_id) if b is not None]
    below = np.vstack([apply(world.object_pose(b), world.model(b).mesh.vertices)[:, :2] for b in crossed])
    out: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for ext, T in bin_boards(centre, axes, inner, h, cfg.shaft_wall_thickness):
        for ext_p, T_p in _slotted(ext, T, below, SLOT_MARGIN):
            top = board_top(world, ext_p, T_p, joints, h)
            if top < MIN_BOARD:
                continue
            ext_p = np.r_[ext_p[:2], top]
            pts = board_outline(ext_p, T_p)
            if not all(placer.free(p, 0.005, margin=0.01) for p in pts):
                return None
            out.append((ext_p, T_p, pts))
    if not out:
        return None
    grey = float(rng.uniform(0.35, 0.8))
    rgba = tuple(float(c) for c in np.r_[np.clip(grey + rng.uniform(-0.08, 0.08, 3), 0, 1), 1.0])
    ids = []
    for ext, T, pts in out:
        placer.add_footprint(pts)
        ids.append(world.add_object(box_model("shaft_board", ext, rgba, category="box"), T, fixed=True))
    return ids
