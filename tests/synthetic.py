"""Synthetic partial views for perception tests: ray-cast depth frames of meshes, boxes and a table.

``render`` casts one ray per pixel centre (vectorised, Open3D RaycastingScene) and returns an
:class:`atap.observation.Observation` with the masks of the target and of each other geometry
(the table is in neither, as a mask provider would exclude it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from atap.geometry.camera import intrinsics_from_fov
from atap.geometry.raycast import box_mesh
from atap.geometry.transforms import apply, look_at, make_T
from atap.observation import Observation

WIDTH, HEIGHT, HFOV = 240, 180, 90.0
TOP_EYE = np.array([0.45, 0.0, 0.50])
TABLE_Z = 0.0


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Frame:
    """An observation with its masks: target (H, W) bool, others: list of (H, W) bool."""

    obs: Observation
    target: np.ndarray
    others: list[np.ndarray]


def render(target: tuple[np.ndarray, np.ndarray], T_base_cam: np.ndarray,
           occluders: list[tuple[np.ndarray, np.ndarray]] = (), width: int = WIDTH, height: int = HEIGHT,
           hfov: float = HFOV, table: bool = True, table_z: float = TABLE_Z) -> Frame:
    """Render target mesh (V, F) base frame + occluder meshes + a table slab from camera T_base_cam."""
    K = intrinsics_from_fov(width, height, hfov)
    scene = o3d.t.geometry.RaycastingScene()
    ids = []
    for V, F in [target, *occluders]:
        ids.append(scene.add_triangles(o3d.core.Tensor(np.asarray(V, np.float32)),
                                       o3d.core.Tensor(np.asarray(F, np.uint32))))
    if table:
        scene.add_triangles(*[o3d.core.Tensor(a) for a in (
            np.asarray(box_mesh([0.45, 0.0, table_z - 0.025], [0.8, 1.0, 0.05])[0], np.float32),
            np.asarray(box_mesh([0.45, 0.0, table_z - 0.025], [0.8, 1.0, 0.05])[1], np.uint32))])
    v, u = np.mgrid[0:height, 0:width]
    d_cam = np.stack([(u + 0.5 - K[0, 2]) / K[0, 0], (v + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    d_cam = d_cam.reshape(-1, 3)
    zdir = 1.0 / np.linalg.norm(d_cam, axis=1)
    d_base = (d_cam * zdir[:, None]) @ T_base_cam[:3, :3].T
    o = np.broadcast_to(T_base_cam[:3, 3], d_base.shape)
    ans = scene.cast_rays(o3d.core.Tensor(np.concatenate([o, d_base], 1).astype(np.float32)))
    t = ans["t_hit"].numpy().astype(float)
    gid = ans["geometry_ids"].numpy().astype(np.int64)
    hit = np.isfinite(t)
    depth = np.where(hit, t * zdir, np.nan).reshape(height, width).astype(np.float32)
    gid = np.where(hit, gid, -1).reshape(height, width)
    obs = Observation(rgb=np.zeros((height, width, 3), np.uint8), depth=depth, K=K, T_base_cam=T_base_cam)
    return Frame(obs, gid == ids[0], [gid == i for i in ids[1:]])


def top_view_pose(eye=TOP_EYE, target=None) -> np.ndarray:
    eye = np.asarray(eye, float)
    target = np.array([eye[0], eye[1], 0.0]) if target is None else np.asarray(target, float)
    return look_at(eye, target, up=(1.0, 0.0, 0.0))


def orbit_pose(center: np.ndarray, azimuth: float, elevation: float, radius: float) -> np.ndarray:
    """Camera on a sphere around ``center`` looking at it (azimuth from +x, elevation above xy)."""
    eye = np.asarray(center, float) + radius * np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    return look_at(eye, center)


def get_mug(rng: np.random.Generator):
    """A procedural mug: (mesh vertices (V, 3), faces (F, 3), affordance points (M, 3)), object frame."""
    from atap.sim.objects import make_mug

    m = make_mug(rng, n_points=600)
    mesh = m.mesh
    return np.asarray(mesh.vertices), np.asarray(mesh.faces), np.asarray(m.affordance_points), m.params


@dataclass
class MugTrial:
    """One randomised occluded-mug scene."""

    T_base_obj: np.ndarray
    mesh: tuple[np.ndarray, np.ndarray]
    aff_true: np.ndarray
    aff_centroid: np.ndarray
    slab: tuple[np.ndarray, np.ndarray, np.ndarray]  # centre, extent, R
    handle_dir: np.ndarray
    params: dict

    def occluder_meshes(self):
        c, e, R = self.slab
        return [box_mesh(c, e, R)]

    def top(self) -> Frame:
        return render(self.mesh, top_view_pose(), self.occluder_meshes())

    def side(self, rng: np.random.Generator) -> Frame:
        """A view from the handle side (azimuth within ±40° of the handle, 20–30° elevation)."""
        az = np.arctan2(self.handle_dir[1], self.handle_dir[0]) + rng.uniform(-np.deg2rad(40), np.deg2rad(40))
        h = self.params["height"]
        c = self.T_base_obj[:3, 3] + np.array([0, 0, h / 2])
        return render(self.mesh, orbit_pose(c, az, np.deg2rad(rng.uniform(20, 30)), 0.40), self.occluder_meshes())


def mug_trial(rng: np.random.Generator) -> MugTrial:
    """Random mug (yaw, position, size) with a floating slab 3 cm above its rim hiding the handle."""
    V, F, aff, params = get_mug(rng)
    yaw = rng.uniform(-np.pi, np.pi)
    xy = np.array([0.45, 0.0]) + rng.uniform(-0.06, 0.06, 2)
    T = make_T(rot_z(yaw), [xy[0], xy[1], TABLE_Z])
    Vb = apply(T, V)
    aff_b = apply(T, aff)
    R, H = params["outer_radius"], params["height"]
    d = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # handle at +x in the object frame
    reach = params["handle_gap_x"] + params["handle_thickness"]
    # slab: radially from 1 cm inside the rim to 3.5 cm beyond the handle, 11 cm wide, 1 cm thick
    r0, r1 = R - 0.01, R + reach + 0.035
    center = np.array([xy[0], xy[1], H + 0.035]) + d * (r0 + r1) / 2
    slab = (center, np.array([r1 - r0, 0.11, 0.01]), rot_z(yaw))
    return MugTrial(T, (Vb, F), aff_b, aff_b.mean(0), slab, d, params)


def lying_mug_trial(rng: np.random.Generator):
    """A mug lying on its side (handle sideways to up), top view: (Frame, GT affordance centroid (3,))."""
    V, F, aff, params = get_mug(rng)
    phi = rng.uniform(np.pi / 3, np.pi)  # roll of the handle about the axis: sideways (π/2) … up (π)
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # mug axis -> +x
    R = rot_z(rng.uniform(-np.pi, np.pi)) @ Rx @ Ry
    T = make_T(R, [0.45 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0])
    T[2, 3] -= apply(T, V)[:, 2].min()  # rest on the table
    return render((apply(T, V), F), top_view_pose()), apply(T, aff).mean(0)


def flat_tool_trial(make, rng: np.random.Generator, support: float = 0.0):
    """A knife / scissors (``make(rng, n_points)``) lying flat at a random yaw on the table or on a
    support block ``support`` m high, top view: (Frame, GT affordance centroid (3,), model)."""
    m = make(rng, n_points=300)
    T = make_T(rot_z(rng.uniform(-np.pi, np.pi)), [0.45 + rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), support])
    V = apply(T, np.asarray(m.mesh.vertices))
    blocks = [box_mesh([T[0, 3], T[1, 3], support / 2], [0.32, 0.2, support])] if support > 0 else []
    f = render((V, np.asarray(m.mesh.faces)), top_view_pose(), blocks)
    return f, apply(T, m.affordance_points).mean(0), m
