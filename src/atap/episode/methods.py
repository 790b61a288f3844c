"""Registry of benchmark methods by string id (paper Sec. V, Table I rows, ablations and bounds).

``METHODS[id](config, robot, world, scene) -> ATAP`` builds the factory whose sessions run that
method. All active methods share the candidate generator, feasibility checks, budget T
(``config.planner.T``), grasp generator, grasp ranking Q(g) and execution; they differ in their view
policy (:mod:`atap.planning.baselines`, :mod:`atap.episode.oracle`), in the affordance set the grasp
is ranked with, and, for the ablations, in K or T.

A results row names the method id and its full configuration: :func:`effective_config` gives the
ATAPConfig the method really runs with (e.g. T = 0 for fixed-view / atap-no-active, K = 1 for
atap-single-hyp; the baseline sections recon / grounding / oracle only for the methods that read
them) and :func:`method_params` the baseline's own parameters; :func:`describe_method`
returns both (JSON-able) with the builder's docstring.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from atap.episode.config import ATAPConfig
from atap.episode.session import ATAP
from atap.errors import ConfigError
from atap.grasping.gripper import HANDS, PANDA_HAND, PandaHandGeometry
from atap.planning.baselines import (FixedViewPlanner, NoActivePlanner, RandomViewPlanner, ReconNBVPlanner,
                                     SemanticNBVPlanner)


def _with_T(config: ATAPConfig, T: int) -> ATAPConfig:
    return config.replace(planner=replace(config.planner, T=T))


def _atap(config: ATAPConfig, robot, world, scene) -> ATAP:
    """ATAP, the full method: multi-hypothesis imagination (K = 3), affordance-targeted NBV
    (ΔH + q̄ − w_c c_move), joint termination (r_t < τ_r ∧ H_t < τ_H) ∨ t ≥ T, grasp on A_ver = S^(k*)."""
    return ATAP(config, robot=robot)


def _no_active(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Ablation "w/o active perception": ATAP's perception on the initial view only (T = 0); the grasp
    is ranked with the imagined affordance A^(k*) of the best-supported hypothesis (verified or not)."""
    cfg = effective_config("atap-no-active", config)
    return ATAP(cfg, robot=robot, view_policy=NoActivePlanner(cfg.planner))


def _single_hyp(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Ablation "w/o multi-hypothesis": K = 1, only the best-supported registration drives view
    selection (ΔH = 0, so v* maximises q̄ − w_c c_move) and termination (H_t = 0: stop on r_t < τ_r or T)."""
    return ATAP(effective_config("atap-single-hyp", config), robot=robot)


def _random(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Bound "random-nbv": a uniformly random feasible candidate each step (seeded by config.seed and the
    scene seed), ATAP's termination rule and grasp pipeline."""
    rng = np.random.default_rng([config.seed, scene.seed if scene is not None else 0, 7])
    return ATAP(config, robot=robot, view_policy=RandomViewPlanner(config.planner, rng))


def _fixed_view(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Baseline "AffordGrasp" (fixed-view TOG): no view change (T = 0), affordance predicted on the
    observed target points of the initial view only (label transfer from the best registration, no
    imagined hidden geometry), grasp on that visible affordance; if none is visible, the best grasp on
    the visible target (recorded fallback, source "visible-target")."""
    cfg = effective_config("fixed-view", config)
    return ATAP(cfg, robot=robot, view_policy=FixedViewPlanner(cfg.planner, cfg.grounding))


def _recon(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Baseline "Recon. NBV" (Breyer et al. 2022 / active_grasp): TSDF (40³ over 0.3 m) volumetric
    information gain of rear-side target-box voxels, v* = argmax gain, stop when gain < min_gain or at
    T; then ATAP's affordance prediction and grasp pipeline on the accumulated cloud."""
    return ATAP(config, robot=robot, view_policy=ReconNBVPlanner(config.planner, config.recon))


def _semantic(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Baseline "Semantic NBV" (APeG-like): maximise newly visible, unoccluded target surface (not the
    affordance) − w_c c_move; stop as soon as the fixed-view affordance grounding finds the affordance in
    the current view (grasp on it), else at T."""
    return ATAP(config, robot=robot, view_policy=SemanticNBVPlanner(config.planner, config.grounding))


def _oracle(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Bound "oracle-nbv" (EXPLICITLY ORACLE, reads simulator GT): views maximise newly visible GT
    affordance points, stop at ≥ 80 % seen / no gain / T, grasp ranked with the GT affordance points."""
    from atap.episode.oracle import OracleViewPlanner

    if world is None or scene is None:
        raise ConfigError("oracle-nbv reads the simulator's ground truth: it needs the world and the scene")
    return ATAP(config, robot=robot,
                view_policy=OracleViewPlanner(world, scene.target_id, config.planner, config.oracle))


def _observed_grasp(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Ablation "w/o imagination in the grasp": ATAP's views and termination, but the grasp stage
    sees observed geometry only (grasp_completion_radius = 0, like the paper's AnyGrasp on the
    accumulated cloud; no hypothesis-weighted grasp quality), so the report separates what imagination
    adds to the grasp from what it adds to view choice."""
    return ATAP(effective_config("atap-observed-grasp", config), robot=robot)


def _no_grasp_aware(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Ablation "w/o grasp-aware verification": ATAP with the paper's stop rule alone (stop once the
    affordance is verified, whatever the grasp on it rests on) and views scored without the unobserved
    contacts of the top on-affordance grasps (``grasp_aware_verification=False``)."""
    return ATAP(effective_config("atap-no-grasp-aware", config), robot=robot)


def _gt_grasp(config: ATAPConfig, robot, world, scene) -> ATAP:
    """Bound "gt-grasp" (EXPLICITLY ORACLE, reads simulator GT): no perception and no views; executes
    the GT grasp whose trial execution proved the scene solvable (``Scene.gt_grasp``; the simulator's
    own planner, :mod:`atap.sim.gt_grasps`, on the GT meshes). The ceiling the world allows."""
    raise ConfigError("gt-grasp runs no session: run it with atap.episode.sim_episode.run_episode")


METHODS: dict[str, Callable] = {
    "atap": _atap,
    "fixed-view": _fixed_view,
    "recon-nbv": _recon,
    "semantic-nbv": _semantic,
    "atap-no-active": _no_active,
    "atap-single-hyp": _single_hyp,
    "random-nbv": _random,
    "oracle-nbv": _oracle,
    "atap-observed-grasp": _observed_grasp,
    "atap-no-grasp-aware": _no_grasp_aware,
    "gt-grasp": _gt_grasp,
}  #: method id -> builder(config, robot, world, scene) -> ATAP

#: Methods whose results depend on simulator ground truth beyond evaluation (bounds, not robot methods).
ORACLE_METHODS = frozenset({"oracle-nbv", "gt-grasp"})


def _check(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; registered: {sorted(METHODS)}")


#: The baseline config sections each method reads; the others are reset to their defaults in the
#: effective config, so overriding e.g. ``recon.min_gain`` changes only recon-nbv's rows (and hash).
BASELINE_SECTIONS = {"recon-nbv": ("recon",), "fixed-view": ("grounding",), "semantic-nbv": ("grounding",),
                     "oracle-nbv": ("oracle",)}
_ALL_BASELINE_SECTIONS = tuple(sorted({s for used in BASELINE_SECTIONS.values() for s in used}))


def effective_config(method: str, config: ATAPConfig) -> ATAPConfig:
    """The ATAPConfig ``method`` actually runs with, given the requested ``config`` (T = 0 for
    fixed-view and atap-no-active, K = 1 for atap-single-hyp; baseline sections it does not read
    at their defaults; otherwise unchanged)."""
    _check(method)
    used = BASELINE_SECTIONS.get(method, ())
    default = ATAPConfig()
    config = config.replace(**{s: getattr(default, s) for s in _ALL_BASELINE_SECTIONS if s not in used})
    if method in ("fixed-view", "atap-no-active"):
        return _with_T(config, 0)
    if method == "atap-observed-grasp":
        return config.replace(grasp_completion_radius=0.0, hypothesis_grasp_weight=0.0)
    if method == "atap-no-grasp-aware":
        return config.replace(grasp_aware_verification=False)
    if method == "atap-single-hyp":
        return config.replace(perception=replace(config.perception,
                                                 registration=replace(config.perception.registration, K=1)))
    return config


def method_params(method: str, config: ATAPConfig | None = None) -> dict:
    """JSON-able parameters of the method's own policy: its baseline config sections (from
    ``config``, default ATAPConfig()), or the random-nbv rng recipe; {} for ATAP variants."""
    _check(method)
    config = config or ATAPConfig()
    if method == "random-nbv":
        return {"rng": "default_rng([config.seed, scene.seed, 7])"}
    return {s: getattr(config, s).to_dict() for s in BASELINE_SECTIONS.get(method, ())}


def describe_method(method: str, config: ATAPConfig | None = None) -> dict:
    """{"id", "doc", "oracle", "config" (effective ATAPConfig dict), "config_hash", "params"} for a results row.
    "oracle" is True for the bounds and for any method run with ``feasibility="gt"`` (its hand is then
    collided with the simulator's true bodies); the doc then says so."""
    _check(method)
    cfg = effective_config(method, config or ATAPConfig())
    doc = " ".join((METHODS[method].__doc__ or "").split())
    gt_feasibility = cfg.feasibility == "gt" and method not in ORACLE_METHODS
    if gt_feasibility:
        doc += (" Run with feasibility='gt' (ORACLE: views and grasps checked against the simulator's true bodies, "
                "unseen clutter and the target's hidden parts included).")
    return {"id": method, "doc": doc, "oracle": method in ORACLE_METHODS or gt_feasibility, "config": cfg.to_dict(),
            "config_hash": cfg.hash(), "params": method_params(method, cfg)}


def build_method(method: str, config: ATAPConfig, world, scene) -> ATAP:
    """The ATAP factory of ``method`` for a simulated world. Robot model: the perceived-scene checker
    for non-oracle methods when ``config.feasibility == "perceived"`` (default), else the sim Panda
    with its true bodies (always for the oracle bounds). ``config.hand="auto"`` becomes the backend's hand
    (:data:`atap.sim.backends.BACKEND_HANDS`). Non-oracle builders get ground-truth guards
    (:mod:`atap.episode.gt_guard`) in place of ``world`` and ``scene``."""
    from atap.episode.robots import SimRobot
    from atap.sim.backends import BACKEND_HANDS

    from atap.episode.gt_guard import guarded

    _check(method)
    if config.hand == "auto" and world is not None:      # plan for the simulated robot's own hand
        if world.cfg.backend not in BACKEND_HANDS:
            raise ConfigError(f"world backend {world.cfg.backend!r} has no hand model; known: {sorted(BACKEND_HANDS)}")
        config = config.replace(hand=BACKEND_HANDS[world.cfg.backend])
    if config.feasibility == "perceived" and method not in ORACLE_METHODS:
        robot = perceived_checker(config.feasibility_open_margin, HANDS[config.planned_hand],
                                  config.feasibility_arm_voxel)
    else:       # the GT checker: an oracle bound's, or a non-oracle method's named option feasibility="gt"
        robot = SimRobot(world, grasp_exclude=(scene.target_id,) if scene is not None else (),
                         open_margin=config.feasibility_open_margin)
    if method not in ORACLE_METHODS and world is not None:
        world, scene = guarded(world, scene, method)
    return METHODS[method](config, robot, world, scene)


_KINEMATIC = None


def perceived_checker(open_margin: float = 0.01, hand: PandaHandGeometry = PANDA_HAND, arm_voxel: float = 0.005):
    """A PerceivedSceneChecker (``hand`` tested open to width + ``open_margin``, the arm links against
    ``arm_voxel`` cubes) on this process's object-free Panda world (built once per process)."""
    global _KINEMATIC
    from atap.episode.robots import PandaKinematicChecker, PerceivedSceneChecker

    if _KINEMATIC is None:
        _KINEMATIC = PandaKinematicChecker()
    return PerceivedSceneChecker(_KINEMATIC, open_margin=open_margin, arm_voxel=arm_voxel, hand=hand)
