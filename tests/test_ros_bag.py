"""ROS bag replay (atap.ros): bags written with rosbags' own writers from a simulated episode replay to the
live session's decisions; TF interpolation, approximate sync, decoding and the typed errors."""

from __future__ import annotations

import io
import json
import struct
import sys

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

rosbags = pytest.importorskip("rosbags", reason="the ros extra is not installed (pip install -r requirements-ros.lock)")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from atap.cli import main as cli_main  # noqa: E402
from atap.episode.recording import load_recording, plan_from_recording, record_episode  # noqa: E402
from atap.ros.convert import plan_from_bag  # noqa: E402
from atap.errors import AtapError, MissingDependencyError  # noqa: E402
from atap.ros.bag import read_frames  # noqa: E402
from atap.ros.decode import decode_color, decode_depth  # noqa: E402
from atap.ros.errors import BagError, BagSyncError, BagTopicError, CorruptBagError, TransformError, \
    TransformExtrapolationError, UnsupportedEncodingError  # noqa: E402
from atap.ros.options import BagSpec  # noqa: E402
from atap.ros.sync import approximate_sync  # noqa: E402
from atap.ros.tf import TFBuffer, transform  # noqa: E402

S = 1_000_000_000
T0 = 1_700_000_000 * S + 123_456_789
MASKS = "/atap/masks"
#: panda_hand -> camera_link (a mount) and camera_link -> camera_color_optical_frame (REP 103 optical axes).
T_HAND_LINK = transform([0.05, -0.0175, 0.07], Rotation.from_euler("xyz", [0.0, -1.2, 0.1]).as_quat())
T_LINK_OPT = transform([0.0, 0.015, 0.0], Rotation.from_euler("xyz", [-np.pi / 2, 0, -np.pi / 2]).as_quat())


def _tq(T):
    return T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()


class BagWriter:
    """Messages of one ROS distro (ROS 1 noetic / ROS 2 humble) written by rosbags' writers."""

    def __init__(self, path, kind: str):
        self.ros1 = kind == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if self.ros1:
            tf_msg = get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
            self.ts.register(tf_msg)          # not in rosbags' noetic store
            self.w = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.w = Writer2(path, version=9, storage_plugin=plugin)
        self.w.open()
        self.conns, self.queue = {}, []

    def msg(self, typ, **kw):
        return self.ts.types[typ](**kw)

    def header(self, t, frame):
        stamp = self.msg("builtin_interfaces/msg/Time", sec=t // S, nanosec=t % S)
        extra = {"seq": 0} if self.ros1 else {}
        return self.msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame, **extra)

    def put(self, topic, typ, t, msg, latency=1_000_000):
        self.queue.append((t + latency, topic, typ, msg))

    def image(self, topic, t, arr, encoding):
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        self.put(topic, "sensor_msgs/msg/Image", t, self.msg(
            "sensor_msgs/msg/Image", header=self.header(t, "camera_color_optical_frame"), height=h, width=w,
            encoding=encoding, is_bigendian=0, step=arr.nbytes // h, data=arr.view(np.uint8).reshape(-1)))

    def compressed(self, topic, t, data: bytes, fmt):
        self.put(topic, "sensor_msgs/msg/CompressedImage", t, self.msg(
            "sensor_msgs/msg/CompressedImage", header=self.header(t, "camera_color_optical_frame"), format=fmt,
            data=np.frombuffer(data, np.uint8)))

    def info(self, topic, t, K, w, h):
        roi = self.msg("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        P = np.hstack([K, np.zeros((3, 1))]).reshape(-1)
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        mats = dict(zip(names, (np.zeros(5), np.asarray(K, float).reshape(-1), np.eye(3).reshape(-1), P)))
        self.put(topic, "sensor_msgs/msg/CameraInfo", t, self.msg(
            "sensor_msgs/msg/CameraInfo", header=self.header(t, "camera_color_optical_frame"), height=h, width=w,
            distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **mats))

    def tf(self, topic, t, edges):
        """edges: [(parent, child, T (4, 4))] in one TFMessage stamped t."""
        out = []
        for parent, child, T in edges:
            p, q = _tq(T)
            tr = self.msg("geometry_msgs/msg/Transform",
                          translation=self.msg("geometry_msgs/msg/Vector3", x=p[0], y=p[1], z=p[2]),
                          rotation=self.msg("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3]))
            out.append(self.msg("geometry_msgs/msg/TransformStamped", header=self.header(t, parent),
                                child_frame_id=child, transform=tr))
        self.put(topic, "tf2_msgs/msg/TFMessage", t, self.msg("tf2_msgs/msg/TFMessage", transforms=out))

    def close(self):
        for when, topic, typ, msg in sorted(self.queue, key=lambda x: x[0]):
            if topic not in self.conns:
                self.conns[topic] = self.w.add_connection(topic, typ, typestore=self.ts)
            raw = self.ts.serialize_ros1(msg, typ) if self.ros1 else self.ts.serialize_cdr(msg, typ)
            self.w.write(self.conns[topic], when, raw)
        self.w.close()


def _png(arr) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def write_episode_bag(path, kind, frames, labels, color="rgb8", depth="32FC1", masks=True, drop=(),
                      depth_offset=4_000_000, static_parent="panda_hand"):
    """A bag of the recorded frames as an eye-in-hand RealSense would publish them: frame i's images at
    t_i = T0 + 1 s + 2 i s (depth 4 ms and masks 2 ms later), /tf panda_link0 -> panda_hand sampled 7 ms
    before and 5 ms after each frame and once mid-way between frames, and two static links on /tf_static.
    Also a colour image without depth (dropped by the sync) and an extra frame before the first /tf sample
    (skipped). drop: roles of the default streams to leave out; depth_offset: ns from a colour image's stamp
    to its depth image's; static_parent: the parent frame of camera_link on /tf_static."""
    b = BagWriter(path, kind)
    d = BagSpec()
    T_hand_opt = T_HAND_LINK @ T_LINK_OPT
    if "tf_static" not in drop:
        b.tf("/tf_static", T0, [(static_parent, "camera_link", T_HAND_LINK),
                                ("camera_link", "camera_color_optical_frame", T_LINK_OPT)])

    def put_color(t, rgb):
        if color == "bgr8":
            b.image(d.color, t, rgb[..., ::-1], "bgr8")
        elif color == "png":
            b.compressed(d.color, t, _png(rgb), "rgb8; png compressed bgr8")
        else:
            b.image(d.color, t, rgb, color)               # rgb8, or an unsupported encoding for the error

    def put_frame(t, obs, lab):
        h, w = obs.depth.shape
        put_color(t, obs.rgb)
        if "depth" not in drop:
            td = t + depth_offset
            if depth == "32FC1":
                b.image(d.depth, td, obs.depth.astype(np.float32), "32FC1")
            else:
                mm = np.where(np.isfinite(obs.depth), np.round(obs.depth * 1000), 0).astype(np.uint16)
                if depth == "16UC1":
                    b.image(d.depth, td, mm, "16UC1")
                else:
                    b.compressed(d.depth, td, struct.pack("<iff", 0, 0.0, 0.0) + _png(mm), "16UC1; compressedDepth png")
        b.info(d.info, t, obs.K, w, h)
        if masks:
            b.image(MASKS, t + 2_000_000, lab.astype(np.uint16), "mono16")

    put_frame(T0 + S // 2, frames[-1], labels[-1])              # before the first /tf sample: skipped
    hand = [obs.T_base_cam @ np.linalg.inv(T_hand_opt) for obs in frames]
    for i, (obs, lab) in enumerate(zip(frames, labels)):
        t = T0 + S + 2 * i * S
        put_frame(t, obs, lab)
        put_color(t + S // 2, obs.rgb)                    # no depth partner
        if "tf" not in drop:
            b.tf("/tf", t - 7_000_000, [("panda_link0", "panda_hand", hand[i])])
            b.tf("/tf", t + 5_000_000, [("panda_link0", "panda_hand", hand[i])])
            if i + 1 < len(frames):
                a, c = Rotation.from_matrix([hand[i][:3, :3], hand[i + 1][:3, :3]])
                mid = transform((hand[i][:3, 3] + hand[i + 1][:3, 3]) / 2, (a * (a.inv() * c) ** 0.5).as_quat())
                b.tf("/tf", t + S, [("panda_link0", "panda_hand", mid)])
    b.close()
    return path


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """(recording dir, frames, label images, live decision dict) of a 2-frame simulated mug-pour episode."""
    out = record_episode("mug-pour", 2, tmp_path_factory.mktemp("rec") / "rec", steps=2)
    meta, frames, labels = load_recording(out)
    return out, meta, frames, labels, json.loads((out / "live_decision.json").read_text())


def _plan_lines(capsys, bag, *extra, instruction="pour some water"):
    capsys.readouterr()
    rc = cli_main(["plan", "--bag", str(bag), "--instruction", instruction, *extra])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return [json.loads(line) for line in cap.out.splitlines()], cap.err


def _same_decision(got, live):
    assert got["decision"] == live["decision"]
    key = "T_base_cam" if live["decision"] == "view" else "T_base_grasp"
    assert np.allclose(np.array(got[key], float), np.array(live[key], float), atol=1e-6)
    if live["decision"] == "grasp":
        assert got["ok"] == live["ok"] and abs(got["width"] - live["width"]) < 1e-9


def _cli_error(capsys, bag, *extra):
    """`atap plan --bag` exits 2 with one line on stderr, `error: TypeName: ...`; that line."""
    capsys.readouterr()
    rc = cli_main(["plan", "--bag", str(bag), "--instruction", "pour some water", *extra])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "", (rc, cap.out)
    assert cap.err.endswith("\n") and cap.err.count("\n") == 1 and cap.err.startswith("error: "), cap.err
    return cap.err.strip()


@pytest.mark.parametrize("kind,name,color", [("ros1", "ep.bag", "rgb8"), ("mcap", "ep_mcap", "png"),
                                             ("sqlite3", "ep_db3", "bgr8")])
def test_plan_bag_matches_live_session(tmp_path, capsys, episode, kind, name, color):
    _, _, frames, labels, live = episode
    bag = write_episode_bag(tmp_path / name, kind, frames, labels, color=color, depth="32FC1")
    if kind != "ros1":     # a ROS 2 bag's storage file stands for its directory
        bag = bag / f"{name}.{'mcap' if kind == 'mcap' else 'db3'}"
    lines, err = _plan_lines(capsys, bag, "--masks-topic", MASKS)
    assert [ln["frame"] for ln in lines] == [0, 1]                   # one line per synchronized frame
    assert abs(lines[0]["stamp"] - (T0 + S) * 1e-9) < 1e-6
    assert lines[0]["decision"] == "view"
    _same_decision(lines[-1], live)
    assert "skipped 1 of 3 synchronized frames outside the TF samples" in err
    assert "2 of 5 colour images had no depth/masks partner" in err


def test_bag_frames_carry_the_recorded_data(tmp_path, episode):
    _, _, frames, labels, _ = episode
    bag = write_episode_bag(tmp_path / "ep.bag", "ros1", frames, labels)
    got = list(read_frames(bag, BagSpec(masks=MASKS, ee_frame="panda_hand")))
    assert len(got) == 2
    for f, obs, lab in zip(got, frames, labels):
        assert f.obs.sim is None
        assert np.array_equal(f.obs.rgb, obs.rgb) and np.array_equal(f.labels, lab)
        assert np.array_equal(f.obs.depth, obs.depth, equal_nan=True)
        assert np.allclose(f.obs.K, obs.K) and np.allclose(f.obs.T_base_cam, obs.T_base_cam, atol=1e-9)
        assert np.allclose(f.obs.T_base_ee @ T_HAND_LINK @ T_LINK_OPT, obs.T_base_cam, atol=1e-9)


@pytest.mark.parametrize("depth", ["16UC1", "compressedDepth"])
def test_millimetre_depth_within_half_a_millimetre(tmp_path, capsys, recorded, depth):
    """Depth in millimetres (16UC1, compressedDepth) is within half a millimetre and plans to the live decision,
    on an episode that grasps on its second frame (knife-cut 3). Not every episode's stop survives half a
    millimetre: mug-pour 2's second frame verifies with millimetre depth and not with the float depth."""
    rec = recorded("knife-cut", 3)
    meta, frames, labels = load_recording(rec)
    live = json.loads((rec / "live_decision.json").read_text())
    bag = write_episode_bag(tmp_path / "mm", "sqlite3", frames, labels, depth=depth)
    got = list(read_frames(bag, BagSpec(masks=MASKS)))
    for f, obs in zip(got, frames):
        assert np.array_equal(np.isnan(f.obs.depth), np.isnan(obs.depth))
        assert np.nanmax(np.abs(f.obs.depth - obs.depth)) <= 0.0005 + 1e-6
    lines, _ = _plan_lines(capsys, bag, "--masks-topic", MASKS, instruction=meta["instruction"])
    assert [ln["frame"] for ln in lines] == [0, 1] and lines[-1]["decision"] == live["decision"] == "grasp"


def test_record_from_bag_then_plan_matches_live(tmp_path, capsys, episode):
    _, meta, frames, labels, live = episode
    bag = write_episode_bag(tmp_path / "ep.bag", "ros1", frames, labels)
    out = tmp_path / "from_bag"
    assert cli_main(["record", "--from-bag", str(bag), str(out), "--instruction", meta["instruction"],
                     "--masks-topic", MASKS]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1]) == {"recording": str(out), "frames": 2}
    _same_decision(plan_from_recording(out).to_dict(), live)


def test_geometric_segmenter_without_masks_topic(tmp_path, capsys, episode):
    rec, _, frames, labels, _ = episode
    bag = write_episode_bag(tmp_path / "ep.bag", "ros1", frames, labels, masks=False)
    lines, _ = _plan_lines(capsys, bag)
    meta = json.loads((rec / "episode.json").read_text())
    nomask = tmp_path / "nomask"
    nomask.mkdir()
    for f in meta["frames"]:
        for k in ("rgb", "depth"):
            (nomask / f[k]).write_bytes((rec / f[k]).read_bytes())
        f.pop("masks")
    (nomask / "episode.json").write_text(json.dumps(meta))
    _same_decision(lines[-1], plan_from_recording(nomask).to_dict())


def test_tf_interpolation_matches_a_known_screw_motion():
    """A constant-velocity screw T(t) (translation linear, rotation R0 exp(t w)) is exactly what linear +
    slerp interpolation reproduces between any two samples; the chain adds two static links."""
    R0, w, p0, v = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]), np.array([0.4, -1.1, 0.7]), np.array([0.3, 0, 0.5]), \
        np.array([0.1, -0.2, 0.05])
    truth = lambda t: transform(p0 + v * t, (R0 * Rotation.from_rotvec(w * t)).as_quat())   # noqa: E731
    buf = TFBuffer()
    for t in [0.0, 0.13, 0.5, 0.61, 1.0]:          # irregular samples, less than pi of rotation apart
        buf.add("/world", "hand", int(t * S), *_tq(truth(t)))
    buf.add("hand", "camera_link", None, *_tq(T_HAND_LINK))
    buf.add("camera_link", "camera_color_optical_frame", None, *_tq(T_LINK_OPT))
    for t in [0.0, 0.05, 0.3, 0.55, 0.61, 0.999]:
        got = buf.lookup("world", "camera_color_optical_frame", int(t * S))
        assert np.allclose(got, truth(t) @ T_HAND_LINK @ T_LINK_OPT, atol=1e-9)
        assert np.allclose(buf.lookup("camera_link", "world", int(t * S)), np.linalg.inv(truth(t) @ T_HAND_LINK),
                           atol=1e-9)
    with pytest.raises(TransformExtrapolationError, match=r"'camera_color_optical_frame' into 'world'.*world -> hand"):
        buf.lookup("world", "camera_color_optical_frame", int(1.5 * S))
    with pytest.raises(TransformError, match="'panda_link0' is not in the bag's /tf"):
        buf.lookup("panda_link0", "camera_color_optical_frame", 0)
    buf.add("other_root", "tool", None, [0, 0, 0], [0, 0, 0, 1])
    with pytest.raises(TransformError, match="separate TF trees"):
        buf.lookup("tool", "hand", 0)


def test_approximate_sync_pairs_nearest_each_once_in_order():
    ms = 1_000_000
    color = [0, 33, 66, 100, 133, 166, 200]
    depth = [2, 35, 61, 105, 128, 180, 300]      # 180: nearest to both 166 (14 ms, too far) and 200
    masks = [1, 34, 99, 139, 167, 201]           # 34 nearer 33 than 66; 139: 6 ms from 133 but 11 from 128
    sets = approximate_sync({"color": [c * ms for c in color][::-1], "depth": [d * ms for d in depth]},
                            10 * ms, "color")
    pairs = [(color[::-1][s["color"]], depth[s["depth"]]) for s in sets]
    assert pairs == [(0, 2), (33, 35), (66, 61), (100, 105), (133, 128)]
    used = [s["depth"] for s in sets]
    assert len(used) == len(set(used))
    three = approximate_sync({"color": [c * ms for c in color], "depth": [d * ms for d in depth],
                              "masks": [m * ms for m in masks]}, 10 * ms, "color")
    assert [color[s["color"]] for s in three] == [0, 33, 100]    # 133: spread 128..139 > 10 ms


def test_decoders_and_unknown_encoding():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    hdr = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    img = lambda a, enc, be=0: ts.types["sensor_msgs/msg/Image"](   # noqa: E731
        header=hdr, height=a.shape[0], width=a.shape[1], encoding=enc, is_bigendian=be,
        step=a.nbytes // a.shape[0], data=np.ascontiguousarray(a).view(np.uint8).reshape(-1))
    comp = lambda data, fmt: ts.types["sensor_msgs/msg/CompressedImage"](   # noqa: E731
        header=hdr, format=fmt, data=np.frombuffer(data, np.uint8))
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (6, 8, 3), dtype=np.uint8)
    rgba = np.dstack([rgb, np.full((6, 8), 7, np.uint8)])
    assert np.array_equal(decode_color(img(rgba, "rgba8"), "sensor_msgs/msg/Image", "/c"), rgb)
    assert np.array_equal(decode_color(img(rgb[..., ::-1], "bgr8"), "sensor_msgs/msg/Image", "/c"), rgb)
    smooth = np.repeat(np.linspace(0, 250, 64, dtype=np.uint8)[None, :, None], 48, 0).repeat(3, 2)
    buf = io.BytesIO()
    Image.fromarray(smooth).save(buf, format="JPEG", quality=95)
    jpeg = decode_color(comp(buf.getvalue(), "rgb8; jpeg compressed bgr8"), "sensor_msgs/msg/CompressedImage", "/c")
    assert jpeg.shape == smooth.shape and np.abs(jpeg.astype(int) - smooth).max() <= 8
    mm = np.array([[0, 1000], [1234, 65535]], np.uint16)
    d = decode_depth(img(mm.byteswap(), "16UC1", be=1), "sensor_msgs/msg/Image", "/d")
    assert np.isnan(d[0, 0]) and np.allclose(d[[0, 1, 1], [1, 0, 1]], [1.0, 1.234, 65.535])
    # compressed_depth_image_transport 32FC1: q = A / z + B, z = A / (q - B), q = 0 invalid
    A, B = 100 * 101.0, 1 - 100 * 101 / 10.0
    z = np.array([[0.5, 1.0], [2.0, np.nan]], np.float32)
    q = np.where(np.isfinite(z), np.round(A / z + B), 0).astype(np.uint16)
    d = decode_depth(comp(struct.pack("<iff", 0, A, B) + _png(q), "32FC1; compressedDepth png"),
                     "sensor_msgs/msg/CompressedImage", "/d")
    assert np.isnan(d[1, 1]) and np.allclose(d[:1], z[:1], rtol=1e-3) and abs(d[1, 0] - 2.0) < 1e-2
    with pytest.raises(UnsupportedEncodingError, match=r"/c: colour encoding 'yuv422'.*rgb8, bgr8, rgba8"):
        decode_color(img(rgb[..., :2], "yuv422"), "sensor_msgs/msg/Image", "/c")
    with pytest.raises(UnsupportedEncodingError, match="rvl"):
        decode_depth(comp(b"\0" * 20, "16UC1; compressedDepth rvl"), "sensor_msgs/msg/CompressedImage", "/d")


def test_bad_bags_give_typed_errors(tmp_path, capsys, episode):
    _, _, frames, labels, _ = episode
    f2, l2 = frames[:1], labels[:1]
    bag = write_episode_bag(tmp_path / "nodepth.bag", "ros1", f2, l2, drop=("depth",))
    with pytest.raises(BagTopicError, match=r"depth topic '/camera/aligned_depth_to_color/image_raw' is not in .*"
                                            r"the bag has: .*/camera/color/image_raw \[sensor_msgs/msg/Image\]"):
        list(read_frames(bag))
    assert cli_main(["plan", "--bag", str(bag), "--instruction", "pour some water"]) == 2
    assert "BagTopicError" in capsys.readouterr().err
    bag = write_episode_bag(tmp_path / "notf_static", "mcap", f2, l2, drop=("tf_static",))
    with pytest.raises(TransformError, match="'camera_color_optical_frame' to 'panda_link0'.*is not in the bag"):
        list(read_frames(bag))
    with pytest.raises(TransformError, match="'panda_link0' is not in"):
        list(read_frames(write_episode_bag(tmp_path / "notf.bag", "ros1", f2, l2, drop=("tf",))))
    bag = write_episode_bag(tmp_path / "yuv.bag", "ros1", f2, l2, color="yuv422", masks=False)
    with pytest.raises(UnsupportedEncodingError, match="yuv422"):
        list(read_frames(bag))
    bag = write_episode_bag(tmp_path / "ok.bag", "ros1", f2, l2)
    with pytest.raises(TransformExtrapolationError, match="panda_link0 -> panda_hand"):
        list(read_frames(bag, strict_tf=True))
    capsys.readouterr()
    assert cli_main(["plan", "--bag", str(bag)]) == 2
    assert "ConfigError: --bag needs --instruction" in capsys.readouterr().err
    assert cli_main(["plan", str(tmp_path), "--bag", str(bag), "--instruction", "pour some water"]) == 2
    assert "one of them" in capsys.readouterr().err
    with pytest.raises(AtapError, match="does not exist"):
        list(read_frames(tmp_path / "missing.bag"))


def test_bag_replay_never_loads_the_simulator(tmp_path, episode):
    """atap.ros imports no atap.sim (statically), and a replay with --robot none loads none of it (the 'panda'
    / 'perceived' reachability models use the PyBullet Panda kinematics of atap.episode.robots, as recordings do)."""
    import ast
    import subprocess
    from pathlib import Path

    import atap.ros

    for p in Path(atap.ros.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.startswith(("atap.sim", "pybullet")) for n in names), p
    _, _, frames, labels, _ = episode
    bag = write_episode_bag(tmp_path / "ep.bag", "ros1", frames[:1], labels[:1])
    code = ("import sys, json; from atap.cli import main; "
            f"rc = main(['plan', '--bag', {str(bag)!r}, '--instruction', 'pour some water', '--robot', 'none', "
            f"'--masks-topic', {MASKS!r}]); "
            "print(json.dumps({'rc': rc, 'sim': sorted(m for m in sys.modules if m.startswith('atap.sim') "
            "or m == 'pybullet')}))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = res.stdout.strip().splitlines()
    assert json.loads(lines[-1]) == {"rc": 0, "sim": []}, res.stderr
    assert json.loads(lines[0])["frame"] == 0


def test_without_rosbags_the_error_names_the_lock(tmp_path, monkeypatch):
    from atap.ros.bag import require_rosbags

    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(MissingDependencyError, match="pip install -r requirements-ros.lock"):
        require_rosbags()


def test_sync_failure_gives_the_closest_offset_and_the_option(tmp_path, capsys, episode):
    """Depth 45 ms after colour, tolerance 20 ms: no set; the error gives the closest colour-depth offset, the
    tolerance and the option, and the tolerance it suggests does synchronize the frames."""
    _, _, frames, labels, _ = episode
    bag = write_episode_bag(tmp_path / "late_depth.bag", "ros1", frames, labels, depth_offset=45_000_000)
    with pytest.raises(BagSyncError) as err:
        list(read_frames(bag, BagSpec(masks=MASKS)))
    msg = str(err.value)
    assert "closest stamps are colour-depth 0.0450 s, colour-masks 0.0020 s apart" in msg, msg
    assert "more than the sync tolerance 0.02 s" in msg and "--sync-tolerance 0.045" in msg
    assert isinstance(err.value, BagError) and err.value.tolerance == 0.02 and abs(err.value.closest - 0.045) < 1e-9
    line = _cli_error(capsys, bag)
    assert line.startswith("error: BagSyncError: no synchronized frames in") and "colour-depth 0.0450 s" in line
    lines, _ = _plan_lines(capsys, bag, "--masks-topic", MASKS, "--sync-tolerance", "0.045")
    assert [ln["frame"] for ln in lines] == [0, 1]


def _truncated(src, dst, fraction=0.5):
    data = src.read_bytes()
    dst.write_bytes(data[:int(len(data) * fraction)])
    return dst


@pytest.mark.parametrize("case", ["ros1-half", "random-bytes", "mcap-half", "sqlite3-half", "sqlite3-damaged"])
def test_corrupt_or_truncated_bag_gives_a_typed_error(tmp_path, capsys, episode, case):
    _, _, frames, labels, _ = episode
    f1, l1 = frames[:1], labels[:1]
    if case == "ros1-half":
        bag = _truncated(write_episode_bag(tmp_path / "ok.bag", "ros1", f1, l1), tmp_path / "half.bag")
    elif case == "random-bytes":
        bag = tmp_path / "random.bag"
        bag.write_bytes(np.random.default_rng(0).bytes(64_000))
    else:
        kind = case.split("-")[0]
        ext = "mcap" if kind == "mcap" else "db3"
        bag = write_episode_bag(tmp_path / "ep", kind, f1, l1)
        store = bag / f"ep.{ext}"
        if case.endswith("half"):
            _truncated(store, store)
        else:             # damaged pages in the middle of the database: fails while reading the messages
            data = bytearray(store.read_bytes())
            mid = len(data) // 2
            data[mid:mid + 4096] = np.random.default_rng(1).bytes(4096)
            store.write_bytes(bytes(data))
    with pytest.raises(CorruptBagError, match=r"cannot read bag .*: damaged or not a bag") as err:
        list(read_frames(bag, BagSpec(masks=MASKS)))
    assert isinstance(err.value, BagError) and "\n" not in str(err.value)
    assert _cli_error(capsys, bag).startswith("error: CorruptBagError: cannot read bag")


def test_tf_without_a_path_names_the_bags_frames(tmp_path, capsys, episode):
    _, _, frames, labels, _ = episode
    f1, l1 = frames[:1], labels[:1]
    bag = write_episode_bag(tmp_path / "split.bag", "ros1", f1, l1, static_parent="panda_link8")
    with pytest.raises(TransformError, match=r"from 'camera_color_optical_frame' to 'panda_link0': they are in "
                                             r"separate TF trees .*the bag's frames: tree 'panda_link0': "
                                             r"panda_link0, panda_hand; tree 'panda_link8': panda_link8, "
                                             r"camera_color_optical_frame, camera_link"):
        list(read_frames(bag))
    assert "tree 'panda_link8'" in _cli_error(capsys, bag)
    bag = write_episode_bag(tmp_path / "nobase.bag", "ros1", f1, l1)
    with pytest.raises(TransformError, match=r"target frame 'base_link' is not in the bag's /tf or /tf_static "
                                             r"\(frames: camera_color_optical_frame, camera_link, panda_hand, "
                                             r"panda_link0\)"):
        list(read_frames(bag, BagSpec(base_frame="base_link")))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, episode):
    """recorded(task, seed): a 2-frame simulated episode's recording dir (mug-pour seed 2 is ``episode``'s)."""
    cache = {("mug-pour", 2): episode[0]}

    def get(task, seed):
        if (task, seed) not in cache:
            cache[task, seed] = record_episode(task, seed, tmp_path_factory.mktemp("rec") / f"{task}_{seed}", steps=2)
        return cache[task, seed]
    return get


def _round_trip(tmp_path, rec, kinds):
    """Each bag kind of the recording replays, frame by frame, to the live session's final decision."""
    meta, frames, labels = load_recording(rec)
    live = json.loads((rec / "live_decision.json").read_text())
    for kind in kinds:
        bag = write_episode_bag(tmp_path / (f"{kind}.bag" if kind == "ros1" else kind), kind, frames, labels)
        got = list(plan_from_bag(bag, meta["instruction"], BagSpec(masks=MASKS)))
        assert [f.index for f, _ in got] == list(range(len(frames))), kind
        assert all(d.kind == "view" for _, d in got[:-1])
        _same_decision(got[-1][1].to_dict(), live)


@pytest.mark.parametrize("task,seed,ros2", [("mug-pour", 2, "sqlite3"), ("knife-cut", 0, "mcap"),
                                            ("scissors-cut", 2, "mcap")])
def test_round_trip_one_episode_per_task(tmp_path, recorded, task, seed, ros2):
    _round_trip(tmp_path, recorded(task, seed), ("ros1", ros2))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("task", ["mug-pour", "knife-cut", "scissors-cut"])
def test_round_trip_three_episodes_per_task(tmp_path, recorded, task, seed):
    """The issue's target: decisions identical to the live session on >= 3 episodes per task, ROS 1 and both
    ROS 2 storages."""
    _round_trip(tmp_path, recorded(task, seed), ("ros1", "mcap", "sqlite3"))


def test_plan_bag_writes_an_rrd(tmp_path, capsys, episode):
    """docs/ros.md's walk-through: `atap plan --bag run.bag --instruction ... --rrd out/plan.rrd`."""
    pytest.importorskip("rerun", reason="rerun-sdk is not installed")
    _, _, frames, labels, live = episode
    bag = write_episode_bag(tmp_path / "run.bag", "ros1", frames, labels)
    rrd = tmp_path / "out" / "plan.rrd"
    lines, _ = _plan_lines(capsys, bag, "--masks-topic", MASKS, "--rrd", str(rrd))
    assert [ln["frame"] for ln in lines] == [0, 1]
    _same_decision(lines[-1], live)
    assert rrd.stat().st_size > 10_000
