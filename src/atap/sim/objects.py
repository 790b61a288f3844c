"""Procedural household objects with part labels and ground-truth affordance (object frame).

Every generator takes a ``numpy.random.Generator`` and returns an :class:`ObjectModel` whose
object frame has z up and its origin at the centre of the bottom footprint (the xy bounding
box of the vertices within 1 mm of the lowest point, z = 0, when the object rests upright:
the mug's body axis, the knife's handle). Units are metres and kilograms.

Collision geometry is always a list of convex pieces per part (never one hull over a loop):
walls and rings are chains of convex sectors, handles chains of convex tube segments.
Masses come from part volumes times a material density.

Targets: ``make_mug`` (affordance: handle), ``make_knife`` (handle), ``make_scissors``
(finger loops). Clutter: ``make_box``, ``make_can``, ``make_bottle``, ``make_bowl``,
``make_plate`` and a few pybullet_data meshes via :func:`load_pybullet_data_object`.
Registries by string id: TARGET_GENERATORS, CLUTTER_GENERATORS, PYBULLET_DATA_OBJECTS;
``make_target(category, rng)`` and ``make_clutter(rng, kind=None)`` dispatch on them.
"""

from __future__ import annotations

import colorsys
import contextlib
import functools
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pybullet
import pybullet_data
import trimesh

from atap.errors import ObjectSpecError
from atap.sim.model import ObjectModel, Part

N_AFFORDANCE_POINTS = 1500     #: GT affordance points sampled per target model (before trimming)
SAMPLE_MAX_EDGE = 0.003        #: faces are subdivided to this edge length (m) before sampling
INSIDE_MARGIN = 0.0005         #: affordance samples deeper than this inside another part are dropped

# Material densities (kg / m^3).
CERAMIC, STEEL, PLASTIC, WOOD = 2300.0, 7800.0, 1100.0, 800.0


# ============================================================================ mesh kernels
def _oriented(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Flip the winding of a closed mesh whose signed volume is negative (outward normals)."""
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
    return mesh


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull mesh of (N, 3) points."""
    return trimesh.convex.convex_hull(np.asarray(points, float).reshape(-1, 3))


def _circle(r: float, z: float, n: int, theta0: float = 0.0, theta1: float = 2 * np.pi,
            endpoint: bool = False) -> np.ndarray:
    """(n, 3) points on the horizontal circle (or arc theta0..theta1) of radius r at height z."""
    t = np.linspace(theta0, theta1, n, endpoint=endpoint)
    return np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)


def _revolve(profile_rz: np.ndarray, sections: int = 64) -> trimesh.Trimesh:
    """Closed solid of revolution about z from a (N, 2) (r, z) profile starting and ending at r = 0."""
    return _oriented(trimesh.creation.revolve(np.asarray(profile_rz, float), sections=sections))


def _frustum(r0: float, z0: float, r1: float, z1: float, sections: int = 32) -> trimesh.Trimesh:
    """Convex frustum (hull of two horizontal circles)."""
    return _hull(np.concatenate([_circle(r0, z0, sections), _circle(r1, z1, sections)]))


def _chord_radius(r: float, theta0: float, theta1: float) -> float:
    """Radius for the end points of a chord over theta0..theta1 that straddles the circle of
    radius r: the chord's ends lie outside and its middle inside r by the same small amount
    e = r (1 - cos a) / (1 + cos a), a = half the angle (half a plain chord's sagitta)."""
    c = np.cos(0.5 * (theta1 - theta0))
    return r + r * (1.0 - c) / (1.0 + c)


def _sector_hull(r_in: float, r_out: float, theta0: float, theta1: float, z0: float, z1: float,
                 n_arc: int = 3) -> trimesh.Trimesh:
    """Convex piece of a thick cylindrical wall between angles theta0..theta1 and heights z0..z1.

    The outer arc is sampled with ``n_arc`` points; the inner side is one chord that straddles
    the inner circle (see :func:`_chord_radius`), so the piece neither fills the cavity nor
    leaves a seam by more than a fraction of a millimetre for 20 sectors of a mug.
    """
    rho = _chord_radius(r_in, theta0, theta1)
    pts = [_circle(r_out, z, n_arc, theta0, theta1, endpoint=True) for z in (z0, z1)]
    pts += [_circle(rho, z, 2, theta0, theta1, endpoint=True) for z in (z0, z1)]
    return _hull(np.concatenate(pts))


def _wall_pieces(r_in: float, r_out: float, z0: float, z1: float, n_seg: int) -> list[trimesh.Trimesh]:
    """Ring of ``n_seg`` convex sectors approximating a cylindrical wall (hollow inside)."""
    edges = np.linspace(0.0, 2 * np.pi, n_seg + 1)
    return [_sector_hull(r_in, r_out, a, b, z0, z1) for a, b in zip(edges[:-1], edges[1:])]


def _closed_curve_normals(curve: np.ndarray) -> np.ndarray:
    """(K, 2) outward unit normals of a closed counter-clockwise (K, 2) polyline."""
    tangent = np.roll(curve, -1, axis=0) - np.roll(curve, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def _superellipse(a: float, b: float, n_exp: float, k: int) -> np.ndarray:
    """(k, 2) counter-clockwise points of |x/a|^n + |y/b|^n = 1, evenly spaced in arc length."""
    t = np.linspace(0.0, 2 * np.pi, 16 * k, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    dense = np.stack([a * np.sign(c) * np.abs(c) ** (2 / n_exp), b * np.sign(s) * np.abs(s) ** (2 / n_exp)], 1)
    return _resample_closed(dense, k)


def _resample_closed(curve: np.ndarray, k: int) -> np.ndarray:
    """(k, D) points evenly spaced in arc length along a closed (N, D) polyline."""
    loop = np.concatenate([curve, curve[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(loop, axis=0), axis=1))])
    q = np.linspace(0.0, s[-1], k, endpoint=False)
    return np.stack([np.interp(q, s, loop[:, d]) for d in range(curve.shape[1])], axis=1)


def _resample_open(curve: np.ndarray, k: int) -> np.ndarray:
    """(k, D) points evenly spaced in arc length along an open (N, D) polyline (ends kept)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    q = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(q, s, curve[:, d]) for d in range(curve.shape[1])], axis=1)


def _ring_extrusion(inner: np.ndarray, outer: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
    """Closed flat ring between matching (K, 2) inner and outer closed curves, extruded z0..z1."""
    k = len(inner)
    verts = np.concatenate([np.column_stack([c, np.full(k, z)]) for c in (inner, outer) for z in (z0, z1)])
    i = np.arange(k)
    j = (i + 1) % k
    ib, it, ob, ot = 0, k, 2 * k, 3 * k   # offsets: inner bottom / top, outer bottom / top

    def quads(a0, a1, b0, b1):
        return np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1)])

    faces = np.concatenate([
        quads(ob + i, ob + j, ot + i, ot + j),     # outer side
        quads(it + i, it + j, ib + i, ib + j),     # inner side
        quads(ot + i, ot + j, it + i, it + j),     # top
        quads(ib + i, ib + j, ob + i, ob + j),     # bottom
    ])
    return _oriented(trimesh.Trimesh(verts, faces, process=True))


def _ring_pieces(inner: np.ndarray, outer: np.ndarray, z0: float, z1: float, n_seg: int
                 ) -> list[trimesh.Trimesh]:
    """Chain of ``n_seg`` convex pieces along a flat ring given by (K, 2) inner/outer curves."""
    k = len(inner)
    bounds = np.linspace(0, k, n_seg + 1).round().astype(int)
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        idx = np.arange(a, b + 1) % k
        ends = idx[[0, -1]]
        pts2 = np.concatenate([outer[idx], inner[ends]])
        pieces.append(_hull(np.concatenate([np.column_stack([pts2, np.full(len(pts2), z)])
                                            for z in (z0, z1)])))
    return pieces


def _tube_rings(centerline: np.ndarray, binormal: np.ndarray, half_n: float, half_b: float,
                n_ring: int) -> np.ndarray:
    """(K, n_ring, 3) elliptical cross-sections along a planar (K, 3) centreline.

    binormal: (3,) unit normal of the curve's plane; half_n / half_b: semi-axes in the plane
    (perpendicular to the tangent) and along the binormal.
    """
    tangent = np.gradient(centerline, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.cross(tangent, binormal)
    phi = np.linspace(0.0, 2 * np.pi, n_ring, endpoint=False)
    return (centerline[:, None, :] + half_n * np.cos(phi)[None, :, None] * normal[:, None, :]
            + half_b * np.sin(phi)[None, :, None] * np.asarray(binormal, float)[None, None, :])


def _tube_mesh(rings: np.ndarray, centerline: np.ndarray) -> trimesh.Trimesh:
    """Closed tube through (K, R, 3) rings, capped at both ends with fans around the centreline."""
    k, r, _ = rings.shape
    verts = np.concatenate([rings.reshape(-1, 3), centerline[[0, -1]]])
    a = np.arange(k - 1)[:, None] * r + np.arange(r)[None, :]
    b = np.arange(k - 1)[:, None] * r + (np.arange(r)[None, :] + 1) % r
    side = np.concatenate([np.stack([a, b, a + r], -1).reshape(-1, 3),
                           np.stack([b, b + r, a + r], -1).reshape(-1, 3)])
    ring = np.arange(r)
    c0, c1 = k * r, k * r + 1
    cap0 = np.stack([np.full(r, c0), (ring + 1) % r, ring], 1)
    cap1 = np.stack([np.full(r, c1), (k - 1) * r + ring, (k - 1) * r + (ring + 1) % r], 1)
    return _oriented(trimesh.Trimesh(verts, np.concatenate([side, cap0, cap1]), process=True))


def _tube_pieces(rings: np.ndarray) -> list[trimesh.Trimesh]:
    """Chain of convex pieces: the hull of each pair of consecutive (R, 3) rings of (K, R, 3)."""
    return [_hull(np.concatenate([rings[i], rings[i + 1]])) for i in range(len(rings) - 1)]


def _rounded_box(extents: np.ndarray, radius: float, center: np.ndarray) -> trimesh.Trimesh:
    """Convex box with rounded edges (hull of 8 corner spheres) of full ``extents`` (3,)."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=radius).vertices
    half = np.asarray(extents, float) / 2 - radius
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    return _hull((corners[:, None, :] + sphere[None]).reshape(-1, 3) + np.asarray(center, float))


def _box(extents, center) -> trimesh.Trimesh:
    """Axis-aligned box mesh with full ``extents`` (3,) centred at ``center`` (3,)."""
    box = trimesh.creation.box(extents=np.asarray(extents, float))
    box.apply_translation(np.asarray(center, float))
    return box


def footprint_center(vertices: np.ndarray, tol: float = 0.001) -> np.ndarray:
    """(3,) centre of the bottom footprint: xy bounding-box centre of the (V, 3) vertices within
    ``tol`` of the lowest z, at that lowest z."""
    v = np.asarray(vertices, float)
    z0 = v[:, 2].min()
    low = v[v[:, 2] <= z0 + tol, :2]
    return np.array([(low[:, 0].min() + low[:, 0].max()) / 2, (low[:, 1].min() + low[:, 1].max()) / 2, z0])


def _recentre(parts: list[Part]) -> np.ndarray:
    """Translate parts in place so the bottom footprint's centre is the origin; returns the (3,) shift."""
    shift = -footprint_center(np.concatenate([p.visual.vertices for p in parts]))
    for part in parts:
        part.visual.apply_translation(shift)
        for piece in part.collision:
            piece.apply_translation(shift)
    return shift


def _rgba(rng: np.random.Generator, sat=(0.35, 0.85), val=(0.45, 0.95)) -> tuple[float, float, float, float]:
    """Random saturated colour (r, g, b, 1)."""
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sat), rng.uniform(*val))
    return (float(r), float(g), float(b), 1.0)


# ============================================================================ sampling
def sample_surface(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniformly distributed over the surface of ``mesh``.

    Faces are first subdivided to edges <= SAMPLE_MAX_EDGE and points are assigned to faces by
    systematic (stratified) sampling of the cumulative area, so the set covers the surface
    evenly (no holes larger than a few millimetres) while staying uniform in expectation.
    """
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=SAMPLE_MAX_EDGE, max_iter=12)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    cum = np.cumsum(area)
    if n <= 0 or cum[-1] <= 0:
        return np.zeros((0, 3))
    face = np.searchsorted(cum, (np.arange(n) + rng.random()) * (cum[-1] / n), side="right")
    face = np.minimum(face, len(area) - 1)
    u, w = rng.random((2, n))
    flip = u + w > 1.0
    u[flip], w[flip] = 1.0 - u[flip], 1.0 - w[flip]
    t = tri[face]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + w[:, None] * (t[:, 2] - t[:, 0])


def inside_convex(points: np.ndarray, pieces: list[trimesh.Trimesh], margin: float = 0.0) -> np.ndarray:
    """(N,) bool: point lies deeper than ``margin`` inside at least one convex piece."""
    points = np.asarray(points, float).reshape(-1, 3)
    inside = np.zeros(len(points), bool)
    for piece in pieces:
        normals = piece.face_normals                      # (F, 3), outward
        offsets = np.einsum("ij,ij->i", normals, piece.triangles[:, 0])
        signed = points @ normals.T - offsets             # (N, F) > 0 outside a face plane
        inside |= np.all(signed < -margin, axis=1)
    return inside


def affordance_points(parts: list[Part], rng: np.random.Generator, n: int = N_AFFORDANCE_POINTS) -> np.ndarray:
    """(M, 3) GT affordance points: ``n`` samples on the affordance parts' surfaces, minus those
    buried inside other parts' collision pieces (e.g. where a handle enters the mug wall)."""
    aff = [p.visual for p in parts if p.is_affordance]
    if not aff:
        return np.zeros((0, 3))
    pts = sample_surface(trimesh.util.concatenate(aff), n, rng)
    others = [c for p in parts if not p.is_affordance for c in p.collision]
    return pts[~inside_convex(pts, others, INSIDE_MARGIN)]


def _mass(parts: list[Part], densities: dict[str, float]) -> float:
    """Total mass (kg) from each part's closed visual volume times its density."""
    return float(sum(abs(p.visual.volume) * densities[p.name] for p in parts))


def _finish(name: str, category: str, parts: list[Part], rng: np.random.Generator, rgba, densities,
            params: dict, n_points: int = N_AFFORDANCE_POINTS, anchors: dict | None = None) -> ObjectModel:
    """Recentre, weigh and sample the affordance of a generated object.

    anchors: name -> (..., 3) points in the construction frame, stored in params after the shift
    to the object frame.
    """
    shift = _recentre(parts)
    mass = _mass(parts, densities)
    pts = affordance_points(parts, rng, n_points)
    extents = trimesh.util.concatenate([p.visual for p in parts]).extents
    moved = {k: np.asarray(v, float) + shift for k, v in (anchors or {}).items()}
    params = {"generator": name, **{k: _jsonable(v) for k, v in {**params, **moved}.items()},
              "extents": _jsonable(extents), "mass": mass}
    return ObjectModel(name=name, category=category, parts=parts, rgba=rgba, mass=mass,
                       affordance_points=pts, params=params)


def _jsonable(v):
    """Floats / lists of floats for params (numpy scalars and arrays converted)."""
    if isinstance(v, np.ndarray):
        return np.asarray(v, float).tolist()
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    return v


# ============================================================================ targets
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
    body_visual = _revolve(np.array(profile), sections=64)
    body_collision = [_hull(np.concatenate([_circle(R - chamfer, 0.0, 32), _circle(R, chamfer, 32),
                                            _circle(R, bottom, 32)]))]
    body_collision += _wall_pieces(R - wall, R, bottom * 0.5, H, n_seg=20)

    embed = 0.5 * wall
    x0, A, B = R - embed, gap_x + embed + th / 2, gap_z / 2 + th / 2
    t = np.linspace(-np.pi / 2, np.pi / 2, 400)
    c, s = np.cos(t), np.sin(t)
    dense = np.stack([x0 + A * np.abs(c) ** (2 / squareness), np.zeros_like(t),
                      zc + B * np.sign(s) * np.abs(s) ** (2 / squareness)], axis=1)
    y_axis = np.array([0.0, 1.0, 0.0])
    fine = _resample_open(dense, 48)
    handle_visual = _tube_mesh(_tube_rings(fine, y_axis, th / 2, hw / 2, 20), fine)
    handle_collision = _tube_pieces(_tube_rings(_resample_open(dense, 15), y_axis, th / 2, hw / 2, 12))

    parts = [Part("body", body_visual, body_collision, False),
             Part("handle", handle_visual, handle_collision, True)]
    params = dict(outer_radius=R, height=H, wall=wall, bottom=bottom, handle_thickness=th,
                  handle_width=hw, handle_gap_x=gap_x, handle_gap_z=gap_z, handle_center_z=zc,
                  handle_squareness=squareness, body_graspable=bool(2 * R <= 0.075))
    anchors = {"handle_hole_center": np.array([R + gap_x / 2, 0.0, zc])}
    return _finish("mug", "mug", parts, rng, _rgba(rng), {"body": CERAMIC, "handle": CERAMIC}, params,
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
    handle = _rounded_box(np.array([Lh, Wh, Th]), radius, np.array([-Lh / 2, 0.0, Th / 2]))

    s = np.linspace(0.0, 1.0, 24)
    x = -0.003 + s * (Lb + 0.003)
    y_spine = Wh / 2 - 0.001
    y_edge = y_spine - Hb * (1.0 - s ** belly)
    half_spine = tb / 2 * (1.0 - 0.6 * s)
    edge_half = np.full_like(s, 0.0002)
    pts = [np.column_stack([x, np.full_like(s, y_spine), Th / 2 + sgn * half_spine]) for sgn in (-1, 1)]
    pts += [np.column_stack([x, y_edge, Th / 2 + sgn * edge_half]) for sgn in (-1, 1)]
    blade = _hull(np.concatenate(pts))

    parts = [Part("handle", handle, [handle.copy()], True), Part("blade", blade, [blade.copy()], False)]
    params = dict(handle_length=Lh, handle_width=Wh, handle_thickness=Th, blade_length=Lb,
                  blade_height=Hb, blade_thickness=tb, blade_belly=belly)
    rgba = _rgba(rng, sat=(0.2, 0.8), val=(0.15, 0.6))
    return _finish("knife", "knife", parts, rng, rgba, {"handle": WOOD, "blade": STEEL}, params, n_points)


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

    inner = _superellipse(a_h, b_h, 4.0, 96)
    outer = inner + rw * _closed_curve_normals(inner)
    xl, yl = -(Ls + a_h + rw), b_h + rw + gap / 2
    parts = []
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        offset = np.array([xl, sgn * yl])
        ring = _ring_extrusion(inner + offset, outer + offset, 0.0, tz)
        parts.append(Part(f"loop_{side}", ring, _ring_pieces(inner + offset, outer + offset, 0.0, tz, 24), True))

    z_shank = min(tz, 2 * tb + 0.002)
    pieces = [_shank(np.array([xl + a_h + rw / 2, sgn * yl]), np.array([0.004, sgn * 0.002]),
                     0.7 * rw, 0.0, z_shank) for sgn in (1.0, -1.0)]
    pieces += [_scissor_blade(Lb, Wb, spine, sgn, z0, z0 + tb) for sgn, z0 in ((1.0, tb), (-1.0, 0.0))]
    pivot_r = rng.uniform(0.003, 0.004)
    pieces.append(_frustum(pivot_r, 0.0, pivot_r, 2 * tb + 0.001, sections=24))
    parts.append(Part("blades", trimesh.util.concatenate(pieces), [p.copy() for p in pieces], False))

    params = dict(hole_length=2 * a_h, hole_width=2 * b_h, ring_width=rw, ring_thickness=tz,
                  loop_gap=gap, shank_length=Ls, blade_length=Lb, blade_width=Wb, blade_thickness=tb)
    densities = {"loop_left": PLASTIC, "loop_right": PLASTIC, "blades": STEEL}
    anchors = {"loop_centers": np.array([[xl, yl, tz / 2], [xl, -yl, tz / 2]])}
    return _finish("scissors", "scissors", parts, rng, _rgba(rng), densities, params, n_points, anchors)


def _shank(p0: np.ndarray, p1: np.ndarray, width: float, z0: float, z1: float) -> trimesh.Trimesh:
    """Convex bar of ``width`` from xy point p0 (2,) to p1 (2,), spanning heights z0..z1."""
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-d[1], d[0]]) * width / 2
    xy = np.stack([p0 + n, p0 - n, p1 + n, p1 - n])
    return _hull(np.concatenate([np.column_stack([xy, np.full(4, z)]) for z in (z0, z1)]))


def _scissor_blade(length: float, width: float, spine: float, side: float, z0: float, z1: float
                   ) -> trimesh.Trimesh:
    """Convex tapered blade from x = -6 mm to the tip at x = length; ``side`` +1 puts the curved
    spine at +y and the straight edge toward -y (mirrored for -1)."""
    s = np.linspace(0.0, 1.0, 20)
    x = -0.006 + s * (length + 0.006)
    y_spine = side * width / 2 * (1.0 - s ** spine)
    y_edge = -side * width / 2 * (1.0 - s) + side * 0.0005
    xy = np.concatenate([np.column_stack([x, y_spine]), np.column_stack([x, y_edge])])
    return _hull(np.concatenate([np.column_stack([xy, np.full(len(xy), z)]) for z in (z0, z1)]))


# ============================================================================ clutter
def make_box(rng: np.random.Generator) -> ObjectModel:
    """Cardboard/packaging box: 4-10 cm x 4-10 cm footprint, 3-12 cm tall."""
    ext = np.array([rng.uniform(0.04, 0.10), rng.uniform(0.04, 0.10), rng.uniform(0.03, 0.12)])
    box = _box(ext, [0.0, 0.0, ext[2] / 2])
    parts = [Part("body", box, [box.copy()], False)]
    return _finish("box", "box", parts, rng, _rgba(rng), {"body": rng.uniform(150.0, 600.0)}, {"size": ext})


def make_can(rng: np.random.Generator) -> ObjectModel:
    """Closed cylindrical can: radius 2.5-4 cm, height 6-14 cm."""
    r, h = rng.uniform(0.025, 0.04), rng.uniform(0.06, 0.14)
    can = _frustum(r, 0.0, r, h, sections=40)
    parts = [Part("body", can, [can.copy()], False)]
    return _finish("can", "can", parts, rng, _rgba(rng), {"body": rng.uniform(700.0, 1000.0)},
                   {"radius": r, "height": h})


def make_bottle(rng: np.random.Generator) -> ObjectModel:
    """Bottle: body radius 2.5-4 cm, rounded shoulder, neck radius 1-1.4 cm, cap; 15-24 cm tall."""
    R, H = rng.uniform(0.025, 0.04), rng.uniform(0.15, 0.24)
    rn, neck_len, cap_len = rng.uniform(0.010, 0.014), rng.uniform(0.02, 0.035), rng.uniform(0.012, 0.02)
    h_shoulder = rng.uniform(0.25, 0.4) * (H - neck_len - cap_len)
    h_body = H - neck_len - cap_len - h_shoulder
    u = np.linspace(0.0, 1.0, 8)
    shoulder = np.column_stack([rn + (R - rn) * np.sqrt(1.0 - u ** 2), h_body + u * h_shoulder])
    z_neck, rc = h_body + h_shoulder, rn + 0.0015
    profile = np.concatenate([[[0, 0], [R - 0.003, 0], [R, 0.003]], shoulder,
                              [[rn, z_neck + neck_len], [rc, z_neck + neck_len], [rc, H], [0, H]]])
    visual = _revolve(profile, sections=40)
    body_pts = [_circle(R - 0.003, 0.0, 32), _circle(R, 0.003, 32)]
    body_pts += [_circle(r, z, 32) for r, z in shoulder]
    collision = [_hull(np.concatenate(body_pts)),
                 _frustum(rn, z_neck - 0.002, rn, z_neck + neck_len, 24),
                 _frustum(rc, z_neck + neck_len, rc, H, 24)]
    parts = [Part("body", visual, collision, False)]
    params = {"body_radius": R, "height": H, "neck_radius": rn, "shoulder_height": h_shoulder}
    return _finish("bottle", "bottle", parts, rng, _rgba(rng, val=(0.3, 0.9)),
                   {"body": rng.uniform(300.0, 800.0)}, params)


def make_bowl(rng: np.random.Generator) -> ObjectModel:
    """Hollow ceramic bowl: rim radius 6-8.5 cm, height 4.5-7.5 cm, wall 4-6 mm.

    Collision: a foot disc plus 6 bands x 16 convex wall sectors (the inside stays empty).
    """
    R, H = rng.uniform(0.06, 0.085), rng.uniform(0.045, 0.075)
    rf, wall, bottom = rng.uniform(0.35, 0.5) * R, rng.uniform(0.004, 0.006), rng.uniform(0.005, 0.008)

    def r_out(z):
        return rf + (R - rf) * np.sqrt(np.clip(z / H, 0.0, 1.0))

    levels = bottom + (H - bottom) * np.linspace(0.0, 1.0, 13) ** 2   # denser where the wall curves
    profile = np.concatenate([[[0.0, 0.0], [rf, 0.0]], np.column_stack([r_out(levels), levels]),
                              np.column_stack([r_out(levels[::-1]) - wall, levels[::-1]]), [[0.0, bottom]]])
    visual = _revolve(profile, sections=64)
    collision = [_hull(np.concatenate([_circle(rf, 0.0, 32), _circle(r_out(bottom), bottom, 32)]))]
    edges = np.linspace(0.0, 2 * np.pi, 17)
    for band in np.array_split(np.arange(len(levels)), 6):   # short bands: inner chords bulge < 0.5 mm
        zz = levels[band[0]:band[-1] + 2]          # bands share their boundary level
        for a, b in zip(edges[:-1], edges[1:]):
            pts = [_circle(r_out(z), z, 3, a, b, endpoint=True) for z in zz]
            pts += [_circle(_chord_radius(r_out(z) - wall, a, b), z, 2, a, b, endpoint=True) for z in zz[[0, -1]]]
            collision.append(_hull(np.concatenate(pts)))
    parts = [Part("body", visual, collision, False)]
    return _finish("bowl", "bowl", parts, rng, _rgba(rng), {"body": CERAMIC},
                   {"rim_radius": R, "height": H, "foot_radius": rf, "wall": wall})


def make_plate(rng: np.random.Generator) -> ObjectModel:
    """Plate: radius 7.5-10 cm, height 1.5-2.5 cm, flat centre and a sloped rim (16 convex sectors)."""
    R, h = rng.uniform(0.075, 0.10), rng.uniform(0.015, 0.025)
    rc, t = rng.uniform(0.55, 0.7) * R, rng.uniform(0.004, 0.006)
    profile = np.array([[0, 0], [rc, 0], [R, h - t], [R, h], [rc - 0.5 * t, t], [0, t]])
    visual = _revolve(profile, sections=64)
    collision = [_frustum(rc, 0.0, rc, t, 40)]
    edges = np.linspace(0.0, 2 * np.pi, 17)
    for a, b in zip(edges[:-1], edges[1:]):
        pts = [_circle(rc, 0.0, 2, a, b, True), _circle(rc - 0.5 * t, t, 2, a, b, True),
               _circle(R, h - t, 3, a, b, True), _circle(R, h, 3, a, b, True)]
        collision.append(_hull(np.concatenate(pts)))
    parts = [Part("body", visual, collision, False)]
    return _finish("plate", "plate", parts, rng, _rgba(rng), {"body": CERAMIC},
                   {"radius": R, "height": h, "center_radius": rc, "thickness": t})


# ============================================================================ pybullet_data meshes
@dataclass(frozen=True)
class _PbdSpec:
    """A mesh shipped with pybullet_data: file paths (relative), scale, rotation to z up, look."""

    visual: str
    collision: str | None       #: convex-decomposition OBJ (one hull per connected piece) or None: V-HACD
    scale: float
    rx: float                   #: rotation about x (rad) that brings the model's up axis to +z
    rgba: tuple[float, float, float, float]
    mass: float


PYBULLET_DATA_OBJECTS: dict[str, _PbdSpec] = {
    "duck": _PbdSpec("duck.obj", "duck_vhacd.obj", 0.05, np.pi / 2, (1.0, 0.85, 0.3, 1.0), 0.1),
    "teddy": _PbdSpec("teddy2_VHACD_CHs.obj", "teddy2_VHACD_CHs.obj", 0.1, np.pi / 2, (0.75, 0.5, 0.3, 1.0), 0.1),
    "lego": _PbdSpec("lego/lego.obj", "lego/lego_vhacd.obj", 0.1, np.pi / 2, (0.85, 0.1, 0.1, 1.0), 0.02),
    "torus": _PbdSpec("torus/torus_textured.obj", None, 0.05, np.pi / 2, (0.3, 0.6, 0.9, 1.0), 0.08),
    "bunny": _PbdSpec("bunny.obj", None, 0.05, np.pi / 2, (0.85, 0.8, 0.75, 1.0), 0.15),
}  #: name -> spec; sizes: duck 8 cm, teddy 9 cm, lego 3 cm brick, torus 7.5 cm ring, bunny 10 cm


def load_pybullet_data_object(name: str, scale: float = 1.0,
                              rgba: tuple[float, float, float, float] | None = None) -> ObjectModel:
    """One of :data:`PYBULLET_DATA_OBJECTS` as an ObjectModel (category "toy", no affordance).

    Uses the shipped convex decomposition where present, else PyBullet's V-HACD (computed once
    per process and memoised). ``scale`` multiplies the built-in size; mass scales with volume.
    """
    if name not in PYBULLET_DATA_OBJECTS:
        raise ObjectSpecError(f"unknown pybullet_data object {name!r}; known: {sorted(PYBULLET_DATA_OBJECTS)}")
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectSpecError(f"scale must be a positive number, got {scale!r}")
    spec = PYBULLET_DATA_OBJECTS[name]
    visual, pieces = _pbd_meshes(name)
    visual, pieces = visual.copy(), [p.copy() for p in pieces]
    for m in (visual, *pieces):
        m.apply_scale(scale)
    parts = [Part("body", visual, pieces, False)]
    _recentre(parts)
    return ObjectModel(name=name, category="toy", parts=parts, rgba=rgba or spec.rgba,
                       mass=spec.mass * scale ** 3, affordance_points=np.zeros((0, 3)),
                       params={"generator": "pybullet_data", "file": spec.visual, "scale": float(scale),
                               "extents": _jsonable(visual.extents), "mass": spec.mass * scale ** 3})


@functools.lru_cache(maxsize=None)
def _pbd_meshes(name: str) -> tuple[trimesh.Trimesh, tuple[trimesh.Trimesh, ...]]:
    """(visual, convex pieces) of a pybullet_data object, z up, at the spec's scale (memoised; copy before use)."""
    spec = PYBULLET_DATA_OBJECTS[name]
    root = Path(pybullet_data.getDataPath())
    T = trimesh.transformations.rotation_matrix(spec.rx, [1, 0, 0]) @ np.diag([spec.scale] * 3 + [1.0])
    visual = load_mesh(root / spec.visual)
    if spec.collision is not None:
        pieces = pieces_from_obj(root / spec.collision)
    else:
        pieces = convex_decomposition(visual)
    for m in (visual, *pieces):
        m.apply_transform(T)
    return visual, tuple(pieces)


# ============================================================================ mesh IO / decomposition
def load_mesh(path: str | os.PathLike) -> trimesh.Trimesh:
    """Load an OBJ/STL/PLY file as one triangle mesh (scenes are concatenated).

    Raises ObjectSpecError when the file cannot be parsed or holds no triangles.
    """
    path = Path(path)
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise ObjectSpecError(f"cannot read mesh {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ObjectSpecError(f"mesh {path} contains no triangles (expected an OBJ/STL/PLY surface)")
    mesh = trimesh.Trimesh(loaded.vertices, loaded.faces, process=True)
    if not np.all(np.isfinite(mesh.vertices)):
        raise ObjectSpecError(f"mesh {path} has non-finite vertex coordinates")
    return mesh


def pieces_from_obj(path: str | os.PathLike) -> list[trimesh.Trimesh]:
    """Convex pieces of a decomposition OBJ (one convex hull per connected vertex group)."""
    try:
        raw = trimesh.load(Path(path), force="mesh", process=False)
    except Exception as exc:
        raise ObjectSpecError(f"cannot read collision mesh {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise ObjectSpecError(f"collision mesh {path} contains no triangles")
    return _hulls_of_components(raw)


def _hulls_of_components(raw: trimesh.Trimesh, min_volume: float = 1e-12) -> list[trimesh.Trimesh]:
    """Convex hull of every face-connected component of ``raw`` (degenerate ones dropped)."""
    hulls = []
    for comp in raw.split(only_watertight=False):
        if len(np.unique(comp.vertices, axis=0)) < 4:
            continue
        try:
            hull = _hull(comp.vertices)
        except Exception:  # qhull fails on flat components
            continue
        if hull.volume > min_volume:
            hulls.append(hull)
    return hulls


def convex_decomposition(mesh: trimesh.Trimesh, resolution: int = 100_000, concavity: float = 0.0025
                         ) -> list[trimesh.Trimesh]:
    """Approximate convex decomposition of ``mesh`` with PyBullet's V-HACD (offline, no server).

    A mesh that is already (nearly) convex, volume >= 98 % of its hull's, returns its hull.
    trimesh's own ``convex_decomposition`` needs the optional ``vhacdx``/``coacd`` packages,
    which are not a dependency; V-HACD ships inside pybullet. V-HACD's console output is
    silenced. Raises ObjectSpecError when no convex piece comes out (give a ``collision_mesh``).
    """
    hull = mesh.convex_hull
    if mesh.is_watertight and abs(mesh.volume) >= 0.98 * hull.volume:
        return [hull]
    with tempfile.TemporaryDirectory(prefix="atap_vhacd_") as tmp:
        src, dst, log = (os.path.join(tmp, f) for f in ("in.obj", "out.obj", "log.txt"))
        mesh.export(src, file_type="obj")
        with _quiet_stdout():
            pybullet.vhacd(src, dst, log, resolution=int(resolution), concavity=float(concavity))
        pieces = pieces_from_obj(dst) if os.path.exists(dst) and os.path.getsize(dst) > 0 else []
    if not pieces:
        raise ObjectSpecError("V-HACD produced no convex pieces for the mesh; provide a decomposition "
                              "OBJ (one convex object per piece) as 'collision_mesh'")
    return pieces


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD prints its progress with printf) within the block."""
    try:
        fd = 1
        saved = os.dup(fd)
    except OSError:  # no usable stdout: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


# ============================================================================ registries
TARGET_GENERATORS: dict[str, Callable[..., ObjectModel]] = {
    "mug": make_mug, "knife": make_knife, "scissors": make_scissors,
}  #: target category -> generator(rng)
CLUTTER_GENERATORS: dict[str, Callable[[np.random.Generator], ObjectModel]] = {
    "box": make_box, "can": make_can, "bottle": make_bottle, "bowl": make_bowl, "plate": make_plate,
}  #: clutter kind -> generator(rng)
AFFORDANCE_PARTS: dict[str, tuple[str, ...]] = {
    "mug": ("handle",), "knife": ("handle",), "scissors": ("loop_left", "loop_right"),
}  #: target category -> names of its affordance parts
TARGET_CATEGORIES = frozenset(TARGET_GENERATORS)
CLUTTER_CATEGORIES = frozenset(CLUTTER_GENERATORS) | {"toy", "clutter"}
CATEGORIES = TARGET_CATEGORIES | CLUTTER_CATEGORIES   #: every category an ObjectModel may carry
CLUTTER_KINDS = tuple(CLUTTER_GENERATORS) + tuple(PYBULLET_DATA_OBJECTS)   #: make_clutter's choices


def make_target(category: str, rng: np.random.Generator) -> ObjectModel:
    """Generate a target object of ``category`` ("mug", "knife" or "scissors")."""
    if category not in TARGET_GENERATORS:
        raise ObjectSpecError(f"unknown target category {category!r}; known: {sorted(TARGET_GENERATORS)}")
    return TARGET_GENERATORS[category](rng)


def make_clutter(rng: np.random.Generator, kind: str | None = None) -> ObjectModel:
    """A clutter object of ``kind`` (one of :data:`CLUTTER_KINDS`), or a uniformly random kind.

    pybullet_data meshes get a random size factor in [0.9, 1.1] and a random colour.
    """
    if kind is None:
        kind = CLUTTER_KINDS[int(rng.integers(len(CLUTTER_KINDS)))]
    if kind in CLUTTER_GENERATORS:
        return CLUTTER_GENERATORS[kind](rng)
    if kind in PYBULLET_DATA_OBJECTS:
        return load_pybullet_data_object(kind, scale=float(rng.uniform(0.9, 1.1)), rgba=_rgba(rng))
    raise ObjectSpecError(f"unknown clutter kind {kind!r}; known: {list(CLUTTER_KINDS)}")
