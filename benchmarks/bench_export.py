"""Nanoseconds per call of an exported C law (``ocp-chained export``), against the same law
evaluated by CasADi from Python (one call, and per point of a mapped batch).

    python3 benchmarks/bench_export.py [--calls 2000000]

For sfno (car_tracking: the Riccati B-spline is static data in the C file) and backstepping
(ppr_tracking), the exported code is compiled with ``cc -O2`` and called in a loop over
1000 distinct random points; the time is the best of 5 repetitions.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import ocp_chained as oc
from ocp_chained.export import export_law
from ocp_chained.laws import make_law

TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "{base}.h"
#define P 1000
int main(int argc, char **argv) {{
  static double t[P], x[P][{nx}], xd[P][{nxd} + 1], xhat[{nxhat} + 1], u[{nu}];
  long calls = atol(argv[1]), k;
  double best = 1e300, sink = 0.0;
  int i, j, r;
  srand(17);
  for (i = 0; i < P; ++i) {{
    t[i] = {t0} + ({tf} - {t0}) * rand() / (double)RAND_MAX;
    for (j = 0; j < {nx}; ++j) x[i][j] = 2.0 * rand() / (double)RAND_MAX - 1.0;
    for (j = 0; j < {nxd}; ++j) xd[i][j] = 2.0 * rand() / (double)RAND_MAX - 1.0;
  }}
  for (j = 0; j < {nxhat}; ++j) xhat[j] = 0.0;
  for (r = 0; r < 5; ++r) {{
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < calls; ++k) {{
      i = (int)(k % P);
      {base}_law_eval(t[i], x[i], xhat, xd[i], u);
      sink += u[0];
    }}
    clock_gettime(CLOCK_MONOTONIC, &b);
    double ns = ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / calls;
    if (ns < best) best = ns;
  }}
  printf("%.2f %g\n", best, sink);
  return 0;
}}
"""


def bench(name, law_name, calls, cc, tmp):
    problem = oc.load_problem(name)
    exp = export_law(problem, law_name, tmp / law_name)
    law = make_law(law_name, problem)
    src = tmp / f"time_{law_name}.c"
    src.write_text(TIMER.format(base=exp.source.stem, nx=problem.nx, nxd=problem.nxd, nxhat=law.nxhat,
                                nu=problem.nu, t0=float(problem.t0), tf=float(problem.tf)))
    exe = tmp / f"time_{law_name}"
    t0 = time.perf_counter()
    subprocess.run([cc, "-std=c99", "-O2", "-I", str(exp.folder), str(exp.source), str(src), "-o", str(exe),
                    "-lm"], check=True)
    compile_s = time.perf_counter() - t0
    c_ns = float(subprocess.run([str(exe), str(calls)], capture_output=True, text=True,
                                check=True).stdout.split()[0])
    rng = np.random.default_rng(0)
    pts = [(float(rng.uniform(problem.t0, problem.tf)), rng.uniform(-1, 1, problem.nx),
            np.zeros(law.nxhat), rng.uniform(-1, 1, problem.nxd)) for _ in range(2000)]
    t0 = time.perf_counter()
    for p_ in pts:
        law.fn(*p_)
    py_ns = (time.perf_counter() - t0) / len(pts) * 1e9
    batch = law.fn.map(len(pts))
    T, X, XH, XD = (np.array([p_[i] for p_ in pts]).T for i in range(4))
    XH = np.zeros((law.nxhat, len(pts)))
    t0 = time.perf_counter()
    for _ in range(20):
        batch(T, X, XH, XD)
    map_ns = (time.perf_counter() - t0) / (20 * len(pts)) * 1e9
    size = exp.source.stat().st_size
    print(f"{law_name:13s} ({name}): C {c_ns:8.1f} ns/call | CasADi from Python {py_ns:9.0f} ns/call, "
          f"mapped {map_ns:7.1f} ns/point | {law_name}.c {size / 1e6:.2f} MB, "
          f"compiled in {compile_s:.1f} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2_000_000)
    args = ap.parse_args()
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench_export: no C compiler (cc or gcc) on PATH")
    with tempfile.TemporaryDirectory() as tmp:
        for name, law_name in (("car_tracking", "sfno"), ("ppr_tracking", "backstepping")):
            bench(name, law_name, args.calls, cc, Path(tmp))


if __name__ == "__main__":
    main()
