"""ManiSkill3's Panda behind the face of :class:`atap.sim.panda.Panda`: joint state, PD drive targets,
gripper force, link poses, IK.

ManiSkill3's panda_v2.urdf has the kinematic chain of pybullet_data's panda.urdf (the panda_hand poses
agree to 1e-6 m), so both backends share :class:`~atap.sim.panda.PandaKinematics` for IK. Link indices
follow PyBullet's (:data:`LINK_INDEX`), so grasp execution and the collision checks speak one language.
The arm and finger drives are the ones ManiSkill3's ``pd_joint_pos`` controller configures
(stiffness 1e3, damping 1e2). Closing follows the Franka Hand's grasp action: the fingers move shut at
its speed until the part blocks them, then squeeze with the requested force (the target jumps past the
closed stop, so the squeeze is the drive's force limit).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from atap.robot import PANDA_MAX_OPENING
from atap.sim.panda import HAND_LINK, READY_Q, IKSolution, panda_kinematics

#: ManiSkill3 link name -> PyBullet link index of pybullet_data's panda.urdf (finger pads count as fingers).
LINK_INDEX = {"panda_link0": -1, **{f"panda_link{i + 1}": i for i in range(8)}, "panda_hand": 8,
              "panda_leftfinger": 9, "panda_leftfinger_pad": 9, "panda_rightfinger": 10,
              "panda_rightfinger_pad": 10, "panda_hand_tcp": 11}
_LINK_NAME = {8: "panda_hand", 9: "panda_leftfinger", 10: "panda_rightfinger"}
#: Closing speed of each finger (m/s): the Franka Hand's 50 mm/s (datasheet). A drive that jumped to the
#: closed target would fling a finger through a few-millimetre part within one PhysX step.
FINGER_SPEED = 0.05
#: ManiSkill3's finger drive gains (its Panda's ``gripper_stiffness`` / ``gripper_damping``).
FINGER_STIFFNESS, FINGER_DAMPING = 1e3, 1e2
#: A closing finger that lags its moving target by more than this (m) is blocked by the part. Moving
#: freely at FINGER_SPEED, the drive lags by damping·v / stiffness = 5 mm; 3 mm more is 3 N of contact.
STALL_LAG = FINGER_DAMPING * FINGER_SPEED / FINGER_STIFFNESS + 0.003


def pose_T(pose) -> np.ndarray:
    """(4, 4) of a ManiSkill3 batched Pose (first scene)."""
    p = np.asarray(pose.p, float).reshape(-1, 3)[0]
    w, x, y, z = np.asarray(pose.q, float).reshape(-1, 4)[0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_quat([x, y, z, w]).as_matrix(), p
    return T


class ManiSkillPanda:
    """One ManiSkill3 Panda agent (``atap_panda``) in a CPU scene; its drives hold the joints it starts at."""

    def __init__(self, agent, time_step: float):
        self.dt = float(time_step)
        self.kin = panda_kinematics()
        self._arm_target, self._finger_target = READY_Q.copy(), PANDA_MAX_OPENING / 2
        self._finger_force: float | None = None
        self._closing = False
        self.bind(agent)
        limits = np.asarray(self.robot.get_qlimits(), float).reshape(-1, 9, 2)[0]
        self.lower, self.upper = limits[:7, 0], limits[:7, 1]   #: (7,) joint limits (rad)
        self.set_arm_q(self.arm_q())            # hold the joints the environment started them at
        self.set_finger_width(self.finger_width())

    def bind(self, agent) -> None:
        """Drive ``agent`` (the same robot in a rebuilt scene), keeping the drive targets and force set so far."""
        self.agent, self.robot = agent, agent.robot
        self._joints = self.robot.get_active_joints()
        if self._finger_force is not None:
            self._set_finger_force(self._finger_force)
            self._send()

    # ------------------------------------------------------------------ state
    def _q(self) -> np.ndarray:
        return np.asarray(self.robot.get_qpos(), float).reshape(-1)[:9]

    def _set(self, q: np.ndarray, qd: np.ndarray) -> None:
        self.robot.set_qpos(torch.as_tensor(q[None], dtype=torch.float32))
        self.robot.set_qvel(torch.as_tensor(qd[None], dtype=torch.float32))

    def arm_q(self) -> np.ndarray:
        """(7,) current arm joint positions."""
        return self._q()[:7]

    def finger_width(self) -> float:
        """Current opening between the finger pads (m) = sum of both finger joints."""
        return float(self._q()[7:9].sum())

    def reset_arm(self, q: np.ndarray) -> None:
        """Teleport the arm joints to q (7,) with zero velocity; drive targets are left as they are."""
        full = self._q()
        full[:7] = q
        self._set(full, np.zeros(9))

    def reset_fingers(self, width: float) -> None:
        """Teleport both fingers to a symmetric opening ``width`` (m); drive targets are left as they are."""
        full = self._q()
        full[7:9] = float(np.clip(width, 0.0, PANDA_MAX_OPENING)) / 2.0
        self._set(full, np.zeros(9))

    def set_arm_q(self, q: np.ndarray) -> None:
        """Teleport the arm to q (7,) and make the drives hold it."""
        self.reset_arm(q)
        self.command_arm(np.asarray(q, float))

    def set_finger_width(self, width: float) -> None:
        """Teleport both fingers to ``width`` (m) and hold it."""
        self.reset_fingers(width)
        self.command_fingers(width=width)

    def snapshot(self) -> np.ndarray:
        """(2, 9) positions and velocities of the arm + finger joints, for :meth:`restore`."""
        return np.stack([self._q(), np.asarray(self.robot.get_qvel(), float).reshape(-1)[:9]])

    def restore(self, snap: np.ndarray) -> None:
        """Reset the joints to a :meth:`snapshot` (2, 9); drive targets are left as they are."""
        self._set(snap[0], snap[1])

    # ------------------------------------------------------------------ control
    def _send(self) -> None:
        target = np.concatenate([self._arm_target, [self._finger_target] * 2])
        self.robot.set_joint_drive_targets(torch.as_tensor(target[None], dtype=torch.float32), joints=self._joints)

    def command_arm(self, q: np.ndarray, position_gain: float | None = None) -> None:
        """PD drive targets q (7,) for the arm (position_gain: PyBullet's, ignored: the drives are ManiSkill3's)."""
        self._arm_target = np.asarray(q, float).copy()
        self._send()

    def command_fingers(self, width: float | None = None, force: float = 40.0) -> None:
        """Drive both fingers to half of ``width`` each, each with at most ``force`` N. width None: grasp,
        the targets moving shut at FINGER_SPEED from where the fingers are, one time step per call (grasp
        execution calls it once per step); once a finger lags its target by STALL_LAG (the part blocks
        it), the targets jump past the closed stop, so that the squeeze is ``force`` at once."""
        if force != self._finger_force:
            self._set_finger_force(force)
        if width is not None:
            self._finger_target, self._closing = float(np.clip(width, 0.0, PANDA_MAX_OPENING)) / 2.0, False
        else:
            pos = self.finger_width() / 2.0
            start = self._finger_target if self._closing else pos
            target = start - FINGER_SPEED * self.dt
            if pos - target > STALL_LAG:
                target = -PANDA_MAX_OPENING / 2
            self._finger_target, self._closing = max(target, -PANDA_MAX_OPENING / 2), True
        self._send()

    def _set_finger_force(self, force: float) -> None:
        for j in self._joints[7:9]:
            j.set_drive_properties(stiffness=FINGER_STIFFNESS, damping=FINGER_DAMPING, force_limit=float(force))
        self._finger_force = force

    # ------------------------------------------------------------------ kinematics
    def link_pose(self, link: int = HAND_LINK) -> np.ndarray:
        """(4, 4) world pose of a link (PyBullet index: 8 hand, 9 / 10 fingers) at the current joint state."""
        return pose_T(self.robot.links_map[_LINK_NAME[link]].pose)

    def hand_pose(self) -> np.ndarray:
        """(4, 4) T_base_hand at the current joint state."""
        return self.link_pose(HAND_LINK)

    def fk_hand(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) T_base_hand at arm joints q (7,) (the shared kinematics; no state change)."""
        return self.kin.fk(np.asarray(q, float)[None])[0][0]

    def solve_ik(self, T_base_hand: np.ndarray, seeds: np.ndarray) -> IKSolution:
        """IK for the hand pose (4, 4) from seeds (S, 7) with the shared kinematics (no state change)."""
        return self.kin.ik(T_base_hand, seeds)
