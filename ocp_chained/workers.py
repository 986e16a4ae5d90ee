"""How worker processes start: a forkserver that has imported the workers' modules.

The sweep's local pool and its Dask LocalCluster (:mod:`ocp_chained.sweep.executors`) start
their workers as forks of one forkserver per process (where the platform has it, else by
``spawn``): never forks of the calling process, whose CasADi/Ipopt state and threads a fork
would copy. The server imports :data:`WORKER_MODULES` once; each worker forked from it
starts in about 10 ms (a spawned one imports them for about 0.3 s). :func:`start` launches
the server without waiting for its imports, so that they run while the caller loads and
validates (the command line does so before it imports the sweep engine). This module
imports nothing heavy.
"""
from __future__ import annotations

__all__ = ["WORKER_MODULES", "context", "start"]

WORKER_MODULES = ("ocp_chained.sweep.runner", "ocp_chained.analysis", "ocp_chained.compare", "ocp_chained.laws",
                  "ocp_chained.optimal", "ocp_chained.riccati", "ocp_chained.simulate")
"""What a sweep worker runs (:func:`ocp_chained.sweep.runner.run_chunk`) imports."""


def context():
    """The workers' multiprocessing context: ``forkserver`` with :data:`WORKER_MODULES`
    preloaded (read when the server starts: once a process), else ``spawn``."""
    import multiprocessing
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(WORKER_MODULES))
    return ctx


def start():
    """Launch the forkserver now, where there is one (it imports in the background)."""
    if context().get_start_method() == "forkserver":
        from multiprocessing import forkserver
        forkserver.ensure_running()
