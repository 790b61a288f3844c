"""Run a method on a simulated scene: the closed loop, grasp execution and GT evaluation.

Only this module (and eval) joins the planner with the simulator; ground truth is read here for
evaluation (GS, FGS, failure stage, affordance visibility), never passed to the planner.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from atap.episode.decisions import GraspDecision, NextView
from atap.errors import AtapError, ConfigError, GroundTruthAccessError, MissingDependencyError
from atap.observation import decimate_mask
from atap.sim.grasp_exec import GraspExecConfig, execute_grasp
from atap.sim.gt_visibility import affordance_visibility

FAILURE_STAGES = ("target_localisation", "affordance_prediction", "grasp_selection", "grasp_execution")
AFFORDANCE_TOL = 0.02   #: loose: predicted affordance centroid or median point within this of the GT affordance (m)
STRICT_AFFORDANCE_TOL = 0.01   #: strict: a predicted affordance point within this of the GT part is correct (m)
STRICT_AFFORDANCE_SHARE = 0.5  #: strict: the prediction is correct when more than this share of its points are
TARGET_IOU_OK = 0.5  #: the first frame's target mask localises the target when its IoU with the GT mask is at least this
GRASP_ON_AFF_TOL = 0.015  #: grasp centre within this of the GT affordance = functional selection (m)


@dataclass
class EpisodeResult:
    """Outcome of one episode (one results row)."""

    task: str
    seed: int
    method: str
    gs: bool
    fgs: bool
    steps: int
    o_aff: float
    failure_stage: str | None
    failure_reason: str
    affordance_visibility: float
    affordance_precision: float | None
    """Share of the predicted affordance points within STRICT_AFFORDANCE_TOL of the GT part (None: none predicted)."""
    target_iou: float | None
    """Target localisation: IoU of the first frame's target mask against the GT mask (None: no mask)."""
    affordance_loose_ok: bool
    """The loose criterion: predicted centroid or median point within AFFORDANCE_TOL of the GT affordance."""
    grasp: dict
    execution: dict
    timings: dict
    trace: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    session: object = field(default=None, repr=False, compare=False)
    """The live Session (frames, perception state, last plan) for reports; not serialised."""

    def to_dict(self, with_trace: bool = True) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "session"}
        if not with_trace:
            d.pop("trace")
        return d


def affordance_precision(predicted: np.ndarray | None, gt_affordance: np.ndarray) -> float | None:
    """Share of predicted affordance points (N, 3) within STRICT_AFFORDANCE_TOL of the GT affordance
    points (M, 3); None when nothing was predicted."""
    if predicted is None or len(predicted) == 0:
        return None
    d, _ = cKDTree(gt_affordance).query(np.asarray(predicted, float).reshape(-1, 3))
    return float(np.mean(d <= STRICT_AFFORDANCE_TOL))


def affordance_loose_ok(predicted: np.ndarray | None, gt_affordance: np.ndarray) -> bool:
    """The loose criterion: the predicted centroid or median point within AFFORDANCE_TOL of the GT affordance."""
    if predicted is None or len(predicted) == 0:
        return False
    gt = cKDTree(gt_affordance)
    return bool(gt.query(predicted.mean(axis=0))[0] <= AFFORDANCE_TOL or np.median(gt.query(predicted)[0]) <= AFFORDANCE_TOL)


def classify_failure(gt_affordance: np.ndarray, decision: GraspDecision | None, outcome, perception_ok: bool,
                     predicted_affordance: np.ndarray | None, iou: float | None = None) -> tuple[str | None, str]:
    """Failure-flow stage (paper Sec. V.D) from GT: where did the first thing go wrong?

    gt_affordance: (M, 3) GT affordance points at the target's pose when the grasp was chosen
    (before execution moved it). The affordance stage uses the strict criterion: more than
    STRICT_AFFORDANCE_SHARE of the predicted points within STRICT_AFFORDANCE_TOL of the GT part.
    iou: the first frame's target-mask IoU (:func:`target_iou`); below TARGET_IOU_OK the target was
    not localised."""
    if outcome is not None and outcome.fgs:
        return None, "ok"
    if not perception_ok:
        return "target_localisation", "target not segmented / perception failed"
    if iou is not None and iou < TARGET_IOU_OK:
        return "target_localisation", f"first target mask IoU < {TARGET_IOU_OK} against the GT mask"
    precision = affordance_precision(predicted_affordance, gt_affordance)
    if precision is None:
        return "affordance_prediction", "no affordance predicted"
    if precision <= STRICT_AFFORDANCE_SHARE:
        return "affordance_prediction", (f"predicted affordance is not on the GT affordance (≤ {STRICT_AFFORDANCE_SHARE:.0%} "
                                         f"of its points within {STRICT_AFFORDANCE_TOL * 100:.0f} cm)")
    gt = cKDTree(gt_affordance)
    if decision is None or not decision.ok:
        return "grasp_selection", decision.reason if decision is not None else "no grasp decision"
    if gt.query(decision.T_base_grasp[:3, 3])[0] > GRASP_ON_AFF_TOL:
        return "grasp_selection", "selected grasp is off the GT affordance"
    return "grasp_execution", outcome.reason if outcome is not None else "not executed"


def drive_session(session, world, progress=None, max_frames: int | None = None,
                  grasp_if_unreachable: bool = True):
    """The closed loop in the world, written once: step ``session``, move the camera to each NextView
    and hand it the new frame, until a GraspDecision or ``max_frames`` frames. When a view cannot be
    reached, with ``grasp_if_unreachable`` the session offers its next best candidate
    (:meth:`Session.view_unreachable`, noted; the grasp once none is left), else that NextView is
    returned. Returns (decision, camera poses of the frames)."""
    poses = [world.camera_pose()]
    decision = session.step()
    while isinstance(decision, NextView) and (max_frames is None or len(poses) < max_frames):
        res = world.move_camera_to(decision.T_base_cam)
        if not res.ok:
            if not grasp_if_unreachable:
                break
            decision = session.view_unreachable(f"view move failed: {res.reason}")
            continue
        poses.append(world.camera_pose())
        if progress:
            progress(f"view {decision.step}: ΔH={decision.scores.get('delta_H', 0):.3f} "
                     f"q̄={decision.scores.get('q_bar', 0):.3f} feasible={decision.scores.get('n_feasible')}")
        decision = session.step(frame_for(session.config, world))
    return decision, poses


def frame_for(config, world):
    """The world's next frame as the method may see it: with any mask provider but the simulator's
    ("sim", the perfect-masks ablation) the frame carries no simulator side channel (obs.sim = None),
    as a real camera's would not."""
    obs = world.observe()
    return obs if config.mask_provider == "sim" else replace(obs, sim=None)


def target_iou(world, target_id: int, session) -> float | None:
    """Target localisation (paper Sec. V.D), EVALUATION ONLY: IoU of the first frame's target mask
    against the target's GT mask rendered from that frame's pose, both at the perception's working
    resolution (the GT mask decimated like the frame); None without a kept frame."""
    if session is None or not session.perception.target_masks:
        return None
    mask = session.perception.target_masks[0]
    seg = np.asarray(world.render(session.frames[0].T_base_cam).sim.segmentation)
    gt = decimate_mask(np.where(seg >= 0, seg & ((1 << 24) - 1), -1) == target_id, seg.shape[1] // mask.shape[1])
    union = int(np.sum(mask | gt))
    return float(np.sum(mask & gt) / union) if union else None


def start_session_in_world(world, scene, method, config, instruction: str | None = None, observers=()):
    """A method's session on the world's initial frame (the instruction defaults to the scene task's).
    observers: called with each step's StepSnapshot (:mod:`atap.episode.snapshot`)."""
    from atap.episode.methods import build_method

    session = build_method(method, config, world, scene).start(instruction or scene.task.instruction,
                                                              frame_for(config, world))
    for fn in observers:
        session.add_observer(fn)
    return session


def run_session_in_world(world, scene, method, config, instruction: str | None = None, progress=None,
                         observers=()):
    """Drive a method's session in the world until its grasp decision; returns (session, decision,
    camera_poses). observers: see :func:`start_session_in_world`."""
    session = start_session_in_world(world, scene, method, config, instruction, observers)
    decision, poses = drive_session(session, world, progress)
    return session, decision, poses


#: GT candidates a non-PyBullet backend executes for the gt-grasp bound, and the executions each must pass
#: (the sampler's gt_candidates and gt_trials defaults).
BACKEND_GT_CANDIDATES, BACKEND_GT_TRIALS = 3, 2


def gt_grasp_decision(world, scene, exec_cfg=None) -> GraspDecision:
    """The ``gt-grasp`` bound's decision (ORACLE: GT meshes): the GT grasp whose execution proved the
    scene solvable (``scene.gt_grasp``), or, when the sampler did not verify one, the best grasp of
    the simulator's GT planner with a larger check budget (planned for ``exec_cfg``). In another
    backend than PyBullet, the first of the GT planner's candidates whose execution there gives FGS
    (from the current state, restored), as the sampler proves a draw in PyBullet."""
    from atap.sim.gt_grasps import executed_gt_grasp, gt_affordance_grasps

    g = scene.gt_grasp
    backend = getattr(world.cfg, "backend", "pybullet")
    if g is not None and backend != "pybullet":
        # the draw's GT grasp was proved in PyBullet, with its hand; prove one the same way in this backend
        proved, _ = executed_gt_grasp(world, scene.target_id, scene.seed, max_checked=30,
                                      exec_cfg=exec_cfg or GraspExecConfig(), candidates=BACKEND_GT_CANDIDATES,
                                      trials=BACKEND_GT_TRIALS)
        if proved is not None:
            return GraspDecision(proved.T_base_grasp, proved.width, proved.quality, {}, "gt-mesh", step=0,
                                 termination="gt", reason=f"the GT grasp whose execution in {backend} proved "
                                                          "the scene solvable there")
        return GraspDecision(g.T_base_grasp, g.width, g.quality, {}, "gt-mesh", step=0, termination="gt",
                             reason=f"fallback: no GT candidate executed in {backend}; the draw's "
                                    "PyBullet-verified GT grasp")
    if g is not None:
        return GraspDecision(g.T_base_grasp, g.width, g.quality, {}, "gt-mesh", step=0, termination="gt",
                             reason="the GT grasp whose execution proved the scene solvable")
    grasps = gt_affordance_grasps(world, scene.target_id, seed=scene.seed, max_checked=25, max_feasible=1,
                                  exec_cfg=exec_cfg)
    if not grasps:
        return GraspDecision(None, 0.0, 0.0, {}, "gt-mesh", ok=False, reason="no GT grasp passed the checks",
                             step=0, termination="gt")
    g = grasps[0]
    return GraspDecision(g.T_base_grasp, g.width, g.quality, {}, "gt-mesh", step=0, termination="gt",
                         reason="fallback: the scene has no execution-verified GT grasp; re-planned on the GT mesh "
                                "(not verified by execution)")


def run_episode(world, scene, method: str = "atap", config=None, instruction: str | None = None,
                progress=None, execute: bool = True, observers=(), exec_cfg=None) -> EpisodeResult:
    """One episode: closed loop with ``method`` from the initial view, then execute its grasp
    (``execute=False`` stops after the decision: GS/FGS are then False and execution is empty).
    ``gt-grasp`` runs no session: it executes :func:`gt_grasp_decision`. observers: see
    :func:`run_session_in_world`. exec_cfg: GraspExecConfig of the execution (defaults when None)."""
    from atap.episode.config import ATAPConfig

    config = config or ATAPConfig()
    t0 = time.perf_counter()
    target = scene.target_id
    session, decision, poses, error, notes = None, None, [], None, []
    try:
        if method == "gt-grasp":
            decision, poses = gt_grasp_decision(world, scene, exec_cfg), [world.camera_pose()]
            gt_planning = time.perf_counter() - t0
        else:
            session = start_session_in_world(world, scene, method, config, instruction, observers)
            decision, poses = drive_session(session, world, progress)
    except (GroundTruthAccessError, ConfigError, MissingDependencyError):
        raise       # a broken setup, not an episode outcome: the benchmark records an error row
    except AtapError as e:
        error = f"{type(e).__name__}: {e}"
        notes.append(f"episode stopped: {error}")
        poses = [f.T_base_cam for f in session.frames] if session is not None and session.frames else \
            [world.camera_pose()]
    loop_time = time.perf_counter() - t0
    vis = affordance_visibility(world, target, poses)
    iou = target_iou(world, target, session)
    # the affordance the grasp was ranked with (ATAP: A_ver or its fallback; baselines: theirs)
    predicted = world.affordance_points_world(target) if method == "gt-grasp" else (
        session.predicted_affordance() if session is not None else None)
    gt_affordance = world.affordance_points_world(target)
    outcome = None
    t1 = time.perf_counter()
    if execute and isinstance(decision, GraspDecision) and decision.ok:
        outcome = execute_grasp(world, decision.T_base_grasp, decision.width, target, cfg=exec_cfg or GraspExecConfig())
    exec_time = time.perf_counter() - t1
    stage, reason = classify_failure(gt_affordance, decision, outcome, error is None, predicted, iou)
    if stage == "target_localisation" and error is not None:
        reason = f"{reason}: {error}"
    timings: dict = {"loop": loop_time, "execution": exec_time, "total": time.perf_counter() - t0}
    trace = [r.to_dict() for r in session.trace] if session is not None else []
    if method == "gt-grasp" and isinstance(decision, GraspDecision):
        trace = [{"t": 0, "n_frames": 1, "decision": "grasp", "termination": "gt",
                  "timings": {"gt_planning": gt_planning},
                  "notes": [f"gt-grasp (ORACLE): GT-planned grasp on the GT mesh; {decision.reason}"]}]
    for rec in trace:
        for k, v in rec["timings"].items():
            timings[f"stage.{k}"] = timings.get(f"stage.{k}", 0.0) + float(v)
    if session is not None:
        notes = session.notes + notes
    return EpisodeResult(
        task=scene.task.task_id, seed=scene.seed, method=method, gs=bool(outcome.gs) if outcome else False,
        fgs=bool(outcome.fgs) if outcome else False, steps=len(poses) - 1, o_aff=float(scene.o_aff),
        failure_stage=stage, failure_reason=reason, affordance_visibility=vis,
        affordance_precision=affordance_precision(predicted, gt_affordance),
        target_iou=iou, affordance_loose_ok=affordance_loose_ok(predicted, gt_affordance),
        grasp=decision.to_dict() if decision is not None else {}, execution=outcome.to_dict() if outcome else {},
        timings=timings, trace=trace, notes=notes, session=session)
