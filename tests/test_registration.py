"""Registration hypotheses: Eqs. (3)–(5), ghost points, ICP, merging/pruning, acceptance, robustness."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from atap.errors import AtapError, EmptyMaskError, InvalidObservationError, PerceptionError
from atap.geometry.raycast import box_mesh
from atap.geometry.transforms import apply, make_T
from atap.observation import Observation
from atap.perception.category_models import MugModel
from atap.perception.completion_mesh import sample_surface
from atap.perception.config import RegistrationConfig
from atap.perception.hypotheses import RawHypothesis, select_hypotheses
from atap.perception.pipeline import PerceptionPipeline
from atap.perception.registration import (ObservedScene, distinct_starts, ghost_points, hypothesis_entropy,
                                          hypothesis_weights, registration_reliability, scaled_icp, sim_scale,
                                          umeyama)
from atap.perception.types import TaskSpec

from synthetic import flat_tool_trial, lying_mug_trial, mug_trial, render, rot_z, top_view_pose

TASK = TaskSpec("mug", "handle", "mug-pour")
PAPER_SIGMA = (RegistrationConfig().sigma_scale, RegistrationConfig().sigma_floor)   # Eq. 4: 0.5, 0.01


# ------------------------------------------------------------------ Eqs. (3)–(5), hand-computed

def test_reliability_eq3_hand_computed():
    rho = registration_reliability([0.9, 0.8], [0.1, 0.2], [0.004, 0.006], 0.3, 0.5)
    assert np.allclose(rho, [-(0.1 + 0.03 + 0.002), -(0.2 + 0.06 + 0.003)])
    assert registration_reliability(1.0, 0.0, 0.0, 0.3, 0.5) == 0.0


def test_weights_and_entropy_hand_computed():
    # σ = 0.5 (−0.132 + 0.263) = 0.0655 → w1 = 1 / (1 + e^-2)
    w = hypothesis_weights([-0.132, -0.263], *PAPER_SIGMA)
    assert np.allclose(w, [1 / (1 + np.exp(-2)), 1 - 1 / (1 + np.exp(-2))])
    assert hypothesis_entropy(w) == pytest.approx(0.3653, abs=1e-4)
    # K = 3: σ = 0.1 → w ∝ (1, e^-1, e^-2)
    w3 = hypothesis_weights([-0.1, -0.2, -0.3], *PAPER_SIGMA)
    e = np.exp([0.0, -1.0, -2.0])
    assert np.allclose(w3, e / e.sum())
    assert hypothesis_entropy(w3) == pytest.approx(0.8324, abs=1e-4)


def test_sigma_floor_and_single_hypothesis():
    # range 0.004 → 0.5 · range = 0.002 < floor 0.01 → w ∝ (1, e^-0.4)
    w = hypothesis_weights([-0.100, -0.104], *PAPER_SIGMA)
    assert w[0] == pytest.approx(1 / (1 + np.exp(-0.4)))
    assert hypothesis_entropy(w) == pytest.approx(0.6735, abs=1e-4)
    assert np.allclose(hypothesis_weights([-0.5], *PAPER_SIGMA), [1.0])
    assert hypothesis_entropy([1.0]) == 0.0
    assert hypothesis_entropy(hypothesis_weights([-0.2, -0.2], *PAPER_SIGMA)) == pytest.approx(np.log(2))


def test_entropy_trap_distinct_hypotheses_never_below_tau_H():
    """With the adaptive temperature, K >= 2 distinct hypotheses keep H_t far above τ_H = 0.1."""
    rng = np.random.default_rng(0)
    for K, bound in ((2, 0.36), (3, 0.6)):
        H = [hypothesis_entropy(hypothesis_weights(-rng.random(K) * rng.choice([0.001, 0.1, 1.0]), *PAPER_SIGMA))
             for _ in range(300)]
        assert min(H) > bound


# ------------------------------------------------------------------ ghost points

def _table_box_scene(support_height=None):
    f = render(box_mesh([0.45, 0.0, 0.03], [0.1, 0.06, 0.06]), top_view_pose())
    from atap.perception.cloud import backproject_target
    obs_pts = backproject_target(f.obs, f.target)
    return ObservedScene.build(obs_pts, [f.obs], RegistrationConfig(), support_height), obs_pts


def test_ghosts_flag_planted_free_space_points_only():
    scene, obs_pts = _table_box_scene()
    planted = np.array([[0.30, 0.15, 0.04], [0.60, -0.15, 0.08], [0.45, 0.10, 0.03]])  # above the seen table
    hidden = np.array([[0.45, 0.0, 0.03], [0.47, 0.01, 0.01]])                           # inside / under the box top
    supported = obs_pts[:5] + [0.0, 0.0, 0.004]                                          # 4 mm above seen points
    behind_table = np.array([[0.30, 0.15, -0.02]])
    g = ghost_points(np.concatenate([planted, hidden, supported, behind_table]), scene, 0.01, 0.01)
    assert g[:3].all() and not g[3:].any()
    # a known support plane is solid: points below it are ghosts
    scene2, _ = _table_box_scene(support_height=0.0)
    assert ghost_points(behind_table, scene2, 0.01, 0.01).all()
    # batched (M, N, 3)
    assert ghost_points(np.stack([planted, planted]), scene, 0.01, 0.01).shape == (2, 3)


# ------------------------------------------------------------------ ICP

def test_umeyama_recovers_similarity():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 3))
    R = rot_z(0.7) @ np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    dst = 1.3 * src @ R.T + [0.1, -0.2, 0.3]
    s, R2, t = umeyama(src, dst)
    assert s == pytest.approx(1.3) and np.allclose(R2, R) and np.allclose(t, [0.1, -0.2, 0.3])


def test_scaled_icp_recovers_pose_from_partial_view():
    m = MugModel()
    q = {k: v[0] for k, v in m.prior.items()}
    rng = np.random.default_rng(2)
    comp, _, _ = sample_surface(*m.build(q), 2500, rng)
    S_true = make_T(1.05 * rot_z(0.08), [0.45, 0.02, 0.0])
    obs = apply(S_true, comp)
    obs = obs[obs[:, 0] > 0.44]  # one side only
    S0 = make_T(rot_z(0.0), [0.44, 0.01, 0.005])
    S, iters = scaled_icp(obs, comp, S0, RegistrationConfig(icp_max_iter=60, icp_tol=1e-6))
    assert sim_scale(S) == pytest.approx(1.05, abs=0.01)
    assert np.allclose(S[:3, 3], S_true[:3, 3], atol=0.003)
    assert np.abs(apply(S, comp) - apply(S_true, comp)).max() < 0.006


# ------------------------------------------------------------------ refutation and merging

def _raw(centroid, rho, aff_ghost=0.0, F=1.0, G=0.0, R=0.0):
    pts = np.asarray(centroid, float) + np.random.default_rng(0).normal(scale=0.005, size=(100, 3))
    return RawHypothesis(S=np.eye(4), F=F, G=G, R=R, rho=rho, aff_ghost=aff_ghost, completion_index=0,
                         aff_points=pts, points=pts)


def test_same_placement_merges_to_one_with_zero_entropy():
    cfg = RegistrationConfig()
    raw = [_raw([0.5, 0.06, 0.05], -0.010), _raw([0.5, 0.065, 0.05], -0.012)]
    order, counts, dropped, _ = select_hypotheses(raw, cfg)
    assert order == [0] and counts == [2] and dropped["merged"] == 1
    w = hypothesis_weights([raw[i].rho for i in order], *PAPER_SIGMA)
    assert hypothesis_entropy(w) == 0.0


def test_opposite_placements_stay_distinct():
    cfg = RegistrationConfig()
    raw = [_raw([0.5, 0.06, 0.05], -0.010), _raw([0.5, -0.06, 0.05], -0.011)]
    order, counts, _, _ = select_hypotheses(raw, cfg)
    assert sorted(order) == [0, 1] and counts == [1, 1]
    assert hypothesis_entropy(hypothesis_weights([raw[i].rho for i in order], *PAPER_SIGMA)) > 0.36


def test_refutation_by_free_space_and_by_fit():
    cfg = RegistrationConfig()
    raw = [_raw([0.5, 0.06, 0.05], -0.010),
           _raw([0.5, -0.06, 0.05], -0.009, aff_ghost=0.6),   # camera saw through its handle
           _raw([0.44, 0.0, 0.05], -0.20)]                    # explains the data much worse
    order, _, dropped, _ = select_hypotheses(raw, cfg)
    assert order == [0] and dropped["free_space"] == 1 and dropped["delta_rho"] == 1
    # if all are refuted by free space, the best is kept and the result is flagged
    order, _, _, notes = select_hypotheses([_raw([0, 0, 0], -0.1, aff_ghost=0.9)], cfg)
    assert order == [0] and notes


def test_top_K_covers_an_equally_plausible_region_from_its_centre():
    cfg = RegistrationConfig(K=3)
    ang = np.deg2rad(np.arange(-60, 61, 15))  # 9 tied placements on a 6 cm arc
    raw = [_raw([0.45 + 0.06 * np.cos(a), 0.06 * np.sin(a), 0.05], -0.001) for a in ang]
    order, counts, _, _ = select_hypotheses(raw, cfg)
    assert len(order) == 3
    kept = sorted(np.rad2deg(ang[order]))
    assert kept[0] < -15 and abs(kept[1]) <= 15 and kept[2] > 15  # spread, with one at the centre


# ------------------------------------------------------------------ acceptance (synthetic partial views)

def _handle_error(h, truth):
    return float(np.linalg.norm(h.affordance_points.mean(0) - truth))


def _acceptance(n_trials: int, seed0: int = 100):
    """Rates over random occluded-mug trials: (handle hidden in the top view, top view has a
    hypothesis within 2 cm, top-view H_t > 0.5, after the side view best within 2 cm and H_t < 0.1)."""
    covered = high = resolved = hidden = 0
    for s in range(n_trials):
        rng = np.random.default_rng(seed0 + s)
        tr = mug_trial(rng)
        pp = PerceptionPipeline()
        top = tr.top()
        st = pp.step(top.obs, top.target, top.others, TASK)
        # precondition: the occluder hides the handle in the top view
        hidden += int((cKDTree(tr.aff_true).query(st.points)[0] < 0.004).sum() <= 3)
        covered += min(_handle_error(h, tr.aff_centroid) for h in st.hypotheses) < 0.02
        high += st.entropy > 0.5
        side = tr.side(rng)
        st2 = pp.step(side.obs, side.target, side.others, TASK)
        resolved += (_handle_error(st2.best, tr.aff_centroid) < 0.02) and st2.entropy < 0.1
    return hidden / n_trials, covered / n_trials, high / n_trials, resolved / n_trials


def _check_acceptance(n, seed0=100):
    hidden, covered, high, resolved = _acceptance(n, seed0)
    assert hidden >= 0.9, f"handle visible in the top view in {1 - hidden:.0%} of trials (bad test scene)"
    assert covered >= 0.9, f"top view: a hypothesis within 2 cm in only {covered:.0%} of trials"
    assert high >= 0.9, f"top view: H_t > 0.5 in only {high:.0%} of trials"
    assert resolved >= 0.9, f"after the side view: best within 2 cm and H_t < 0.1 in only {resolved:.0%}"


def test_acceptance_occluded_mug_50_trials():
    """Top view with the handle under an occluder, then a side view showing it (≈ 15 s)."""
    _check_acceptance(50)


@pytest.mark.slow
def test_acceptance_occluded_mug_200_more_trials():
    _check_acceptance(200, seed0=1000)


def test_lying_mug_top_view_best_hypothesis_finds_handle():
    errs = []
    for s in range(4):
        f, truth = lying_mug_trial(np.random.default_rng(s))
        st = PerceptionPipeline().step(f.obs, f.target, f.others, TASK)
        assert "lying" in [c.params["pose_family"] for c in st.completions]
        errs.append(_handle_error(st.best, truth))
    assert max(errs) < 0.02, errs


def test_hypothesis_normals_are_the_registered_surface_normals():
    """Hypothesis.normals (the grasp's imagined contact normals) are the registered completion mesh's
    outward face normals at its points, for every hypothesis of a lying (rotated) mug."""
    import trimesh

    f, _ = lying_mug_trial(np.random.default_rng(0))
    st = PerceptionPipeline().step(f.obs, f.target, f.others, TASK)
    for h in st.hypotheses:
        mesh = trimesh.Trimesh(h.transform(h.completion.mesh_vertices), h.completion.mesh_faces, process=False)
        _, _, tri = trimesh.proximity.closest_point(mesh, h.points)
        cos = np.einsum("ij,ij->i", h.normals, mesh.face_normals[tri])
        np.testing.assert_allclose(np.linalg.norm(h.normals, axis=1), 1.0, atol=1e-6)
        assert np.median(cos) > 0.95, np.median(cos)


@pytest.mark.parametrize("category,affordance", [("knife", "handle"), ("scissors", "loop")])
def test_flat_tools_top_view_best_hypothesis_finds_affordance(category, affordance):
    from atap.sim.objects import make_knife, make_scissors

    make = {"knife": make_knife, "scissors": make_scissors}[category]
    for s, support in ((0, 0.0), (1, 0.05), (2, 0.0)):
        f, truth, _ = flat_tool_trial(make, np.random.default_rng(s), support)
        st = PerceptionPipeline().step(f.obs, f.target, f.others, TaskSpec(category, affordance, "x"))
        assert _handle_error(st.best, truth) < 0.02
        assert st.completions[0].params["support_height"] == pytest.approx(support, abs=0.003)


# ------------------------------------------------------------------ pipeline state and robustness

@pytest.fixture(scope="module")
def trial_frames():
    rng = np.random.default_rng(7)
    tr = mug_trial(rng)
    return tr, tr.top(), tr.side(rng)


def test_pipeline_state_contents_and_determinism(trial_frames):
    tr, top, side = trial_frames
    pp = PerceptionPipeline()
    st = pp.step(top.obs, top.target, top.others, TASK)
    assert st.n_views == 1 and len(st.points) == len(st.view_ids) > 100
    assert len(st.boxes) == 1 and set(st.timings) >= {"completion", "registration", "affordance", "cloud"}
    assert 1 <= len(st.hypotheses) <= 3 and np.isclose(st.weights.sum(), 1.0)
    assert all(h.affordance_points.shape[1] == 3 and len(h.affordance_points) > 20 for h in st.hypotheses)
    assert [h.rho for h in st.hypotheses] == sorted([h.rho for h in st.hypotheses], reverse=True)
    assert st.gamma == 0.4 and len(st.scores[0]) == len(st.completions[0].points)
    st2 = pp.step(side.obs, side.target, side.others, TASK)
    assert st2.n_views == 2 and set(np.unique(st2.view_ids)) == {0, 1}
    import json
    json.dumps(st2.summary())
    again = PerceptionPipeline()
    again.add_frame(top.obs, top.target)
    again = again.step(side.obs, side.target, [], TASK)
    assert np.array_equal(again.hypotheses[0].T_reg, st2.hypotheses[0].T_reg)


def test_pipeline_empty_mask_then_recovery(trial_frames):
    _, top, side = trial_frames
    pp = PerceptionPipeline()
    with pytest.raises(EmptyMaskError, match="not visible"):
        pp.step(top.obs, np.zeros_like(top.target), [], TASK)
    assert len(pp.frames) == len(pp.target_masks) == 1 and "no target points" in pp.notes[0]
    st = pp.step(side.obs, side.target, [], TASK)  # the first frame still gives free space
    assert st.hypotheses and set(np.unique(st.view_ids)) == {1}


def test_pipeline_all_nan_depth_and_bad_masks(trial_frames):
    _, top, _ = trial_frames
    pp = PerceptionPipeline()
    nan = Observation(top.obs.rgb, np.full_like(top.obs.depth, np.nan), top.obs.K, top.obs.T_base_cam)
    with pytest.raises(InvalidObservationError, match="no valid pixel"):
        pp.step(nan, top.target, [], TASK)
    assert not pp.frames and not pp.target_masks and "rejected" in pp.notes[0]
    with pytest.raises(InvalidObservationError, match="shape"):
        pp.step(top.obs, top.target[:, :-1], [], TASK)
    # a rejected frame is not kept: the next frame's view id indexes the kept frames
    st = pp.step(top.obs, top.target, [], TASK)
    assert set(np.unique(st.view_ids)) == {0} and pp.frames[0] is top.obs and any("rejected" in n for n in st.notes)
    three = np.zeros_like(top.target)
    v, u = np.nonzero(top.target)
    three[v[:3], u[:3]] = True
    with pytest.raises(EmptyMaskError):
        PerceptionPipeline().step(top.obs, three, [], TASK)
    # NaN depth under the whole target mask
    d = top.obs.depth.copy()
    d[top.target] = np.nan
    with pytest.raises(EmptyMaskError):
        PerceptionPipeline().step(Observation(top.obs.rgb, d, top.obs.K, top.obs.T_base_cam), top.target, [], TASK)


def test_pipeline_target_at_image_border_is_a_noted_degraded_result():
    rng = np.random.default_rng(3)
    tr = mug_trial(rng)
    # camera shifted so the mug is cut by the image edge
    eye = tr.T_base_obj[:3, 3] + [0.0, 0.0, 0.45]
    T = top_view_pose(eye=eye, target=tr.T_base_obj[:3, 3] + [0.0, 0.0, 0.0])
    T[:3, 3] += T[:3, :3] @ np.array([0.0, 0.26, 0.0])  # slide along image y: mug cut by the top edge
    f = render(tr.mesh, T)
    assert f.target[-1].any() or f.target[0].any() or f.target[:, 0].any() or f.target[:, -1].any()
    st = PerceptionPipeline().step(f.obs, f.target, [], TASK)
    assert any("border" in n for n in st.notes) and st.hypotheses


def test_pipeline_unknown_category_and_affordance(trial_frames):
    _, top, _ = trial_frames
    with pytest.raises(PerceptionError, match="available"):
        PerceptionPipeline().step(top.obs, top.target, [], TaskSpec("teapot", "handle", "teapot-pour"))
    with pytest.raises(PerceptionError, match="available part names"):
        PerceptionPipeline().step(top.obs, top.target, [], TaskSpec("mug", "spout", "mug-x"))


def test_pipeline_degenerate_tiny_targets_never_crash_untyped():
    """A target of 10-40 pixels (a far or barely visible object) gives a result or a typed error."""
    for n_px in (10, 12, 25, 40):
        f = render(box_mesh([0.45, 0.0, 0.01], [0.02, 0.02, 0.02]), top_view_pose())
        m = np.zeros_like(f.target)
        v, u = np.nonzero(f.target)
        m[v[:n_px], u[:n_px]] = True
        for cat, aff in (("mug", "handle"), ("knife", "handle"), ("scissors", "loop")):
            try:
                st = PerceptionPipeline().step(f.obs, m, [], TaskSpec(cat, aff, "x"))
                assert len(st.hypotheses) >= 1
            except AtapError:
                pass


def test_distinct_starts_keeps_the_best_pose_of_each_affordance_placement():
    rho0 = np.array([0.5, 0.9, 0.8, 0.1, 0.7])
    aff_c = np.array([[0, 0, 0], [0.1, 0, 0], [0.101, 0, 0], [0.3, 0, 0], [0, 0.002, 0]], float)
    np.testing.assert_array_equal(distinct_starts(rho0, aff_c, 0.01, 5), [1, 4, 3])   # 2 ~ 1, 0 ~ 4
    np.testing.assert_array_equal(distinct_starts(rho0, aff_c, 0.01, 2), [1, 4])
    np.testing.assert_array_equal(distinct_starts(rho0, aff_c, 0.0, 5), [1, 2, 4, 0, 3])
