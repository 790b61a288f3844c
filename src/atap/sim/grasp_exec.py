"""Physically simulated grasp execution and the paper's GS / FGS metrics (Sec. V.A).

GS (grasp success): the target is lifted and held for ``hold_time`` (3 s): at the end its z has
risen by at least ``gs_min_lift`` and both fingers still touch it.
FGS (functional grasp success): GS and every finger–target contact point lies within
``fgs_tol`` (1.5 cm) of the ground-truth affordance surface at the target's current pose.

Sequence: IK for the pre-grasp (``pregrasp_offset`` back along the approach axis) and for a
straight approach path → teleport to the pre-grasp with the fingers open to
min(width + open_margin, 0.08) → simulated approach under joint position control (hard contact
or stalling = "collision") → force-controlled closing ("missed" when nothing is between the
fingers) → lift → hold ("slip" when the target is dropped).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.geometry.transforms import apply, invert, make_T
from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP
from atap.sim.panda import HAND_LINK

#: ``affordance`` argument: world points (M, 3) at the call-time pose, a callable
#: T_world_obj (4, 4) -> world points (M, 3), or None for the world's GT model.
AffordanceSpec = np.ndarray | Callable[[np.ndarray], np.ndarray] | None


@dataclass(frozen=True)
class GraspExecConfig(DictConfig):
    """Parameters of :func:`execute_grasp` (times in simulated seconds)."""

    pregrasp_offset: float = 0.10
    """Pre-grasp distance back along the approach axis (m)."""
    open_margin: float = 0.02
    """Extra opening beyond the planned width (m); the opening is capped at 0.08 m."""
    approach_speed: float = 0.08
    """Approach speed along the approach axis (m/s)."""
    path_step: float = 0.01
    """Spacing of the IK waypoints of the approach and lift paths (m)."""
    ik_pos_tol: float = 0.002
    """Max hand position error (m) of each IK waypoint."""
    ik_ang_tol_deg: float = 1.0
    """Max hand orientation error (deg) of each IK waypoint."""
    contact_force_limit: float = 30.0
    """A robot contact with the table or any object above this normal force (N) during the
    approach is a collision."""
    stall_tol: float = 0.01
    """The approach stalls (collision) when the hand ends farther than this (m) from the grasp pose."""
    grasp_force: float = 40.0
    """Closing force per finger (N)."""
    close_time: float = 0.6
    """Time allowed for the fingers to close (s)."""
    lift_height: float = 0.15
    """Lift distance along world +z (m)."""
    lift_speed: float = 0.15
    """Lift speed (m/s)."""
    hold_time: float = 3.0
    """Hold duration after the lift (s); the paper's 3 s."""
    gs_min_lift: float = 0.05
    """Minimum rise of the target's z (m) at the end of the hold for GS."""
    fgs_tol: float = 0.015
    """Max distance (m) of every finger contact point to the GT affordance for FGS (paper: 1.5 cm)."""
    min_closed_width: float = 0.002
    """Fingers closing to less than this opening (m) have grasped nothing."""
    try_flipped: bool = True
    """When the grasp's pre-grasp, approach or lift path is infeasible (IK or arm collision), use its
    twin rotated 180° about the approach axis (the same grasp for a symmetric parallel-jaw gripper)."""

    def __post_init__(self):
        for name in ("pregrasp_offset", "approach_speed", "path_step", "grasp_force", "close_time",
                     "lift_height", "lift_speed", "fgs_tol"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"GraspExecConfig.{name}={getattr(self, name)!r} must be > 0")
        if self.hold_time < 0 or self.open_margin < 0:
            raise ConfigError("GraspExecConfig.hold_time and open_margin must be >= 0")


@dataclass(frozen=True)
class GraspOutcome:
    """Result of one executed grasp.

    reason: "ok" (GS and FGS), "off_affordance" (GS, not FGS), or the failure "ik", "collision",
        "missed", "slip".
    contact_points: (K, 3) finger–target contact points on the target at the end (world frame).
    contact_distances: (K,) their distances to the GT affordance (m); empty when no contact.
    lift_height: rise of the target's z (m) at the end, relative to the start.
    finger_width: finger opening (m) after closing (NaN when not reached).
    max_contact_force: largest robot contact normal force (N) seen during the approach.
    """

    gs: bool
    fgs: bool
    reason: str
    contact_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    contact_distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lift_height: float = 0.0
    finger_width: float = float("nan")
    max_contact_force: float = 0.0
    detail: str = ""

    def to_dict(self) -> dict:
        """JSON-able summary."""
        d = self.contact_distances
        return {"gs": self.gs, "fgs": self.fgs, "reason": self.reason, "lift_height": self.lift_height,
                "finger_width": self.finger_width, "max_contact_force": self.max_contact_force,
                "n_contacts": int(len(d)), "max_contact_distance": float(d.max()) if len(d) else None,
                "detail": self.detail}


def pregrasp_pose(T_base_grasp: np.ndarray, offset: float) -> np.ndarray:
    """(4, 4) grasp frame moved back by ``offset`` along its approach axis (-z)."""
    return T_base_grasp @ make_T(t=np.array([0.0, 0.0, -offset]))


def hand_pose_for_grasp(T_base_grasp: np.ndarray) -> np.ndarray:
    """(4, 4) T_base_hand that puts the grasp frame (fingertip centre) at T_base_grasp."""
    return T_base_grasp @ invert(T_HAND_GRASP)


def execute_grasp(world, T_base_grasp: np.ndarray, width: float, target_id: int,
                  affordance_points_world: AffordanceSpec = None,
                  cfg: GraspExecConfig = GraspExecConfig()) -> GraspOutcome:
    """Execute a parallel-jaw grasp on body ``target_id`` in ``world`` (an :class:`atap.sim.arm_world.ArmWorld` of any backend).

    T_base_grasp: (4, 4) grasp pose (atap.robot convention). width: planned opening (m).
    affordance_points_world: GT affordance as (M, 3) world points at the target's pose now, a
    callable T_world_obj (4, 4) -> (M, 3), or None to use the model's affordance mesh (or its
    affordance_points). Points should be dense (<= 5 mm spacing): distances are to the nearest one.
    Deterministic for the same world state and inputs; the world is left in its final state.
    """
    from atap.sim.arm_world import check_transform

    T_base_grasp = check_transform(T_base_grasp, "T_base_grasp")
    if not (np.isfinite(width) and width >= 0):
        raise ConfigError(f"grasp width={width!r} must be a finite opening >= 0 (m)")
    world.model(target_id)  # raises ConfigError for unknown bodies
    opening = float(min(width + cfg.open_margin, PANDA_MAX_OPENING))
    T_obj_start = world.object_pose(target_id)
    affordance_dist = _affordance_distance_fn(world, target_id, T_obj_start, affordance_points_world)

    planned = _plan_motion(world, T_base_grasp, opening, cfg)
    if isinstance(planned, GraspOutcome):
        return planned
    T_base_grasp, path, lift = planned
    panda = world.panda
    panda.set_arm_q(path[0])
    panda.set_finger_width(opening)
    world.step(int(round(0.1 / world.cfg.time_step)))  # let the motors take hold

    max_force, link, body = _follow_path(world, path, cfg.pregrasp_offset / cfg.approach_speed,
                                         watch_forces=True, cfg=cfg)
    reach_err = float(np.linalg.norm(panda.link_pose(HAND_LINK)[:3, 3] - hand_pose_for_grasp(T_base_grasp)[:3, 3]))
    if max_force > cfg.contact_force_limit or reach_err > cfg.stall_tol:
        hit = world.labels.get(body, "nothing") + ("" if body != target_id else " (target)")
        return GraspOutcome(False, False, "collision", max_contact_force=max_force,
                            detail=f"approach: max contact force {max_force:.1f} N (robot link {link} vs "
                                   f"{hit}), hand error {reach_err:.4f} m")

    closed_width = _close_fingers(world, path[-1], cfg)
    if closed_width < cfg.min_closed_width or not _both_fingers_touch(world, target_id):
        return GraspOutcome(False, False, "missed", finger_width=closed_width, max_contact_force=max_force,
                            detail="fingers closed without holding the target between both pads")

    _follow_path(world, lift, cfg.lift_height / cfg.lift_speed, watch_forces=False, cfg=cfg, grip=True)
    _hold(world, lift[-1], cfg.hold_time, cfg)

    return _evaluate(world, target_id, T_obj_start, affordance_dist, closed_width, max_force, cfg)


# ---------------------------------------------------------------------- planning
def check_grasp_motion(world, T_base_grasp: np.ndarray, width: float, cfg: GraspExecConfig = GraspExecConfig()):
    """Kinematic check of what :func:`execute_grasp` will need, without moving anything: a
    collision-free reachable pre-grasp, a continuous IK approach path and a lift path (the 180°
    twin about the approach axis is tried too). Returns atap.robot.ReachResult."""
    from atap.robot import ReachResult

    planned = _plan_motion_still(world, T_base_grasp, width, cfg)
    return ReachResult(False, planned.reason) if isinstance(planned, GraspOutcome) else ReachResult(True, "ok")


def grasp_motion_joints(world, T_base_grasp: np.ndarray, width: float, cfg: GraspExecConfig = GraspExecConfig()
                        ) -> np.ndarray | None:
    """(N, 7) joint waypoints of the pre-grasp-to-grasp approach then the lift that :func:`execute_grasp`
    would follow for this grasp (its 180° twin when that is what it would use), or None when they cannot be
    planned; nothing moves."""
    planned = _plan_motion_still(world, T_base_grasp, width, cfg)
    return None if isinstance(planned, GraspOutcome) else np.concatenate([planned[1], planned[2]])


def _plan_motion_still(world, T_base_grasp: np.ndarray, width: float, cfg: GraspExecConfig):
    """:func:`_plan_motion` at the opening execution uses for ``width``, the joint state restored afterwards."""
    opening = float(min(width + cfg.open_margin, PANDA_MAX_OPENING))
    saved = world.panda.snapshot()
    try:
        return _plan_motion(world, T_base_grasp, opening, cfg)
    finally:
        world.panda.restore(saved)


def _plan_motion(world, T_base_grasp: np.ndarray, opening: float, cfg: GraspExecConfig):
    """(grasp pose, approach path (N, 7), lift path (M, 7)) for the grasp or, when its approach or
    lift cannot be planned and ``cfg.try_flipped``, for its 180° twin about the approach axis (the
    same grasp for a symmetric parallel-jaw hand); else the first failure as a GraspOutcome."""
    first = None
    for T in (T_base_grasp, T_base_grasp @ make_T(np.diag([-1.0, -1.0, 1.0])))[:2 if cfg.try_flipped else 1]:
        path = _approach_path(world, T, opening, cfg)
        lift = path if isinstance(path, GraspOutcome) else _lift_path(world, T, path[-1], cfg)
        if not isinstance(lift, GraspOutcome):
            return T, path, lift
        first = first or lift
    return first


def _approach_path(world, T_base_grasp: np.ndarray, opening: float, cfg: GraspExecConfig):
    """(N, 7) joint waypoints from the pre-grasp to the grasp, or a failed GraspOutcome."""
    T_pre_hand = hand_pose_for_grasp(pregrasp_pose(T_base_grasp, cfg.pregrasp_offset))
    res = world.solve_hand_pose(T_pre_hand, finger_width=opening, pos_tol=cfg.ik_pos_tol,
                                ang_tol_deg=cfg.ik_ang_tol_deg)
    if not res.ok:
        reason = "collision" if res.reason == "collision" else "ik"
        return GraspOutcome(False, False, reason, detail=f"pre-grasp unreachable: {res.reason}")
    n = max(2, int(np.ceil(cfg.pregrasp_offset / cfg.path_step)) + 1)
    offsets = np.linspace(cfg.pregrasp_offset, 0.0, n)
    poses = [hand_pose_for_grasp(pregrasp_pose(T_base_grasp, d)) for d in offsets]
    qs = _chain_ik(world, poses, np.array(res.joints), cfg)
    if qs is None:
        return GraspOutcome(False, False, "ik", detail="approach path has no continuous IK solution")
    return qs


def _lift_path(world, T_base_grasp: np.ndarray, q_grasp: np.ndarray, cfg: GraspExecConfig):
    """(N, 7) joint waypoints lifting the hand by lift_height along world +z, or a failed outcome."""
    n = max(2, int(np.ceil(cfg.lift_height / cfg.path_step)) + 1)
    T_hand = hand_pose_for_grasp(T_base_grasp)
    poses = [make_T(t=np.array([0.0, 0.0, h])) @ T_hand for h in np.linspace(0.0, cfg.lift_height, n)]
    qs = _chain_ik(world, poses, q_grasp, cfg)
    if qs is None:
        return GraspOutcome(False, False, "ik", detail="lift path has no IK solution")
    return qs


def _chain_ik(world, poses: list[np.ndarray], q0: np.ndarray, cfg: GraspExecConfig) -> np.ndarray | None:
    """(N, 7) IK of consecutive hand poses, each seeded with the previous solution; None on failure.

    The first row is q0 (its pose must be poses[0]). Joint jumps above 0.3 rad between waypoints
    count as failures (the solver switched branch).
    """
    qs = [np.asarray(q0, float)]
    tol_a = np.deg2rad(cfg.ik_ang_tol_deg)
    for T in poses[1:]:
        sol = world.panda.solve_ik(T, qs[-1][None])
        q = sol.q[0]
        if sol.pos_err[0] > cfg.ik_pos_tol or sol.ang_err[0] > tol_a or np.max(np.abs(q - qs[-1])) > 0.3:
            return None
        qs.append(q)
    return np.array(qs)


# ---------------------------------------------------------------------- simulation
def _interp(path: np.ndarray, s: float) -> np.ndarray:
    """Joint vector at fraction s ∈ [0, 1] along the piecewise-linear path (N, 7)."""
    x = s * (len(path) - 1)
    i = min(int(np.floor(x)), len(path) - 2)
    return path[i] + (x - i) * (path[i + 1] - path[i])


def _follow_path(world, path: np.ndarray, duration: float, watch_forces: bool, cfg: GraspExecConfig,
                 grip: bool = False) -> tuple[float, int, int]:
    """Track the joint path (N, 7) in ``duration`` s (+0.25 s settling) under position control.

    grip: keep squeezing with grasp_force. Returns (force N, robot link, body) of the strongest
    robot contact with the table or any object while the path was followed (zeros when not watched).
    """
    panda, dt = world.panda, world.cfg.time_step
    steps = max(1, int(np.ceil(duration / dt)))
    others = [world.table_id] + world.object_ids
    worst = (0.0, -1, -1)
    for k in range(steps + int(round(0.25 / dt))):
        panda.command_arm(_interp(path, min(1.0, (k + 1) / steps)))
        if grip:
            panda.command_fingers(None, force=cfg.grasp_force)
        world.step()
        if watch_forces:
            worst = max(worst, world.robot_contact_force(others))
    return worst


def _close_fingers(world, q_hold: np.ndarray, cfg: GraspExecConfig) -> float:
    """Close both fingers with grasp_force while the arm holds q_hold; returns the final opening (m)."""
    panda, dt = world.panda, world.cfg.time_step
    for _ in range(int(np.ceil(cfg.close_time / dt))):
        panda.command_arm(q_hold)
        panda.command_fingers(None, force=cfg.grasp_force)
        world.step()
    return panda.finger_width()


def _hold(world, q_hold: np.ndarray, duration: float, cfg: GraspExecConfig) -> None:
    """Hold the arm at q_hold and keep squeezing for ``duration`` s."""
    panda, dt = world.panda, world.cfg.time_step
    for _ in range(int(np.ceil(duration / dt))):
        panda.command_arm(q_hold)
        panda.command_fingers(None, force=cfg.grasp_force)
        world.step()


# ---------------------------------------------------------------------- metrics
def _both_fingers_touch(world, target_id: int) -> bool:
    return all(len(p) > 0 for p in world.finger_contact_points(target_id))


def _affordance_distance_fn(world, target_id: int, T_obj_start: np.ndarray, spec: AffordanceSpec
                            ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Function (points_world (K, 3), T_world_obj_now (4, 4)) -> (K,) distance to the GT affordance (m)."""
    if spec is None:
        model = world.model(target_id)
        mesh = model.affordance_mesh
        if mesh is not None:
            return lambda p, T: _mesh_distance(mesh, apply(invert(T), p))
        if len(model.affordance_points) == 0:
            raise ConfigError(f"target {target_id} ({model.name}) has no GT affordance; pass affordance points")
        spec = apply(T_obj_start, model.affordance_points)
    if callable(spec):
        return lambda p, T: cKDTree(np.asarray(spec(T), float).reshape(-1, 3)).query(p)[0]
    pts_obj = apply(invert(T_obj_start), np.asarray(spec, float).reshape(-1, 3))
    if len(pts_obj) == 0:
        raise ConfigError("affordance_points_world is empty; pass (M, 3) points on the affordance surface")
    tree = cKDTree(pts_obj)
    return lambda p, T: tree.query(apply(invert(T), p))[0]


def _mesh_distance(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(K,) unsigned distance of points (K, 3) to the mesh surface."""
    if len(points) == 0:
        return np.zeros(0)
    _, dist, _ = trimesh.proximity.closest_point(mesh, points)
    return np.asarray(dist, float)


def _evaluate(world, target_id: int, T_obj_start: np.ndarray, affordance_dist, closed_width: float,
              max_force: float, cfg: GraspExecConfig) -> GraspOutcome:
    """GS / FGS from the state after the hold."""
    T_now = world.object_pose(target_id)
    lift = float(T_now[2, 3] - T_obj_start[2, 3])
    per_finger = world.finger_contact_points(target_id)
    pts = np.concatenate(per_finger, axis=0)
    dist = affordance_dist(pts, T_now) if len(pts) else np.zeros(0)
    gs = lift >= cfg.gs_min_lift and all(len(p) > 0 for p in per_finger)
    fgs = bool(gs and len(dist) > 0 and np.all(dist <= cfg.fgs_tol))
    reason = "ok" if fgs else ("off_affordance" if gs else "slip")
    return GraspOutcome(bool(gs), fgs, reason, contact_points=pts, contact_distances=np.asarray(dist, float),
                        lift_height=lift, finger_width=closed_width, max_contact_force=max_force,
                        detail=f"target rose {lift:.3f} m; {len(pts)} finger contacts")
