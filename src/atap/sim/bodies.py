"""Turn an :class:`ObjectModel` into a PyBullet multibody (through a bullet client object).

Collision: one compound shape holding one convex hull per collision piece (written as a
multi-object OBJ into a temporary directory, which PyBullet loads as a compound of convex
hulls and then no longer needs). Visual: the parts' meshes concatenated, passed as vertex /
index / normal arrays with the model's rgba. Inertia: the union of the convex pieces with
uniform density (mass = ``model.mass``): centre of mass and principal axes become the base's
inertial frame, principal moments its ``localInertiaDiagonal``.

PyBullet reports and resets the base's inertial (COM) frame; use :func:`object_pose` /
:func:`set_object_pose` (or undo ``getDynamicsInfo(body, -1)[3:5]``) to work in the object frame.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np
import trimesh

from atap.errors import ObjectSpecError
from atap.geometry.transforms import T_from_pos_quat_xyzw, invert, pos_quat_xyzw_from_T
from atap.sim.model import ObjectModel

LATERAL_FRICTION = 1.0
SPINNING_FRICTION = 0.001
ROLLING_FRICTION = 0.0001
RESTITUTION = 0.0
COLLISION_MARGIN = 0.001   #: convex-hull margin (m): contacts and rays see surfaces ~1 mm proud


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body inertia of a model in its object frame.

    com: (3,) centre of mass; R_obj_inertia: (3, 3) principal axes as columns (det +1);
    inertia_diagonal: (3,) principal moments (kg m^2); mass: kg; volume: m^3.
    """

    com: np.ndarray
    R_obj_inertia: np.ndarray
    inertia_diagonal: np.ndarray
    mass: float
    volume: float


@dataclass
class ShapeCache:
    """Collision / visual shape ids created in one PyBullet client, keyed by model content.

    Pass the same cache to :func:`spawn_object` to reuse shapes when the same model is spawned
    repeatedly. Shape ids die with ``resetSimulation``: call :meth:`clear` right after it.
    """

    client_id: int | None = None
    shapes: dict[str, tuple[int, int]] = field(default_factory=dict)

    def clear(self) -> None:
        """Forget every cached shape id (after ``resetSimulation`` or when changing clients)."""
        self.shapes.clear()
        self.client_id = None


def collision_pieces(model: ObjectModel) -> list[trimesh.Trimesh]:
    """All convex collision pieces of ``model`` (object frame), parts in order."""
    pieces = [piece for part in model.parts for piece in part.collision]
    if not pieces:
        raise ObjectSpecError(f"object {model.name!r} has no collision pieces; every part needs convex pieces")
    return pieces


def mass_properties(model: ObjectModel) -> MassProperties:
    """Inertia of the union of the model's convex pieces at uniform density, total ``model.mass``.

    Overlapping pieces count twice (they overlap only by millimetres in the generated models).
    """
    pieces = collision_pieces(model)
    vols = np.array([abs(p.volume) for p in pieces])
    if vols.sum() <= 0 or model.mass <= 0:
        raise ObjectSpecError(f"object {model.name!r} needs positive mass and piece volume "
                              f"(mass={model.mass}, volume={vols.sum()})")
    coms = np.stack([p.center_mass for p in pieces])
    com = vols @ coms / vols.sum()
    d = coms - com
    shift = vols[:, None, None] * (np.einsum("ij,ij->i", d, d)[:, None, None] * np.eye(3)
                                   - d[:, :, None] * d[:, None, :])
    inertia = sum(p.moment_inertia for p in pieces) + shift.sum(0)
    inertia *= model.mass / vols.sum()
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    return MassProperties(com=com, R_obj_inertia=axes, inertia_diagonal=np.maximum(moments, 1e-9),
                          mass=float(model.mass), volume=float(vols.sum()))


def model_fingerprint(model: ObjectModel) -> str:
    """Stable hex digest of a model's geometry and colour (cache key)."""
    h = hashlib.sha1()
    for part in model.parts:
        h.update(np.ascontiguousarray(part.visual.vertices, np.float64).tobytes())
        h.update(np.ascontiguousarray(part.visual.faces, np.int64).tobytes())
        for piece in part.collision:
            h.update(np.ascontiguousarray(piece.vertices, np.float64).tobytes())
    h.update(np.asarray(model.rgba, np.float64).tobytes())
    return h.hexdigest()


def _write_pieces_obj(pieces: list[trimesh.Trimesh], path: str) -> None:
    """Write convex pieces as one OBJ file with one ``o`` object per piece."""
    lines, offset = [], 1
    for i, piece in enumerate(pieces):
        lines.append(f"o piece_{i}")
        lines.extend(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in piece.vertices)
        lines.extend(f"f {a} {b} {c}" for a, b, c in piece.faces + offset)
        offset += len(piece.vertices)
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _pieces_digest(pieces: list[trimesh.Trimesh]) -> str:
    """Hex digest of the pieces' vertices and faces."""
    h = hashlib.sha1()
    for piece in pieces:
        h.update(np.ascontiguousarray(piece.vertices, np.float64).tobytes())
        h.update(np.ascontiguousarray(piece.faces, np.int64).tobytes())
    return h.hexdigest()


def _create_shapes(client, model: ObjectModel) -> tuple[int, int]:
    """(collision shape id, visual shape id) for ``model`` in ``client``.

    PyBullet caches mesh files by path, so the OBJ is named by its content's digest: a path
    seen before always holds the same pieces.
    """
    pieces = collision_pieces(model)
    with tempfile.TemporaryDirectory(prefix="atap_shape_") as tmp:
        path = os.path.join(tmp, f"{_pieces_digest(pieces)}.obj")
        _write_pieces_obj(pieces, path)
        col = client.createCollisionShape(client.GEOM_MESH, fileName=path, meshScale=[1.0, 1.0, 1.0])
    if col < 0:
        raise ObjectSpecError(f"PyBullet could not create the collision shape of {model.name!r}")
    mesh = model.mesh
    vis = client.createVisualShape(
        client.GEOM_MESH, vertices=np.asarray(mesh.vertices).tolist(),
        indices=np.asarray(mesh.faces).reshape(-1).tolist(),
        normals=np.asarray(mesh.vertex_normals).tolist(), rgbaColor=list(model.rgba),
        specularColor=[0.3, 0.3, 0.3])
    if vis < 0:
        raise ObjectSpecError(f"PyBullet could not create the visual shape of {model.name!r} "
                              f"({len(mesh.vertices)} vertices)")
    return int(col), int(vis)


def _shapes(client, model: ObjectModel, cache: ShapeCache | None) -> tuple[int, int]:
    """Shape ids from ``cache`` when present (and built for this client), else new ones."""
    if cache is None:
        return _create_shapes(client, model)
    cid = getattr(client, "_client", None)
    if cache.client_id not in (None, cid):
        raise ObjectSpecError("ShapeCache belongs to another PyBullet client; use one cache per client")
    cache.client_id = cid
    key = model_fingerprint(model)
    if key not in cache.shapes:
        cache.shapes[key] = _create_shapes(client, model)
    return cache.shapes[key]


def spawn_object(client, model: ObjectModel, T_world_obj: np.ndarray, fixed: bool = False,
                 cache: ShapeCache | None = None) -> int:
    """Create ``model`` as a rigid multibody with its object frame at T_world_obj (4, 4).

    client: a ``pybullet_utils.bullet_client.BulletClient`` (never the module global).
    fixed: static body (mass 0). cache: optional :class:`ShapeCache` to reuse shapes.
    Friction: lateral 1.0, spinning 1e-3, rolling 1e-4, restitution 0, collision margin 1 mm.
    Returns the body id.
    """
    col, vis = _shapes(client, model, cache)
    mp = mass_properties(model)
    pos, quat = pos_quat_xyzw_from_T(np.asarray(T_world_obj, float))
    _, q_inertia = pos_quat_xyzw_from_T(np.block([[mp.R_obj_inertia, np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]]))
    body = client.createMultiBody(
        baseMass=0.0 if fixed else mp.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
        basePosition=pos.tolist(), baseOrientation=quat.tolist(),
        baseInertialFramePosition=mp.com.tolist(), baseInertialFrameOrientation=q_inertia.tolist())
    if body < 0:
        raise ObjectSpecError(f"PyBullet could not create a body for {model.name!r}")
    # A fresh compound's broadphase AABB is stale until the body moves (rayTest would miss it):
    # re-setting the same pose refreshes it without running collision detection.
    client.resetBasePositionAndOrientation(body, *client.getBasePositionAndOrientation(body))
    dyn = dict(lateralFriction=LATERAL_FRICTION, spinningFriction=SPINNING_FRICTION,
               rollingFriction=ROLLING_FRICTION, restitution=RESTITUTION, collisionMargin=COLLISION_MARGIN)
    if not fixed:
        dyn["localInertiaDiagonal"] = mp.inertia_diagonal.tolist()
    client.changeDynamics(body, -1, **dyn)
    return int(body)


def _T_obj_com(client, body: int) -> np.ndarray:
    """(4, 4) object (base link) frame -> base inertial frame of ``body``."""
    info = client.getDynamicsInfo(body, -1)
    return T_from_pos_quat_xyzw(info[3], info[4])


def object_pose(client, body: int) -> np.ndarray:
    """(4, 4) T_world_obj of a body made by :func:`spawn_object` (undoes the COM offset)."""
    pos, quat = client.getBasePositionAndOrientation(body)
    return T_from_pos_quat_xyzw(pos, quat) @ invert(_T_obj_com(client, body))


def set_object_pose(client, body: int, T_world_obj: np.ndarray) -> None:
    """Teleport ``body`` so its object frame is at T_world_obj (4, 4); velocities are zeroed."""
    pos, quat = pos_quat_xyzw_from_T(np.asarray(T_world_obj, float) @ _T_obj_com(client, body))
    client.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist())
    client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


#: PyBullet limits: 16 child shapes per compound (createCollisionShapeArray), 128 links per body.
_BOXES_PER_SHAPE, _LINKS_PER_BODY = 16, 128


def spawn_voxel_obstacles(client, centres: np.ndarray, size: float) -> list[int]:
    """Static bodies holding a cube of edge ``size`` (m) at every centre (N, 3); no visual shapes.

    PyBullet caps a compound shape at 16 children and a body at 128 links, so the cubes are packed
    16 per link shape and up to 2048 per body; the returned body ids together hold all N cubes."""
    centres = np.asarray(centres, float).reshape(-1, 3)
    half = [size / 2.0] * 3
    shapes = [client.createCollisionShapeArray(shapeTypes=[client.GEOM_BOX] * len(chunk), halfExtents=[half] * len(chunk),
                                               collisionFramePositions=chunk.tolist())
              for chunk in np.array_split(centres, int(np.ceil(len(centres) / _BOXES_PER_SHAPE)))] if len(centres) else []
    ids = []
    for i in range(0, len(shapes), _LINKS_PER_BODY):
        base, links = shapes[i], shapes[i + 1:i + _LINKS_PER_BODY]
        n = len(links)
        ids.append(client.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=base, linkMasses=[0.0] * n, linkCollisionShapeIndices=links,
            linkVisualShapeIndices=[-1] * n, linkPositions=[[0.0, 0.0, 0.0]] * n,
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n, linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n, linkParentIndices=[0] * n,
            linkJointTypes=[client.JOINT_FIXED] * n, linkJointAxis=[[0.0, 0.0, 1.0]] * n))
    return ids
