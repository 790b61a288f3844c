"""Franka Panda helper around a PyBullet client: joints, limits, FK/IK, gripper and collision queries.

PyBullet link indices of ``franka_panda/panda.urdf`` (pybullet_data): -1 = panda_link0 (base),
0..6 = panda_link1..7, 7 = panda_link8 (flange, no geometry), 8 = panda_hand, 9/10 = left/right
finger, 11 = panda_grasptarget. The hand frame (link 8) has +z along the approach direction and the
fingers move along its ±y axis (see :mod:`atap.robot` for the grasp frame).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np
import pybullet_data
from scipy.spatial.transform import Rotation

from atap.geometry.transforms import T_from_pos_quat_xyzw, make_T
from atap.robot import PANDA_MAX_OPENING

PANDA_URDF = "franka_panda/panda.urdf"
ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)   #: revolute arm joints panda_joint1..7
FINGER_JOINTS = (9, 10)              #: prismatic finger joints; q = half the opening, in [0, 0.04]
HAND_LINK = 8                        #: panda_hand
FINGER_LINKS = (9, 10)
BASE_LINK = -1
#: "ready" posture (rad): hand pointing down in front of the robot; the first IK seed.
READY_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: Joint torque (N m) / force (N) limits used for position control (Panda datasheet values).
ARM_FORCES = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

# Chain depth of each link (fingers hang below the hand) used to skip adjacent-link pairs.
_DEPTH = {-1: 0, 0: 1, 1: 2, 2: 3, 3: 4, 4: 5, 5: 6, 6: 7, 8: 8, 9: 9, 10: 9}
#: Link pairs checked for self-collision: at least two links apart in the chain; link7 vs hand
#: always overlap in the convex collision hulls (they are rigidly joined by the massless flange).
SELF_COLLISION_PAIRS = tuple(
    (a, b) for a, b in combinations(sorted(_DEPTH), 2)
    if abs(_DEPTH[a] - _DEPTH[b]) >= 2 and (a, b) != (6, 8))


@dataclass(frozen=True)
class IKSolution:
    """Batched IK result for S seeds.

    q: (S, 7) joints (always within the limits); pos_err (S,) m and ang_err (S,) rad of the
    reached hand pose; at_limit (S,) bool: some joint ended pressed against its limit.
    """

    q: np.ndarray
    pos_err: np.ndarray
    ang_err: np.ndarray
    at_limit: np.ndarray


_EYE6 = np.eye(6)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (…, 3), cheaper than np.cross for small batches."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


class PandaKinematics:
    """Pure-numpy FK / IK of the Panda arm up to ``panda_hand``, read from the URDF's joint origins.

    Matches PyBullet's link-8 pose (checked in the tests); stateless, batched over seeds.
    """

    def __init__(self, urdf_path: str | None = None):
        urdf_path = urdf_path or os.path.join(pybullet_data.getDataPath(), PANDA_URDF)
        joints = {j.get("name"): j for j in ET.parse(urdf_path).getroot().findall("joint")}
        arm = [joints[f"panda_joint{i}"] for i in range(1, 8)]
        self.origins = np.array([self._origin(j) for j in arm])          #: (7, 4, 4) parent -> joint frame
        self.T_tail = self._origin(joints["panda_joint8"]) @ self._origin(joints["panda_hand_joint"])
        self.lower = np.array([float(j.find("limit").get("lower")) for j in arm])   #: (7,) rad
        self.upper = np.array([float(j.find("limit").get("upper")) for j in arm])   #: (7,) rad

    @staticmethod
    def _origin(joint) -> np.ndarray:
        o = joint.find("origin")
        xyz = [float(v) for v in o.get("xyz").split()]
        rpy = [float(v) for v in o.get("rpy").split()]
        return make_T(Rotation.from_euler("xyz", rpy).as_matrix(), np.array(xyz))

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hand poses (S, 4, 4) for joints q (S, 7), plus joint axes (S, 7, 3) and origins (S, 7, 3)."""
        q = np.atleast_2d(q)
        S = q.shape[0]
        axes, origins = np.empty((S, 7, 3)), np.empty((S, 7, 3))
        c, s = np.cos(q), np.sin(q)
        T = np.repeat(self.origins[0][None], S, axis=0)
        for i in range(7):
            if i:
                T = T @ self.origins[i]
            axes[:, i], origins[:, i] = T[:, :3, 2], T[:, :3, 3]
            c0, c1 = T[:, :, 0].copy(), T[:, :, 1].copy()
            ci, si = c[:, i, None], s[:, i, None]
            T[:, :, 0] = c0 * ci + c1 * si          # T @ Rz(q_i)
            T[:, :, 1] = c1 * ci - c0 * si
        return T @ self.T_tail, axes, origins

    def ik(self, T_base_hand: np.ndarray, seeds: np.ndarray, **kw) -> IKSolution:
        """IK of one hand pose (4, 4) from seeds (S, 7): :meth:`ik_batch` with P = 1, arrays (S, ...)."""
        sol = self.ik_batch(np.asarray(T_base_hand, float)[None], np.atleast_2d(np.asarray(seeds, float))[None], **kw)
        return IKSolution(q=sol.q[0], pos_err=sol.pos_err[0], ang_err=sol.ang_err[0], at_limit=sol.at_limit[0])

    def ik_batch(self, T_base_hand: np.ndarray, seeds: np.ndarray, max_iters: int = 60, refine_iters: int = 100,
                 damping: float = 0.05, rot_weight: float = 0.3, max_step: float = 0.3) -> IKSolution:
        """Damped least squares for P hand poses (P, 4, 4), each from its seeds (P, S, 7), all at once,
        projected onto the joint limits. Returns an IKSolution with (P, S, ...) arrays.

        Phase 1 iterates all seeds of a pose until one converges (weighted error < 0.1 mm) or the
        pose's best error stagnates (< 3 % gain over 10 iterations); phase 2 keeps iterating, each on
        its own, the seeds that are close (< 2 cm) but not converged (up to refine_iters, until each
        converges or stagnates). rot_weight (m/rad) weighs orientation against position error. Every
        pose is solved exactly as it would be alone (no state is shared between poses).
        """
        T_base_hand = np.asarray(T_base_hand, float)
        P, S = seeds.shape[:2]
        q = np.clip(np.asarray(seeds, float).reshape(P * S, 7), self.lower, self.upper)
        p_t = np.repeat(T_base_hand[:, :3, 3], S, axis=0)                      # (P S, 3)
        R_t = np.repeat(T_base_hand[:, :3, :3], S, axis=0)                     # (P S, 3, 3)
        q, err = self._iterate(q, p_t, R_t, S, max_iters, 10, 0.97, False, damping, rot_weight, max_step)
        near = (err >= 1e-4) & (err < 0.02)
        if near.any():
            q[near], _ = self._iterate(q[near], p_t[near], R_t[near], 1, refine_iters, 10, 0.98, True, damping,
                                       rot_weight, max_step)
        T = self.fk(q)[0]
        pos_err = np.linalg.norm(T[:, :3, 3] - p_t, axis=1)
        cos = (np.einsum("sij,sij->s", T[:, :3, :3], R_t) - 1.0) / 2.0
        at_limit = np.any((q <= self.lower + 1e-6) | (q >= self.upper - 1e-6), axis=1)
        return IKSolution(q=q.reshape(P, S, 7), pos_err=pos_err.reshape(P, S),
                          ang_err=np.arccos(np.clip(cos, -1.0, 1.0)).reshape(P, S), at_limit=at_limit.reshape(P, S))

    def _iterate(self, q: np.ndarray, p_t: np.ndarray, R_t: np.ndarray, group: int, iters: int, patience: int,
                 min_ratio: float, per_seed: bool, damping: float, rot_weight: float, max_step: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        """DLS iterations on q (N, 7) toward positions p_t (N, 3) and rotations R_t (N, 3, 3); rows come
        in consecutive groups of ``group`` seeds of one pose. A seed stops when converged or when its
        error (per_seed) / its group's best error (not per_seed) fails to drop below min_ratio of its
        value ``patience`` iterations earlier; without per_seed a whole group stops once one of its
        seeds converges. Returns q, errors (N,)."""
        q = q.copy()
        history = []
        active = np.ones(len(q), bool)
        n = len(q)
        T, axes, origins, e = np.empty((n, 4, 4)), np.empty((n, 7, 3)), np.empty((n, 7, 3)), np.empty((n, 6))
        moved = np.arange(n)              # rows whose q changed since their last fk (a stopped row keeps its error)
        for it in range(iters + 1):
            T[moved], axes[moved], origins[moved] = self.fk(q[moved])
            Tm = T[moved]
            e[moved] = np.concatenate([p_t[moved] - Tm[:, :3, 3],
                                       rot_weight * self._rot_error(Tm[:, :3, :3], R_t[moved])], axis=1)
            err = np.linalg.norm(e, axis=1)
            best = np.repeat(err.reshape(-1, group).min(axis=1), group)
            history.append(err if per_seed else best)
            stalled = history[-1] > min_ratio * history[-1 - patience] if it >= patience else np.zeros(len(q), bool)
            active &= (err >= 1e-4) & ~stalled
            if not per_seed:
                active &= best >= 1e-4
            if it == iters or not active.any():
                break
            a = np.flatnonzero(active)
            J = np.concatenate([_cross(axes[a], T[a, None, :3, 3] - origins[a]), rot_weight * axes[a]], axis=2)  # (A, 7, 6)
            lam = damping * np.minimum(1.0, err[a] / 0.05) + 1e-3   # less damping close to the goal
            eye6 = lam[:, None, None] ** 2 * _EYE6
            dq = self._dls_step(J, e[a], eye6)
            qa = q[a]
            blocked = ((qa <= self.lower + 1e-9) & (dq < 0)) | ((qa >= self.upper - 1e-9) & (dq > 0))
            if blocked.any():  # drop joints pressed against a limit and solve again with the others
                dq = self._dls_step(J * ~blocked[..., None], e[a], eye6)
            dq *= np.minimum(1.0, max_step / np.maximum(np.abs(dq).max(axis=1, keepdims=True), 1e-12))
            q[a] = np.clip(qa + dq, self.lower, self.upper)
            moved = a
        return q, err

    @staticmethod
    def _dls_step(J: np.ndarray, e: np.ndarray, damped_eye: np.ndarray) -> np.ndarray:
        """(S, 7) damped least-squares step J (J^T J + λ² I)^-1 e for J (S, 7, 6) (rows = joints), e (S, 6)."""
        return (J @ np.linalg.solve(J.transpose(0, 2, 1) @ J + damped_eye, e[..., None]))[..., 0]

    @staticmethod
    def _rot_error(R: np.ndarray, R_t: np.ndarray) -> np.ndarray:
        """(N, 3) world-frame rotation error 0.5 Σ_k r_k × r*_k of R (N, 3, 3) toward R_t (N, 3, 3)."""
        return 0.5 * _cross(R.transpose(0, 2, 1), R_t.transpose(0, 2, 1)).sum(axis=1)


@lru_cache(maxsize=1)
def panda_kinematics() -> PandaKinematics:
    """The (immutable) kinematics of pybullet_data's panda.urdf, parsed once."""
    return PandaKinematics()


class Panda:
    """Small stateful wrapper around one Panda body in a ``BulletClient``.

    client: a ``pybullet_utils.bullet_client.BulletClient``; the arm is loaded with a fixed base at
    ``base_pos`` and put in :data:`READY_Q` with open fingers. PyBullet's physics ignores contacts
    between links of one body (no URDF_USE_SELF_COLLISION: the convex link hulls of neighbours
    overlap); self-collision of teleported configurations is checked with :meth:`self_collisions`.
    """

    def __init__(self, client, base_pos=(0.0, 0.0, 0.0)):
        self.client = client
        client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.body = client.loadURDF(PANDA_URDF, basePosition=list(base_pos), useFixedBase=True,
                                    flags=client.URDF_ENABLE_CACHED_GRAPHICS_SHAPES)
        info = [client.getJointInfo(self.body, j) for j in ARM_JOINTS]
        self.lower = np.array([i[8] for i in info])   #: (7,) lower joint limits (rad)
        self.upper = np.array([i[9] for i in info])   #: (7,) upper joint limits (rad)
        self.kin = panda_kinematics()
        # Bound once: BulletClient builds a new partial on every attribute access (hot loops).
        self._reset_multi = client.resetJointStatesMultiDof
        self._link_state = client.getLinkState
        self.n_joints = client.getNumJoints(self.body)
        for link in range(-1, self.n_joints):
            client.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0)
        for link in FINGER_LINKS:
            client.changeDynamics(self.body, link, lateralFriction=1.0, spinningFriction=0.01,
                                  frictionAnchor=True)
        self.set_arm_q(READY_Q)
        self.set_finger_width(PANDA_MAX_OPENING)

    # ------------------------------------------------------------------ state
    def arm_q(self) -> np.ndarray:
        """(7,) current arm joint positions."""
        return np.array([s[0] for s in self.client.getJointStates(self.body, ARM_JOINTS)])

    def set_arm_q(self, q: np.ndarray) -> None:
        """Teleport the arm to q (7,) (zero velocity) and make the position motors hold it."""
        self.reset_arm(q)
        self.command_arm(np.asarray(q, float))

    def finger_width(self) -> float:
        """Current opening between the finger pads (m) = sum of both finger joints."""
        return float(sum(s[0] for s in self.client.getJointStates(self.body, FINGER_JOINTS)))

    def set_finger_width(self, width: float) -> None:
        """Teleport both fingers to a symmetric opening ``width`` (m, clipped to [0, 0.08]) and hold it."""
        self.reset_fingers(width)
        self.command_fingers(width=width)

    def reset_arm(self, q: np.ndarray) -> None:
        """Teleport the arm joints to q (7,) with zero velocity; motor targets are left as they are."""
        self._reset_multi(self.body, ARM_JOINTS, [[float(v)] for v in q], [[0.0]] * 7)

    def reset_fingers(self, width: float) -> None:
        """Teleport both fingers to a symmetric opening ``width`` (m); motor targets are left as they are."""
        half = float(np.clip(width, 0.0, PANDA_MAX_OPENING)) / 2.0
        for j in FINGER_JOINTS:
            self.client.resetJointState(self.body, j, half, 0.0)

    def snapshot(self) -> np.ndarray:
        """(2, 9) positions and velocities of the arm + finger joints, for :meth:`restore`."""
        states = self.client.getJointStates(self.body, ARM_JOINTS + FINGER_JOINTS)
        return np.array([[s[0] for s in states], [s[1] for s in states]])

    def restore(self, snap: np.ndarray) -> None:
        """Reset the joints to a :meth:`snapshot` (2, 9); motor targets are left as they are."""
        for j, q, v in zip(ARM_JOINTS + FINGER_JOINTS, snap[0], snap[1]):
            self.client.resetJointState(self.body, j, float(q), float(v))

    # ------------------------------------------------------------------ control
    def command_arm(self, q: np.ndarray, position_gain: float = 0.3) -> None:
        """Position-control targets q (7,) with the datasheet torque limits."""
        self.client.setJointMotorControlArray(
            self.body, ARM_JOINTS, self.client.POSITION_CONTROL, targetPositions=list(map(float, q)),
            forces=ARM_FORCES.tolist(), positionGains=[position_gain] * 7)

    def command_fingers(self, width: float | None = None, force: float = 40.0) -> None:
        """Drive both fingers to half of ``width`` each (None: close fully), each with at most ``force`` N."""
        target = 0.0 if width is None else float(np.clip(width, 0.0, PANDA_MAX_OPENING)) / 2.0
        self.client.setJointMotorControlArray(
            self.body, FINGER_JOINTS, self.client.POSITION_CONTROL, targetPositions=[target, target],
            forces=[force, force], positionGains=[0.05, 0.05])

    # ------------------------------------------------------------------ kinematics
    def link_pose(self, link: int = HAND_LINK) -> np.ndarray:
        """(4, 4) world pose of a link frame at the current joint state."""
        s = self._link_state(self.body, link, computeForwardKinematics=True)
        return T_from_pos_quat_xyzw(s[4], s[5])

    def hand_pose(self) -> np.ndarray:
        """(4, 4) T_base_hand at the current joint state."""
        return self.link_pose(HAND_LINK)

    def fk_hand(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) T_base_hand at arm joints q (7,); the current joint state is restored afterwards."""
        saved = self.arm_q()
        self.reset_arm(q)
        T = self.hand_pose()
        self.reset_arm(saved)
        return T

    def solve_ik(self, T_base_hand: np.ndarray, seeds: np.ndarray) -> IKSolution:
        """IK for the hand pose (4, 4) from seeds (S, 7) with :class:`PandaKinematics` (no state change)."""
        return self.kin.ik(T_base_hand, seeds)

    # ------------------------------------------------------------------ collision
    def contacts_with(self, bodies, margin: float = 0.0, skip_base: bool = True) -> list[tuple[int, int, float]]:
        """(link, other_body, distance) for every arm link closer than ``margin`` to one of ``bodies``.

        Uses ``getClosestPoints`` at the current joint state (no stepping needed). The base link
        (fixed on the table edge) is skipped when ``skip_base``.
        """
        hits = []
        for b in bodies:
            for pt in self.client.getClosestPoints(self.body, int(b), float(margin)):
                if skip_base and pt[3] == BASE_LINK:
                    continue
                hits.append((pt[3], int(b), float(pt[8])))
        return hits

    def self_collisions(self, margin: float = 0.0) -> list[tuple[int, int, float]]:
        """(link_a, link_b, distance) for non-adjacent link pairs closer than ``margin``."""
        hits = []
        for a, b in SELF_COLLISION_PAIRS:
            pts = self.client.getClosestPoints(self.body, self.body, float(margin), a, b)
            if pts:
                hits.append((a, b, float(min(p[8] for p in pts))))
        return hits
