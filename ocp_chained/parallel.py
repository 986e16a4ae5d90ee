"""Independent pieces of one job run side by side in forked worker processes.

:func:`forked` evaluates zero-argument callables, spread over the cores this process may
use: the workers are forked, so they share the callables' data without pickling it; only
the results travel back (pickled). A worker that fails or dies leaves its pieces to the
calling process, which evaluates them itself, so the results are the same either way (and
the same as a serial run: each piece is computed by the same code from the same data).
Without ``os.fork`` (or with one worker) everything runs here, in order.
"""
from __future__ import annotations

import os
import pickle
import signal

__all__ = ["forked", "workers_available"]


def workers_available(limit=4):
    """Processes to work with: the cores this process may use, at most ``limit``."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(limit, cores))


def _run_group(calls, group):
    return [(i, calls[i]()) for i in group]


def forked(calls, workers=None):
    """``[call() for call in calls]``, spread over ``workers`` forked processes.

    Parameters
    ----------
    calls : list of callable
        Zero-argument callables with picklable results.
    workers : int, optional
        Default: :func:`workers_available`; 1 runs everything here.
    """
    workers = min(len(calls), workers_available() if workers is None else int(workers))
    if workers <= 1 or not hasattr(os, "fork"):
        return [call() for call in calls]
    groups = [list(range(k, len(calls), workers)) for k in range(workers)]  # round robin
    children = []
    for group in groups[1:]:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the worker: compute, send, leave without running the parent's exit code
            status = 1
            try:
                os.close(read)
                with os.fdopen(write, "wb") as out:
                    pickle.dump(_run_group(calls, group), out, protocol=pickle.HIGHEST_PROTOCOL)
                status = 0
            finally:
                os._exit(status)
        os.close(write)
        children.append((pid, read, group))
    try:
        results = dict(_run_group(calls, groups[0]))
    except BaseException:  # this process's part failed: stop the workers, then raise
        for pid, read, _ in children:
            os.close(read)
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        raise
    for pid, read, group in children:
        with os.fdopen(read, "rb") as inp:
            data = inp.read()
        _, status = os.waitpid(pid, 0)
        try:
            done = dict(pickle.loads(data)) if status == 0 else {}
        except (pickle.UnpicklingError, EOFError):
            done = {}
        results.update({i: done[i] if i in done else calls[i]() for i in group})
    return [results[i] for i in range(len(calls))]
