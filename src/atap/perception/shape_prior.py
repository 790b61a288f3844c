"""Shape priors: imagine the complete target surface from a partial observation.

The paper uses SAM 3D, an image-conditioned generative network that produces a mesh from the
masked RGB-D frame. That model cannot run offline here. The default substitute,
:class:`ParametricShapePrior` (registry id ``"parametric"``), is different in kind and is named as
such everywhere: it is a **category-level parametric generative family with part labels**,
conditioned on geometry only (no image, no learned network):

* mug – a hollow, slightly tapered body of revolution plus a D-shaped handle (two horizontal arms
  joined by a vertical bar with rounded corners, elliptic cross-section);
* knife – a rounded-rectangle handle prism plus a thin blade with a straight spine and a curved
  edge rising to the tip;
* scissors – two elliptic finger-loop tubes side by side plus a closed blade pair and shanks.

Parameters that the partial cloud constrains are fitted to it (mug: RANSAC circle on the top band
→ body radius and centre, top height − support height → body height; flat tools: PCA of the
footprint → length, width, thickness). Observed free space rejects fitted radii that would put
the surface where the camera saw through (the radius is shrunk until it does not). Parameters
the view cannot constrain (handle reach, attachment heights, part proportions) come from
category priors: the mean, plus optional draws (``n_draws``) → several completions.
The prior never sees a ground-truth mesh. The mesh is sampled uniformly by area →
:class:`~atap.perception.types.Completion` in the prior's canonical frame.

Canonical frames: see :mod:`atap.perception.category_models`.

Each completion's ``params`` also carries the fit's pose guess — ``T_base_canon_init`` (4×4 nested
list, canonical → base), ``pivot`` (canonical point the registration sweep rotates about),
``pose_family`` ("upright" / "lying" / "flat") and ``support_height`` — which registration uses as
its initial guess — and, when the fit or the support height is a stand-in, ``fallback`` (what was used;
the pipeline copies it into the trace notes).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from atap.errors import PerceptionError
from atap.observation import Observation
from atap.perception.category_models import KnifeModel, MugModel, ScissorsModel
from atap.perception.cloud import FreeSpace
from atap.perception.completion_mesh import sample_surface
from atap.perception.config import ShapePriorConfig
from atap.perception.frame_points import frame_points
from atap.perception.types import Completion


@runtime_checkable
class ShapePrior(Protocol):
    """Imagines complete target geometry from a partial observation."""

    def complete(self, partial_points: np.ndarray, frames: Sequence[Observation] | None,
                 category: str) -> list[Completion]:
        """partial_points: (N, 3) observed target cloud, base frame; frames: the acquired frames
        (for free space and the support height) or None; returns ≥ 1 completions in the canonical
        frame, each with ``params['T_base_canon_init']`` (canonical → base initial guess)."""
        ...


# --------------------------------------------------------------------------------------------
# Support height.

def estimate_support_height(points: np.ndarray, frames: Sequence[Observation] | None,
                            ring: tuple[float, float] = (0.01, 0.06)) -> tuple[float, str]:
    """Height (m) of the surface the target rests on, and how it was found.

    From the frames: valid pixels whose base-frame point lies in an xy ring
    [r_max + ring[0], r_max + ring[1]] around the target's footprint centre and below the
    target's lowest point + 5 mm; the 80th percentile of their z (the highest surface directly
    around and under the target). Fallback: the target's lowest point.
    """
    p = np.asarray(points, float)
    zmin = float(p[:, 2].min())
    if not frames:
        return zmin, "lowest target point"
    c = p[:, :2].mean(0)
    rmax = float(np.linalg.norm(p[:, :2] - c, axis=1).max())
    zs = []
    for obs in frames:
        q = frame_points(obs)[0]
        r = np.linalg.norm(q[:, :2] - c, axis=1)
        sel = (r > rmax + ring[0]) & (r < rmax + ring[1]) & (q[:, 2] < zmin + 0.005)
        zs.append(q[sel, 2])
    z = np.concatenate(zs) if zs else np.zeros(0)
    if len(z) < 20:
        return zmin, "lowest target point"
    return float(min(np.percentile(z, 80), zmin)), "frames"


class ParametricShapePrior:
    """Category-parametric generative shape prior fitted to geometry (registry id "parametric").

    ``models`` maps category → model (``build(params) -> (V, F, face_labels)``, ``fit(...)``,
    ``draw(...)``, ``part_names``); extend it to add a category.
    """

    def __init__(self, config: ShapePriorConfig | None = None, models: dict | None = None) -> None:
        self.config = config or ShapePriorConfig()
        self.models = dict(models) if models is not None else {
            "mug": MugModel(), "knife": KnifeModel(self.config.truncation_sigma),
            "scissors": ScissorsModel(self.config.truncation_sigma)}

    @property
    def categories(self) -> tuple[str, ...]:
        return tuple(sorted(self.models))

    def part_names(self, category: str) -> tuple[str, ...]:
        return tuple(self._model(category).part_names)

    def _model(self, category: str):
        if category not in self.models:
            raise PerceptionError(
                f"shape prior 'parametric' has no model for category {category!r}; available: "
                f"{list(self.categories)} (add one to ParametricShapePrior.models)")
        return self.models[category]

    def complete(self, partial_points: np.ndarray, frames: Sequence[Observation] | None,
                 category: str) -> list[Completion]:
        """Fit the category family to ``partial_points`` (N, 3) and return completions.

        One completion per plausible pose family (e.g. upright / lying mug) × ``n_draws``.
        """
        from scipy.spatial import cKDTree

        model = self._model(category)
        P = np.asarray(partial_points, float).reshape(-1, 3)
        if len(P) < 5 or not np.all(np.isfinite(P)):
            raise PerceptionError(
                f"shape completion needs >= 5 finite observed points, got {len(P)}; add views of the target")
        rng = np.random.default_rng(self.config.seed)
        support, how = estimate_support_height(P, frames)
        max_t = getattr(model, "max_thickness", None)
        top = float(np.percentile(P[:, 2], 99.5))
        if max_t is not None and top - support > max_t:
            # a flat object cannot be thicker than its category allows: the gap is an unseen support
            # (e.g. a rail hidden under a knife), so it rests at top - max_thickness at the lowest
            support, how = max(top - max_t, float(P[:, 2].min()) - 0.002), f"{how}, raised to the category's max thickness"
        fs = FreeSpace(frames) if (frames and self.config.free_space_check) else None
        fits = model.fit(P, support, fs, rng, support_tree=cKDTree(P))
        out: list[Completion] = []
        for fit in fits:
            for d in range(self.config.n_draws):
                q = fit.params if d == 0 else model.draw(fit.params, rng)
                V, F, fl = model.build(q)
                pts, nrm, lab = sample_surface(V, F, fl, self.config.n_points, rng)
                params = {**{k: float(v) for k, v in q.items()},
                          "T_base_canon_init": fit.T_base_canon.tolist(), "pivot": fit.pivot.tolist(),
                          "pose_family": fit.family, "support_height": float(support),
                          "support_source": how, "draw": d, "prior": "parametric"}
                fallbacks = [fit.fallback] if fit.fallback else []
                if frames and how.startswith("lowest target point"):
                    fallbacks.append("too few support pixels around the target in the frames; support height = the "
                                     "target's lowest point")
                if fallbacks:
                    params["fallback"] = "; ".join(fallbacks)
                out.append(Completion(points=pts, normals=nrm, part_labels=lab, part_names=tuple(model.part_names),
                                      category=category, mesh_vertices=V, mesh_faces=F, params=params))
        return out


#: Registry of shape priors by id.
SHAPE_PRIORS: dict[str, type] = {"parametric": ParametricShapePrior}


def make_shape_prior(config: ShapePriorConfig | None = None) -> ShapePrior:
    """Build the shape prior named by ``config.method``."""
    cfg = config or ShapePriorConfig()
    if cfg.method not in SHAPE_PRIORS:
        from atap.errors import ConfigError
        raise ConfigError(f"ShapePriorConfig.method {cfg.method!r} is unknown; available: {sorted(SHAPE_PRIORS)}")
    return SHAPE_PRIORS[cfg.method](cfg)
