"""Robot-side contracts the planner relies on, independent of any simulator.

Grasp frame convention (``T_base_grasp``), shared by grasp generators, ranking and execution:
origin at the centre between the two fingertip pads, +z the approach direction (from the hand
toward the object), +y the finger closing axis (the Panda hand's finger joint axis), +x = y × z.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from atap.geometry.transforms import make_T

PANDA_MAX_OPENING = 0.08      #: Panda hand maximum finger opening (m)
PANDA_FINGER_LENGTH = 0.045   #: usable finger pad depth along the approach axis (m)
#: panda_hand link frame -> grasp frame (fingertip centre is 0.1034 m along the hand's z axis).
T_HAND_GRASP = make_T(t=np.array([0.0, 0.0, 0.1034]))


@dataclass(frozen=True)
class ReachResult:
    """Outcome of a reachability query for a camera or hand pose.

    reason: "ok", "workspace", "ik", "pose_error", "joint_limits" or "collision".
    pos_err (m) / ang_err (rad): residual between the requested and the reached pose.
    """

    ok: bool
    reason: str = "ok"
    pos_err: float = 0.0
    ang_err: float = 0.0
    joints: tuple[float, ...] | None = None


class ReachabilityChecker(Protocol):
    """Anything that can tell whether the wrist camera can be placed at a pose (sim or real robot)."""

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        """Check IK, pose accuracy, joint limits and collisions for the camera pose, without moving."""
        ...


@runtime_checkable
class BatchReachabilityChecker(ReachabilityChecker, Protocol):
    """A checker that can also answer many camera poses in one call (e.g. IK batched over poses)."""

    def check_camera_poses(self, T_base_cams: np.ndarray) -> list[ReachResult]:
        """One ReachResult per pose of (P, 4, 4), in order, equal to checking each alone."""
        ...


def check_camera_poses(checker: ReachabilityChecker, T_base_cams: np.ndarray) -> list[ReachResult]:
    """ReachResults of (P, 4, 4) camera poses: the checker's batched query when it has one
    (:class:`BatchReachabilityChecker`), else one :meth:`~ReachabilityChecker.check_camera_pose` each."""
    if isinstance(checker, BatchReachabilityChecker):
        return list(checker.check_camera_poses(T_base_cams))
    return [checker.check_camera_pose(T) for T in T_base_cams]
