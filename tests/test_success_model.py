"""The learned grasp-success model: fit, save/load, and its use as the single-view generator's s."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from synthetic import orbit_pose
from atap.errors import ConfigError
from atap.grasping.config import SingleViewConfig
from atap.grasping.success_model import FEATURES, GraspSuccessModel, feature_matrix, fit_logistic, pose_features
from test_single_view import _generate


def _synthetic_rows(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Features uniform in [0, 1]; a grasp holds iff q_antipodal + q_overlap > 1 (10 % label noise)."""
    X = rng.uniform(0, 1, (n, len(FEATURES)))
    y = (X[:, FEATURES.index("q_antipodal")] + X[:, FEATURES.index("q_overlap")] > 1.0).astype(float)
    flip = rng.uniform(size=n) < 0.1
    return X, np.where(flip, 1 - y, y)


def test_fit_learns_the_features_that_decide_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    X, y = _synthetic_rows(600, rng)
    model = fit_logistic(X, y, l2=1.0)
    coef = dict(zip(FEATURES, model.coef))
    decisive = min(coef["q_antipodal"], coef["q_overlap"])
    others = max(abs(v) for k, v in coef.items() if k not in ("q_antipodal", "q_overlap"))
    assert decisive > 3 * others, coef
    Xt, yt = _synthetic_rows(400, rng)
    acc = np.mean((model.predict(Xt) > 0.5) == yt)
    assert acc > 0.8, f"held-out accuracy {acc:.2f}"
    model.save(tmp_path / "m.json")
    back = GraspSuccessModel.load(str(tmp_path / "m.json"))
    np.testing.assert_allclose(back.predict(Xt), model.predict(Xt))


def test_bad_models_and_features_are_typed_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        GraspSuccessModel.load("no_such_model")
    with pytest.raises(ConfigError, match="both outcomes"):
        fit_logistic(np.zeros((20, len(FEATURES))), np.ones(20))
    with pytest.raises(ConfigError, match="missing"):
        feature_matrix({"q_known": [1.0]})
    m = fit_logistic(*_synthetic_rows(100, np.random.default_rng(1)))
    with pytest.raises(ConfigError, match="differ"):
        dataclasses.replace(m, features=FEATURES[:-1] + ("other",))


def test_pose_features_of_a_straight_down_grasp():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])           # +z approach pointing down, closing along ∓y
    tilt, cz = pose_features(T)
    assert tilt[0] == pytest.approx(0.0) and cz[0] == pytest.approx(0.0)


def test_generator_scores_s_as_the_models_p_of_its_terms(tmp_path):
    model = fit_logistic(*_synthetic_rows(300, np.random.default_rng(2)))
    path = tmp_path / "m.json"
    model.save(path)
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_translation([0.45, 0.0, 0.0075])
    pose = orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4)
    grasps, _ = _generate(box, pose, success_model=str(path))
    assert grasps
    cols = {f: [g.info[f] for g in grasps] for f in FEATURES if f in grasps[0].info}
    tilt, cz = pose_features(np.stack([g.T_base_grasp for g in grasps]))
    cols.update(width=[g.width for g in grasps], tilt_deg=tilt, closing_z=cz)
    p = model.predict(feature_matrix(cols))
    np.testing.assert_allclose([g.quality for g in grasps], p, atol=1e-6)
    assert all("s_weighted" in g.info for g in grasps)
    plain, _ = _generate(box, pose)
    assert "s_weighted" not in plain[0].info
    with pytest.raises(ConfigError, match="not found"):
        _generate(box, pose, success_model="no_such_model")
    assert SingleViewConfig().success_model == ""


def test_the_packaged_dev_model_loads_by_name():
    m = GraspSuccessModel.load("dev_top6_logreg")
    assert m.features == FEATURES and m.meta["n_rows"] > 0
    p = m.predict(np.full((1, len(FEATURES)), 0.5))
    assert 0.0 < p[0] < 1.0
