"""The frame's depth noise, measured on the table (atap.perception.depth_noise), and the ghost margins it
widens (issue 32: thresholds in units of the sensor's σ)."""

from __future__ import annotations

import numpy as np
import pytest

from atap.errors import ConfigError
from atap.geometry.camera import intrinsics_from_fov
from atap.observation import Observation
from atap.perception.config import RegistrationConfig
from atap.perception.depth_noise import frames_depth_sigma, support_depth_sigma
from atap.perception.registration import ObservedScene
from synthetic import orbit_pose


def _table_frame(sigma: float, rng: np.random.Generator, table_z: float = 0.0, w: int = 180, h: int = 120) -> Observation:
    """A camera 0.5 m from a point on the table at 50° elevation; depth of the plane z = table_z plus
    N(0, sigma) along the optical axis."""
    K = intrinsics_from_fov(w, h, 90.0)
    T = orbit_pose(np.array([0.4, 0.0, table_z]), np.pi, np.deg2rad(50.0), 0.5)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)   # z = 1
    rays = rays_cam @ T[:3, :3].T
    z = (table_z - T[2, 3]) / rays[..., 2]                         # optical-axis depth where the ray meets the table
    depth = np.where(z > 0, z, np.nan) + rng.normal(0.0, sigma, z.shape)
    return Observation(rgb=np.zeros((h, w, 3), np.uint8), depth=depth.astype(np.float32), K=K, T_base_cam=T)


@pytest.mark.parametrize("sigma", [0.0, 0.0013, 0.004])
def test_the_noise_on_the_table_is_measured_along_the_optical_axis(sigma):
    rng = np.random.default_rng(0)
    got = support_depth_sigma(_table_frame(sigma, rng), 0.0)
    assert got == pytest.approx(sigma, rel=0.15, abs=1e-5)
    frames = [_table_frame(sigma, rng, table_z=0.02) for _ in range(3)]
    assert frames_depth_sigma(frames, 0.02) == pytest.approx(sigma, rel=0.15, abs=1e-5)


def test_no_table_in_view_or_no_table_height_gives_no_estimate():
    rng = np.random.default_rng(1)
    far = _table_frame(0.002, rng)
    assert np.isnan(support_depth_sigma(far, 1.0)), "no pixel sees a plane at z = 1 m"
    assert frames_depth_sigma([far], 1.0) == 0.0 and frames_depth_sigma([far], None) == 0.0


def test_the_ghost_margins_are_floors_raised_by_the_measured_noise():
    cfg = RegistrationConfig()
    frame = _table_frame(0.0, np.random.default_rng(2))
    pts = np.zeros((10, 3))
    quiet = ObservedScene.build(pts, [frame], cfg, 0.0, depth_sigma=0.001)
    assert (quiet.support_radius, quiet.depth_margin) == (cfg.ghost_support_radius, cfg.ghost_depth_margin)
    noisy = ObservedScene.build(pts, [frame], cfg, 0.0, depth_sigma=0.006)
    assert noisy.depth_margin == noisy.support_radius == pytest.approx(cfg.ghost_sigma_k * 0.006)
    for bad in (-1.0, float("nan")):
        with pytest.raises(ConfigError, match="ghost_sigma_k"):
            RegistrationConfig(ghost_sigma_k=bad)
