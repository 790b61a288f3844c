"""``sensor_msgs`` images and camera info (as ``rosbags`` deserializes them) to numpy arrays.

Supported:

- colour ``sensor_msgs/Image``: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` -> (H, W, 3) uint8 RGB;
- colour ``sensor_msgs/CompressedImage``: JPEG or PNG (``image_transport`` "compressed"), decoded by Pillow;
- depth ``sensor_msgs/Image``: ``16UC1`` / ``mono16`` (millimetres, 0 invalid), ``32FC1`` (metres; NaN, inf
  and <= 0 invalid) -> (H, W) float32 metres, NaN invalid;
- depth ``sensor_msgs/CompressedImage`` of ``compressed_depth_image_transport`` ("compressedDepth"): its
  12-byte header + PNG, of ``16UC1`` (millimetres) or ``32FC1`` (inverse-depth quantised); not RVL;
- labels (masks) ``sensor_msgs/Image`` ``mono16`` / ``16UC1`` / ``mono8`` / ``8UC1``, or a PNG CompressedImage.

Anything else raises :class:`~atap.ros.errors.UnsupportedEncodingError` naming the topic and what is supported.
"""

from __future__ import annotations

import io
import struct

import numpy as np

from atap.ros.errors import UnsupportedEncodingError

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"

#: encoding -> (numpy dtype, channels) of the raw ``sensor_msgs/Image`` encodings read here.
_RAW = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
        "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1), "32FC1": (np.float32, 1),
        "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1)}
COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
LABEL_ENCODINGS = ("mono16", "16UC1", "mono8", "8UC1")
_PNG = b"\x89PNG\r\n\x1a\n"


def stamp_ns(header) -> int:
    """A ``std_msgs/Header``'s stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _supported(kind: str) -> str:
    raw = {"colour": COLOR_ENCODINGS, "depth": DEPTH_ENCODINGS, "label": LABEL_ENCODINGS}[kind]
    comp = {"colour": "CompressedImage jpeg / png", "depth": "CompressedImage '16UC1; compressedDepth png' or "
            "'32FC1; compressedDepth png'", "label": "CompressedImage png"}[kind]
    return f"Image {', '.join(raw)}; {comp}"


def raw_array(msg, topic: str, allowed: tuple[str, ...], kind: str) -> np.ndarray:
    """(H, W) or (H, W, C) array of a ``sensor_msgs/Image`` in its own dtype (row padding and byte order handled)."""
    enc = str(msg.encoding)
    if enc not in allowed:
        raise UnsupportedEncodingError(f"{topic}: {kind} encoding {enc!r} is not supported; supported: "
                                       f"{_supported(kind)}")
    dtype, ch = _RAW[enc]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * ch * dt.itemsize
    data = np.asarray(msg.data, np.uint8)
    if step < row or data.size < h * step:
        raise UnsupportedEncodingError(f"{topic}: a {h}x{w} {enc} image needs {h}x{row} bytes, the message has "
                                       f"step {step} and {data.size} bytes")
    rows = data[:h * step].reshape(h, step)[:, :row]
    a = np.ascontiguousarray(rows).view(dt).astype(dt.newbyteorder("="))
    return a.reshape(h, w, ch) if ch > 1 else a.reshape(h, w)


def _pil(data: np.ndarray, topic: str, kind: str, formats=("JPEG", "PNG")):
    from PIL import Image, UnidentifiedImageError

    try:
        im = Image.open(io.BytesIO(np.asarray(data, np.uint8).tobytes()))
        im.load()
    except (UnidentifiedImageError, OSError) as e:
        raise UnsupportedEncodingError(f"{topic}: cannot decode the compressed {kind} image ({e}); supported: "
                                       f"{_supported(kind)}") from None
    if im.format not in formats:
        raise UnsupportedEncodingError(f"{topic}: compressed {kind} format {im.format} is not supported; "
                                       f"supported: {_supported(kind)}")
    return im


def decode_color(msg, msgtype: str, topic: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a colour Image or CompressedImage."""
    if msgtype == COMPRESSED:
        if "compresseddepth" in str(msg.format).lower():
            raise UnsupportedEncodingError(f"{topic}: a compressedDepth image is not a colour image; supported: "
                                           f"{_supported('colour')}")
        return np.asarray(_pil(msg.data, topic, "colour").convert("RGB"))
    a = raw_array(msg, topic, COLOR_ENCODINGS, "colour")
    if msg.encoding.startswith("bgr"):
        a = a[..., [2, 1, 0]]
    return np.ascontiguousarray(a[..., :3])


def _millimetres(raw: np.ndarray) -> np.ndarray:
    d = raw.astype(np.float32) / np.float32(1000.0)
    d[raw == 0] = np.nan
    return d


def _metres(raw: np.ndarray) -> np.ndarray:
    d = np.asarray(raw, np.float32).copy()
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d


def decode_depth(msg, msgtype: str, topic: str) -> np.ndarray:
    """(H, W) float32 metric depth (metres, NaN invalid) of a depth Image or compressedDepth CompressedImage."""
    if msgtype == COMPRESSED:
        return _compressed_depth(msg, topic)
    a = raw_array(msg, topic, DEPTH_ENCODINGS, "depth")
    return _metres(a) if msg.encoding == "32FC1" else _millimetres(a)


def _compressed_depth(msg, topic: str) -> np.ndarray:
    """compressed_depth_image_transport: format "ENC; compressedDepth png", data = ConfigHeader (int32 format,
    float32 depthParam[2]) + PNG of uint16 (16UC1: millimetres; 32FC1: q with depth = A / (q - B), 0 invalid)."""
    fmt = str(msg.format)
    data = np.asarray(msg.data, np.uint8).tobytes()
    enc = fmt.split(";")[0].strip()
    if "compresseddepth" not in fmt.lower() or "rvl" in fmt.lower() or enc not in ("16UC1", "32FC1"):
        raise UnsupportedEncodingError(f"{topic}: compressed depth format {fmt!r} is not supported; supported: "
                                       f"{_supported('depth')}")
    header, body = (data[:12], data[12:]) if data[12:20] == _PNG else (None, data)
    q = np.asarray(_pil(np.frombuffer(body, np.uint8), topic, "depth", ("PNG",)))
    if q.dtype != np.uint16:
        raise UnsupportedEncodingError(f"{topic}: compressedDepth PNG must be 16-bit, got {q.dtype}")
    if enc == "16UC1":
        return _millimetres(q)
    if header is None:
        raise UnsupportedEncodingError(f"{topic}: a 32FC1 compressedDepth image needs its 12-byte header "
                                       "(the quantisation parameters)")
    _, qa, qb = struct.unpack("<iff", header)
    d = (np.float32(qa) / (q.astype(np.float32) - np.float32(qb))).astype(np.float32)
    d[q == 0] = np.nan
    return _metres(d)


def decode_labels(msg, msgtype: str, topic: str) -> np.ndarray:
    """(H, W) int64 label image (0 none, 1 target, 2.. others) of a mono Image or a PNG CompressedImage."""
    if msgtype == COMPRESSED:
        return np.asarray(_pil(msg.data, topic, "label", ("PNG",))).astype(np.int64)
    return raw_array(msg, topic, LABEL_ENCODINGS, "label").astype(np.int64)


def camera_matrix(msg) -> tuple[np.ndarray, tuple[int, int]]:
    """((3, 3) float64 K, (width, height)) of a ``sensor_msgs/CameraInfo`` (ROS 1 ``K`` or ROS 2 ``k``)."""
    k = getattr(msg, "k", None)
    if k is None:
        k = msg.K
    return np.asarray(k, float).reshape(3, 3), (int(msg.width), int(msg.height))
