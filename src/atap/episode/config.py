"""ATAPConfig: every stage's config in one JSON-able object, with ``section.field=value`` overrides."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from atap.config_io import DictConfig, apply_overrides, dict_hash, read_yaml_mapping
from atap.errors import ConfigError
from atap.grasping.config import AntipodalConfig, RankingConfig, SingleViewConfig
from atap.grasping.gripper import HANDS
from atap.perception.config import PerceptionConfig
from atap.perception.segmenter_config import GeometricSegmenterConfig
from atap.planning.baselines import GroundingConfig
from atap.planning.config import PlannerConfig
from atap.planning.recon import ReconConfig


@dataclass(frozen=True)
class OracleConfig(DictConfig):
    """Stopping rule of the ``oracle-nbv`` bound (its planner lives in :mod:`atap.episode.oracle`)."""

    seen_fraction: float = 0.8
    """Stop once this fraction of the GT affordance points has been visible in an acquired frame."""

    def __post_init__(self) -> None:
        if not 0.0 < self.seen_fraction <= 1.0:
            raise ConfigError(f"OracleConfig: seen_fraction must be in (0, 1], got {self.seen_fraction!r}")


@dataclass(frozen=True)
class ATAPConfig(DictConfig):
    """Configuration of an ATAP session (and of each benchmark method built on it)."""

    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    """Target cloud, shape prior, registration (K, λ_G, λ_R), affordance (γ)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """NBV candidates, verification ε_d, score weights, termination τ_r, τ_H, T."""
    single_view: SingleViewConfig = field(default_factory=SingleViewConfig)
    """Default grasp generator (single-view proposals: one observed contact region)."""
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)
    """Grasp generator "antipodal" (needs both opposite faces observed or imagined)."""
    ranking: RankingConfig = field(default_factory=RankingConfig)
    """Q(g) weights λ1..λ3 and σ_c, σ_n."""
    recon: ReconConfig = field(default_factory=ReconConfig)
    """Baseline ``recon-nbv``: TSDF grid, ray subsampling, minimum gain."""
    grounding: GroundingConfig = field(default_factory=GroundingConfig)
    """Baselines ``fixed-view`` / ``semantic-nbv``: visible-affordance grounding."""
    oracle: OracleConfig = field(default_factory=OracleConfig)
    """Bound ``oracle-nbv``: its stopping rule."""
    task_parser: str = "keyword"
    """Task parser id: "keyword" (offline knowledge base) or "chat" (OpenAI-compatible endpoint)."""
    mask_provider: str = "geometric"
    """Mask provider id: "geometric" (perception only: support plane, RGB-D segments, target chosen by the
    category's shape-prior fit; the benchmark default, as on a real robot) or "sim" (the simulator's
    segmentation: perfect masks, an ablation)."""
    segmenter: GeometricSegmenterConfig = field(default_factory=GeometricSegmenterConfig)
    """The ``geometric`` mask provider: support plane, colour-conditioned clustering, target choice and
    tracking (e.g. ``--set segmenter.max_chroma=0.04``); unused with ``mask_provider=sim``."""
    grasp_generator: str = "single-view"
    """Grasp generator id: "single-view" (configured by ``single_view``), "antipodal" (by ``antipodal``)
    or "contact-graspnet" (extra ``cgn``, by ``grasp_generator_options``)."""
    grasp_generator_options: dict = field(default_factory=dict)
    """Keyword config of a non-antipodal grasp generator (e.g. ContactGraspNetConfig fields)."""
    hand: str = "auto"
    """The gripper the grasps are planned for (``atap.grasping.gripper.HANDS``): "panda" (pybullet_data's
    Panda finger hull: the whole finger touches) or "panda_v2" (ManiSkill3's: only the rubber tips touch).
    "auto" takes the simulated world's own hand (PyBullet "panda", ManiSkill3 "panda_v2"), and "panda"
    outside a simulated world; on a real robot, name its hand."""
    grasp_completion_radius: float = 0.02
    """Imagination in the grasp: the best hypothesis' registered completion points within this
    distance (m) of the affordance used for grasping join the grasp cloud as imagined surface (0
    disables: observed geometry only, as the paper's AnyGrasp; method ``atap-observed-grasp``). They
    supply the unseen side of a part: its far contact, its cross-section width, finger collisions."""
    grasp_completion_gap: float = 0.008
    """Completion points closer than this (m) to an observed target point are dropped, so the
    completion only fills surfaces the views missed (no doubled, misregistered sheets)."""
    hypothesis_grasp_weight: float = 0.5
    """λ_H: each candidate's quality becomes (1 − λ_H) s + λ_H q_H, q_H its hypothesis-weighted quality
    across the K registered completions (``atap.grasping.hypotheses``); 0 disables. Applied only with
    imagination in the grasp (grasp_completion_radius > 0)."""
    hypothesis_grasp_beta: float = 0.5
    """β: weight of the spread of q_k over the hypotheses subtracted from their weighted mean in q_H."""
    grasp_aware_verification: bool = True
    """Grasp-aware verification (``atap.episode.grasp_aware``; on in ``atap``, off in the ablation
    ``atap-no-grasp-aware``): each step proposes grasps on A_ver; the loop stops on "verified" only once
    one of the top on-affordance candidates has every contact observed, and the views gain
    ``grasp_aware_weight`` × the share of the unobserved contacts they would see. It applies to the
    policies built on ATAP's ViewPlanner (``atap`` and its ablations, ``random-nbv``)."""
    grasp_aware_weight: float = 0.5
    """Weight of the contact-visibility term added to the NBV score with grasp-aware verification."""
    grasp_aware_top: int = 5
    """How many of the best on-affordance candidates (by quality) grasp-aware verification looks at."""
    grasp_aware_min_quality: float = 0.88
    """Breyer et al. 2022's stop on the best grasp's quality: with grasp-aware verification, a top
    on-affordance grasp supports the stop only when its quality s (after the hypotheses' q_H) is at
    least this; below it the loop keeps looking until the budget T. 0 = support by observed contacts only
    (the ``e32d263`` freeze). 0.88 was chosen on dev rows only (``docs/results/history.md``, "A quality bar on the grasp-aware stop")."""
    feasibility: str = "perceived"
    """Robot model of the benchmark's non-oracle methods: "perceived" (Panda IK from the URDF, hand /
    approach-sweep collisions with the observed points and the arm links against them voxelised:
    ``atap.episode.robots.PerceivedSceneChecker``) or "gt" (the simulator's true bodies; what the
    oracle bounds use)."""
    feasibility_open_margin: float = 0.02
    """Opening (m) beyond the grasp width at which both checkers (perceived and GT) test the open hand at
    the grasp pose and along the approach. It equals ``execution.open_margin`` (0.02 m), so the checkers
    test the opening that the simulated execution uses; the ``e32d263`` freeze ran with 0.01."""
    feasibility_arm_voxel: float = 0.005
    """Cube edge (m) the perceived checker voxelises the observed points into for the arm-link checks (known
    occupied space, as an OctoMap). A cube fills its whole cell, so a surface grows by up to this much
    towards the arm; the hand and fingers are checked against the points themselves. 5 mm (was 1 cm): at
    1 cm the check rejected the GT grasp in nearly every shaft scene (``docs/results/gt_feasibility_0_29``);
    at 5 mm the default world's dev episodes were unchanged (``docs/results/arm_voxel5_0_29``)."""
    scene_target_gap: float = 0.008
    """Observed non-target points within this distance (m) of the target cloud are not grasp obstacles: on a
    real sensor they are the target's own unsegmented rim (mask edges, depth noise). 0 keeps them all."""
    scene_crop: float = 0.35
    """Scene points farther than this (m) from the target centroid are ignored for grasp collisions."""
    seed: int = 0
    """Seed of the session's numpy Generator (grasp sampling)."""

    @property
    def planned_hand(self) -> str:
        """The hand model's name the grasps are planned for: ``hand``, "auto" (no world named one) as "panda"."""
        return "panda" if self.hand == "auto" else self.hand

    def __post_init__(self) -> None:
        if self.feasibility not in ("perceived", "gt"):
            raise ConfigError(f"ATAPConfig.feasibility={self.feasibility!r}: choose 'perceived' or 'gt'")
        if not 0.0 <= self.hypothesis_grasp_weight <= 1.0:
            raise ConfigError(f"ATAPConfig.hypothesis_grasp_weight={self.hypothesis_grasp_weight!r}: must be in [0, 1]")
        if not (isinstance(self.grasp_aware_min_quality, (int, float)) and 0.0 <= self.grasp_aware_min_quality <= 1.0):
            raise ConfigError(f"ATAPConfig.grasp_aware_min_quality={self.grasp_aware_min_quality!r}: must be a "
                              "grasp quality in [0, 1] (0 = off)")
        if not isinstance(self.grasp_generator_options, dict):
            raise ConfigError(f"ATAPConfig.grasp_generator_options={self.grasp_generator_options!r}: must be a "
                              "mapping of the generator's config fields, e.g. {n_centers: 512}")
        if self.grasp_generator_options and self.grasp_generator in ("single-view", "antipodal"):
            section = self.grasp_generator.replace("-", "_")
            raise ConfigError(f"ATAPConfig.grasp_generator_options is for the other generators; "
                              f"{self.grasp_generator!r} is configured by the {section!r} section "
                              f"(e.g. --set {section}.<field>=...)")
        if self.hand != "auto" and self.hand not in HANDS:
            raise ConfigError(f"ATAPConfig.hand={self.hand!r}: choose 'auto' or one of {sorted(HANDS)}")
        if not (isinstance(self.grasp_aware_top, int) and self.grasp_aware_top >= 1):
            raise ConfigError(f"ATAPConfig.grasp_aware_top={self.grasp_aware_top!r}: must be an int >= 1")
        for name in ("grasp_completion_radius", "grasp_completion_gap", "scene_crop", "hypothesis_grasp_beta",
                     "grasp_aware_weight", "feasibility_open_margin", "scene_target_gap"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"ATAPConfig.{name}={v!r}: must be a finite number >= 0 (m)")
        v = self.feasibility_arm_voxel
        if not (isinstance(v, (int, float)) and 0 < v <= 0.1):
            raise ConfigError(f"ATAPConfig.feasibility_arm_voxel={v!r}: must be a number in (0, 0.1] m (e.g. 0.005)")

    def hash(self) -> str:
        """Short stable hash of the effective config (part of a benchmark row's key)."""
        return dict_hash(self.to_dict())

    def with_overrides(self, overrides: list[str] | None) -> "ATAPConfig":
        """Apply ``section.field=value`` (or ``field=value``) overrides; values are parsed as YAML."""
        return ATAPConfig.from_dict(apply_overrides(self.to_dict(), overrides))

    def replace(self, **kw) -> "ATAPConfig":
        return replace(self, **kw)


def load_config(path: str | None, overrides: list[str] | None = None) -> ATAPConfig:
    """ATAPConfig from a YAML file (any subset of sections and fields; the rest keep their defaults)
    plus ``section.field=value`` overrides."""
    return ATAPConfig.from_dict(read_yaml_mapping(path) if path else {}).with_overrides(overrides)
