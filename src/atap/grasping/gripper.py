"""Collision model of the Franka Panda hand as axis-aligned boxes in the grasp frame.

Grasp frame (:mod:`atap.robot`): origin between the fingertip pads, +z approach, +y closing
axis, +x = y × z. With opening ``w`` the model is

* two fingers, ``finger_width`` (x) × ``finger_thickness`` (y), spanning
  z ∈ [-finger_length, tip_extension], with inner faces at y = ±w/2;
* the finger bases: the first ``finger_base_length`` of each finger (from z = -finger_length) is
  ``finger_base_thickness`` thick along y (the URDF finger hull widens there);
* the palm (hand body, finger housings), ``palm_extent`` = (x, y, z), from ``palm_start`` behind
  the origin back along -z (plus an optional swept pre-grasp ``approach_clearance`` further back);
* the closing region between the fingers: |x| ≤ finger_width/2, |y| < w/2,
  z ∈ [-finger_length, tip_extension]: points there are expected (the grasped object).

The numbers cover the collision meshes of the PyBullet Panda URDF (``franka_panda/meshes/collision``
``hand.obj``, ``finger.obj``) placed by its joints: the hand hull reaches 3.74 cm behind the
fingertip centre, 7.6 mm in front of the finger base, over its whole 20.8 cm width; the finger hull
is 2.5 cm thick over its first 2.5 cm and 1.4 cm at the pad (``tests/test_antipodal.py`` checks the
model against the meshes). The wrist camera is not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atap.robot import PANDA_FINGER_LENGTH


@dataclass(frozen=True)
class PandaHandGeometry:
    """Box dimensions (m) of the Panda hand in the grasp frame."""

    finger_width: float = 0.022
    """Finger extent along x (the sim's Panda finger hull is 2.1 cm wide)."""
    finger_thickness: float = 0.016
    """Finger extent along y outside the opening at the pad (the hull is 1.4 cm thick there)."""
    finger_length: float = PANDA_FINGER_LENGTH
    """Finger extent behind the frame origin, along -z."""
    tip_extension: float = 0.009
    """Finger extent in front of the frame origin, along +z (half a fingertip pad)."""
    finger_base_thickness: float = 0.027
    """Finger extent along y outside the opening over its base (the hull's 2.6 cm)."""
    finger_base_length: float = 0.026
    """Length (m) of the thick finger base, from z = -finger_length toward the tip."""
    palm_start: float = 0.037
    """Distance behind the frame origin (along -z) where the hand body begins."""
    palm_extent: tuple[float, float, float] = (0.064, 0.21, 0.093)
    """Hand body (x, y, z) extent, from ``palm_start`` back."""


PANDA_HAND = PandaHandGeometry()


def _as_batch(T_base_grasp: np.ndarray, width) -> tuple[np.ndarray, np.ndarray, bool]:
    T = np.asarray(T_base_grasp, dtype=float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    w = np.broadcast_to(np.asarray(width, dtype=float), (T.shape[0],)).astype(float)
    return T, w, single


def hand_boxes(width, geometry: PandaHandGeometry = PANDA_HAND, padding: float = 0.0,
               approach_clearance: float = 0.0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned hand boxes in the grasp frame for openings ``width`` (G,) (or a scalar).

    Returns {"left_finger" (-y), "right_finger" (+y), "left_base", "right_base", "palm"} ->
    (lo (G, 3), hi (G, 3)), each box inflated by ``padding``; the palm extended back by
    ``approach_clearance`` along -z.
    """
    w = np.atleast_1d(np.asarray(width, dtype=float))
    g = geometry
    one = np.ones_like(w)
    fx, L, tip = g.finger_width / 2 + padding, g.finger_length, g.tip_extension
    y_in = w / 2 - padding
    out = {}
    for name, th, z_hi in (("finger", g.finger_thickness, tip), ("base", g.finger_base_thickness,
                                                                   -L + g.finger_base_length)):
        y_out = w / 2 + th + padding
        z_lo, z_hi = -L - padding, z_hi + padding
        out[f"right_{name}"] = (np.stack([-fx * one, y_in, z_lo * one], 1), np.stack([fx * one, y_out, z_hi * one], 1))
        out[f"left_{name}"] = (np.stack([-fx * one, -y_out, z_lo * one], 1), np.stack([fx * one, -y_in, z_hi * one], 1))
    px, py, pz = g.palm_extent[0] / 2 + padding, g.palm_extent[1] / 2 + padding, g.palm_extent[2]
    out["palm"] = (np.stack([-px * one, -py * one, (-g.palm_start - pz - approach_clearance - padding) * one], 1),
                   np.stack([px * one, py * one, (-g.palm_start + padding) * one], 1))
    return out


def hand_collision(x: np.ndarray, y: np.ndarray, z: np.ndarray, half_width, geometry: PandaHandGeometry = PANDA_HAND,
                   padding: float = 0.0, approach_clearance: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(fingers, palm) bool masks of grasp-frame coordinates x, y, z (any one shape) inside the finger
    boxes (pads and bases, either side) and the palm box; half_width: w/2, broadcastable to that shape."""
    g, pad = geometry, padding
    L = g.finger_length
    ax, ay = np.abs(x), np.abs(y)
    side = (ax <= g.finger_width / 2 + pad) & (z >= -L - pad) & (ay >= half_width - pad)
    fingers = side & (((z <= g.tip_extension + pad) & (ay <= half_width + g.finger_thickness + pad))
                      | ((z <= -L + g.finger_base_length + pad) & (ay <= half_width + g.finger_base_thickness + pad)))
    palm = ((ax <= g.palm_extent[0] / 2 + pad) & (ay <= g.palm_extent[1] / 2 + pad) & (z <= -g.palm_start + pad)
            & (z >= -g.palm_start - g.palm_extent[2] - approach_clearance - pad))
    return fingers, palm


def hand_box_corners(width, geometry: PandaHandGeometry = PANDA_HAND, padding: float = 0.0,
                     approach_clearance: float = 0.0) -> np.ndarray:
    """(G, 24, 3) corners of the three hand boxes in the grasp frame."""
    boxes = hand_boxes(width, geometry, padding, approach_clearance)
    sel = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])  # (8, 3): lo/hi per axis
    out = []
    for lo, hi in boxes.values():
        lh = np.stack([lo, hi], axis=1)  # (G, 2, 3)
        out.append(np.stack([lh[:, sel[:, a], a] for a in range(3)], axis=-1))  # (G, 8, 3)
    return np.concatenate(out, axis=1)


def hand_min_height(T_base_grasp: np.ndarray, width, geometry: PandaHandGeometry = PANDA_HAND,
                    approach_clearance: float = 0.0) -> np.ndarray:
    """Lowest base-frame z of any hand-box corner: (G,) for T (G, 4, 4), width (G,) (or scalars)."""
    T, w, single = _as_batch(T_base_grasp, width)
    corners = hand_box_corners(w, geometry, 0.0, approach_clearance)  # (G, 24, 3)
    z = np.einsum("gck,gk->gc", corners, T[:, 2, :3]) + T[:, 2, 3][:, None]
    zmin = z.min(axis=1)
    return zmin[0] if single else zmin


def points_in_gripper(points: np.ndarray, T_base_grasp: np.ndarray, width,
                      geometry: PandaHandGeometry = PANDA_HAND, padding: float = 0.0,
                      approach_clearance: float = 0.0) -> dict[str, np.ndarray]:
    """Which base-frame points (M, 3) fall inside the hand at pose(s) T_base_grasp.

    T_base_grasp: (4, 4) or (G, 4, 4); width: opening(s) (m), scalar or (G,).
    Returns boolean masks (M,) — or (G, M) for a batch — keyed "left_finger", "right_finger",
    "fingers", "palm", "collision" (fingers | palm; boxes inflated by ``padding``) and "closing"
    (strictly between the finger pads: the expected object region, not a collision).
    Memory is G·M·3 floats; batch callers chunk G.
    """
    T, w, single = _as_batch(T_base_grasp, width)
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    R, t = T[:, :3, :3], T[:, :3, 3]
    local = np.matmul(P[None], R) - np.einsum("gk,gkj->gj", t, R)[:, None, :]  # (G, M, 3) = R^T (p - t)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    g = geometry
    wg = w[:, None]
    fingers, palm = hand_collision(x, y, z, wg / 2, g, padding, approach_clearance)
    closing = (np.abs(x) <= g.finger_width / 2) & (np.abs(y) < wg / 2) & (z >= -g.finger_length) & (z <= g.tip_extension)
    out = {"left_finger": fingers & (y <= 0), "right_finger": fingers & (y > 0), "fingers": fingers, "palm": palm,
           "collision": fingers | palm, "closing": closing}
    if single:
        out = {k: v[0] for k, v in out.items()}
    return out
