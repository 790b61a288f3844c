"""Task-oriented grasp ranking Q(g) = λ1 s + λ2 φ_cen + λ3 φ_near (paper Sec. IV.D)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from atap.errors import ConfigError
from atap.grasping import (AntipodalGraspGenerator, GraspCandidate, RankingConfig, grasp_score_Q, phi_cen,
                           phi_near, rank_grasps, rank_grasps_with_info)
from atap.robot import ReachResult


def _clouds():
    """The synthetic clouds of test_antipodal.py (loaded by path: independent of pytest's import mode)."""
    spec = importlib.util.spec_from_file_location("_atap_grasp_clouds", Path(__file__).with_name("test_antipodal.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cand(center, s: float) -> GraspCandidate:
    T = np.eye(4)
    T[:3, 3] = center
    return GraspCandidate(T_base_grasp=T, width=0.04, quality=s)


def test_Q_hand_computed():
    A = np.array([[0.03, 0.0, 0.0], [0.05, 0.0, 0.0]])      # centroid (0.04, 0, 0)
    c = np.zeros((1, 3))
    pc = phi_cen(c, A, 0.05)
    pn = phi_near(c, A, 0.01)
    assert pc[0] == pytest.approx(np.exp(-0.04 ** 2 / (2 * 0.05 ** 2)))   # e^-0.32
    assert pn[0] == pytest.approx(np.exp(-0.03 ** 2 / (2 * 0.01 ** 2)))   # e^-4.5
    Q = grasp_score_Q(0.8, pc, pn, (0.6, 0.3, 0.1))
    assert Q[0] == pytest.approx(0.48 + 0.3 * np.exp(-0.32) + 0.1 * np.exp(-4.5))
    ranked = rank_grasps([_cand((0, 0, 0), 0.8)], A)
    cand, q, terms = ranked[0]
    assert q == pytest.approx(Q[0])
    assert terms["d_cen"] == pytest.approx(0.04) and terms["d_near"] == pytest.approx(0.03)
    assert terms["affordance_empty"] is False
    # a grasp right at the affordance beats a higher-quality grasp 6 cm away
    ranked = rank_grasps([_cand((0.1, 0, 0), 0.95), _cand((0.04, 0, 0), 0.7)], A)
    assert [r.candidate.center[0] for r in ranked] == [0.04, 0.1]


def _with_contacts(center, s: float, half: float = 0.005) -> GraspCandidate:
    T = np.eye(4)
    T[:3, 3] = center
    c = np.array([center, center]) + np.array([[0, -half, 0], [0, half, 0]])
    return GraspCandidate(T_base_grasp=T, width=0.03, quality=s, contacts=c)


def test_affordance_gate_ranks_contacts_on_A_ver_first():
    A = np.stack([np.array([0.0, y, 0.0]) for y in np.linspace(-0.02, 0.02, 21)])   # a 4 cm handle along y
    body = _with_contacts((0.018, 0.0, 0.0), 1.0)         # stable body grasp 1.8 cm off the handle
    handle = _with_contacts((0.0, 0.0, 0.0), 0.2)          # weak grasp with both contacts on the handle
    q_body, q_handle = [float(grasp_score_Q(c.quality, phi_cen(c.center[None], A, 0.05), phi_near(c.center[None], A, 0.01), (0.6, 0.3, 0.1))[0])
                        for c in (body, handle)]
    assert q_body > q_handle                                # the paper's soft Q(g) prefers the body grasp
    gated = rank_grasps([body, handle], A)
    assert gated[0].candidate is handle and gated[0].terms["on_affordance"]
    assert not gated[1].terms["on_affordance"]
    plain = rank_grasps([body, handle], A, RankingConfig(affordance_gate=None))
    assert plain[0].candidate is body                      # paper-exact order one setting away
    no_aff = rank_grasps([body, handle], np.zeros((0, 3)))
    assert no_aff[0].candidate is body and not no_aff[0].terms["on_affordance"]
    with pytest.raises(ConfigError, match="affordance_gate"):
        RankingConfig(affordance_gate=-0.01)


def test_empty_affordance_terms_are_zero_and_reported():
    cands = [_cand((0, 0, 0), 0.5), _cand((1, 0, 0), 0.9), _cand((2, 0, 0), 0.7)]
    for A in (None, np.zeros((0, 3))):
        ranked, info = rank_grasps_with_info(cands, A)
        assert info["affordance_empty"] is True
        assert [r.terms["s"] for r in ranked] == [0.9, 0.7, 0.5]
        for r in ranked:
            assert r.terms["phi_cen"] == 0.0 and r.terms["phi_near"] == 0.0
            assert r.terms["affordance_empty"] is True and np.isnan(r.terms["d_cen"])
            assert all(isinstance(float(v), float) for v in r.terms.values())
            assert r.Q == pytest.approx(0.6 * r.terms["s"])
    assert phi_cen(np.zeros((2, 3)), np.zeros((0, 3)), 0.05).tolist() == [0.0, 0.0]
    assert phi_near(np.zeros((2, 3)), np.zeros((0, 3)), 0.01).tolist() == [0.0, 0.0]
    assert rank_grasps([], None) == []


@pytest.fixture(scope="module")
def mug_grasps():
    clouds = _clouds()
    P, handle = clouds.make_mug_cloud(with_labels=True, rng=np.random.default_rng(3))
    out = AntipodalGraspGenerator().generate(P, None, np.random.default_rng(0))
    return P, handle, out


def _on_handle(c: GraspCandidate, handle_pts: np.ndarray) -> bool:
    return bool(np.linalg.norm(handle_pts - c.center, axis=1).min() < 0.015 and c.center[0] > 0.045)


def test_top_ranked_grasp_on_handle_affordance(mug_grasps):
    P, handle, out = mug_grasps
    A = P[handle]
    assert not _on_handle(out[0], A)  # by quality s alone the best grasp is on the body
    ranked = rank_grasps(out, A)
    assert len(ranked) == len(out)
    assert [r.Q for r in ranked] == sorted((r.Q for r in ranked), reverse=True)
    assert _on_handle(ranked[0].candidate, A)
    # with no affordance the same candidates fall back to quality order
    assert rank_grasps(out, None)[0].candidate is out[0]


def test_feasible_fn_skips_infeasible_top(mug_grasps):
    P, handle, out = mug_grasps
    A = P[handle]
    ranked = rank_grasps(out, A)
    top, second = ranked[0].candidate, ranked[1].candidate
    calls = []

    def feasible(c):
        calls.append(c)
        return c is not top

    got, info = rank_grasps_with_info(out, A, RankingConfig(top_k=1), feasible)
    assert len(got) == 1 and got[0].candidate is second
    assert got[0].terms["rank_by_Q"] == 1 and got[0].terms["feasibility_checked"] is True
    assert len(calls) == 2 and info["n_infeasible"] == 1    # lazy: stops after the first feasible one

    def reach(c):
        return ReachResult(ok=False, reason="ik") if c is top else ReachResult(ok=True)

    got, info = rank_grasps_with_info(out, A, RankingConfig(max_feasibility_checks=3), reach)
    assert got[0].candidate is second and len(got) == 2
    assert info["infeasible_reasons"] == {"ik": 1} and info["n_checked"] == 3


def test_ranking_config_validation():
    with pytest.raises(ConfigError):
        RankingConfig(lambdas=(0.6, -0.3, 0.1))
    with pytest.raises(ConfigError):
        RankingConfig(sigma_c=0.0)
    with pytest.raises(ConfigError, match="valid keys"):
        RankingConfig.from_dict({"lambda1": 0.6})
    assert RankingConfig.from_dict(RankingConfig().to_dict()) == RankingConfig()
