"""Collision model of the Franka Panda hand as axis-aligned boxes in the grasp frame.

Grasp frame (:mod:`atap.robot`): origin between the fingertip pads, +z approach, +y closing
axis, +x = y × z. With opening ``w`` the model is

* two fingers, ``finger_width`` (x) × ``finger_thickness`` (y), spanning
  z ∈ [-contact_depth, tip_extension], with inner faces at y = ±w/2;
* the finger bases: the first ``finger_base_length`` of each finger (from z = -finger_length) is
  ``finger_base_thickness`` thick along y (the URDF finger hull widens there), its inner face set
  back by ``base_recess`` from the opening;
* the palm (hand body, finger housings), ``palm_extent`` = (x, y, z), from ``palm_start`` behind
  the origin back along -z (plus an optional swept pre-grasp ``approach_clearance`` further back);
* the closing region between the fingers: |x| ≤ finger_width/2, |y| < w/2,
  z ∈ [-contact_depth, tip_extension]: points there are expected (the grasped object), and only
  there do the fingers touch it.

The numbers cover the collision meshes of the PyBullet Panda URDF (``franka_panda/meshes/collision``
``hand.obj``, ``finger.obj``) placed by its joints: the hand hull reaches 3.74 cm behind the
fingertip centre, 7.6 mm in front of the finger base, over its whole 20.8 cm width; the finger hull
is 2.5 cm thick over its first 2.5 cm and 1.4 cm at the pad (``tests/test_antipodal.py`` checks the
model against the meshes). The wrist camera is not modelled.

:data:`PANDA_V2_HAND` is ManiSkill3's Panda (``panda_v2.urdf``, the same hand with other finger
collision boxes): the fingers touch only with their 18.5 mm rubber tips, and the finger behind a
tip stands at least 7 mm back from the opening. :data:`HANDS` names both (``ATAPConfig.hand``).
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
    base_recess: float = 0.0
    """How far (m) the finger base's inner face stands back along y from the pad's (0: flush)."""
    finger_base_width: float | None = None
    """Finger base extent along x (None: ``finger_width``)."""
    contact_depth: float = PANDA_FINGER_LENGTH
    """Finger extent (m) behind the frame origin, along -z, that touches a grasped part: the whole
    finger for pybullet_data's hull, the rubber tip for panda_v2."""
    palm_start: float = 0.037
    """Distance behind the frame origin (along -z) where the hand body begins."""
    palm_extent: tuple[float, float, float] = (0.064, 0.21, 0.093)
    """Hand body (x, y, z) extent, from ``palm_start`` back."""


PANDA_HAND = PandaHandGeometry()

#: ManiSkill3's ``panda_v2.urdf`` fingers in the grasp frame (its ``panda_hand_tcp``, 10.34 cm from the
#: hand; the finger frames 4.5 cm behind it): the rubber tip box (17.5 × 15.2 × 18.5 mm, inner face at
#: the opening) spans z ∈ [-9.0, 9.5] mm; behind it the diagonal finger (inner face 7.0 mm back) and the
#: screw mount (22 mm wide) reach 26 mm out. The hand body is the PyBullet model's
#: (``tests/test_hands.py`` checks the model against the URDF).
PANDA_V2_HAND = PandaHandGeometry(finger_width=0.0175, finger_thickness=0.0152, tip_extension=0.0095,
                                  finger_base_thickness=0.026, finger_base_length=PANDA_FINGER_LENGTH - 0.009,
                                  base_recess=0.0065, finger_base_width=0.022, contact_depth=0.009)

#: Hand models by name (``ATAPConfig.hand``): "panda" (pybullet_data's finger hull), "panda_v2" (ManiSkill3's).
HANDS: dict[str, PandaHandGeometry] = {"panda": PANDA_HAND, "panda_v2": PANDA_V2_HAND}


def _as_batch(T_base_grasp: np.ndarray, width) -> tuple[np.ndarray, np.ndarray, bool]:
    T = np.asarray(T_base_grasp, dtype=float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    w = np.broadcast_to(np.asarray(width, dtype=float), (T.shape[0],)).astype(float)
    return T, w, single


def _box_bounds(half_width, geometry: PandaHandGeometry, padding: float, approach_clearance: float,
                closing_travel: float = 0.0) -> dict:
    """The hand as boxes {name: ((x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi))}: "finger" and "base" on the
    +y side (the -y side is their mirror image in y) and "palm"; each bound a float or an array
    broadcastable to ``half_width`` (w/2, any shape). The one definition of the hand model.

    closing_travel: how far (m) each finger moves in from the opening w/2 while it closes on the part.
    A recessed base (``base_recess``) is swept that far in, but never inside the opening: between the
    pads, the caller's cross-section keeps the swept band empty."""
    g, pad, hw = geometry, padding, half_width
    recess = g.base_recess - min(closing_travel, g.base_recess)
    fx, z_lo = g.finger_width / 2 + pad, -g.finger_length - pad
    bx = (g.finger_width if g.finger_base_width is None else g.finger_base_width) / 2 + pad
    px, py = g.palm_extent[0] / 2 + pad, g.palm_extent[1] / 2 + pad
    return {"finger": ((-fx, hw - pad, -g.contact_depth - pad), (fx, hw + g.finger_thickness + pad, g.tip_extension + pad)),
            "base": ((-bx, hw + recess - pad, z_lo),
                     (bx, hw + g.finger_base_thickness + pad, -g.finger_length + g.finger_base_length + pad)),
            "palm": ((-px, -py, -g.palm_start - g.palm_extent[2] - approach_clearance - pad),
                     (px, py, -g.palm_start + pad))}


def hand_boxes(width, geometry: PandaHandGeometry = PANDA_HAND, padding: float = 0.0,
               approach_clearance: float = 0.0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned hand boxes in the grasp frame for openings ``width`` (G,) (or a scalar).

    Returns {"right_finger" (+y), "left_finger" (-y), "right_base", "left_base", "palm"} ->
    (lo (G, 3), hi (G, 3)), each box inflated by ``padding``; the palm extended back by
    ``approach_clearance`` along -z.
    """
    hw = np.atleast_1d(np.asarray(width, dtype=float)) / 2

    def stack(x, y, z):
        return np.stack(np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(z, float), hw)[:3], 1)

    out = {}
    for name, (lo, hi) in _box_bounds(hw, geometry, padding, approach_clearance).items():
        if name == "palm":
            out[name] = (stack(*lo), stack(*hi))
            continue
        out[f"right_{name}"] = (stack(*lo), stack(*hi))
        out[f"left_{name}"] = (stack(lo[0], -hi[1], lo[2]), stack(hi[0], -lo[1], hi[2]))
    return out


def hand_collision(x: np.ndarray, y: np.ndarray, z: np.ndarray, half_width, geometry: PandaHandGeometry = PANDA_HAND,
                   padding: float = 0.0, approach_clearance: float = 0.0, closing_travel: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(fingers, palm) bool masks of grasp-frame coordinates x, y, z (any one shape) inside the finger
    boxes (pads and bases, either side) and the palm box of :func:`hand_boxes`; half_width: w/2,
    broadcastable to that shape; closing_travel: see :func:`_box_bounds`."""
    b = _box_bounds(half_width, geometry, padding, approach_clearance, closing_travel)
    ay = np.abs(y)

    def inside(box, yy):
        (x0, y0, z0), (x1, y1, z1) = box
        return (x >= x0) & (x <= x1) & (yy >= y0) & (yy <= y1) & (z >= z0) & (z <= z1)

    return inside(b["finger"], ay) | inside(b["base"], ay), inside(b["palm"], y)


def hand_min_height(T_base_grasp: np.ndarray, width, geometry: PandaHandGeometry = PANDA_HAND,
                    approach_clearance: float = 0.0) -> np.ndarray:
    """Lowest base-frame z of any hand-box corner: (G,) for T (G, 4, 4), width (G,) (or scalars).

    Per box, the lowest corner takes on each axis the bound whose product with the frame's z row is
    smaller; rounding is monotone, so this equals the minimum over the eight corners' z, summed in
    numpy ``einsum``'s order (x + z, then + y), with no (G, 40, 3) corner array."""
    T, w, single = _as_batch(T_base_grasp, width)
    r = T[:, 2, :3]
    zmin = np.full(len(T), np.inf)
    for lo, hi in hand_boxes(w, geometry, 0.0, approach_clearance).values():
        m = np.minimum(lo * r, hi * r)
        zmin = np.minimum(zmin, (m[:, 0] + m[:, 2]) + m[:, 1])
    zmin = zmin + T[:, 2, 3]
    return zmin[0] if single else zmin


def points_in_gripper(points: np.ndarray, T_base_grasp: np.ndarray, width,
                      geometry: PandaHandGeometry = PANDA_HAND, padding: float = 0.0,
                      approach_clearance: float = 0.0, closing_travel: float = 0.0) -> dict[str, np.ndarray]:
    """Which base-frame points (M, 3) fall inside the hand at pose(s) T_base_grasp.

    T_base_grasp: (4, 4) or (G, 4, 4); width: opening(s) (m), scalar or (G,).
    Returns boolean masks (M,) — or (G, M) for a batch — keyed "left_finger", "right_finger",
    "fingers", "palm", "collision" (fingers | palm; boxes inflated by ``padding``), "closing"
    (strictly between the finger pads, over the contact region: the expected object region, not a
    collision) and "between" (between the fingers over their whole length; "closing" when the whole
    finger touches).
    closing_travel: see :func:`_box_bounds`. Memory is G·M·3 floats; batch callers chunk G.
    """
    T, w, single = _as_batch(T_base_grasp, width)
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    R, t = T[:, :3, :3], T[:, :3, 3]
    local = np.matmul(P[None], R) - np.einsum("gk,gkj->gj", t, R)[:, None, :]  # (G, M, 3) = R^T (p - t)
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    g = geometry
    wg = w[:, None]
    fingers, palm = hand_collision(x, y, z, wg / 2, g, padding, approach_clearance, closing_travel)
    between = (np.abs(x) <= g.finger_width / 2) & (np.abs(y) < wg / 2) & (z >= -g.finger_length) & (z <= g.tip_extension)
    closing = between if g.contact_depth >= g.finger_length else between & (z >= -g.contact_depth)
    out = {"left_finger": fingers & (y <= 0), "right_finger": fingers & (y > 0), "fingers": fingers, "palm": palm,
           "collision": fingers | palm, "closing": closing, "between": between}
    if single:
        out = {k: v[0] for k, v in out.items()}
    return out
