"""The live planner node (atap.ros.node_core, atap.ros.node): the middleware-free core steps a session over a
simulated episode's frames to the live session's decisions; the ROS 1 node, under a real rosmaster, publishes
the same next view and grasp for the same frames sent as Image / CameraInfo / TF messages."""

from __future__ import annotations

import array
import ast
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atap.episode.config import ATAPConfig
from atap.episode.recording import RecordedMasks, load_recording, record_episode, robot_for
from atap.episode.session import ATAP
from atap.ros.node_core import Frame, PlannerNodeCore, frame_from_messages
from atap.ros.tf import transform

MASKS = "/atap/masks"
NODE = "atap_test_node"
#: panda_hand -> camera_link (a mount) and camera_link -> camera_color_optical_frame, as tests/test_ros_bag.py.
T_HAND_LINK = transform([0.05, -0.0175, 0.07], Rotation.from_euler("xyz", [0.0, -1.2, 0.1]).as_quat())
T_LINK_OPT = transform([0.0, 0.015, 0.0], Rotation.from_euler("xyz", [-np.pi / 2, 0, -np.pi / 2]).as_quat())


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """(recording dir, meta, frames, labels, live decision dict, reference decisions): a 2-frame simulated
    knife-cut episode that grasps on its second frame, and the decisions of a session stepped over its
    recorded frames (as the node steps)."""
    out = record_episode("knife-cut", 3, tmp_path_factory.mktemp("rec") / "rec", steps=2)
    meta, frames, labels = load_recording(out)
    provider = RecordedMasks(labels)
    session = ATAP(ATAPConfig(), robot=robot_for("perceived"), mask_provider=provider).start(meta["instruction"],
                                                                                             frames[0])
    ref = [session.step(), session.step(frames[1])]
    assert [d.kind for d in ref] == ["view", "grasp"] and ref[1].ok
    return out, meta, frames, labels, json.loads((out / "live_decision.json").read_text()), ref


def _frame(obs, lab, stamp_ns, pose=None):
    return Frame(obs.rgb, obs.depth, obs.K, obs.T_base_cam if pose is None else pose, stamp_ns, lab)


# ---------------------------------------------------------------------------------------------- the core, no ROS
def test_core_steps_to_the_live_decisions(episode):
    _, meta, frames, labels, live, ref = episode
    now = [100]
    core = PlannerNodeCore(robot="perceived", masks=True, clock=lambda: now[0])
    assert core.handle_frame(_frame(frames[0], labels[0], 50)).kind == "none"
    assert core.status()["last_ignored"] == "no instruction" and core.status()["state"] == "idle"
    assert core.set_instruction(meta["instruction"])["state"] == "waiting_for_frame"
    out = core.handle_frame(_frame(frames[0], labels[0], 90))               # before the instruction
    assert out.kind == "none" and out.status["last_ignored"].startswith("stale")
    now[0] = 300                                                            # the clock when the decision is made
    out = core.handle_frame(_frame(frames[0], labels[0], 200))
    assert out.kind == "view" and np.allclose(out.T, ref[0].T_base_cam, atol=1e-6)
    assert out.status["state"] == "waiting_for_view" and out.status["decision"]["decision"] == "view"
    assert core.handle_frame(_frame(frames[1], labels[1], 250)).status["last_ignored"].startswith("stale")
    out = core.handle_frame(_frame(frames[0], labels[0], 400))              # the arm has not moved yet
    assert out.kind == "none" and out.status["last_ignored"].startswith("camera not at the requested view")
    out = core.handle_frame(_frame(frames[1], labels[1], 500))
    assert out.kind == "grasp" and np.allclose(out.T, ref[1].T_base_grasp, atol=1e-6)
    assert np.allclose(out.T, live["T_base_grasp"], atol=1e-6) and abs(out.width - live["width"]) < 1e-9
    st = json.loads(json.dumps(out.status, allow_nan=False))
    assert st["state"] == "done" and st["frames_used"] == 2 and st["frames_ignored"] == 3
    assert st["trace"]["decision"] == "grasp" and st["trace"]["n_frames"] == 2 and st["error"] is None
    assert core.handle_frame(_frame(frames[1], labels[1], 600)).status["last_ignored"].startswith("the session")
    assert core.set_instruction("")["state"] == "idle"
    core.close()


def test_core_errors_view_unreachable_and_no_arrival_check(episode):
    _, meta, frames, labels, _, ref = episode
    core = PlannerNodeCore(robot="none", masks=True, arrival_tolerance=None, clock=lambda: 0)
    core.set_instruction(meta["instruction"])
    assert "this node reads a masks" in core.handle_frame(_frame(frames[0], None, 1)).status["error"]
    bad = Frame(frames[0].rgb, frames[0].depth[:10], frames[0].K, frames[0].T_base_cam, 2, labels[0])
    out = core.handle_frame(bad)                                             # the session rejects the frame
    assert out.kind == "none" and "InvalidObservationError" in out.status["error"]
    assert out.status["state"] == "waiting_for_frame" and core.session is None
    assert core.view_unreachable().status["error"] == "view_unreachable: no pending next view"
    first = core.handle_frame(_frame(frames[0], labels[0], 3))
    assert first.kind == "view" and first.status["error"] is None
    out = core.handle_frame(_frame(frames[0], labels[0], 4))                # no arrival check: used at once
    assert out.status["frames_used"] == 2
    if out.kind == "view":
        alt = core.view_unreachable("test")
        assert alt.kind in ("view", "grasp") and any("unreachable (test)" in n for n in alt.status["notes"])
    core.close()
    with pytest.raises(Exception, match="unknown robot"):
        PlannerNodeCore(robot="ur5")


def _image_msg(a, enc, stamp_ns, ros1=True):
    """A ROS 1 (bytes data, secs/nsecs) or ROS 2 (array data, sec/nanosec) style ``sensor_msgs/Image``."""
    a = np.ascontiguousarray(a)
    data = a.tobytes() if ros1 else array.array("B", a.tobytes())
    sec, ns = divmod(int(stamp_ns), 10**9)
    stamp = SimpleNamespace(secs=sec, nsecs=ns) if ros1 else SimpleNamespace(sec=sec, nanosec=ns)
    return SimpleNamespace(header=SimpleNamespace(stamp=stamp), height=a.shape[0], width=a.shape[1], encoding=enc,
                           is_bigendian=0, step=a.nbytes // a.shape[0], data=data)


def test_core_rejects_bad_messages_and_keeps_running(episode):
    """An unsupported encoding, a depth image of another size, a frame without TF, a camera info of another
    size and a NaN pose: each is logged (once per reason), counted and reported in the status error, and the
    session goes on to the same decisions."""
    _, meta, frames, labels, _, ref = episode
    logged = []
    core = PlannerNodeCore(robot="perceived", masks=True, arrival_tolerance=None, clock=lambda: 0,
                           log=logged.append)
    core.set_instruction(meta["instruction"])
    obs = frames[0]
    h, w = obs.depth.shape
    info = SimpleNamespace(width=w, height=h, K=tuple(np.asarray(obs.K).reshape(-1)))

    def msgs(i, stamp, color=None, depth=None, info_=info, T="own"):
        o = frames[i]
        return (color or _image_msg(o.rgb, "rgb8", stamp), depth or _image_msg(o.depth, "32FC1", stamp), info_,
                o.T_base_cam if isinstance(T, str) else T, _image_msg(labels[i].astype(np.uint16), "mono16", stamp))

    bad = [("UnsupportedEncodingError: color: colour encoding 'yuv422'",
            msgs(0, 10, color=_image_msg(obs.rgb[..., :2], "yuv422", 10))),
           ("UnsupportedEncodingError: color: colour encoding 'yuv422'",     # the same reason: not logged again
            msgs(0, 11, color=_image_msg(obs.rgb[..., :2], "yuv422", 11))),
           ("InvalidObservationError: rgb must be (H, W, 3) = (700, ",           # depth of another size
            msgs(0, 12, depth=_image_msg(obs.depth[:700], "32FC1", 12))),
           ("no TF for the camera", msgs(0, 13, T=None)),
           ("camera info is", msgs(0, 14, info_=SimpleNamespace(width=w + 2, height=h, K=info.K))),
           ("InvalidObservationError: T_base_cam must be a finite", msgs(0, 15, T=np.full((4, 4), np.nan))),
           (f"UnsupportedEncodingError: depth: a {h}x{w} 32FC1 image needs",      # a truncated image
            msgs(0, 16, depth=SimpleNamespace(**{**vars(_image_msg(obs.depth, "32FC1", 16)), "data": b"\0" * 100})))]
    for n, (why, m) in enumerate(bad, 1):
        out = core.handle_messages(*m)
        assert out.kind == "none" and why in out.status["error"], (why, out.status["error"])
        assert out.status["frames_rejected"] == n and out.status["state"] == "waiting_for_frame"
        assert core.session is None
    assert len(logged) == len(bad) - 1 and all(t.startswith("atap planner: rejected frame at") for t in logged)
    out = core.handle_messages(*msgs(0, 20))
    assert out.kind == "view" and np.allclose(out.T, ref[0].T_base_cam, atol=1e-6) and out.status["error"] is None
    out = core.handle_messages(*msgs(1, 21, color=_image_msg(frames[1].rgb[..., :2], "yuv422", 21)))   # mid-episode
    assert out.kind == "none" and out.status["state"] == "waiting_for_view" and core.pending is not None
    assert core.handle_frame(_frame(frames[1], labels[1][:5], 22)).status["error"].endswith(
        f"label image is (5, {w}), the frame ({h}, {w})")
    out = core.handle_messages(*msgs(1, 23))
    assert out.kind == "grasp" and np.allclose(out.T, ref[1].T_base_grasp, atol=1e-6)
    assert out.status["frames_used"] == 2 and out.status["frames_rejected"] == len(bad) + 2
    core.close()


def test_frame_from_ros1_and_ros2_style_messages(episode):
    _, _, frames, labels, _, _ = episode
    obs, lab = frames[0], labels[0].astype(np.uint16)
    h, w = obs.depth.shape

    def image(a, enc, ros1):
        a = np.ascontiguousarray(a)
        data = a.tobytes() if ros1 else array.array("B", a.tobytes())
        stamp = SimpleNamespace(secs=12, nsecs=345) if ros1 else SimpleNamespace(sec=12, nanosec=345)
        return SimpleNamespace(header=SimpleNamespace(stamp=stamp), height=h, width=w, encoding=enc, is_bigendian=0,
                               step=a.nbytes // h, data=data)

    for ros1 in (True, False):
        info = SimpleNamespace(width=w, height=h, **{"K" if ros1 else "k": tuple(np.asarray(obs.K).reshape(-1))})
        f = frame_from_messages(image(obs.rgb[..., ::-1], "bgr8", ros1), image(obs.depth, "32FC1", ros1), info,
                                obs.T_base_cam, labels=image(lab, "mono16", ros1))
        assert f.stamp_ns == 12 * 10**9 + 345 and np.array_equal(f.rgb, obs.rgb) and np.array_equal(f.labels, lab)
        assert np.array_equal(f.depth, obs.depth, equal_nan=True) and np.array_equal(f.K, obs.K)
    info = SimpleNamespace(width=w + 1, height=h, K=tuple(np.asarray(obs.K).reshape(-1)))
    with pytest.raises(Exception, match="camera info is"):
        frame_from_messages(image(obs.rgb, "rgb8", True), image(obs.depth, "32FC1", True), info, obs.T_base_cam)


def test_core_and_node_import_no_rospy():
    """node_core imports no middleware; atap.ros.node imports rospy only when run (``--help`` works without
    ROS), and without the ROS packages it stops with the apt command."""
    src = Path(__file__).resolve().parents[1] / "src" / "atap" / "ros" / "node_core.py"
    for node in ast.walk(ast.parse(src.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        assert not any(n.split(".")[0] in ("rospy", "rclpy", "tf2_ros", "pybullet") or n.startswith("atap.sim")
                       for n in names)
    from atap.ros.node import arrival

    assert arrival("none") is None and arrival("0.02,3") == (0.02, 3.0) and arrival([0.02, 3]) == (0.02, 3.0)
    code = "import sys, atap.ros.node; print(sorted(m for m in ('rospy', 'tf2_ros', 'rclpy') if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.stdout.strip() == "[]", res.stderr
    res = subprocess.run([sys.executable, "-m", "atap", "ros-node", "--help"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and "--arrival-tolerance" in res.stdout
    env = {**os.environ, "ATAP_ROS_PYTHONPATH": "/nonexistent-ros"}
    code = "import sys; sys.path[:] = [p for p in sys.path if 'dist-packages' not in p]; " \
           "from atap.cli import main; sys.exit(main(['ros-node']))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 2 and "MissingDependencyError" in res.stderr and "apt-get install" in res.stderr


# ---------------------------------------------------------------------------------------------- the ROS 1 node
DRIVER = r'''
"""Test publisher/subscriber: sends the recording's frames to the node and writes what the node published."""
import json, sys, threading, time
import numpy as np
from scipy.spatial.transform import Rotation
from atap.episode.recording import load_recording
from atap.ros.node import import_ros
from atap.ros.tf import transform

ros = import_ros()
rospy, tf2_ros = ros.rospy, ros.tf2_ros
from geometry_msgs.msg import TransformStamped

rec, out_path, node, masks_topic = sys.argv[1:5]
T_hand_opt = np.array(json.loads(sys.argv[5]))
meta, frames, labels = load_recording(rec)
rospy.init_node("atap_test_driver", disable_signals=True)
cond, got = threading.Condition(), {"next_view": [], "grasp": [], "grasp_width": [], "status": []}


def keep(name, conv):
    def cb(msg):
        with cond:
            got[name].append(conv(msg))
            cond.notify_all()
    return cb


def pose(m):
    p, q = m.pose.position, m.pose.orientation
    return {"T": transform((p.x, p.y, p.z), (q.x, q.y, q.z, q.w)).tolist(), "frame_id": m.header.frame_id,
            "stamp_ns": m.header.stamp.to_nsec()}


for name, typ, conv in (("next_view", ros.PoseStamped, pose), ("grasp", ros.PoseStamped, pose),
                        ("grasp_width", ros.Float64, lambda m: m.data),
                        ("status", ros.String, lambda m: json.loads(m.data))):
    rospy.Subscriber(f"/{node}/{name}", typ, keep(name, conv))


def wait(pred, what, timeout=90.0):
    deadline = time.monotonic() + timeout
    with cond:
        while not pred():
            left = deadline - time.monotonic()
            if left <= 0:
                sys.exit(f"timed out waiting for {what}; last status: {got['status'][-1:]}")
            cond.wait(min(left, 0.5))


def last_status(pred):
    return lambda: bool(got["status"]) and pred(got["status"][-1])


pubs = {"color": rospy.Publisher("/camera/color/image_raw", ros.Image, queue_size=4),
        "depth": rospy.Publisher("/camera/aligned_depth_to_color/image_raw", ros.Image, queue_size=4),
        "masks": rospy.Publisher(masks_topic, ros.Image, queue_size=4),
        "info": rospy.Publisher("/camera/color/camera_info", ros.CameraInfo, queue_size=4),
        "instruction": rospy.Publisher(f"/{node}/instruction", ros.String, queue_size=1)}
tf, tf_static = tf2_ros.TransformBroadcaster(), tf2_ros.StaticTransformBroadcaster()
wait(last_status(lambda s: s["state"] == "idle"), "the node's first status")
deadline = time.monotonic() + 60
while any(p.get_num_connections() == 0 for p in [*pubs.values(), tf.pub_tf]):      # the node has subscribed
    if time.monotonic() > deadline:
        sys.exit("the node did not subscribe to the camera / TF / instruction topics")
    time.sleep(0.05)


def tstamped(parent, child, T, stamp):
    m = TransformStamped()
    m.header.frame_id, m.header.stamp, m.child_frame_id = parent, stamp, child
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    (m.transform.translation.x, m.transform.translation.y, m.transform.translation.z) = (float(v) for v in T[:3, 3])
    (m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w) = \
        (float(v) for v in q)
    return m


def image(a, enc, stamp):
    a = np.ascontiguousarray(a)
    m = ros.Image(height=a.shape[0], width=a.shape[1], encoding=enc, is_bigendian=0, step=a.nbytes // a.shape[0],
                  data=a.tobytes())
    m.header.stamp, m.header.frame_id = stamp, "camera_color_optical_frame"
    return m


hand_link, link_opt = json.loads(sys.argv[6]), json.loads(sys.argv[7])
tf_static.sendTransform([tstamped("panda_hand", "camera_link", np.array(hand_link), rospy.Time(0)),
                         tstamped("camera_link", "camera_color_optical_frame", np.array(link_opt), rospy.Time(0))])
sent = []


def send(i, at=None, bad=None):
    """Frame i's images, with the camera at frame ``at``'s pose (default i's own), stamped now; bad: "encoding"
    (a yuv422 colour image), "depth_size" (a depth image 8 rows short) or "no_tf" (no /tf at its stamp)."""
    obs, stamp = frames[i], rospy.Time.now()
    T = frames[i if at is None else at].T_base_cam
    if bad != "no_tf":
        tf.sendTransform(tstamped("panda_link0", "panda_hand", T @ np.linalg.inv(T_hand_opt), stamp))
    info = ros.CameraInfo(height=obs.depth.shape[0], width=obs.depth.shape[1], distortion_model="plumb_bob",
                          D=[0.0] * 5, K=list(np.asarray(obs.K, float).reshape(-1)), R=list(np.eye(3).reshape(-1)),
                          P=list(np.hstack([obs.K, np.zeros((3, 1))]).reshape(-1)))
    info.header.stamp = stamp
    pubs["info"].publish(info)
    pubs["masks"].publish(image(labels[i].astype(np.uint16), "mono16", stamp))
    depth = obs.depth[:-8] if bad == "depth_size" else obs.depth
    pubs["depth"].publish(image(depth.astype(np.float32), "32FC1", stamp))
    color = image(obs.rgb[..., :2], "yuv422", stamp) if bad == "encoding" else image(obs.rgb, "rgb8", stamp)
    pubs["color"].publish(color)
    sent.append(stamp.to_nsec())


send(0)                                                      # no instruction yet: ignored
wait(last_status(lambda s: s["last_ignored"] == "no instruction"), "the frame without instruction to be ignored")
pubs["instruction"].publish(ros.String(meta["instruction"]))
wait(last_status(lambda s: s["state"] == "waiting_for_frame" and s["instruction"] == meta["instruction"]),
     "the instruction")
rejected = []
for n, (bad, why) in enumerate((("encoding", "UnsupportedEncodingError"), ("depth_size", "InvalidObservationError"),
                                ("no_tf", "TF panda_link0 -> camera_color_optical_frame")), 1):
    send(0, bad=bad)                                         # logged, an error status, the node keeps running
    wait(last_status(lambda s: s["frames_rejected"] == n), f"the {bad} frame to be rejected")
    rejected.append(got["status"][-1])
    assert why in rejected[-1]["error"] and rejected[-1]["state"] == "waiting_for_frame", rejected[-1]
send(0)
wait(lambda: got["next_view"], "the next view")
send(0)                                                      # the arm has not moved: ignored
wait(last_status(lambda s: str(s["last_ignored"]).startswith("camera not at the requested view")),
     "the frame away from the view to be ignored")
send(1)
wait(lambda: got["grasp"] and got["grasp_width"], "the grasp")
wait(last_status(lambda s: s["state"] == "done"), "the done status")
done = got["status"][-1]
rospy.set_param(f"/{node}/instruction", meta["instruction"])
rospy.wait_for_service(f"/{node}/start", timeout=30)
resp = rospy.ServiceProxy(f"/{node}/start", ros.Trigger)()
wait(last_status(lambda s: s["state"] == "waiting_for_frame" and s["decision"] is None), "the restart by ~start")
with open(out_path, "w") as f:
    json.dump({"next_view": got["next_view"], "grasp": got["grasp"], "grasp_width": got["grasp_width"],
               "done": done, "sent": sent, "start": [resp.success, resp.message], "rejected": rejected}, f)
'''


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to the process group (the process was started in its own session)."""
    for sig, wait in ((signal.SIGINT, 10), (signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            pass


@pytest.fixture(scope="module")
def ros_master(tmp_path_factory, request):
    """The environment of a rosmaster on a free loopback port (skips when the ROS 1 packages are absent)."""
    probe = subprocess.run([sys.executable, "-c", "from atap.ros.node import import_ros; import_ros()"],
                           capture_output=True, text=True, timeout=120)
    if probe.returncode != 0 or shutil.which("rosmaster") is None:
        why = probe.stderr.strip().splitlines()[-1] if probe.returncode else "no rosmaster on PATH"
        pytest.skip(f"ROS 1 is not installed ({why}); ATAP_EXTRAS=1 scripts/setup.sh installs it as root")
    home = tmp_path_factory.mktemp("ros_home")
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://localhost:{port}", "ROS_HOSTNAME": "localhost",
           "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log"), "PYTHONUNBUFFERED": "1"}
    env.pop("ROS_IP", None)
    log = open(home / "master.log", "w")
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=log,
                              stderr=subprocess.STDOUT, start_new_session=True)
    request.addfinalizer(lambda: (_stop(master), log.close()))
    deadline = time.monotonic() + 30
    while True:                           # the master answers XML-RPC once it is up
        try:
            xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"]).getPid("/test")
            break
        except OSError:
            if master.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"rosmaster did not start: {(home / 'master.log').read_text()}")
            time.sleep(0.1)
    return env, home


def test_node_publishes_the_live_decisions(ros_master, episode, tmp_path, request):   # skips before the episode
    rec, meta, frames, labels, live, ref = episode
    env, home = ros_master
    node_log = open(tmp_path / "node.log", "w")
    node = subprocess.Popen([sys.executable, "-m", "atap.ros.node", "--masks-topic", MASKS, f"__name:={NODE}"],
                            env=env, stdout=node_log, stderr=subprocess.STDOUT, start_new_session=True)
    request.addfinalizer(lambda: (_stop(node), node_log.close()))
    (tmp_path / "driver.py").write_text(DRIVER)
    out = tmp_path / "out.json"
    T_hand_opt = T_HAND_LINK @ T_LINK_OPT
    args = [str(rec), str(out), NODE, MASKS, *(json.dumps(T.tolist()) for T in (T_hand_opt, T_HAND_LINK, T_LINK_OPT))]
    try:
        res = subprocess.run([sys.executable, str(tmp_path / "driver.py"), *args], env=env, capture_output=True,
                             text=True, timeout=240, start_new_session=True)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the driver timed out; node log:\n{(tmp_path / 'node.log').read_text()[-3000:]}")
    assert res.returncode == 0, f"{res.stderr[-3000:]}\nnode log:\n{(tmp_path / 'node.log').read_text()[-3000:]}"
    got = json.loads(out.read_text())
    assert node.poll() is None                                  # still running after the episode
    assert len(got["next_view"]) == 1 and len(got["grasp"]) == 1 and len(got["grasp_width"]) == 1
    view, grasp = got["next_view"][0], got["grasp"][0]
    assert view["frame_id"] == "panda_link0" and view["stamp_ns"] == got["sent"][4]
    assert np.allclose(view["T"], ref[0].T_base_cam, atol=1e-6)
    assert grasp["stamp_ns"] == got["sent"][6]
    assert np.allclose(grasp["T"], ref[1].T_base_grasp, atol=1e-6)
    assert np.allclose(grasp["T"], live["T_base_grasp"], atol=1e-6)
    assert abs(got["grasp_width"][0] - live["width"]) < 1e-9
    done = got["done"]
    assert done["frames_used"] == 2 and done["frames_ignored"] == 1 and done["decision"]["decision"] == "grasp"
    assert done["trace"]["decision"] == "grasp" and done["instruction"] == meta["instruction"]
    assert got["start"][0] is True
    assert [r["frames_rejected"] for r in got["rejected"]] == [1, 2, 3] and done["frames_rejected"] == 3
    log = (tmp_path / "node.log").read_text()
    assert "rejected frame at" in log and "UnsupportedEncodingError" in log and "yuv422" in log
