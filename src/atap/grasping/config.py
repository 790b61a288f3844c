"""Configuration of the grasping stage: the antipodal generator and the Q(g) ranking (Sec. IV.D).

The dataclasses are JSON-able (``to_dict`` / ``from_dict`` of :class:`atap.config_io.DictConfig`), so
a results row can say exactly which settings produced a grasp. Invalid values raise :class:`atap.errors.ConfigError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.robot import PANDA_MAX_OPENING


def _positive(name: str, value, allow_zero: bool = False) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}={value!r}: must be a finite number {bound}")


def _int_at_least(name: str, value, low: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise ConfigError(f"{name}={value!r}: must be an int >= {low}")


@dataclass(frozen=True)
class AntipodalConfig(DictConfig):
    """Settings of :class:`atap.grasping.antipodal.AntipodalGraspGenerator` (the offline stand-in
    for AnyGrasp, whose score s_AG it replaces with the documented quality ``s``)."""

    voxel_size: float = 0.003
    """Target cloud downsampling voxel edge (m) before normals and pair search; 0 disables."""
    normal_radii: tuple[float, ...] = (0.006, 0.01)
    """Open3D ``KDTreeSearchParamHybrid`` radii (m) for PCA normals; with several, each point keeps the
    scale of lowest surface variation (small for thin tubes such as handles, large for two-sheet walls)."""
    normal_max_nn: int = 30
    """Open3D ``KDTreeSearchParamHybrid`` max neighbours for PCA normals."""
    n_contacts: int = 1000
    """Number of first contacts p1 sampled from the (downsampled) target cloud (rng, no replacement)."""
    friction_coef: float = 0.5
    """Coulomb friction coefficient mu; both normals must lie within atan(mu) of the contact line."""
    closing_axis: str = "bisector"
    """Closing line from p1: "normal" (along -n1) or "bisector" (of -n1 and the opposite normal)."""
    min_contact_distance: float = 0.002
    """Smallest |p1 - p2| (m): hits closer than this along -n1 are p1's own surface patch."""
    width_margin: float = 0.01
    """Opening added to |p1 - p2| (m): width = |p1 - p2| + margin (margin/2 clearance per finger)."""
    max_opening: float = PANDA_MAX_OPENING
    """Largest finger opening (m); contact pairs need |p1 - p2| <= max_opening - width_margin."""
    cast_radius: float = 0.004
    """Radius (m) of the line neighbourhood around the ray p1 - t n1 that counts as a hit (>= voxel_size)."""
    approach_step_deg: float = 30.0
    """Step (deg) of the approach rotation about the closing axis y."""
    max_approach_angle_deg: float = 90.0
    """Largest deviation (deg) of the approach z from the preferred approach projected onto the plane ⊥ y."""
    preferred_approach: tuple[float, float, float] = (0.0, 0.0, -1.0)
    """Preferred approach direction z in the base frame (default straight down: from above)."""
    camera_approach_weight: float = 0.5
    """Weight of the direction from the nearest given camera to the grasp centre, blended into the preference."""
    grasp_depths: tuple[float, ...] = (0.0,)
    """Contact-midpoint positions along +z of the grasp frame (m) to try: 0 = midpoint at the frame origin
    (between the fingertip pads); -0.01 = 1 cm deeper toward the palm. Origin = midpoint - depth * z."""
    max_grasps_per_pair: int = 2
    """Collision-free approaches kept per contact pair (most preferred first)."""
    table_height: float = 0.0
    """Height (m) of the support plane in the base frame (the table top is z = 0 in atap scenes)."""
    table_margin: float = 0.005
    """Clearance (m) every hand-box corner must keep above the table plane."""
    table_point_tolerance: float = 0.005
    """Scene points below table_height + this (m) are the table itself: handled by the plane test and
    dropped from the point collision test."""
    collision_padding: float = 0.002
    """Inflation (m) of the finger and palm boxes in the point collision test."""
    approach_clearance: float = 0.05
    """Pre-grasp retreat (m): the palm box is extended this far back along -z (swept approach volume)."""
    collision_voxel_size: float = 0.004
    """Scene cloud downsampling voxel (m) for the collision test; 0 disables."""
    scene_crop_radius: float = 0.3
    """Scene points farther (m, per axis) than this from the target's bounding box are ignored."""
    min_support_points: int = 3
    """Fewest target points between the fingers (closing region) for a grasp to be kept."""
    support_points_ref: int = 20
    """Target points between the fingers at which the support term saturates at 1."""
    width_headroom_ref: float = 0.02
    """Opening headroom (m) max_opening - width at which the width term saturates at 1."""
    quality_weights: tuple[float, float, float] = (0.6, 0.25, 0.15)
    """Weights (friction, support, width) of the quality s; non-negative, summing to 1."""
    min_target_points: int = 30
    """Fewer valid target points than this raise PerceptionError (observe more of the target)."""
    max_grasps: int | None = None
    """Keep at most this many grasps (highest s first); None keeps all. Truncation can drop grasps on
    thin parts (e.g. handles) that win only after affordance ranking, so leave None for TOG."""
    chunk_elements: int = 2_000_000
    """Memory knob: largest (grasps x points) block evaluated at once."""

    def __post_init__(self) -> None:
        for name in ("friction_coef", "min_contact_distance", "max_opening", "cast_radius",
                     "approach_step_deg", "width_headroom_ref", "scene_crop_radius"):
            _positive(name, getattr(self, name))
        for name in ("voxel_size", "width_margin", "max_approach_angle_deg", "camera_approach_weight",
                     "table_margin", "table_point_tolerance", "collision_padding", "approach_clearance",
                     "collision_voxel_size"):
            _positive(name, getattr(self, name), allow_zero=True)
        radii = tuple(self.normal_radii) if isinstance(self.normal_radii, (tuple, list)) else (self.normal_radii,)
        if len(radii) == 0:
            raise ConfigError("normal_radii: give at least one radius (m), e.g. (0.006, 0.01)")
        for r in radii:
            _positive("normal_radii[i]", r)
        if not (isinstance(self.table_height, (int, float)) and math.isfinite(self.table_height)):
            raise ConfigError(f"table_height={self.table_height!r}: must be a finite number (m)")
        if self.max_opening > PANDA_MAX_OPENING + 1e-9:
            raise ConfigError(f"max_opening={self.max_opening}: exceeds the Panda hand's {PANDA_MAX_OPENING} m")
        if self.max_opening - self.width_margin <= self.min_contact_distance:
            raise ConfigError(
                f"max_opening - width_margin = {self.max_opening - self.width_margin:.4f} m leaves no room above "
                f"min_contact_distance={self.min_contact_distance}; lower width_margin")
        if self.max_approach_angle_deg > 180.0:
            raise ConfigError(f"max_approach_angle_deg={self.max_approach_angle_deg}: must be <= 180")
        if self.closing_axis not in ("normal", "bisector"):
            raise ConfigError(f"closing_axis={self.closing_axis!r}: choose 'normal' or 'bisector'")
        _int_at_least("normal_max_nn", self.normal_max_nn, 3)
        _int_at_least("n_contacts", self.n_contacts, 1)
        _int_at_least("max_grasps_per_pair", self.max_grasps_per_pair, 1)
        _int_at_least("min_support_points", self.min_support_points, 0)
        _int_at_least("support_points_ref", self.support_points_ref, 1)
        _int_at_least("min_target_points", self.min_target_points, 2)
        _int_at_least("chunk_elements", self.chunk_elements, 1000)
        if self.max_grasps is not None:
            _int_at_least("max_grasps", self.max_grasps, 1)
        pa = tuple(self.preferred_approach)
        if len(pa) != 3 or not all(math.isfinite(float(v)) for v in pa) or math.hypot(*pa) < 1e-9:
            raise ConfigError(f"preferred_approach={self.preferred_approach!r}: must be a non-zero 3-vector")
        if len(self.grasp_depths) == 0 or not all(math.isfinite(float(d)) for d in self.grasp_depths):
            raise ConfigError(f"grasp_depths={self.grasp_depths!r}: must be a non-empty tuple of finite numbers (m)")
        w = tuple(self.quality_weights)
        if len(w) != 3 or any((not math.isfinite(float(v))) or v < 0 for v in w) or abs(sum(w) - 1.0) > 1e-6:
            raise ConfigError(f"quality_weights={self.quality_weights!r}: need 3 non-negative weights summing to 1")

    @property
    def max_contact_distance(self) -> float:
        """Largest |p1 - p2| (m) a pair may have: max_opening - width_margin."""
        return self.max_opening - self.width_margin


@dataclass(frozen=True)
class RankingConfig(DictConfig):
    """Settings of the task-oriented ranking Q(g) = λ1 s_AG + λ2 φ_cen + λ3 φ_near (Sec. IV.D)."""

    lambdas: tuple[float, float, float] = (0.6, 0.3, 0.1)
    """(λ1, λ2, λ3): weights of grasp quality s, centroid term φ_cen and nearest-point term φ_near."""
    sigma_c: float = 0.05
    """σ_c (m): distance scale of φ_cen = exp(-d_cen² / 2σ_c²)."""
    sigma_n: float = 0.01
    """σ_n (m): distance scale of φ_near = exp(-d_near² / 2σ_n²)."""
    affordance_gate: float | None = 0.01
    """Affordance-gated ranking: candidates whose contacts (the centre, for a generator without
    contacts) all lie within this distance (m) of A_ver rank before every other candidate, then by
    Q(g). None = the paper's plain Q(g) order (``--set ranking.affordance_gate=null``)."""
    top_k: int | None = None
    """Stop once this many feasible grasps are collected (feasible_fn is called lazily in Q order);
    None ranks and checks all."""
    max_feasibility_checks: int | None = None
    """Call feasible_fn on at most this many candidates (highest Q first); None = no limit."""

    def __post_init__(self) -> None:
        lam = tuple(self.lambdas)
        if len(lam) != 3 or any((not math.isfinite(float(v))) or v < 0 for v in lam) or sum(lam) <= 0:
            raise ConfigError(f"lambdas={self.lambdas!r}: need 3 non-negative weights with a positive sum "
                              "(paper: 0.6, 0.3, 0.1)")
        _positive("sigma_c", self.sigma_c)
        _positive("sigma_n", self.sigma_n)
        if self.affordance_gate is not None:
            _positive("affordance_gate", self.affordance_gate)
        if self.top_k is not None:
            _int_at_least("top_k", self.top_k, 1)
        if self.max_feasibility_checks is not None:
            _int_at_least("max_feasibility_checks", self.max_feasibility_checks, 1)


@dataclass(frozen=True)
class SingleViewConfig(DictConfig):
    """Settings of :class:`atap.grasping.single_view.SingleViewGraspGenerator`: grasps anchored at one
    observed target point (AnyGrasp / GPD style), width from the local cross-section, fingers checked
    against observed points and the free space the depth frames prove empty."""

    voxel_size: float = 0.003
    """Target cloud downsampling voxel edge (m) before normals and seeding; 0 disables."""
    normal_radius: float = 0.008
    """Open3D hybrid KD-tree radius (m) of the seed normals (the approach reference)."""
    n_seeds: int = 96
    """Seed points g is anchored at (rng, without replacement)."""
    focus_fraction: float = 0.75
    """Share of the seeds drawn within ``focus_radius`` of the focus points (the affordance the grasp
    will be ranked with) when the caller gives them; the rest are drawn from the whole target."""
    focus_radius: float = 0.02
    """Distance (m) from a focus point within which a target point may be a focus seed."""
    focus_rounds: int = 3
    """Seeding rounds, at most. While fewer than ``focus_min_grasps`` grasps have every contact within
    ``focus_gate`` of the focus points, another round draws ``focus_fraction`` × ``n_seeds`` new seeds from
    the focus region's unused points (where a tight layout admits a few hand poses only, one draw of
    seeds can miss them all). 1: one draw."""
    focus_gate: float = 0.01
    """Distance (m) within which every contact of a grasp lies from the focus points for it to count as
    on them (the ranking's ``affordance_gate``)."""
    focus_min_grasps: int = 1
    """On-focus grasps that end the seeding rounds."""
    tilt_deg: tuple[float, ...] = (0.0, 35.0, 70.0)
    """Approach tilts (deg) away from the seed's inward normal -n; each non-zero tilt at 4 azimuths."""
    n_closing_angles: int = 6
    """Closing axes per approach, evenly spaced over 180° in the plane ⊥ approach."""
    n_top_down: int = 0
    """Closing axes (evenly over 180°, horizontal) of a second family of poses at every seed whose approach
    is straight down, whatever the seed's normal (the top-down grasps of bin picking); 0: none. In a
    narrow well only such a pose, turned to within a few degrees of the well's long axis, fits the hand."""
    top_down_checks_per_seed: int = 4
    """Per seed, the top-down poses with the narrowest cut that go to the collision tests, besides the
    ``collision_checks_per_seed`` of the normal-relative family."""
    azimuth_frame: str = "world"
    """Where the tilt azimuths and closing angles start: "world" (a world axis ⊥ the seed normal) or
    "local" (the principal axis of the target points within ``local_frame_radius`` of the seed, as
    GPD's local reference frame: approaches along and across a handle, whatever its yaw)."""
    local_frame_radius: float = 0.02
    """Neighbourhood radius (m) of the "local" azimuth frame."""
    depths: tuple[float, ...] = (-0.007, 0.004, 0.016)
    """Distances (m) the fingertip-pad centre goes past the seed along the approach (AnyGrasp: 1–4 cm);
    negative keeps it short of the seed (the pad still reaches ``tip_extension`` further: low parts)."""
    table_depth_clamp: bool = False
    """A pose whose hand would go below the table (``table_margin``) is drawn back along its approach
    until it clears it, instead of being dropped, as long as it stays within the shallowest of
    ``depths``: on a low part (a ring or a handle lying flat) the fingers then reach as deep as the
    table allows. Poses of one seed and orientation that end at the same depth are kept once."""
    bin_size: float = 0.002
    """Bin (m) of the cross-section profile along the closing axis."""
    gap: float = 0.006
    """An empty run this long (m) along the closing axis ends the seed's cross-section."""
    width_margin: float = 0.012
    """Opening added to the cross-section width (m) (margin/2 clearance per finger)."""
    max_opening: float = PANDA_MAX_OPENING
    """Largest finger opening (m)."""
    min_section: float = 0.002
    """Narrowest cross-section (m) kept (thinner is a single noisy sheet)."""
    collision_padding: float = 0.002
    """Inflation (m) of the finger and palm boxes in the point collision test."""
    approach_clearance: float = 0.10
    """Swept volume (m) behind the palm along -z that must be clear: the travel from the pre-grasp
    (execution backs off 0.10 m, ``GraspExecConfig.pregrasp_offset``)."""
    free_eps: float = 0.004
    """A sample counts as seen free when some frame's depth lies this far (m) beyond it."""
    max_unknown: float = 0.5
    """Reject grasps whose finger volume is unknown (neither observed free nor occupied) above this share."""
    support_points_ref: int = 15
    """Target points between the fingers at which the support term saturates."""
    overlap_ref: float = 0.018
    """Extent (m) of the part along the approach between the fingers at which the overlap term saturates:
    the part fills the fingertip pad (2 × ``PandaHandGeometry.tip_extension``)."""
    quality_weights: tuple[float, float, float, float, float, float] = (0.2, 0.15, 0.1, 0.15, 0.4, 0.0)
    """Weights (known-free finger volume, support, head-on approach, narrowest closing axis, contact faces
    square to the closing axis, overlap with the pad) of s; sum 1."""
    success_model: str = ""
    """"" scores s as the weighted sum above; a packaged model name (``atap.grasping.success_model.MODELS_DIR``)
    or a .json path scores s as that model's p(success) of the same terms (learned from dev executions)."""
    collision_checks_per_seed: int = 12
    """Per seed, only the cuts with the best head-on + narrowest-axis score go to the (costly) collision
    and free-space tests."""
    contact_band: float = 0.004
    """Target points within this (m) of a run end are that contact's face (``q_antipodal``)."""
    imagined_contact_penalty: float = 0.1
    """Subtracted from s per contact that lies on an imagined (completion) point instead of an observed one."""
    max_per_seed: int = 2
    """Best grasps kept per seed."""
    table_height: float = 0.0
    """Support plane height (m) in the base frame."""
    table_margin: float = 0.004
    """Clearance (m) every hand-box corner keeps above the table plane."""
    table_point_tolerance: float = 0.005
    """Scene points below table_height + this (m) are the table (plane test, not point test)."""
    collision_voxel_size: float = 0.007
    """Collision cloud downsampling voxel (m); 0 disables."""
    scene_crop_radius: float = 0.15
    """Scene points farther (m, per axis) than this from the target's bounding box are ignored."""
    min_target_points: int = 30
    """Fewer valid target points than this raise PerceptionError."""
    chunk_elements: int = 500_000
    """Memory knob: largest (grasps x points) block evaluated at once."""

    def __post_init__(self) -> None:
        for name in ("normal_radius", "focus_radius", "focus_gate", "bin_size", "gap", "max_opening", "free_eps",
                     "scene_crop_radius", "local_frame_radius", "contact_band", "overlap_ref"):
            _positive(name, getattr(self, name))
        for name in ("voxel_size", "width_margin", "min_section", "collision_padding", "approach_clearance",
                     "imagined_contact_penalty",
                     "table_margin", "table_point_tolerance", "collision_voxel_size"):
            _positive(name, getattr(self, name), allow_zero=True)
        if self.max_opening > PANDA_MAX_OPENING + 1e-9:
            raise ConfigError(f"max_opening={self.max_opening}: exceeds the Panda hand's {PANDA_MAX_OPENING} m")
        if not 0.0 <= self.focus_fraction <= 1.0:
            raise ConfigError(f"focus_fraction={self.focus_fraction!r}: must be in [0, 1]")
        if self.azimuth_frame not in ("world", "local"):
            raise ConfigError(f"azimuth_frame={self.azimuth_frame!r}: use 'world' or 'local'")
        if not 0.0 <= self.max_unknown <= 1.0:
            raise ConfigError(f"max_unknown={self.max_unknown!r}: must be in [0, 1]")
        if not self.tilt_deg or any(not (0.0 <= float(t) < 90.0) for t in self.tilt_deg):
            raise ConfigError(f"tilt_deg={self.tilt_deg!r}: need tilts in [0, 90) degrees, e.g. (0, 35, 70)")
        if not self.depths or any(not (math.isfinite(float(d)) and abs(d) < 0.05) for d in self.depths):
            raise ConfigError(f"depths={self.depths!r}: need finite depths within ±0.05 m")
        for name, low in (("n_seeds", 1), ("n_closing_angles", 1), ("n_top_down", 0), ("collision_checks_per_seed", 1),
                          ("top_down_checks_per_seed", 1), ("support_points_ref", 1), ("max_per_seed", 1),
                          ("min_target_points", 2), ("chunk_elements", 1000), ("focus_rounds", 1),
                          ("focus_min_grasps", 1)):
            _int_at_least(name, getattr(self, name), low)
        w = tuple(self.quality_weights)
        if len(w) != 6 or any((not math.isfinite(float(v))) or v < 0 for v in w) or abs(sum(w) - 1.0) > 1e-6:
            raise ConfigError(f"quality_weights={self.quality_weights!r}: need 6 non-negative weights (known, "
                              "support, head, narrow, antipodal, overlap) summing to 1")
