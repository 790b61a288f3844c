"""A bag (``rosbags.highlevel.AnyReader``: ROS 1 ``.bag``, ROS 2 sqlite3 / mcap) into synchronized frames.

Two passes over the bag: the first reads every header stamp, camera info and /tf + /tf_static transform and
matches colour, depth (and masks) by :func:`atap.ros.sync.approximate_sync`; the second decodes only the
matched images and yields one :class:`BagFrame` per set, in time order. A frame's intrinsics are those of
the latest camera info stamped at most ``tolerance`` after it (else the bag's first); its T_base_cam is the
TF chain base_frame <- camera_frame at the colour image's stamp (:class:`atap.ros.tf.TFBuffer`).
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atap.errors import InvalidObservationError, MissingDependencyError
from atap.observation import Observation
from atap.ros.decode import CAMERA_INFO, COMPRESSED, IMAGE, camera_matrix, decode_color, decode_depth, decode_labels, \
    stamp_ns
from atap.ros.errors import BagError, BagSyncError, BagTopicError, CorruptBagError, \
    TransformExtrapolationError
from atap.ros.options import BagSpec
from atap.ros.sync import approximate_sync, closest_spread
from atap.ros.tf import TFBuffer

INSTALL_HINT = "pip install -r requirements-ros.lock  (or pip install 'atap[ros]')"
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")      # tf/tfMessage: old ROS 1 bags
_IMAGES = (IMAGE, COMPRESSED)
_ROLE_TYPES = {"color": _IMAGES, "depth": _IMAGES, "masks": _IMAGES, "info": (CAMERA_INFO,),
               "tf": TF_MESSAGES, "tf_static": TF_MESSAGES}


def require_rosbags():
    """``rosbags`` modules (highlevel, typesys), or MissingDependencyError with the install hint."""
    try:
        import rosbags.highlevel
        import rosbags.typesys
    except ImportError as e:
        raise MissingDependencyError(f"reading ROS bags needs the 'rosbags' package, which is not installed: "
                                     f"{INSTALL_HINT}") from e
    return rosbags.highlevel, rosbags.typesys


@dataclass(frozen=True)
class BagFrame:
    """One synchronized frame: index (0..), stamp_ns (the colour header stamp), obs (sim = None) and labels
    ((H, W) int64 label image of the masks topic, or None)."""

    index: int
    stamp_ns: int
    obs: Observation
    labels: np.ndarray | None = None


def bag_path(path: str | Path) -> Path:
    """The path AnyReader opens: a ``.bag`` file, or a ROS 2 bag directory (a ``.db3`` / ``.mcap`` file inside
    one with its metadata.yaml is taken as its directory)."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {p} does not exist")
    if p.is_file() and p.suffix != ".bag":
        if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
            return p.parent
        raise BagError(f"{p} is not a ROS 1 .bag file nor a ROS 2 bag directory (with metadata.yaml); give the "
                       "ROS 2 bag's directory")
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise BagError(f"{p} is a directory without metadata.yaml: not a ROS 2 bag")
    return p


REPAIR_HINT = "damaged or not a bag (one cut short may be repaired by `rosbag reindex` / `ros2 bag reindex`)"


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _open(path: Path):
    """An open AnyReader; CorruptBagError (one line) for a file rosbags cannot open, whatever it raises."""
    highlevel, typesys = require_rosbags()
    try:   # bags without embedded definitions (older ROS 2 sqlite3 bags) read with the Humble types
        reader = highlevel.AnyReader([path], default_typestore=typesys.get_typestore(typesys.Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:       # AnyReaderError, or e.g. UnicodeDecodeError from a file of random bytes
        raise CorruptBagError(f"cannot read bag {path} ({_one_line(e)}): {REPAIR_HINT}") from None
    return reader


def _messages(reader, conns, path: Path):
    """(connection, raw) of ``reader.messages``; CorruptBagError when reading fails part-way (a damaged chunk
    or database page)."""
    it = None
    while True:
        try:
            it = it or iter(reader.messages(connections=conns))
            conn, _, raw = next(it)
        except StopIteration:
            return
        except Exception as e:       # AnyReaderError, apsw.CorruptError, struct.error, ...
            raise CorruptBagError(f"cannot read bag {path} ({_one_line(e)}): {REPAIR_HINT}") from None
        yield conn, raw


def _deserialize(reader, raw, conn, path: Path):
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as e:
        raise CorruptBagError(f"bag {path}: a {conn.msgtype} message on {conn.topic} does not deserialize "
                              f"({_one_line(e)}); the bag is damaged or its message definitions are wrong") from None


def _topic_list(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} [{m}]" for t, m in sorted(topics.items())) or "none"


def _roles(spec: BagSpec, topics: dict[str, str], path: Path) -> dict[str, str]:
    """{topic: role} of the topics to read; BagTopicError for a required one missing or of the wrong type."""
    want = {"color": spec.color, "depth": spec.depth, "info": spec.info, "masks": spec.masks,
            "tf": spec.tf, "tf_static": spec.tf_static}
    out: dict[str, str] = {}
    for role, topic in want.items():
        if topic is None:
            continue
        if topic not in topics:
            if role in ("tf", "tf_static"):
                continue               # either may be absent; a missing chain is reported by frames
            raise BagTopicError(f"{role} topic {topic!r} is not in {path}; the bag has: {_topic_list(topics)} "
                                f"(set it with --{role}-topic)")
        if topics[topic] not in _ROLE_TYPES[role]:
            raise BagTopicError(f"{role} topic {topic!r} is {topics[topic]}, expected "
                                f"{' or '.join(_ROLE_TYPES[role])}; the bag has: {_topic_list(topics)}")
        if topic in out:
            raise BagTopicError(f"topic {topic!r} is given as both the {out[topic]} and the {role} topic")
        out[topic] = role
    return out


class _Index:
    """What the first pass keeps: stamps per image stream, camera infos, the TF buffer."""

    def __init__(self):
        self.stamps: dict[str, list[int]] = {"color": [], "depth": [], "masks": []}
        self.infos: list[tuple[int, np.ndarray, tuple[int, int]]] = []
        self._info_stamps: list[int] | None = None
        self.tf = TFBuffer()

    def add(self, role: str, msg) -> None:
        if role in self.stamps:
            self.stamps[role].append(stamp_ns(msg.header))
        elif role == "info":
            self.infos.append((stamp_ns(msg.header), *camera_matrix(msg)))
        else:
            self.tf.add_message(msg, static=role == "tf_static")

    def camera_info(self, t: int, tolerance: int) -> tuple[np.ndarray, tuple[int, int]]:
        """K (3, 3) and (width, height) of the latest info stamped at most ``tolerance`` after t (else the first)."""
        if self._info_stamps is None or len(self._info_stamps) != len(self.infos):
            self.infos.sort(key=lambda x: x[0])
            self._info_stamps = [s for s, _, _ in self.infos]
        i = bisect.bisect_right(self._info_stamps, t + tolerance) - 1
        return self.infos[max(i, 0)][1:]


def read_frames(path: str | Path, spec: BagSpec = BagSpec(), strict_tf: bool = False,
                notes: list[str] | None = None) -> Iterator[BagFrame]:
    """Synchronized frames of a bag, in time order (a generator; the bag stays open while it runs).

    A frame whose TF is not known at its stamp (before the first /tf sample or after the last) is skipped and
    noted in ``notes`` (strict_tf: raised instead); a missing TF chain raises TransformError at once.
    """
    highlevel, _ = require_rosbags()
    path = bag_path(path)
    notes = notes if notes is not None else []
    reader = _open(path)
    try:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        role_of = _roles(spec, topics, path)
        conns = [c for c in reader.connections if c.topic in role_of]
        index = _Index()
        for conn, raw in _messages(reader, conns, path):
            index.add(role_of[conn.topic], _deserialize(reader, raw, conn, path))
        streams = {r: index.stamps[r] for r in ("color", "depth", "masks") if r != "masks" or spec.masks}
        for role, stamps in [*streams.items(), ("info", index.infos)]:
            if not stamps:
                topic = getattr(spec, role)
                raise BagTopicError(f"{role} topic {topic!r} of {path} has no messages; the bag has: "
                                    f"{_topic_list(topics)}")
        index.tf.chain(spec.base_frame, spec.camera_frame)
        if spec.ee_frame:
            index.tf.chain(spec.base_frame, spec.ee_frame)
        tol = int(round(spec.tolerance * 1e9))
        sets = approximate_sync(streams, tol, pivot="color")
        if not sets:
            raise _sync_error(streams, spec, path)
        unmatched = len(streams["color"]) - len(sets)
        if unmatched:
            notes.append(f"{unmatched} of {len(streams['color'])} colour images had no depth"
                         f"{'/masks' if spec.masks else ''} partner within {spec.tolerance} s")
        poses = _poses(index, sets, spec, strict_tf, notes)
        yield from _decode(reader, conns, role_of, index, sets, poses, spec, path)
    except highlevel.AnyReaderError as e:      # anything else rosbags reports on a damaged bag
        raise CorruptBagError(f"cannot read bag {path} ({_one_line(e)}): {REPAIR_HINT}") from None
    finally:
        reader.close()


def _sync_error(streams: dict[str, list[int]], spec: BagSpec, path: Path) -> BagSyncError:
    """Why no set synchronized: the closest colour-depth (and colour-masks) offsets against the tolerance, and
    the --sync-tolerance that would admit the closest set."""
    spread, offsets = closest_spread(streams, "color")
    span = "; ".join(f"{len(s)} {r} stamps in [{min(s) * 1e-9:.3f}, {max(s) * 1e-9:.3f}] s"
                     for r, s in streams.items())
    near = ", ".join(f"colour-{r} {o * 1e-9:.4f} s" for r, o in offsets.items())
    if spread > int(round(spec.tolerance * 1e9)):
        why = f"more than the sync tolerance {spec.tolerance:g} s"
        need = -(-spread // 1_000_000) / 1000             # seconds, rounded up to the millisecond
    else:                # within it, but no such messages are each other's nearest (bursts, repeated stamps)
        why = f"within the sync tolerance {spec.tolerance:g} s but not each other's nearest messages"
        need = 2 * spec.tolerance
    return BagSyncError(
        f"no synchronized frames in {path}: the closest stamps are {near} apart (the closest set spans "
        f"{spread * 1e-9:.4f} s), {why} ({span}); raise it with --sync-tolerance SEC, e.g. --sync-tolerance "
        f"{need:g} (BagSpec.tolerance in the library), or check the topics are the same camera's",
        closest=spread * 1e-9, tolerance=spec.tolerance)


def _poses(index: _Index, sets: list[dict[str, int]], spec: BagSpec, strict_tf: bool, notes: list[str]) -> dict:
    """{set number: (T_base_cam (4, 4), T_base_ee (4, 4) or None)} of the sets whose TF is known."""
    poses, skipped, last = {}, 0, None
    for k, s in enumerate(sets):
        t = index.stamps["color"][s["color"]]
        try:
            T = index.tf.lookup(spec.base_frame, spec.camera_frame, t)
            E = index.tf.lookup(spec.base_frame, spec.ee_frame, t) if spec.ee_frame else None
        except TransformExtrapolationError as e:
            if strict_tf:
                raise
            skipped, last = skipped + 1, e
            continue
        poses[k] = (T, E)
    if skipped:
        notes.append(f"skipped {skipped} of {len(sets)} synchronized frames outside the TF samples ({last})")
    if not poses:
        raise TransformExtrapolationError(f"no synchronized frame has a TF pose: {last}")
    return poses


def _decode(reader, conns, role_of, index: _Index, sets, poses, spec: BagSpec, path: Path) -> Iterator[BagFrame]:
    """Second pass: decode the images of the kept sets; yield their frames in order."""
    wanted = {r: {} for r in ("color", "depth", "masks")}
    for k in poses:
        for role, i in sets[k].items():
            wanted[role][i] = k
    order = sorted(poses)
    pending: dict[int, dict] = {k: {} for k in order}
    need = 3 if spec.masks else 2
    counters = {r: 0 for r in wanted}
    nxt, out = 0, 0
    decoders = {"color": decode_color, "depth": decode_depth, "masks": decode_labels}
    for conn, raw in _messages(reader, conns, path):
        role = role_of[conn.topic]
        if role not in wanted:
            continue
        i, counters[role] = counters[role], counters[role] + 1
        k = wanted[role].get(i)
        if k is None:
            continue
        pending[k][role] = decoders[role](_deserialize(reader, raw, conn, path), conn.msgtype, conn.topic)
        while nxt < len(order) and len(pending[order[nxt]]) == need:
            k = order[nxt]
            yield _frame(out, index, sets[k], pending.pop(k), poses[k], spec, path)
            nxt, out = nxt + 1, out + 1


def _frame(i: int, index: _Index, s: dict, images: dict, pose, spec: BagSpec, path: Path) -> BagFrame:
    t = index.stamps["color"][s["color"]]
    K, (w, h) = index.camera_info(t, int(round(spec.tolerance * 1e9)))
    rgb, depth = images["color"], images["depth"]
    where = f"{path} frame {i} (t={t * 1e-9:.6f} s)"
    if (w, h) != (0, 0) and (w, h) != (rgb.shape[1], rgb.shape[0]):
        raise InvalidObservationError(f"{where}: camera info {spec.info} is {w}x{h} but the {spec.color} image is "
                                      f"{rgb.shape[1]}x{rgb.shape[0]}")
    try:
        obs = Observation(rgb=rgb, depth=depth, K=K, T_base_cam=pose[0], T_base_ee=pose[1]).validate()
    except InvalidObservationError as e:
        raise InvalidObservationError(f"{where}: {e} (colour {spec.color}, depth {spec.depth})") from e
    labels = images.get("masks")
    if labels is not None and labels.shape != depth.shape:
        raise InvalidObservationError(f"{where}: masks {spec.masks} are {labels.shape}, the frame {depth.shape}")
    return BagFrame(index=i, stamp_ns=t, obs=obs, labels=labels)
