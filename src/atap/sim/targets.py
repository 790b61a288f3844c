"""Target object generators with ground-truth affordance parts: mug (handle), knife (handle),
scissors (finger loops)."""

from __future__ import annotations

import numpy as np
import trimesh

from atap.sim.mesh_kernels import (CERAMIC, N_AFFORDANCE_POINTS, PLASTIC, STEEL, WOOD, circle, closed_curve_normals,
                                   convex_hull, finish, frustum, random_rgba, resample_open, revolve, ring_extrusion,
                                   ring_pieces, rounded_box, superellipse, tube_mesh, tube_pieces, tube_rings,
                                   wall_pieces)
from atap.sim.model import ObjectModel, Part


def make_mug(rng: np.random.Generator, n_points: int = N_AFFORDANCE_POINTS) -> ObjectModel:
    """Ceramic mug: open hollow cylinder with a bottom and a C-shaped handle at +x (affordance).

    Dimensions: outer radius 3.5-4.5 cm (diameter <= 7.5 cm, i.e. graspable across the body
    by the 8 cm Panda hand, in about a quarter of the draws; ``params["body_graspable"]``),
    height 8-11 cm, wall 4-6 mm, bottom 6-9 mm. Handle: rounded-rectangle (superellipse) loop
    in the xz plane, cross-section 1.0-1.3 cm (radial) x 1.1-1.4 cm (along y); the hole between
    the wall and the handle is 1.8-2.6 cm wide (x) and >= 3.2 cm tall (z), so a Panda finger
    (about 2 x 1 cm) passes through along y. ``params["handle_hole_center"]`` is its centre.
    """
    R, H = rng.uniform(0.035, 0.045), rng.uniform(0.08, 0.11)
    wall, bottom, chamfer = rng.uniform(0.004, 0.006), rng.uniform(0.006, 0.009), 0.002
    th, hw = rng.uniform(0.010, 0.013), rng.uniform(0.011, 0.014)
    gap_x = rng.uniform(0.018, 0.026)
    gap_z = rng.uniform(0.032, min(0.05, H - 0.02 - 2 * th))
    z_lo, z_hi = 0.012 + gap_z / 2 + th, H - 0.008 - gap_z / 2 - th
    zc = rng.uniform(z_lo, z_hi)
    squareness = rng.uniform(2.0, 3.0)

    profile = [[0, 0], [R - chamfer, 0], [R, chamfer], [R, H], [R - wall, H], [R - wall, bottom], [0, bottom]]
    body_visual = revolve(np.array(profile), sections=64)
    body_collision = [convex_hull(np.concatenate([circle(R - chamfer, 0.0, 32), circle(R, chamfer, 32),
                                            circle(R, bottom, 32)]))]
    body_collision += wall_pieces(R - wall, R, bottom * 0.5, H, n_seg=20)

    embed = 0.5 * wall
    x0, A, B = R - embed, gap_x + embed + th / 2, gap_z / 2 + th / 2
    t = np.linspace(-np.pi / 2, np.pi / 2, 400)
    c, s = np.cos(t), np.sin(t)
    dense = np.stack([x0 + A * np.abs(c) ** (2 / squareness), np.zeros_like(t),
                      zc + B * np.sign(s) * np.abs(s) ** (2 / squareness)], axis=1)
    y_axis = np.array([0.0, 1.0, 0.0])
    fine = resample_open(dense, 48)
    handle_visual = tube_mesh(tube_rings(fine, y_axis, th / 2, hw / 2, 20), fine)
    handle_collision = tube_pieces(tube_rings(resample_open(dense, 15), y_axis, th / 2, hw / 2, 12))

    parts = [Part("body", body_visual, body_collision, False),
             Part("handle", handle_visual, handle_collision, True)]
    params = dict(outer_radius=R, height=H, wall=wall, bottom=bottom, handle_thickness=th,
                  handle_width=hw, handle_gap_x=gap_x, handle_gap_z=gap_z, handle_center_z=zc,
                  handle_squareness=squareness, body_graspable=bool(2 * R <= 0.075))
    anchors = {"handle_hole_center": np.array([R + gap_x / 2, 0.0, zc])}
    return finish("mug", "mug", parts, rng, random_rgba(rng), {"body": CERAMIC, "handle": CERAMIC}, params,
                   n_points, anchors)


def make_knife(rng: np.random.Generator, n_points: int = N_AFFORDANCE_POINTS) -> ObjectModel:
    """Kitchen knife lying flat (z = blade's thin direction), handle at -x (affordance), blade at +x.

    Handle: rounded box 9-12 cm long, 1.8-2.5 cm wide (y), 1.2-2.0 cm thick (z). Blade: tapered
    convex wedge 10-16 cm long, 2-3 cm high (y), 2-3 mm thick at the spine, centred on the
    handle's mid-plane. The centre of mass lies over the handle, so the knife rests on the
    handle with the blade held 4-9 mm above the support. The origin is under the handle's centre.
    """
    Lh, Wh, Th = rng.uniform(0.09, 0.12), rng.uniform(0.018, 0.025), rng.uniform(0.012, 0.020)
    Lb, Hb, tb = rng.uniform(0.10, 0.16), rng.uniform(0.02, 0.03), rng.uniform(0.002, 0.003)
    belly = rng.uniform(1.5, 3.0)
    radius = min(0.4 * min(Wh, Th), 0.006)
    handle = rounded_box(np.array([Lh, Wh, Th]), radius, np.array([-Lh / 2, 0.0, Th / 2]))

    s = np.linspace(0.0, 1.0, 24)
    x = -0.003 + s * (Lb + 0.003)
    y_spine = Wh / 2 - 0.001
    y_edge = y_spine - Hb * (1.0 - s ** belly)
    half_spine = tb / 2 * (1.0 - 0.6 * s)
    edge_half = np.full_like(s, 0.0002)
    pts = [np.column_stack([x, np.full_like(s, y_spine), Th / 2 + sgn * half_spine]) for sgn in (-1, 1)]
    pts += [np.column_stack([x, y_edge, Th / 2 + sgn * edge_half]) for sgn in (-1, 1)]
    blade = convex_hull(np.concatenate(pts))

    parts = [Part("handle", handle, [handle.copy()], True), Part("blade", blade, [blade.copy()], False)]
    params = dict(handle_length=Lh, handle_width=Wh, handle_thickness=Th, blade_length=Lb,
                  blade_height=Hb, blade_thickness=tb, blade_belly=belly)
    rgba = random_rgba(rng, sat=(0.2, 0.8), val=(0.15, 0.6))
    return finish("knife", "knife", parts, rng, rgba, {"handle": WOOD, "blade": STEEL}, params, n_points)


def make_scissors(rng: np.random.Generator, n_points: int = N_AFFORDANCE_POINTS) -> ObjectModel:
    """Closed scissors lying flat: two finger loops at -x (affordance), blades toward +x.

    Loops: rounded-rectangle rings (superellipse exponent 4) with holes 3.5-3.8 cm (x) by
    2.4-2.6 cm (y) — large-loop (kitchen-shears) handles, big enough for the simulated Panda
    finger (about 2 cm across at the pad, 1.4-1.9 cm thick) to enter a loop when the hand opens
    2 cm wider than the ring (grasp execution) and close on its end; ring width 5-6 mm,
    thickness (z) 6-8 mm; outer size about 4.5-5 x 3.4-3.8 cm. Blades 7-10 cm, 1.5-2.5 mm thick each,
    stacked (lower blade on the table), shanks and a pivot screw join them to the loops.
    ``params["loop_centers"]`` (2, 3): centres of the left (+y) and right loop holes.
    """
    a_h, b_h = rng.uniform(0.0175, 0.019), rng.uniform(0.012, 0.013)
    rw, tz = rng.uniform(0.005, 0.006), rng.uniform(0.006, 0.008)
    gap, Ls = rng.uniform(0.001, 0.0025), rng.uniform(0.02, 0.035)
    Lb, Wb, tb = rng.uniform(0.07, 0.10), rng.uniform(0.012, 0.018), rng.uniform(0.0015, 0.0025)
    spine = rng.uniform(1.5, 2.5)

    inner = superellipse(a_h, b_h, 4.0, 96)
    outer = inner + rw * closed_curve_normals(inner)
    xl, yl = -(Ls + a_h + rw), b_h + rw + gap / 2
    parts = []
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        offset = np.array([xl, sgn * yl])
        ring = ring_extrusion(inner + offset, outer + offset, 0.0, tz)
        parts.append(Part(f"loop_{side}", ring, ring_pieces(inner + offset, outer + offset, 0.0, tz, 24), True))

    z_shank = min(tz, 2 * tb + 0.002)
    pieces = [_shank(np.array([xl + a_h + rw / 2, sgn * yl]), np.array([0.004, sgn * 0.002]),
                     0.7 * rw, 0.0, z_shank) for sgn in (1.0, -1.0)]
    pieces += [_scissor_blade(Lb, Wb, spine, sgn, z0, z0 + tb) for sgn, z0 in ((1.0, tb), (-1.0, 0.0))]
    pivot_r = rng.uniform(0.003, 0.004)
    pieces.append(frustum(pivot_r, 0.0, pivot_r, 2 * tb + 0.001, sections=24))
    parts.append(Part("blades", trimesh.util.concatenate(pieces), [p.copy() for p in pieces], False))

    params = dict(hole_length=2 * a_h, hole_width=2 * b_h, ring_width=rw, ring_thickness=tz,
                  loop_gap=gap, shank_length=Ls, blade_length=Lb, blade_width=Wb, blade_thickness=tb)
    densities = {"loop_left": PLASTIC, "loop_right": PLASTIC, "blades": STEEL}
    anchors = {"loop_centers": np.array([[xl, yl, tz / 2], [xl, -yl, tz / 2]])}
    return finish("scissors", "scissors", parts, rng, random_rgba(rng), densities, params, n_points, anchors)


def _shank(p0: np.ndarray, p1: np.ndarray, width: float, z0: float, z1: float) -> trimesh.Trimesh:
    """Convex bar of ``width`` from xy point p0 (2,) to p1 (2,), spanning heights z0..z1."""
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-d[1], d[0]]) * width / 2
    xy = np.stack([p0 + n, p0 - n, p1 + n, p1 - n])
    return convex_hull(np.concatenate([np.column_stack([xy, np.full(4, z)]) for z in (z0, z1)]))


def _scissor_blade(length: float, width: float, spine: float, side: float, z0: float, z1: float
                   ) -> trimesh.Trimesh:
    """Convex tapered blade from x = -6 mm to the tip at x = length; ``side`` +1 puts the curved
    spine at +y and the straight edge toward -y (mirrored for -1)."""
    s = np.linspace(0.0, 1.0, 20)
    x = -0.006 + s * (length + 0.006)
    y_spine = side * width / 2 * (1.0 - s ** spine)
    y_edge = -side * width / 2 * (1.0 - s) + side * 0.0005
    xy = np.concatenate([np.column_stack([x, y_spine]), np.column_stack([x, y_edge])])
    return convex_hull(np.concatenate([np.column_stack([xy, np.full(len(xy), z)]) for z in (z0, z1)]))
