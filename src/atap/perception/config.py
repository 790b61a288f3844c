"""Configuration of the perception stages (paper Sec. IV.B–C; defaults from Sec. V).

One frozen dataclass per stage, each field documented by the docstring under it, plus
:class:`PerceptionConfig` bundling them. Every class validates itself on construction
(``ConfigError`` naming the field and its allowed range) and round-trips through JSON-able dicts
(``to_dict`` / ``from_dict``), so a results row says exactly what produced it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.perception.depth_filter import DepthFilterConfig

#: Paper defaults of the affordance-score threshold γ per target category (Sec. V).
DEFAULT_GAMMA: dict[str, float] = {"mug": 0.4, "knife": 0.2, "scissors": 0.05}


def _need(cls: str, cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{cls}: {msg}")


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_range(cls: str, obj: Any, name: str, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, integer: bool = False, allow_none: bool = False) -> None:
    """Check ``obj.name`` is a finite number (int when ``integer``) in the given range."""
    v = getattr(obj, name)
    if v is None and allow_none:
        return
    rng = f"{'(' if lo_open else '['}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    kind = "an int" if integer else "a finite number"
    ok = (isinstance(v, int) and not isinstance(v, bool)) if integer else _num(v)
    if ok:
        ok = (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or v <= hi)
    _need(cls, ok, f"{name} must be {kind} in {rng}{' or None' if allow_none else ''}, got {v!r}")


@dataclass(frozen=True)
class CloudConfig(DictConfig):
    """Target cloud P_obs (Eq. 1) and occluder boxes B_t."""

    voxel_size: float = 0.004
    """Voxel edge (m) of the accumulated target cloud; one point (the first seen) per voxel."""

    min_valid_pixels: int = 10
    """Fewest valid target-mask depth pixels a frame must give; fewer raise EmptyMaskError.
    A 3-pixel mask carries no usable shape (a plane needs 3, a circle fit ≥ 5 well-spread points)."""

    table_height: float | None = 0.0
    """Support-plane height in the base frame (m) if known (the sim's table top is z = 0), else
    None. Target points at z < table_height + table_margin are clipped (mask bleed onto the table)."""

    table_margin: float = 0.003
    """Clip margin (m) above ``table_height``."""

    max_depth: float = 3.0
    """Depth readings beyond this (m) are treated as invalid (sensor range)."""

    working_width: int = 360
    """Working resolution (px wide): each frame, once its flying pixels are filtered at the camera's
    resolution, is decimated (block median of depth, librealsense's decimation filter) to at most this
    width, and everything after (veil filter, segmentation, target cloud, occluders, shape prior,
    registration, verification, view scoring, grasps) runs on it. A 1080x720 camera gives 360x240 blocks
    of 3x3 pixels, whose median depth also averages the sensor noise."""

    occluder_min_pixels: int = 10
    """Non-target masks with fewer valid pixels make no occluder box."""

    occluder_oriented: bool = True
    """True: boxes are yaw-oriented by a PCA of the points' xy (z stays up); False: axis-aligned
    in the base frame."""

    occluder_extend_to_table: bool = False
    """Extend each box down to the support plane (what hides below a seen top is occupied). Off by
    default: for overhanging clutter (a plate on a stand, a shelf) the extended box fills the free
    space under the overhang and hides every view of an affordance beneath it (measured: ATAP's
    affordance visibility on fully occluded mug scenes fell far below random views with it on)."""

    occluder_percentile: float = 1.0
    """Robust extent: box faces at the p / 100 − p percentiles of the points (mask-edge outliers)."""

    occluder_merge_gap: float = 0.01
    """Boxes from different views whose (gap-inflated) footprints overlap are the same object:
    their points are pooled and the box refit."""

    def __post_init__(self) -> None:
        c = type(self).__name__
        _check_range(c, self, "voxel_size", 0.0, 0.1, lo_open=True)
        _check_range(c, self, "min_valid_pixels", 3, None, integer=True)
        _check_range(c, self, "table_height", allow_none=True)
        _check_range(c, self, "table_margin", 0.0, 0.1)
        _check_range(c, self, "max_depth", 0.0, None, lo_open=True)
        _check_range(c, self, "working_width", 8, None, integer=True)
        _check_range(c, self, "occluder_min_pixels", 1, None, integer=True)
        _check_range(c, self, "occluder_percentile", 0.0, 20.0)
        _check_range(c, self, "occluder_merge_gap", 0.0, 0.5)
        for b in ("occluder_oriented", "occluder_extend_to_table"):
            _need(c, isinstance(getattr(self, b), bool), f"{b} must be a bool, got {getattr(self, b)!r}")


@dataclass(frozen=True)
class ShapePriorConfig(DictConfig):
    """Shape prior (offline substitute for SAM 3D): a category-parametric generative family."""

    method: str = "parametric"
    """Registry id of the prior (see ``atap.perception.shape_prior.SHAPE_PRIORS``)."""

    n_points: int = 2500
    """N: uniform surface samples of the completed mesh (P̂_comp)."""

    n_draws: int = 1
    """Completions per update: 1 = the fitted/prior-mean shape; more add draws of the unfitted
    parameters (handle size, …) from the category prior."""

    seed: int = 0
    """Seed of the prior's numpy Generator (surface sampling, draws)."""

    free_space_check: bool = True
    """Reject fitted sizes whose surface would lie in observed free space (shrink instead)."""

    truncation_sigma: float | None = 1.0
    """A flat tool (knife, scissors) observed shorter than its category's mean length minus this many std
    may be cut off by an occluder: the prior-length tool is also fitted with the observed part at
    either end (``atap.perception.category_models.flat_fits``); None = never."""

    def __post_init__(self) -> None:
        c = type(self).__name__
        _need(c, isinstance(self.method, str) and bool(self.method), f"method must be a non-empty str, got {self.method!r}")
        _check_range(c, self, "n_points", 200, 100000, integer=True)
        _check_range(c, self, "n_draws", 1, 16, integer=True)
        _check_range(c, self, "seed", 0, None, integer=True)
        _need(c, isinstance(self.free_space_check, bool), f"free_space_check must be a bool, got {self.free_space_check!r}")
        _check_range(c, self, "truncation_sigma", 0.0, None, allow_none=True)


@dataclass(frozen=True)
class RegistrationConfig(DictConfig):
    """Multi-hypothesis registration, ghost points, Eqs. (3)–(5), merging and pruning."""

    K: int = 3
    """K: number of registration hypotheses kept (top-K distinct affordance placements)."""

    lambda_G: float = 0.3
    """λ_G: weight of the ghost ratio G_k in ρ_k (Eq. 3)."""

    lambda_R: float = 0.5
    """λ_R (1/m): weight of the inlier RMSE R_k in ρ_k (Eq. 3)."""

    sigma_scale: float = 0.5
    """σ_ρ = max(sigma_scale · (max ρ − min ρ), sigma_floor) (Eq. 4; paper 0.5)."""

    sigma_floor: float = 0.01
    """Floor of the adaptive temperature σ_ρ (Eq. 4; paper 0.01)."""

    n_yaw: int = 36
    """Coarse sweep: rotations about the completion's sweep axis (36 → 10° steps)."""

    flips: bool = True
    """Also try each sweep pose flipped 180° about the canonical long (x) axis (upside down)."""

    n_fine: int = 8
    """Coarse candidates refined by ICP: the best coarse ρ first, skipping poses whose affordance
    centroid is within merge_tol / 2 of an already chosen one (distinct starts)."""

    coarse_points: int = 600
    """Completion points used to score coarse poses (a fixed-seed subsample)."""

    max_obs_points: int = 2000
    """Observed points used by registration (a fixed-seed subsample of the accumulated cloud)."""

    inlier_dist: float = 0.008
    """τ (m): an observed point is an inlier when a registered completion point lies within τ.
    Defines F_k (fraction of OBSERVED points that are inliers) and R_k (their RMSE)."""

    icp_max_iter: int = 25
    """Maximum scaled-ICP (Umeyama) iterations per hypothesis."""

    icp_start_dist: float = 0.025
    """ICP correspondence distance (m) of the first iteration, shrunk geometrically to inlier_dist."""

    icp_tol: float = 2e-4
    """ICP stops when the pose changes by less than this (m, on the completion's extent)."""

    scale_min: float = 0.85
    """Lower bound of α (the completion is already fitted to the observation, so α ≈ 1)."""

    scale_max: float = 1.15
    """Upper bound of α."""

    ghost_support_radius: float = 0.005
    """A completed point has 3D support when an observed point lies within this (m); at least
    ``ghost_sigma_k`` σ of the measured depth noise. 5 mm: below the 5–15 mm by which a knife's handle
    stands above its blade, so a handle imagined on the blade is refuted by the blade it hides."""

    ghost_depth_margin: float = 0.005
    """Free-space conflict: the point projects onto valid depth D in some frame with z < D − margin (m);
    at least ``ghost_sigma_k`` σ of the measured depth noise."""

    ghost_sigma_k: float = 2.0
    """The ghost test's margins are at least this many σ of the frames' depth noise, measured on the table
    (:func:`atap.perception.depth_noise.frames_depth_sigma`): a noisier sensor widens them. 2: the free-space
    test compares with the window's nearest depth, so noise alone rarely makes a surface point look
    seen-through; what the margin must absorb is the registered surface's error, which grows with the
    observed points' scatter (σ) and the prior's shape error (the 5 mm floors)."""

    ghost_window: int = 3
    """Odd pixel window: D is the MIN depth over this window (NaN counts as unknown), so points
    next to depth edges are not called free-space conflicts."""

    merge_tol: float = 0.02
    """Two hypotheses place the affordance at the same location (and merge) when their A^(k)
    centroids are within merge_tol AND their mean symmetric nearest-neighbour distance is too (m)."""

    prune_delta_rho: float = 0.03
    """Refutation by fit: drop hypotheses with ρ_best − ρ_k > prune_delta_rho (e.g. 3% more of the
    observed points unexplained: a mug handle is 5-10% of the mug's visible points, so a view that
    shows it must be able to refute placements that leave it unexplained; ICP noise is < 1%).
    0 keeps only ties; inf disables."""

    prune_affordance_ghost: float = 0.25
    """Refutation by free space: drop hypotheses with more than this fraction of their affordance
    points A^(k) in observed free space (the camera saw through them). 1 disables."""

    seed: int = 0
    """Seed of the Generator that subsamples the observed / completed points (determinism)."""

    tie_rho: float = 0.002
    """Hypotheses with ρ within tie_rho of the best are equally plausible (numerical noise of F, G,
    R); they are merged first, most central affordance placement first (see hypotheses.py)."""

    def __post_init__(self) -> None:
        c = type(self).__name__
        _check_range(c, self, "K", 1, 64, integer=True)
        _check_range(c, self, "lambda_G", 0.0, None)
        _check_range(c, self, "lambda_R", 0.0, None)
        _check_range(c, self, "sigma_scale", 0.0, None, lo_open=True)
        _check_range(c, self, "sigma_floor", 0.0, None, lo_open=True)
        _check_range(c, self, "n_yaw", 1, 720, integer=True)
        _need(c, isinstance(self.flips, bool), f"flips must be a bool, got {self.flips!r}")
        _check_range(c, self, "n_fine", 1, 256, integer=True)
        _check_range(c, self, "coarse_points", 50, 100000, integer=True)
        _check_range(c, self, "max_obs_points", 50, 1000000, integer=True)
        _check_range(c, self, "inlier_dist", 0.0, 0.2, lo_open=True)
        _check_range(c, self, "icp_max_iter", 0, 1000, integer=True)
        _check_range(c, self, "icp_start_dist", 0.0, 0.5, lo_open=True)
        _check_range(c, self, "icp_tol", 0.0, None, lo_open=True)
        _check_range(c, self, "scale_min", 0.0, 1.0, lo_open=True)
        _check_range(c, self, "scale_max", 1.0, 10.0)
        _check_range(c, self, "ghost_support_radius", 0.0, 0.2, lo_open=True)
        _check_range(c, self, "ghost_depth_margin", 0.0, 0.5)
        _check_range(c, self, "ghost_sigma_k", 0.0, 20.0)
        _check_range(c, self, "ghost_window", 1, 15, integer=True)
        _need(c, self.ghost_window % 2 == 1, f"ghost_window must be odd, got {self.ghost_window}")
        _check_range(c, self, "merge_tol", 0.0, 1.0)
        _need(c, isinstance(self.prune_delta_rho, (int, float)) and self.prune_delta_rho >= 0,
              f"prune_delta_rho must be a number in [0, inf], got {self.prune_delta_rho!r}")
        _check_range(c, self, "prune_affordance_ghost", 0.0, 1.0)
        _check_range(c, self, "tie_rho", 0.0, None)
        _check_range(c, self, "seed", 0, None, integer=True)
        _need(c, self.icp_start_dist >= self.inlier_dist,
              f"icp_start_dist ({self.icp_start_dist}) must be >= inlier_dist ({self.inlier_dist})")

    def to_dict(self) -> dict:
        d = super().to_dict()
        if math.isinf(d["prune_delta_rho"]):
            d["prune_delta_rho"] = "inf"  # strict JSON has no Infinity
        return d

    @classmethod
    def from_dict(cls, d: dict):
        if isinstance(d, dict) and d.get("prune_delta_rho") == "inf":
            d = {**d, "prune_delta_rho": math.inf}
        return super().from_dict(d)


@dataclass(frozen=True)
class AffordanceConfig(DictConfig):
    """Affordance prediction (offline substitute for GEAL) and Eq. (2)'s threshold γ."""

    method: str = "part_label"
    """Registry id of the predictor (see ``atap.perception.affordance.AFFORDANCE_PREDICTORS``)."""

    gamma: dict = field(default_factory=lambda: dict(DEFAULT_GAMMA))
    """γ per target category: A_t^(k) keeps completion points with s_j ≥ γ (Eq. 2)."""

    default_gamma: float = 0.4
    """γ for categories missing from ``gamma``."""

    boundary_length: float = 0.004
    """Length scale ℓ (m) of the score's decay off the named part: s = exp(−(d / ℓ)²) at distance
    d from the part, so s ≥ 0.4 only within ≈ 0.96 ℓ of it and s < 0.01 beyond ≈ 2.1 ℓ."""

    def gamma_for(self, category: str) -> float:
        """γ of ``category`` (``default_gamma`` when not listed)."""
        return float(self.gamma.get(category, self.default_gamma))

    def __post_init__(self) -> None:
        c = type(self).__name__
        _need(c, isinstance(self.method, str) and bool(self.method), f"method must be a non-empty str, got {self.method!r}")
        _need(c, isinstance(self.gamma, dict), f"gamma must be a dict category -> float, got {self.gamma!r}")
        for k, v in self.gamma.items():
            _need(c, isinstance(k, str) and _num(v) and 0.0 <= v <= 1.0,
                  f"gamma[{k!r}] must be a number in [0, 1], got {v!r}")
        _check_range(c, self, "default_gamma", 0.0, 1.0)
        _check_range(c, self, "boundary_length", 0.0, 0.1, lo_open=True)


@dataclass(frozen=True)
class PerceptionConfig(DictConfig):
    """All perception stages."""

    cloud: CloudConfig = field(default_factory=CloudConfig)
    """Target cloud and occluder boxes."""

    shape_prior: ShapePriorConfig = field(default_factory=ShapePriorConfig)
    """Shape completion."""

    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    """Registration hypotheses, Eqs. (3)–(5)."""

    affordance: AffordanceConfig = field(default_factory=AffordanceConfig)
    """Affordance scores and γ."""

    depth_filter: DepthFilterConfig = field(default_factory=DepthFilterConfig)
    """Flying-pixel and speckle removal applied to each frame before segmentation."""

    _STAGES = {"cloud": CloudConfig, "shape_prior": ShapePriorConfig,
               "registration": RegistrationConfig, "affordance": AffordanceConfig,
               "depth_filter": DepthFilterConfig}

    def __post_init__(self) -> None:
        for name, cls in self._STAGES.items():
            v = getattr(self, name)
            _need("PerceptionConfig", isinstance(v, cls), f"{name} must be a {cls.__name__}, got {type(v).__name__}")
