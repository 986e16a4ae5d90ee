"""Where the chunks of a sweep run: a local process pool or a Dask cluster, one interface.

Both run :func:`ocp_chained.sweep.runner.run_chunk` on task dictionaries in worker
processes (each worker keeps its built NLPs and laws for the chunks it gets) and yield the
results in completion order, with a bounded number of chunks in flight so that memory does
not grow with the sweep.

- :class:`LocalExecutor`: :class:`concurrent.futures.ProcessPoolExecutor` of ``workers``
  processes (default :func:`os.cpu_count`), forks of the process's forkserver that has
  imported the worker modules, or spawned where there is none (:mod:`ocp_chained.workers`):
  never forks of the sweep process; later sweeps of a session start at once. A worker that
  dies (killed, out of memory) breaks the pool: a new pool is started and the chunks that
  were in hand are run again (results already returned are kept), at most
  :data:`MAX_RESTARTS` times a sweep; beyond that the sweep stops with
  :class:`~concurrent.futures.process.BrokenProcessPool` (``--resume`` then completes it).
- :class:`DaskExecutor`: ``distributed.Client(address)`` (the connection must succeed
  within ``timeout`` seconds, else ``ValueError`` naming the address), or without an
  address a ``LocalCluster`` of ``workers`` single-threaded worker processes (started like
  the local pool's: by the forkserver where there is one). A worker that dies has its
  chunks resubmitted by the scheduler; the sweep folder writes each chunk once.
  A worker process runs one chunk at a time (its cache and solvers are not shared between
  threads), so a cluster's workers are best started with one thread each
  (``dask worker ADDRESS --nthreads 1 --nworkers N``); they need ``ocp_chained`` installed.
"""
from __future__ import annotations

import os

from ..workers import context

__all__ = ["LocalExecutor", "DaskExecutor", "make_executor", "check_scheduler_address", "capped_workers",
           "CONNECT_TIMEOUT", "MAX_RESTARTS", "MAX_WORKERS_PER_CORE"]

CONNECT_TIMEOUT = 5.0
"""Seconds to wait for a Dask scheduler before giving up (exit 2)."""

MAX_RESTARTS = 3
"""New local pools a sweep may start after a worker died (a chunk that kills every worker
it meets is not run forever)."""


def _window(workers):
    return 2 * max(1, int(workers)) + 2


class LocalExecutor:
    """A pool of ``workers`` processes (module docstring).

    Attributes
    ----------
    restarts : int
        New pools started after a worker died.
    """

    name = "local"

    def __init__(self, workers=None, max_restarts=MAX_RESTARTS):
        self.workers = int(workers or os.cpu_count() or 1)
        self.max_restarts = int(max_restarts)
        self.restarts = 0
        self._pool = self._start()

    def _start(self):
        from concurrent.futures import ProcessPoolExecutor

        from .runner import prime, watch_parent
        pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context(),
                                   initializer=watch_parent, initargs=(os.getpid(),))
        for _ in range(self.workers):  # start the workers now: they import while the parent validates
            pool.submit(prime)
        return pool

    def run(self, fn, tasks):
        """``fn(task)`` for every task, results in completion order (each task's once, also
        when a worker died and its chunks were run again)."""
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        tasks, again, pending = iter(tasks), deque(), {}
        while True:
            while len(pending) < _window(self.workers):
                task = again.popleft() if again else next(tasks, None)
                if task is None:
                    break
                pending[self._pool.submit(fn, task)] = task
            if not pending:
                return
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                task = pending.pop(future)
                if isinstance(future.exception(), BrokenProcessPool):
                    broken = True
                    again.append(task)
                else:
                    yield future.result()
            if broken:  # every chunk in hand fails with the pool: run those again on a new one
                for future, task in pending.items():
                    if future.done() and not isinstance(future.exception(), BrokenProcessPool):
                        yield future.result()
                    else:
                        again.append(task)
                pending.clear()
                self._pool.shutdown(wait=True, cancel_futures=True)
                if self.restarts >= self.max_restarts:
                    raise BrokenProcessPool(f"a worker process died {self.restarts + 1} times")
                self.restarts += 1
                again = deque(sorted(again, key=lambda t: t.get("chunk", 0)))
                self._pool = self._start()

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Chunks on a Dask cluster: ``address`` (``tcp://host:port``) or a new LocalCluster."""

    name = "dask"

    def __init__(self, address=None, workers=None, timeout=CONNECT_TIMEOUT):
        import logging

        from distributed import Client, LocalCluster
        self.cluster = None
        if address:
            self.client = _connect(Client, address, timeout)
            self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        else:
            import dask
            self.workers = int(workers or os.cpu_count() or 1)
            with dask.config.set({"distributed.worker.multiprocessing-method": context().get_start_method()}):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=":0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        from .runner import prime
        self._primes = [self.client.submit(prime, workers=[w], pure=False, allow_other_workers=False)
                        for w in self.client.scheduler_info().get("workers", {})]  # imports, while validating

    def run(self, fn, tasks):
        """``fn(task)`` for every task on the cluster, results in completion order."""
        from distributed import as_completed
        tasks = iter(tasks)
        first = [self._submit(fn, t) for _, t in zip(range(_window(self.workers)), tasks)]
        if not first:
            return
        queue = as_completed(first)
        for future in queue:
            result = future.result()
            future.release()
            for task in tasks:
                queue.add(self._submit(fn, task))
                break
            yield result

    def _submit(self, fn, task):
        return self.client.submit(fn, task, pure=False)

    def close(self):
        self._primes.clear()
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def check_scheduler_address(address):
    """``address`` if it has the form ``tcp://HOST:PORT`` or ``tls://HOST:PORT`` (the
    protocols of a Dask cluster reached over a network), else ``ValueError`` naming
    ``--scheduler``."""
    import re

    m = re.fullmatch(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):([0-9]{1,5})", str(address))
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ValueError(f"--scheduler {address}: expected a Dask scheduler address tcp://HOST:PORT "
                         "(or tls://HOST:PORT), e.g. tcp://10.0.0.5:8786")
    return address


def _connect(client_class, address, timeout):
    """A Client of the scheduler at ``address``, within ``timeout`` seconds from start to
    handshake (a server that accepts and stays silent, or that speaks another protocol, is
    refused in that time: the connection is made in a thread that is left behind)."""
    import threading

    box = {}

    def connect():
        try:
            box["client"] = client_class(address, timeout=f"{timeout}s")
        except BaseException as exc:  # noqa: BLE001 - a non-Dask peer can make it raise anything (MemoryError)
            box["error"] = exc

    thread = threading.Thread(target=connect, name="ocp-chained-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + 2.0)
    if thread.is_alive():
        raise ValueError(f"--scheduler {address}: no Dask scheduler answered within {timeout + 2:g} s "
                         "(the server accepted the connection and said nothing a scheduler says)")
    if "error" in box:
        exc = box["error"]
        text = " ".join(str(exc).split())[:160] or type(exc).__name__
        kind = "cannot connect" if isinstance(exc, (OSError, TimeoutError)) else "not a Dask scheduler"
        raise ValueError(f"--scheduler {address}: {kind} ({text})") from None
    return box["client"]


MAX_WORKERS_PER_CORE = 4
"""``--workers`` above this many per core is lowered to it, with a warning."""


def capped_workers(workers):
    """``workers``, at most :data:`MAX_WORKERS_PER_CORE` times the cores (a warning says so)."""
    import warnings

    cores = os.cpu_count() or 1
    if workers is not None and workers > MAX_WORKERS_PER_CORE * cores:
        warnings.warn(f"--workers {workers}: more than {MAX_WORKERS_PER_CORE} per core on {cores} core(s); "
                      f"using {MAX_WORKERS_PER_CORE * cores}")
        return MAX_WORKERS_PER_CORE * cores
    return workers


def make_executor(executor=None, workers=None, scheduler=None):
    """The executor: ``"local"`` (default) or ``"dask"``; a ``scheduler`` address implies Dask.

    Raises
    ------
    ValueError
        Unknown executor, a bad worker count, or an unreachable scheduler (naming it).
    """
    executor = executor or ("dask" if scheduler else "local")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise ValueError(f"--workers: expected a whole number >= 1, got {workers!r}")
    if not scheduler:  # (a scheduler's address: checked at the sweep's door, check_scheduler_address)
        workers = capped_workers(workers)
    if executor == "local":
        if scheduler:
            raise ValueError("--scheduler: only with --executor dask")
        return LocalExecutor(workers)
    if executor == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ValueError("--executor dask: needs the 'distributed' package "
                             "(pip install 'ocp_chained[dask]')") from None
        return DaskExecutor(scheduler, workers)
    raise ValueError(f"--executor: expected 'local' or 'dask', got {executor!r}")
