"""The backend-neutral half of a simulated world: what the planner's robot checks and the episode need
from any physics backend, written once against a small set of primitives.

:class:`ArmWorld` holds the wrist camera (K, T_hand_cam), the objects' GT models, IK (the shared
:class:`~atap.sim.panda.PandaKinematics`: both backends load the same Panda kinematic chain), the
accuracy / joint-limit / collision checks of camera and hand poses, and the initial view. A backend
(:class:`atap.sim.world.World` for PyBullet, :class:`atap.sim.maniskill.world.ManiSkillWorld` for
ManiSkill3) adds the rest: ``panda`` (joint state, motors, link poses), :meth:`render`,
:meth:`object_pose`, :meth:`step`, :meth:`_arm_in_collision` and the contact queries of grasp
execution (:meth:`robot_contact_force`, :meth:`finger_contact_points`).
"""

from __future__ import annotations

import numpy as np

from atap.errors import ConfigError, UnreachableViewError
from atap.geometry.transforms import apply, invert, look_at
from atap.observation import Observation
from atap.robot import ReachResult
from atap.sim import layout
from atap.sim.model import ObjectModel
from atap.sim.panda import READY_Q

#: Physics / rendering backends of ``WorldConfig.backend`` (:func:`atap.sim.backends.build_in_backend`).
BACKENDS = ("pybullet", "maniskill3")

#: Distance from the shoulder (joint 2 axis, z = 0.333 m) beyond which a hand pose is out of reach.
_MAX_REACH = 0.95
_SHOULDER = np.array([0.0, 0.0, 0.333])


def check_transform(T, name: str) -> np.ndarray:
    """Return T as a float (4, 4) rigid transform or raise ConfigError saying how to fix it."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{name} must be a finite (4, 4) homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or abs(np.linalg.det(R) - 1.0) > 1e-4 \
            or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ConfigError(f"{name} is not a rigid transform (orthonormal R, det +1, last row 0 0 0 1); "
                          "build it with atap.geometry.transforms.make_T / look_at")
    return T


class ArmWorld:
    """Table + Panda with a wrist RGB-D camera + objects, whatever the physics backend; implements
    ``atap.robot.ReachabilityChecker``. Subclasses set ``cfg`` (WorldConfig), ``K`` (3, 3),
    ``T_hand_cam`` (4, 4), ``panda``, ``labels`` and ``_models`` (body id -> ObjectModel)."""

    cfg: object
    K: np.ndarray
    T_hand_cam: np.ndarray
    labels: dict[int, str]
    _models: dict[int, ObjectModel]

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ objects
    @property
    def object_ids(self) -> list[int]:
        """Body ids of the added objects, in insertion order."""
        return list(self._models)

    def model(self, body_id: int) -> ObjectModel:
        """The ObjectModel of an added body (ground truth: evaluation / oracle use only)."""
        self._require_object(body_id)
        return self._models[body_id]

    def affordance_points_world(self, body_id: int) -> np.ndarray:
        """(M, 3) the model's GT affordance points at the body's current pose (world frame)."""
        return apply(self.object_pose(body_id), self.model(body_id).affordance_points)

    def _require_object(self, body_id: int) -> None:
        if body_id not in self._models:
            raise ConfigError(f"body {body_id} is not an object of this world; known: {self.object_ids}")

    # ------------------------------------------------------------------ sensing
    def camera_pose(self) -> np.ndarray:
        """(4, 4) T_base_cam of the wrist camera at the current joint state."""
        return self.panda.hand_pose() @ self.T_hand_cam

    def observe(self) -> Observation:
        """RGB-D frame from the wrist camera, through the sensor model of the WorldConfig (``sensor``,
        ``noise_scale``; the noise is drawn from the world's seeded Generator, so an episode is deterministic)."""
        T_base_hand = self.panda.hand_pose()
        obs = self.render(T_base_hand @ self.T_hand_cam, noise=True)
        return Observation(rgb=obs.rgb, depth=obs.depth, K=obs.K, T_base_cam=obs.T_base_cam,
                           T_base_ee=T_base_hand, sim=obs.sim)

    # ------------------------------------------------------------------ reachability
    def ik_seeds(self, T_base_hand: np.ndarray) -> np.ndarray:
        """(S, 7) IK seeds: current joints, the ready posture turned toward the target (both wrist
        flips), and the plain ready posture."""
        x, y = T_base_hand[0, 3], T_base_hand[1, 3]
        aimed = READY_Q.copy()
        aimed[0] = np.clip(np.arctan2(y, x), self.panda.lower[0], self.panda.upper[0])
        seeds = [self.panda.arm_q(), aimed]
        for d in (np.pi / 2, -np.pi / 2, np.pi):
            s = aimed.copy()
            s[6] = (aimed[6] + d + np.pi) % (2 * np.pi) - np.pi
            seeds.append(s)
        seeds.append(READY_Q)
        return np.array(seeds)

    def solve_hand_pose(self, T_base_hand: np.ndarray, finger_width: float | None = None,
                        T_check: np.ndarray | None = None, check_collision: bool = True,
                        exclude=(), pos_tol: float | None = None, ang_tol_deg: float | None = None
                        ) -> ReachResult:
        """IK + accuracy + joint-limit + collision check for a hand pose (4, 4); never changes state.

        T_check: (4, 4) offset from the hand to the frame whose accuracy is judged (default
        identity; the camera uses T_hand_cam). finger_width: opening (m) used for the collision
        check (None: current). exclude: body ids ignored by the collision check. pos_tol (m) /
        ang_tol_deg: accuracy required (default cam_pos_tol / cam_ang_tol_deg).
        Reasons: "workspace", "ik", "pose_error", "joint_limits", "collision" (see ReachResult).
        """
        T_base_hand = check_transform(T_base_hand, "T_base_hand")
        return self.solve_hand_poses(T_base_hand[None], finger_width, T_check, check_collision, exclude,
                                     pos_tol, ang_tol_deg)[0]

    def solve_hand_poses(self, T_base_hands: np.ndarray, finger_width: float | None = None,
                         T_check: np.ndarray | None = None, check_collision: bool = True,
                         exclude=(), pos_tol: float | None = None, ang_tol_deg: float | None = None
                         ) -> list[ReachResult]:
        """:meth:`solve_hand_pose` for P hand poses (P, 4, 4) (rigid transforms, not re-validated), the
        IK batched over all of them; one ReachResult per pose, in order."""
        T_check = np.eye(4) if T_check is None else T_check
        pos_tol = self.cfg.cam_pos_tol if pos_tol is None else pos_tol
        ang_tol = np.deg2rad(self.cfg.cam_ang_tol_deg if ang_tol_deg is None else ang_tol_deg)
        T_base_hands = np.asarray(T_base_hands, float).reshape(-1, 4, 4)
        results: list[ReachResult] = [ReachResult(False, "workspace")] * len(T_base_hands)
        todo = np.flatnonzero(np.linalg.norm(T_base_hands[:, :3, 3] - _SHOULDER, axis=1) <= _MAX_REACH)
        if len(todo) == 0:
            return results
        sol = self.panda.kin.ik_batch(T_base_hands[todo], np.stack([self.ik_seeds(T) for T in T_base_hands[todo]]))
        for j, p in enumerate(todo):
            T_goal = T_base_hands[p] @ T_check
            T_reached = self.panda.kin.fk(sol.q[j])[0] @ T_check                 # (S, 4, 4)
            pos_err = np.linalg.norm(T_reached[:, :3, 3] - T_goal[:3, 3], axis=1)
            cos = (np.einsum("sij,ij->s", T_reached[:, :3, :3], T_goal[:3, :3]) - 1.0) / 2.0
            ang_err = np.arccos(np.clip(cos, -1.0, 1.0))
            accurate = np.flatnonzero((pos_err <= pos_tol) & (ang_err <= ang_tol))
            if len(accurate) == 0:
                b = int(np.argmin(pos_err + 0.1 * ang_err))
                reason = "joint_limits" if sol.at_limit[j, b] else ("pose_error" if pos_err[b] < 0.05 else "ik")
                results[p] = ReachResult(False, reason, float(pos_err[b]), float(ang_err[b]))
                continue
            if check_collision:
                accurate = self._first_collision_free(sol.q[j], accurate, finger_width, exclude)
                if accurate is None:
                    results[p] = ReachResult(False, "collision", float(pos_err.min()), float(ang_err.min()))
                    continue
            i = int(accurate[0])
            results[p] = ReachResult(True, "ok", float(pos_err[i]), float(ang_err[i]), tuple(float(v) for v in sol.q[j, i]))
        return results

    def _first_collision_free(self, qs: np.ndarray, candidates: np.ndarray, finger_width: float | None,
                              exclude) -> np.ndarray | None:
        """[i] of the first candidate row of qs (S, 7) whose arm is collision-free (distinct solutions
        only), or None; the joint state is restored."""
        saved = self.panda.snapshot()
        tried: list[np.ndarray] = []
        try:
            if finger_width is not None:
                self.panda.reset_fingers(finger_width)
            for i in candidates:
                if any(np.max(np.abs(qs[i] - t)) < 1e-3 for t in tried):
                    continue
                tried.append(qs[i])
                self.panda.reset_arm(qs[i])
                if not self._arm_in_collision(exclude):
                    return np.array([i])
        finally:
            self.panda.restore(saved)
        return None

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        """Can the wrist camera reach T_base_cam (4, 4)? IK, accuracy (cam_pos_tol, cam_ang_tol_deg),
        joint limits and arm collisions; the joint state is left unchanged."""
        return self.check_camera_poses(check_transform(T_base_cam, "T_base_cam")[None])[0]

    def check_camera_poses(self, T_base_cams: np.ndarray) -> list[ReachResult]:
        """:meth:`check_camera_pose` for (P, 4, 4) camera poses, IK batched; one ReachResult per pose."""
        T = np.stack([check_transform(T, "T_base_cam") for T in np.asarray(T_base_cams, float).reshape(-1, 4, 4)])
        return self.solve_hand_poses(T @ invert(self.T_hand_cam), T_check=self.T_hand_cam)

    def move_camera_to(self, T_base_cam: np.ndarray) -> ReachResult:
        """Check the camera pose and, if feasible, teleport the arm there (joint reset, arm motors
        then hold it); on failure nothing changes. Returns the ReachResult."""
        res = self.check_camera_pose(T_base_cam)
        if res.ok:
            self.panda.set_arm_q(np.array(res.joints))
        return res

    def initial_camera_pose(self) -> np.ndarray:
        """(4, 4) the paper's initial top-down view over the workspace (layout.INITIAL_CAMERA_*)."""
        return look_at(layout.INITIAL_CAMERA_EYE, layout.INITIAL_CAMERA_TARGET)

    def move_to_initial_view(self) -> ReachResult:
        """Put the wrist camera at :meth:`initial_camera_pose`; raises UnreachableViewError if it can't."""
        res = self.move_camera_to(self.initial_camera_pose())
        if not res.ok:
            raise UnreachableViewError(f"initial top-down view unreachable ({res.reason}); objects may "
                                       "block the arm, or the layout constants were changed")
        return res
