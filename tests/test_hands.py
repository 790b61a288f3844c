"""The hand models the grasps are planned for (``atap.grasping.gripper.HANDS``, ``ATAPConfig.hand``)."""

from __future__ import annotations

import importlib.util
import os
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from atap.episode.config import ATAPConfig
from atap.episode.session import grasp_generator_for
from atap.errors import ConfigError
from atap.grasping.config import SingleViewConfig
from atap.grasping.gripper import HANDS, PANDA_HAND, PANDA_V2_HAND, points_in_gripper
from atap.grasping.registry import make_grasp_generator
from atap.grasping.single_view import SingleViewGraspGenerator
from atap.robot import T_HAND_GRASP
from atap.sim.backends import BACKEND_HANDS
from synthetic import orbit_pose, render
from atap.geometry.camera import backproject
from atap.geometry.transforms import apply, invert

_MS = importlib.util.find_spec("mani_skill")
PANDA_V2_URDF = (os.path.join(os.path.dirname(_MS.origin), "assets", "robots", "panda", "panda_v2.urdf")
                 if _MS is not None else None)


def _rpy_x(r: float) -> np.ndarray:
    c, s = np.cos(r), np.sin(r)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _finger_box_corners(urdf: str, link: str) -> np.ndarray:
    """(B·8, 3) corners of the collision boxes of ``link`` in its own frame (rotations about x only)."""
    root = ET.parse(urdf).getroot()
    node = next(n for n in root.iter("link") if n.get("name") == link)
    out = []
    for col in node.iter("collision"):
        o = col.find("origin")
        xyz = np.array([float(v) for v in o.get("xyz").split()])
        rpy = [float(v) for v in o.get("rpy").split()]
        assert rpy[1] == 0 and rpy[2] == 0
        size = np.array([float(v) for v in col.find("geometry/box").get("size").split()])
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        out.append((signs * size / 2) @ _rpy_x(rpy[0]).T + xyz)
    return np.concatenate(out)


@pytest.mark.skipif(_MS is None, reason="ManiSkill3 (extra 'maniskill') is not installed: no panda_v2.urdf to check")
def test_panda_v2_model_covers_the_urdf_collision_geometry():
    """Every corner of panda_v2's finger collision boxes and every vertex of its hand mesh, placed by the
    URDF joints at a 4 cm opening, lies in PANDA_V2_HAND's boxes or between its pads; the rubber tips
    are its finger boxes (the part of the finger that touches)."""
    w, z_hand = 0.04, -T_HAND_GRASP[2, 3]
    left = _finger_box_corners(PANDA_V2_URDF, "panda_leftfinger") + [0.0, w / 2, 0.0584 + z_hand]
    right = _finger_box_corners(PANDA_V2_URDF, "panda_rightfinger") + [0.0, -w / 2, 0.0584 + z_hand]
    mesh = os.path.join(os.path.dirname(PANDA_V2_URDF), "franka_description", "meshes", "collision", "hand.stl")
    hand = trimesh.load(mesh, force="mesh").vertices + [0.0, 0.0, z_hand]
    pts = np.concatenate([left, right])
    nudge = -1e-4 * np.sign(pts)
    nudge[:, 1] = -1e-4 * np.sign(pts[:, 1]) * np.where(np.abs(pts[:, 1]) < w / 2 + 1e-3, -1, 1)
    m = points_in_gripper(pts + nudge, np.eye(4), w, PANDA_V2_HAND)
    inside = m["collision"] | m["closing"]
    assert inside.all(), f"{(~inside).sum()} finger box corners outside the model, e.g. {pts[~inside][:3]}"
    assert points_in_gripper(hand - 1e-4 * np.sign(hand), np.eye(4), w, PANDA_V2_HAND)["palm"].all()
    tips = np.abs(pts[:, 2]) <= 0.0095 + 1e-6
    assert tips.any() and m["fingers"][tips].all()


def test_panda_v2_touches_only_with_its_tips():
    """Between the fingers, only the tip region is where the part is held (closing); just outside the
    opening behind the tips, panda_v2's finger stands back (no collision) where PyBullet's hull does not."""
    w = 0.03
    deep_between = np.array([[0.0, 0.0, -0.02]])
    behind_tip = np.array([[0.0, w / 2 + 0.004, -0.02]])
    assert points_in_gripper(deep_between, np.eye(4), w, PANDA_HAND)["closing"].all()
    assert not points_in_gripper(deep_between, np.eye(4), w, PANDA_V2_HAND)["closing"].any()
    assert points_in_gripper(behind_tip, np.eye(4), w, PANDA_HAND)["collision"].all()
    assert not points_in_gripper(behind_tip, np.eye(4), w, PANDA_V2_HAND)["collision"].any()
    assert points_in_gripper(deep_between, np.eye(4), w, PANDA_V2_HAND)["between"].all()


def test_closing_sweeps_the_recessed_base_not_the_flush_finger():
    """A finger closing by 6 mm sweeps panda_v2's recessed base over a point 3 mm outside the opening;
    PyBullet's flush finger model is the same with or without the sweep (its rows do not change)."""
    w, p = 0.03, np.array([[0.0, 0.03 / 2 + 0.003, -0.02]])
    assert not points_in_gripper(p, np.eye(4), w, PANDA_V2_HAND)["collision"].any()
    assert points_in_gripper(p, np.eye(4), w, PANDA_V2_HAND, closing_travel=0.006)["collision"].all()
    assert _bounds(w, PANDA_HAND, 0.006) == _bounds(w, PANDA_HAND, 0.0)


def _bounds(w, hand, travel):
    from atap.grasping.gripper import _box_bounds

    return {k: tuple(tuple(float(c) for c in corner) for corner in box)
            for k, box in _box_bounds(w / 2, hand, 0.002, 0.1, travel).items()}


def _grasp_z_of_contacts(grasps) -> np.ndarray:
    return np.concatenate([(apply(invert(g.T_base_grasp), g.contacts))[:, 2] for g in grasps])


def test_single_view_contacts_lie_on_the_hands_contact_region():
    """On a 5 cm tall, 8 mm thick plate seen from above, panda_v2's grasps hold the plate between their tips
    (every contact within contact_depth of the fingertip centre); the PyBullet hand's run deeper."""
    plate = trimesh.creation.box([0.10, 0.008, 0.05])
    plate.apply_translation([0.45, 0.0, 0.025])
    eye = orbit_pose(np.array([0.45, 0.0, 0.02]), np.deg2rad(70), np.deg2rad(45), 0.45)
    fr = render((np.asarray(plate.vertices), np.asarray(plate.faces)), eye)
    obs = fr.obs
    p = apply(obs.T_base_cam, backproject(obs.depth, obs.K, fr.target)[0])
    s = apply(obs.T_base_cam, backproject(obs.depth, obs.K, ~fr.target)[0])
    zs = {}
    for name in ("panda", "panda_v2"):
        gen = SingleViewGraspGenerator(SingleViewConfig(), HANDS[name])
        grasps, _ = gen.generate_with_info(p, s, np.random.default_rng(0), camera_positions=eye[None, :3, 3],
                                           view_ids=np.zeros(len(p), int), frames=[obs])
        assert grasps, f"no grasp for {name}"
        zs[name] = _grasp_z_of_contacts(grasps)
    assert zs["panda_v2"].min() >= -PANDA_V2_HAND.contact_depth - 1e-6
    assert zs["panda"].min() < -PANDA_V2_HAND.contact_depth - 0.005


def test_hand_names_are_checked_and_auto_takes_the_worlds():
    with pytest.raises(ConfigError, match="panda_v2"):
        ATAPConfig.from_dict({"hand": "robotiq"})
    with pytest.raises(ConfigError, match="known hands"):
        make_grasp_generator("single-view", "robotiq")
    assert make_grasp_generator("single-view", "panda_v2").hand is PANDA_V2_HAND
    from atap.episode.methods import build_method

    for backend, hand in (("pybullet", PANDA_HAND), ("maniskill3", PANDA_V2_HAND)):
        world = SimpleNamespace(cfg=SimpleNamespace(backend=backend))
        atap = build_method("atap", ATAPConfig(), world, None)
        assert HANDS[atap.config.hand] is hand
        assert grasp_generator_for(atap.config).hand is hand
    assert HANDS[build_method("atap", ATAPConfig(hand="panda"), SimpleNamespace(
        cfg=SimpleNamespace(backend="maniskill3")), None).config.hand] is PANDA_HAND


def test_the_perceived_checker_tests_the_planned_hand():
    """build_method hands the feasibility checker the hand the grasps are planned for: a clutter point
    beside the fingertip, 12 mm off the closing plane, blocks PyBullet's 22 mm wide finger, not
    panda_v2's 17.5 mm tip."""
    from atap.episode.methods import build_method

    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.2]
    for backend, blocked in (("pybullet", True), ("maniskill3", False)):
        world = SimpleNamespace(cfg=SimpleNamespace(backend=backend))
        checker = build_method("atap", ATAPConfig(), world, None).robot
        assert checker.hand is HANDS[BACKEND_HANDS[backend]]
        w = 0.03 + checker.open_margin
        checker.update_scene(np.zeros((0, 3)), (T[:3, :3] @ [0.012, w / 2 + 0.005, 0.0]) + T[:3, 3][None], ())
        assert bool(checker._hands_hit(T[None], 0.03, 0.0)[0]) is blocked


def test_replay_and_ros_checkers_take_the_configs_hand():
    """``robot_for`` (recordings, bag replay, the ROS node) builds the perceived checker for the hand named."""
    from atap.episode.recording import robot_for

    assert robot_for("perceived").hand is PANDA_HAND
    assert robot_for("perceived", ATAPConfig(hand="panda_v2").planned_hand).hand is PANDA_V2_HAND
