"""Where benchmark episodes run: in-process (``inline``), a local process pool (``local``) or Ray tasks (``ray``).

An executor runs ``fn(spec) -> row`` for opaque, picklable specs; :func:`run_all` drives it with a
bounded number of episodes in flight and the retry rule, and yields exactly one row per spec, in
completion order (callers must not rely on that order).

Retry rule (the same for every executor; ``retries`` = R, default 1):

* ``fn`` returned an error row (the episode raised; ``fn`` is wrapped by :class:`Guarded`): the
  episode is re-run until it has been attempted 1 + R times; the last error row is kept.
* the task was *lost* (its worker process died: segfault, OOM kill, Ray worker/node failure):
  with Ray the lost task is known and charged one attempt. A dead process of the local pool breaks
  the whole pool, so which episode killed it is unknown: every episode then in flight is re-run
  *alone* (one at a time, on a fresh pool) without being charged; an episode whose worker dies
  while it runs alone is charged one attempt. After 1 + R charged attempts it becomes an error row
  (``error.where = "lost"``). No episode is dropped silently.

Same inputs give the same rows under every executor: ``fn`` builds everything from its spec (scene
seed, config, method), worker processes start with one BLAS/OpenMP thread (:data:`THREAD_ENV`), and
nothing in a row depends on which worker ran it except ``runtime``.
"""

from __future__ import annotations

import abc
import contextlib
import os
import threading
import time
import traceback
from collections import deque
from typing import Callable, Iterator

THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
"""Environment of worker processes: one thread per numeric library (no oversubscription, and float
reductions do not depend on the machine's core count)."""

EXECUTORS = ("local", "ray", "inline")
TRACEBACK_TAIL = 2000  #: characters of a traceback kept in an error row


class LostTask(Exception):
    """The worker running a task died (not an exception of the episode itself)."""


def traceback_tail(limit: int = TRACEBACK_TAIL) -> str:
    """The current exception's formatted traceback, last ``limit`` characters."""
    return traceback.format_exc()[-limit:]


class Guarded:
    """``fn`` wrapped so that an exception becomes ``on_error(spec, exc, traceback_tail)`` (an error row)."""

    def __init__(self, fn: Callable, on_error: Callable):
        self.fn = fn
        self.on_error = on_error

    def __call__(self, spec):
        try:
            return self.fn(spec)
        except Exception as e:  # noqa: BLE001 — every episode failure becomes an error row
            return self.on_error(spec, e, traceback_tail())


# ---------------------------------------------------------------------------------------- executors
class Executor(abc.ABC):
    """Submit/wait/result over handles. Subclasses: InlineExecutor, LocalExecutor, RayExecutor."""

    name = "base"
    attributable_loss = True
    """True when a lost task is known individually (False: one death fails every task in flight)."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))

    @property
    def max_in_flight(self) -> int:
        return 2 * self.workers

    @abc.abstractmethod
    def submit(self, fn: Callable, spec):
        """Start ``fn(spec)``; returns a handle."""

    @abc.abstractmethod
    def wait(self, handles: list, timeout: float | None = None) -> list:
        """Handles among ``handles`` that are done (blocks until at least one is, or timeout)."""

    @abc.abstractmethod
    def result(self, handle) -> dict:
        """The row of a done handle; raises LostTask when its worker died."""

    def close(self, wait: bool = True) -> None:
        """Release workers; ``wait=False`` (on an exception / Ctrl-C) does not wait for running episodes."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(wait=exc_type is None)


class InlineExecutor(Executor):
    """Runs each episode in the calling process, one at a time (debugging, tests with fake episodes)."""

    name = "inline"

    @property
    def max_in_flight(self) -> int:
        return 1

    class _Handle:
        def __init__(self, fn, spec):
            self.fn, self.spec = fn, spec

    def submit(self, fn, spec):
        return self._Handle(fn, spec)

    def wait(self, handles, timeout=None):
        return handles[:1]

    def result(self, handle) -> dict:
        try:
            return handle.fn(handle.spec)
        except Exception as e:  # an unguarded fn raising is treated like a lost task
            raise LostTask(f"{type(e).__name__}: {e}") from e


def _watch_parent(ppid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != ppid:
            os._exit(3)         # the runner died (e.g. SIGKILL): do not linger as an orphan


def _init_local_worker(ppid: int) -> None:
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()


@contextlib.contextmanager
def _environ(env: dict):
    """``os.environ`` updated with ``env`` inside the block, restored after."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class LocalExecutor(Executor):
    """A ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes (spawn start method).

    Each episode builds and closes its own World (PyBullet client) inside the worker. Workers exit
    when the runner process dies. A broken pool (a worker died) is replaced by a fresh one."""

    name = "local"
    attributable_loss = False

    def __init__(self, workers: int = 1, start_method: str = "spawn"):
        super().__init__(workers)
        self.start_method = start_method
        self._pool = None
        self._broken = False

    def _ensure_pool(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is not None and self._broken:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context(self.start_method),
                                             initializer=_init_local_worker, initargs=(os.getpid(),))
            self._broken = False
        return self._pool

    def submit(self, fn, spec):
        """The pool spawns its workers inside submit: they inherit THREAD_ENV from the start, before any
        import (set in a worker's initializer, it came too late when the parent's main module had loaded
        numpy, and each worker ran OpenBLAS on every core)."""
        from concurrent.futures.process import BrokenProcessPool

        with _environ(THREAD_ENV):
            try:
                return self._ensure_pool().submit(fn, spec)
            except BrokenProcessPool:
                self._broken = True
                return self._ensure_pool().submit(fn, spec)

    def wait(self, handles, timeout=None):
        from concurrent.futures import FIRST_COMPLETED
        from concurrent.futures import wait as fwait

        done, _ = fwait(handles, timeout=timeout, return_when=FIRST_COMPLETED)
        return [h for h in handles if h in done]

    def result(self, handle) -> dict:
        from concurrent.futures.process import BrokenProcessPool

        try:
            return handle.result()
        except BrokenProcessPool as e:
            self._broken = True
            raise LostTask(f"worker process died: {e}") from e
        except Exception as e:   # e.g. the row could not be pickled back
            raise LostTask(f"{type(e).__name__}: {e}") from e

    def close(self, wait: bool = True) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None


def _apply(fn: Callable, spec):
    """The Ray task: ``fn(spec)`` (fn may be any picklable callable, e.g. a Guarded)."""
    return fn(spec)


class RayExecutor(Executor):
    """Ray tasks (``num_cpus=1`` each, Ray's own retries off: :func:`run_all` retries uniformly).

    ``address`` given: connect to that cluster (``ray.init(address=...)``; atap must be installed on
    its nodes); else start a local cluster with ``num_cpus=workers``. The cluster is shut down on
    close only if this executor started the connection."""

    name = "ray"

    def __init__(self, workers: int = 1, address: str | None = None):
        super().__init__(workers)
        try:
            import ray
        except ImportError as e:   # pragma: no cover - depends on the install
            from atap.errors import ConfigError

            raise ConfigError("the ray executor needs Ray: pip install 'atap[bench]' "
                              "(or pip install -r requirements-bench.lock)") from e
        import logging

        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            kw = dict(runtime_env={"env_vars": dict(THREAD_ENV)}, log_to_driver=False, logging_level=logging.WARNING)
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=self.workers, include_dashboard=False, **kw)
        self.address = address
        self.cluster_cpus = int(ray.cluster_resources().get("CPU", self.workers))
        self._task = ray.remote(num_cpus=1, max_retries=0)(_apply)

    @property
    def max_in_flight(self) -> int:
        return 2 * max(self.cluster_cpus, 1)

    def submit(self, fn, spec):
        return self._task.remote(fn, spec)

    def wait(self, handles, timeout=None):
        ready, _ = self._ray.wait(list(handles), num_returns=1, timeout=timeout)
        return ready

    def result(self, handle) -> dict:
        from ray.exceptions import RayError

        try:
            return self._ray.get(handle)
        except RayError as e:          # worker crashed, node died, object lost, task error
            raise LostTask(f"{type(e).__name__}: {str(e)[:500]}") from e

    def close(self, wait: bool = True) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


def make_executor(name: str, workers: int = 1, ray_address: str | None = None) -> Executor:
    """Executor by name: "local" (process pool), "ray" (Ray tasks) or "inline" (this process)."""
    if name == "local":
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(workers, address=ray_address)
    if name == "inline":
        return InlineExecutor(workers)
    from atap.errors import ConfigError

    raise ConfigError(f"unknown executor {name!r}; choose one of {EXECUTORS}")


# ---------------------------------------------------------------------------------------- driver
def run_all(executor: Executor, fn: Callable, specs: list, retries: int,
            on_lost: Callable[[object, str, int], dict], key: Callable = lambda s: s) -> Iterator[tuple[object, dict, int]]:
    """Run ``fn`` over ``specs`` on ``executor`` with the module's retry rule.

    fn must return a row dict with "status" ("ok" | "error"); on_lost(spec, message, attempts) builds
    the error row of an episode whose worker was lost 1 + retries times. Yields (spec, row, attempts)
    once per spec, in completion order."""
    pending = deque(specs)
    suspects: deque = deque()          # re-run alone after an unattributable worker death
    attempts: dict = {}
    inflight: dict = {}                # handle -> (spec, alone)
    handles: list = []
    max_attempts = 1 + max(0, int(retries))

    def submit(spec, alone: bool) -> None:
        h = executor.submit(fn, spec)
        inflight[h] = (spec, alone)
        handles.append(h)

    while pending or suspects or handles:
        if suspects:
            if not handles:
                submit(suspects.popleft(), alone=True)
        else:
            while pending and len(handles) < executor.max_in_flight:
                submit(pending.popleft(), alone=False)
        done = executor.wait(handles)
        for h in done:
            handles.remove(h)
            spec, alone = inflight.pop(h)
            k = key(spec)
            try:
                row = executor.result(h)
            except LostTask as e:
                if executor.attributable_loss or alone:
                    attempts[k] = attempts.get(k, 0) + 1
                    if attempts[k] >= max_attempts:
                        yield spec, on_lost(spec, str(e), attempts[k]), attempts[k]
                    elif executor.attributable_loss:
                        pending.appendleft(spec)
                    else:
                        suspects.append(spec)
                else:
                    suspects.append(spec)
                continue
            attempts[k] = attempts.get(k, 0) + 1
            if row.get("status") != "ok" and attempts[k] < max_attempts:
                pending.appendleft(spec)
                continue
            yield spec, row, attempts[k]
