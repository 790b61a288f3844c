"""The public, simulator-independent ATAP API (paper Sec. IV): observe → imagine → verify → plan → grasp.

    session = ATAP(config, robot=my_checker).start("pour some water", obs0)
    decision = session.step()            # NextView(T_base_cam, scores) or GraspDecision(...)
    while isinstance(decision, NextView):
        move the camera; decision = session.step(new_obs)

``session.trace`` holds one record per step: hypotheses (T, α, ρ, w), H_t, r_t, the chosen view
and its score terms, the number of feasible candidates, stage timings, and every fallback.
``session.add_observer(fn)`` also hands ``fn`` a :class:`~atap.episode.snapshot.StepSnapshot` (the same
step with its clouds, hypotheses, view scores and grasp candidates) at the end of every step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree

from atap.episode.config import ATAPConfig
from atap.episode.decisions import GraspDecision, NextView
from atap.episode.grasp_aware import add_grasp_view_term, grasp_support
from atap.episode.snapshot import (SNAPSHOT_TOP_GRASPS, GraspSnapshot, Observer, StepSnapshot, hypothesis_snapshots,
                                   view_scores)
from atap.errors import AtapError, ConfigError, EmptyMaskError, InvalidObservationError, PerceptionError
from atap.geometry.sampling import voxel_downsample
from atap.grasping.gripper import HANDS
from atap.grasping.hypotheses import hypothesis_grasp_quality
from atap.grasping.ranking import rank_grasps_with_info
from atap.grasping.registry import make_grasp_generator
from atap.observation import Observation
from atap.perception.frame_points import frame_points
from atap.perception.masks import make_mask_provider
from atap.perception.pipeline import PerceptionPipeline
from atap.perception.task import make_task_parser
from atap.perception.types import TaskSpec
from atap.planning.nbv import ViewPlanner
from atap.planning.policy import PlanContext, ViewPolicy
from atap.robot import ReachabilityChecker, ReachResult


class GraspChecker(Protocol):
    """Robot-side check of a grasp: IK of the hand at the grasp and its pre-grasp, collisions."""

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult: ...


@runtime_checkable
class PerceivedScene(Protocol):
    """A checker whose collision model is the perceived scene; the session updates it every step."""

    def update_scene(self, target_points: np.ndarray, scene_points: np.ndarray, boxes) -> None: ...


class AnyPose:
    """Reachability checker that accepts every pose (no robot model). Recorded in the trace."""

    name = "any-pose"

    def check_camera_pose(self, T_base_cam: np.ndarray) -> ReachResult:
        return ReachResult(True, "ok")

    def check_grasp_pose(self, T_base_grasp: np.ndarray, width: float) -> ReachResult:
        return ReachResult(True, "ok")


def grasp_generator_for(config: ATAPConfig):
    """The grasp generator ``config`` names, for its hand, with its own config section (single_view /
    antipodal) or ``grasp_generator_options`` for the others."""
    own = {"antipodal": config.antipodal, "single-view": config.single_view}.get(config.grasp_generator)
    options = own.to_dict() if own is not None else dict(config.grasp_generator_options)
    return make_grasp_generator(config.grasp_generator, config.planned_hand, **options)


def check_setup(config: ATAPConfig) -> None:
    """Build the components ``config`` names (task parser, mask provider, perception, grasp generator)
    once, without a world: a bad id or a missing extra raises ConfigError / MissingDependencyError
    here, before a benchmark runs any episode with it."""
    make_task_parser(config.task_parser)
    make_mask_provider(config.mask_provider, config.perception, config.segmenter)
    PerceptionPipeline(config.perception)
    grasp_generator_for(config)


@dataclass
class StepRecord:
    """One planning step of the trace (JSON-able via to_dict)."""

    t: int
    n_frames: int
    hypotheses: list[dict]
    H_t: float
    r_t: float | None
    decision: str
    termination: str | None = None
    view: dict | None = None
    n_candidates: int = 0
    n_feasible: int = 0
    timings: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _hypothesis_summary(h, w: float) -> dict:
    return {"T_reg": np.round(h.T_reg, 5).tolist(), "alpha": round(float(h.alpha), 5), "F": round(float(h.F), 4),
            "G": round(float(h.G), 4), "R": round(float(h.R), 5), "rho": round(float(h.rho), 5),
            "w": round(float(w), 5), "merged": int(h.merged), "n_affordance": int(len(h.affordance_points)),
            "affordance_centroid": (np.round(h.affordance_points.mean(axis=0), 4).tolist()
                                    if len(h.affordance_points) else None)}


#: Alternatives :meth:`Session.view_unreachable` offers for one plan before it selects the grasp.
MAX_VIEW_RETRIES = 5


class Session:
    """One episode of the ATAP loop for a parsed task. Create it with :meth:`ATAP.start`."""

    def __init__(self, config: ATAPConfig, task: TaskSpec, robot, view_policy: ViewPolicy | None = None,
                 mask_provider=None):
        self.config = config
        self.task = task
        self.robot = robot
        self.rng = np.random.default_rng(config.seed)
        self.masks = mask_provider if mask_provider is not None else \
            make_mask_provider(config.mask_provider, config.perception, config.segmenter)
        self.masks.reset()
        self.perception = PerceptionPipeline(config.perception)
        self.view_policy = view_policy if view_policy is not None else ViewPlanner(config.planner)
        self.grasp_generator = grasp_generator_for(config)
        self.t = 0
        self.trace: list[StepRecord] = []
        self.notes: list[str] = []
        self._state = None          # the latest PerceptionState
        self._last_plan = None      # the latest PlanDecision
        self._tried: set[int] = set()   # candidate indices of the latest plan already handed out as NextView
        self._grasp_affordance: np.ndarray | None = None   # (M, 3) the set the grasp was ranked with
        self._scene_cache = None
        self._ingest_s = 0.0        # seconds spent in add_observation since the last step (its perception_update)
        self.done = False
        self._observers: list[Observer] = []
        if isinstance(robot, AnyPose):
            self.notes.append("no robot model given: every view and grasp is assumed reachable")

    @property
    def frames(self) -> list[Observation]:
        """The episode's frames, in order (owned by the perception pipeline; read only)."""
        return self.perception.frames

    @property
    def state(self):
        """The latest :class:`~atap.perception.pipeline.PerceptionState` (None before the first step)."""
        return self._state

    def predicted_affordance(self) -> np.ndarray | None:
        """(M, 3) the affordance the episode acted on: once a grasp was selected, the set it was ranked
        with (A_ver, or a baseline's own; (0, 3) when it ranked by quality alone, e.g. fixed-view's
        visible-target fallback); before that, the best hypothesis' A^(k*) of the latest step. None
        without a perception state or hypothesis."""
        if self._grasp_affordance is not None:
            return self._grasp_affordance
        if self._state is None or not self._state.hypotheses:
            return None
        plan = self._last_plan
        return self._state.hypotheses[plan.k_star if plan is not None else 0].affordance_points

    def add_observer(self, fn: Observer) -> None:
        """Call ``fn(StepSnapshot)`` at the end of every later step (viewers, reports)."""
        self._observers.append(fn)

    def _emit(self, plan, rec: "StepRecord", decision, grasps: GraspSnapshot | None = None) -> None:
        if not self._observers:
            return
        state = self._state
        snap = StepSnapshot(t=rec.t, record=rec.to_dict(), observation=self.frames[-1], target_points=state.points,
                            scene_points=self.scene_points(), boxes=list(state.boxes),
                            hypotheses=hypothesis_snapshots(state, plan), k_star=int(plan.k_star), H_t=float(plan.H_t),
                            decision=decision, views=view_scores(plan), grasps=grasps)
        for fn in self._observers:
            fn(snap)

    # ------------------------------------------------------------------ observations
    def add_observation(self, obs: Observation) -> None:
        """Condition a frame (:meth:`PerceptionPipeline.condition`: depth filters, decimation to the working
        resolution), segment it and hand it to perception, which keeps it (frames accumulate over the
        episode). A malformed frame raises InvalidObservationError and is not kept."""
        if not isinstance(obs, Observation):
            raise InvalidObservationError(f"expected an atap.observation.Observation, got {type(obs).__name__}")
        t0 = time.perf_counter()
        obs = self.perception.condition(obs)   # validated first: a malformed frame is reported as such
        hint = getattr(self.masks, "hint_target", None)
        if hint is not None and self._state is not None and self._state.best is not None:
            hint(self._state.best.points)          # the registered model keeps the target's identity
        m = self.masks.masks(obs, self.task)
        self.notes.extend(f"frame {len(self.frames)} masks: {n}" for n in m.notes)
        self.perception.add_frame(obs, m.target, m.others)
        self._ingest_s += time.perf_counter() - t0

    # ------------------------------------------------------------------ the loop
    def step(self, obs: Observation | None = None) -> NextView | GraspDecision:
        """Ingest ``obs`` (if given), re-run perception, and decide: next view or grasp."""
        if self.done:
            raise AtapError("this session already returned its grasp; start a new one with ATAP.start")
        if obs is not None:
            self.add_observation(obs)
        t0 = time.perf_counter()
        if not self.frames:
            raise AtapError("no observation yet: pass one to ATAP.start or session.step(obs)")
        notes: list[str] = []
        try:
            self._state = self.perception.run(self.task)
        except (EmptyMaskError, PerceptionError) as e:
            if self._state is None:
                raise
            notes.append(f"perception update failed on frame {len(self.frames) - 1} ({type(e).__name__}: {e}); "
                         "kept the previous state")
        state = self._state
        if isinstance(self.robot, PerceivedScene):        # feasibility from perception: hand it the scene
            self.robot.update_scene(state.points, self.scene_points(), state.boxes)
        notes.extend(getattr(state, "notes", []) or [])
        timings = {"perception_update": self._ingest_s + time.perf_counter() - t0, **dict(state.timings)}
        self._ingest_s = 0.0
        grasp_aware = self.config.grasp_aware_verification and isinstance(self.view_policy, ViewPlanner)
        plan = self.view_policy.plan(PlanContext(
            hypotheses=tuple(state.hypotheses), weights=state.weights, frames=tuple(self.frames), boxes=tuple(state.boxes),
            checker=self.robot, t=self.t, target_points=state.points, H_t=state.entropy,
            stop_on_verified=not grasp_aware))
        self._last_plan = plan
        self._tried = {plan.next_index} if plan.next_index is not None else set()
        timings.update(plan.timings)
        hyps = [_hypothesis_summary(h, w) for h, w in zip(state.hypotheses, state.weights)]
        rec = StepRecord(t=self.t, n_frames=len(self.frames), hypotheses=hyps, H_t=float(plan.H_t),
                         r_t=float(plan.r_t), decision="", n_candidates=plan.n_candidates,
                         n_feasible=plan.n_feasible, timings=timings, notes=notes)
        if grasp_aware:
            self._grasp_aware(plan, rec)
        if not plan.terminate:
            scores = plan.chosen_scores()
            scores.update(n_candidates=plan.n_candidates, n_feasible=plan.n_feasible)
            rec.decision, rec.view = "view", {"T_base_cam": np.round(plan.next_view, 6).tolist(), **scores}
            self.trace.append(rec)
            decision = NextView(np.asarray(plan.next_view), scores, step=self.t + 1)
            self._emit(plan, rec, decision)
            self.t += 1
            return decision
        rec.decision, rec.termination = "grasp", plan.reason
        if plan.message:
            notes.append(plan.message)
        decision, grasps = self._select_grasp(plan, rec)
        self.trace.append(rec)
        self.done = True
        self._emit(plan, rec, decision, grasps)
        return decision

    def view_unreachable(self, reason: str = "unreachable") -> NextView | GraspDecision:
        """The robot could not reach the last NextView (its own planner's IK or collision check failed): the
        next best feasible candidate of the same plan, by its NBV total, as a new NextView (noted in the
        trace); after :data:`MAX_VIEW_RETRIES` alternatives, or when none is left, the grasp
        (:meth:`force_grasp` with "view_unreachable")."""
        plan = self._last_plan
        if plan is None or self.done:
            raise AtapError("view_unreachable needs a pending NextView from step()")
        self.notes.append(f"view {self.t} unreachable ({reason})")
        sc = plan.scores or {}
        if "total" in sc and "candidate_index" in sc and plan.candidates is not None and \
                len(self._tried) <= MAX_VIEW_RETRIES:
            for j in np.argsort(-np.asarray(sc["total"], float), kind="stable"):
                idx = int(sc["candidate_index"][j])
                if idx not in self._tried:
                    self._tried.add(idx)
                    self.notes.append(f"view {self.t}: the next best candidate ({len(self._tried)} tried)")
                    return NextView(np.asarray(plan.candidates[idx]), {"total": float(sc["total"][j])}, step=self.t)
        return self.force_grasp("view_unreachable")

    def force_grasp(self, reason: str = "forced") -> GraspDecision:
        """Stop the view loop now (e.g. the chosen view could not be reached) and select the grasp
        from the latest perception state and verification partition."""
        plan = self._last_plan
        if plan is None:
            raise AtapError("force_grasp needs one step() first")
        rec = StepRecord(t=self.t, n_frames=len(self.frames), hypotheses=[], H_t=float(plan.H_t),
                         r_t=float(plan.r_t), decision="grasp", termination=reason,
                         notes=[f"view loop stopped early: {reason}"])
        plan.reason = reason
        decision, grasps = self._select_grasp(plan, rec)
        self.trace.append(rec)
        self.done = True
        self._emit(plan, rec, decision, grasps)
        return decision

    # ------------------------------------------------------------------ grasping
    def _grasp_aware(self, plan, rec: StepRecord) -> None:
        """Grasp-aware verification (:mod:`atap.episode.grasp_aware`): stop on "verified" only when a top
        on-affordance grasp has every contact observed; otherwise score views by its unseen contacts."""
        if plan.terminate:
            return
        t0 = time.perf_counter()
        probe = StepRecord(t=self.t, n_frames=len(self.frames), hypotheses=[], H_t=0.0, r_t=0.0, decision="")
        A_ver, _ = self._affordance_for_grasp(plan, probe)
        try:
            cands = self._propose_grasps(plan, A_ver, probe)
        except PerceptionError as e:
            cands = []
            rec.notes.append(f"grasp-aware: no grasp proposals ({e}); views scored without the grasp term")
        rec.notes.extend(f"grasp-aware probe: {n}" for n in probe.notes)
        cfg = self.config
        sup = grasp_support(cands, A_ver, cfg.ranking.affordance_gate, cfg.grasp_aware_top, self.frames,
                            cfg.planner.eps_d, cfg.grasp_aware_min_quality)
        rec.timings["grasp_aware"] = time.perf_counter() - t0
        if plan.verified and (sup.supported or sup.n_on_affordance == 0):
            plan.terminate, plan.reason = True, "verified"
            rec.notes.append(f"grasp-aware stop: affordance verified and {'a top on-affordance grasp has every contact observed' if sup.supported else 'no on-affordance grasp to support'}")
            return
        if len(sup.contacts):
            add_grasp_view_term(plan, sup.contacts, self._state.hypotheses[plan.k_star], self._state.boxes,
                                self.frames[-1], cfg.planner, cfg.grasp_aware_weight)
        unsupported = ("none has every contact observed" if cfg.grasp_aware_min_quality <= 0 else
                       f"none has every contact observed and quality >= {cfg.grasp_aware_min_quality:g}")
        status = ("one has every contact observed" if sup.supported else
                  f"{unsupported} (affordance verified: kept looking)" if plan.verified else unsupported)
        rec.notes.append(f"grasp-aware: {sup.n_on_affordance} top on-affordance grasps, {status}; "
                         f"{len(sup.contacts)} unobserved contacts scored in the views")

    def scene_points(self) -> np.ndarray:
        """(M, 3) observed non-target points (clutter + table) near the target, for grasp collisions, without
        those within ``scene_target_gap`` of the target cloud. Computed once per perception state (the feasibility model and the grasp generator share it)."""
        cached = self._scene_cache
        if cached is not None and cached[0] is self._state and cached[1] == len(self.frames):
            return cached[2]
        c = self._state.points.mean(axis=0)
        pts = []
        for obs, tm in zip(self.frames, self.perception.target_masks):
            p, pix = frame_points(obs)
            p = p[~tm[pix[:, 0], pix[:, 1]]]
            pts.append(p[np.linalg.norm(p - c, axis=1) < self.config.scene_crop])
        allp = np.concatenate(pts) if pts else np.zeros((0, 3))
        out = voxel_downsample(allp, 0.004)[0]
        gap = self.config.scene_target_gap
        if gap > 0 and len(out):      # unsegmented rims of the target (mask edges, noise) are not obstacles
            out = out[cKDTree(self._state.points).query(out, distance_upper_bound=gap)[0] > gap]
        self._scene_cache = (self._state, len(self.frames), out)
        return out

    def _affordance_for_grasp(self, plan, rec: StepRecord) -> tuple[np.ndarray, str]:
        override = plan.grasp_affordance
        if override is not None:   # a baseline's own grasp affordance (fixed-view, semantic-nbv, no-active, oracle)
            if override.note:
                rec.notes.append(override.note)
            return np.asarray(override.points, float).reshape(-1, 3), override.source
        hyps = self._state.hypotheses
        if not hyps:
            rec.notes.append("fallback: no hypothesis, grasp ranked by quality only")
            return np.zeros((0, 3)), "none"
        k = plan.k_star
        A = hyps[k].affordance_points
        S = plan.S[k] if plan.S else np.zeros(len(A), bool)
        if np.any(S):
            return A[S], "verified"
        rec.notes.append("fallback: no verified affordance point; using the best hypothesis' predicted affordance")
        return A, "best-hypothesis"

    def _imagined_points(self, plan, A: np.ndarray, rec: StepRecord) -> np.ndarray:
        """(I, 3) the best hypothesis' registered completion within ``grasp_completion_radius`` of the
        grasp affordance A and farther than ``grasp_completion_gap`` from every observed target point
        (the surfaces the views missed; no doubled, misregistered sheets)."""
        state, radius = self._state, self.config.grasp_completion_radius
        if radius <= 0 or len(A) == 0 or not state.hypotheses:
            return np.zeros((0, 3))
        comp = state.hypotheses[plan.k_star].points
        near = cKDTree(A).query(comp, distance_upper_bound=radius)[0] < radius
        gap = self.config.grasp_completion_gap
        if gap > 0 and len(state.points):
            near &= cKDTree(state.points).query(comp, distance_upper_bound=gap)[0] >= gap
        if near.any():
            rec.notes.append(f"grasp cloud: {len(state.points)} observed + {int(near.sum())} imagined completion "
                             "points near the affordance")
        return comp[near]

    def _score_across_hypotheses(self, cands: list, rec: StepRecord) -> list:
        """Candidates with quality (1 − λ_H) s + λ_H q_H (``atap.grasping.hypotheses``), when
        imagination in the grasp is on; unchanged otherwise."""
        lam, state = self.config.hypothesis_grasp_weight, self._state
        if lam <= 0 or self.config.grasp_completion_radius <= 0 or not cands or not state.hypotheses:
            return cands
        normals = [h.normals for h in state.hypotheses]
        if any(n is None for n in normals):
            rec.notes.append("fallback: a hypothesis has no completion normals; its q_k scores collision and "
                             "support only")
        qH, q = hypothesis_grasp_quality(cands, [h.points for h in state.hypotheses], state.weights,
                                         beta=self.config.hypothesis_grasp_beta, hand=HANDS[self.config.planned_hand],
                                         normals=normals,
                                         contact_band=self.config.single_view.contact_band)
        rec.notes.append(f"grasp quality across {len(state.hypotheses)} hypotheses: median q_H {np.median(qH):.2f}")
        return [replace(c, quality=float(np.clip((1 - lam) * c.quality + lam * qh, 0.0, 1.0)),
                        info={**c.info, "q_H": float(qh), "s_generator": float(c.quality)})
                for c, qh in zip(cands, qH)]

    def _propose_grasps(self, plan, A_ver: np.ndarray, rec: StepRecord) -> list:
        """Grasp candidates on the observed target (+ imagined surface near A_ver), scored across the
        hypotheses. Raises PerceptionError when the generator cannot work on the cloud."""
        cams = np.array([f.T_base_cam[:3, 3] for f in self.frames])
        points, view_ids = self._state.points, self._state.view_ids
        imagined = self._imagined_points(plan, A_ver, rec)
        hints = {"frames": self.frames, "focus_points": A_ver if len(A_ver) else None}
        if self.grasp_generator.kind == "single-view":       # keeps imagined surface apart from observed seeds
            hints["imagined_points"] = imagined
        elif len(imagined):                                  # other generators sample the union
            vids = np.argmin(np.linalg.norm(imagined[:, None] - cams[None], axis=2), axis=1)
            points = np.concatenate([points, imagined])
            view_ids = np.concatenate([view_ids, vids]).astype(view_ids.dtype)
        gen, args = self.grasp_generator, (points, self.scene_points(), self.rng)
        kw = dict(camera_positions=cams, view_ids=view_ids, **hints)
        cands, info = (gen.generate_with_info(*args, **kw) if hasattr(gen, "generate_with_info")
                       else (gen.generate(*args, **kw), {}))      # a user generator with the protocol's generate only
        if not cands:
            rec.notes.append(f"grasp generator {gen.kind}: no candidate "
                             f"({info.get('reason', 'no reason given')})")
        return self._score_across_hypotheses(cands, rec)

    def grasp_candidates(self) -> tuple[list, np.ndarray]:
        """(candidates, A) the grasp stage would rank after the latest step: for diagnostics and
        tests (draws from the session's rng). Needs one step() first."""
        if self._last_plan is None:
            raise AtapError("grasp_candidates needs one step() first")
        rec = StepRecord(t=self.t, n_frames=len(self.frames), hypotheses=[], H_t=0.0, r_t=0.0, decision="")
        A, _ = self._affordance_for_grasp(self._last_plan, rec)
        return self._propose_grasps(self._last_plan, A, rec), A

    def _grasp_snapshot(self, cands: list, A_ver: np.ndarray, source: str) -> GraspSnapshot | None:
        """The top of the ranking order (before feasibility) for the observers; None without observers."""
        if not self._observers:
            return None
        cfg = replace(self.config.ranking, top_k=SNAPSHOT_TOP_GRASPS)
        return GraspSnapshot(affordance=A_ver, source=source, top=rank_grasps_with_info(cands, A_ver, cfg)[0])

    def _select_grasp(self, plan, rec: StepRecord) -> tuple[GraspDecision, GraspSnapshot | None]:
        """The grasp decision of the step and, with observers, its GraspSnapshot."""
        t0 = time.perf_counter()
        A_ver, source = self._affordance_for_grasp(plan, rec)
        self._grasp_affordance = A_ver
        try:
            cands = self._propose_grasps(plan, A_ver, rec)
        except PerceptionError as e:
            rec.notes.append(f"grasp generation failed: {e}")
            return (GraspDecision(None, 0.0, 0.0, affordance_source=source, ok=False, reason=f"grasp_generation: {e}",
                                  step=self.t, termination=plan.reason or ""), self._grasp_snapshot([], A_ver, source))
        rec.timings["grasp_generation"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        check = getattr(self.robot, "check_grasp_pose", None)
        feasible_fn = (lambda c: check(c.T_base_grasp, c.width)) if check else None
        cfg = replace(self.config.ranking, top_k=1,
                      max_feasibility_checks=self.config.ranking.max_feasibility_checks or 80)
        ranked, info = rank_grasps_with_info(cands, A_ver, cfg, feasible_fn=feasible_fn)
        rec.notes.append(f"grasp ranking: {info['n_candidates']} candidates, {info['n_checked']} checked, "
                         f"infeasible {info['infeasible_reasons']}")
        rec.timings["grasp_ranking"] = time.perf_counter() - t1
        snapshot = self._grasp_snapshot(cands, A_ver, source)
        if not ranked:
            reason = "no grasp candidate" if not cands else "no candidate passed IK/collision checks"
            return GraspDecision(None, 0.0, 0.0, {"n_candidates": len(cands)}, source, ok=False, reason=reason,
                                 step=self.t, termination=plan.reason or ""), snapshot
        best = ranked[0]
        terms = {k: float(v) for k, v in best.terms.items()}
        terms.update(n_candidates=len(cands), n_ranked=len(ranked), n_affordance=int(len(A_ver)))
        return GraspDecision(best.candidate.T_base_grasp, float(best.candidate.width), float(best.Q), terms, source,
                             step=self.t, termination=plan.reason or ""), snapshot


class ATAP:
    """Factory of sessions: holds the config, the robot model and the task parser."""

    def __init__(self, config: ATAPConfig | None = None, robot: ReachabilityChecker | None = None,
                 view_policy: ViewPolicy | None = None,
                 mask_provider=None):
        """robot: reachability model (camera poses; optionally grasps via check_grasp_pose), default
        AnyPose (recorded in the trace). view_policy: replaces the ATAP NBV planner (baselines).
        mask_provider: replaces the one named by config.mask_provider."""
        self.config = config or ATAPConfig()
        self.robot = robot if robot is not None else AnyPose()
        if view_policy is not None and not isinstance(view_policy, ViewPolicy):
            raise ConfigError(f"view_policy must be an atap.planning.policy.ViewPolicy (plan(ctx: PlanContext)), "
                              f"got {type(view_policy).__name__}")
        self.view_policy = view_policy
        self.mask_provider = mask_provider
        self.parser = make_task_parser(self.config.task_parser)

    def start(self, instruction: str, obs0: Observation | None = None) -> Session:
        """Parse the instruction once (paper: one VLM query at episode start) and ingest obs0."""
        task = self.parser.parse(instruction, None if obs0 is None else obs0.rgb)
        session = Session(self.config, task, self.robot, self.view_policy, self.mask_provider)
        if obs0 is not None:
            session.add_observation(obs0)
        return session
