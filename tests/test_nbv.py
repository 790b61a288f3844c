"""NBV equations (q_ver, q̄, w±, Ĥ, ΔH, c_move, v*), termination, and the ViewPlanner loop."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from atap.errors import UnreachableViewError
from atap.geometry.camera import intrinsics_from_fov, project_to_pixels
from atap.geometry.raycast import RayScene
from atap.geometry.transforms import look_at, make_T, rotation_angle
from atap.observation import Observation
from atap.perception.registration import hypothesis_entropy
from atap.perception.types import Box, Completion, Hypothesis
from atap.planning import (
    PlannerConfig,
    PlanningInputError,
    ViewPlanner,
    build_occlusion_scene,
    conditional_weights,
    disambiguation_gain,
    expected_posterior_entropy,
    expected_verification_gain,
    motion_cost,
    nbv_scores,
    partition_affordance,
    q_ver,
    select_next_best_view,
    should_terminate,
    unverified_ratio,
    visible,
)
from atap.planning.policy import PlanContext
from atap.robot import ReachResult


def ctx(hypotheses, weights, frames, boxes, centroid, checker, t=0, **kw) -> PlanContext:
    """The PlanContext of the planner's inputs (the session builds it from the perception state)."""
    return PlanContext(hypotheses=hypotheses, weights=weights, frames=frames, boxes=boxes, target_centroid=centroid,
                       checker=checker, t=t, **kw)

LN2 = np.log(2.0)
EPS = 1e-6


def H2(p):
    return -(p * np.log(p) + (1 - p) * np.log(1 - p))


# ---------------------------------------------------------------- hand-computed equations

def test_q_ver_hand_computed():
    q = q_ver(np.array([[2, 0], [1, 4]]), np.array([4, 8]), eps=0.0)
    np.testing.assert_allclose(q, [[0.5, 0.0], [0.125, 0.5]])
    assert q_ver(np.array([[3]]), np.array([3]), eps=1e-6)[0, 0] == pytest.approx(3 / (3 + 1e-6))
    with pytest.raises(PlanningInputError):
        q_ver(np.zeros((2, 3)), np.array([1, 2, 3]))


def test_q_bar_w_pm_H_hat_delta_H_hand_computed():
    w = np.array([0.5, 0.5])
    q = np.array([[0.8], [0.2]])
    assert expected_verification_gain(w, q)[0] == pytest.approx(0.5)
    wp, wm = conditional_weights(w, q, EPS)
    np.testing.assert_allclose(wp[:, 0], [0.8, 0.2])          # 0.5·0.8/0.5, 0.5·0.2/0.5
    np.testing.assert_allclose(wm[:, 0], [0.2, 0.8])          # 0.5·0.2/0.5, 0.5·0.8/0.5
    H_hat = expected_posterior_entropy(w, q, EPS)[0]
    assert H_hat == pytest.approx(0.5 * H2(0.8) + 0.5 * H2(0.2))   # = H2(0.8) = 0.500402
    assert H_hat == pytest.approx(0.500402, abs=1e-6)
    assert disambiguation_gain(LN2, [H_hat])[0] == pytest.approx(LN2 - 0.500402, abs=1e-6)


def test_perfectly_discriminating_view_resolves_all_entropy():
    w, q = np.array([0.5, 0.5]), np.array([[1.0], [0.0]])
    wp, wm = conditional_weights(w, q, EPS)
    np.testing.assert_allclose(wp[:, 0], [1.0, 0.0])
    np.testing.assert_allclose(wm[:, 0], [0.0, 1.0])
    assert expected_posterior_entropy(w, q, EPS)[0] == pytest.approx(0.0, abs=1e-12)
    # equal visibility under both hypotheses tells them nothing apart
    assert expected_posterior_entropy(w, np.array([[0.6], [0.6]]), EPS)[0] == pytest.approx(LN2)


def test_clipping_at_q_bar_zero_and_one():
    w = np.array([0.3, 0.7])
    # q̄ = 0: w⁺ = w·0/ε = 0, w⁻ = w·1/(1 − ε); Ĥ = 0·H(0) + 1·H(w/(1-ε)); no NaN
    wp, wm = conditional_weights(w, np.zeros((2, 1)), EPS)
    np.testing.assert_array_equal(wp, 0.0)
    np.testing.assert_allclose(wm[:, 0], w / (1 - EPS), rtol=1e-12)
    H_hat = expected_posterior_entropy(w, np.zeros((2, 1)), EPS)[0]
    assert H_hat == pytest.approx(-np.sum(w / (1 - EPS) * np.log(w / (1 - EPS))), rel=1e-12)
    assert abs(H_hat - hypothesis_entropy(w)) < 1e-5
    # q̄ = 1: w⁺ = w·1/(1 − ε), w⁻ = w·0/ε = 0
    wp, wm = conditional_weights(w, np.ones((2, 1)), EPS)
    np.testing.assert_allclose(wp[:, 0], w / (1 - EPS), rtol=1e-12)
    np.testing.assert_array_equal(wm, 0.0)
    assert np.isfinite(expected_posterior_entropy(w, np.ones((2, 1)), EPS)).all()


def test_entropy_and_delta_H_bounds():
    assert hypothesis_entropy(np.array([1.0, 0.0])) == 0.0
    assert hypothesis_entropy(np.ones(3) / 3) == pytest.approx(np.log(3))
    np.testing.assert_allclose(hypothesis_entropy(np.array([[0.5, 1.0], [0.5, 0.0]])), [LN2, 0.0])
    rng = np.random.default_rng(0)
    for _ in range(20):            # ΔH is a mutual information: 0 <= ΔH <= H_t (away from clipping)
        w = rng.dirichlet(np.ones(3))
        q = rng.uniform(0.01, 0.99, size=(3, 16))
        dH = disambiguation_gain(hypothesis_entropy(w), expected_posterior_entropy(w, q, EPS))
        assert (dH >= -1e-12).all() and (dH <= hypothesis_entropy(w) + 1e-12).all()


def test_motion_cost_pure_translation_and_rotation():
    cfg = PlannerConfig()                       # r = 0.5 → s_trans = 1 m; s_rot = π; weights 0.5 / 0.5
    T0 = np.eye(4)
    Tt = make_T(t=np.array([0.3, 0.4, 0.0]))    # 0.5 m, no rotation
    assert motion_cost(T0, Tt, cfg) == pytest.approx(0.5 * 0.5 / 1.0)
    Rz = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    assert motion_cost(T0, make_T(Rz), cfg) == pytest.approx(0.5 * (np.pi / 2) / np.pi)
    assert motion_cost(T0, make_T(Rz, [0.3, 0.4, 0.0]), cfg) == pytest.approx(0.5)
    assert motion_cost(T0, T0, cfg) == pytest.approx(0.0, abs=1e-7)
    # vectorised over candidates, agrees with the geodesic angle of geometry.transforms
    rng = np.random.default_rng(1)
    Ts = np.stack([make_T(Rotation.random(random_state=s).as_matrix(), rng.normal(size=3)) for s in range(10)])
    Tc = make_T(Rotation.random(random_state=99).as_matrix(), np.zeros(3))
    c = motion_cost(Tc, Ts, cfg)
    ref = [0.5 * np.linalg.norm(T[:3, 3]) + 0.5 * rotation_angle(Tc[:3, :3], T[:3, :3]) / np.pi for T in Ts]
    np.testing.assert_allclose(c, ref, atol=1e-7)


def test_select_next_best_view_argmax_feasible_and_motion_tiebreak():
    cfg = PlannerConfig()
    T_cur = np.eye(4)
    Ts = np.stack([make_T(t=[0.1, 0, 0]), make_T(t=[0.4, 0, 0]), make_T(t=[0.2, 0, 0])])
    w = np.array([0.5, 0.5])
    q = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.9]])           # view 2: discriminative
    j, s = select_next_best_view(q, w, T_cur, Ts, cfg)
    expected = s["delta_H"] + s["q_bar"] - 0.3 * s["c_move"]
    np.testing.assert_allclose(s["total"], expected)
    assert j == 2 and s["delta_H"][2] > 0.2 and abs(s["delta_H"][0]) < 1e-9
    # views 0 and 1 have equal gains: the nearer one wins once view 2 is infeasible
    j, s = select_next_best_view(q, w, T_cur, Ts, cfg, feasible=np.array([True, True, False]))
    assert j == 0 and s["total"][2] == -np.inf
    with pytest.raises(UnreachableViewError, match="no feasible"):
        select_next_best_view(q, w, T_cur, Ts, cfg, feasible=np.zeros(3, bool))
    with pytest.raises(PlanningInputError, match="summing to 1"):
        select_next_best_view(q, np.array([0.5, 0.6]), T_cur, Ts, cfg)


def test_single_hypothesis_has_zero_disambiguation_gain():
    cfg = PlannerConfig()
    Ts = np.stack([make_T(t=[0.1, 0, 0]), make_T(t=[0.2, 0, 0])])
    s = nbv_scores(np.array([[0.3, 0.7]]), np.array([1.0]), np.eye(4), Ts, cfg)
    np.testing.assert_array_equal(s["delta_H"], 0.0)
    np.testing.assert_allclose(s["total"], s["q_bar"] - 0.3 * s["c_move"])


# ---------------------------------------------------------------- termination

def test_unverified_ratio_uses_best_hypothesis():
    S = [np.array([True, False, False, False]), np.array([True, True, True, False])]
    U = [~S[0], ~S[1]]
    r, k = unverified_ratio(S, U, np.array([0.2, 0.8]), eps=0.0)
    assert (r, k) == (0.25, 1)
    r, k = unverified_ratio(S, U, np.array([0.8, 0.2]), eps=0.0)
    assert (r, k) == (0.75, 0)
    assert unverified_ratio([np.zeros(0, bool)], [np.zeros(0, bool)], np.array([1.0]))[0] == 0.0


@pytest.mark.parametrize("r_t, H_t, t, expected", [
    (0.1, 0.05, 1, (True, "verified")),
    (0.1, 0.05, 5, (True, "verified")),      # verified takes precedence over budget
    (0.3, 0.05, 1, (False, None)),           # r_t >= τ_r
    (0.1, 0.5, 1, (False, None)),            # H_t >= τ_H
    (0.2, 0.05, 1, (False, None)),           # strict <
    (0.9, 0.9, 5, (True, "budget")),         # t >= T
    (0.9, 0.9, 7, (True, "budget")),
    (0.9, 0.9, 4, (False, None)),
])
def test_should_terminate_branches(r_t, H_t, t, expected):
    assert should_terminate(r_t, H_t, t, PlannerConfig()) == expected


# ---------------------------------------------------------------- scene: two handle placements

K_CAM = intrinsics_from_fov(320, 240, 90.0)
SHAPE = (240, 320)
CENTROID = np.array([0.5, 0.0, 0.05])


def mug_completion(n_handle: int = 400) -> Completion:
    """Canonical mug: closed cylinder r=4 cm, h=10 cm + torus handle on +x (handle points = affordance)."""
    body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48, transform=make_T(t=[0, 0, 0.05]))
    R_x = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    handle = trimesh.creation.torus(0.025, 0.007, 48, 16, transform=make_T(t=[0.05, 0, 0.05]) @ R_x)
    pts, fi = trimesh.sample.sample_surface(handle, 4 * n_handle, seed=0)
    keep = np.nonzero(pts[:, 0] > 0.046)[0][:n_handle]
    mesh = trimesh.util.concatenate([body, handle])
    return Completion(points=pts[keep], normals=handle.face_normals[fi[keep]], part_labels=np.ones(len(keep), int),
                      part_names=("body", "handle"), category="mug",
                      mesh_vertices=np.asarray(mesh.vertices), mesh_faces=np.asarray(mesh.faces))


def mug_hypothesis(yaw: float, comp: Completion) -> Hypothesis:
    c, s = np.cos(yaw), np.sin(yaw)
    T = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [0.5, 0.0, 0.0])
    h = Hypothesis(T_reg=T, alpha=1.0, F=1.0, G=0.0, R=0.0, rho=0.0, points=np.zeros((0, 3)),
                   affordance_points=np.zeros((0, 3)), completion=comp)
    h.affordance_points = h.transform(comp.points)
    return h


def render_depth(scene: RayScene, T: np.ndarray) -> np.ndarray:
    """(H, W) float32 z-depth through pixel centres, NaN where nothing is hit."""
    h, w = SHAPE
    v, u = np.mgrid[0:h, 0:w]
    d = np.stack([(u + 0.5 - K_CAM[0, 2]) / K_CAM[0, 0], (v + 0.5 - K_CAM[1, 2]) / K_CAM[1, 1],
                  np.ones_like(u, float)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = scene.hit_distance(np.broadcast_to(T[:3, 3], d.shape), d @ T[:3, :3].T)
    return np.where(np.isfinite(t), t * d[:, 2], np.nan).reshape(h, w).astype(np.float32)


class AllReachable:
    def check_camera_pose(self, T):
        return ReachResult(ok=True)


class NoneReachable:
    def check_camera_pose(self, T):
        return ReachResult(ok=False, reason="ik")


@pytest.fixture(scope="module")
def world():
    """True mug has its handle at +y (h0); h1 predicts it at -y. Two boxes hide both handle sides
    from the initial low view from -x, so the initial frame verifies neither placement."""
    comp = mug_completion()
    h0, h1 = mug_hypothesis(np.pi / 2, comp), mug_hypothesis(-np.pi / 2, comp)
    boxes = [Box(center=np.array([0.40, s * 0.075, 0.09]), extent=np.array([0.03, 0.10, 0.18])) for s in (1, -1)]
    scene = RayScene()
    scene.add_mesh(h0.transform(comp.mesh_vertices), comp.mesh_faces)
    for b in boxes:
        scene.add_box(b.center, b.extent, b.R)
    scene.add_box(np.array([0.45, 0.0, -0.025]), np.array([0.8, 1.0, 0.05]))      # table top at z = 0
    T0 = look_at(np.array([0.05, 0.0, 0.12]), CENTROID)
    f0 = Observation(rgb=np.zeros(SHAPE + (3,), np.uint8), depth=render_depth(scene, T0), K=K_CAM, T_base_cam=T0)
    return {"h": [h0, h1], "boxes": boxes, "scene": scene, "f0": f0}


def observe(world, T):
    return Observation(rgb=np.zeros(SHAPE + (3,), np.uint8), depth=render_depth(world["scene"], T),
                       K=K_CAM, T_base_cam=T)


def emulated_weights(hyps, frames, boxes, eps_d=0.005, lam_G=0.3):
    """Minimal stand-in for the perception update (Eq. 3-4 with λ_R R_k omitted).

    F_k: fraction of A^(k) verified (depth-consistent) in some frame — the support a correct
    placement gets. G_k: fraction of A^(k) that some frame predicts visible (under h_k's own geometry
    and B_t) but measures *behind* the point by more than ε_d — observed free space where h_k
    claims surface, i.e. the paper's projected-depth ghost test. ρ_k = −[(1 − F_k) + λ_G G_k],
    w = softmax(ρ / σ_ρ) with σ_ρ = max(0.5 (max ρ − min ρ), 0.01).
    """
    rho = []
    for h in hyps:
        A = h.affordance_points
        S, _ = partition_affordance(h, frames, eps_d)
        ghost = np.zeros(len(A), bool)
        scene = build_occlusion_scene(boxes, h)
        for f in frames:
            vu, z, inside = project_to_pixels(A, f.K, f.T_base_cam, f.shape)
            D = f.depth[vu[:, 0], vu[:, 1]]
            seen = visible(A, f.T_base_cam, f.K, f.shape, scene)
            with np.errstate(invalid="ignore"):
                ghost |= seen & inside & np.isfinite(D) & (D > z + eps_d)
        rho.append(-((1 - S.mean()) + lam_G * ghost.mean()))
    rho = np.array(rho)
    sigma = max(0.5 * (rho.max() - rho.min()), 0.01)
    e = np.exp((rho - rho.max()) / sigma)
    return e / e.sum()


def test_chosen_view_disambiguates_and_observation_lowers_entropy(world):
    h0, h1 = world["h"]
    boxes, f0 = world["boxes"], world["f0"]
    planner = ViewPlanner()
    dec = planner.plan(ctx([h0, h1], np.array([0.5, 0.5]), [f0], boxes, CENTROID, AllReachable(), t=0))
    # precondition: the initial frame verifies neither placement (r_t = 1, H_t = ln 2)
    assert [int(s.sum()) for s in dec.S] == [0, 0]
    assert not dec.terminate and dec.H_t == pytest.approx(LN2)
    assert dec.n_candidates == 128 and dec.n_feasible == 128
    assert set(dec.timings) == {"verification", "feasibility", "view_scoring"}
    ch = dec.chosen_scores()
    # v* tells the placements apart: it sees one handle placement and none of the other
    assert ch["delta_H"] > 0.2 and max(ch["q_ver"]) > 0.3 and min(ch["q_ver"]) == 0.0
    # ... and it beats every view that sees both placements about equally (e.g. the top views)
    q = dec.scores["q_ver"]
    both = (q.min(axis=0) > 0.5 * q.max(axis=0)) & (q.max(axis=0) > 0.1)
    assert both.any() and ch["total"] > dec.scores["total"][both].max()
    assert ch["delta_H"] > dec.scores["delta_H"][both].max()

    # Execute v*: render the true scene from it, add the frame, re-verify, update weights.
    frames = [f0, observe(world, dec.next_view)]
    w_before = emulated_weights([h0, h1], [f0], boxes)
    np.testing.assert_allclose(w_before, [0.5, 0.5])
    w_after = emulated_weights([h0, h1], frames, boxes)
    assert w_after[0] > 0.8                          # evidence favours the true placement (h0)
    assert hypothesis_entropy(w_after) < hypothesis_entropy(w_before) - 0.2

    # Next step with the updated weights: k* = 0, and eventually h0's handle gets verified.
    dec2 = planner.plan(ctx([h0, h1], w_after, frames, boxes, CENTROID, AllReachable(), t=1))
    assert dec2.k_star == 0 and dec2.H_t < LN2 and not dec2.terminate
    frames.append(observe(world, dec2.next_view))
    dec3 = planner.plan(ctx([h0, h1], emulated_weights([h0, h1], frames, boxes), frames, boxes, CENTROID,
                        AllReachable(), t=2))
    assert dec3.S[0].sum() > 0.3 * len(dec3.S[0]) and dec3.S[1].sum() == 0   # wrong placement never verified
    assert dec3.r_t < dec.r_t


def test_dominant_hypothesis_view_sees_unverified_handle(world):
    h0 = world["h"][0]
    dec = ViewPlanner().plan(ctx([h0], np.array([1.0]), [world["f0"]], world["boxes"], CENTROID, AllReachable(), t=0))
    ch = dec.chosen_scores()
    assert ch["delta_H"] == 0.0 and ch["q_ver"][0] > 0.3
    # views whose line of sight to the handle is blocked by the boxes / body score q_ver = 0
    assert (dec.scores["q_ver"][0] == 0).sum() > 10


def test_planner_termination_branches(world):
    h0, h1 = world["h"]
    boxes, f0 = world["boxes"], world["f0"]
    p = ViewPlanner()
    d = p.plan(ctx([h0, h1], np.array([0.5, 0.5]), [f0], boxes, CENTROID, AllReachable(), t=5))
    assert (d.terminate, d.reason, d.n_candidates) == (True, "budget", 0)
    d = p.plan(ctx([h0, h1], np.array([0.5, 0.5]), [f0], boxes, CENTROID, NoneReachable(), t=0))
    assert (d.terminate, d.reason, d.n_feasible, d.next_view) == (True, "no_feasible_view", 0, None)
    assert d.to_dict()["feasibility"] == {"ik": 128}
    # K = 1 and the handle seen from both sides: verified (r_t < τ_r, H_t = 0)
    frames = [observe(world, look_at(CENTROID + 0.5 * np.array([np.cos(a), np.sin(a), 0.8]) / np.hypot(1, 0.8),
                                     CENTROID)) for a in np.deg2rad([30, 60, 90, 120, 150])]
    frames.append(observe(world, look_at(CENTROID + [0.0, 0.3, 0.0], CENTROID)))
    d = p.plan(ctx([h0], np.array([1.0]), frames, boxes, CENTROID, AllReachable(), t=2))
    assert d.r_t < 0.2 and (d.terminate, d.reason) == (True, "verified")
    empty = Hypothesis(T_reg=np.eye(4), alpha=1.0, F=1, G=0, R=0, rho=0, points=np.zeros((0, 3)),
                       affordance_points=np.zeros((0, 3)))
    d = p.plan(ctx([empty], np.array([1.0]), [f0], boxes, CENTROID, AllReachable(), t=0))
    assert (d.terminate, d.reason) == (True, "no_affordance")


class OnlyPositions:
    """Reachable only at the given camera positions (M, 3)."""

    def __init__(self, positions):
        self.positions = np.asarray(positions, float).reshape(-1, 3)

    def check_camera_pose(self, T):
        ok = len(self.positions) and np.min(np.linalg.norm(self.positions - T[:3, 3], axis=1)) < 1e-9
        return ReachResult(ok=bool(ok), reason="ok" if ok else "ik")


def test_reachable_r_t_excludes_points_no_feasible_view_can_verify(world):
    """r_t_scope="reachable": unverified handle points that no feasible candidate would see do not
    keep the loop going; "all" (the paper's Eq.) counts them, so the same state does not terminate."""
    h0, boxes = world["h"][0], world["boxes"]
    side = look_at(CENTROID + 0.5 * np.array([np.cos(np.deg2rad(60)), np.sin(np.deg2rad(60)), 0.8]) / np.hypot(1, 0.8),
                   CENTROID)
    frames = [world["f0"], observe(world, side)]
    d = ViewPlanner().plan(ctx([h0], np.array([1.0]), frames, boxes, CENTROID, AllReachable(), t=1))
    assert 0 < d.S[0].sum() < 0.8 * len(d.S[0]) and not d.terminate
    assert d.r_t <= d.r_t_all and d.r_t >= 0.2       # some views could still verify a lot
    blind = d.scores["candidate_index"][d.scores["q_ver"][0] == 0]
    assert len(blind) > 0
    only_blind = OnlyPositions(d.candidates[blind][:, :3, 3])
    d2 = ViewPlanner().plan(ctx([h0], np.array([1.0]), frames, boxes, CENTROID, only_blind, t=1))
    assert (d2.terminate, d2.reason) == (True, "verified") and d2.r_t == pytest.approx(0.0, abs=1e-6)
    assert d2.r_t_all == pytest.approx(d.r_t_all) and d2.r_t_all >= 0.2
    d3 = ViewPlanner(PlannerConfig(r_t_scope="all")).plan(ctx([h0], np.array([1.0]), frames, boxes, CENTROID,
                                                          only_blind, t=1))
    assert not d3.terminate and d3.r_t == pytest.approx(d3.r_t_all)


def test_contradicted_points_are_seen_through_not_occluded(world):
    f0 = world["f0"]
    cam = f0.T_base_cam[:3, 3]
    ray = CENTROID - cam
    ray /= np.linalg.norm(ray)
    D = float(np.nanmedian(f0.depth[f0.depth.shape[0] // 2 - 2:f0.depth.shape[0] // 2 + 3,
                                    f0.depth.shape[1] // 2 - 2:f0.depth.shape[1] // 2 + 3]))
    assert np.isfinite(D)
    z_axis = f0.T_base_cam[:3, 2]
    # points on the optical axis at depths D - 3 cm (seen through) and D + 3 cm (occluded)
    pts = cam + np.outer([(D - 0.03), (D + 0.03)], z_axis)
    from atap.planning.verification import contradicted_points
    np.testing.assert_array_equal(contradicted_points(pts, [f0], 0.005), [True, False])
    with pytest.raises(PlanningInputError):
        contradicted_points(np.zeros((3, 2)), [f0], 0.005)


def test_occluded_against_model_needs_the_model_to_predict_the_point_visible(world):
    """A point the depth shows a surface 3 cm in front of is contradicted when nothing in the model
    hides it, not when a model box does; seen-through and depth-consistent points are not."""
    from atap.planning.nbv import occluded_against_model

    f0, cfg = world["f0"], PlannerConfig()
    h, w = f0.depth.shape
    D = float(np.nanmedian(f0.depth[h // 2 - 2:h // 2 + 3, w // 2 - 2:w // 2 + 3]))
    z_axis, cam = f0.T_base_cam[:3, 2], f0.T_base_cam[:3, 3]
    pts = cam + np.outer([D + 0.03, D - 0.03, D], z_axis)          # behind the surface, seen through, on it
    empty = build_occlusion_scene([], None)
    np.testing.assert_array_equal(occluded_against_model(pts, [f0], empty, cfg), [True, False, False])
    blocker = build_occlusion_scene([Box(center=cam + (D - 0.1) * z_axis, extent=np.full(3, 0.05))], None)
    np.testing.assert_array_equal(occluded_against_model(pts, [f0], blocker, cfg), [False, False, False])


def test_consistent_r_t_leaves_out_points_a_view_measured_behind_a_surface(world):
    """r_t_scope="consistent": handle points that a frame should have seen under h_k* but measured
    behind a surface 3 cm in front of them no longer count as verifiable; "reachable" counts them."""
    h0, boxes = world["h"][0], world["boxes"]

    def around(deg):
        a = np.deg2rad(deg)
        return look_at(CENTROID + 0.5 * np.array([np.cos(a), np.sin(a), 0.8]) / np.hypot(1, 0.8), CENTROID)

    side = observe(world, around(60))
    blocked = observe(world, around(120))
    blocked = Observation(rgb=blocked.rgb, depth=blocked.depth - 0.03, K=blocked.K, T_base_cam=blocked.T_base_cam)
    frames = [world["f0"], side, blocked]
    plan = {scope: ViewPlanner(PlannerConfig(r_t_scope=scope)).plan(
        ctx([h0], np.array([1.0]), frames, boxes, CENTROID, AllReachable(), t=2)) for scope in ("reachable", "consistent")}
    np.testing.assert_array_equal(plan["reachable"].S[0], plan["consistent"].S[0])
    assert plan["consistent"].S[0].sum() > 0
    assert plan["consistent"].r_t < plan["reachable"].r_t - 0.05


def test_nothing_verified_is_never_verified():
    from atap.planning.nbv import reachable_unverified_ratio
    assert reachable_unverified_ratio(np.zeros(5, bool), np.zeros(5, bool)) == 1.0
    assert reachable_unverified_ratio(np.array([True, False]), np.zeros(2, bool)) == pytest.approx(0.0, abs=1e-5)


def test_r_t_scope_is_validated():
    from atap.errors import ConfigError
    with pytest.raises(ConfigError, match="r_t_scope"):
        PlannerConfig(r_t_scope="visible").validate()


def test_stop_on_verified_false_reports_verification_and_keeps_planning(world):
    """Grasp-aware verification needs the planner to say "verified" without stopping; the budget T
    still stops it."""
    h0 = world["h"][0]
    cfg = PlannerConfig(tau_r=1.01, tau_H=10.0, T=3)         # the verification condition always holds
    args = ([h0], np.array([1.0]), [world["f0"]], world["boxes"], CENTROID, AllReachable())
    stop = ViewPlanner(cfg).plan(ctx(*args, t=0))
    assert stop.terminate and stop.reason == "verified" and stop.verified
    go = ViewPlanner(cfg).plan(ctx(*args, t=0, stop_on_verified=False))
    assert not go.terminate and go.verified and go.next_view is not None
    last = ViewPlanner(cfg).plan(ctx(*args, t=3, stop_on_verified=False))
    assert last.terminate and last.reason == "verified"
    plain = ViewPlanner(PlannerConfig()).plan(ctx(*args, t=0, stop_on_verified=False))
    assert not plain.verified and not plain.terminate                   # r_t = 1 at t = 0: not verified


def test_planner_uses_the_contexts_H_t(world):
    """H_t comes from perception (Eq. 5, hypothesis_entropy) through the PlanContext; the planner does not
    recompute it: a high H_t in the context keeps the loop going where the recomputed one would stop."""
    h0 = world["h"][0]
    cfg = PlannerConfig(tau_r=1.01, tau_H=0.5)            # r_t < τ_r always: H_t decides
    args = ([h0], np.array([1.0]), [world["f0"]], world["boxes"], CENTROID, AllReachable())
    assert ViewPlanner(cfg).plan(ctx(*args)).reason == "verified"          # H(w = [1]) = 0
    d = ViewPlanner(cfg).plan(ctx(*args, H_t=2.0))
    assert not d.terminate and d.H_t == 2.0
