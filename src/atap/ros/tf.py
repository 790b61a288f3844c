"""A buffer of a bag's /tf and /tf_static transforms, looked up by frame chain and time.

The frames form a tree (each child frame has one parent). :meth:`TFBuffer.lookup` composes the chain
target <- common ancestor -> source; each dynamic edge is interpolated at the asked time between its two
nearest samples (translation linearly, rotation by quaternion slerp, ``scipy.spatial.transform.Slerp``), as
tf2 does; static edges hold at every time. Like tf2 it does not extrapolate: a time outside a dynamic edge's
samples raises :class:`~atap.ros.errors.TransformExtrapolationError`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from atap.ros.errors import TransformError, TransformExtrapolationError


def _frame(name: str) -> str:
    return str(name).lstrip("/")     # ROS 1 frames may carry a leading slash ("/panda_link0")


def transform(translation, quaternion) -> np.ndarray:
    """(4, 4) of a translation (3,) and a unit quaternion (4,) x, y, z, w."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(quaternion, float)).as_matrix()
    T[:3, 3] = np.asarray(translation, float)
    return T


class _Edge:
    """Samples of one parent -> child transform: times (n,) int64 ns, translations (n, 3), rotations (n,)."""

    def __init__(self, parent: str):
        self.parent = parent
        self.samples: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.static: np.ndarray | None = None
        self._arrays = None

    def add(self, t: int | None, xyz: np.ndarray, quat: np.ndarray) -> None:
        if t is None:
            self.static = transform(xyz, quat)
        else:
            self.samples[int(t)] = (np.asarray(xyz, float), np.asarray(quat, float))
            self._arrays = None

    def arrays(self):
        if self._arrays is None:
            ts = np.array(sorted(self.samples), np.int64)
            self._arrays = (ts, np.array([self.samples[t][0] for t in ts]),
                            Rotation.from_quat(np.array([self.samples[t][1] for t in ts])))
        return self._arrays

    def at(self, t: int, child: str) -> np.ndarray:
        """(4, 4) T_parent_child at time t (ns)."""
        if self.static is not None:
            return self.static
        ts, xyz, rot = self.arrays()
        if t < ts[0] or t > ts[-1]:
            raise TransformExtrapolationError(
                f"transform {self.parent} -> {child} is not known at t={t * 1e-9:.6f} s: its {len(ts)} /tf "
                f"sample(s) span [{ts[0] * 1e-9:.6f}, {ts[-1] * 1e-9:.6f}] s (no extrapolation)")
        i = int(np.searchsorted(ts, t, side="right")) - 1
        if ts[i] == t:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = rot[i].as_matrix(), xyz[i]
            return T
        a = (t - ts[i]) / float(ts[i + 1] - ts[i])
        T = np.eye(4)
        T[:3, :3] = Slerp([0.0, 1.0], rot[i:i + 2])([a]).as_matrix()[0]
        T[:3, 3] = (1 - a) * xyz[i] + a * xyz[i + 1]
        return T


class TFBuffer:
    """All transforms of a bag: ``add`` each ``geometry_msgs/TransformStamped``, then ``lookup``."""

    def __init__(self):
        self.edges: dict[str, _Edge] = {}    # child frame -> its edge from the parent

    def add(self, parent: str, child: str, stamp_ns: int | None, translation, quaternion) -> None:
        """Record T_parent_child (translation (3,), quaternion (4,) xyzw) at stamp_ns, or static when None."""
        parent, child = _frame(parent), _frame(child)
        edge = self.edges.get(child)
        if edge is not None and edge.parent != parent:
            raise TransformError(f"frame {child!r} has two parents in the bag's TF: {edge.parent!r} and {parent!r}")
        if edge is None:
            edge = self.edges[child] = _Edge(parent)
        edge.add(stamp_ns, translation, quaternion)

    def add_message(self, msg, static: bool) -> None:
        """Every transform of a ``tf2_msgs/TFMessage``."""
        for ts in msg.transforms:
            tr, q = ts.transform.translation, ts.transform.rotation
            stamp = None if static else int(ts.header.stamp.sec) * 1_000_000_000 + int(ts.header.stamp.nanosec)
            self.add(ts.header.frame_id, ts.child_frame_id, stamp, (tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))

    @property
    def frames(self) -> set[str]:
        """Every frame named in the buffer."""
        return set(self.edges) | {e.parent for e in self.edges.values()}

    def describe_trees(self) -> str:
        """The frames grouped by tree: "tree 'a': a, b, c; tree 'x': x, y" (roots first, then sorted)."""
        trees: dict[str, list[str]] = {}
        for f in sorted(self.frames):
            trees.setdefault(self._to_root(f)[-1], []).append(f)
        return "; ".join(f"tree {root!r}: {', '.join([root] + [f for f in fs if f != root])}"
                         for root, fs in sorted(trees.items())) or "none"

    def _to_root(self, frame: str) -> list[str]:
        """[frame, parent, grandparent, ..., root]."""
        path = [frame]
        while path[-1] in self.edges:
            path.append(self.edges[path[-1]].parent)
            if len(path) > len(self.edges) + 1:
                raise TransformError(f"the bag's TF has a cycle through {frame!r}")
        return path

    def chain(self, target: str, source: str) -> tuple[list[str], list[str]]:
        """(frames from source up to the common ancestor, frames from target up to it); TransformError if none."""
        target, source = _frame(target), _frame(source)
        known = self.frames
        for role, f in (("target", target), ("source", source)):
            if f not in known:
                raise TransformError(f"no transform from {source!r} to {target!r}: {role} frame {f!r} is not in the "
                                     f"bag's /tf or /tf_static (frames: {', '.join(sorted(known)) or 'none'})")
        up_s, up_t = self._to_root(source), self._to_root(target)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            raise TransformError(f"no transform from {source!r} to {target!r}: they are in separate TF trees "
                                 f"(roots {up_s[-1]!r} and {up_t[-1]!r}; no /tf or /tf_static transform joins them); "
                                 f"the bag's frames: {self.describe_trees()}")
        return up_s[:up_s.index(common) + 1], up_t[:up_t.index(common) + 1]

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """(4, 4) T_target_source at stamp_ns: a point in ``source`` coordinates to ``target`` coordinates."""
        up_s, up_t = self.chain(target, source)

        def to_ancestor(path: list[str]) -> np.ndarray:
            T = np.eye(4)
            for child in path[:-1]:
                T = self.edges[child].at(stamp_ns, child) @ T
            return T

        try:
            T_a_s, T_a_t = to_ancestor(up_s), to_ancestor(up_t)
        except TransformExtrapolationError as e:
            raise TransformExtrapolationError(f"cannot transform {source!r} into {target!r}: {e}") from None
        R, p = T_a_t[:3, :3], T_a_t[:3, 3]
        inv = np.eye(4)
        inv[:3, :3], inv[:3, 3] = R.T, -R.T @ p
        return inv @ T_a_s
