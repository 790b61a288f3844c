"""Single-view grasp proposals (atap.grasping.single_view) on synthetic one-sided views of thin parts."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from synthetic import get_mug, orbit_pose, render, top_view_pose
from atap.errors import ConfigError, PerceptionError
from atap.geometry.camera import backproject
from atap.geometry.transforms import apply
from atap.grasping.config import SingleViewConfig
from atap.grasping.gripper import hand_min_height
from atap.grasping.ranking import rank_grasps
from atap.grasping.section_geometry import (contact_alignment, cross_section_runs, narrowest_share,
                                           orientation_set, principal_axes, table_clamped_depths)
from atap.grasping.single_view import SingleViewGraspGenerator, best_per_seed, most_promising


def _view(mesh: trimesh.Trimesh, T_base_cam: np.ndarray):
    fr = render((np.asarray(mesh.vertices), np.asarray(mesh.faces)), T_base_cam)
    obs = fr.obs
    p = apply(obs.T_base_cam, backproject(obs.depth, obs.K, fr.target)[0])
    s = apply(obs.T_base_cam, backproject(obs.depth, obs.K, ~fr.target)[0])
    return obs, p, s


def _generate(mesh, T_base_cam, focus=None, frames=True, **cfg):
    obs, p, s = _view(mesh, T_base_cam)
    gen = SingleViewGraspGenerator(SingleViewConfig(**cfg))
    return gen.generate_with_info(p, s, np.random.default_rng(0), camera_positions=T_base_cam[None, :3, 3],
                                  view_ids=np.zeros(len(p), int), frames=[obs] if frames else None,
                                  focus_points=focus)


def _check_best(grasps, mesh, max_width):
    assert grasps, "no grasp proposed"
    best = grasps[0]
    d = np.abs(trimesh.proximity.signed_distance(mesh, best.contacts))
    assert np.all(d <= 0.003), f"contacts {d} m off the true surface"
    assert best.width <= max_width, f"width {best.width:.3f} m: not across the part"
    return best


def test_box_handle_15mm_seen_from_one_side():
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_translation([0.45, 0.0, 0.0075])
    grasps, info = _generate(box, orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4))
    best = _check_best(grasps, box, max_width=0.015 + 0.012 + 0.006)
    assert abs(best.closing_axis[1]) > 0.9, "closing axis should run across the 15 mm handle (y)"


def test_ring_wire_6mm_radial_grasp():
    ring = trimesh.creation.annulus(r_min=0.018, r_max=0.024, height=0.007)   # 6 mm wire, scissors-size hole
    ring.apply_translation([0.45, 0.0, 0.0035])
    grasps, _ = _generate(ring, top_view_pose(eye=np.array([0.45, 0.0, 0.30])))
    assert grasps
    top = [g for g in grasps if g.quality >= grasps[0].quality - 0.05]

    def radial(g):
        r = g.center[:2] - np.array([0.45, 0.0])
        return abs(float(g.closing_axis[:2] @ (r / np.linalg.norm(r)))) > 0.85

    wire = [g for g in top if g.width <= 0.006 + 0.012 + 0.004 and radial(g)]
    assert wire, "no top-scored radial grasp across the 6 mm wire (one finger in the loop)"
    d = np.abs(trimesh.proximity.signed_distance(ring, wire[0].contacts))
    assert np.all(d <= 0.003), f"contacts {d} m off the true surface"


def test_mug_handle_from_the_handle_side():
    rng = np.random.default_rng(3)
    V, F, aff, params = get_mug(rng)
    mug = trimesh.Trimesh(V + np.array([0.45, 0.0, 0.0]), F, process=False)
    aff = aff + np.array([0.45, 0.0, 0.0])
    center = np.array([0.45, 0.0, params["height"] / 2])
    cam = orbit_pose(center, 0.5, np.deg2rad(30), 0.35)                       # handle at +x, seen from one side
    grasps, _ = _generate(mug, cam, focus=aff)
    on = [g for g in rank_grasps(grasps, aff) if g.terms["on_affordance"]]
    assert on, "no grasp with both contacts on the handle"
    g = on[0].candidate
    d = np.abs(trimesh.proximity.signed_distance(mug, g.contacts))
    assert np.all(d <= 0.003)
    assert np.all(cKDTree(aff).query(g.contacts)[0] <= 0.01)
    assert g.width <= 0.045


def test_unknown_space_is_never_assumed_free():
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_translation([0.45, 0.0, 0.0075])
    cam = orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4)
    with_frames, _ = _generate(box, cam)
    assert with_frames and with_frames[0].info["q_known"] > 0.9
    without, info = _generate(box, cam, frames=False)          # no depth evidence: every finger sample unknown
    assert without == [] and info["n_unknown_rejected"] > 0 and "unobserved" in info["reason"]


def test_imagined_points_are_not_seeds_and_cost_score():
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_translation([0.45, 0.0, 0.0075])
    cam = orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4)
    obs, p, s = _view(box, cam)
    hidden = trimesh.sample.sample_surface(box, 3000, seed=0)[0]
    hidden = hidden[cKDTree(p).query(hidden)[0] > 0.004]
    gen = SingleViewGraspGenerator()
    kw = dict(camera_positions=cam[None, :3, 3], view_ids=np.zeros(len(p), int), frames=[obs])
    g_obs = gen.generate(p, s, np.random.default_rng(0), **kw)
    g_img, info = gen.generate_with_info(p, s, np.random.default_rng(0), imagined_points=hidden, **kw)
    assert info["n_imagined_points"] > 0 and g_img
    obs_tree = cKDTree(p)
    assert all(obs_tree.query(g.info["seed"])[0] <= 1e-4 for g in g_img)      # anchored at an observed point
    pen = [g for g in g_img if g.info["imagined_contacts"] > 0]
    assert all(g.quality <= 1.0 - SingleViewConfig().imagined_contact_penalty + 1e-9 for g in pen)
    assert len(g_obs) > 0


def test_cross_section_runs_and_narrowest_share():
    y = np.array([[-0.004, -0.002, 0.0, 0.002, 0.004, 0.02, 0.022]]).T          # (M, G = 1)
    lo, hi, ok = cross_section_runs(y, np.ones_like(y, bool), 0.002, 0.006, 0.05)
    assert ok[0] and lo[0] == pytest.approx(-0.004) and hi[0] == pytest.approx(0.006)
    lo, hi, ok = cross_section_runs(np.array([[0.01], [0.02]]), np.ones((2, 1), bool), 0.002, 0.006, 0.05)
    assert not ok[0]                                               # the seed's own bin is empty
    q = narrowest_share(np.array([0.01, 0.02, 0.03]), np.array([0, 0, 1]), np.array([0, 0, 0]))
    assert q.tolist() == [1.0, 0.5, 1.0]


def test_contact_alignment_scores_the_worse_contact_face():
    # a 2 cm section: side walls at y = ±0.01 (normals ±y) and a top face between them (normal +z)
    y = np.array([-0.01, -0.009, 0.0, 0.009, 0.01])[:, None].repeat(3, axis=1)          # (N, G = 3)
    n = np.array([[0, -1, 0], [0, -1, 0], [0, 0, 1], [0, 1, 0], [0, 1, 0]], np.float32)
    c60 = np.cos(np.deg2rad(60))
    b = np.array([[0, 1, 0], [0, c60, np.sin(np.deg2rad(60))], [0, 1, 0]], float)
    inrun = np.ones_like(y, bool)
    inrun[3:, 2] = False                     # grasp 2 saw only the left wall: its right end is the top face
    lo, hi = np.full(3, -0.01), np.array([0.01, 0.01, 0.0])
    q = contact_alignment(y, inrun, lo, hi, n, b, band=0.004)
    assert q[0] == pytest.approx(1.0) and q[1] == pytest.approx(c60, abs=1e-6)
    assert q[2] == pytest.approx(0.0)        # a top face at an end is no contact wall


def test_box_handle_seen_on_both_walls_closes_square_to_them():
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_translation([0.45, 0.0, 0.0075])
    views = [_view(box, orbit_pose(np.array([0.45, 0.0, 0.0]), az, np.deg2rad(45), 0.35))
             for az in (np.pi / 2, -np.pi / 2)]                    # one view per side wall (±y)
    p = np.concatenate([v[1] for v in views])
    cams = np.array([v[0].T_base_cam[:3, 3] for v in views])
    vids = np.concatenate([np.full(len(v[1]), i) for i, v in enumerate(views)])
    grasps = SingleViewGraspGenerator().generate(p, np.zeros((0, 3)), np.random.default_rng(0), camera_positions=cams,
                                                 view_ids=vids, frames=[v[0] for v in views])
    best = grasps[0]
    assert best.info["q_antipodal"] >= 0.9, "both walls were seen: the best grasp closes on them"
    assert abs(best.closing_axis[1]) > 0.95, f"closing axis {best.closing_axis} is not square to the walls (y)"
    oblique = [g for g in grasps if abs(g.closing_axis[1]) < 0.8]
    assert oblique and max(g.info["q_antipodal"] for g in oblique) < best.info["q_antipodal"]


def test_overlap_is_the_parts_extent_along_the_approach_between_the_fingers():
    """overlap: how far the part fills the fingers along the approach, from the points between them. It
    never exceeds the true part's extent there, a 15 mm tall handle gives more than a 4 mm tall strip, and
    q_overlap saturates at overlap_ref."""
    hand = SingleViewGraspGenerator().hand

    def overlaps(height):
        box = trimesh.creation.box([0.10, 0.015, height])
        box.apply_translation([0.45, 0.0, 0.02 + height / 2])        # raised: the hand clears the table
        grasps, _ = _generate(box, orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4),
                              table_height=-1.0)
        assert grasps
        P, _ = trimesh.sample.sample_surface(box, 20000, seed=0)
        out = []
        for g in grasps:
            x, y, z = ((P - g.T_base_grasp[:3, 3]) @ g.T_base_grasp[:3, :3]).T
            slab = ((np.abs(x) <= hand.finger_width / 2) & (np.abs(y) <= g.width / 2)
                    & (z >= -hand.finger_length) & (z <= hand.tip_extension))
            assert g.info["overlap"] <= np.ptp(z[slab]) + 0.003, "overlap beyond the true part's extent"
            assert g.info["q_overlap"] == pytest.approx(min(1.0, g.info["overlap"] / SingleViewConfig().overlap_ref))
            out.append(g.info["overlap"])
        return max(out)

    assert overlaps(0.004) < overlaps(0.015)


def test_table_depth_clamp_reaches_as_deep_as_the_table_allows_on_a_flat_ring():
    """A 7 mm ring lying flat: without the clamp every pose that would touch the table is dropped and the
    fingers reach the wire only at the shallowest depth; with it, poses are drawn back to clear the table
    by table_margin, so the fingertips end within a millimetre of that clearance and the part fills more
    of the fingers. No hand corner goes below the margin."""
    ring = trimesh.creation.annulus(r_min=0.018, r_max=0.024, height=0.007)
    ring.apply_translation([0.45, 0.0, 0.0035])
    cam = top_view_pose(eye=np.array([0.45, 0.0, 0.30]))
    plain, _ = _generate(ring, cam, table_margin=0.002)
    clamped, _ = _generate(ring, cam, table_margin=0.002, table_depth_clamp=True)
    assert plain and clamped
    hand = SingleViewGraspGenerator().hand
    low = [hand_min_height(g.T_base_grasp, g.width, hand, 0.10) for g in clamped]
    assert min(low) >= 0.002 - 1e-6, "a clamped pose goes below the table margin"
    assert min(low) <= 0.003, "no clamped pose reaches down to the table margin"
    P, _ = trimesh.sample.sample_surface(ring, 20000, seed=0)

    def true_overlap(g):         # the ring's extent along the approach between the fingertip pads
        x, y, z = ((P - g.T_base_grasp[:3, 3]) @ g.T_base_grasp[:3, :3]).T
        slab = (np.abs(x) <= hand.finger_width / 2) & (np.abs(y) <= g.width / 2) & (np.abs(z) <= hand.tip_extension)
        return float(np.ptp(z[slab])) if slab.any() else 0.0

    assert max(map(true_overlap, clamped)) > max(map(true_overlap, plain)) + 0.0015
    _check_best(clamped, ring, max_width=0.006 + 0.012 + 0.004 + 0.03)


def test_table_clamped_depths_draws_back_only_poses_below_the_floor():
    depth = np.tile([-0.007, 0.004, 0.016], 2)
    z_low = np.array([0.005, -0.006, -0.018, 0.010, 0.0, -0.003])
    new, z = table_clamped_depths(depth, z_low, np.full(6, -1.0), 0.004, -0.007, 3)
    np.testing.assert_allclose(new, [-0.007, -0.006, -0.006, -0.007, 0.0, 0.009], atol=2e-6)
    assert z[0] == 0.005 and z[1] == 0.004 and z[2] == -np.inf, "a slot ending where a shallower one ends is dropped"
    np.testing.assert_allclose(z[3:], [0.010, 0.004, 0.004])
    _, z2 = table_clamped_depths(np.array([-0.007]), np.array([0.0]), np.array([-1.0]), 0.004, -0.007, 1)
    assert z2[0] == -np.inf, "drawing back past the shallowest depth is not allowed"


def test_local_azimuth_frame_follows_a_yawed_handle():
    """azimuth_frame="local": the approaches start from the handle's own axis (GPD's local frame), so one
    near-horizontal approach runs along a handle yawed 30°, which the world frame misses; the
    generator still proposes a correct grasp with it."""
    yaw = np.deg2rad(30.0)
    axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    box = trimesh.creation.box([0.10, 0.015, 0.015])
    box.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
    box.apply_translation([0.45, 0.0, 0.0075])
    _, p, _ = _view(box, orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4))
    seed = p[np.argmin(np.linalg.norm(p - [0.45, 0.0, 0.015], axis=1))][None]   # top face, mid-handle
    t = principal_axes(p, seed, 0.02)
    assert abs(t[0] @ axis) > 0.98
    up = np.array([[0.0, 0.0, 1.0]])

    def best_alignment(tangents):
        A, _, _ = orientation_set(up, (70.0,), 1, tangents)
        h = A[0, :, :2] / np.linalg.norm(A[0, :, :2], axis=1, keepdims=True)
        return np.max(np.abs(h @ axis[:2]))

    assert best_alignment(t) > 0.99 and best_alignment(None) < 0.9
    A0, B0, _ = orientation_set(up, (0.0, 70.0), 6)
    A1, B1, _ = orientation_set(up, (0.0, 70.0), 6, np.zeros((1, 3)))     # degenerate tangent: world frame
    assert np.array_equal(A0, A1) and np.array_equal(B0, B1)
    grasps, _ = _generate(box, orbit_pose(np.array([0.45, 0.0, 0.0]), 0.3, np.deg2rad(50), 0.4),
                          azimuth_frame="local")
    best = _check_best(grasps, box, max_width=0.015 + 0.012 + 0.006)
    assert abs(best.closing_axis @ axis) < 0.5, "closing axis should run across the handle"
    with pytest.raises(ConfigError, match="azimuth_frame"):
        SingleViewConfig(azimuth_frame="camera")


def test_too_few_points_and_bad_config():
    gen = SingleViewGraspGenerator()
    with pytest.raises(PerceptionError, match="single-view grasping needs"):
        gen.generate(np.zeros((5, 3)), None, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="quality_weights"):
        SingleViewConfig(quality_weights=(1.0, 1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="tilt_deg"):
        SingleViewConfig(tilt_deg=(95.0,))


def test_hypothesis_quality_prefers_the_grasp_every_placement_supports():
    from atap.grasping.hypotheses import hypothesis_grasp_quality
    from atap.grasping.types import GraspCandidate

    def bar(y0):                                     # a 1.5 cm bar along x at y = y0 (one hypothesis' handle)
        g = np.stack(np.meshgrid(np.linspace(-0.03, 0.03, 31), np.linspace(-0.0075, 0.0075, 6),
                                 np.linspace(0.0, 0.015, 6)), -1).reshape(-1, 3)
        return g + np.array([0.45, y0, 0.0])

    def grasp(y):
        T = np.eye(4)
        T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])   # from above, closing along y
        T[:3, 3] = [0.45, y, 0.0075]
        return GraspCandidate(T_base_grasp=T, width=0.03, quality=0.9)

    both = grasp(0.0)                      # the placements agree here
    comps = [bar(0.0), bar(0.0), bar(0.025)]
    qH, q = hypothesis_grasp_quality([both, grasp(0.025)], comps, np.array([0.4, 0.4, 0.2]))
    assert q[0, 0] == q[0, 1] == 1.0 and q[0, 2] == 0.0            # third placement blocks the finger
    assert 0.0 <= qH[1] < qH[0] < 0.8        # spread penalty: below the mean 0.8; the lone placement scores 0
    agree, _ = hypothesis_grasp_quality([both], [bar(0.0)] * 3, np.ones(3) / 3)
    assert agree[0] == 1.0


def test_hypothesis_quality_needs_contact_faces_square_to_the_closing_axis():
    """With the completion's normals, q_k is the imagined shape's q_antipodal: a 1.5 cm bar whose side
    walls face the closing axis scores 1; the same points with normals of a rim or top face score 0."""
    from atap.grasping.hypotheses import hypothesis_grasp_quality
    from atap.grasping.types import GraspCandidate

    x = np.linspace(-0.03, 0.03, 31)
    z = np.linspace(0.0, 0.015, 6)
    walls = [np.stack(np.meshgrid(x, [y], z), -1).reshape(-1, 3) for y in (-0.0075, 0.0075)]
    P = np.concatenate(walls) + [0.45, 0.0, 0.0]
    side_n = np.concatenate([np.tile([0.0, -1.0, 0.0], (len(walls[0]), 1)), np.tile([0.0, 1.0, 0.0], (len(walls[1]), 1))])
    top_n = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])       # from above, closing along y
    T[:3, 3] = [0.45, 0.0, 0.0075]
    g = [GraspCandidate(T_base_grasp=T, width=0.03, quality=0.9)]
    w = np.array([0.5, 0.5])
    qH, q = hypothesis_grasp_quality(g, [P, P], w, normals=[side_n, top_n])
    np.testing.assert_allclose(q[0], [1.0, 0.0])
    assert qH[0] < 0.5                                              # the placements disagree: spread penalty
    no_normals, _ = hypothesis_grasp_quality(g, [P], w[:1], normals=[None])
    assert no_normals[0] == 1.0                                     # without normals: collision and support only


def test_part_too_low_gives_no_grasp_and_says_why():
    g = np.stack(np.meshgrid(np.linspace(0.4, 0.45, 26), np.linspace(-0.02, 0.02, 21)), -1).reshape(-1, 2)
    sticker = np.c_[g, np.full(len(g), 0.0005)]                # 0.5 mm above the table
    grasps, info = SingleViewGraspGenerator().generate_with_info(sticker, None, np.random.default_rng(0))
    assert grasps == [] and "below the table" in info["reason"]


def test_most_promising_and_best_per_seed_keep_the_best_of_each_seed():
    seed_of = np.array([0, 0, 0, 1, 1, 2])
    pre = np.array([0.1, 0.9, 0.5, 0.3, 0.8, 0.2])
    live = np.array([0, 1, 2, 3, 4])                                  # pose 5 has no section
    np.testing.assert_array_equal(most_promising(live, pre, seed_of, 2), [1, 2, 3, 4])
    np.testing.assert_array_equal(most_promising(live, pre, seed_of, 1), [1, 4])
    assert len(most_promising(live[:0], pre, seed_of, 2)) == 0
    s = np.array([0.2, 0.7, 0.6, 0.9, 0.1, 0.4])
    np.testing.assert_array_equal(best_per_seed(s, seed_of, 1), [3, 1, 5])   # one per seed, by s
    np.testing.assert_array_equal(best_per_seed(s, seed_of, 2), [3, 1, 2, 5, 4])


def _box(extent, centre):
    m = trimesh.creation.box(extent)
    m.apply_translation(centre)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_top_down_family_fits_the_hand_into_a_narrow_well():
    """A 1.2 cm fin in a well 10 cm x 25 cm (walls 25 cm tall): the hand fits only straight down with its
    palm along the well. No pose tied to the seeds' normals does; the top-down family (``n_top_down``)
    proposes it."""
    from synthetic import orbit_pose
    from atap.geometry.transforms import look_at

    fin = _box([0.03, 0.012, 0.06], [0.45, 0.0, 0.03])
    walls = ([_box([0.01, 0.26, 0.25], [0.45 + sx * 0.055, 0.0, 0.125]) for sx in (-1, 1)]
             + [_box([0.12, 0.01, 0.25], [0.45, sy * 0.13, 0.125]) for sy in (-1, 1)])
    views = [look_at([0.45, 0.0, 0.55], [0.45, 0.0, 0.0], up=(1.0, 0.0, 0.0)),
             orbit_pose(np.array([0.45, 0.0, 0.03]), np.pi / 2, np.deg2rad(78), 0.5)]
    frames, P, S, vids = [], [], [], []
    for i, T in enumerate(views):
        fr = render(fin, T, walls)
        frames.append(fr.obs)
        P.append(apply(T, backproject(fr.obs.depth, fr.obs.K, fr.target)[0]))
        S.append(apply(T, backproject(fr.obs.depth, fr.obs.K, ~fr.target)[0]))
        vids.append(np.full(len(P[-1]), i))

    def grasps(n_top_down):
        gen = SingleViewGraspGenerator(SingleViewConfig(n_top_down=n_top_down))
        return gen.generate_with_info(np.concatenate(P), np.concatenate(S), np.random.default_rng(0),
                                      camera_positions=np.array([T[:3, 3] for T in views]),
                                      view_ids=np.concatenate(vids), frames=frames)

    none, info = grasps(0)
    assert none == [] and info["n_collision_rejected"] > 0
    found, _ = grasps(18)
    assert found
    best = found[0].T_base_grasp
    assert best[:3, 2] @ [0.0, 0.0, -1.0] > 0.999, "straight down"
    assert abs(best[:3, 1] @ [0.0, 1.0, 0.0]) > np.cos(np.deg2rad(10)), "palm along the well"
    assert found[0].width < 0.012 + 0.012 + 0.006


def test_top_down_set_is_straight_down_with_horizontal_closing_axes_over_180_degrees():
    from atap.grasping.section_geometry import top_down_set

    n = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
    A, B, head = top_down_set(n, 12)
    assert A.shape == B.shape == (3, 12, 3) and head.shape == (3, 12)
    np.testing.assert_allclose(A, np.broadcast_to([0.0, 0.0, -1.0], A.shape))
    np.testing.assert_allclose(np.linalg.norm(B, axis=2), 1.0)
    np.testing.assert_allclose(np.einsum("sok,sok->so", A, B), 0.0, atol=1e-12)
    ang = np.degrees(np.arctan2(B[0, :, 1], B[0, :, 0]))
    np.testing.assert_allclose(np.diff(ang), 15.0)
    np.testing.assert_allclose(head, np.repeat([[1.0], [0.0], [0.8]], 12, axis=1))
    with pytest.raises(ConfigError, match="n_top_down"):
        SingleViewConfig(n_top_down=-1)
    with pytest.raises(ConfigError, match="top_down_checks_per_seed"):
        SingleViewConfig(top_down_checks_per_seed=0)


def test_focus_rounds_reseed_the_focus_region_until_a_grasp_lies_on_it():
    """A flat 14 cm plate on the table (no hand pose clears the table there) with a 1.5 cm fin standing on
    it, the focus on both: one draw of 4 seeds lands on the plate and gives no grasp on the focus; further
    rounds draw unused focus points until one lies on the fin, and stop at the round that found it. When
    the first draw already has one, the rounds change nothing."""
    plate = trimesh.creation.box([0.14, 0.14, 0.004])
    plate.apply_translation([0.45, 0.0, 0.002])
    fin = trimesh.creation.box([0.04, 0.015, 0.05])
    fin.apply_translation([0.45, 0.0, 0.029])
    mesh = trimesh.util.concatenate([plate, fin])
    obs, p, s = _view(mesh, orbit_pose(np.array([0.45, 0.0, 0.0]), np.pi / 2, np.deg2rad(60), 0.45))
    on_fin = cKDTree(trimesh.sample.sample_surface(fin, 4000, seed=0)[0])

    def run(focus, rounds):
        gen = SingleViewGraspGenerator(SingleViewConfig(n_seeds=4, focus_fraction=1.0, focus_rounds=rounds))
        return gen.generate_with_info(p, s, np.random.default_rng(0), camera_positions=obs.T_base_cam[None, :3, 3],
                                      view_ids=np.zeros(len(p), int), frames=[obs], focus_points=focus)

    def n_on(grasps, focus):
        return sum(bool(np.all(cKDTree(focus).query(g.contacts)[0] <= 0.01)) for g in grasps)

    one, info1 = run(p, 1)
    assert n_on(one, p) == 0 and info1["n_focus_rounds"] == 1, "the first draw should miss the fin"
    found, info = run(p, 60)
    assert info["n_focus_rounds"] > 1 and info["n_seeds"] == 4 * info["n_focus_rounds"]
    assert n_on(found, p) >= 1
    assert any(np.all(on_fin.query(g.contacts)[0] <= 0.005) for g in found), "the grasp is on the fin"
    before, _ = run(p, info["n_focus_rounds"] - 1)
    assert n_on(before, p) == 0, "the rounds stop at the first that finds one"
    fin_pts = p[on_fin.query(p)[0] <= 0.002]
    a, info_a = run(fin_pts, 1)
    b, info_b = run(fin_pts, 60)
    assert n_on(a, fin_pts) >= 1 and info_b["n_focus_rounds"] == 1
    assert [g.T_base_grasp.tolist() for g in a] == [g.T_base_grasp.tolist() for g in b]
    with pytest.raises(ConfigError):
        SingleViewConfig(focus_rounds=0)
    with pytest.raises(ConfigError):
        SingleViewConfig(focus_gate=-0.01)
