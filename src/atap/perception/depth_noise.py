"""The depth noise of a frame, measured where the geometry is known: on the support plane.

Perception assumes no sensor model. The thresholds that must stay above the sensor's noise (the
free-space and support tests of ghost points) read the noise off the frames themselves: the table is
a plane at a known height, so the spread of its measured points about that height, mapped back onto
the optical axis, is the frame's axial depth noise σ (robust: 1.4826 MAD, so objects' feet and flying
pixels inside the band do not count).
"""

from __future__ import annotations

import numpy as np

from atap.perception.frame_points import frame_points, per_frame

#: Points within this distance (m) of the support height are read as the support plane.
SUPPORT_BAND = 0.015
#: Fewer support points than this give no estimate (NaN).
MIN_SUPPORT_POINTS = 200


def support_depth_sigma(obs, support_z: float) -> float:
    """Axial depth-noise σ (m) of ``obs`` (an Observation) on the horizontal support plane z = ``support_z``
    (base frame), or NaN when fewer than MIN_SUPPORT_POINTS valid pixels see it; computed once per frame.

    A depth error δ along the optical axis a moves a point along its unit ray u by δ / (u·a), so its
    height by δ u_z / (u·a); each support point's height residual r gives δ = r (u·a) / u_z (rays
    within ~6° of horizontal are left out)."""
    def compute():
        pts, _ = frame_points(obs)
        r = pts[:, 2] - support_z
        near = np.abs(r) < SUPPORT_BAND
        T = np.asarray(obs.T_base_cam, float)
        u = pts[near] - T[:3, 3]
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
        steep = np.abs(u[:, 2]) > 0.1
        if steep.sum() < MIN_SUPPORT_POINTS:
            return (np.array(np.nan),)
        delta = r[near][steep] * (u[steep] @ T[:3, 2]) / u[steep, 2]
        return (np.array(1.4826 * np.median(np.abs(delta - np.median(delta)))),)

    return float(per_frame(obs, ("support_depth_sigma", float(support_z)), compute)[0])


def frames_depth_sigma(frames, support_z: float | None) -> float:
    """Median of :func:`support_depth_sigma` over ``frames`` (0.0 without a support height or any estimate)."""
    if support_z is None or not len(frames):
        return 0.0
    s = np.array([support_depth_sigma(f, support_z) for f in frames])
    s = s[np.isfinite(s)]
    return float(np.median(s)) if len(s) else 0.0
