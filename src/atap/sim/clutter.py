"""Clutter object generators (box, can, bottle, bowl, plate, the occluding cake stand; no affordance) and the meshes
shipped with pybullet_data (category "toy")."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

from atap.errors import ObjectSpecError
from atap.sim.mesh_io import convex_decomposition, load_mesh, pieces_from_obj
from atap.sim.mesh_kernels import (CERAMIC, box_mesh, chord_radius, circle, convex_hull, finish, frustum, jsonable,
                                   random_rgba, recentre, revolve)
from atap.sim.model import ObjectModel, Part


# ============================================================================ clutter
def make_box(rng: np.random.Generator) -> ObjectModel:
    """Cardboard/packaging box: 4-10 cm x 4-10 cm footprint, 3-12 cm tall."""
    ext = np.array([rng.uniform(0.04, 0.10), rng.uniform(0.04, 0.10), rng.uniform(0.03, 0.12)])
    box = box_mesh(ext, [0.0, 0.0, ext[2] / 2])
    parts = [Part("body", box, [box.copy()], False)]
    return finish("box", "box", parts, rng, random_rgba(rng), {"body": rng.uniform(150.0, 600.0)}, {"size": ext})


def box_model(name: str, extent: np.ndarray, rgba=(0.55, 0.55, 0.6, 1.0), category: str = "support") -> ObjectModel:
    """A box of ``extent`` (3,) m with its origin at the bottom face's centre (supports, occluders)."""
    box = trimesh.creation.box(extents=extent)
    box.apply_translation([0.0, 0.0, extent[2] / 2])
    return ObjectModel(name=name, category=category, parts=[Part("body", box, [box.copy()])], rgba=rgba, mass=1.0)


def make_tall_box(rng: np.random.Generator) -> ObjectModel:
    """Packaging box (cereal/tea box) 12–24 cm tall: a typical occluder."""
    ext = np.array([rng.uniform(0.05, 0.14), rng.uniform(0.03, 0.07), rng.uniform(0.12, 0.24)])
    rgba = tuple(float(c) for c in np.r_[rng.uniform(0.2, 0.95, 3), 1.0])
    m = box_model("tall_box", ext, rgba, category="box")
    m.mass = float(rng.uniform(0.15, 0.5))
    return m


def make_occluder(rng: np.random.Generator) -> ObjectModel:
    """An occluder of the \"boxes\" mode: a tall box (60 %) or a bottle."""
    return make_tall_box(rng) if rng.random() < 0.6 else make_bottle(rng)


def make_can(rng: np.random.Generator) -> ObjectModel:
    """Closed cylindrical can: radius 2.5-4 cm, height 6-14 cm."""
    r, h = rng.uniform(0.025, 0.04), rng.uniform(0.06, 0.14)
    can = frustum(r, 0.0, r, h, sections=40)
    parts = [Part("body", can, [can.copy()], False)]
    return finish("can", "can", parts, rng, random_rgba(rng), {"body": rng.uniform(700.0, 1000.0)},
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
    visual = revolve(profile, sections=40)
    body_pts = [circle(R - 0.003, 0.0, 32), circle(R, 0.003, 32)]
    body_pts += [circle(r, z, 32) for r, z in shoulder]
    collision = [convex_hull(np.concatenate(body_pts)),
                 frustum(rn, z_neck - 0.002, rn, z_neck + neck_len, 24),
                 frustum(rc, z_neck + neck_len, rc, H, 24)]
    parts = [Part("body", visual, collision, False)]
    params = {"body_radius": R, "height": H, "neck_radius": rn, "shoulder_height": h_shoulder}
    return finish("bottle", "bottle", parts, rng, random_rgba(rng, val=(0.3, 0.9)),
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
    visual = revolve(profile, sections=64)
    collision = [convex_hull(np.concatenate([circle(rf, 0.0, 32), circle(r_out(bottom), bottom, 32)]))]
    edges = np.linspace(0.0, 2 * np.pi, 17)
    for band in np.array_split(np.arange(len(levels)), 6):   # short bands: inner chords bulge < 0.5 mm
        zz = levels[band[0]:band[-1] + 2]          # bands share their boundary level
        for a, b in zip(edges[:-1], edges[1:]):
            pts = [circle(r_out(z), z, 3, a, b, endpoint=True) for z in zz]
            pts += [circle(chord_radius(r_out(z) - wall, a, b), z, 2, a, b, endpoint=True) for z in zz[[0, -1]]]
            collision.append(convex_hull(np.concatenate(pts)))
    parts = [Part("body", visual, collision, False)]
    return finish("bowl", "bowl", parts, rng, random_rgba(rng), {"body": CERAMIC},
                   {"rim_radius": R, "height": H, "foot_radius": rf, "wall": wall})


def make_plate(rng: np.random.Generator) -> ObjectModel:
    """Plate: radius 7.5-10 cm, height 1.5-2.5 cm, flat centre and a sloped rim (16 convex sectors)."""
    R, h = rng.uniform(0.075, 0.10), rng.uniform(0.015, 0.025)
    rc, t = rng.uniform(0.55, 0.7) * R, rng.uniform(0.004, 0.006)
    profile = np.array([[0, 0], [rc, 0], [R, h - t], [R, h], [rc - 0.5 * t, t], [0, t]])
    visual = revolve(profile, sections=64)
    collision = [frustum(rc, 0.0, rc, t, 40)]
    edges = np.linspace(0.0, 2 * np.pi, 17)
    for a, b in zip(edges[:-1], edges[1:]):
        pts = [circle(rc, 0.0, 2, a, b, True), circle(rc - 0.5 * t, t, 2, a, b, True),
               circle(R, h - t, 3, a, b, True), circle(R, h, 3, a, b, True)]
        collision.append(convex_hull(np.concatenate(pts)))
    parts = [Part("body", visual, collision, False)]
    return finish("plate", "plate", parts, rng, random_rgba(rng), {"body": CERAMIC},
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
    recentre(parts)
    return ObjectModel(name=name, category="toy", parts=parts, rgba=rgba or spec.rgba,
                       mass=spec.mass * scale ** 3, affordance_points=np.zeros((0, 3)),
                       params={"generator": "pybullet_data", "file": spec.visual, "scale": float(scale),
                               "extents": jsonable(visual.extents), "mass": spec.mass * scale ** 3})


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


def _cylinder(r0: float, r1: float, z0: float, z1: float, sections: int = 40) -> trimesh.Trimesh:
    """Convex (truncated) cone of radius r0 at z0 and r1 at z1."""
    t = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    pts = np.concatenate([np.column_stack([r0 * ring, np.full(sections, z0)]),
                          np.column_stack([r1 * ring, np.full(sections, z1)])])
    return trimesh.convex.convex_hull(pts)


def make_cake_stand(rng: np.random.Generator, plate_height: float, plate_radius: float) -> ObjectModel:
    """Cake stand: a round base (radius 3–4 cm), a central column (radius 1.0–1.4 cm) and a plate
    of ``plate_radius`` whose underside is at ``plate_height`` (object frame: z up, origin under the axis).

    Three convex collision pieces; a ceramic look, 0.6–1.0 kg (the centre of mass lies on the axis,
    so the stand is stable although the plate overhangs its base).
    """
    rb, tb = rng.uniform(0.030, 0.040), rng.uniform(0.010, 0.014)
    rc, tp = rng.uniform(0.010, 0.014), rng.uniform(0.008, 0.012)
    base = _cylinder(rb, rb - 0.004, 0.0, tb)
    column = _cylinder(rc, rc * 0.85, tb - 0.001, plate_height + 0.001, 24)
    plate = _cylinder(plate_radius - 0.004, plate_radius, plate_height, plate_height + tp, 48)
    pieces = [base, column, plate]
    grey = rng.uniform(0.8, 0.97)
    rgba = (float(grey), float(grey * rng.uniform(0.9, 1.0)), float(grey * rng.uniform(0.85, 1.0)), 1.0)
    m = ObjectModel(name="cake_stand", category="cake_stand",
                    parts=[Part("body", trimesh.util.concatenate(pieces), [p.copy() for p in pieces])],
                    rgba=rgba, mass=float(rng.uniform(0.6, 1.0)))
    m.params = {"generator": "cake_stand", "base_radius": float(rb), "column_radius": float(rc),
                "plate_height": float(plate_height), "plate_radius": float(plate_radius), "plate_thickness": float(tp)}
    return m
