"""The fast suite's xdist workers run one BLAS / OpenMP thread each (tests/conftest.py), as bench workers do."""

import os

import pytest


@pytest.mark.skipif(not os.environ.get("PYTEST_XDIST_WORKER"), reason="only xdist workers are limited")
def test_xdist_workers_run_one_thread_per_numeric_library():
    import numpy  # noqa: F401
    import open3d  # noqa: F401
    threadpoolctl = pytest.importorskip("threadpoolctl")

    pools = threadpoolctl.threadpool_info()
    assert pools and all(p["num_threads"] == 1 for p in pools), pools
