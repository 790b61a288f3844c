"""Mesh kernels and sampling helpers shared by the object generators (metres, kilograms).

Convex building blocks (hulls, frusta, wall sectors, ring and tube chains, rounded boxes),
solids of revolution, footprint recentring and random colours; uniform surface sampling,
convex-piece containment and GT affordance sampling; :func:`finish` turns generated parts into
an :class:`ObjectModel` (recentred, weighed, affordance sampled). Also the sampling constants
and the material densities.
"""

from __future__ import annotations

import colorsys

import numpy as np
import trimesh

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


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull mesh of (N, 3) points."""
    return trimesh.convex.convex_hull(np.asarray(points, float).reshape(-1, 3))


def circle(r: float, z: float, n: int, theta0: float = 0.0, theta1: float = 2 * np.pi,
            endpoint: bool = False) -> np.ndarray:
    """(n, 3) points on the horizontal circle (or arc theta0..theta1) of radius r at height z."""
    t = np.linspace(theta0, theta1, n, endpoint=endpoint)
    return np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)


def revolve(profile_rz: np.ndarray, sections: int = 64) -> trimesh.Trimesh:
    """Closed solid of revolution about z from a (N, 2) (r, z) profile starting and ending at r = 0."""
    return _oriented(trimesh.creation.revolve(np.asarray(profile_rz, float), sections=sections))


def frustum(r0: float, z0: float, r1: float, z1: float, sections: int = 32) -> trimesh.Trimesh:
    """Convex frustum (hull of two horizontal circles)."""
    return convex_hull(np.concatenate([circle(r0, z0, sections), circle(r1, z1, sections)]))


def chord_radius(r: float, theta0: float, theta1: float) -> float:
    """Radius for the end points of a chord over theta0..theta1 that straddles the circle of
    radius r: the chord's ends lie outside and its middle inside r by the same small amount
    e = r (1 - cos a) / (1 + cos a), a = half the angle (half a plain chord's sagitta)."""
    c = np.cos(0.5 * (theta1 - theta0))
    return r + r * (1.0 - c) / (1.0 + c)


def _sector_hull(r_in: float, r_out: float, theta0: float, theta1: float, z0: float, z1: float,
                 n_arc: int = 3) -> trimesh.Trimesh:
    """Convex piece of a thick cylindrical wall between angles theta0..theta1 and heights z0..z1.

    The outer arc is sampled with ``n_arc`` points; the inner side is one chord that straddles
    the inner circle (see :func:`chord_radius`), so the piece neither fills the cavity nor
    leaves a seam by more than a fraction of a millimetre for 20 sectors of a mug.
    """
    rho = chord_radius(r_in, theta0, theta1)
    pts = [circle(r_out, z, n_arc, theta0, theta1, endpoint=True) for z in (z0, z1)]
    pts += [circle(rho, z, 2, theta0, theta1, endpoint=True) for z in (z0, z1)]
    return convex_hull(np.concatenate(pts))


def wall_pieces(r_in: float, r_out: float, z0: float, z1: float, n_seg: int) -> list[trimesh.Trimesh]:
    """Ring of ``n_seg`` convex sectors approximating a cylindrical wall (hollow inside)."""
    edges = np.linspace(0.0, 2 * np.pi, n_seg + 1)
    return [_sector_hull(r_in, r_out, a, b, z0, z1) for a, b in zip(edges[:-1], edges[1:])]


def closed_curve_normals(curve: np.ndarray) -> np.ndarray:
    """(K, 2) outward unit normals of a closed counter-clockwise (K, 2) polyline."""
    tangent = np.roll(curve, -1, axis=0) - np.roll(curve, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    return normal / np.linalg.norm(normal, axis=1, keepdims=True)


def superellipse(a: float, b: float, n_exp: float, k: int) -> np.ndarray:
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


def resample_open(curve: np.ndarray, k: int) -> np.ndarray:
    """(k, D) points evenly spaced in arc length along an open (N, D) polyline (ends kept)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    q = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(q, s, curve[:, d]) for d in range(curve.shape[1])], axis=1)


def ring_extrusion(inner: np.ndarray, outer: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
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


def ring_pieces(inner: np.ndarray, outer: np.ndarray, z0: float, z1: float, n_seg: int
                 ) -> list[trimesh.Trimesh]:
    """Chain of ``n_seg`` convex pieces along a flat ring given by (K, 2) inner/outer curves."""
    k = len(inner)
    bounds = np.linspace(0, k, n_seg + 1).round().astype(int)
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        idx = np.arange(a, b + 1) % k
        ends = idx[[0, -1]]
        pts2 = np.concatenate([outer[idx], inner[ends]])
        pieces.append(convex_hull(np.concatenate([np.column_stack([pts2, np.full(len(pts2), z)])
                                            for z in (z0, z1)])))
    return pieces


def tube_rings(centerline: np.ndarray, binormal: np.ndarray, half_n: float, half_b: float,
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


def tube_mesh(rings: np.ndarray, centerline: np.ndarray) -> trimesh.Trimesh:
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


def tube_pieces(rings: np.ndarray) -> list[trimesh.Trimesh]:
    """Chain of convex pieces: the hull of each pair of consecutive (R, 3) rings of (K, R, 3)."""
    return [convex_hull(np.concatenate([rings[i], rings[i + 1]])) for i in range(len(rings) - 1)]


def rounded_box(extents: np.ndarray, radius: float, center: np.ndarray) -> trimesh.Trimesh:
    """Convex box with rounded edges (hull of 8 corner spheres) of full ``extents`` (3,)."""
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=radius).vertices
    half = np.asarray(extents, float) / 2 - radius
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    return convex_hull((corners[:, None, :] + sphere[None]).reshape(-1, 3) + np.asarray(center, float))


def box_mesh(extents, center) -> trimesh.Trimesh:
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


def recentre(parts: list[Part]) -> np.ndarray:
    """Translate parts in place so the bottom footprint's centre is the origin; returns the (3,) shift."""
    shift = -footprint_center(np.concatenate([p.visual.vertices for p in parts]))
    for part in parts:
        part.visual.apply_translation(shift)
        for piece in part.collision:
            piece.apply_translation(shift)
    return shift


def random_rgba(rng: np.random.Generator, sat=(0.35, 0.85), val=(0.45, 0.95)) -> tuple[float, float, float, float]:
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


def finish(name: str, category: str, parts: list[Part], rng: np.random.Generator, rgba, densities,
            params: dict, n_points: int = N_AFFORDANCE_POINTS, anchors: dict | None = None) -> ObjectModel:
    """Recentre, weigh and sample the affordance of a generated object.

    anchors: name -> (..., 3) points in the construction frame, stored in params after the shift
    to the object frame.
    """
    shift = recentre(parts)
    mass = _mass(parts, densities)
    pts = affordance_points(parts, rng, n_points)
    extents = trimesh.util.concatenate([p.visual for p in parts]).extents
    moved = {k: np.asarray(v, float) + shift for k, v in (anchors or {}).items()}
    params = {"generator": name, **{k: jsonable(v) for k, v in {**params, **moved}.items()},
              "extents": jsonable(extents), "mass": mass}
    return ObjectModel(name=name, category=category, parts=parts, rgba=rgba, mass=mass,
                       affordance_points=pts, params=params)


def jsonable(v):
    """Floats / lists of floats for params (numpy scalars and arrays converted)."""
    if isinstance(v, np.ndarray):
        return np.asarray(v, float).tolist()
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    return v
