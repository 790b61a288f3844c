"""Baselines, ablations and bounds (issue 5 "Methods"): the METHODS registry, recon-nbv's volumetric
information gain, semantic-nbv's stop on an unoccluded target, fixed-view grounding, the oracle's views,
and one closed-loop episode per method (default run: one task per method; full methods × tasks: slow)."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from atap.episode.config import ATAPConfig
from atap.errors import ConfigError
from atap.episode.decisions import NextView
from atap.episode.methods import METHODS, build_method, describe_method, effective_config
from atap.episode.oracle import gt_visible_from
from atap.episode.session import AnyPose
from atap.episode.sim_episode import FAILURE_STAGES, run_episode
from atap.geometry.camera import backproject
from atap.geometry.raycast import box_mesh
from atap.geometry.transforms import apply
from atap.perception.types import Completion, Hypothesis
from atap.planning.baselines import (REASON_FIXED_VIEW, REASON_UNOCCLUDED, SOURCE_GROUNDED, SOURCE_VISIBLE_AFFORDANCE,
                                     SOURCE_VISIBLE_TARGET, FixedViewPlanner, SemanticNBVPlanner, ground_affordance)
from atap.planning.config import PlannerConfig
from atap.planning.policy import PlanContext
from atap.planning.recon import ReconConfig, information_gain, integrate_tsdf
from synthetic import orbit_pose, render


def ctx(hypotheses, weights, frames, boxes, centroid, checker, t=0, state=None) -> PlanContext:
    """The PlanContext of a baseline's inputs; ``state.points`` is the observed target cloud."""
    return PlanContext(hypotheses=hypotheses, weights=weights, frames=frames, boxes=boxes, target_centroid=centroid,
                       checker=checker, t=t, target_points=state.points)

TASKS = ("mug-pour", "knife-cut", "scissors-cut")
SCENE_SEEDS = {"mug-pour": 1, "knife-cut": 1, "scissors-cut": 1}   # mug / knife seed 1: cake-stand occlusion
DEFAULT_TASKS = ("mug-pour", "knife-cut")
GRASP_SOURCES = {
    "fixed-view": {SOURCE_VISIBLE_AFFORDANCE, SOURCE_VISIBLE_TARGET},
    "semantic-nbv": {SOURCE_GROUNDED, SOURCE_VISIBLE_AFFORDANCE, SOURCE_VISIBLE_TARGET},
    "atap-no-active": {"imagined"},
    "oracle-nbv": {"oracle-gt"},
    "gt-grasp": {"gt-mesh"},
}
ATAP_SOURCES = {"verified", "best-hypothesis", "none"}
T_ZERO = {"fixed-view", "atap-no-active", "gt-grasp"}

BOX_C = np.array([0.45, 0.0, 0.04])
BOX_E = np.array([0.08, 0.08, 0.08])


# ---------------------------------------------------------------------------------------------- helpers
def box_surface(center: np.ndarray, extent: np.ndarray, step: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """Dense samples (N, 3) of an axis-aligned box surface and the outward normal axis/sign (N, 2) of each."""
    pts, faces = [], []
    h = extent / 2.0
    for ax in range(3):
        a, b = [i for i in range(3) if i != ax]
        ua = np.arange(-h[a], h[a] + 1e-9, step)
        ub = np.arange(-h[b], h[b] + 1e-9, step)
        A, B = np.meshgrid(ua, ub, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((A.size, 3))
            p[:, a], p[:, b], p[:, ax] = A.ravel(), B.ravel(), sign * h[ax]
            pts.append(p + center)
            faces.append(np.tile([ax, sign], (A.size, 1)))
    return np.concatenate(pts), np.concatenate(faces)


def box_hypothesis(affordance_face: tuple[int, float]) -> Hypothesis:
    """A registered 'completion' = the box surface, with the affordance on one face (axis, sign)."""
    P, F = box_surface(BOX_C, BOX_E)
    m = (F[:, 0] == affordance_face[0]) & (F[:, 1] == affordance_face[1])
    V, Fc = box_mesh(BOX_C, BOX_E)
    comp = Completion(points=P, normals=np.zeros_like(P), part_labels=m.astype(int), part_names=("body", "part"),
                      category="box", mesh_vertices=V, mesh_faces=Fc)   # identity registration: canonical = base
    return Hypothesis(T_reg=np.eye(4), alpha=1.0, F=1.0, G=0.0, R=0.0, rho=0.0, points=P, affordance_points=P[m],
                      completion=comp)


def side_frame(azimuth: float):
    """The box on a table seen from azimuth (rad) at 20° elevation, 0.5 m away."""
    return render(box_mesh(BOX_C, BOX_E), orbit_pose(BOX_C, azimuth, np.deg2rad(20), 0.5))


def observed_points(frame) -> np.ndarray:
    p, _ = backproject(frame.obs.depth, frame.obs.K, frame.target)
    return apply(frame.obs.T_base_cam, p)


# ---------------------------------------------------------------------------------------------- registry
def test_registry_has_every_method_documented():
    expected = {"atap", "fixed-view", "recon-nbv", "semantic-nbv", "atap-no-active", "atap-single-hyp",
                "random-nbv", "oracle-nbv"}
    assert expected <= set(METHODS)
    for mid, builder in METHODS.items():
        assert builder.__doc__ and len(builder.__doc__.split()) > 8, mid
        d = describe_method(mid, ATAPConfig())
        json.dumps(d)
        assert d["id"] == mid and d["config_hash"]
    cfg = ATAPConfig()
    assert effective_config("fixed-view", cfg).planner.T == 0
    assert effective_config("atap-no-active", cfg).planner.T == 0
    assert effective_config("atap-single-hyp", cfg).perception.registration.K == 1
    assert effective_config("recon-nbv", cfg) == cfg
    tuned = cfg.with_overrides(["recon.min_gain=7", "grounding.max_target_occlusion=0.3", "oracle.seen_fraction=0.5"])
    assert effective_config("recon-nbv", tuned).recon.min_gain == 7
    assert effective_config("recon-nbv", tuned).grounding == cfg.grounding       # not read by recon-nbv
    assert effective_config("semantic-nbv", tuned).grounding.max_target_occlusion == 0.3
    assert effective_config("oracle-nbv", tuned).oracle.seen_fraction == 0.5
    assert effective_config("atap", tuned) == cfg
    assert describe_method("recon-nbv", tuned)["params"] == {"recon": tuned.recon.to_dict()}
    assert describe_method("oracle-nbv")["oracle"] and not describe_method("atap")["oracle"]
    assert describe_method("fixed-view")["config_hash"] != describe_method("atap")["config_hash"]
    assert effective_config("atap-observed-grasp", cfg).grasp_completion_radius == 0
    assert cfg.grasp_completion_radius > 0 and cfg.grasp_generator == "single-view"
    assert describe_method("atap-observed-grasp")["config_hash"] != describe_method("atap")["config_hash"]
    assert describe_method("gt-grasp")["oracle"]
    with pytest.raises(ConfigError, match="gt-grasp runs no session"):
        METHODS["gt-grasp"](cfg, None, None, None)


# ---------------------------------------------------------------------------------------------- recon-nbv
def test_tsdf_integration_axes():
    """Seen from −x: voxels just in front of the −x face are observed free (tsdf > 0), voxels just
    behind it are rear side (tsdf < 0), the box's +x half far behind is unobserved."""
    f = side_frame(np.pi)
    grid = integrate_tsdf([f.obs], BOX_C)
    vs = grid.voxel_size

    def at(p):
        i, j, k = np.floor((np.asarray(p) - grid.origin) / vs).astype(int)
        return grid.tsdf[i, j, k], grid.weight[i, j, k]

    front = BOX_C + [-0.04 - 1.5 * vs, 0, 0.01]
    behind = BOX_C + [-0.04 + 1.5 * vs, 0, 0.01]
    far_behind = BOX_C + [0.03, 0, 0.0]
    assert at(front)[1] > 0 and at(front)[0] > 0
    assert at(behind)[1] > 0 and at(behind)[0] < 0
    assert at(far_behind)[1] == 0


def test_recon_gain_prefers_the_unseen_side():
    """A TSDF of a box seen from one side gives more gain to the opposite view than to the same view
    again; after integrating the opposite view, its gain drops."""
    f1, f2 = side_frame(np.pi), side_frame(0.0)
    lo, hi = BOX_C - BOX_E / 2 - 0.02, BOX_C + BOX_E / 2 + 0.02
    views = np.stack([f1.obs.T_base_cam, f2.obs.T_base_cam])
    K, shape = f1.obs.K, f1.obs.depth.shape
    g = information_gain(integrate_tsdf([f1.obs], BOX_C), views, K, shape, lo, hi)
    assert g[1] > g[0] and g[1] >= ReconConfig().min_gain
    g2 = information_gain(integrate_tsdf([f1.obs, f2.obs], BOX_C), views, K, shape, lo, hi)
    assert g2[1] < g[1]
    # vectorised result does not depend on batching
    g_small = information_gain(integrate_tsdf([f1.obs], BOX_C), views, K, shape, lo, hi,
                               ReconConfig(max_samples=1000))
    assert np.array_equal(g, g_small)


# ---------------------------------------------------------------------------------------------- grounding
def test_ground_affordance_labels_only_observed_points_near_the_part():
    f = side_frame(np.pi)                      # camera on the −x side: the −x face is visible
    P = observed_points(f)
    lab = ground_affordance(P, box_hypothesis((0, -1.0)), 0.01)
    assert lab.sum() > 50 and np.all(np.abs(P[lab, 0] - (BOX_C[0] - 0.04)) < 0.006)
    assert not ground_affordance(P, box_hypothesis((0, 1.0)), 0.01).any()       # hidden +x face: nothing grounded
    assert not ground_affordance(P + [0, 0, 0.5], box_hypothesis((0, -1.0)), 0.01).any()   # far from the model


def test_fixed_view_grasps_on_visible_affordance_or_falls_back():
    f = side_frame(np.pi)
    state = SimpleNamespace(points=observed_points(f))
    planner = FixedViewPlanner(PlannerConfig(T=0))
    for face, source in (((0, -1.0), SOURCE_VISIBLE_AFFORDANCE), ((0, 1.0), SOURCE_VISIBLE_TARGET)):
        dec = planner.plan(ctx([box_hypothesis(face)], np.ones(1), [f.obs], [], BOX_C, AnyPose(), 0, state=state))
        assert dec.terminate and dec.reason == REASON_FIXED_VIEW and dec.next_view is None
        assert dec.grasp_affordance.source == source
        assert (len(dec.grasp_affordance.points) > 0) == (source == SOURCE_VISIBLE_AFFORDANCE)


# ---------------------------------------------------------------------------------------------- semantic-nbv
def occluded(frame, share: float):
    """The frame with a flat occluder 0.3 m from the camera over the left ``share`` of the image columns."""
    depth = frame.obs.depth.copy()
    cols = np.zeros(depth.shape, bool)
    cols[:, : int(share * depth.shape[1])] = True
    depth[cols] = 0.3
    return SimpleNamespace(obs=replace(frame.obs, depth=depth), target=frame.target & ~cols)


def test_semantic_nbv_stops_when_the_target_is_unoccluded_whatever_the_affordance():
    """APeG-like stop: the target is fully visible, so semantic-nbv stops at t = 0 even though the
    affordance face is hidden; it grasps on what it could ground (here: nothing, the recorded fallback)."""
    f = side_frame(np.pi)
    state = SimpleNamespace(points=observed_points(f))
    planner = SemanticNBVPlanner(PlannerConfig())
    for face, source in (((0, -1.0), SOURCE_GROUNDED), ((0, 1.0), SOURCE_VISIBLE_TARGET)):
        dec = planner.plan(ctx([box_hypothesis(face)], np.ones(1), [f.obs], [], BOX_C, AnyPose(), 0, state=state))
        assert dec.terminate and dec.reason == REASON_UNOCCLUDED and dec.t == 0, dec.message
        assert dec.grasp_affordance.source == source


def test_semantic_nbv_moves_while_the_target_is_partly_occluded():
    """Half the target hidden in the current view: semantic-nbv moves, even with the affordance in sight."""
    f = occluded(side_frame(np.pi), 0.5)
    state = SimpleNamespace(points=observed_points(f))
    dec = SemanticNBVPlanner(PlannerConfig()).plan(ctx([box_hypothesis((0, -1.0))], np.ones(1), [f.obs], [], BOX_C,
                                                   AnyPose(), 0, state=state))
    assert not dec.terminate and dec.next_view is not None
    assert dec.chosen_scores()["target_occlusion"] > 0.3


def test_semantic_nbv_looks_for_unseen_target_surface_when_affordance_hidden():
    f = occluded(side_frame(np.pi), 0.5)
    state = SimpleNamespace(points=observed_points(f))
    planner = SemanticNBVPlanner(PlannerConfig())
    dec = planner.plan(ctx([box_hypothesis((0, 1.0))], np.ones(1), [f.obs], [], BOX_C, AnyPose(), 0, state=state))
    assert not dec.terminate and dec.next_view is not None
    chosen = dec.chosen_scores()
    assert chosen["q_sem"] > 0 and chosen["new_visible"] > 0
    # without the motion cost, the chosen view looks from the unseen (+x) half, not the side already observed
    dec0 = SemanticNBVPlanner(PlannerConfig(w_c=0.0)).plan(ctx([box_hypothesis((0, 1.0))], np.ones(1), [f.obs], [],
                                                           BOX_C, AnyPose(), 0, state=state))
    assert dec0.next_view[0, 3] > BOX_C[0]
    assert dec0.chosen_scores()["new_visible"] > chosen["new_visible"]
    dec_budget = planner.plan(ctx([box_hypothesis((0, 1.0))], np.ones(1), [f.obs], [], BOX_C, AnyPose(), 5, state=state))
    assert dec_budget.terminate and dec_budget.reason == "budget"


# ---------------------------------------------------------------------------------------------- scenes
_SCENES: dict = {}


@pytest.fixture(scope="module")
def scenes():
    """Lazily sampled scenes per task (shared; each test restores the saved state)."""
    from atap.sim.scenes import sample_scene

    def get(task: str):
        if task not in _SCENES:
            try:
                world, scene = sample_scene(task, SCENE_SEEDS[task])
            except RuntimeError as e:     # sampled once: later tests of the task fail fast with the same error
                _SCENES[task] = e
                raise
            _SCENES[task] = (world, scene, world.save_state(), world.panda.arm_q())
        if isinstance(_SCENES[task], Exception):
            raise RuntimeError(f"scene sampling failed for {task} (see the first failing test): {_SCENES[task]}")
        world, scene, state, q0 = _SCENES[task]
        world.restore_state(state)
        world.panda.set_arm_q(q0)
        return world, scene

    yield get
    for entry in _SCENES.values():
        if not isinstance(entry, Exception):
            entry[0].close()
    _SCENES.clear()


def test_oracle_chooses_a_view_with_more_gt_affordance(scenes):
    world, scene = scenes("mug-pour")
    assert scene.o_aff >= 0.5, f"expected an occluded scene, got o_aff={scene.o_aff:.2f} ({scene.mode})"
    T0 = world.camera_pose()
    session = build_method("oracle-nbv", ATAPConfig(), world, scene).start(scene.task.instruction, world.observe())
    decision = session.step()
    assert isinstance(decision, NextView)
    vis = gt_visible_from(world, scene.target_id, [T0, decision.T_base_cam])
    assert vis[1].sum() > vis[0].sum()
    assert decision.scores["new_visible"] == (vis[1] & ~vis[0]).sum() > 0
    assert session.force_grasp("test").affordance_source == "oracle-gt"   # its grasp is ranked on the GT part


def _check_result(res, method: str, cfg: ATAPConfig):
    d = res.to_dict()
    json.dumps(d, default=str)
    assert res.method == method
    assert isinstance(res.gs, bool) and isinstance(res.fgs, bool) and res.fgs <= res.gs
    assert res.trace, f"{method}: empty trace ({res.notes})"
    T = effective_config(method, cfg).planner.T
    assert 0 <= res.steps <= T
    if method in T_ZERO:
        assert res.steps == 0
    last = res.trace[-1]
    assert last["decision"] == "grasp" and last["termination"]
    assert sum(r["decision"] == "view" for r in res.trace) >= res.steps
    assert res.failure_stage is None or res.failure_stage in FAILURE_STAGES
    assert 0.0 <= res.affordance_visibility <= 1.0
    if res.grasp:
        assert res.grasp["affordance_source"] in GRASP_SOURCES.get(method, ATAP_SOURCES)
    if method == "fixed-view":
        assert last["termination"] == REASON_FIXED_VIEW


def _run(scenes, method: str, task: str):
    world, scene = scenes(task)
    cfg = ATAPConfig()
    res = run_episode(world, scene, method, cfg)
    _check_result(res, method, cfg)
    return res


@pytest.mark.parametrize("method,task", [(m, DEFAULT_TASKS[i % len(DEFAULT_TASKS)]) for i, m in enumerate(METHODS)])
def test_every_method_runs_an_episode(scenes, method, task):
    _run(scenes, method, task)


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_runs_an_episode_per_task(scenes, method, task):
    _run(scenes, method, task)


@pytest.mark.parametrize("overrides", [[], ["recon.min_gain=7", "planner.T=3", "single_view.n_seeds=64"]])
def test_config_hashes_differ_exactly_where_effective_configs_differ(overrides):
    """Results rows key on the effective config's hash: two methods share a hash only when they run
    the same effective config (e.g. random-nbv and atap differ by view policy, keyed by method id)."""
    cfg = ATAPConfig().with_overrides(overrides)
    eff = {m: effective_config(m, cfg) for m in METHODS}
    for a in METHODS:
        for b in METHODS:
            same = eff[a].to_dict() == eff[b].to_dict()
            assert (eff[a].hash() == eff[b].hash()) == same, (a, b)
    assert len({e.hash() for e in eff.values()}) >= 4       # full, T = 0, K = 1, observed-grasp (+ tuned sections)
    assert eff["fixed-view"].to_dict()["planner"]["T"] == 0 != eff["atap"].to_dict()["planner"]["T"]
