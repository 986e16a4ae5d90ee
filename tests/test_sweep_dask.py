"""Sweeps on Dask (issue 14, item 4): the same rows as the local pool, and a worker killed
mid-sweep on a LocalCluster loses and duplicates nothing."""
import os
import signal

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.sweep import sweep

distributed = pytest.importorskip("distributed")

OVER = {"boundary.x0[0]": "linspace(-3,-1,4)", "boundary.x0[2]": "[2.5, 3.5, 4.5]"}
TIMING = ("optimal.solve_time_s",)


def _run(tmp_path, name, **kw):
    problem = oc.load_problem("car_tracking", {"horizon.tf": 8.0})
    return sweep(problem, OVER, laws=["sfso"], chunk_size=2, workers=2, out=tmp_path / name, **kw).arrays()


def _same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        if key in TIMING:
            continue
        if a[key].dtype.kind == "f":
            np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=0, err_msg=key)
        else:
            assert np.array_equal(a[key], b[key]), key


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("local"), "local")


def test_dask_local_cluster_gives_the_local_rows(local, tmp_path):
    _same(local, _run(tmp_path, "dask", executor="dask"))


def test_worker_killed_mid_sweep_loses_and_duplicates_nothing(local, tmp_path):
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    client = distributed.Client(cluster)
    killed = []

    def kill_a_busy_worker(done, total):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if busy:
            pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    try:
        rows = _run(tmp_path, "killed", scheduler=cluster.scheduler_address, progress=kill_a_busy_worker)
    finally:
        client.close()
        cluster.close()
    assert killed, "no worker was busy when the first chunk finished"
    assert list(rows["point"]) == list(range(12))  # nothing lost, nothing twice
    _same(local, rows)
