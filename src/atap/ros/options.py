"""What to read from a bag: topics, TF frames and the sync tolerance (RealSense ``realsense2_camera`` defaults)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass


@dataclass(frozen=True)
class BagSpec:
    """Topics and frames of an eye-in-hand RGB-D bag.

    color / depth: ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` topics (depth aligned to colour);
    info: the colour ``sensor_msgs/CameraInfo`` (its K is the frame's intrinsics);
    masks: optional label image topic (0 none, 1 target, 2.. other objects), as a recording's masks;
    base_frame / camera_frame: T_base_cam is the transform of camera_frame (an optical frame: OpenCV axes)
    in base_frame; ee_frame: optional end-effector frame for T_base_ee;
    tolerance: seconds; the header stamps of one synchronized frame's images span at most this.
    """

    color: str = "/camera/color/image_raw"
    depth: str = "/camera/aligned_depth_to_color/image_raw"
    info: str = "/camera/color/camera_info"
    masks: str | None = None
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    base_frame: str = "panda_link0"
    camera_frame: str = "camera_color_optical_frame"
    ee_frame: str | None = None
    tolerance: float = 0.02


def add_bag_arguments(p: argparse.ArgumentParser) -> None:
    """The options that fill a :class:`BagSpec` (plus --instruction and --robot) on a sub-command."""
    d = BagSpec()
    g = p.add_argument_group("bag replay (needs `pip install -r requirements-ros.lock`; docs/ros.md)")
    g.add_argument("--instruction", default=None, help="the task instruction, e.g. 'pour some water' (a bag has none)")
    g.add_argument("--robot", default="perceived", choices=["perceived", "panda", "none"],
                   help="reachability model (default: perceived)")
    g.add_argument("--color-topic", default=d.color, help=f"Image or CompressedImage (default {d.color})")
    g.add_argument("--depth-topic", default=d.depth, help=f"aligned depth: Image, compressedDepth (default {d.depth})")
    g.add_argument("--info-topic", default=d.info, help=f"CameraInfo of the colour camera (default {d.info})")
    g.add_argument("--masks-topic", default=None, help="optional label image topic (0 none, 1 target, 2.. others); "
                                                       "default: the geometric segmenter")
    g.add_argument("--base-frame", default=d.base_frame, help=f"robot base TF frame (default {d.base_frame})")
    g.add_argument("--camera-frame", default=d.camera_frame,
                   help=f"camera optical TF frame (default {d.camera_frame})")
    g.add_argument("--ee-frame", default=None, help="end-effector TF frame for T_base_ee (default: not read)")
    g.add_argument("--sync-tolerance", type=float, default=d.tolerance, metavar="SEC",
                   help=f"max spread of one frame's image stamps, seconds (default {d.tolerance})")


def spec_from_args(args: argparse.Namespace) -> BagSpec:
    """The :class:`BagSpec` of parsed :func:`add_bag_arguments` options."""
    return BagSpec(color=args.color_topic, depth=args.depth_topic, info=args.info_topic, masks=args.masks_topic,
                   base_frame=args.base_frame, camera_frame=args.camera_frame, ee_frame=args.ee_frame,
                   tolerance=args.sync_tolerance)
