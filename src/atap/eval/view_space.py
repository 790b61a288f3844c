"""View-space difficulty v_aff of a scene (evaluation only: reads GT meshes, poses and the true kinematics).

o_aff says how much of the affordance the *initial* view misses; v_aff says how many of the views a
planner could move to would show it. For a scene, v_aff is the share of the reachable candidate views
(the planners' own candidate set V, :func:`~atap.planning.candidates.view_candidates`, centred on the
target's GT bounding-box centre; reachability by the simulated Panda: IK, accuracy, joint limits and
arm collisions) that *expose* the affordance.

A view exposes the affordance when at least ``EXPOSED_SHARE`` (50 %) of the GT affordance points that
one view can see are visible from it in the full scene (``sim.gt_visibility`` test: in the image, the
segment camera → point unoccluded by any GT mesh). "That one view can see" is V_ref*, the most GT
affordance points visible from any candidate view with the affordance part rendered alone. The
normaliser is V_ref* and not all the part's points because the part hides its own far side: no single
view sees more than about 60 % of a closed handle or loop, so 50 % of all points would call
unoccluded views "not exposing". Bins (fixed before any method ran on them): hard < 0.15,
moderate 0.15–0.4, easy > 0.4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atap.geometry.transforms import apply
from atap.planning.candidates import view_candidates
from atap.planning.config import PlannerConfig
from atap.sim.gt_visibility import affordance_scene, full_scene, visible_points

EXPOSED_SHARE = 0.5  #: a view exposes the affordance when it sees this share of V_ref* (see module doc)
VAFF_BINS = {"hard": (0.0, 0.15), "moderate": (0.15, 0.4), "easy": (0.4, 1.0 + 1e-9)}  #: v_aff bins


def v_aff_bin(v_aff: float) -> str:
    """Name of the v_aff bin: "hard", "moderate" or "easy"."""
    for name, (lo, hi) in VAFF_BINS.items():
        if lo <= v_aff < hi:
            return name
    raise ValueError(f"v_aff={v_aff} outside [0, 1]")


@dataclass(frozen=True)
class ViewSpaceExposure:
    """v_aff of one scene and what it was computed from.

    visible: (M,) int GT affordance points visible (full scene) from each candidate; reachable: (M,) bool;
    ref_points: V_ref*; v_aff: exposing reachable candidates / reachable candidates (0 when none is
    reachable or V_ref* is 0)."""

    visible: np.ndarray
    reachable: np.ndarray
    ref_points: int

    @property
    def v_aff(self) -> float:
        n_ok = int(self.reachable.sum())
        return float((self.exposing & self.reachable).sum() / n_ok) if n_ok else 0.0

    @property
    def bin(self) -> str:
        return v_aff_bin(self.v_aff)

    @property
    def exposing(self) -> np.ndarray:
        """(M,) bool: candidates that expose the affordance (reachable or not)."""
        return self.visible >= EXPOSED_SHARE * self.ref_points if self.ref_points else np.zeros(len(self.visible), bool)

    def summary(self) -> dict:
        """JSON-able counts for a results row."""
        return {"v_aff": round(self.v_aff, 4), "v_aff_bin": self.bin, "n_candidates": int(len(self.visible)),
                "n_reachable": int(self.reachable.sum()), "n_exposing": int((self.exposing & self.reachable).sum()),
                "ref_points": int(self.ref_points)}


def target_center(world, target_id: int) -> np.ndarray:
    """(3,) centre of the target's GT mesh bounding box at its current pose (base frame). GT."""
    v = apply(world.object_pose(target_id), world.model(target_id).mesh.vertices)
    return 0.5 * (v.min(axis=0) + v.max(axis=0))


def view_space_exposure(world, target_id: int, cfg: PlannerConfig | None = None) -> ViewSpaceExposure:
    """v_aff of the scene in ``world`` for the target ``target_id`` (see module doc). Reads GT; the arm's
    joint state is left unchanged."""
    cfg = PlannerConfig() if cfg is None else cfg
    cands = view_candidates(target_center(world, target_id), cfg)
    reachable = np.array([r.ok for r in world.check_camera_poses(cands)], bool)
    pts = world.affordance_points_world(target_id)
    K, shape = world.K, (world.cfg.height, world.cfg.width)
    alone, full = affordance_scene(world, target_id), full_scene(world)
    ref = max((int(visible_points(pts, alone, T, K, shape).sum()) for T in cands), default=0)
    visible = np.array([visible_points(pts, full, T, K, shape).sum() for T in cands], int)
    return ViewSpaceExposure(visible=visible, reachable=reachable, ref_points=ref)
