"""The failure-flow classification and its strict affordance criterion (GT-judged, evaluation only)."""

from __future__ import annotations

import numpy as np

from atap.episode.decisions import GraspDecision
from atap.episode.sim_episode import affordance_loose_ok, affordance_precision, classify_failure
from atap.geometry.transforms import make_T

#: GT handle: points along a 10 cm bar on the x axis.
GT = np.stack([np.linspace(0.0, 0.10, 101), np.zeros(101), np.zeros(101)], axis=1)


def decision_at(p) -> GraspDecision:
    return GraspDecision(make_T(t=np.asarray(p, float)), 0.02, 1.0, {}, "verified", step=1)


def test_precision_counts_points_within_1cm_of_the_gt_part():
    on = GT[::10] + [0.0, 0.005, 0.0]
    off = GT[::10] + [0.0, 0.03, 0.0]
    assert affordance_precision(on, GT) == 1.0
    assert affordance_precision(off, GT) == 0.0
    assert affordance_precision(np.concatenate([on[:4], off[:7]]), GT) == 4 / 11
    assert affordance_precision(None, GT) is None and affordance_precision(np.zeros((0, 3)), GT) is None


def test_strict_criterion_rejects_what_the_loose_one_accepts():
    """A prediction smeared 1.5 cm beside the handle: the loose rule (centroid/median within 2 cm)
    calls it correct, the strict one (> 50 % of points within 1 cm) does not, and the failure flow
    follows the strict one."""
    smeared = GT[::5] + [0.0, 0.015, 0.0]
    assert affordance_loose_ok(smeared, GT)
    assert affordance_precision(smeared, GT) == 0.0
    stage, reason = classify_failure(GT, decision_at([0.05, 0.0, 0.0]), None, True, smeared)
    assert stage == "affordance_prediction" and "1 cm" in reason
    good = GT[::5] + [0.0, 0.004, 0.0]
    assert classify_failure(GT, decision_at([0.05, 0.0, 0.0]), None, True, good)[0] == "grasp_execution"
    assert classify_failure(GT, decision_at([0.05, 0.05, 0.0]), None, True, good)[0] == "grasp_selection"
