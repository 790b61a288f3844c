"""Robot models the sessions check reachability with: the simulated Panda with its true bodies
(:class:`SimRobot`, the oracle bounds' and ``feasibility="gt"``), and checkers that know only the
robot and what was perceived (recordings, real robots, every non-oracle benchmark method)."""

from __future__ import annotations

import numpy as np

from atap.errors import ConfigError
from atap.geometry.transforms import invert
from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, points_in_gripper
from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP, ReachResult
from atap.sim.grasp_exec import check_grasp_motion
from atap.sim.panda import FINGER_LINKS, HAND_LINK
from atap.sim.world import World, WorldConfig


class SimRobot:
    """The simulated Panda as the planner's ReachabilityChecker and GraspChecker."""

    name = "sim-panda"

    def __init__(self, world, grasp_exclude: tuple[int, ...] = (), open_margin: float = 0.01):
        """grasp_exclude: bodies the open hand may touch at the grasp pose (the object being grasped;
        a real stack would likewise drop the target's own points from its collision model).
        open_margin: the hand is tested open to width + this (m)."""
        self.world = world
        self.grasp_exclude = tuple(grasp_exclude)
        self.open_margin = open_margin

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return self.world.check_camera_pose(T_base_cam)

    def check_camera_poses(self, T_base_cams: np.ndarray) -> list[ReachResult]:
        return self.world.check_camera_poses(T_base_cams)

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        """IK + collision at the grasp (fingers open to width + ``open_margin``), then the same pre-grasp,
    approach-path and lift-path IK that execution needs (``check_grasp_motion``)."""
        T_hand = T_base_grasp @ invert(T_HAND_GRASP)
        opening = min(width + self.open_margin, PANDA_MAX_OPENING)
        res = self.world.solve_hand_pose(T_hand, finger_width=opening, exclude=self.grasp_exclude,
                                         pos_tol=0.005, ang_tol_deg=3.0)
        if not res.ok:
            return res
        return check_grasp_motion(self.world, T_base_grasp, width)



class PandaKinematicChecker:
    """Franka Panda on the table (atap.sim layout) with no scene objects: IK, pose accuracy,
    joint limits and self/table collisions for camera and grasp poses. Collisions with scene
    objects are NOT checked (nothing about them is known here); a real robot stack should pass
    its own checker that knows its environment."""

    name = "panda-kinematic"

    def __init__(self):

        self._world = World(WorldConfig())
        self._world.move_to_initial_view()
        self._robot = SimRobot(self._world)
        self._envelope: tuple[float, float] | None = None

    @property
    def T_hand_cam(self) -> np.ndarray:
        """(4, 4) the wrist camera's pose in the panda_hand frame."""
        return self._world.T_hand_cam

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return self._robot.check_camera_pose(T_base_cam)

    def check_camera_poses(self, T_base_cams: np.ndarray) -> list[ReachResult]:
        return self._robot.check_camera_poses(T_base_cams)

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        return self._robot.check_grasp_pose(T_base_grasp, width)

    def base_envelope(self, margin: float) -> tuple[float, float]:
        """(radius, top) in m: the vertical cylinder about the base axis that holds panda_link0 and
        panda_link1 at every joint-1 angle (the largest AABB half-width over a joint-1 sweep; the links
        are near-cylinders about the axis) grown by ``margin``. Swept once per checker."""
        if self._envelope is None:
            self._envelope = self._sweep_base()
        radius, top = self._envelope
        return radius + margin, top + margin

    def _sweep_base(self) -> tuple[float, float]:
        world, body = self._world, self._world.panda.body
        saved = world.panda.snapshot()
        radius, top = 0.0, 0.0
        try:
            for q1 in np.linspace(world.panda.lower[0], world.panda.upper[0], 9):
                q = world.panda.arm_q()
                q[0] = q1
                world.panda.reset_arm(q)
                for link in (-1, 0):
                    lo, hi = (np.array(v) for v in world.client.getAABB(body, link))
                    radius = max(radius, float(np.abs(np.concatenate([lo[:2], hi[:2]])).max()))
                    top = max(top, float(hi[2]))
        finally:
            world.panda.restore(saved)
        return radius, top

    def set_occupied_voxels(self, centres: np.ndarray, size: float, ignore_links=()) -> None:
        """Known occupied space for the arm checks (:meth:`atap.sim.world.World.set_occupied_voxels`)."""
        self._world.set_occupied_voxels(centres, size, ignore_links)

    def close(self) -> None:
        self._world.close()


class PerceivedSceneChecker:
    """Reachability from the robot model and the *perceived* scene only, as a real robot stack has it.

    Kinematics: the Panda URDF in an object-free PyBullet world (:class:`PandaKinematicChecker`: IK,
    pose accuracy, joint limits, self and table collisions, and for grasps the pre-grasp, approach and
    lift paths). Collisions: the hand boxes (:mod:`atap.grasping.gripper`, fingers opened to
    width + ``open_margin`` as the sim Panda check does, plus the ``approach_clearance`` sweep behind
    the palm: the travel from the pre-grasp, 0.10 m back along the approach as execution does it;
    plus a ``wrist_extent`` box behind that for the flange and last links) against the observed points
    the session hands over with :meth:`update_scene`. The arm links (panda_link1..7) are collided in
    PyBullet with those points voxelised into ``arm_voxel`` cubes (known occupied space, as an
    OctoMap in a MoveIt stack), at the camera poses, the grasp and the pre-grasp. The occluder boxes
    B_t are not used as occupied space: they are coarse hulls (a cake stand's box holds the mug under
    its plate).
    Target points between the fingers are expected; anything else in the hand is a collision. Nothing
    unobserved is known here, so physics still judges the executed grasp.
    """

    name = "perceived-scene"
    CHUNK_ELEMENTS = 400_000  #: largest (poses x points) block of the batched hand test

    def __init__(self, kinematic: PandaKinematicChecker | None = None, padding: float = 0.002,
                 approach_clearance: float = 0.10, open_margin: float = 0.01,
                 wrist_extent: tuple[float, float, float] = (0.10, 0.10, 0.12), arm_voxel: float = 0.005,
                 self_filter_margin: float = 0.02, hand: PandaHandGeometry = PANDA_HAND):
        self.kinematic = kinematic if kinematic is not None else PandaKinematicChecker()
        self.hand = hand
        self.padding, self.approach_clearance, self.open_margin = padding, approach_clearance, open_margin
        self.arm_voxel = arm_voxel
        self.base_envelope = self.kinematic.base_envelope(self_filter_margin)
        self.wrist_extent = tuple(wrist_extent)
        self._obstacles = np.zeros((0, 3))
        self._target = np.zeros((0, 3))

    def update_scene(self, target_points: np.ndarray, scene_points: np.ndarray, boxes=()) -> None:
        """Set the perceived scene: target points (N, 3) and other observed points (M, 3). Dropped: table
        points below 5 mm (the kinematic world has the table) and the robot's own base (self-filter:
        points inside :meth:`PandaKinematicChecker.base_envelope`, which the wrist camera sees when it
        looks back). boxes (B_t) are accepted, not used."""
        S = np.asarray(scene_points, float).reshape(-1, 3)
        radius, top = self.base_envelope
        on_robot = (np.linalg.norm(S[:, :2], axis=1) <= radius) & (S[:, 2] <= top)
        self._obstacles = S[(S[:, 2] > 0.005) & ~on_robot]
        self._target = np.asarray(target_points, float).reshape(-1, 3)
        self.set_arm_voxel(self.arm_voxel)

    def set_arm_voxel(self, size: float) -> None:
        """Voxelise the perceived scene (obstacles and target) into cubes of edge ``size`` (m) for the arm-link
        checks (the hand and fingers are checked against the points themselves)."""
        if not (isinstance(size, (int, float)) and 0 < size <= 0.1):
            raise ConfigError(f"arm voxel size {size!r}: must be a number in (0, 0.1] m (e.g. 0.005)")
        self.arm_voxel = size
        occupied = np.concatenate([self._obstacles, self._target])
        cells = np.unique(np.floor(occupied / size).astype(np.int64), axis=0)
        self.kinematic.set_occupied_voxels((cells + 0.5) * size, size, ignore_links=(HAND_LINK, *FINGER_LINKS))

    def _wrist_hits(self, T_base_grasps: np.ndarray, points: np.ndarray, approach_clearance: float) -> np.ndarray:
        """(G,) any point (M, 3) in the wrist box of each pose (G, 4, 4): ``wrist_extent`` (x, y, z) behind
        the palm, swept over the pre-grasp travel (the flange and the last links, which the hand boxes
        do not cover)."""
        if len(points) == 0:
            return np.zeros(len(T_base_grasps), bool)
        loc = np.matmul(points[None] - T_base_grasps[:, None, :3, 3], T_base_grasps[:, :3, :3])  # (G, M, 3)
        back = self.hand.palm_start + self.hand.palm_extent[2]
        wx, wy, wz = self.wrist_extent
        return np.any((np.abs(loc[..., 0]) <= wx / 2) & (np.abs(loc[..., 1]) <= wy / 2) & (loc[..., 2] <= -back)
                      & (loc[..., 2] >= -back - approach_clearance - wz), axis=1)

    def hand_hits(self, T_base_grasps: np.ndarray, width: float, approach_clearance: float) -> dict[str, np.ndarray]:
        """Which perceived points the hand opened to ``width`` + ``open_margin`` meets at each pose (G, 4, 4),
        over the ``approach_clearance`` sweep: (G,) bools "wrist" (any point in the wrist box), "obstacle" (an
        obstacle in or between the fingers, or in the palm) and "target" (a target point in the fingers or
        palm)."""
        opening = min(width + self.open_margin, PANDA_MAX_OPENING)
        G = len(T_base_grasps)
        out = {"wrist": self._wrist_hits(T_base_grasps, np.concatenate([self._obstacles, self._target]),
                                         approach_clearance),
               "obstacle": np.zeros(G, bool), "target": np.zeros(G, bool)}
        if len(self._obstacles):
            m = points_in_gripper(self._obstacles, T_base_grasps, opening, self.hand, padding=self.padding,
                                  approach_clearance=approach_clearance, closing_travel=opening / 2)
            out["obstacle"] = m["collision"].any(axis=1) | m["between"].any(axis=1)
        if len(self._target):
            m = points_in_gripper(self._target, T_base_grasps, opening, self.hand, padding=self.padding,
                                  approach_clearance=approach_clearance)
            out["target"] = m["collision"].any(axis=1)
        return out

    def _hands_hit(self, T_base_grasps: np.ndarray, width: float, approach_clearance: float) -> np.ndarray:
        """(G,) whether the hand opened to ``width`` + ``open_margin`` at each pose (G, 4, 4) holds a
        perceived point (any of :meth:`hand_hits`)."""
        h = self.hand_hits(T_base_grasps, width, approach_clearance)
        return h["wrist"] | h["obstacle"] | h["target"]

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return self.check_camera_poses(np.asarray(T_base_cam, float)[None])[0]

    def check_camera_poses(self, T_base_cams: np.ndarray) -> list[ReachResult]:
        """Kinematic check of each camera pose (P, 4, 4), batched; then the fully open hand at a
        kinematically reachable pose must hold no perceived point."""
        results = self.kinematic.check_camera_poses(T_base_cams)
        T_grasp = np.asarray(T_base_cams, float) @ (invert(self.kinematic.T_hand_cam) @ T_HAND_GRASP)
        ok = np.array([i for i, res in enumerate(results) if res.ok], dtype=int)
        n = max(1, self.CHUNK_ELEMENTS // max(1, len(self._obstacles) + len(self._target)))
        for c in range(0, len(ok), n):
            idx = ok[c:c + n]
            hits = self._hands_hit(T_grasp[idx], PANDA_MAX_OPENING, 0.0)
            for i in idx[hits]:
                results[i] = ReachResult(False, "collision", results[i].pos_err, results[i].ang_err)
        return results

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        if self._hands_hit(np.asarray(T_base_grasp, float)[None], width, self.approach_clearance)[0]:
            return ReachResult(False, "collision")
        return self.kinematic.check_grasp_pose(T_base_grasp, width)

    def close(self) -> None:
        self.kinematic.close()
