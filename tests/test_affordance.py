"""Part-label affordance transfer and the affordance hypotheses A_t^(k) (Eq. 2)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from atap.errors import ConfigError, PerceptionError
from atap.geometry.transforms import apply, make_T
from atap.perception.affordance import (AffordancePredictor, PartLabelTransfer, affordance_hypotheses,
                                        affordance_mask, make_affordance_predictor)
from atap.perception.category_models import KnifeModel, MugModel, ScissorsModel
from atap.perception.completion_mesh import sample_surface
from atap.perception.config import AffordanceConfig, PerceptionConfig
from atap.perception.types import Completion, Hypothesis

from synthetic import rot_z


def _completion(model, n=2500, seed=0) -> Completion:
    q = {k: v[0] for k, v in model.prior.items()}
    V, F, L = model.build(q)
    p, nrm, lab = sample_surface(V, F, L, n, np.random.default_rng(seed))
    return Completion(p, nrm, lab, tuple(model.part_names), "mug", V, F, q)


def test_scores_are_one_on_part_and_decay_off_it():
    c = _completion(MugModel())
    pred = PartLabelTransfer(AffordanceConfig(boundary_length=0.004))
    assert isinstance(pred, AffordancePredictor)
    s = pred.predict(c, "handle")
    on = c.part_labels == 1
    assert s.shape == (2500,) and np.all((s >= 0) & (s <= 1))
    assert np.all(s[on] == 1.0)
    d, _ = cKDTree(c.points[on]).query(c.points[~on])
    assert np.allclose(s[~on], np.where(d < 0.016, np.exp(-(d / 0.004) ** 2), 0.0))
    assert np.all(s[~on][d > 0.02] == 0.0)
    # monotone in the distance to the part
    o = np.argsort(d)
    assert np.all(np.diff(s[~on][o]) <= 1e-12)
    # γ = 0.4 keeps the handle plus a band of < 4 mm on the body
    m = affordance_mask(s, 0.4)
    assert m[on].all() and (d[m[~on]] < 0.004).all()


def test_unknown_affordance_lists_part_names():
    c = _completion(MugModel())
    with pytest.raises(PerceptionError, match=r"available part names: \['body', 'handle'\]"):
        PartLabelTransfer().predict(c, "spout")
    with pytest.raises(ConfigError, match="available"):
        make_affordance_predictor(AffordanceConfig(method="geal"))


@pytest.mark.parametrize("model,part", [(KnifeModel(), "handle"), (ScissorsModel(), "loop")])
def test_flat_tool_parts(model, part):
    c = _completion(model)
    s = PartLabelTransfer().predict(c, part)
    idx = c.part_names.index(part)
    assert np.all(s[c.part_labels == idx] == 1.0)
    # the affordance part sits at the canonical -x end
    assert c.points[c.part_labels == idx, 0].mean() < c.points[:, 0].mean()


def test_eq2_affordance_hypotheses_transform_thresholded_points():
    c = _completion(MugModel())
    s = PartLabelTransfer().predict(c, "handle")
    gamma = PerceptionConfig().affordance.gamma_for("mug")
    assert gamma == 0.4 and PerceptionConfig().affordance.gamma_for("scissors") == 0.05
    hyps = [Hypothesis(make_T(rot_z(a), [0.45, 0.0, 0.0]), alpha, 1, 0, 0, 0, np.zeros((0, 3)), np.zeros((0, 3)))
            for a, alpha in ((0.0, 1.0), (np.pi, 1.1))]
    keep = affordance_mask(s, gamma)
    A = affordance_hypotheses(np.stack([h.transform(c.points) for h in hyps]), keep)
    assert len(A) == 2 and A[0].shape == (keep.sum(), 3)
    for h, a in zip(hyps, A):
        assert np.allclose(a, apply(h.T_reg, h.alpha * c.points[keep]))
    # same points, opposite placements: centroids on both sides of the mug axis
    assert A[0].mean(0)[0] > 0.45 > A[1].mean(0)[0]
    with pytest.raises(PerceptionError, match="mask"):
        affordance_hypotheses(np.stack([h.transform(c.points) for h in hyps]), keep[:-1])
