"""Robot models for sessions that run without the simulated scene (recordings, real robots)."""

from __future__ import annotations

import numpy as np

from atap.robot import ReachResult


class PandaKinematicChecker:
    """Franka Panda on the table (atap.sim layout) with no scene objects: IK, pose accuracy,
    joint limits and self/table collisions for camera and grasp poses. Collisions with scene
    objects are NOT checked (nothing about them is known here); a real robot stack should pass
    its own checker that knows its environment."""

    name = "panda-kinematic"

    def __init__(self):
        from atap.episode.sim_episode import SimRobot
        from atap.sim.world import World, WorldConfig

        self._world = World(WorldConfig())
        self._world.move_to_initial_view()
        self._robot = SimRobot(self._world)

    @property
    def T_hand_cam(self) -> np.ndarray:
        """(4, 4) the wrist camera's pose in the panda_hand frame."""
        return self._world.T_hand_cam

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return self._robot.check_camera_pose(T_base_cam)

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        return self._robot.check_grasp_pose(T_base_grasp, width)

    def close(self) -> None:
        self._world.close()


class PerceivedSceneChecker:
    """Reachability from the robot model and the *perceived* scene only, as a real robot stack has it.

    Kinematics: the Panda URDF in an object-free PyBullet world (:class:`PandaKinematicChecker`: IK,
    pose accuracy, joint limits, self and table collisions, and for grasps the pre-grasp, approach and
    lift paths). Collisions: the hand boxes (:mod:`atap.grasping.gripper`, fingers opened to
    width + ``open_margin`` as the sim Panda check does, plus the ``approach_clearance`` sweep behind
    the palm: the travel from the pre-grasp, 0.10 m back along the approach as execution does it;
    plus a ``wrist_extent`` box behind that for the flange and last links) against the observed points the session hands over with :meth:`update_scene`. The
    occluder boxes B_t are not used as occupied space: they are coarse hulls (a cake stand's box
    holds the mug under its plate).
    Target points between the fingers are expected; anything else in the hand is a collision. Nothing
    unobserved is known here, so physics still judges the executed grasp.
    """

    name = "perceived-scene"

    def __init__(self, kinematic: PandaKinematicChecker | None = None, padding: float = 0.002,
                 approach_clearance: float = 0.10, open_margin: float = 0.01,
                 wrist_extent: tuple[float, float, float] = (0.10, 0.10, 0.12)):
        self.kinematic = kinematic if kinematic is not None else PandaKinematicChecker()
        self.padding, self.approach_clearance, self.open_margin = padding, approach_clearance, open_margin
        self.wrist_extent = tuple(wrist_extent)
        self._obstacles = np.zeros((0, 3))
        self._target = np.zeros((0, 3))

    def update_scene(self, target_points: np.ndarray, scene_points: np.ndarray, boxes=()) -> None:
        """Set the perceived scene: target points (N, 3) and other observed points (M, 3) (table points
        below 5 mm are dropped: the kinematic world has the table). boxes (B_t) are accepted, not used."""
        S = np.asarray(scene_points, float).reshape(-1, 3)
        self._obstacles = S[S[:, 2] > 0.005]
        self._target = np.asarray(target_points, float).reshape(-1, 3)

    def _wrist_hits(self, T_base_grasp: np.ndarray, points: np.ndarray, approach_clearance: float) -> bool:
        """Any point (M, 3) in the wrist box: ``wrist_extent`` (x, y, z) behind the palm, swept over the
        pre-grasp travel (the flange and the last links, which the hand boxes do not cover)."""
        from atap.grasping.gripper import PANDA_HAND

        if len(points) == 0:
            return False
        loc = (points - T_base_grasp[:3, 3]) @ T_base_grasp[:3, :3]
        back = PANDA_HAND.finger_length + PANDA_HAND.palm_extent[2]
        wx, wy, wz = self.wrist_extent
        return bool(np.any((np.abs(loc[:, 0]) <= wx / 2) & (np.abs(loc[:, 1]) <= wy / 2) & (loc[:, 2] <= -back)
                           & (loc[:, 2] >= -back - approach_clearance - wz)))

    def _hand_hits(self, T_base_grasp: np.ndarray, width: float, approach_clearance: float) -> bool:
        from atap.grasping.gripper import points_in_gripper
        from atap.robot import PANDA_MAX_OPENING

        opening = min(width + self.open_margin, PANDA_MAX_OPENING)
        if self._wrist_hits(T_base_grasp, np.concatenate([self._obstacles, self._target]), approach_clearance):
            return True
        hit = False
        if len(self._obstacles):
            m = points_in_gripper(self._obstacles, T_base_grasp, opening, padding=self.padding,
                                  approach_clearance=approach_clearance)
            hit = bool(m["collision"].any() or m["closing"].any())
        if not hit and len(self._target):
            m = points_in_gripper(self._target, T_base_grasp, opening, padding=self.padding,
                                  approach_clearance=approach_clearance)
            hit = bool(m["collision"].any())
        return hit

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        res = self.kinematic.check_camera_pose(T_base_cam)
        if not res.ok:
            return res
        from atap.geometry.transforms import invert
        from atap.robot import PANDA_MAX_OPENING, T_HAND_GRASP

        T_hand = T_base_cam @ invert(self.kinematic.T_hand_cam)
        if self._hand_hits(T_hand @ T_HAND_GRASP, PANDA_MAX_OPENING, 0.0):
            return ReachResult(False, "collision", res.pos_err, res.ang_err)
        return res

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        if self._hand_hits(T_base_grasp, width, self.approach_clearance):
            return ReachResult(False, "collision")
        return self.kinematic.check_grasp_pose(T_base_grasp, width)

    def close(self) -> None:
        self.kinematic.close()
