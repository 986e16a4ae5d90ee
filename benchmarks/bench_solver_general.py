"""Benchmark of the general solver features (free final time, mesh refinement), with the
existing steering and car figures timed against another checkout in the same run.

    python benchmarks/bench_solver_general.py [--repeat 5] [--against PATH]

Prints, for each case, the median wall time of build + solve over ``--repeat`` runs and the
accuracy reached. With ``--against PATH`` (another checkout of this repository, e.g. the
previous commit unpacked by ``git archive REV | tar -x -C PATH``), the steering (N = 200)
and car (N = 800) cases are timed there too, alternating with this checkout's runs in
separate processes, and the ratio this/that is printed: every figure is a ratio measured
in one run on the same machine.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

# One timing in a fresh process: build + solve of a built-in problem, as JSON on stdout.
_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import ocp_chained as oc
name, N = sys.argv[2], int(sys.argv[3])
p = oc.load_problem(name, {"boundary.xf": [0, 1, 0]} if name == "chained_steering" else None)
t = time.perf_counter()
sol = oc.solve_optimal(p, N=N)
print(json.dumps({"seconds": time.perf_counter() - t, "cost": sol.cost, "status": sol.status,
                  "file": oc.__file__}))
"""


def _child(root, name, N):
    out = subprocess.run([sys.executable, "-c", _CHILD, str(root), name, str(N)], capture_output=True,
                         text=True, check=True, cwd="/")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _median_time(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def hypersensitive_limit(x0=1.5, xf=1.0):
    def part(x, sign):
        return (x * x * math.sqrt(x ** 4 + 1) + math.asinh(x * x) + sign * x ** 4) / 4
    return part(x0, -1) + part(xf, +1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--against", type=Path, help="another checkout to time steering and car against")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    import ocp_chained as oc

    p = oc.load_problem("hypersensitive")
    sec, sol = _median_time(lambda: oc.solve_optimal(p, solver="accurate"), args.repeat)
    rel = abs(sol.cost - hypersensitive_limit()) / hypersensitive_limit()
    print(f"hypersensitive tf=10000, accurate + refinement: {sec:.3f} s build+solve (median of "
          f"{args.repeat}), {len(sol.refinement)} rounds, N = {sol.mesh['N']}, status {sol.status}, "
          f"relative cost error {rel:.2e}")
    p = oc.load_problem("min_time_double_integrator")
    sec, sol = _median_time(lambda: oc.solve_optimal(p), args.repeat)
    print(f"minimum-time double integrator, default preset: {sec:.3f} s build+solve, T = {sol.tf:.12f} "
          f"(error {abs(sol.tf - 2):.1e}), status {sol.status}")
    p = oc.load_problem("brachistochrone")
    sec, sol = _median_time(lambda: oc.solve_optimal(p), args.repeat)
    print(f"brachistochrone, default preset: {sec:.3f} s build+solve, T = {sol.tf:.12f}, status {sol.status}")

    for name, N in (("chained_steering", 200), ("car_tracking", 800)):
        ours, theirs = [], []
        for _ in range(args.repeat):  # alternate, so that load on the machine hits both alike
            ours.append(_child(HERE, name, N)["seconds"])
            if args.against:
                theirs.append(_child(args.against, name, N)["seconds"])
        line = f"{name} N={N}: {statistics.median(ours):.4f} s build+solve (median of {args.repeat})"
        if args.against:
            ratio = statistics.median(ours) / statistics.median(theirs)
            line += f"; against {args.against}: {statistics.median(theirs):.4f} s, ratio {ratio:.3f}"
        print(line)


if __name__ == "__main__":
    main()
