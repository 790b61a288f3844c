"""The view-policy contract (atap.planning.policy): a frozen PlanContext in, a PlanDecision out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from atap.episode.decisions import GraspDecision
from atap.episode.session import ATAP
from atap.errors import ConfigError
from atap.planning.policy import GraspAffordance, PlanContext, PlanDecision, ViewPolicy
from atap.sim.scenes import sample_scene


class StopAtOnce(ViewPolicy):
    """A whole new baseline: grasp from the first view, ranked on the observed target's top half."""

    method_id = "stop-at-once"

    def __init__(self):
        self.seen: list[PlanContext] = []

    def plan(self, ctx: PlanContext) -> PlanDecision:
        self.seen.append(ctx)
        P = np.asarray(ctx.target_points)
        top = P[P[:, 2] > np.median(P[:, 2])]
        return PlanDecision(t=ctx.t, terminate=True, reason="custom", r_t=1.0, H_t=float(ctx.H_t), k_star=0,
                            S=[], U=[], grasp_affordance=GraspAffordance(top, "top-half", "custom: top half"))


def test_a_new_policy_is_one_class():
    world, scene = sample_scene("mug-pour", 0)
    policy = StopAtOnce()
    try:
        session = ATAP(view_policy=policy).start(scene.task.instruction, world.observe())
        decision = session.step()
    finally:
        world.close()
    ctx = policy.seen[0]
    assert ctx.t == 0 and len(ctx.frames) == 1 and len(ctx.target_points) > 100 and ctx.H_t is not None
    with pytest.raises(dataclasses.FrozenInstanceError):
        ctx.t = 3
    assert isinstance(decision, GraspDecision) and decision.affordance_source == "top-half"
    assert decision.termination == "custom" and "custom: top half" in session.trace[-1].notes


def test_a_policy_without_the_contract_is_a_config_error():
    class Old:
        def plan(self, hypotheses, weights, frames, boxes, target_centroid, checker, t):
            raise AssertionError("never called")

    with pytest.raises(ConfigError, match="ViewPolicy"):
        ATAP(view_policy=Old())
