"""Registry of benchmark methods by string id; each builds an ATAP-like factory with ``start()``.

All active methods share the candidate generator, feasibility checks, budget T, grasp generator
and execution; they differ only in their view policy (and, for ablations, in K or T).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from atap.episode.config import ATAPConfig
from atap.episode.session import ATAP
from atap.errors import ConfigError
from atap.planning.baselines import RandomViewPlanner


def _atap(config: ATAPConfig, robot, world, scene) -> ATAP:
    return ATAP(config, robot=robot)


def _no_active(config: ATAPConfig, robot, world, scene) -> ATAP:
    return ATAP(config.replace(planner=replace(config.planner, T=0)), robot=robot)


def _single_hyp(config: ATAPConfig, robot, world, scene) -> ATAP:
    perception = replace(config.perception, registration=replace(config.perception.registration, K=1))
    return ATAP(config.replace(perception=perception), robot=robot)


def _random(config: ATAPConfig, robot, world, scene) -> ATAP:
    rng = np.random.default_rng([config.seed, scene.seed if scene is not None else 0, 7])
    return ATAP(config, robot=robot, view_policy=RandomViewPlanner(config.planner, rng))


METHODS: dict[str, Callable] = {
    "atap": _atap,
    "atap-no-active": _no_active,
    "atap-single-hyp": _single_hyp,
    "random-nbv": _random,
}  #: method id -> builder(config, robot, world, scene) -> ATAP


def build_method(method: str, config: ATAPConfig, world, scene) -> ATAP:
    """The ATAP factory of ``method`` for a simulated world (robot = the sim Panda)."""
    from atap.episode.sim_episode import SimRobot

    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; registered: {sorted(METHODS)}")
    exclude = (scene.target_id,) if scene is not None else ()
    return METHODS[method](config, SimRobot(world, grasp_exclude=exclude), world, scene)
