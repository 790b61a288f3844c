"""User-supplied objects from a YAML file, usable as targets of their category or as clutter.

Format (paths relative to the YAML file; meshes OBJ / STL / PLY in metres, z up)::

    objects:
      - name: my_mug                    # unique, required
        category: mug                   # one of atap.sim.objects.CATEGORIES, required
        mesh: meshes/my_mug.obj         # closed surface of the whole object, required
        affordance_mesh: meshes/my_mug_handle.obj   # the functional surface (required for
                                        # target categories mug / knife / scissors)
        scale: 1.0                      # optional uniform scale (> 0), default 1
        mass: 0.3                       # optional kg (> 0), default 0.2
        collision_mesh: meshes/my_mug_vhacd.obj     # optional: one convex object per piece
        rgba: [0.8, 0.2, 0.2, 1.0]      # optional colour

Each object is recentred so its bottom footprint's centre is the origin (the shift is in
``params["offset"]``). Collision pieces come from ``collision_mesh`` when given, else PyBullet's
V-HACD (:func:`atap.sim.objects.convex_decomposition`). GT affordance points are sampled on
``affordance_mesh``; the main mesh's faces that lie on the affordance surface form the
affordance part. Every problem raises :class:`ObjectSpecError` naming the file, entry and fix.
"""

from __future__ import annotations

import math
import os
import zlib
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh
import yaml

from atap.errors import ObjectSpecError
from atap.sim.model import ObjectModel, Part
from atap.sim.objects import (CATEGORIES, N_AFFORDANCE_POINTS, TARGET_CATEGORIES, convex_decomposition,
                              footprint_center, load_mesh, pieces_from_obj, sample_surface)

REQUIRED_KEYS = ("name", "category", "mesh")
OPTIONAL_KEYS = ("affordance_mesh", "scale", "mass", "collision_mesh", "rgba")
DEFAULT_MASS = 0.2                 #: kg, when ``mass`` is not given
DEFAULT_RGBA = (0.7, 0.7, 0.7, 1.0)
AFFORDANCE_TOL = 0.005             #: affordance samples farther than this from the mesh are "off" (m)
AFFORDANCE_MAX_OFF = 0.10          #: tolerated fraction of off-mesh affordance samples
FACE_LABEL_TOL = 0.002             #: mesh faces this close to the affordance surface join the affordance part
SIZE_RANGE = (0.005, 1.0)          #: plausible largest extent after scaling (m)
MESH_SUFFIXES = (".obj", ".stl", ".ply")


def load_user_objects(path: str | os.PathLike, n_points: int = N_AFFORDANCE_POINTS) -> list[ObjectModel]:
    """Parse and build every object of a YAML file; returns the models in file order.

    n_points: GT affordance samples per object (seeded by the object's name: deterministic).
    """
    path = Path(path).resolve()
    specs, wheres = [], []
    for i, entry in enumerate(_read_entries(path)):
        where = f"{path}: objects[{i}]"
        spec = _validate_entry(entry, where, path.parent)
        if any(s["name"] == spec["name"] for s in specs):
            raise ObjectSpecError(f"{where}: duplicate name {spec['name']!r}; names must be unique")
        specs.append(spec)
        wheres.append(f"{where} ({spec['name']!r})")
    return [build_user_object(spec, where, n_points) for spec, where in zip(specs, wheres)]


def _read_entries(path: Path) -> list:
    """The ``objects`` list of a YAML file (raises ObjectSpecError on a missing/malformed file)."""
    if not path.is_file():
        raise ObjectSpecError(f"user object file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ObjectSpecError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or "objects" not in data:
        raise ObjectSpecError(f"{path}: expected a mapping with a top-level 'objects:' list")
    entries = data["objects"]
    if not isinstance(entries, list) or not entries:
        raise ObjectSpecError(f"{path}: 'objects' must be a non-empty list of object entries")
    return entries


def _validate_entry(entry, where: str, base: Path) -> dict:
    """Checked, normalised spec dict (paths resolved) of one YAML entry."""
    if not isinstance(entry, dict):
        raise ObjectSpecError(f"{where}: each entry must be a mapping with keys {list(REQUIRED_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in entry]
    if missing:
        raise ObjectSpecError(f"{where}: missing required key(s) {missing}; required: {list(REQUIRED_KEYS)}")
    unknown = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise ObjectSpecError(f"{where}: unknown key(s) {unknown}; allowed: "
                              f"{list(REQUIRED_KEYS) + list(OPTIONAL_KEYS)}")
    name = entry["name"]
    if not isinstance(name, str) or not name.strip():
        raise ObjectSpecError(f"{where}: 'name' must be a non-empty string, got {name!r}")
    where = f"{where} ({name!r})"
    category = entry["category"]
    if category not in CATEGORIES:
        raise ObjectSpecError(f"{where}: unknown category {category!r}; known categories: {sorted(CATEGORIES)}")
    if category in TARGET_CATEGORIES and entry.get("affordance_mesh") is None:
        raise ObjectSpecError(f"{where}: target category {category!r} needs an 'affordance_mesh' "
                              "(the functional surface, e.g. the handle)")
    spec = {"name": name, "category": category,
            "scale": _positive(entry.get("scale", 1.0), "scale", where),
            "mass": _positive(entry.get("mass", DEFAULT_MASS), "mass", where),
            "rgba": _rgba(entry.get("rgba", DEFAULT_RGBA), where)}
    for key in ("mesh", "affordance_mesh", "collision_mesh"):
        spec[key] = None if entry.get(key) is None else _mesh_path(entry[key], key, where, base)
    return spec


def _positive(value, key: str, where: str) -> float:
    """A finite positive float, else ObjectSpecError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ObjectSpecError(f"{where}: '{key}' must be a positive finite number, got {value!r}")
    return float(value)


def _rgba(value, where: str) -> tuple[float, float, float, float]:
    """Four floats in [0, 1], else ObjectSpecError."""
    ok = (isinstance(value, (list, tuple)) and len(value) == 4
          and all(isinstance(c, (int, float)) and not isinstance(c, bool) and 0 <= c <= 1 for c in value))
    if not ok:
        raise ObjectSpecError(f"{where}: 'rgba' must be a list of four numbers in [0, 1], got {value!r}")
    return tuple(float(c) for c in value)


def _mesh_path(value, key: str, where: str, base: Path) -> Path:
    """Resolved, existing mesh file path, else ObjectSpecError naming the resolved path."""
    if not isinstance(value, str) or not value:
        raise ObjectSpecError(f"{where}: '{key}' must be a file path string, got {value!r}")
    path = (base / value).resolve()
    if not path.is_file():
        raise ObjectSpecError(f"{where}: {key} file not found: {path} (paths are relative to the YAML file)")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectSpecError(f"{where}: {key} {path} has unsupported format {path.suffix!r}; "
                              f"use one of {list(MESH_SUFFIXES)}")
    return path


def build_user_object(spec: dict, where: str = "user object", n_points: int = N_AFFORDANCE_POINTS
                      ) -> ObjectModel:
    """ObjectModel from a validated spec (see :func:`load_user_objects` for the keys)."""
    mesh = _scaled(_load_checked(spec["mesh"], "mesh", where), spec["scale"])
    _check_size(mesh, where)
    aff = None
    if spec["affordance_mesh"] is not None:
        aff = _scaled(_load_checked(spec["affordance_mesh"], "affordance_mesh", where), spec["scale"])
    shift = -footprint_center(mesh.vertices)
    for m in (mesh, aff):
        if m is not None:
            m.apply_translation(shift)
    points = np.zeros((0, 3))
    if aff is not None:
        rng = np.random.default_rng(zlib.crc32(spec["name"].encode()))
        points = sample_surface(aff, n_points, rng)
        _check_on_mesh(points, mesh, where)
    pieces = _collision(spec, mesh, shift, where)
    parts = _split_parts(mesh, aff, pieces)
    params = {"generator": "user", "mesh": str(spec["mesh"]), "scale": spec["scale"],
              "affordance_mesh": None if aff is None else str(spec["affordance_mesh"]),
              "offset": [float(x) for x in shift], "extents": [float(x) for x in mesh.extents],
              "mass": spec["mass"]}
    return ObjectModel(name=spec["name"], category=spec["category"], parts=parts, rgba=spec["rgba"],
                       mass=spec["mass"], affordance_points=points, params=params)


def _collision(spec: dict, mesh: trimesh.Trimesh, shift: np.ndarray, where: str) -> list[trimesh.Trimesh]:
    """Convex pieces for the scaled, recentred ``mesh``: from ``collision_mesh`` (scaled and
    shifted like the mesh) when given, else V-HACD on ``mesh``."""
    if spec["collision_mesh"] is None:
        return _decompose(mesh, where)
    try:
        pieces = pieces_from_obj(spec["collision_mesh"])
    except ObjectSpecError as exc:
        raise ObjectSpecError(f"{where}: {exc}") from exc
    if not pieces:
        raise ObjectSpecError(f"{where}: collision_mesh {spec['collision_mesh']} has no non-degenerate piece")
    for p in pieces:
        p.apply_scale(spec["scale"])
        p.apply_translation(shift)
    return pieces


def _scaled(mesh: trimesh.Trimesh, scale: float) -> trimesh.Trimesh:
    """``mesh`` scaled in place by ``scale`` (returned for chaining)."""
    mesh.apply_scale(scale)
    return mesh


def _load_checked(path: Path, key: str, where: str) -> trimesh.Trimesh:
    """Mesh at ``path``; an unreadable or triangle-less file raises ObjectSpecError naming ``key``."""
    try:
        return load_mesh(path)
    except ObjectSpecError as exc:
        raise ObjectSpecError(f"{where}: {key} is empty or unreadable: {exc}") from exc


def _check_size(mesh: trimesh.Trimesh, where: str) -> None:
    """Raise when the scaled mesh is implausibly small or large (likely wrong units)."""
    size = float(mesh.extents.max())
    if not SIZE_RANGE[0] <= size <= SIZE_RANGE[1]:
        raise ObjectSpecError(f"{where}: largest extent {size:.4g} m after scaling is outside "
                              f"{SIZE_RANGE} m; meshes must be in metres (e.g. scale: 0.001 for mm)")


def _distance_to_surface(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """(N,) unsigned distance from (N, 3) points to the surface of ``mesh``."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy().astype(float)


def _check_on_mesh(points: np.ndarray, mesh: trimesh.Trimesh, where: str) -> None:
    """Raise when more than AFFORDANCE_MAX_OFF of the affordance samples are off the mesh surface."""
    d = _distance_to_surface(points, mesh)
    off = float(np.mean(d > AFFORDANCE_TOL))
    if off > AFFORDANCE_MAX_OFF:
        raise ObjectSpecError(
            f"{where}: affordance_mesh is not on the object mesh: {100 * off:.0f}% of its samples lie "
            f"farther than {AFFORDANCE_TOL * 1000:.0f} mm from the mesh surface (median "
            f"{1000 * np.median(d):.1f} mm; at most {100 * AFFORDANCE_MAX_OFF:.0f}% allowed); both files must "
            "share one coordinate frame and units")


def _decompose(mesh: trimesh.Trimesh, where: str) -> list[trimesh.Trimesh]:
    """Convex pieces of ``mesh`` (V-HACD), with the entry named in any error."""
    try:
        return convex_decomposition(mesh)
    except ObjectSpecError as exc:
        raise ObjectSpecError(f"{where}: {exc}") from exc


def _split_parts(mesh: trimesh.Trimesh, aff: trimesh.Trimesh | None, pieces: list[trimesh.Trimesh]
                 ) -> list[Part]:
    """Parts "body" and "affordance": faces of ``mesh`` within FACE_LABEL_TOL of the affordance
    surface form the affordance part; each convex piece joins the part nearest its centroid.

    Without an affordance (or when no face lies on it) the body keeps everything and, in the
    latter case, the affordance part shows the affordance mesh itself with no collision.
    """
    if aff is None:
        return [Part("body", mesh, pieces, False)]
    on_aff = _distance_to_surface(mesh.triangles_center, aff) <= FACE_LABEL_TOL
    if not on_aff.any():
        return [Part("body", mesh, pieces, False), Part("affordance", aff, [], True)]
    if on_aff.all():
        return [Part("affordance", mesh, pieces, True)]
    aff_part = mesh.submesh([np.flatnonzero(on_aff)], append=True)
    body_part = mesh.submesh([np.flatnonzero(~on_aff)], append=True)
    centroids = np.array([p.centroid for p in pieces])
    to_aff = _distance_to_surface(centroids, aff_part) < _distance_to_surface(centroids, body_part)
    return [Part("body", body_part, [p for p, a in zip(pieces, to_aff) if not a], False),
            Part("affordance", aff_part, [p for p, a in zip(pieces, to_aff) if a], True)]
