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

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return self._robot.check_camera_pose(T_base_cam)

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        return self._robot.check_grasp_pose(T_base_grasp, width)

    def close(self) -> None:
        self._world.close()
