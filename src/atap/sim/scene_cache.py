"""On-disk cache of accepted scene draws, so that every method of a benchmark pays the solvability
check (GT planning plus trial executions, several seconds) once per (task, seed), not once per run.

An entry records which attempt of ``sample_scene`` was accepted, the rejections before it and the
verified GT grasp. A hit rebuilds only that attempt, with the check skipped. ``sample_scene``
rebuilds the accepted attempt on a miss too, so the episode's world never carries the trials'
physics history (PyBullet keeps contact caches across restoreState) and a run gives the same rows
with or without a cache.

The key hashes everything the draw depends on: task, seed, the world / scene / execution configs,
the user-objects file's bytes, the source of the packages the sampler runs (``atap.sim``,
``atap.geometry`` and the modules they import) and the PyBullet version. Any change there is a
miss, never a stale scene. Entries are written atomically (temp file + rename), and
:meth:`SceneCache.locked` holds a per-entry file lock while one worker draws, so workers that share
a directory (the benchmark runs a seed's methods side by side) draw each scene once.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

import numpy as np

from atap.sim.gt_antipodal import GTGrasp

_PACKAGE = Path(__file__).resolve().parents[1]
CACHE_ENV = "ATAP_SCENE_CACHE"  #: a directory every draw shares when its caller names none (see default_cache_dir)
_SOURCES = ("sim", "geometry", "robot.py", "observation.py", "config_io.py", "errors.py")
#: Files of atap.sim that no draw runs: the sensor model (the sampler reads noise-free renders,
#: scenes.scene_world_dict) and the other backends, which build a scene after it is drawn (atap.sim.backends).
_NOT_SAMPLED = ("sensors.py", "backends.py", "scene_spec.py")


@lru_cache(maxsize=1)
def sampler_code_hash() -> str:
    """sha1 of the sampler's source files and the PyBullet version."""
    import pybullet

    h = hashlib.sha1(str(pybullet.getAPIVersion()).encode())
    for name in _SOURCES:
        root = _PACKAGE / name
        for f in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            if f.name in _NOT_SAMPLED or f.parent.name == "maniskill":
                continue
            h.update(str(f.relative_to(_PACKAGE)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def default_cache_dir() -> str | None:
    """The shared cache directory of draws whose caller names none: ``$ATAP_SCENE_CACHE``, or None (no cache).

    Set it once (a cluster's shared disk, the test suite's cache) and the demo, the benchmark, ``atap scene
    stats`` and ``sample_scene`` all reuse accepted draws; rows are the same with or without it."""
    return os.environ.get(CACHE_ENV) or None


def scene_key(task: str, seed: int, configs: dict, objects_file: str | None) -> str:
    """Cache key (sha1 hex) of one draw; configs: JSON-able config dicts by name."""
    objects = hashlib.sha1(Path(objects_file).read_bytes()).hexdigest() if objects_file else None
    blob = json.dumps({"task": task, "seed": int(seed), "configs": configs, "objects": objects,
                       "code": sampler_code_hash()}, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()


class SceneCache:
    """Accepted draws under ``root`` (one JSON file per key)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def _path(self, task: str, seed: int, key: str) -> Path:
        return self.root / f"{task}-{int(seed)}-{key[:16]}.json"

    @contextmanager
    def locked(self, task: str, seed: int, key: str):
        """Exclusive lock of one entry (blocks while another process holds it)."""
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self._path(task, seed, key).with_suffix(".lock"), "w") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def load(self, task: str, seed: int, key: str) -> dict | None:
        """{"attempt", "rejected", "gt_grasp" (GTGrasp or None)} or None on a miss (or an unreadable entry)."""
        path = self._path(task, seed, key)
        try:
            d = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        if d.get("key") != key:
            return None
        g = d["gt_grasp"]
        d["gt_grasp"] = None if g is None else GTGrasp(np.array(g["T_base_grasp"]), float(g["width"]),
                                                        np.array(g["contacts"]), float(g["quality"]))
        return d

    def store(self, task: str, seed: int, key: str, attempt: int, rejected: dict, gt_grasp: GTGrasp | None
              ) -> None:
        """Write one entry atomically (floats round-trip exactly through JSON)."""
        g = None if gt_grasp is None else {"T_base_grasp": gt_grasp.T_base_grasp.tolist(),
                                           "width": float(gt_grasp.width),
                                           "contacts": np.asarray(gt_grasp.contacts).tolist(),
                                           "quality": float(gt_grasp.quality)}
        d = {"key": key, "task": task, "seed": int(seed), "attempt": int(attempt), "rejected": dict(rejected),
             "gt_grasp": g, "code": sampler_code_hash()}
        self.root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.root, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(d, f)
        os.replace(tmp, self._path(task, seed, key))
