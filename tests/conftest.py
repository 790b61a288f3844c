"""The test session's shared scene cache: every test that draws a scene without naming a cache reads it.

``tests/data/scene_cache`` holds the accepted draws of the scenes the fast suite uses (``make test-cache``
rewrites it). Each run copies it into one temporary directory that all xdist workers share (a scene one
worker draws, the others reuse), and points ``$ATAP_SCENE_CACHE`` there, so no scene is drawn twice and
a committed one is not drawn at all. A cached scene is the scene drawn without a cache
(``tests/test_scene_cache.py``); the tests of the sampler itself draw with ``cache_dir=""``.
With ``ATAP_TEST_SCENE_CACHE=write`` the session writes into ``tests/data/scene_cache`` itself.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from pathlib import Path

from atap.sim.scene_cache import CACHE_ENV

COMMITTED = Path(__file__).parent / "data" / "scene_cache"
_made: list[Path] = []      # the copy this process made (removed at its end; xdist workers inherit the master's)


def _session_cache() -> Path:
    """The run's shared copy of COMMITTED (one per xdist run, made once under a lock)."""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid{os.getpid()}"
    root = Path(tempfile.gettempdir()) / f"atap-test-scenes-{run}"
    with open(f"{root}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not root.exists():
            tmp = Path(tempfile.mkdtemp(dir=root.parent, prefix=root.name + "."))
            for f in COMMITTED.glob("*.json") if COMMITTED.is_dir() else []:
                shutil.copy2(f, tmp / f.name)
            tmp.rename(root)
            _made.append(root)
    return root


def pytest_configure(config):
    if os.environ.get("ATAP_TEST_SCENE_CACHE") == "write":
        COMMITTED.mkdir(parents=True, exist_ok=True)
        os.environ[CACHE_ENV] = str(COMMITTED)
    elif not os.environ.get(CACHE_ENV):
        os.environ[CACHE_ENV] = str(_session_cache())


def pytest_unconfigure(config):
    for root in _made:
        shutil.rmtree(root, ignore_errors=True)
        Path(f"{root}.lock").unlink(missing_ok=True)
