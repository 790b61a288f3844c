"""View candidates V on the target-centred sphere and the feasible set V_t."""

import numpy as np
import pytest

from atap.errors import ConfigError
from atap.planning import (
    PlannerConfig,
    PlanningInputError,
    effective_min_elevation,
    feasibility_summary,
    feasible_views,
    view_candidates,
)
from atap.robot import ReachResult

CENTER = np.array([0.5, 0.05, 0.06])


class HalfSpaceChecker:
    """Fake reachability: only cameras with y >= y0 are reachable; records every query."""

    def __init__(self, y0: float = 0.05):
        self.y0, self.queries = y0, 0

    def check_camera_pose(self, T_base_cam):
        self.queries += 1
        ok = T_base_cam[1, 3] >= self.y0
        return ReachResult(ok=ok, reason="ok" if ok else "ik")


def test_candidates_on_sphere_looking_at_centre_above_table():
    cfg = PlannerConfig()
    V = view_candidates(CENTER, cfg)
    assert V.shape == (128, 4, 4)
    eyes = V[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eyes - CENTER, axis=1), cfg.radius, atol=1e-9)
    z_axis = V[:, :3, 2]                                            # optical axis (OpenCV +z)
    np.testing.assert_allclose(z_axis, (CENTER - eyes) / cfg.radius, atol=1e-9)
    R = V[:, :3, :3]
    np.testing.assert_allclose(np.einsum("mji,mjk->mik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    elev = np.arcsin((eyes[:, 2] - CENTER[2]) / cfg.radius)
    assert elev.min() >= np.deg2rad(cfg.min_elevation_deg) - 1e-9
    assert (eyes[:, 2] >= cfg.table_z + cfg.min_camera_height).all()
    # no roll about the optical axis: the image x axis is horizontal (the horizon is level)
    np.testing.assert_allclose(V[:, 2, 0], 0.0, atol=1e-9)
    # spread all around the target, not clustered
    az = np.arctan2(eyes[:, 1] - CENTER[1], eyes[:, 0] - CENTER[0])
    assert np.histogram(az, bins=8, range=(-np.pi, np.pi))[0].min() >= 8
    np.testing.assert_array_equal(V, view_candidates(CENTER, cfg))    # deterministic


def test_low_centroid_raises_effective_elevation():
    cfg = PlannerConfig(min_elevation_deg=0.0, min_camera_height=0.2)
    c = np.array([0.5, 0.0, 0.0])
    assert effective_min_elevation(c, cfg) == pytest.approx(np.arcsin(0.2 / 0.5))
    V = view_candidates(c, cfg)
    assert len(V) == 128 and (V[:, 2, 3] >= 0.2 - 1e-9).all()
    with pytest.raises(PlanningInputError, match="too low"):
        view_candidates(np.array([0.5, 0.0, -1.0]), cfg)


def test_feasibility_filter_uses_checker():
    V = view_candidates(CENTER, PlannerConfig())
    chk = HalfSpaceChecker(y0=CENTER[1])
    idx, res = feasible_views(V, chk)
    assert chk.queries == 128 and len(res) == 128
    expected = np.nonzero(V[:, 1, 3] >= CENTER[1])[0]
    np.testing.assert_array_equal(idx, expected)
    assert 30 < len(idx) < 100
    assert feasibility_summary(res) == {"ik": 128 - len(idx), "ok": len(idx)}


def test_config_validation_and_roundtrip():
    cfg = PlannerConfig(n_candidates=64, w_c=0.1)
    assert PlannerConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.trans_scale == pytest.approx(1.0)
    d = PlannerConfig().to_dict()
    assert (d["n_candidates"], d["radius"], d["w_c"], d["T"], d["eps_d"], d["tau_r"], d["tau_H"]) == \
        (128, 0.5, 0.3, 5, 0.005, 0.2, 0.1)
    for bad in ({"radius": -1.0}, {"n_candidates": 0}, {"tau_r": float("nan")}, {"eps": 0.7},
                {"near": 3.0}, {"min_elevation_deg": 95.0}):
        with pytest.raises(ConfigError):
            PlannerConfig(**bad)
    with pytest.raises(ConfigError, match="unknown keys"):
        PlannerConfig.from_dict({"radus": 0.5})
