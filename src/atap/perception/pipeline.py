"""The perception update of the observe → imagine → verify loop (paper Sec. IV.B–C).

:class:`PerceptionPipeline` is incremental and owns the episode's frames: the episode loop calls
:meth:`PerceptionPipeline.step` once per new frame (or :meth:`add_frame` for each frame, then
:meth:`run`), and gets a
:class:`PerceptionState`: the accumulated target cloud P_obs (Eq. 1) with view ids, occluder
boxes B_t, the completion(s), affordance scores, the hypotheses h_k with A_t^(k) (Eq. 2), their
weights w (Eq. 4), the entropy H_t (Eq. 5), stage timings and degraded-result notes.

Failure policy: malformed frames (all-invalid depth, bad shapes/poses, mask size mismatch) raise
InvalidObservationError in :meth:`add_frame` / :meth:`step` and are not kept (view ids index the
kept frames). A frame whose target mask gives
too few valid points (empty, 3 pixels, all-NaN under the mask) is kept for free space and
occluders and noted; :meth:`run` raises EmptyMaskError while no frame has given target points.
A target mask touching the image border is a degraded result (noted: the view is truncated).
Any other failure inside a stage is re-raised as PerceptionError naming the stage.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from atap.errors import AtapError, EmptyMaskError, InvalidObservationError, PerceptionError
from atap.observation import Observation
from atap.perception.affordance import AffordancePredictor, affordance_mask, make_affordance_predictor
from atap.perception.cloud import OccluderMap, TargetCloud, _check_mask
from atap.perception.config import PerceptionConfig
from atap.perception.depth_noise import frames_depth_sigma
from atap.perception.depth_filter import filter_depth, veil_pixels
from atap.perception.registration import MultiHypothesisRegistration, RegistrationResult
from atap.perception.shape_prior import ShapePrior, make_shape_prior
from atap.perception.types import Box, Completion, Hypothesis, TaskSpec


@dataclass
class PerceptionState:
    """Result of one perception update.

    points: (N, 3) accumulated target cloud P_obs (base frame); view_ids: (N,) view of each point;
    boxes: occluder boxes B_t; completions: canonical completions; scores: per completion (N_c,)
    affordance scores s_j; gamma: γ used for A_t^(k); hypotheses: h_k sorted by ρ (best first),
    each with ``affordance_points`` A_t^(k) (M, 3); weights: w (K,) (Eq. 4); entropy: H_t (Eq. 5);
    timings: seconds per stage ("cloud", "completion", "affordance", "registration", "total");
    notes: degraded-result messages for the trace; registration: diagnostics (raw hypotheses,
    drop counts); n_views: frames integrated.
    """

    task: TaskSpec
    points: np.ndarray
    view_ids: np.ndarray
    boxes: list[Box]
    completions: list[Completion]
    scores: list[np.ndarray]
    gamma: float
    hypotheses: list[Hypothesis]
    weights: np.ndarray
    entropy: float
    timings: dict[str, float]
    notes: list[str] = field(default_factory=list)
    registration: RegistrationResult | None = None
    n_views: int = 0

    @property
    def best(self) -> Hypothesis | None:
        """h_k* (highest ρ), or None when there is no hypothesis."""
        return self.hypotheses[0] if self.hypotheses else None

    def summary(self) -> dict:
        """JSON-able digest for the episode trace."""
        return {
            "n_views": self.n_views, "n_points": int(len(self.points)), "n_boxes": len(self.boxes),
            "K": len(self.hypotheses), "entropy": float(self.entropy),
            "weights": [float(w) for w in self.weights],
            "hypotheses": [{"rho": h.rho, "F": h.F, "G": h.G, "R": h.R, "alpha": h.alpha, "merged": h.merged,
                            "affordance_centroid": (h.affordance_points.mean(0).tolist()
                                                    if len(h.affordance_points) else None)}
                           for h in self.hypotheses],
            "dropped": dict(self.registration.dropped) if self.registration else {},
            "timings": dict(self.timings), "notes": list(self.notes),
            "completion_params": [{k: v for k, v in c.params.items() if k != "T_base_canon_init"}
                                  for c in self.completions],
        }


def working_step(obs: Observation, max_width: int) -> int:
    """The decimation step that brings ``obs`` to at most ``max_width`` pixels wide (1 when it already is)."""
    return max(1, int(np.ceil(obs.shape[1] / max_width)))


class PerceptionPipeline:
    """Target cloud → occluders → shape completion → affordance → multi-hypothesis registration.

    shape_prior / affordance_predictor: override the configured ones (any object following the
    ShapePrior / AffordancePredictor protocols).
    """

    def __init__(self, config: PerceptionConfig | None = None, shape_prior: ShapePrior | None = None,
                 affordance_predictor: AffordancePredictor | None = None) -> None:
        self.config = config or PerceptionConfig()
        self.shape_prior = shape_prior or make_shape_prior(self.config.shape_prior)
        self.affordance_predictor = affordance_predictor or make_affordance_predictor(self.config.affordance)
        self.registration = MultiHypothesisRegistration(self.config.registration)
        self.reset()

    def reset(self) -> None:
        """Forget all frames (new episode)."""
        self.cloud = TargetCloud(self.config.cloud)
        self.occluders = OccluderMap(self.config.cloud)
        self.frames: list[Observation] = []
        """The kept frames; a point's view id indexes this list."""
        self.target_masks: list[np.ndarray] = []
        """(H, W) bool target mask of each kept frame."""
        self.notes: list[str] = []
        self._cloud_time = 0.0

    def condition(self, obs: Observation) -> Observation:
        """The camera's frame as perception works on it (validated first): flying pixels and speckles
        removed at full resolution (:func:`~atap.perception.depth_filter.filter_depth`), decimated to at
        most ``CloudConfig.working_width`` (block medians, :meth:`Observation.decimated`), then veil
        pixels removed (:func:`~atap.perception.depth_filter.veil_pixels`). Segment and integrate this one."""
        obs.validate()
        cfg = self.config.depth_filter
        t0 = time.perf_counter()
        if cfg.enabled:
            obs = replace(obs, depth=filter_depth(obs.depth, cfg)[0])
        obs = obs.decimated(working_step(obs, self.config.cloud.working_width))
        if cfg.enabled and cfg.max_incidence_deg is not None:
            depth = np.array(obs.depth, np.float32)
            depth[veil_pixels(depth, np.asarray(obs.K, float), cfg.max_incidence_deg)] = np.nan
            obs = replace(obs, depth=depth)
        self._cloud_time += time.perf_counter() - t0
        return obs

    def add_frame(self, obs: Observation, target_mask: np.ndarray, other_masks: Sequence[np.ndarray] = (),
                  other_labels: Sequence[str] | None = None) -> int:
        """Validate and integrate one frame: Eq. (1) into P_obs and its non-target masks into B_t.
        Returns its view id (its index in :attr:`frames`).

        Raises InvalidObservationError for a malformed frame (it is not kept).
        """
        t0 = time.perf_counter()
        vid = len(self.frames)
        try:
            if not isinstance(obs, Observation):
                raise InvalidObservationError(f"expected an Observation, got {type(obs).__name__}")
            obs.validate()
            tm = _check_mask(obs, target_mask, "target mask")
            others = [_check_mask(obs, m, f"non-target mask {i}") for i, m in enumerate(other_masks)]
        except InvalidObservationError as e:
            self.notes.append(f"view {vid}: frame rejected ({e})")
            raise
        self.frames.append(obs)
        self.target_masks.append(tm)
        try:
            self.cloud.add(obs, tm, view_id=vid)  # view ids = frame indices
            if tm[0, :].any() or tm[-1, :].any() or tm[:, 0].any() or tm[:, -1].any():
                self.notes.append(f"view {vid}: target mask touches the image border; the target is truncated "
                                  "in this view (completion may be biased until another view sees the rest)")
        except EmptyMaskError as e:
            self.notes.append(f"view {vid}: no target points ({e}); frame kept for free space and occluders")
        self.occluders.add(obs, others, other_labels)
        self._cloud_time += time.perf_counter() - t0
        return vid

    def run(self, task: TaskSpec) -> PerceptionState:
        """Complete, predict affordance and register on everything integrated so far."""
        if not self.frames:
            raise PerceptionError("no frame integrated yet; call add_frame(obs, target_mask, ...) first")
        if len(self.cloud) < self.config.cloud.min_valid_pixels:
            raise EmptyMaskError(
                f"the target has {len(self.cloud)} observed points over {len(self.frames)} view(s) "
                f"(need >= {self.config.cloud.min_valid_pixels}); it is not visible yet — check the target mask "
                "or move the camera so the target is in view")
        timings = {"cloud": self._cloud_time}
        notes = list(self.notes)
        P = self.cloud.points
        cat, aff = task.target_category, task.affordance

        t = time.perf_counter()
        comps = self._stage("completion", lambda: self.shape_prior.complete(P, self.frames, cat))
        if not comps:
            raise PerceptionError(f"shape prior returned no completion for category {cat!r}")
        timings["completion"] = time.perf_counter() - t
        fallbacks: dict[str, list[str]] = {}        # one note per stand-in, naming the completions it applies to
        for i, c in enumerate(comps):
            if c.params.get("fallback"):
                fallbacks.setdefault(c.params["fallback"], []).append(str(i))
        notes += [f"completion(s) {', '.join(ids)}: fallback: {msg}" for msg, ids in fallbacks.items()]

        t = time.perf_counter()
        gamma = self.config.affordance.gamma_for(cat)
        scores = [self._stage("affordance", lambda c=c: np.asarray(self.affordance_predictor.predict(c, aff), float))
                  for c in comps]
        masks = [affordance_mask(s, gamma) for s in scores]
        timings["affordance"] = time.perf_counter() - t
        for i, m in enumerate(masks):
            if not m.any():
                notes.append(f"completion {i}: no point has affordance score >= γ = {gamma}")

        t = time.perf_counter()
        sigma = frames_depth_sigma(self.frames, self.config.cloud.table_height)   # the sensor's noise, measured
        res = self._stage("registration", lambda: self.registration.register(comps, masks, P, self.frames, sigma))
        timings["registration"] = time.perf_counter() - t
        timings["total"] = sum(timings[k] for k in ("cloud", "completion", "affordance", "registration"))
        notes += res.notes
        self._cloud_time = 0.0
        return PerceptionState(task=task, points=P.copy(), view_ids=self.cloud.view_ids.copy(),
                               boxes=list(self.occluders.boxes), completions=comps, scores=scores, gamma=gamma,
                               hypotheses=res.hypotheses, weights=res.weights, entropy=res.entropy,
                               timings=timings, notes=notes, registration=res, n_views=len(self.frames))

    def step(self, obs: Observation, target_mask: np.ndarray, other_masks: Sequence[np.ndarray],
             task: TaskSpec, other_labels: Sequence[str] | None = None) -> PerceptionState:
        """One closed-loop update: :meth:`add_frame` then :meth:`run`."""
        self.add_frame(obs, target_mask, other_masks, other_labels)
        return self.run(task)

    @staticmethod
    def _stage(name: str, fn):
        try:
            return fn()
        except AtapError:
            raise
        except Exception as e:  # a library failing on degenerate data: report it typed, with the stage
            raise PerceptionError(f"perception stage '{name}' failed on this input ({type(e).__name__}: {e}); "
                                  "the target cloud may be degenerate — add a view of the target") from e
