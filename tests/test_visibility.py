"""visible(p, v, B_t): frustum, occlusion by clutter boxes, self-occlusion by the hypothesis mesh."""

import numpy as np
import pytest
import trimesh

from atap.geometry.camera import intrinsics_from_fov
from atap.geometry.raycast import RayScene
from atap.geometry.transforms import look_at, make_T
from atap.perception.types import Box, Completion, Hypothesis
from atap.planning import (
    PlannerConfig,
    build_occlusion_scene,
    count_visible_unverified,
    in_frustum,
    q_ver,
    visible,
    visible_from_views,
)

K = intrinsics_from_fov(160, 120, 90.0)
SHAPE = (120, 160)
MUG_POS = np.array([0.5, 0.0, 0.0])


def mug_completion(n_handle: int = 400) -> Completion:
    """Canonical mug: closed cylinder r=4 cm, h=10 cm (bottom at z=0) + torus handle on +x."""
    body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48,
                                     transform=make_T(t=np.array([0, 0, 0.05])))
    R_x = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    handle = trimesh.creation.torus(0.025, 0.007, 48, 16,
                                    transform=make_T(t=np.array([0.05, 0, 0.05])) @ R_x)
    pts, fi = trimesh.sample.sample_surface(handle, 4 * n_handle, seed=0)
    keep = np.nonzero(pts[:, 0] > 0.046)[0][:n_handle]          # the part outside the body
    mesh = trimesh.util.concatenate([body, handle])
    return Completion(points=pts[keep], normals=handle.face_normals[fi[keep]],
                      part_labels=np.ones(len(keep), int), part_names=("body", "handle"), category="mug",
                      mesh_vertices=np.asarray(mesh.vertices), mesh_faces=np.asarray(mesh.faces))


def mug_hypothesis(yaw: float, comp: Completion | None = None, pos: np.ndarray = MUG_POS) -> Hypothesis:
    """Hypothesis with the handle at azimuth ``yaw`` (rad) around the mug axis at ``pos``."""
    comp = mug_completion() if comp is None else comp
    c, s = np.cos(yaw), np.sin(yaw)
    T = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), pos)
    h = Hypothesis(T_reg=T, alpha=1.0, F=1.0, G=0.0, R=0.0, rho=0.0, points=np.zeros((0, 3)),
                   affordance_points=np.zeros((0, 3)), completion=comp)
    h.affordance_points = h.transform(comp.points)
    return h


@pytest.fixture(scope="module")
def hyp():
    return mug_hypothesis(0.0)          # handle on +x


def cam_from(direction, elevation_deg=20.0, r=0.5, target=MUG_POS + [0, 0, 0.05]):
    """Camera on the sphere around ``target`` at azimuth along ``direction`` (xy) looking at it."""
    d = np.asarray(direction, float)[:2] / np.linalg.norm(direction[:2])
    e = np.deg2rad(elevation_deg)
    eye = target + r * np.array([np.cos(e) * d[0], np.cos(e) * d[1], np.sin(e)])
    return look_at(eye, target)


def test_view_facing_handle_sees_it(hyp):
    scene = build_occlusion_scene([], hyp)
    vis = visible(hyp.affordance_points, cam_from([1, 0]), K, SHAPE, scene)
    assert 0.2 * len(vis) < vis.sum() < len(vis)         # outer part visible, inner part self-occluded


def test_back_facing_points_are_occluded_by_the_target_mesh(hyp):
    scene = build_occlusion_scene([], hyp)
    # From -x the handle is behind the body: every handle point is occluded by the mug itself ...
    assert not visible(hyp.affordance_points, cam_from([-1, 0], 10.0), K, SHAPE, scene).any()
    # ... but in the frustum, so occlusion (not the FoV) is what hides it.
    assert in_frustum(hyp.affordance_points, cam_from([-1, 0], 10.0)[None], K, SHAPE).all()
    # A single point on the far side of the body (x = -4 cm) seen from +x is occluded, from -x visible.
    p_far = hyp.transform(np.array([[-0.04, 0.0, 0.05]]))
    assert not visible(p_far, cam_from([1, 0], 0.0), K, SHAPE, scene)[0]
    assert visible(p_far, cam_from([-1, 0], 0.0), K, SHAPE, scene)[0]


def test_surface_point_does_not_occlude_itself_only_within_tolerance(hyp):
    scene = build_occlusion_scene([], hyp)
    p = hyp.transform(np.array([[-0.04, 0.0, 0.05]]))
    T = cam_from([-1, 0], 0.0)
    assert visible(p, T, K, SHAPE, scene, tol=0.004)[0]
    # a point 1 cm inside the body is hidden by the body's own surface
    p_in = hyp.transform(np.array([[-0.03, 0.0, 0.05]]))
    assert not visible(p_in, T, K, SHAPE, scene, tol=0.004)[0]


def test_occluding_box_hides_the_handle(hyp):
    T = cam_from([1, 0], 20.0)
    eye = T[:3, 3]
    mid = 0.5 * (eye + hyp.affordance_points.mean(axis=0))
    box = Box(center=mid, extent=np.array([0.05, 0.2, 0.2]))
    cfg = PlannerConfig()
    U = [np.ones(len(hyp.affordance_points), bool)]
    n_free = count_visible_unverified([hyp], U, [], T[None], K, SHAPE, cfg)
    n_box = count_visible_unverified([hyp], U, [box], T[None], K, SHAPE, cfg)
    q_free = q_ver(n_free, [len(U[0])])
    q_box = q_ver(n_box, [len(U[0])])
    assert q_free[0, 0] > 0.2 and q_box[0, 0] == 0.0


def test_only_unverified_points_count(hyp):
    T = cam_from([1, 0])
    n = len(hyp.affordance_points)
    U = np.zeros(n, bool)
    U[: n // 2] = True
    cfg = PlannerConfig()
    vis = visible(hyp.affordance_points, T, K, SHAPE, build_occlusion_scene([], hyp), cfg.visibility_tol)
    c = count_visible_unverified([hyp], [U], [], T[None], K, SHAPE, cfg)
    assert c[0, 0] == (vis & U).sum()


def test_frustum_limits():
    T = look_at(np.zeros(3), np.array([1.0, 0, 0]))
    pts = np.array([[1.0, 0, 0],      # centre of the image
                    [-1.0, 0, 0],     # behind the camera
                    [1.0, 0, 2.0],    # outside the 90° FoV (45° half-angle vertically ~ 37°)
                    [3.0, 0, 0],      # beyond far = 2 m
                    [0.01, 0, 0]])    # nearer than near = 5 cm
    scene = RayScene()
    assert visible(pts, T, K, SHAPE, scene).tolist() == [True, False, False, False, False]


def test_batched_equals_single_view(hyp):
    Ts = np.stack([cam_from([np.cos(a), np.sin(a)], 30.0) for a in np.linspace(0, 2 * np.pi, 7)])
    scene = build_occlusion_scene([Box(center=MUG_POS + [0, 0.12, 0.05], extent=np.array([0.05, 0.05, 0.1]))], hyp)
    batch = visible_from_views(hyp.affordance_points, Ts, K, SHAPE, scene)
    single = np.stack([visible(hyp.affordance_points, T, K, SHAPE, scene) for T in Ts])
    np.testing.assert_array_equal(batch, single)
    assert batch.any(axis=1).sum() >= 3 and not batch.all()
