"""Collision model of the Franka Panda hand as axis-aligned boxes in the grasp frame.

Grasp frame (:mod:`atap.robot`): origin between the fingertip pads, +z approach, +y closing
axis, +x = y × z. With opening ``w`` the model is

* two fingers, ``finger_width`` (x) × ``finger_thickness`` (y), spanning
  z ∈ [-finger_length, tip_extension], with inner faces at y = ±w/2 (box centres at
  y = ±(w/2 + finger_thickness/2));
* the palm (hand body, finger housings), ``palm_extent`` = (x, y, z) behind the fingers:
  z ∈ [-finger_length - palm_z, -finger_length] (plus an optional swept pre-grasp
  ``approach_clearance`` further back along -z);
* the closing region between the fingers: |x| ≤ finger_width/2, |y| < w/2,
  z ∈ [-finger_length, tip_extension]: points there are expected (the grasped object).

With the default numbers the palm ends where the Panda hand body ends (z = -0.045 in the grasp
frame = 0.0584 m along the panda_hand z axis, ``T_HAND_GRASP``). The wrist camera is not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atap.robot import PANDA_FINGER_LENGTH


@dataclass(frozen=True)
class PandaHandGeometry:
    """Box dimensions (m) of the Panda hand in the grasp frame."""

    finger_width: float = 0.022
    """Finger extent along x (the sim's Panda finger pad is about 2.1 cm wide)."""
    finger_thickness: float = 0.016
    """Finger extent along y outside the opening (the pad is 1.4 cm thick; it widens toward the
    finger base, which this single box does not model)."""
    finger_length: float = PANDA_FINGER_LENGTH
    """Finger extent behind the frame origin, along -z."""
    tip_extension: float = 0.009
    """Finger extent in front of the frame origin, along +z (half a fingertip pad)."""
    palm_extent: tuple[float, float, float] = (0.06, 0.20, 0.06)
    """Hand body (x, y, z) extent behind the fingers."""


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

    Returns {"left_finger" (-y), "right_finger" (+y), "palm"} -> (lo (G, 3), hi (G, 3)), each box
    inflated by ``padding``; the palm extended back by ``approach_clearance`` along -z.
    """
    w = np.atleast_1d(np.asarray(width, dtype=float))
    g = geometry
    one = np.ones_like(w)
    fx, L, tip, th = g.finger_width / 2 + padding, g.finger_length, g.tip_extension, g.finger_thickness
    y_in = w / 2 - padding
    y_out = w / 2 + th + padding
    z_lo_f, z_hi_f = -L - padding, tip + padding
    right = (np.stack([-fx * one, y_in, z_lo_f * one], 1), np.stack([fx * one, y_out, z_hi_f * one], 1))
    left = (np.stack([-fx * one, -y_out, z_lo_f * one], 1), np.stack([fx * one, -y_in, z_hi_f * one], 1))
    px, py, pz = g.palm_extent[0] / 2 + padding, g.palm_extent[1] / 2 + padding, g.palm_extent[2]
    palm = (np.stack([-px * one, -py * one, (-L - pz - approach_clearance - padding) * one], 1),
            np.stack([px * one, py * one, (-L + padding) * one], 1))
    return {"left_finger": left, "right_finger": right, "palm": palm}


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
    L, tip = g.finger_length, g.tip_extension
    wg = w[:, None]
    fx = g.finger_width / 2 + padding
    in_fx = np.abs(x) <= fx
    in_fz = (z >= -L - padding) & (z <= tip + padding)
    ay = np.abs(y)
    in_fy = (ay >= wg / 2 - padding) & (ay <= wg / 2 + g.finger_thickness + padding)
    fingers_xz = in_fx & in_fz
    right = fingers_xz & in_fy & (y > 0)
    left = fingers_xz & in_fy & (y <= 0)
    px, py = g.palm_extent[0] / 2 + padding, g.palm_extent[1] / 2 + padding
    palm = ((np.abs(x) <= px) & (ay <= py) & (z <= -L + padding)
            & (z >= -L - g.palm_extent[2] - approach_clearance - padding))
    closing = (np.abs(x) <= g.finger_width / 2) & (ay < wg / 2) & (z >= -L) & (z <= tip)
    fingers = left | right
    out = {"left_finger": left, "right_finger": right, "fingers": fingers, "palm": palm,
           "collision": fingers | palm, "closing": closing}
    if single:
        out = {k: v[0] for k, v in out.items()}
    return out
