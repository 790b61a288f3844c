"""The equations the loop runs are the named functions the docs cite (issue 12): replacing one changes
what a session records or decides."""

from __future__ import annotations

import numpy as np
import pytest

from atap.episode.config import ATAPConfig
from atap.episode.decisions import NextView
from atap.episode.methods import build_method
from atap.sim.scenes import sample_scene


def _first_step(task: str, seed: int, observers=()):
    world, sc = sample_scene(task, seed)
    try:
        session = build_method("atap", ATAPConfig(), world, sc).start(sc.task.instruction, world.observe())
        for fn in observers:
            session.add_observer(fn)
        return session, session.step()
    finally:
        world.close()


def test_session_H_t_is_perceptions_hypothesis_entropy(monkeypatch):
    """H_t (Eq. 5) has one implementation, atap.perception.registration.hypothesis_entropy; the session
    plans with the value perception computed with it."""
    import atap.perception.registration as registration

    monkeypatch.setattr(registration, "hypothesis_entropy", lambda w: 7.0)
    session, decision = _first_step("mug-pour", 0)
    assert session.trace[0].H_t == 7.0 and isinstance(decision, NextView)


def test_occluder_boxes_come_from_occluder_observations(monkeypatch):
    """B_t has one implementation (atap.perception.cloud.occluder_observations, which boxes_from_masks and
    OccluderMap.add both use): without its boxes the session plans with none."""
    import atap.perception.cloud as cloud

    snaps = []
    _first_step("mug-pour", 0, [snaps.append])
    assert snaps[0].boxes, "the demo scene has clutter: B_0 should not be empty"
    monkeypatch.setattr(cloud, "occluder_observations", lambda *a, **k: [])
    snaps.clear()
    _first_step("mug-pour", 0, [snaps.append])
    assert snaps[0].boxes == []


def test_icp_steps_are_weighted_umeyama(monkeypatch):
    """The similarity step of scaled ICP is atap.perception.registration.weighted_umeyama (also behind
    umeyama): a fit that never scales changes the registered hypotheses' scale α."""
    import atap.perception.registration as registration

    snaps = []
    _first_step("mug-pour", 0, [snaps.append])
    alphas = [h.alpha for h in snaps[0].hypotheses]
    real = registration.weighted_umeyama
    monkeypatch.setattr(registration, "weighted_umeyama", lambda src, dst, w, bounds: real(src, dst, w, (1.0, 1.0)))
    snaps.clear()
    _first_step("mug-pour", 0, [snaps.append])
    assert [h.alpha for h in snaps[0].hypotheses] != alphas


def test_registration_places_the_affordance_with_eq2(monkeypatch):
    """A_t^(k) (Eq. 2) comes from atap.perception.affordance.affordance_hypotheses: shifting its output
    moves every hypothesis' affordance points in the session."""
    import atap.perception.registration as registration

    snaps = []
    _first_step("mug-pour", 0, [snaps.append])
    before = [h.affordance.mean(axis=0) for h in snaps[0].hypotheses]
    real = registration.affordance_hypotheses
    monkeypatch.setattr(registration, "affordance_hypotheses", lambda X, m: real(X, m) + [0.0, 0.0, 0.05])
    snaps.clear()
    _first_step("mug-pour", 0, [snaps.append])
    after = [h.affordance.mean(axis=0) for h in snaps[0].hypotheses]
    assert not any(np.allclose(a, b) for a, b in zip(after, before))


def test_view_scores_use_expected_posterior_entropy(monkeypatch):
    """ΔH(v) = H_t − Ĥ_{t+1}(v) with Ĥ from atap.planning.nbv.expected_posterior_entropy: with Ĥ = 0 the
    chosen view's ΔH is H_t itself."""
    import atap.planning.nbv as nbv

    monkeypatch.setattr(nbv, "expected_posterior_entropy", lambda w, q, eps=1e-6: np.zeros(q.shape[1]))
    session, decision = _first_step("mug-pour", 0)
    assert isinstance(decision, NextView)
    assert decision.scores["delta_H"] == session.trace[0].H_t > 0


def test_grasp_ranking_uses_phi_cen_and_phi_near(monkeypatch):
    """Q(g) = λ1 s + λ2 φ_cen + λ3 φ_near with atap.grasping.ranking.phi_cen / phi_near: zeroing them
    leaves Q = λ1 s in the session's grasp decision."""
    import atap.grasping.ranking as ranking

    zero = lambda C, A, sigma: np.zeros(len(C))  # noqa: E731
    monkeypatch.setattr(ranking, "phi_cen", zero)
    monkeypatch.setattr(ranking, "phi_near", zero)
    world, sc = sample_scene("mug-pour", 0)
    try:
        session = build_method("fixed-view", ATAPConfig(), world, sc).start(sc.task.instruction, world.observe())
        d = session.step()
    finally:
        world.close()
    assert d.ok and d.terms["phi_cen"] == d.terms["phi_near"] == 0.0
    assert d.Q == pytest.approx(ATAPConfig().ranking.lambdas[0] * d.terms["s"])
