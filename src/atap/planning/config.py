"""Configuration of the affordance-targeted NBV planner (paper Sec. IV.C, defaults from Sec. V).

Also holds :class:`PlanningInputError`, the typed error the planning kernels raise on malformed
inputs (weights, masks, poses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from atap.config_io import DictConfig
from atap.errors import AtapError, ConfigError


class PlanningInputError(AtapError, ValueError):
    """An input to a planning kernel has the wrong shape or value (weights, masks, poses)."""


@dataclass(frozen=True)
class PlannerConfig(DictConfig):
    """Parameters of view candidates, verification, NBV scoring and termination."""

    n_candidates: int = 128
    """|V|: number of candidate views sampled on the sphere around the target centroid."""

    radius: float = 0.5
    """r (m): radius of the candidate sphere centred at the target centroid."""

    min_elevation_deg: float = 15.0
    """Lowest candidate elevation above the horizontal plane through the target centroid (deg).
    Keeps views from grazing the table; candidates are spread by a Fibonacci spiral over the cap
    between this elevation and the zenith."""

    table_z: float = 0.0
    """Table-top height in the base frame (m); the sim puts it at z = 0."""

    min_camera_height: float = 0.05
    """Margin (m): every candidate camera centre satisfies z >= table_z + min_camera_height. When the
    target centroid is low, the effective minimum elevation is raised until this holds, so exactly
    n_candidates candidates are always produced."""

    w_c: float = 0.3
    """w_c: weight of the motion cost c_move in the NBV score (Eq. v*)."""

    T: int = 5
    """T: maximum viewpoint budget (view adjustments after the initial observation)."""

    eps_d: float = 0.005
    """ε_d (m): depth-consistency tolerance |z_proj − D(u, v)| <= ε_d for a point to be verified."""

    tau_r: float = 0.2
    """τ_r: terminate only if the unverified ratio r_t < τ_r (and H_t < τ_H)."""

    tau_H: float = 0.1
    """τ_H (nats): terminate only if the hypothesis entropy H_t < τ_H (and r_t < τ_r)."""

    r_t_scope: str = "consistent"
    """Which part of A^(k*) r_t counts: "all" (the paper's Eq., every predicted affordance point);
    "reachable" (the verified points plus the unverified ones some feasible, unvisited candidate
    view would see under h_k* and no frame has seen through; the underside on the table, faces
    behind fixed clutter and refuted points, which no view can verify, are left out); or
    "consistent" (default: "reachable", also leaving out the points an acquired frame should have
    seen under h_k* but measured a surface more than ε_d in front of: the depth contradicts h_k*
    there from either side, so no later view verifies them under it). With "all", flat objects never
    reach r_t < τ_r. With nothing verified, r_t is 1 in the last two scopes (never "verified")."""

    eps: float = 1e-6
    """ε: stability constant in q_ver's denominator |A| + ε, in r_t, and the clip of q̄ to
    [ε, 1 − ε] in the denominators of w⁺ / w⁻."""

    motion_w_trans: float = 0.5
    """Weight of the normalised translation ||t_v − t_cur|| / motion_trans_scale in c_move."""

    motion_w_rot: float = 0.5
    """Weight of the normalised geodesic rotation angle θ / motion_rot_scale in c_move."""

    motion_trans_scale: float | None = None
    """Translation normaliser (m); None = 2 r (the largest chord of the candidate sphere), so
    c_move is in [0, 1] between views on the sphere with the default weights."""

    motion_rot_scale: float = math.pi
    """Rotation normaliser (rad): the largest geodesic angle, π."""

    visibility_tol: float = 0.004
    """Ray tolerance (m): a point counts as unoccluded when the first hit along the camera ray is
    no more than this before the point. Lets a point on the hypothesis mesh not occlude itself,
    while a point on the far side of the mesh (≥ tol behind the front surface) stays occluded."""

    near: float = 0.05
    """Near clip (m): points with camera depth z < near are outside the view frustum."""

    far: float = 2.0
    """Far clip (m): points with camera depth z > far are outside the view frustum (sensor range)."""

    visited_tol_m: float = 0.03
    """Candidates closer than this (m) to an acquired camera position (and within visited_tol_deg of its
    optical axis) are dropped from V_t: re-taking a view adds no new evidence."""
    visited_tol_deg: float = 10.0
    """Angular tolerance (deg) of the visited-view test."""

    def __post_init__(self) -> None:
        self.validate()

    @property
    def trans_scale(self) -> float:
        """Effective translation normaliser of c_move (m)."""
        return 2.0 * self.radius if self.motion_trans_scale is None else float(self.motion_trans_scale)

    def validate(self) -> "PlannerConfig":
        """Raise ConfigError (with a fix hint) on an out-of-range value; returns self."""
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ConfigError(f"PlannerConfig: {msg}")

        need(isinstance(self.n_candidates, int) and self.n_candidates >= 1,
             f"n_candidates must be an int >= 1 (paper: 128), got {self.n_candidates!r}")
        need(isinstance(self.T, int) and self.T >= 0, f"T must be an int >= 0 (paper: 5), got {self.T!r}")
        for name in ("radius", "eps_d", "eps", "motion_rot_scale", "near", "far"):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
                 f"{name} must be a finite number > 0, got {v!r}")
        for name in ("w_c", "tau_r", "tau_H", "motion_w_trans", "motion_w_rot", "visibility_tol",
                     "min_camera_height"):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
                 f"{name} must be a finite number >= 0, got {v!r}")
        need(isinstance(self.table_z, (int, float)) and math.isfinite(self.table_z),
             f"table_z must be a finite number, got {self.table_z!r}")
        need(isinstance(self.min_elevation_deg, (int, float)) and -90.0 < self.min_elevation_deg < 90.0,
             f"min_elevation_deg must be in (-90, 90), got {self.min_elevation_deg!r}")
        need(self.r_t_scope in ("all", "reachable", "consistent"),
             f"r_t_scope must be 'all' (paper), 'reachable' or 'consistent', got {self.r_t_scope!r}")
        need(self.eps < 0.5, f"eps must be < 0.5 so that [eps, 1 - eps] is an interval, got {self.eps}")
        need(self.near < self.far, f"near ({self.near}) must be < far ({self.far})")
        need(self.far > self.radius, f"far ({self.far}) must exceed radius ({self.radius}) or the target is never in range")
        if self.motion_trans_scale is not None:
            v = self.motion_trans_scale
            need(isinstance(v, (int, float)) and math.isfinite(v) and v > 0,
                 f"motion_trans_scale must be None (= 2 r) or a number > 0, got {v!r}")
        return self

