"""The middleware-free core of the live planner node (``atap ros-node``, docs/ros.md).

:class:`PlannerNodeCore` takes decoded, synchronized frames (rgb, depth, K, T_base_cam, stamp) and an
instruction, owns the :class:`atap.episode.session.Session`, and returns what to publish: the next camera view
(a (4, 4) pose of the camera's optical frame in the base frame) or the final grasp (pose + width), with a
JSON-able status dict. The ROS 1 wrapper (:mod:`atap.ros.node`) only moves messages in and out; a ROS 2
(rclpy) wrapper would do the same over this class. Nothing here imports rospy, rclpy or the simulator.

Frame policy (each frame is one synchronized colour + depth (+ labels) set):

- without an instruction every frame is ignored;
- the first frame stamped after the instruction starts the session (``ATAP.start`` + ``step()``), each later
  one is ``session.step(obs)``; after the grasp the core ignores frames until the next instruction;
- frames stamped before the last decision (``clock()`` when it was made) are stale: they were captured
  while the planner ran, at the old view, and are ignored;
- with ``arrival_tolerance=(metres, degrees)``, after a next view only a frame whose camera pose is within
  that distance and angle of the requested view is used (the arm has arrived); ``None`` takes the first
  fresh frame;
- a bad frame never stops the node: messages that do not decode (an unsupported encoding, a truncated
  image, a camera info of another size), a frame without TF (``T_base_cam`` None), one that does not validate
  (a depth image of another size than the colour one, NaN pose) or that the session rejects (an
  :class:`atap.errors.AtapError`, or any other exception) is *rejected*: logged (``log``, once per distinct
  reason), counted in ``frames_rejected`` and reported in the status ``error``; the session is left as it was
  (before its first step succeeded, the next frame starts it afresh).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from atap.episode.config import ATAPConfig
from atap.episode.decisions import GraspDecision, NextView
from atap.episode.recording import RecordedMasks, robot_for
from atap.episode.session import ATAP, Session
from atap.errors import InvalidObservationError
from atap.observation import Observation
from atap.ros import decode


@dataclass
class Frame:
    """One decoded, synchronized frame.

    rgb (H, W, 3) uint8; depth (H, W) float32 metres (NaN invalid); K (3, 3); T_base_cam (4, 4) the camera's
    optical frame (OpenCV axes) in the base frame; stamp_ns: the colour image's header stamp; labels: optional
    (H, W) label image (0 none, 1 target, 2.. others); T_base_ee: optional (4, 4).
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    stamp_ns: int
    labels: np.ndarray | None = None
    T_base_ee: np.ndarray | None = None

    def observation(self) -> Observation:
        return Observation(rgb=np.asarray(self.rgb, np.uint8), depth=np.asarray(self.depth, np.float32),
                           K=np.asarray(self.K, float), T_base_cam=np.asarray(self.T_base_cam, float),
                           T_base_ee=None if self.T_base_ee is None else np.asarray(self.T_base_ee, float))


@dataclass
class Output:
    """What to publish after a frame: kind "view" (T = T_base_cam of the next view), "grasp" (T = T_base_grasp,
    width in metres) or "none" (the frame was ignored or failed, or the grasp could not be selected: nothing
    but the status); status: :meth:`PlannerNodeCore.status`."""

    kind: str
    status: dict
    T: np.ndarray | None = None
    width: float | None = None


class _Msg:
    """A ``sensor_msgs/Image`` / ``CameraInfo`` view with ``data`` as a uint8 array (rospy gives bytes)."""

    def __init__(self, msg):
        self._msg = msg
        data = getattr(msg, "data", None)
        if isinstance(data, (bytes, bytearray, memoryview)) or hasattr(data, "typecode"):    # bytes, array.array
            self.data = np.frombuffer(memoryview(data).cast("B"), np.uint8)
        elif data is not None:
            self.data = np.asarray(data, np.uint8)

    def __getattr__(self, name):
        return getattr(self._msg, name)


def stamp_to_ns(stamp) -> int:
    """A ROS 1 (``secs``/``nsecs``) or ROS 2 (``sec``/``nanosec``) time in integer nanoseconds."""
    if hasattr(stamp, "secs"):
        return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def frame_from_messages(color, depth, info, T_base_cam, labels=None, T_base_ee=None, color_type=decode.IMAGE,
                        depth_type=decode.IMAGE, labels_type=decode.IMAGE, topics=("color", "depth", "masks")) -> Frame:
    """A :class:`Frame` of ROS 1 or ROS 2 ``sensor_msgs`` messages, decoded by :mod:`atap.ros.decode` (the same
    encodings as bag replay); ``*_type``: ``decode.IMAGE`` or ``decode.COMPRESSED``."""
    rgb = decode.decode_color(_Msg(color), color_type, topics[0])
    d = decode.decode_depth(_Msg(depth), depth_type, topics[1])
    K, (w, h) = decode.camera_matrix(info)
    if (w, h) != (0, 0) and (w, h) != (rgb.shape[1], rgb.shape[0]):
        raise InvalidObservationError(f"camera info is {w}x{h} but the colour image is {rgb.shape[1]}x{rgb.shape[0]}")
    lab = None if labels is None else decode.decode_labels(_Msg(labels), labels_type, topics[2])
    return Frame(rgb, d, K, np.asarray(T_base_cam, float), stamp_to_ns(color.header.stamp), lab, T_base_ee)


def pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(distance in metres, rotation angle in degrees) between two (4, 4) poses."""
    dR = np.asarray(A)[:3, :3].T @ np.asarray(B)[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(np.asarray(A)[:3, 3] - np.asarray(B)[:3, 3])), float(angle)


def jsonable(v):
    """``v`` with NaN / inf floats as None and numpy scalars and arrays as Python values: strict JSON."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [jsonable(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v.item() if isinstance(v, np.generic) else v


def trace_summary(session: Session | None) -> dict | None:
    """The latest step record of the trace, without the per-hypothesis arrays: JSON-able."""
    if session is None or not session.trace:
        return None
    rec = session.trace[-1].to_dict()
    out = {k: rec[k] for k in ("t", "n_frames", "H_t", "r_t", "decision", "termination", "n_candidates",
                               "n_feasible", "notes")}
    out["n_hypotheses"] = len(rec["hypotheses"])
    out["timings"] = {k: round(float(v), 4) for k, v in rec["timings"].items()}
    return out


class PlannerNodeCore:
    """The live planner: instruction + frames in, next view / grasp + status out (see the module doc).

    config: the :class:`ATAPConfig` (default ``ATAPConfig()``; without ``masks`` its mask provider becomes
    "geometric", as for bag replay); robot: "perceived", "panda" or "none" (:func:`robot_for`), a fresh one per
    session; masks: frames carry label images (a masks topic); clock: now in ns, on the camera stamps' clock;
    log: called with the text of each rejected frame whose reason differs from the last one logged (default:
    the ``atap.ros.node`` logger's warning).
    """

    def __init__(self, config: ATAPConfig | None = None, robot: str = "perceived", masks: bool = False,
                 arrival_tolerance: tuple[float, float] | None = (0.01, 2.0),
                 clock: Callable[[], int] = time.time_ns, log: Callable[[str], object] | None = None):
        config = config or ATAPConfig()
        self.config = config if masks else config.replace(mask_provider="geometric")
        self.robot_name, self.masks, self.arrival_tolerance, self.clock = robot, masks, arrival_tolerance, clock
        if robot not in ("perceived", "panda", "none"):
            robot_for(robot)                       # raises ConfigError now, not on the first frame
        self.instruction: str | None = None
        self.session: Session | None = None
        self._robot = None
        self._labels: list = []
        self._provider = RecordedMasks(self._labels) if masks else None
        self.state = "idle"
        self.pending: NextView | None = None
        self.decision: dict | None = None
        self.not_before_ns = 0
        self.frames_used = 0
        self.frames_ignored = 0
        self.frames_rejected = 0
        self.last_ignored: str | None = None
        self.error: str | None = None
        self.log = log or logging.getLogger("atap.ros.node").warning
        self._last_logged: str | None = None

    # ------------------------------------------------------------------ control
    def set_instruction(self, instruction: str) -> dict:
        """Start over with this instruction (the next fresh frame starts the session); "" cancels. The status."""
        self._close()
        text = str(instruction).strip()
        self.instruction = text or None
        self.state = "waiting_for_frame" if text else "idle"
        self.pending, self.decision, self.error, self.last_ignored = None, None, None, None
        self.frames_used = self.frames_ignored = self.frames_rejected = 0
        self.not_before_ns = int(self.clock())
        return self.status()

    def view_unreachable(self, reason: str = "unreachable") -> Output:
        """The arm could not reach the pending view: the plan's next best view, or the grasp
        (:meth:`Session.view_unreachable`)."""
        if self.session is None or self.pending is None:
            self.error = "view_unreachable: no pending next view"
            self._log(self.error)
            return Output("none", self.status())
        return self._publish(self.session.view_unreachable(reason))

    def close(self) -> None:
        """Drop the session and its robot model."""
        self._close()
        self.instruction, self.state = None, "idle"

    # ------------------------------------------------------------------ frames
    def check_frame(self, stamp_ns: int, T_base_cam: np.ndarray | None = None) -> str | None:
        """Why a frame with this stamp (and camera pose) would be ignored now, or None when it would be used."""
        if self.instruction is None:
            return "no instruction"
        if self.state in ("done", "failed"):
            return "the session has returned its grasp; send a new instruction"
        if stamp_ns <= self.not_before_ns:
            return "stale: stamped before the last instruction or decision"
        if self.pending is not None and self.arrival_tolerance is not None and T_base_cam is not None:
            dist, angle = pose_error(T_base_cam, self.pending.T_base_cam)
            tol_m, tol_deg = self.arrival_tolerance
            if dist > tol_m or angle > tol_deg:
                return f"camera not at the requested view yet ({dist:.3f} m, {angle:.1f} deg away)"
        return None

    def ignore(self, why: str) -> Output:
        """Count a frame as ignored (why: :meth:`check_frame`'s reason, or the wrapper's, e.g. no TF)."""
        self.frames_ignored += 1
        self.last_ignored = why
        return Output("none", self.status())

    def reject(self, why: str, stamp_ns: int | None = None) -> Output:
        """Report a bad frame (see the module doc): the status ``error``, ``frames_rejected``, the log; the session
        is left as it was. What to publish (nothing but the status)."""
        self.frames_rejected += 1
        self.error = why if stamp_ns is None else f"frame at {stamp_ns * 1e-9:.6f} s: {why}"
        if why != self._last_logged:
            self._last_logged = why
            self._log(f"rejected {self.error}")
        if self.session is None or not self.session.trace:
            self._close()                              # the first step failed: the next frame starts afresh
        if self.instruction is not None and self.state not in ("done", "failed"):
            self.state = "waiting_for_view" if self.pending is not None else "waiting_for_frame"
        return Output("none", self.status())

    def _log(self, text: str) -> None:
        try:
            self.log(f"atap planner: {text}")
        except Exception:            # a broken logger must not stop the node either
            pass

    def handle_messages(self, color, depth, info, T_base_cam, labels=None, T_base_ee=None, color_type=decode.IMAGE,
                        depth_type=decode.IMAGE, labels_type=decode.IMAGE,
                        topics=("color", "depth", "masks")) -> Output:
        """:func:`frame_from_messages` then :meth:`handle_frame`; never raises on a bad message. T_base_cam: the
        camera pose looked up in TF at the colour stamp, None when the lookup failed (the frame is rejected)."""
        try:
            stamp_ns = stamp_to_ns(color.header.stamp)
        except Exception as e:
            return self.reject(f"colour message without a header stamp ({type(e).__name__}: {e})")
        why = self.check_frame(stamp_ns)
        if why is not None:
            return self.ignore(why)
        if T_base_cam is None:
            return self.reject(f"no TF for the camera at the colour stamp (topics {topics[0]}, {topics[1]})",
                               stamp_ns)
        try:
            frame = frame_from_messages(color, depth, info, T_base_cam, labels, T_base_ee, color_type, depth_type,
                                        labels_type, topics)
        except Exception as e:       # UnsupportedEncodingError, a size mismatch, a malformed message
            return self.reject(f"{type(e).__name__}: {e}", stamp_ns)
        return self.handle_frame(frame)

    def handle_frame(self, frame: Frame) -> Output:
        """Use, ignore or reject one frame (never raises on a bad one); what to publish."""
        T = frame.T_base_cam
        if T is None:
            why = self.check_frame(frame.stamp_ns)
            return self.ignore(why) if why is not None else self.reject("no TF for the camera", frame.stamp_ns)
        try:
            obs = frame.observation().validate()
        except Exception as e:       # InvalidObservationError: sizes, NaN / non-rigid pose, no valid depth
            why = self.check_frame(frame.stamp_ns)
            return self.ignore(why) if why is not None else self.reject(f"{type(e).__name__}: {e}", frame.stamp_ns)
        why = self.check_frame(frame.stamp_ns, obs.T_base_cam)
        if why is not None:
            return self.ignore(why)
        if self.masks:
            if frame.labels is None:
                return self.reject("this node reads a masks topic but the frame has no label image", frame.stamp_ns)
            if np.shape(frame.labels) != obs.depth.shape:
                return self.reject(f"label image is {np.shape(frame.labels)}, the frame {obs.depth.shape}",
                                   frame.stamp_ns)
            self._labels[:] = [frame.labels]           # RecordedMasks reads label_images[i]: this frame's
            self._provider.i = 0
        self.state, self.error = "planning", None
        try:
            if self.session is None:
                self._robot = robot_for(self.robot_name, self.config.planned_hand)
                atap = ATAP(self.config, robot=self._robot, mask_provider=self._provider)
                self.session = atap.start(self.instruction, obs)
                decision = self.session.step()
            else:
                decision = self.session.step(obs)
        except Exception as e:       # AtapError (a bad frame, perception) or a bug: a live node keeps running
            return self.reject(f"{type(e).__name__}: {e}", frame.stamp_ns)
        self.frames_used += 1
        return self._publish(decision)

    def _publish(self, decision: NextView | GraspDecision) -> Output:
        self.decision = decision.to_dict()
        self.not_before_ns = int(self.clock())
        if isinstance(decision, NextView):
            self.pending, self.state = decision, "waiting_for_view"
            return Output("view", self.status(), T=np.asarray(decision.T_base_cam, float))
        self.pending = None
        if not decision.ok or decision.T_base_grasp is None:
            self.state = "failed"
            return Output("none", self.status())
        self.state = "done"
        return Output("grasp", self.status(), T=np.asarray(decision.T_base_grasp, float), width=float(decision.width))

    def status(self) -> dict:
        """JSON-able: state (idle | waiting_for_frame | planning | waiting_for_view | done | failed), the
        instruction, frame counts (used, ignored, rejected), the latest decision's dict, the latest step's trace
        summary, the error (why the last frame was rejected) and why the last frame was ignored."""
        s = self.session
        return jsonable({"state": self.state, "instruction": self.instruction, "step": None if s is None else s.t,
                "frames_used": self.frames_used, "frames_ignored": self.frames_ignored,
                "frames_rejected": self.frames_rejected,
                "last_ignored": self.last_ignored, "error": self.error, "decision": self.decision,
                "trace": trace_summary(s), "notes": [] if s is None else list(s.notes)[-10:]})

    def _close(self) -> None:
        close = getattr(self._robot, "close", None)
        if close is not None:
            close()
        self.session, self._robot, self.pending = None, None, None
