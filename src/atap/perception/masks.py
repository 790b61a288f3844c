"""Mask providers (Sec. IV.B): frame I_t + target category O* -> target mask M_t and non-target masks.

The paper uses Grounding DINO + SAM2. Offline substitutes, built by id with
:func:`make_mask_provider`:

* ``"sim"`` – :class:`SimSegmentationMasks` reads the simulator's segmentation image and the
  body labels (modelling an open-vocabulary detector that names objects by category).
* ``"geometric"`` – :class:`GeometricSegmenter` for real data: support-plane removal (RANSAC) and
  Euclidean clustering (DBSCAN) of the back-projected depth, the target cluster chosen by a
  pluggable score.

A provider returns an *empty* target mask when the target is not visible in a frame; the
caller decides what that means (e.g. :class:`atap.errors.EmptyMaskError` when extracting the
target cloud). Providers may hold per-episode state: call :meth:`MaskProvider.reset` between
episodes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.spatial import cKDTree

from atap.errors import ConfigError, PerceptionError
from atap.geometry.planes import ransac_plane
from atap.geometry.sampling import voxel_keys
from atap.observation import Observation
from atap.perception.fragments import merge_candidates
from atap.perception.frame_points import frame_points
from atap.perception.rgbd_clustering import chromaticity, color_clusters
from atap.perception.segmenter_config import GeometricSegmenterConfig
from atap.perception.sim_masks import SimSegmentationMasks
from atap.perception.size_prior import SIZE_PRIORS, cluster_extents, footprint_axes, size_plausibility
from atap.perception.types import SceneMasks, TaskSpec

#: Image area (px, 360x240) in which the pixel counts of GeometricSegmenterConfig are given.
REFERENCE_PIXELS = 360 * 240


@runtime_checkable
class MaskProvider(Protocol):
    """Target / non-target masks of one frame for ``task.target_category``.

    masks(): SceneMasks with target (H, W) bool (all False when the target is not visible) and
    one (H, W) bool mask per visible non-target object; the table/support is in neither.
    reset(): forget per-episode state (target identity); call at episode start.
    """

    def masks(self, obs: Observation, task: TaskSpec) -> SceneMasks: ...

    def reset(self) -> None: ...


# ------------------------------------------------------------------------------------------------
# Geometric segmentation (real data)
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Cluster:
    """One segmented object: mask (H, W) bool, points (N, 3) in the base frame, centroid (3,), and
    pixels (N, 2) the (row, col) of each point (None when not kept)."""

    mask: np.ndarray
    points: np.ndarray
    centroid: np.ndarray
    pixels: np.ndarray | None = None


@dataclass(frozen=True)
class Segmentation:
    """Result of :meth:`GeometricSegmenter.segment`.

    clusters: objects, largest first. plane: (4,) [a, b, c, d] support plane in the base frame
    with unit normal pointing up (a·x + b·y + c·z + d = height above it), or None.
    table: (H, W) bool pixels on or below the plane.
    """

    clusters: list[Cluster]
    plane: np.ndarray | None
    table: np.ndarray


ScoreFn = Callable[[np.ndarray], float]


def _refine_plane(inliers: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Least-squares plane (4,) through RANSAC inliers (N, 3), unit normal oriented up (+z)."""
    c = inliers.mean(axis=0)
    n = np.linalg.svd(inliers - c, full_matrices=False)[2][-1] if len(inliers) >= 3 else plane[:3]
    n = n / np.linalg.norm(n)
    if n[2] < 0:
        n = -n
    return np.append(n, -n @ c)


class GeometricSegmenter:
    """Plane removal + Euclidean clustering on depth (registry id ``"geometric"``, for real data).

    1. back-project valid depth (geometry.camera.backproject) and map to the base frame;
    2. RANSAC the support plane (:func:`~atap.geometry.planes.ransac_plane`, seeded) on voxel centroids, accepting the
       first of the largest planes whose normal is near base +z, refined by least squares;
       drop points less than max(``table_margin``, ``plane_sigma_k`` σ) above it (or below it), σ the
       robust spread of the plane's inliers (the sensor's noise, measured in the frame);
    3. colour-conditioned DBSCAN (:func:`~atap.perception.rgbd_clustering.color_clusters`:
       ``cluster_eps`` / ``cluster_min_points`` / ``max_chroma``) on voxel centroids and their mean
       colours; pixels inherit their voxel's cluster;
    4. the target is the cluster with the highest ``score_fn(points_base (N, 3)) -> float``
       (default: :func:`size_plausibility` for the task category using the plane height),
       then tracked by centroid across frames (``track_radius``; empty target mask when the
       tracked target is not visible); the other clusters are non-target.

    score_fn: injectable scorer (e.g. a shape-prior fit score). min_score: clusters scoring below
    it are never the target (empty target mask if none qualifies); None: the best always wins.
    Deterministic for a given input. Limitations: touching objects of similar colour merge into one
    cluster; an object on a raised support merges with the support.
    """

    id = "geometric"

    def __init__(self, config: GeometricSegmenterConfig | None = None, score_fn: ScoreFn | None = None,
                 min_score: float | None = None, **overrides) -> None:
        config = config or GeometricSegmenterConfig()
        known = {f.name for f in fields(GeometricSegmenterConfig)}
        bad = set(overrides) - known
        if bad:
            raise ConfigError(f"unknown GeometricSegmenter option(s) {sorted(bad)}; known: {sorted(known)}")
        self.params = replace(config, **overrides)
        if self.params.max_chroma is not None and not self.params.max_chroma > 0:
            raise ConfigError(f"GeometricSegmenterConfig.max_chroma must be > 0 or None, got {self.params.max_chroma}")
        if score_fn is not None and not callable(score_fn):
            raise ConfigError("score_fn must be callable: score_fn(points_base (N, 3)) -> float")
        self.score_fn = score_fn
        self.min_score = None if min_score is None else float(min_score)
        self._last_centroid: np.ndarray | None = None
        self._category: str | None = None
        self._expected: np.ndarray | None = None
        self._obs: Observation | None = None      # the frame being segmented (its depth tests hidden gaps)

    def config(self) -> dict:
        """JSON-able description (for results rows)."""
        score = getattr(self.score_fn, "__name__", repr(self.score_fn)) if self.score_fn else "size_plausibility"
        return {"kind": self.id, **{f.name: getattr(self.params, f.name) for f in fields(self.params)},
                "score_fn": score, "min_score": self.min_score}

    def reset(self) -> None:
        """Forget the tracked target centroid (start of an episode)."""
        self._last_centroid = None
        self._category = None
        self._expected = None

    def hint_target(self, points: np.ndarray) -> None:
        """The target's registered model (N, 3) base frame (e.g. the best hypothesis' completion): the
        next frame's target is the clusters lying on it (``hint_radius``, ``hint_share``), so a part seen
        apart from the body (a handle past an occluder) joins the target and a neighbour does not."""
        pts = np.asarray(points, float).reshape(-1, 3)
        self._expected = pts if len(pts) else None

    # --- stages -------------------------------------------------------------------------------
    def _voxelise(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Voxel centroids (M, 3) and each point's voxel index (N,) into them."""
        _, inv = np.unique(voxel_keys(pts, self.params.voxel_size), return_inverse=True)
        inv = inv.reshape(-1)
        cnt = np.bincount(inv).astype(float)
        cen = np.stack([np.bincount(inv, weights=pts[:, k]) for k in range(3)], axis=1) / cnt[:, None]
        return cen, inv

    def _support_plane(self, centroids: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(4,) upward-normal plane of the largest near-horizontal plane (or None) and the robust σ (m) of
        its inliers' residuals (1.4826 MAD; 0 without a plane)."""
        cfg = self.params
        cos_tilt = np.cos(np.deg2rad(cfg.max_plane_tilt_deg))
        remaining = np.arange(len(centroids))
        rng = np.random.default_rng(cfg.seed)
        for _ in range(cfg.plane_attempts):
            if len(remaining) < 3:
                return None, 0.0
            plane, inl = ransac_plane(centroids[remaining], cfg.plane_distance, cfg.ransac_iterations, rng)
            if not len(inl):
                return None, 0.0
            if abs(plane[2]) >= cos_tilt:
                inliers = centroids[remaining[inl]]
                plane = _refine_plane(inliers, plane)
                res = inliers @ plane[:3] + plane[3]
                return plane, float(1.4826 * np.median(np.abs(res - np.median(res))))
            remaining = np.delete(remaining, inl)
        return None, 0.0

    def segment(self, obs: Observation) -> Segmentation:
        """Support plane and object clusters of one frame (no target choice)."""
        obs.validate()  # all-invalid depth etc. -> InvalidObservationError with a hint
        cfg = self.params
        h, w = obs.shape
        pts, pix = frame_points(obs)
        plane, sigma = self._support_plane(self._voxelise(pts)[0])
        if plane is None and cfg.require_plane:
            raise PerceptionError(
                "no near-horizontal support plane found in the depth image; check T_base_cam (base z must "
                "point up) and that the table is in view, or pass require_plane=False")
        table = np.zeros((h, w), bool)
        if plane is not None:
            height = pts @ plane[:3] + plane[3]
            on_table = height < max(cfg.table_margin, cfg.plane_sigma_k * sigma)
            table[pix[on_table, 0], pix[on_table, 1]] = True
            keep = ~on_table & (height <= cfg.max_height)
        else:
            keep = np.ones(len(pts), bool)
        pts, pix = pts[keep], pix[keep]
        if len(pts) == 0:
            return Segmentation([], plane, table)
        cen, inv = self._voxelise(pts)
        rgb = np.asarray(obs.rgb, float)[pix[:, 0], pix[:, 1]] / 255.0
        cnt = np.bincount(inv).astype(float)
        colors = np.stack([np.bincount(inv, weights=rgb[:, k]) for k in range(3)], axis=1) / cnt[:, None]
        lab = color_clusters(cen, colors, cfg.cluster_eps, cfg.cluster_min_points, cfg.max_chroma)[inv]
        n_lab = int(lab.max()) + 1 if len(lab) else 0
        sizes = np.bincount(lab[lab >= 0], minlength=n_lab)
        # Largest first; ties by the first pixel (row-major) of the cluster, for determinism.
        first = np.full(n_lab, np.iinfo(np.int64).max)
        np.minimum.at(first, lab[lab >= 0], (pix[lab >= 0, 0] * w + pix[lab >= 0, 1]))
        min_px = cfg.min_cluster_pixels * h * w / REFERENCE_PIXELS
        order = sorted((k for k in range(n_lab) if sizes[k] >= min_px),
                       key=lambda k: (-sizes[k], first[k]))
        clusters = []
        for k in order:
            sel = lab == k
            mask = np.zeros((h, w), bool)
            mask[pix[sel, 0], pix[sel, 1]] = True
            clusters.append(Cluster(mask=mask, points=pts[sel], centroid=pts[sel].mean(axis=0), pixels=pix[sel]))
        return Segmentation(clusters, plane, table)

    def _score(self, cluster: Cluster, task: TaskSpec, plane: np.ndarray | None) -> float:
        """The cluster's score; when the score's registered model leaves a pedestal under it (a rail of the
        same colour, merged by clustering: :meth:`_pedestal`), the better of that and the score of the
        cluster without the pedestal."""
        score = self._score_points(cluster, task, plane)
        model = self._fitted_model(cluster) if self.params.rescore_on_pedestal else None
        top = self._pedestal(cluster, model) if model is not None else None
        return score if top is None else max(score, self._score_points(top, task, plane))

    def _score_points(self, cluster: Cluster, task: TaskSpec, plane: np.ndarray | None) -> float:
        support_z = None
        if plane is not None:  # plane height under the cluster centroid (plane is near-horizontal)
            c = cluster.centroid
            support_z = float(-(plane[0] * c[0] + plane[1] * c[1] + plane[3]) / plane[2])
        if self.score_fn is not None:
            if getattr(self.score_fn, "needs_category", False):
                return float(self.score_fn(cluster.points, task.target_category, self._obs, support_z=support_z))
            return float(self.score_fn(cluster.points))
        return size_plausibility(cluster.points, task.target_category, support_z)

    def _choose(self, clusters: list[Cluster], task: TaskSpec, plane) -> tuple[list[int], float]:
        """The first frame's target: each of the ``merge_seeds`` best-scoring clusters is greedily joined by
        neighbours (within ``merge_gap``, or across a gap hidden from the camera: ``bridge_hidden``) while the
        union scores higher (a target split by an occluder or a colour edge); the best union wins. Returns
        (cluster indices, score)."""
        scores = np.array([self._score(c, task, plane) for c in clusters])
        order = np.argsort(-scores, kind="stable")          # the first (largest) cluster wins ties
        if scores[order[0]] <= 0:
            return [int(order[0])], float(scores[order[0]])
        trees = [cKDTree(c.points) for c in clusters]
        p = self.params
        bridge = SIZE_PRIORS.get(task.target_category, SIZE_PRIORS["*"])[0][1] if p.bridge_hidden else None
        results = []
        for seed in order[:p.merge_seeds]:
            if scores[seed] <= 0:
                break
            chosen, best = [int(seed)], float(scores[seed])
            for _ in range(p.max_merges):
                union = self._union([clusters[i] for i in chosen])
                near = merge_candidates(union.points, trees, chosen, p.merge_gap, bridge, self._obs, p.bridge_margin)
                trial = max(((self._score(self._union([union, clusters[j]]), task, plane), j) for j in near),
                            default=(-1.0, -1))
                if trial[0] <= best:
                    break
                best = trial[0]
                chosen.append(trial[1])
            results.append((best, -len(results), chosen))
        best, _, chosen = max(results)
        return chosen, best

    @staticmethod
    def _union(parts: list[Cluster]) -> Cluster:
        pts = np.concatenate([c.points for c in parts])
        mask = np.logical_or.reduce([c.mask for c in parts])
        pix = None if any(c.pixels is None for c in parts) else np.concatenate([c.pixels for c in parts])
        return Cluster(mask=mask, points=pts, centroid=pts.mean(axis=0), pixels=pix)

    def _on_model(self, clusters: list[Cluster], model: np.ndarray) -> list[int]:
        """Indices of the clusters with >= hint_share of their points within hint_radius of ``model`` (M, 3)."""
        tree = cKDTree(model)
        p = self.params
        return [i for i, c in enumerate(clusters)
                if np.mean(tree.query(c.points, distance_upper_bound=p.hint_radius)[0] <= p.hint_radius) >= p.hint_share]

    def _fragments(self, clusters: list[Cluster], chosen: list[int], target: Cluster, model: np.ndarray) -> list[int]:
        """The other clusters of the target's colour (chromaticities within ``max_chroma``) that lie on its
        registered ``model`` (M, 3) (:meth:`_on_model`): its pieces an occluder split off. A support of
        another colour under it (a rail beside a scissors' loops) lies on the model too, and stays apart."""
        if self.params.max_chroma is None or target.pixels is None:
            return []
        rgb = np.asarray(self._obs.rgb, float)

        def chroma(c: Cluster) -> np.ndarray:
            return chromaticity(rgb[c.pixels[:, 0], c.pixels[:, 1]].mean(axis=0, keepdims=True))[0]

        ref = chroma(target)
        return [i for i in self._on_model(clusters, model) if i not in chosen and clusters[i].pixels is not None
                and np.linalg.norm(chroma(clusters[i]) - ref) <= self.params.max_chroma]

    def _fitted_model(self, target: Cluster) -> np.ndarray | None:
        """The first frame's model of the chosen target: the score's registered completion, when it keeps one."""
        model_for = getattr(self.score_fn, "model_for", None)
        return model_for(target.points) if model_for is not None else None

    def _under_model(self, target: Cluster, model: np.ndarray) -> np.ndarray:
        """(N,) bool over ``target.points``: what lies under the registered ``model`` (M, 3): points more
        than ``base_margin`` below its lowest point, and points at its base (up to ``hint_radius`` above the
        lowest point) farther than ``hint_radius`` from it."""
        r, z, base = self.params.hint_radius, target.points[:, 2], model[:, 2].min()
        d, _ = cKDTree(model).query(target.points, distance_upper_bound=r)
        return (z < base - self.params.base_margin) | ((z < base + r) & (d > r))

    @staticmethod
    def _without(target: Cluster, drop: np.ndarray) -> Cluster:
        """``target`` without its points where ``drop`` (N,) is True (needs ``target.pixels``)."""
        keep = ~drop
        mask = np.zeros_like(target.mask)
        mask[target.pixels[keep, 0], target.pixels[keep, 1]] = True
        pts = target.points[keep]
        return Cluster(mask=mask, points=pts, centroid=pts.mean(axis=0), pixels=target.pixels[keep])

    def _split_merged(self, cluster: Cluster, model: np.ndarray) -> tuple[Cluster, Cluster] | None:
        """(the part within ``track_crop`` of the registered ``model`` (M, 3), the rest) of a tracked cluster more
        than ``merge_ratio`` times the model's extent in length, width or height (a wall or a box merged into the
        target by clustering), or None when it is not that large, the crop is off, or either part is empty."""
        p = self.params
        if p.track_crop is None or cluster.pixels is None:
            return None
        if not np.any(cluster_extents(cluster.points) > p.merge_ratio * cluster_extents(model)):
            return None
        far = cKDTree(model).query(cluster.points, distance_upper_bound=p.track_crop)[0] > p.track_crop
        if far.all() or not far.any():
            return None
        return self._without(cluster, far), self._without(cluster, ~far)

    def _off_model_base(self, target: Cluster, model: np.ndarray) -> Cluster:
        """The target without what lies under the registered ``model`` (:meth:`_under_model`): the support
        the target rests on (a stand or rail of the same colour, merged by clustering) or a neighbour's foot;
        parts seen above the base (a handle the model misplaced) stay."""
        drop = self._under_model(target, model)
        if not drop.any() or drop.all() or target.pixels is None:
            return target
        return self._without(target, drop)

    def _pedestal(self, cluster: Cluster, model: np.ndarray) -> Cluster | None:
        """The cluster without what lies under ``model`` when that part is a pedestal: at least
        ``pedestal_share`` of its points, and either narrower than the rest in both horizontal extents (at
        most ``pedestal_ratio`` of its length and of its width), or a long support under the rest's middle:
        at most ``pedestal_ratio`` of its width, no longer than it (both along its own axes), centred across
        it within the inner ``pedestal_inset`` of its width (a rail along a knife). An object's own side or
        bottom is as long and as wide as the object or lies under its outline, and a pedestal taller than
        ``pedestal_height_ratio`` of the rest's length is a stand's column under its plate: neither is cut off."""
        drop = self._under_model(cluster, model) if cluster.pixels is not None else None
        if drop is None or drop.all() or drop.mean() < self.params.pedestal_share:
            return None
        top = self._without(cluster, drop)
        top_ext, z = cluster_extents(top.points), cluster.points[drop, 2]
        if np.ptp(np.percentile(z, [2.0, 98.0])) > self.params.pedestal_height_ratio * top_ext[0]:
            return None
        if np.all(cluster_extents(cluster.points[drop])[:2] / np.maximum(top_ext[:2], 1e-6) <= self.params.pedestal_ratio):
            return top
        axes = footprint_axes(top.points)
        uv_top, uv_drop = top.points[:, :2] @ axes, cluster.points[drop, :2] @ axes   # (M, 2): along length, width
        lo, hi = uv_top.min(axis=0), uv_top.max(axis=0)
        half = np.maximum((hi - lo) / 2, 1e-6)
        offset = abs(float(np.median(uv_drop[:, 1])) - (lo[1] + hi[1]) / 2) / half[1]
        spans = cluster_extents(cluster.points[drop])[:2]   # its own length, width: a rail askew under the object
        long_rail = (spans[1] <= self.params.pedestal_ratio * 2 * half[1] and spans[0] <= 2 * half[0]
                     and offset <= self.params.pedestal_inset)
        return top if long_rail else None

    def _track(self, clusters: list[Cluster]) -> int | None:
        """Index of the cluster continuing the tracked target, or None (target not visible).

        Nearest centroid within track_radius; else the cluster with the point nearest the last
        centroid, if within track_radius (the target merged with a neighbour); else None.
        """
        r, last = self.params.track_radius, self._last_centroid
        d_cen = np.array([np.linalg.norm(c.centroid - last) for c in clusters])
        if d_cen.min() <= r:
            return int(np.argmin(d_cen))
        d_pt = np.array([np.linalg.norm(c.points - last, axis=1).min() for c in clusters])
        return int(np.argmin(d_pt)) if d_pt.min() <= r else None

    def masks(self, obs: Observation, task: TaskSpec) -> SceneMasks:
        """SceneMasks for ``task``; empty target mask when no cluster qualifies.

        First frame (after reset): the best-scoring cluster. Later frames: the clusters on the
        registered target model when one was hinted (:meth:`hint_target`), else, with tracking on,
        the cluster continuing the last target (see :meth:`_track`), empty when it is not visible; when
        that cluster is far larger than the model, only its part near the model (:meth:`_split_merged`).
        """
        self._obs = obs
        seg = self.segment(obs)
        clusters = list(seg.clusters)
        h, w = obs.shape
        if task.target_category != self._category:  # a new task: choose the target afresh
            self._last_centroid, self._category = None, task.target_category
        target_idx, notes = None, []
        tracking = self._last_centroid is not None and self.params.track_radius is not None
        on_model = self._on_model(clusters, self._expected) if self._expected is not None and clusters else []
        if on_model:
            target_idx = on_model
        elif tracking and clusters:
            target_idx = self._track(clusters)
            split = None if target_idx is None or self._expected is None else self._split_merged(
                clusters[target_idx], self._expected)
            if split is not None:
                clusters[target_idx] = split[0]
                clusters.append(split[1])
                notes.append("tracked target larger than its registered model (a neighbour merged into it): "
                             "kept its part near the model")
        elif clusters:
            chosen, best_score = self._choose(clusters, task, seg.plane)
            if self.min_score is None or best_score >= self.min_score:
                target_idx = chosen
                if best_score <= 0:
                    notes.append(f"fallback: no cluster is a plausible {task.target_category} (size or shape fit "
                                 f"failed on all {len(clusters)}); took the largest as the target")
        chosen = [] if target_idx is None else (target_idx if isinstance(target_idx, list) else [target_idx])
        target = np.zeros((h, w), bool)
        if chosen:
            union = self._union([clusters[i] for i in chosen])
            model = self._expected if self._expected is not None else self._fitted_model(union)
            if model is not None:
                if self._expected is None:      # a fitted model: the first frame's other fragments join
                    chosen += self._fragments(clusters, chosen, union, model)
                union = self._off_model_base(self._union([clusters[i] for i in chosen]), model)
            target, self._last_centroid = union.mask, union.centroid
        others = [c.mask for i, c in enumerate(clusters) if i not in chosen]
        labels = [f"cluster-{i}" for i in range(len(clusters)) if i not in chosen]
        return SceneMasks(target=target, others=others, other_labels=labels, notes=notes)


# ------------------------------------------------------------------------------------------------
# Registry
# ------------------------------------------------------------------------------------------------

MASK_PROVIDERS: dict[str, type] = {SimSegmentationMasks.id: SimSegmentationMasks,
                                   GeometricSegmenter.id: GeometricSegmenter}


def make_mask_provider(kind: str, perception=None, segmenter: GeometricSegmenterConfig | None = None,
                       **kw) -> MaskProvider:
    """Build a mask provider by registry id (``"sim"`` or ``"geometric"``) with its keyword arguments.

    "geometric": configured by ``segmenter`` (``ATAPConfig.segmenter``; keyword overrides of its fields apply),
    the target chosen by the category shape prior's fit (:class:`~atap.perception.target_score.ShapePriorFitScore`
    with the ``perception`` PerceptionConfig) unless ``score="size"`` or a ``score_fn`` is given."""
    cls = MASK_PROVIDERS.get(kind)
    if cls is None:
        raise ConfigError(f"unknown mask provider {kind!r}; choose one of {sorted(MASK_PROVIDERS)}")
    if kind == "geometric" and segmenter is not None:
        kw["config"] = segmenter
    if kind == "geometric" and kw.pop("score", "shape-prior") == "shape-prior" and "score_fn" not in kw:
        from atap.perception.target_score import ShapePriorFitScore

        kw["score_fn"] = ShapePriorFitScore(perception)
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ConfigError(f"bad arguments for mask provider {kind!r}: {exc}") from exc
