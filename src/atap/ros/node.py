"""The live ROS 1 planner node: ``python -m atap.ros.node`` or ``atap ros-node`` (docs/ros.md).

Subscribes to the colour image, the aligned depth image and the colour camera info (RealSense defaults, as
bag replay), matches colour and depth with ``message_filters.ApproximateTimeSynchronizer`` (slop = the sync
tolerance), looks ``base_frame -> camera_frame`` up in TF at the colour stamp (``tf2_ros``), and runs the
planner of :class:`atap.ros.node_core.PlannerNodeCore` on the newest synchronized frame. Topics (``~`` is the
node's private namespace, ``/atap_planner/`` by default):

- in: ``~instruction`` (``std_msgs/String``; "" cancels), services ``~start`` (``std_srvs/Trigger``: starts with
  the ``~instruction`` parameter) and ``~view_unreachable`` (``std_srvs/Trigger``: the arm cannot reach the
  pending view: the next best view or the grasp);
- out (latched): ``~next_view`` (``geometry_msgs/PoseStamped``: the camera's optical frame in the base frame),
  ``~grasp`` (``PoseStamped``, the atap grasp frame in the base frame) and ``~grasp_width``
  (``std_msgs/Float64``, metres), ``~status`` (``std_msgs/String``, JSON of ``PlannerNodeCore.status``).

A bad message never stops the node: a frame that does not decode (an unsupported encoding, a wrong size),
has no TF at its stamp or that the session rejects is logged (``rospy.logwarn``, once per distinct reason) and
published as the status ``error`` (``PlannerNodeCore.reject``); the next good frame goes on.

It never moves the arm. The ROS 1 Python packages are Debian's (``apt-get install python3-rospy ...``, for
``/usr/bin/python3``): :func:`import_ros` appends their directory to the *end* of ``sys.path`` when they are not
importable, so this environment's own numpy, PyYAML and Pillow keep priority. This module imports rospy only
in :func:`import_ros`, so ``atap ros-node --help`` works without ROS.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from types import SimpleNamespace

from atap.errors import MissingDependencyError
from atap.ros.options import add_bag_arguments, spec_from_args

#: Where Debian 12 installs the ROS 1 Python packages; ATAP_ROS_PYTHONPATH (os.pathsep-separated) replaces it.
ROS_PYTHONPATH = "/usr/lib/python3/dist-packages"
#: The Debian packages the node needs (scripts/setup.sh installs them with ATAP_EXTRAS=1 as root).
APT_PACKAGES = ("python3-rosmaster", "python3-rospy", "python3-sensor-msgs", "python3-geometry-msgs",
                "python3-std-msgs", "python3-std-srvs", "python3-tf2-ros", "python3-tf2-msgs",
                "python3-message-filters", "python3-netifaces")


def import_ros() -> SimpleNamespace:
    """rospy, tf2_ros, message_filters and the message types; Debian's dist-packages appended to sys.path
    when needed. MissingDependencyError (with the apt command) when they cannot be imported."""
    def _load():
        import message_filters
        import netifaces          # rosgraph needs it to connect; Debian's python3-rosgraph does not depend on it
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image
        from std_msgs.msg import Float64, String
        from std_srvs.srv import Trigger, TriggerResponse

        return SimpleNamespace(rospy=rospy, tf2_ros=tf2_ros, message_filters=message_filters, Image=Image,
                               CompressedImage=CompressedImage, CameraInfo=CameraInfo, PoseStamped=PoseStamped,
                               String=String, Float64=Float64, Trigger=Trigger, TriggerResponse=TriggerResponse,
                               netifaces=netifaces)

    try:
        return _load()
    except ImportError:
        pass
    for d in os.environ.get("ATAP_ROS_PYTHONPATH", ROS_PYTHONPATH).split(os.pathsep):
        if d and os.path.isdir(d) and d not in sys.path:
            sys.path.append(d)            # at the end: the environment's own packages keep priority
    try:
        return _load()
    except ImportError as e:
        raise MissingDependencyError(
            f"the ROS 1 node needs rospy, tf2_ros and message_filters ({e}). On Debian 12: sudo apt-get install -y "
            "--no-install-recommends "
            f"{' '.join(APT_PACKAGES)} (or ATAP_EXTRAS=1 scripts/setup.sh as root); they are looked for in "
            f"{os.environ.get('ATAP_ROS_PYTHONPATH', ROS_PYTHONPATH)} (ATAP_ROS_PYTHONPATH)") from None


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    """The node's options (each is also read from the private ROS parameter of the same name with '_' for '-',
    e.g. ``_robot:=none`` or ``~robot`` in a launch file, which wins)."""
    add_bag_arguments(p)
    for g in p._action_groups:            # the bag options' group, retitled: the node needs no rosbags
        if g.title and g.title.startswith("bag replay"):
            g.title = "session, topics and TF frames (as for bag replay, docs/ros.md)"
    g = p.add_argument_group("live node")
    g.add_argument("--arrival-tolerance", default="0.01,2", metavar="M,DEG",
                   help="use a frame after a next view only once the camera is this close to it (metres, degrees); "
                        "'none': the first frame after the decision (default 0.01,2)")
    g.add_argument("--queue-size", type=int, default=10, help="ApproximateTimeSynchronizer queue (default 10)")
    g.add_argument("--tf-timeout", type=float, default=1.0, metavar="SEC",
                   help="how long to wait for TF at a frame's stamp (default 1.0)")


def arrival(text) -> tuple[float, float] | None:
    """'0.01,2' or [0.01, 2] (a launch file's list) -> (0.01, 2.0); 'none' / '' / '0' -> None."""
    if isinstance(text, (list, tuple)):
        text = ",".join(str(x) for x in text)
    text = str(text).strip().lower()
    if text in ("", "none", "0", "off"):
        return None
    m, deg = (float(x) for x in text.split(","))
    return m, deg


def _pose(ros, T, frame_id: str, stamp):
    from scipy.spatial.transform import Rotation

    msg = ros.PoseStamped()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in T[:3, 3])
    q.x, q.y, q.z, q.w = (float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat())
    return msg


def _matrix(tf_stamped):
    from atap.ros.tf import transform

    t, r = tf_stamped.transform.translation, tf_stamped.transform.rotation
    return transform((t.x, t.y, t.z), (r.x, r.y, r.z, r.w))


class PlannerNode:
    """The ROS 1 side: subscriptions, TF, publications; the planning is :class:`PlannerNodeCore`'s."""

    def __init__(self, ros: SimpleNamespace, args: argparse.Namespace):
        from atap.ros.node_core import PlannerNodeCore

        rospy = self.rospy = ros.rospy
        self.ros = ros
        opt = {k: rospy.get_param(f"~{k}", v) for k, v in vars(args).items()}
        self.opt = SimpleNamespace(**opt)
        self.spec = spec_from_args(self.opt)
        self.base = self.spec.base_frame.lstrip("/")
        self.core = PlannerNodeCore(robot=self.opt.robot, masks=bool(self.spec.masks),
                                    arrival_tolerance=arrival(self.opt.arrival_tolerance),
                                    clock=lambda: rospy.Time.now().to_nsec(), log=rospy.logwarn)
        self.cond = threading.Condition()
        self.latest = None                       # the newest synchronized message set not yet handled
        self.commands: list = []                 # ("instruction", text) | ("view_unreachable", reason)
        self.info = None
        self._last_status = (None, 0.0)
        self.tf = ros.tf2_ros.Buffer(cache_time=rospy.Duration(60.0))
        self._listener = ros.tf2_ros.TransformListener(self.tf)
        pub = lambda name, typ: rospy.Publisher(f"~{name}", typ, queue_size=1, latch=True)   # noqa: E731
        self.pub_view, self.pub_grasp = pub("next_view", ros.PoseStamped), pub("grasp", ros.PoseStamped)
        self.pub_width, self.pub_status = pub("grasp_width", ros.Float64), pub("status", ros.String)
        mf = ros.message_filters
        subs = [mf.Subscriber(t, self._type(t)) for t in (self.spec.color, self.spec.depth)]
        if self.spec.masks:
            subs.append(mf.Subscriber(self.spec.masks, self._type(self.spec.masks)))
        self.sync = mf.ApproximateTimeSynchronizer(subs, int(self.opt.queue_size), float(self.spec.tolerance))
        self.sync.registerCallback(self._on_images)
        rospy.Subscriber(self.spec.info, ros.CameraInfo, self._on_info, queue_size=1)
        rospy.Subscriber("~instruction", ros.String, lambda m: self._command("instruction", m.data), queue_size=10)
        rospy.Service("~start", ros.Trigger, self._on_start)
        rospy.Service("~view_unreachable", ros.Trigger, self._on_unreachable)
        if self.opt.instruction:
            self._command("instruction", self.opt.instruction)
        self.publish_status(force=True)

    def _type(self, topic: str):
        """CompressedImage for image_transport's ``.../compressed`` and ``.../compressedDepth`` topics, else Image."""
        return self.ros.CompressedImage if topic.rstrip("/").endswith(("/compressed", "/compressedDepth")) \
            else self.ros.Image

    # ------------------------------------------------------------------ callbacks (rospy's threads)
    def _on_images(self, *msgs):
        with self.cond:
            self.latest = msgs
            self.cond.notify()

    def _on_info(self, msg):
        self.info = msg

    def _command(self, kind: str, value: str):
        with self.cond:
            self.commands.append((kind, value))
            self.cond.notify()

    def _on_start(self, _req):
        text = str(self.rospy.get_param("~instruction", "") or "")
        if not text.strip():
            return self.ros.TriggerResponse(success=False, message="set the ~instruction parameter first")
        self._command("instruction", text)
        return self.ros.TriggerResponse(success=True, message=f"starting: {text}")

    def _on_unreachable(self, _req):
        self._command("view_unreachable", "unreachable (~view_unreachable service)")
        return self.ros.TriggerResponse(success=True, message="queued")

    # ------------------------------------------------------------------ the planning loop (main thread)
    def spin(self) -> None:
        rospy = self.rospy
        while not rospy.is_shutdown():
            with self.cond:
                if not self.commands and self.latest is None:
                    self.cond.wait(0.2)
                commands, self.commands = self.commands, []
                msgs, self.latest = self.latest, None
            for kind, value in commands:
                if kind == "instruction":
                    self.core.set_instruction(value)
                    self.publish_status(force=True)
                else:
                    self.publish(self.core.view_unreachable(value), rospy.Time.now())
            if msgs is not None and not commands:        # a frame older than a new instruction is stale anyway
                try:
                    self.handle(msgs)
                except Exception as e:                   # a bug or a malformed message: report, keep running
                    self.publish(self.core.reject(f"{type(e).__name__}: {e} (in the node)"), rospy.Time.now())

    def handle(self, msgs) -> None:
        """One synchronized message set: TF at the colour stamp, then the core (which rejects a bad message with
        an error status instead of raising: an unsupported encoding, a wrong size, no TF)."""
        from atap.ros.node_core import stamp_to_ns

        color, depth = msgs[0], msgs[1]
        stamp = color.header.stamp
        why = self.core.check_frame(stamp_to_ns(stamp))
        if why is not None:
            return self.publish(self.core.ignore(why), stamp)
        if self.info is None:
            return self.publish(self.core.ignore(f"no camera info on {self.spec.info} yet"), stamp)
        frame = self.spec.camera_frame
        try:
            T = self._lookup(frame, stamp)
            frame = self.spec.ee_frame
            T_ee = self._lookup(frame, stamp) if frame else None
        except self.ros.tf2_ros.TransformException as e:
            why = f"TF {self.base} -> {frame.lstrip('/')}: {type(e).__name__}: {e}"
            return self.publish(self.core.reject(why, stamp_to_ns(stamp)), stamp)
        why = self.core.check_frame(stamp_to_ns(stamp), T)
        if why is not None:
            return self.publish(self.core.ignore(why), stamp)
        types = [self._type(t)._type.replace("/", "/msg/") for t in (self.spec.color, self.spec.depth,
                                                                     self.spec.masks or self.spec.color)]
        self.publish_status(force=True, state="planning")
        self.publish(self.core.handle_messages(color, depth, self.info, T, msgs[2] if self.spec.masks else None, T_ee,
                                               *types, topics=(self.spec.color, self.spec.depth, self.spec.masks)),
                     stamp)

    def _lookup(self, frame: str, stamp):
        return _matrix(self.tf.lookup_transform(self.base, frame.lstrip("/"), stamp,
                                                self.rospy.Duration(float(self.opt.tf_timeout))))

    def publish(self, out, stamp) -> None:
        if out.kind == "view":
            self.pub_view.publish(_pose(self.ros, out.T, self.base, stamp))
        elif out.kind == "grasp":
            self.pub_width.publish(self.ros.Float64(out.width))
            self.pub_grasp.publish(_pose(self.ros, out.T, self.base, stamp))
        self.publish_status(force=out.kind != "none", status=out.status)

    def publish_status(self, force: bool = False, status: dict | None = None, state: str | None = None) -> None:
        """The status JSON; for ignored frames only when the reason changes, or once a second."""
        status = dict(status or self.core.status())
        if state:
            status["state"] = state
        key = (status["state"], status["last_ignored"], status["error"], status["frames_rejected"])
        now = self.rospy.get_time()
        if force or key != self._last_status[0] or now - self._last_status[1] >= 1.0:
            self._last_status = (key, now)
            self.pub_status.publish(self.ros.String(json.dumps(status, allow_nan=False)))


def main(argv: list[str] | None = None) -> int:
    """Run the node until shutdown (ROS remappings such as ``__name:=planner`` or ``_robot:=none`` pass through)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    p = argparse.ArgumentParser(prog="atap ros-node", description=__doc__.splitlines()[0])
    add_node_arguments(p)
    args = p.parse_args([a for a in argv if ":=" not in a])
    try:
        ros = import_ros()
    except MissingDependencyError as e:
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    ros.rospy.init_node("atap_planner", argv=[sys.argv[0], *argv], anonymous=False)
    node = PlannerNode(ros, args)
    ros.rospy.loginfo(f"atap planner node: {node.spec.color} + {node.spec.depth} -> ~next_view / ~grasp")
    node.spin()
    node.core.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
