"""The deep bin of the ``"bin"`` occlusion mode (:mod:`atap.sim.scenes`).

Four fixed boards stand around the target on its principal axes, a drawn margin beyond its footprint,
as tall as a storage bin. A camera outside sees the affordance only when it looks down the bin's
opening: the sight line must clear the rim, so only views of high elevation over the target expose it
(few of the planners' candidate views; hard v_aff, :mod:`atap.eval.view_space`), while the hand can
still come down into the bin from above (the solvability check executes that grasp). Margins are drawn
per axis: along the target's short axis the bin leaves room for the open hand (the Panda hand is
about 20 cm across its fingers' travel).
"""

from __future__ import annotations

import numpy as np

from atap.geometry.transforms import apply, make_T
from atap.sim.clutter import box_model


def target_frame(points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre (2,), axes (2, 2) (rows: long axis, short axis) and half-extents (2,) of the oriented
    bounding rectangle of footprint points (N, 2) along their principal axes."""
    c0 = points_xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((points_xy - c0).T))
    axes = vecs[:, ::-1].T                                  # largest variance first
    local = (points_xy - c0) @ axes.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    return c0 + ((lo + hi) / 2) @ axes, axes, (hi - lo) / 2


def bin_boards(centre: np.ndarray, axes: np.ndarray, inner_half: np.ndarray, height: float, thickness: float
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(extent (3,), pose (4, 4)) of the four boards of a closed rectangular bin with inner half-sizes
    ``inner_half`` (2,) along ``axes`` around ``centre`` (2,); the two boards across the long axis span
    the full outer width, so the corners close."""
    yaw = float(np.arctan2(axes[0, 1], axes[0, 0]))
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    a, b, t = float(inner_half[0]), float(inner_half[1]), float(thickness)
    out = []
    for sign in (-1.0, 1.0):
        out.append((np.array([t, 2 * (b + t), height]), make_T(R, np.r_[centre + sign * (a + t / 2) * axes[0], 0.0])))
        out.append((np.array([2 * a, t, height]), make_T(R, np.r_[centre + sign * (b + t / 2) * axes[1], 0.0])))
    return out


def place_bin(world, target_id: int, rng: np.random.Generator, placer, margin_long: tuple[float, float],
              margin_short: tuple[float, float], height: tuple[float, float], thickness: float) -> list[int] | None:
    """The bin's four boards around the target (margins and height drawn from the ranges, m), fixed to the
    table, or None when a board would leave the table or overlap what ``placer`` holds."""
    verts = apply(world.object_pose(target_id), world.model(target_id).mesh.vertices)[:, :2]
    centre, axes, half = target_frame(verts)
    inner = half + np.array([rng.uniform(*margin_long), rng.uniform(*margin_short)])
    h = float(rng.uniform(*height))
    grey = float(rng.uniform(0.35, 0.8))
    rgba = tuple(float(c) for c in np.r_[np.clip(grey + rng.uniform(-0.08, 0.08, 3), 0, 1), 1.0])
    boards = bin_boards(centre, axes, inner, h, thickness)
    outlines = [board_outline(ext, T) for ext, T in boards]
    if not all(placer.free(p, 0.005, margin=0.01) for pts in outlines for p in pts):
        return None
    ids = []
    for (ext, T), pts in zip(boards, outlines):
        placer.add_footprint(pts)
        ids.append(world.add_object(box_model("bin_wall", ext, rgba, category="box"), T, fixed=True))
    return ids


def board_outline(extent: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(K, 2) points over a board's footprint (every ~1 cm along its length) at pose T."""
    u = np.linspace(-extent[0] / 2, extent[0] / 2, max(2, int(extent[0] / 0.01) + 1))
    v = np.linspace(-extent[1] / 2, extent[1] / 2, max(2, int(extent[1] / 0.01) + 1))
    local = np.array([[x, y, 0.0] for x in u for y in v])
    return apply(T, local)[:, :2]
