"""Mesh files and convex decomposition: loading OBJ/STL/PLY meshes, convex pieces of a
decomposition OBJ, and PyBullet's V-HACD for meshes without one."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np
import pybullet
import trimesh

from atap.errors import ObjectSpecError
from atap.sim.mesh_kernels import convex_hull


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
            hull = convex_hull(comp.vertices)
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
