"""The first frame's scorer sees an object merged with the narrow pedestal it rests on (scissors on their
rail) without the pedestal, and never cuts an object's own side or bottom off (issue 32's localisation)."""

from __future__ import annotations

import numpy as np

from atap.perception.masks import Cluster, GeometricSegmenter


def _grid(x, y, z, step=0.004) -> np.ndarray:
    """Points (N, 3) on a regular grid over the box x × y × z ((lo, hi) each, m)."""
    axes = [np.arange(lo, hi + 1e-9, step) if hi > lo else np.array([lo]) for lo, hi in (x, y, z)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _cluster(*parts: np.ndarray) -> Cluster:
    pts = np.concatenate(parts)
    pix = np.stack([np.arange(len(pts)) // 200, np.arange(len(pts)) % 200], axis=1)
    mask = np.zeros((pix[:, 0].max() + 1, 200), bool)
    mask[pix[:, 0], pix[:, 1]] = True
    return Cluster(mask=mask, points=pts, centroid=pts.mean(axis=0), pixels=pix)


def test_a_narrow_rail_under_a_flat_object_is_a_pedestal():
    top = _grid((0.0, 0.15), (0.0, 0.05), (0.05, 0.06))          # scissors-like, 15 x 5 cm, on a rail
    rail = _grid((0.05, 0.09), (0.024, 0.028), (0.01, 0.048))    # 4 cm of a 4 mm rail seen below it
    seg = GeometricSegmenter()
    got = seg._pedestal(_cluster(top, rail), model=top)
    assert got is not None and got.mask.sum() == len(got.points)
    # the whole top stays; of the rail only its top millimetres (within base_margin of the model) stay
    kept = {tuple(p) for p in np.round(got.points, 6)}
    assert all(tuple(p) in kept for p in np.round(top, 6))
    assert got.points[:, 2].min() >= 0.05 - seg.params.base_margin - 1e-9 and len(got.points) <= len(top) + 0.15 * len(rail)
    assert GeometricSegmenter(rescore_on_pedestal=False).params.rescore_on_pedestal is False


def test_a_long_rail_under_a_knifes_middle_is_a_pedestal():
    knife = _grid((0.0, 0.20), (0.0, 0.024), (0.05, 0.062))       # a 20 x 2.4 cm knife on its rail
    rail = _grid((0.02, 0.18), (0.007, 0.007), (0.01, 0.048))     # the rail's side face: 80 % of its length
    seg = GeometricSegmenter()
    got = seg._pedestal(_cluster(knife, rail), model=knife)
    assert got is not None, "a rail under the knife's middle, 0.8 of its length, is its pedestal"
    assert got.points[:, 2].min() >= 0.05 - seg.params.base_margin - 1e-9
    assert GeometricSegmenter(pedestal_inset=0.1)._pedestal(_cluster(knife, rail), model=knife) is None


def test_an_objects_own_side_or_a_few_points_are_not_a_pedestal():
    top = _grid((0.0, 0.075), (0.0, 0.03), (0.10, 0.11))         # a box's lid, with its side face below
    side = _grid((0.0, 0.075), (0.0, 0.0), (0.02, 0.098))
    seg = GeometricSegmenter()
    assert seg._pedestal(_cluster(top, side), model=top) is None, "the side is as long as the lid"
    part = _grid((0.01, 0.065), (0.0, 0.0), (0.02, 0.098))      # the side partly hidden: shorter, still at the edge
    assert seg._pedestal(_cluster(top, part), model=top) is None, "the side face lies under the lid's outline"
    stub = _grid((0.06, 0.064), (0.024, 0.026), (0.046, 0.048))  # under 5 % of the points
    flat = _grid((0.0, 0.15), (0.0, 0.05), (0.05, 0.06))
    assert seg._pedestal(_cluster(flat, stub), model=flat) is None


def test_a_rail_askew_under_scissors_is_measured_along_its_own_axes():
    top = _grid((0.0, 0.14), (0.0, 0.05), (0.05, 0.06))           # scissors-like, 14 x 5 cm
    t = np.arange(0.0, 0.1, 0.004)                                # a 10 cm rail side turned 20 deg off the long axis
    yaw = np.deg2rad(20.0)
    rail = np.concatenate([np.stack([0.02 + t * np.cos(yaw) + dy * np.sin(yaw), 0.008 + t * np.sin(yaw) - dy * np.cos(yaw),
                                     np.full_like(t, z)], axis=1)
                           for dy in (0.0, 0.004) for z in np.arange(0.01, 0.049, 0.004)])
    across = rail[:, :2] @ np.array([0.0, 1.0])
    assert np.ptp(across) > 0.6 * 0.05, "across the scissors' axes the askew rail spans more than 0.6 of its width"
    got = GeometricSegmenter()._pedestal(_cluster(top, rail), model=top)
    assert got is not None, "its own width (4 mm) is what makes it a rail"
    assert got.points[:, 2].min() >= 0.05 - GeometricSegmenter().params.base_margin - 1e-9


def test_a_stands_column_under_its_plate_is_not_a_pedestal():
    """A plate seen on its column looks like scissors on a rail, except that the column is taller than the
    plate's visible part is long (scissors seed 15 of dev, a stand's plate chosen over the target)."""
    plate = _grid((0.0, 0.08), (0.0, 0.04), (0.14, 0.15))        # 8 x 4 cm of a plate, 14 cm up
    column = _grid((0.035, 0.045), (0.018, 0.022), (0.01, 0.135))  # its column, 12.5 cm tall
    seg = GeometricSegmenter()
    assert seg._pedestal(_cluster(plate, column), model=plate) is None
    assert GeometricSegmenter(pedestal_height_ratio=2.0)._pedestal(_cluster(plate, column), model=plate) is not None
