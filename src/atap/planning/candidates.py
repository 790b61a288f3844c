"""Target-centred view candidates V and the feasible set V_t (paper Sec. IV.C)."""

from __future__ import annotations

import math
from collections import Counter
from typing import Sequence

import numpy as np

from atap.geometry.sampling import fibonacci_hemisphere
from atap.geometry.transforms import look_at_many
from atap.planning.config import PlannerConfig, PlanningInputError
from atap.robot import ReachabilityChecker, ReachResult, check_camera_poses


def effective_min_elevation(center: np.ndarray, cfg: PlannerConfig) -> float:
    """Lowest elevation (rad) used for candidates around ``center`` (3,).

    max(min_elevation_deg, asin((table_z + min_camera_height − c_z) / r)), so every camera centre
    lies at least ``min_camera_height`` above the table. Raises PlanningInputError when even the
    zenith view would be too low.
    """
    c_z = float(np.asarray(center, float)[2])
    need = (cfg.table_z + cfg.min_camera_height - c_z) / cfg.radius
    if need >= 1.0:
        raise PlanningInputError(
            f"target centroid z={c_z:.3f} m is too low for radius r={cfg.radius} m: no candidate can be "
            f"{cfg.min_camera_height} m above the table (z={cfg.table_z}); increase radius or check the centroid frame")
    elev = math.radians(cfg.min_elevation_deg)
    return max(elev, math.asin(need)) if need > -1.0 else elev


def view_candidates(center: np.ndarray, cfg: PlannerConfig) -> np.ndarray:
    """Candidate camera poses V: (|V|, 4, 4) T_base_cam (OpenCV axes).

    Camera centres c + r·d_i with d_i a Fibonacci spiral over the upper cap (elevation from
    :func:`effective_min_elevation` to the zenith); each optical axis (+z) points at the target
    centroid ``center`` (3,), image "up" is world +z.
    """
    c = np.asarray(center, float).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise PlanningInputError(f"center must be a finite (3,) point, got {center!r}")
    dirs = fibonacci_hemisphere(cfg.n_candidates, effective_min_elevation(c, cfg))
    eyes = c + cfg.radius * dirs
    return look_at_many(eyes, c)


def feasible_views(candidates: np.ndarray, checker: ReachabilityChecker
                   ) -> tuple[np.ndarray, list[ReachResult]]:
    """Feasible set V_t: indices (M',) int of candidates (M, 4, 4) the checker accepts, and the
    ReachResult of every candidate (length M, same order) — the reasons are recorded by callers."""
    cands = np.asarray(candidates, float)
    if cands.ndim != 3 or cands.shape[1:] != (4, 4):
        raise PlanningInputError(f"candidates must be (M, 4, 4), got {cands.shape}")
    results = check_camera_poses(checker, cands)
    idx = np.array([i for i, r in enumerate(results) if r.ok], dtype=int)
    return idx, results


def feasibility_summary(results: Sequence[ReachResult]) -> dict[str, int]:
    """Count of ReachResult.reason over candidates, e.g. {"ok": 90, "ik": 30, "collision": 8}."""
    return dict(sorted(Counter(r.reason if not r.ok else "ok" for r in results).items()))
