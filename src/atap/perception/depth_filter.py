"""Depth pre-filter for real sensors: flying pixels at discontinuities and speckles (before segmentation).

A ToF or stereo camera returns mixed depths between a foreground edge and the background behind it
(flying pixels, Lefloch et al. 2013 for ToF; PCL's ``ShadowPoints`` filter removes such "veil"
points) and small islands of spurious depth (the speckles that OpenCV's ``filterSpeckles`` and
librealsense's post-processing remove). Both bridge objects in 3D, bleed a target mask onto its
neighbours and put points in space the camera saw through. :func:`filter_depth` removes them:

1. unsupported pixels: a pixel with fewer than ``min_support`` of its 8 neighbours within
   ``support_jump`` · z of its own depth lies on no surface. A mixed return between a foreground
   and a background differs from both; a pixel of a real surface, even a steep one or the edge of
   an object, has neighbours on that surface. Real edges are therefore not eroded;
2. speckles: 8-connected components of the remaining valid pixels smaller than ``speckle_fraction``
   of the image (at least ``speckle_min_px``) are set invalid.

:func:`veil_pixels` is the second, geometric pass (after decimation, where the noise is small against
the pixel footprint): a pixel none of whose four neighbour triangles (right-down, right-up, left-down,
left-up) faces the camera at less than ``max_incidence_deg`` lies on a "veil", the surface that
mixed returns between an edge and its background form along the viewing rays (the jump-edge filter
of ToF cameras, Fuchs & May 2008). A pixel of a real surface, even at an object's edge, keeps the
triangle that lies on it.

The filters work on the image only (no sensor model): they run the same on any camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from atap.config_io import DictConfig
from atap.errors import ConfigError


@dataclass(frozen=True)
class DepthFilterConfig(DictConfig):
    """Parameters of :func:`filter_depth`."""

    enabled: bool = True
    """Apply the filter to every frame before segmentation and the target cloud (False: raw depth)."""
    support_jump: float = 0.02
    """A neighbour supports a pixel when their depths differ by at most this fraction of z. 2 % of z is
    10 mm at 0.5 m: several σ of the L515 / D435 there (≈ 2 mm), the step between neighbours of a surface
    seen at up to ~85° incidence at 1080x720, and well below the gaps between objects and the table."""
    min_support: int = 2
    """Fewest supporting neighbours (of 8) a valid pixel needs; the tip of a one-pixel line has one."""
    speckle_fraction: float = 2e-5
    """Valid components smaller than this fraction of the image's pixels are speckles (15 px at 1080x720)."""
    speckle_min_px: int = 4
    """Speckle size floor in pixels at low resolutions."""
    max_incidence_deg: float | None = 80.0
    """:func:`veil_pixels` at the working resolution: pixels whose every neighbour triangle is seen at a
    steeper incidence are removed (None: off). Sensors lose surfaces beyond ~70–85° anyway (Nguyen et
    al. 2012), so what is left there is mostly mixed returns."""

    def __post_init__(self) -> None:
        if not (isinstance(self.support_jump, (int, float)) and 0.0 < self.support_jump < 1.0):
            raise ConfigError(f"DepthFilterConfig.support_jump={self.support_jump!r}: must be a fraction of z in (0, 1)")
        if not (isinstance(self.min_support, int) and 0 <= self.min_support <= 8):
            raise ConfigError(f"DepthFilterConfig.min_support={self.min_support!r}: must be an int in [0, 8]")
        if not (isinstance(self.speckle_fraction, (int, float)) and 0.0 <= self.speckle_fraction < 0.01):
            raise ConfigError(f"DepthFilterConfig.speckle_fraction={self.speckle_fraction!r}: must be in [0, 0.01)")
        if self.max_incidence_deg is not None and not (isinstance(self.max_incidence_deg, (int, float))
                                                       and 45.0 <= self.max_incidence_deg < 90.0):
            raise ConfigError(f"DepthFilterConfig.max_incidence_deg={self.max_incidence_deg!r}: must be in [45, 90) "
                              "degrees or None")
        if not (isinstance(self.speckle_min_px, int) and self.speckle_min_px >= 0):
            raise ConfigError(f"DepthFilterConfig.speckle_min_px={self.speckle_min_px!r}: must be an int >= 0")


def support(depth: np.ndarray, jump: float) -> np.ndarray:
    """(H, W) int: how many of each pixel's 8 neighbours have a depth within ``jump`` · z of its own."""
    h, w = depth.shape
    pad = np.pad(depth, 1, constant_values=np.nan)
    count = np.zeros((h, w), np.int8)
    with np.errstate(invalid="ignore"):
        for dv in (-1, 0, 1):
            for du in (-1, 0, 1):
                if dv or du:
                    count += np.abs(pad[1 + dv:1 + dv + h, 1 + du:1 + du + w] - depth) <= jump * depth
    return count


def filter_depth(depth: np.ndarray, cfg: DepthFilterConfig | None = None) -> tuple[np.ndarray, int]:
    """Depth (H, W) float with NaN invalid -> (filtered copy (float32), number of pixels removed)."""
    cfg = cfg or DepthFilterConfig()
    d = np.array(depth, dtype=np.float32)
    if not cfg.enabled:
        return d, 0
    valid = np.isfinite(d)
    keep = valid & (support(d, cfg.support_jump) >= cfg.min_support)
    min_px = max(cfg.speckle_min_px, int(round(cfg.speckle_fraction * d.size)))
    if min_px > 1:
        lab, n = ndimage.label(keep, structure=np.ones((3, 3), bool))
        if n:
            small = np.bincount(lab.ravel(), minlength=n + 1) < min_px
            small[0] = False
            keep &= ~small[lab]
    d[~keep] = np.nan
    return d, int(np.sum(valid & ~keep))


def veil_pixels(depth: np.ndarray, K: np.ndarray, max_incidence_deg: float) -> np.ndarray:
    """(H, W) bool: valid pixels none of whose four neighbour triangles is seen at an incidence (angle
    between its normal and the viewing ray) below ``max_incidence_deg``. depth (H, W) m, NaN invalid."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    z = np.asarray(depth, float)
    P = ((u + 0.5 - K[0, 2]) / K[0, 0] * z, (v + 0.5 - K[1, 2]) / K[1, 1] * z, z)     # x, y, z planes (H, W)
    pad = [np.pad(p, 1, constant_values=np.nan) for p in P]
    norm = np.sqrt(P[0] * P[0] + P[1] * P[1] + P[2] * P[2])
    ray = [p / norm for p in P]
    cos_min = np.cos(np.deg2rad(max_incidence_deg))
    best = np.zeros((h, w))
    with np.errstate(invalid="ignore"):
        for du, dv in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            a = [q[1:1 + h, 1 + du:1 + du + w] - p for q, p in zip(pad, P)]
            b = [q[1 + dv:1 + dv + h, 1:1 + w] - p for q, p in zip(pad, P)]
            n = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])    # a × b
            c = (np.abs(n[0] * ray[0] + n[1] * ray[1] + n[2] * ray[2])
                 / np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]))
            best = np.fmax(best, c)
    return np.isfinite(z) & ~(best >= cos_min)
