"""The benchmark tasks and the scene sampler's config and result types (:mod:`atap.sim.scenes` draws the
scenes; its module docstring describes the occlusion modes)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from atap.config_io import DictConfig
from atap.errors import ConfigError
from atap.sim.gt_visibility import o_aff_bin


@dataclass(frozen=True)
class TaskDef:
    """A benchmark task: the target category, its affordance part and a canonical instruction."""

    task_id: str
    category: str
    affordance: str
    instruction: str


TASKS: dict[str, TaskDef] = {
    "mug-pour": TaskDef("mug-pour", "mug", "handle", "pour some water"),
    "knife-cut": TaskDef("knife-cut", "knife", "handle", "cut the bread"),
    "scissors-cut": TaskDef("scissors-cut", "scissors", "loop", "cut the paper"),
}

OCCLUSION_MODES = ("none", "stand", "pose", "boxes", "bin", "shaft")   #: see the atap.sim.scenes module docstring


def _default_mode_weights() -> dict[str, dict[str, float]]:
    return {
        "mug": {"none": 0.30, "stand": 0.35, "pose": 0.15, "boxes": 0.20},
        "knife": {"none": 0.30, "stand": 0.55, "boxes": 0.15},
        "scissors": {"none": 0.30, "stand": 0.55, "boxes": 0.15},
    }


@dataclass(frozen=True)
class SceneConfig(DictConfig):
    """How scenes are drawn."""

    n_clutter: tuple[int, int] = (4, 8)
    """Inclusive range of the number of clutter objects (occluders included)."""
    mode_weights: dict = field(default_factory=_default_mode_weights)
    """Target category -> {occlusion mode: probability} (normalised; modes in OCCLUSION_MODES, "pose"
    only for mugs). A category not listed uses {"none": 0.5, "boxes": 0.5}."""
    n_box_occluders: tuple[int, int] = (1, 2)
    """Inclusive range of tall boxes / bottles placed next to the affordance in the "boxes" mode."""
    p_mug_on_side: float = 0.25
    """Probability that a mug lies on its side in the "boxes" mode (0.5 in "pose", 0 otherwise)."""
    stand_height: tuple[float, float] = (0.12, 0.18)
    """Range of the cake stand's plate height (m); raised to clear the target's top by >= 3 cm."""
    stand_radius: tuple[float, float] = (0.08, 0.11)
    """Range of the cake stand's plate radius (m)."""
    stand_cover: tuple[float, float] = (0.4, 1.0)
    """The stand is placed to hide between c and c + 0.15 of the affordance points the initial camera
    would see (o_aff's V_ref), c drawn from this range (stands give moderate as well as high o_aff)."""
    bin_margin_long: tuple[float, float] = (0.03, 0.05)
    """"bin" mode: range of the gap (m) between the target's footprint and the bin's boards along its long axis."""
    bin_margin_short: tuple[float, float] = (0.09, 0.12)
    """"bin" mode: the same along its short axis, room for the open hand (about 20 cm across its fingers' travel)."""
    bin_height: tuple[float, float] = (0.22, 0.30)
    """"bin" mode: range of the boards' height (m)."""
    bin_wall_thickness: float = 0.015
    """"bin" mode: the boards' thickness (m)."""
    shaft_height: tuple[float, float] = (0.22, 0.30)
    """"shaft" mode: range of the boards' height (m), as the "bin" mode's."""
    shaft_margin: tuple[float, float] = (0.01, 0.02)
    """"shaft" mode: range of the gap (m) between the hand's corridor and the boards."""
    shaft_wall_thickness: float = 0.015
    """"shaft" mode: the boards' thickness (m)."""
    keep_out: float = 0.06
    """Non-occluding clutter keeps its footprint this far (m, xy) from the GT affordance."""
    min_target_pixels: int = 150
    """The target must cover at least this many pixels of the initial view, counted at 360x240
    (``atap.sim.scenes.REFERENCE_IMAGE``; scaled by the image area at other resolutions)."""
    check_solvable: bool = True
    """Reject scenes without a collision-free, reachable grasp on the GT affordance."""
    verify_by_execution: bool = True
    """With check_solvable: the GT grasp is also executed (state restored after); the scene is
    rejected unless it gives GS and FGS."""
    gt_candidates: int = 3
    """With verify_by_execution: feasible GT grasps (best first) tried before the draw is rejected."""
    gt_trials: int = 2
    """With verify_by_execution: executions of a GT grasp, each from the same saved state, that must
    all give GS and FGS (a grasp that wins one trial and slips in another is not a proof)."""
    max_attempts: int = 25
    """Attempts (each a fresh draw, same occlusion mode) before giving up with an error."""
    settle_steps: int = 1500
    """Maximum physics steps to let the scene come to rest."""

    def __post_init__(self):
        lo, hi = self.n_clutter
        if not 0 <= lo <= hi:
            raise ConfigError(f"n_clutter={self.n_clutter}: need 0 <= low <= high")
        lo, hi = self.n_box_occluders
        if not 1 <= lo <= hi:
            raise ConfigError(f"n_box_occluders={self.n_box_occluders}: need 1 <= low <= high")
        for name in ("bin_margin_long", "bin_margin_short", "bin_height", "shaft_height", "shaft_margin"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"{name}={getattr(self, name)}: need 0 < low <= high (m)")
        if not 0.0 <= self.p_mug_on_side <= 1.0:
            raise ConfigError("p_mug_on_side must lie in [0, 1]")
        for cat, w in self.mode_weights.items():
            bad = set(w) - set(OCCLUSION_MODES)
            if bad or any(v < 0 for v in w.values()) or sum(w.values()) <= 0:
                raise ConfigError(f"mode_weights[{cat!r}]={w}: need non-negative weights (positive sum) over "
                                  f"{OCCLUSION_MODES}")
            if cat != "mug" and w.get("pose", 0) > 0:
                raise ConfigError(f"mode_weights[{cat!r}]: the 'pose' mode exists for mugs only")
        if self.gt_candidates < 1 or self.gt_trials < 1:
            raise ConfigError(f"gt_candidates={self.gt_candidates}, gt_trials={self.gt_trials}: need both >= 1")
        if self.max_attempts < 1:
            raise ConfigError("max_attempts must be >= 1")

    def weights_for(self, category: str) -> dict[str, float]:
        """Normalised {mode: probability} of a target category."""
        w = self.mode_weights.get(category, {"none": 0.5, "boxes": 0.5})
        total = float(sum(w.values()))
        return {m: float(w[m]) / total for m in OCCLUSION_MODES if w.get(m, 0) > 0}


@dataclass
class Scene:
    """What was sampled: ids, the target's model and GT, and the initial occlusion o_aff."""

    task: TaskDef
    seed: int
    attempt: int
    target_id: int
    clutter_ids: list[int]
    support_id: int | None
    o_aff: float
    occluded_mode: bool
    rejected: dict[str, int] = field(default_factory=dict)
    mode: str = "none"
    """Occlusion mode of the draw (OCCLUSION_MODES)."""
    occluder_ids: list[int] = field(default_factory=list)
    """The clutter placed to occlude the affordance (stand, boxes); a subset of clutter_ids."""
    gt_grasp: Any = None
    """The GT grasp (atap.sim.gt_antipodal.GTGrasp) that proved the scene solvable (ORACLE; for the
    gt-grasp bound only), None when the check was off."""

    @property
    def o_aff_bin(self) -> str:
        return o_aff_bin(self.o_aff)

    def summary(self) -> dict:
        """JSON-able summary."""
        return {"task": self.task.task_id, "seed": self.seed, "attempt": self.attempt, "o_aff": round(self.o_aff, 4),
                "o_aff_bin": self.o_aff_bin, "mode": self.mode, "n_clutter": len(self.clutter_ids),
                "occluded_mode": self.occluded_mode, "rejected": dict(self.rejected)}
