"""The test session's shared scene cache: every test that draws a scene without naming a cache reads it.

``tests/data/scene_cache`` holds the accepted draws of the scenes the fast suite uses (``make test-cache``
rewrites it). Each run copies it into one temporary directory that all xdist workers share (a scene one
worker draws, the others reuse), and points ``$ATAP_SCENE_CACHE`` there, so no scene is drawn twice and
a committed one is not drawn at all. A cached scene is the scene drawn without a cache
(``tests/test_scene_cache.py``); the tests of the sampler itself draw with ``cache_dir=""``.
With ``ATAP_TEST_SCENE_CACHE=write`` the session writes into ``tests/data/scene_cache`` itself.

``make test`` hands whole files to the xdist workers (``--dist loadfile --no-loadscope-reorder``) in
collection order; ``pytest_collection_modifyitems`` puts the longest files first (SLOWEST_FIRST), so that
the workers end together (longest-processing-time-first scheduling) instead of one worker taking a
long file last. Each worker runs its BLAS and OpenMP on one thread: with one worker per core, more
threads only oversubscribe the cores (their spin-waits made the suite 1.7× slower).
"""

from __future__ import annotations

import os

from atap.eval.executors import THREAD_ENV      # stdlib only: numpy is not loaded yet

if os.environ.get("PYTEST_XDIST_WORKER"):    # before numpy / Open3D load: one thread each, as bench workers
    for _var, _n in THREAD_ENV.items():
        os.environ.setdefault(_var, _n)

import fcntl  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from atap.sim.scene_cache import CACHE_ENV  # noqa: E402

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


#: The files with the most test time, longest first (``pytest --durations=0`` summed per file; 2-core
#: machine, Dec 2026). A file missing here runs after them, in collection order; the list only orders.
SLOWEST_FIRST = (
    "test_gt_guard.py", "test_named_scenes.py", "test_grasp_stage_scenes.py", "test_bench.py",
    "test_baselines.py", "test_episode.py", "test_ros_bag.py", "test_scenes.py", "test_scene_fixture.py",
    "test_equation_paths.py", "test_viewer.py", "test_ros_node.py", "test_scene_cache.py",
    "test_registration.py", "test_contact_graspnet.py", "test_objects.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))     # stable: keeps order within a file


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
