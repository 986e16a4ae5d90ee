"""Independent pieces of one job run side by side in forked worker processes.

:func:`forked` evaluates zero-argument callables, spread over the cores this process may
use: the workers are forked, so they share the callables' data without pickling it; only
the results travel back (pickled). A piece that raises in a worker raises here, as a
serial run would (the first in call order, with the pieces before it computed); a worker
that dies, or a result that does not pickle, leaves its pieces to the calling process,
which evaluates them itself, so the results are the same either way (and the same as a
serial run: each piece is computed by the same code from the same data).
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


def _worker_part(calls, group):
    """A worker's pieces as ``[(i, kind, payload)]``: ``"ok"`` with the pickled result,
    ``"error"`` with the pickled exception (its group stops there, as a serial run would),
    or ``"redo"`` when the result does not pickle (the caller computes that piece itself)."""
    out = []
    for i in group:
        try:
            value = calls[i]()
        except Exception as exc:  # noqa: BLE001 - handed to the caller, raised there
            try:
                out.append((i, "error", pickle.dumps(exc)))
            except Exception:  # noqa: BLE001 - an exception that does not pickle
                out.append((i, "error", pickle.dumps(RuntimeError(f"{type(exc).__name__}: {exc}"))))
            break
        try:
            out.append((i, "ok", pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)))
        except Exception:  # noqa: BLE001 - e.g. a CasADi object that does not pickle
            out.append((i, "redo", b""))
    return out


def _stop(children):
    """Kill and reap the workers whose results were not read (their pipes still open)."""
    for pid, read, _ in children:
        os.close(read)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


def forked(calls, workers=None):
    """``[call() for call in calls]``, spread over ``workers`` forked processes.

    A piece that raises in a worker raises here (the first in call order, the workers
    stopped); a piece whose worker died, or whose result does not pickle, is computed here.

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
                    pickle.dump(_worker_part(calls, group), out, protocol=pickle.HIGHEST_PROTOCOL)
                status = 0
            finally:
                os._exit(status)
        os.close(write)
        children.append((pid, read, group))
    try:
        results = {i: calls[i]() for i in groups[0]}
        sent = {}
        while children:
            pid, read, group = children.pop(0)
            try:
                with os.fdopen(read, "rb") as inp:  # (closes the pipe, also when interrupted)
                    data = inp.read()
            except BaseException:  # e.g. Ctrl-C while waiting: this worker is stopped too
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                raise
            _, status = os.waitpid(pid, 0)
            try:
                part = pickle.loads(data) if status == 0 else []
            except (pickle.UnpicklingError, EOFError):
                part = []  # the worker died mid-way: its pieces are computed here
            sent.update({i: (kind, payload) for i, kind, payload in part})
        for i in sorted(set(range(len(calls))) - set(results)):
            kind, payload = sent.get(i, ("redo", b""))
            if kind == "error":
                raise pickle.loads(payload)
            results[i] = pickle.loads(payload) if kind == "ok" else calls[i]()
    except BaseException:  # stop the workers still running, then raise
        _stop(children)
        raise
    return [results[i] for i in range(len(calls))]
