"""Sweep performance: the acceptance figures of issue 14, as ratios measured in one run.

    python benchmarks/bench_sweep.py [--repeats 3] [--workers N] [--skip dask,memory]

On ``car_tracking`` (its full horizon), medians of ``--repeats`` runs (memory: one run each):

- ``law_only``: a law-only sweep (``--laws sfso --no-optimum``) over 1000 initial states
  (x1e(0) x x3e(0), 40 x 25); target at most 10 s on a 2-core machine.
- ``warm``/``cold``: an optimum sweep of 100 initial states (10 x 10), with the engine's
  warm starts (the default chunks of 50 points: each chunk's first optimum by Ipopt cold,
  every other one by Newton continuation from the nearest finished point of its chunk)
  against the same points with one point per chunk (``chunk_size=1``: every optimum by
  Ipopt started cold, the NLP still built once per worker); target ``cold / warm >= 3``.
  Also the same ratio of the solves alone (the mean of ``optimal.solve_time_s``: Ipopt's
  call, or the Newton continuation's, without building, certificate and files).
- ``start_study``: the same 100 points in this process on one NLP, without the sweep's
  workers and files: Ipopt started cold, from the previous point, and from each point's
  own optimum (what no Ipopt warm start can beat), and the Newton continuation from the
  previous point (see :func:`start_study`).
- ``dask``/``local``: 200 optimum points (20 x 10) on a Dask LocalCluster against the local
  process pool, the same workers; target ``dask / local <= 1.5``.
- ``memory``: the peak resident memory of a law-only sweep of 10 000 points (100 x 100)
  against 1000, each run in its own process; the peak is that of the whole process tree
  (the sweep process and its workers, summed), sampled from ``/proc`` every 50 ms; target
  ``10 000 / 1000 <= 1.2``.

Each sweep runs from a fresh temporary folder through :func:`ocp_chained.sweep.sweep`, so
its time includes starting the workers and writing the files. The table goes to stdout,
then one JSON line with every figure. Not a test: performance is never asserted in the suite.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

PROBLEM = "car_tracking"
KEYS = ("boundary.x0[0]", "boundary.x0[2]")


def grid(n0, n1):
    """``n0 x n1`` initial states around the problem's x0 = (-2, -1, pi, 0)."""
    return {KEYS[0]: f"linspace(-3,-1,{n0})", KEYS[1]: f"linspace(2.5,3.8,{n1})"}


def run(over, **options):
    """``(seconds, mean iterations per point or None, mean solve seconds per point or None)``
    of one sweep into a fresh temporary folder."""
    from ocp_chained.sweep import sweep

    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = sweep(PROBLEM, over, out=os.path.join(out, "sweep"), **options)
        seconds = time.perf_counter() - start
        a = result.arrays(["optimal.iterations", "optimal.solve_time_s"])
        if not a:
            return seconds, None, None
        return seconds, float(a["optimal.iterations"].mean()), float(a["optimal.solve_time_s"].mean())


def median_time(repeats, over, **options):
    """``(median seconds, every run's seconds, mean iterations of the last run, median of the
    runs' mean solve seconds)``."""
    runs = [run(over, **options) for _ in range(repeats)]
    times = [t for t, _, _ in runs]
    solves = [s for _, _, s in runs if s is not None]
    return statistics.median(times), times, runs[-1][1], statistics.median(solves) if solves else None


def initial_states(problem, over):
    """The initial states of the grid ``over`` (of :func:`grid`), in the sweep's point order
    (row-major, the last key fastest)."""
    import numpy as np

    from ocp_chained.sweep.spec import parse_spec
    axes = [np.asarray(parse_spec(k, v), dtype=float) for k, v in over.items()]
    points = []
    for a in axes[0]:
        for b in axes[1]:
            x0 = problem.x0.copy()
            x0[0], x0[2] = a, b
            points.append(x0)
    return points


def separate_solves(over):
    """Seconds of today's path for the points of ``over``: one ``solve_optimal`` each (its own
    NLP, the default guess), one after the other in this process."""
    import ocp_chained as oc
    p = oc.load_problem(PROBLEM)
    points = initial_states(p, over)
    start = time.perf_counter()
    for x0 in points:
        oc.solve_optimal(p.with_initial({"boundary.x0": x0.tolist()}))
    return time.perf_counter() - start


def start_study(over):
    """What the starts gain, in one process on one NLP (no sweep machinery): ``{cold,
    neighbour, own, newton}`` -> ``(seconds per point, mean iterations)``, where Ipopt starts
    every point from the default guess (``cold``), from the previous point (``neighbour``)
    or from the point's own optimum (``own``, found before: no Ipopt warm start can do
    better), and ``newton`` is the Newton continuation from the previous point (its steps;
    the first point by Ipopt cold). Each includes the solution's certificate (mesh error,
    PMP summary)."""
    import numpy as np

    import ocp_chained as oc
    from ocp_chained.optimal import Collocation
    from ocp_chained.optimal.continuation import NewtonContinuation
    from ocp_chained.presets import resolve_settings
    p = oc.load_problem(PROBLEM)
    coll = Collocation(p, resolve_settings(p, "default"))
    newton = NewtonContinuation(coll)
    points = initial_states(p, over)
    own = [coll.solve(x0=x0) for x0 in points]  # the optima (and a warm-up of the NLP)

    def timed(starts):
        its, start, previous = [], time.perf_counter(), None
        newton.reset()
        for x0, own_sol in zip(points, own):
            if starts == "newton" and previous is not None:
                sol = newton.solve(x0, previous) or coll.solve(x0=x0, warm_start=previous)
            else:
                warm = {"cold": None, "neighbour": previous, "own": own_sol, "newton": None}[starts]
                sol = coll.solve(x0=x0, warm_start=warm)
            previous = sol if sol.converged else previous
            its.append(sol.iterations)
        return (time.perf_counter() - start) / len(points), float(np.mean(its))
    return {name: timed(name) for name in ("cold", "neighbour", "own", "newton")}


def _children():
    """``{ppid: [pid, ...]}`` of every process in ``/proc``."""
    tree = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            tree.setdefault(ppid, []).append(int(name))
    return tree


def _rss_kib(pid):
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def tree_rss_kib(root):
    """Resident memory of ``root`` and all its descendants, KiB."""
    tree, todo, total = _children(), [root], 0
    while todo:
        pid = todo.pop()
        total += _rss_kib(pid)
        todo += tree.get(pid, [])
    return total


def peak_memory(over, workers):
    """``(peak tree RSS in MiB, seconds)`` of a law-only sweep run in its own process."""
    code = ("import sys, json, tempfile, os\nfrom ocp_chained.sweep import sweep\n"
            "over = json.loads(sys.argv[1])\n"
            "with tempfile.TemporaryDirectory() as out:\n"
            f"    sweep({PROBLEM!r}, over, laws=['sfso'], optimum=False, workers={workers}, "
            "out=os.path.join(out, 'sweep'))\n")
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code, json.dumps(over)])
    peak = [0]

    def sample():
        while proc.poll() is None:
            peak[0] = max(peak[0], tree_rss_kib(proc.pid))
            time.sleep(0.05)

    thread = threading.Thread(target=sample)
    thread.start()
    proc.wait()
    thread.join()
    if proc.returncode:
        raise RuntimeError(f"the memory run of {over} exited with {proc.returncode}")
    return peak[0] / 1024, time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing (median; default 3)")
    parser.add_argument("--workers", type=int, default=os.cpu_count(), help="worker processes (default: cores)")
    parser.add_argument("--skip", default="", help="comma-separated parts to skip: law_only, warm, dask, memory")
    args = parser.parse_args(argv)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    w, r = args.workers, args.repeats
    res = {"problem": PROBLEM, "workers": w, "repeats": r, "cores": os.cpu_count()}
    rows = []
    if "law_only" not in skip:
        res["law_only_1000_s"], res["law_only_1000_runs_s"], _, _ = median_time(r, grid(40, 25), laws=["sfso"],
                                                                                optimum=False, workers=w)
        rows.append(("law-only sweep, sfso, 1000 points", f"{res['law_only_1000_s']:.2f} s", "<= 10 s",
                     res["law_only_1000_s"] <= 10))
    if "warm" not in skip:
        res["warm_100_s"], res["warm_100_runs_s"], res["warm_iterations"], res["warm_solve_s"] = median_time(
            r, grid(10, 10), laws=[], workers=w)
        res["cold_100_s"], res["cold_100_runs_s"], res["cold_iterations"], res["cold_solve_s"] = median_time(
            r, grid(10, 10), laws=[], workers=w, chunk_size=1)
        res["cold_over_warm"] = res["cold_100_s"] / res["warm_100_s"]
        res["cold_over_warm_solves"] = res["cold_solve_s"] / res["warm_solve_s"]
        rows.append(("optimum, 100 points: cold / warm",
                     f"{res['cold_100_s']:.2f} s / {res['warm_100_s']:.2f} s = {res['cold_over_warm']:.2f}",
                     ">= 3", res["cold_over_warm"] >= 3))
        rows.append(("  the solves alone, mean per point: cold / warm",
                     f"{1e3 * res['cold_solve_s']:.1f} / {1e3 * res['warm_solve_s']:.1f} ms = "
                     f"{res['cold_over_warm_solves']:.2f}", "", True))
        rows.append(("  mean iterations per point: cold (Ipopt), warm (Newton steps, Ipopt's)",
                     f"{res['cold_iterations']:.1f}, {res['warm_iterations']:.1f}", "", True))
        study = start_study(grid(10, 10))
        res["start_study"] = {k: {"seconds_per_point": t, "iterations": i} for k, (t, i) in study.items()}
        for name, what in (("neighbour", "the previous point"), ("own", "its own optimum"),
                           ("newton", "the previous point by Newton")):
            ratio = study["cold"][0] / study[name][0]
            rows.append((f"  one process, one NLP: cold / started at {what}",
                         f"{1e3 * study['cold'][0]:.1f} / {1e3 * study[name][0]:.1f} ms = {ratio:.2f} "
                         f"({study['cold'][1]:.1f} / {study[name][1]:.1f} its)", "", True))
        res["separate_100_s"] = separate_solves(grid(10, 10))
        res["separate_over_warm"] = res["separate_100_s"] / res["warm_100_s"]
        rows.append(("  the same points as separate cold solves (one process) / warm sweep",
                     f"{res['separate_100_s']:.2f} s / {res['warm_100_s']:.2f} s = {res['separate_over_warm']:.2f}",
                     "", True))
    if "dask" not in skip:
        res["local_200_s"], res["local_200_runs_s"], _, _ = median_time(r, grid(20, 10), laws=[], workers=w)
        res["dask_200_s"], res["dask_200_runs_s"], _, _ = median_time(r, grid(20, 10), laws=[], workers=w,
                                                                      executor="dask")
        res["dask_over_local"] = res["dask_200_s"] / res["local_200_s"]
        rows.append(("optimum, 200 points: dask LocalCluster / local",
                     f"{res['dask_200_s']:.2f} s / {res['local_200_s']:.2f} s = {res['dask_over_local']:.2f}",
                     "<= 1.5", res["dask_over_local"] <= 1.5))
    if "memory" not in skip:
        res["rss_1000_mib"], res["memory_1000_s"] = peak_memory(grid(40, 25), w)
        res["rss_10000_mib"], res["memory_10000_s"] = peak_memory(grid(100, 100), w)
        res["rss_ratio"] = res["rss_10000_mib"] / res["rss_1000_mib"]
        rows.append(("peak RSS, law-only: 10 000 / 1000 points",
                     f"{res['rss_10000_mib']:.0f} MiB / {res['rss_1000_mib']:.0f} MiB = {res['rss_ratio']:.3f}",
                     "<= 1.2", res["rss_ratio"] <= 1.2))
    width = max([len(row[0]) for row in rows] + [10])
    print(f"{'figure':{width}s}  {'measured':42s}  {'target':8s}  met")
    for name, value, target, met in rows:
        print(f"{name:{width}s}  {value:42s}  {target:8s}  {('yes' if met else 'NO') if target else ''}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
