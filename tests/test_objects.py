"""Object generators, PyBullet bodies and user objects (atap.sim.objects / bodies / user_objects)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet
import pytest
import trimesh
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from atap.errors import ObjectSpecError
from atap.geometry.transforms import apply, make_T
from atap.robot import PANDA_MAX_OPENING
from atap.sim import bodies, objects
from atap.sim.objects import (AFFORDANCE_PARTS, CATEGORIES, CLUTTER_GENERATORS, PYBULLET_DATA_OBJECTS,
                              TARGET_GENERATORS, inside_convex, make_clutter, sample_surface)
from atap.sim.user_objects import load_user_objects

DATA = Path(__file__).parent / "data"
SEEDS = (0, 1, 2, 3, 4)
GENERATORS = {**TARGET_GENERATORS, **CLUTTER_GENERATORS}
FINGER = (0.010, 0.020)   # Panda fingertip: thickness x width (m)


@pytest.fixture(scope="module")
def models():
    """(generator name, seed) -> ObjectModel, built once."""
    return {(n, s): g(np.random.default_rng(s)) for n, g in GENERATORS.items() for s in SEEDS}


def _scene(meshes):
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    return scene


def dist(points, mesh):
    """(N,) unsigned distance to the surface of ``mesh``."""
    return _scene([mesh]).compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy()


def sdf(points, mesh):
    """(N,) signed distance to the union of the closed components of ``mesh`` (negative inside)."""
    q = o3d.core.Tensor(np.asarray(points, np.float32))
    return np.min([_scene([c]).compute_signed_distance(q).numpy() for c in mesh.split(only_watertight=False)], 0)


def ray_hits(meshes, origin, directions):
    """(N,) distance to the first hit of rays from ``origin`` (3,) along (N, 3) directions."""
    d = np.asarray(directions, float)
    rays = np.concatenate([np.broadcast_to(origin, d.shape), d], 1).astype(np.float32)
    return _scene(meshes).cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


def part(model, name):
    return next(p for p in model.parts if p.name == name)


def box_grid(center, extents, step=0.001):
    """(N, 3) grid filling an axis-aligned box."""
    axes = [np.linspace(c - e / 2, c + e / 2, max(2, int(round(e / step)) + 1)) for c, e in zip(center, extents)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


# ============================================================================ generators
@pytest.mark.parametrize("name", list(GENERATORS))
def test_meshes_valid_and_pieces_convex(models, name):
    for seed in SEEDS:
        m = models[name, seed]
        assert m.category in CATEGORIES and m.mass > 0
        json.dumps(m.params)
        for p in m.parts:
            assert p.visual.is_watertight and p.visual.is_winding_consistent, (name, seed, p.name)
            assert p.visual.volume > 0 and np.all(np.isfinite(p.visual.vertices))
            assert p.collision, (name, p.name)
            for piece in p.collision:
                assert piece.is_convex and piece.is_watertight and piece.volume > 1e-9, (name, seed, p.name)


@pytest.mark.parametrize("name", list(GENERATORS))
def test_object_frame_origin_at_bottom_footprint(models, name):
    for seed in SEEDS:
        v = models[name, seed].mesh.vertices
        assert abs(v[:, 2].min()) < 1e-9
        low = v[v[:, 2] < 1e-3]
        assert np.allclose((low[:, :2].min(0) + low[:, :2].max(0)) / 2, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", list(GENERATORS))
def test_collision_pieces_match_visual(models, name):
    """Pieces do not stick out of their part's visual and cover its surface (<= 2 mm)."""
    rng = np.random.default_rng(7)
    for seed in SEEDS[:3]:
        m = models[name, seed]
        for p in m.parts:
            on_pieces = np.concatenate([sample_surface(c, 200, rng) for c in p.collision])
            assert sdf(on_pieces, p.visual).max() < 0.0015, (name, seed, p.name)
        pieces = [c for p in m.parts for c in p.collision]
        on_visual = sample_surface(m.mesh, 3000, rng)
        covered = inside_convex(on_visual, pieces) | (dist(on_visual, trimesh.util.concatenate(pieces)) < 0.002)
        assert covered.mean() > 0.995, (name, seed, covered.mean())


DIM_RANGES = {   # name -> (min extents (x, y, z), max extents) in metres
    "mug": ((0.09, 0.07, 0.08), (0.14, 0.09, 0.11)),
    "knife": ((0.19, 0.018, 0.012), (0.28, 0.04, 0.02)),
    "scissors": ((0.12, 0.05, 0.006), (0.20, 0.08, 0.008)),
    "box": ((0.04, 0.04, 0.03), (0.10, 0.10, 0.12)),
    "can": ((0.05, 0.05, 0.06), (0.08, 0.08, 0.14)),
    "bottle": ((0.05, 0.05, 0.15), (0.08, 0.08, 0.24)),
    "bowl": ((0.12, 0.12, 0.045), (0.17, 0.17, 0.075)),
    "plate": ((0.15, 0.15, 0.015), (0.20, 0.20, 0.025)),
}


@pytest.mark.parametrize("name", list(GENERATORS))
def test_realistic_dimensions_and_mass(models, name):
    lo, hi = (np.array(v) for v in DIM_RANGES[name])
    for seed in SEEDS:
        m = models[name, seed]
        ext = m.mesh.extents
        assert np.all(ext >= lo - 1e-6) and np.all(ext <= hi + 1e-6), (name, seed, ext)
        assert 0.005 < m.mass < 1.0, (name, seed, m.mass)


@pytest.mark.parametrize("name", list(TARGET_GENERATORS))
def test_affordance_points_lie_on_affordance_parts(models, name):
    rng = np.random.default_rng(11)
    for seed in SEEDS:
        m = models[name, seed]
        pts = m.affordance_points
        assert pts.shape[1] == 3 and 1000 <= len(pts) <= 2000, (name, len(pts))
        aff_names = {p.name for p in m.parts if p.is_affordance}
        assert aff_names == set(AFFORDANCE_PARTS[name])
        assert dist(pts, m.affordance_mesh).max() < 0.001
        others = [p for p in m.parts if not p.is_affordance]
        d_other = np.min([dist(pts, p.visual) for p in others], axis=0)
        assert np.mean(d_other > 0.002) > 0.9, (name, seed)
        assert not inside_convex(pts, [c for p in others for c in p.collision], 0.001).any()
        # coverage: every exposed spot of the affordance surface has a GT point within 5 mm
        dense = sample_surface(m.affordance_mesh, 8000, rng)
        dense = dense[~inside_convex(dense, [c for p in others for c in p.collision], 0.0)]
        gap, _ = cKDTree(pts).query(dense)
        assert gap.max() < 0.005, (name, seed, gap.max())


def test_mug_body_fits_gripper_for_some_draws():
    diam = np.array([part(objects.make_mug(np.random.default_rng(s)), "body").visual.extents[0]
                     for s in range(30)])
    assert np.all((diam >= 0.07 - 1e-6) & (diam <= 0.09 + 1e-6))
    assert np.sum(diam <= 0.075) >= 3, diam
    assert diam.min() < PANDA_MAX_OPENING


@pytest.mark.parametrize("seed", SEEDS)
def test_mug_handle_is_a_closed_loop_with_finger_clearance(models, seed):
    m = models["mug", seed]
    c = np.array(m.params["handle_hole_center"])
    assert c[0] > m.params["outer_radius"] and abs(c[1]) < 1e-9
    finger = box_grid(c, (FINGER[0], 0.06, FINGER[1]))   # finger through the hole along y
    for p in m.parts:
        assert sdf(finger, p.visual).min() > 0.0, (seed, p.name)
    handle = [part(m, "handle").visual]
    t = ray_hits(handle, c, [[1, 0, 0], [0, 0, 1], [0, 0, -1]])
    assert np.all(t < 0.04), t                              # handle closes the loop around the hole
    assert ray_hits([m.mesh], c, [[-1, 0, 0]])[0] < 0.02     # ... against the body wall
    assert np.all(np.isinf(ray_hits([m.mesh], c, [[0, 1, 0], [0, -1, 0]])))


@pytest.mark.parametrize("seed", SEEDS)
def test_scissors_loops_admit_a_finger(models, seed):
    m = models["scissors", seed]
    for center, name in zip(np.array(m.params["loop_centers"]), ("loop_left", "loop_right")):
        finger = box_grid(center, (FINGER[1], FINGER[0], 0.03))   # finger down through the loop
        for p in m.parts:
            assert sdf(finger, p.visual).min() > 0.0, (seed, name, p.name)
        t = ray_hits([part(m, name).visual], center, [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
        assert np.all(t < 0.025), t
        assert np.all(np.isinf(ray_hits([m.mesh], center, [[0, 0, 1], [0, 0, -1]])))


def test_hollow_collision_for_mug_and_bowl(models):
    for seed in SEEDS:
        mug = models["mug", seed]
        pieces = [c for p in mug.parts for c in p.collision]
        H, R, wall = mug.params["height"], mug.params["outer_radius"], mug.params["wall"]
        cavity = np.array([[0, 0, H / 2], [R - wall - 0.002, 0, H * 0.8], [0, 0, mug.params["bottom"] + 0.002]])
        assert not inside_convex(cavity, pieces).any()
        assert not inside_convex(np.array([mug.params["handle_hole_center"]]), pieces).any()
        a = np.pi / 20   # mid-sector angle of the 20 wall pieces
        in_wall = [(R - wall / 2) * np.cos(a), (R - wall / 2) * np.sin(a), H / 2]
        assert inside_convex(np.array([in_wall, [0, 0, mug.params["bottom"] / 2]]), pieces).all()
        bowl = models["bowl", seed]
        assert not inside_convex(np.array([[0, 0, bowl.params["height"] * 0.6]]),
                                 [c for p in bowl.parts for c in p.collision]).any()


@pytest.mark.parametrize("name", list(GENERATORS))
def test_same_seed_same_model_different_seed_differs(models, name):
    a, b = models[name, 0], GENERATORS[name](np.random.default_rng(0))
    assert a.params == b.params and a.rgba == b.rgba and a.mass == b.mass
    assert np.array_equal(a.affordance_points, b.affordance_points)
    for pa, pb in zip(a.parts, b.parts, strict=True):
        assert np.array_equal(pa.visual.vertices, pb.visual.vertices)
        assert np.array_equal(pa.visual.faces, pb.visual.faces)
        for ca, cb in zip(pa.collision, pb.collision, strict=True):
            assert np.array_equal(ca.vertices, cb.vertices)
    assert models[name, 1].params != a.params and models[name, 1].rgba != a.rgba


def test_clutter_registry_and_pybullet_data_objects():
    rng = np.random.default_rng(3)
    kinds = {make_clutter(rng).name for _ in range(30)}
    assert len(kinds) >= 5
    for name in PYBULLET_DATA_OBJECTS:
        m = objects.load_pybullet_data_object(name)
        assert m.category == "toy" and len(m.affordance_points) == 0
        pieces = m.parts[0].collision
        assert pieces and all(p.is_convex for p in pieces)
        assert 0.02 <= m.mesh.extents.max() <= 0.12 and abs(m.mesh.bounds[0, 2]) < 1e-9, (name, m.mesh.extents)
    torus = objects.load_pybullet_data_object("torus")
    assert not inside_convex(np.array([[0.0, 0.0, 0.0125]]), torus.parts[0].collision).any()
    big = make_clutter(np.random.default_rng(0), "duck")
    assert 0.9 * 0.083 < big.mesh.extents.max() < 1.1 * 0.084
    with pytest.raises(ObjectSpecError, match="known"):
        make_clutter(rng, "spoon")
    with pytest.raises(ObjectSpecError, match="known"):
        objects.make_target("spoon", rng)


# ============================================================================ PyBullet bodies
@pytest.fixture
def client():
    """A private DIRECT client with gravity and a ground plane; a decoy client owns id 0 so any
    use of the pybullet module global would land in the wrong world."""
    decoy, c = BulletClient(pybullet.DIRECT), BulletClient(pybullet.DIRECT)
    c.setGravity(0, 0, -9.81)
    plane = c.createMultiBody(0, c.createCollisionShape(c.GEOM_PLANE))
    c.changeDynamics(plane, -1, lateralFriction=1.0)
    yield c
    assert decoy.getNumBodies() == 0
    c.disconnect()
    decoy.disconnect()


def settle(c, body, steps=360):
    for _ in range(steps):
        c.stepSimulation()
    return bodies.object_pose(c, body)


def tilt_deg(T):
    return float(np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0))))


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_mug_dropped_on_plane_settles_upright(client, models, seed):
    T0 = make_T(Rotation.from_euler("z", 0.3 + seed).as_matrix(), [0.4, -0.1, 0.02])
    body = bodies.spawn_object(client, models["mug", seed], T0)
    T = settle(client, body)
    assert tilt_deg(T) < 2.0
    assert -0.0005 < T[2, 3] < 0.003
    assert np.linalg.norm(T[:2, 3] - T0[:2, 3]) < 0.005
    assert np.linalg.norm(client.getBaseVelocity(body)[0]) < 1e-3


def test_mug_collision_keeps_handle_hole_and_cavity(client, models):
    m = models["mug", 0]
    T = make_T(Rotation.from_euler("z", 0.8).as_matrix(), [0.5, 0.1, 0.0])
    body = bodies.spawn_object(client, m, T, fixed=True)
    hole = apply(T, m.params["handle_hole_center"])[0]
    y = T[:3, 1]
    assert client.rayTest((hole - 0.1 * y).tolist(), (hole + 0.1 * y).tolist())[0][0] == -1
    R, H = m.params["outer_radius"], m.params["height"]
    mid_handle = apply(T, [R + m.params["handle_gap_x"] + m.params["handle_thickness"] / 2, 0, hole[2]])[0]
    hit = client.rayTest((mid_handle - 0.1 * y).tolist(), (mid_handle + 0.1 * y).tolist())[0]
    assert hit[0] == body                                   # the handle itself is solid
    top, bottom = apply(T, [[0, 0, H + 0.05], [0, 0, -0.05]])
    hit = client.rayTest(top.tolist(), bottom.tolist())[0]
    assert hit[0] == body and abs(hit[3][2] - m.params["bottom"]) < 0.003   # inside bottom, not the rim
    finger = client.createCollisionShape(client.GEOM_BOX, halfExtents=[FINGER[0] / 2, 0.04, FINGER[1] / 2])
    R_f = T[:3, :3]
    q = Rotation.from_matrix(R_f).as_quat().tolist()
    probe = client.createMultiBody(0, finger, -1, hole.tolist(), q)
    assert min((p[8] for p in client.getClosestPoints(body, probe, 0.05)), default=1.0) > 0.0
    client.resetBasePositionAndOrientation(probe, mid_handle.tolist(), q)
    assert min(p[8] for p in client.getClosestPoints(body, probe, 0.05)) < 0.0


@pytest.mark.parametrize("name", ("knife", "scissors"))
def test_flat_targets_settle_and_scissors_loops_stay_open(client, models, name):
    m = models[name, 1]
    T0 = make_T(Rotation.from_euler("z", 1.1).as_matrix(), [0.45, 0.0, 0.01])
    body = bodies.spawn_object(client, m, T0)
    T = settle(client, body)
    assert tilt_deg(T) < 3.0 and abs(T[2, 3]) < 0.004
    if name == "knife":   # the centre of mass lies over the handle, so the blade stays clear
        for seed in SEEDS:
            knife = models["knife", seed]
            assert bodies.mass_properties(knife).com[0] < part(knife, "handle").visual.bounds[1, 0]
    if name == "scissors":
        for c in apply(T, m.params["loop_centers"]):
            hit = client.rayTest((c + [0, 0, 0.05]).tolist(), (c - [0, 0, 0.0005]).tolist())[0]
            assert hit[0] == -1                              # straight through the loop's hole


def test_spawn_is_deterministic(models):
    poses = []
    for _ in range(2):
        c = BulletClient(pybullet.DIRECT)
        c.setGravity(0, 0, -9.81)
        c.createMultiBody(0, c.createCollisionShape(c.GEOM_PLANE))
        T0 = make_T(Rotation.from_euler("xyz", [0.4, 0.2, 0.1]).as_matrix(), [0.3, 0.0, 0.06])
        body = bodies.spawn_object(c, models["mug", 2], T0)
        poses.append(settle(c, body, 240))
        c.disconnect()
    assert np.array_equal(poses[0], poses[1])


def test_pose_roundtrip_mass_properties_and_cache(client, models):
    m = models["mug", 3]
    cache = bodies.ShapeCache()
    T = make_T(Rotation.from_euler("xyz", [0.1, -0.2, 0.7]).as_matrix(), [0.3, 0.2, 0.3])
    b1 = bodies.spawn_object(client, m, T, cache=cache)
    assert np.allclose(bodies.object_pose(client, b1), T, atol=1e-6)
    T2 = make_T(t=[0.1, 0.1, 0.2])
    bodies.set_object_pose(client, b1, T2)
    assert np.allclose(bodies.object_pose(client, b1), T2, atol=1e-6)
    b2 = bodies.spawn_object(client, m, T, cache=cache)
    assert len(cache.shapes) == 1
    assert [d[1:] for d in client.getCollisionShapeData(b1, -1)] == [d[1:] for d in client.getCollisionShapeData(b2, -1)]
    assert client.getDynamicsInfo(b1, -1)[0] == pytest.approx(m.mass)
    mp = bodies.mass_properties(m)
    assert mp.com[0] > 0.002                                # the handle pulls the COM toward +x
    box = objects.make_box(np.random.default_rng(0))
    mb, (x, y, z) = bodies.mass_properties(box), box.params["size"]
    expected = box.mass / 12 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    assert np.allclose(np.sort(mb.inertia_diagonal), np.sort(expected), rtol=1e-6)
    fixed = bodies.spawn_object(client, box, make_T(t=[0.0, 0.5, 0.5]), fixed=True)
    assert np.allclose(settle(client, fixed, 60)[:3, 3], [0.0, 0.5, 0.5])
    for model in (box, objects.make_can(np.random.default_rng(1)), models["bowl", 0]):   # no stale shapes
        b = bodies.spawn_object(client, model, make_T(t=[1.0, 1.0, 1.0]), fixed=True)
        lo, hi = (np.array(v) for v in client.getAABB(b))
        assert np.allclose(hi - lo, model.mesh.extents, atol=0.008)   # AABB: margin + contact threshold


# ============================================================================ user objects
@pytest.fixture(scope="module")
def user_models():
    return load_user_objects(DATA / "user_objects.yaml")


def test_user_yaml_loads(user_models, client):
    mug, block = user_models
    assert (mug.name, mug.category, mug.mass) == ("test_mug", "mug", 0.3)
    assert block.category == "clutter" and np.allclose(block.mesh.extents, [0.06, 0.04, 0.03], atol=1e-6)
    assert 1000 <= len(mug.affordance_points) <= 2000
    assert dist(mug.affordance_points, mug.affordance_mesh).max() < 0.001
    assert np.linalg.norm(mug.affordance_points[:, :2], axis=1).min() > 0.04 - 0.001  # on the handle
    for m in user_models:
        pieces = [c for p in m.parts for c in p.collision]
        assert len(pieces) >= 2 and all(p.is_convex for p in pieces)
    pieces = [c for p in mug.parts for c in p.collision]
    assert not inside_convex(np.array([[0.04 + 0.015, 0, 0.05], [0, 0, 0.05]]), pieces).any()   # hole, cavity
    body = bodies.spawn_object(client, mug, make_T(t=[0.4, 0.0, 0.01]))
    assert tilt_deg(settle(client, body)) < 2.0


def test_user_collision_mesh_is_used(tmp_path, user_models):
    pieces = [c for p in user_models[0].parts for c in p.collision]
    lines, off = [], 1
    for i, piece in enumerate(pieces):
        lines += [f"o p{i}"] + [f"v {x} {y} {z}" for x, y, z in piece.vertices]
        lines += [f"f {a} {b} {c}" for a, b, c in piece.faces + off]
        off += len(piece.vertices)
    (tmp_path / "col.obj").write_text("\n".join(lines))
    for f in ("mug.obj", "mug_handle.ply"):
        shutil.copy(DATA / f, tmp_path / f)
    (tmp_path / "u.yaml").write_text("objects:\n  - {name: m, category: mug, mesh: mug.obj, "
                                     "affordance_mesh: mug_handle.ply, collision_mesh: col.obj}\n")
    (m,) = load_user_objects(tmp_path / "u.yaml")
    assert sum(len(p.collision) for p in m.parts) == len(pieces)


def _entry(**kw):
    base = {"name": "m", "category": "mug", "mesh": "mug.obj", "affordance_mesh": "mug_handle.ply"}
    base.update(kw)
    return "objects:\n  - " + json.dumps({k: v for k, v in base.items() if v is not ...}) + "\n"


ERROR_CASES = {
    "missing mesh file": (_entry(mesh="nope.obj"), r"mesh file not found: .*nope\.obj"),
    "unreadable mesh": (_entry(mesh="garbage.obj"), r"mesh is empty or unreadable.*garbage\.obj"),
    "unparsable mesh": (_entry(mesh="garbage.ply"), r"cannot read mesh .*garbage\.ply"),
    "unsupported format": (_entry(mesh="mug.fbx"), r"unsupported format '\.fbx'"),
    "empty affordance": (_entry(affordance_mesh="verts_only.obj"), r"affordance_mesh is empty"),
    "affordance off mesh": (_entry(affordance_mesh="handle_moved.ply"), r"not on the object mesh: \d+%"),
    "unknown category": (_entry(category="spoon"), r"unknown category 'spoon'; known categories: .*'mug'"),
    "target needs affordance": (_entry(affordance_mesh=...), r"needs an 'affordance_mesh'"),
    "negative scale": (_entry(scale=-1), r"'scale' must be a positive finite number, got -1"),
    "text scale": (_entry(scale="big"), r"'scale' must be a positive"),
    "zero mass": (_entry(mass=0), r"'mass' must be a positive"),
    "wrong units": (_entry(scale=100), r"outside .* metres"),
    "missing keys": (_entry(mesh=..., name=...), r"missing required key\(s\) \['name', 'mesh'\]"),
    "unknown key": (_entry(colour="red"), r"unknown key\(s\) \['colour'\]"),
    "bad rgba": (_entry(rgba=[1, 0]), r"'rgba' must be"),
    "no objects list": ("things: []\n", r"top-level 'objects:'"),
    "empty objects": ("objects: []\n", r"non-empty list"),
    "not yaml": ("objects: [\n", r"not valid YAML"),
    "entry not mapping": ("objects:\n  - mug.obj\n", r"must be a mapping"),
    "duplicate names": ("objects:\n" + "".join(_entry(category="clutter", affordance_mesh=...)[9:] for _ in "ab"),
                        r"duplicate name 'm'"),
}


@pytest.fixture
def spec_dir(tmp_path):
    for f in ("mug.obj", "mug_handle.ply"):
        shutil.copy(DATA / f, tmp_path / f)
    shutil.copy(DATA / "mug.obj", tmp_path / "mug.fbx")
    (tmp_path / "garbage.obj").write_text("this is not a mesh\n")
    (tmp_path / "garbage.ply").write_text("ply\nformat nonsense\n")
    (tmp_path / "verts_only.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    moved = trimesh.load(DATA / "mug_handle.ply")
    moved.apply_translation([0.05, 0.0, 0.0])
    moved.export(tmp_path / "handle_moved.ply")
    return tmp_path


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_user_yaml_errors(spec_dir, case):
    text, pattern = ERROR_CASES[case]
    path = spec_dir / "objects.yaml"
    path.write_text(text)
    with pytest.raises(ObjectSpecError, match=pattern) as info:
        load_user_objects(path)
    assert str(path.resolve()) in str(info.value)


def test_user_yaml_missing_file_names_resolved_path(spec_dir):
    with pytest.raises(ObjectSpecError, match="user object file not found") as info:
        load_user_objects(spec_dir / "absent.yaml")
    assert str((spec_dir / "absent.yaml").resolve()) in str(info.value)
    (spec_dir / "objects.yaml").write_text(_entry(mesh="sub/nope.obj"))
    with pytest.raises(ObjectSpecError) as info:
        load_user_objects(spec_dir / "objects.yaml")
    assert str((spec_dir / "sub" / "nope.obj").resolve()) in str(info.value)
