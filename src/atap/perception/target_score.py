"""Target choice on real data: which cluster is the instruction's object? (Grounding-DINO stand-in.)

The geometric segmenter proposes clusters; :class:`ShapePriorFitScore` scores each by how well the
category's generative shape prior registers to it: score = size_plausibility · exp(ρ* / rho_scale),
with ρ* the best registration reliability (Eq. 3) of the prior's completion against the cluster.
rho_scale (0.3) is the ρ gap worth a factor e: ρ ≈ −(share of points the shape leaves unexplained), so
a box whose sides a scissors cannot explain (ρ ≈ −0.3) scores e⁻¹ of a fragment of real scissors
(ρ ≈ 0), whose small size alone would otherwise lose to a box top of the right size. Chosen on dev
(``benchmarks/bench_localisation.py``: 0.2–0.3 and 1 place the same share of first masks; 0.3 places
more scissors, 1 more knives).
Limitation: from one view a same-sized can is explained by a mug whose handle is hidden, so the
fit separates shapes (mug vs box), not a mug from a handle-less cylinder.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np

from atap.errors import AtapError, ConfigError
from atap.perception.config import PerceptionConfig
from atap.perception.pipeline import working_step
from atap.perception.size_prior import size_plausibility
from atap.perception.registration import MultiHypothesisRegistration
from atap.perception.shape_prior import make_shape_prior


class ShapePriorFitScore:
    """Category-aware scorer ``score(points_base (N, 3), category, obs=None) -> float`` in [0, 1].

    With ``obs`` (the frame the cluster came from) completed points that lie in space the camera
    saw through count as ghosts (G in ρ), so a can does not fit the mug prior's handle. Registration
    starts are not flipped (see ``__init__``)."""

    needs_category = True  #: the geometric segmenter passes the task category

    def __init__(self, config: PerceptionConfig | None = None, support_z: float | None = None,
                 rho_scale: float = 0.3, fit_points: int | None = 600, fit_starts: int | None = 4,
                 ghost_margin: float = 0.01):
        if not rho_scale > 0:
            raise ConfigError(f"ShapePriorFitScore rho_scale must be > 0, got {rho_scale!r}")
        if not (isinstance(ghost_margin, (int, float)) and 0 <= ghost_margin < 0.5):
            raise ConfigError(f"ShapePriorFitScore ghost_margin must be a distance in [0, 0.5) m, got {ghost_margin!r}")
        for name, v in (("fit_points", fit_points), ("fit_starts", fit_starts)):
            if v is not None and not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"ShapePriorFitScore {name} must be a positive int or None, got {v!r}")
        self.rho_scale = float(rho_scale)
        self.config = config or PerceptionConfig()
        self.prior = make_shape_prior(self.config.shape_prior)
        # no flipped starts: the fit asks whether the cluster is the category in a resting pose (the prior's
        # upright / lying fits); a flipped mug is a can with a handle, and would explain every can.
        # fit_points / fit_starts bound the cost of a fit: at most that many of the cluster's points and ICP
        # starts (None: the registration's max_obs_points / n_fine, 2000 / 8). 600 / 4 were chosen on dev by
        # bench_localisation.py: the same first masks at IoU >= 0.5 as 2000 / 8, in 0.6x the time.
        # ghost_margin (m): the floor of the ghost test's support radius and depth margin in this fit. Looser
        # than the registration's 5 mm: one fit of the category's mean shape to a first view asks whether the
        # cluster is that kind of object, and the prior's shape error (an instance's handle is not the mean
        # handle) must not count as seen-through space. 10 mm is the value rho_scale and the fit bounds were
        # chosen with on dev; 5 mm was not measured for this fit.
        reg = self.config.registration
        self.registration = MultiHypothesisRegistration(replace(
            reg, flips=False, max_obs_points=fit_points or reg.max_obs_points, n_fine=fit_starts or reg.n_fine,
            ghost_support_radius=max(reg.ghost_support_radius, ghost_margin),
            ghost_depth_margin=max(reg.ghost_depth_margin, ghost_margin)))
        self.support_z = support_z
        self._decimated: tuple[object, object] | None = None    # (frame, its decimated copy): one per frame
        self._models: dict[bytes, np.ndarray] = {}              # cluster points -> best registered model, this frame

    def model_for(self, points: np.ndarray) -> np.ndarray | None:
        """(M, 3) the best-fitting registered completion of the cluster ``points`` scored last on this frame
        (None when it was not scored or did not register): the segmenter trims the first frame's target with it."""
        return self._models.get(_key(points))

    def _working(self, obs):
        """``obs`` at the perception's working resolution (decimated once per frame)."""
        if self._decimated is None or self._decimated[0] is not obs:
            self._decimated = (obs, obs.decimated(working_step(obs, self.config.cloud.working_width)))
            self._models = {}
        return self._decimated[1]

    def __call__(self, points: np.ndarray, category: str, obs=None, support_z: float | None = None) -> float:
        """Score of a cluster (N, 3) base frame; support_z: the support plane's height under it (the
        segmenter's table), else the ``support_z`` given at construction."""
        size = size_plausibility(points, category, self.support_z if support_z is None else support_z)
        if size <= 0.0 or len(points) < 20:
            return 0.0
        try:
            frames = [] if obs is None else [self._working(obs)]
            comps = self.prior.complete(points, frames or None, category)
            masks = [np.ones(len(c.points), bool) for c in comps]
            res = self.registration.register(comps, masks, points, frames)
        except AtapError:
            return 0.0
        if not res.hypotheses:
            return 0.0
        best = max(res.hypotheses, key=lambda h: h.rho)
        if obs is not None:                      # kept for this frame only (the cache is reset per frame)
            self._models[_key(points)] = best.points
        return float(size * np.exp(best.rho / self.rho_scale))


def _key(points: np.ndarray) -> bytes:
    return hashlib.blake2b(np.ascontiguousarray(points, float).tobytes(), digest_size=16).digest()
