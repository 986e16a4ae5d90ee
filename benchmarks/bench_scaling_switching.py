"""Speed of the [Xi 2003] switching laws: one closed loop, and the robustness grid.

Run ``python benchmarks/bench_scaling_switching.py``. Printed:

* one closed-loop simulation (2001 output points, CVODES rtol 1e-10, atol 1e-12) of each
  built-in problem of the family under its laws: the first run, and the median of five
  runs, each building its :class:`~ocp_chained.simulate.Simulator` anew (integrators
  included); target 0.2 s for ``unicycle_switching`` over [0, 20];
* the 11 x 11 robustness grid of ``scaling_unicycle`` over [0.5, 2]^2, with each point's
  optimum (collocation + Ipopt, the problem's mesh, no mesh/indirect checks); target 30 s.
"""
from __future__ import annotations

import statistics
import time

import ocp_chained as oc
from ocp_chained.laws import make_law
from ocp_chained.robustness import box_grid, robustness
from ocp_chained.simulate import Simulator


def closed_loop(name, law_name, repeats=5):
    problem = oc.load_problem(name)
    law = make_law(law_name, problem)
    t0 = time.perf_counter()
    Simulator(problem, law).run()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        Simulator(problem, law).run()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


def main():
    print(f"{'problem':22s} {'law':18s} {'first s':>8s} {'median s':>9s}")
    for name, law in (("unicycle_switching", "scaling_unicycle"), ("unicycle_switching", "scaling_switching"),
                      ("unicycle_direct", "scaling_unicycle"), ("chained_uncertain_n4", "scaling_switching")):
        first, med = closed_loop(name, law)
        print(f"{name:22s} {law:18s} {first:8.4f} {med:9.4f}")
    problem = oc.load_problem("unicycle_switching")
    t0 = time.perf_counter()
    grid = robustness(problem, "scaling_unicycle", box_grid(problem, 11))
    total = time.perf_counter() - t0
    point, err = grid.worst()
    print(f"robustness 11 x 11, scaling_unicycle: {total:.2f} s (simulations "
          f"{grid.times['simulation_s']:.2f} s, optima {grid.times['optimal_s']:.2f} s); all converged: "
          f"{bool(grid.converged.all())}; worst |x(20)| = {err:.3g} at {point}; optimum statuses "
          f"{sorted(set(grid.optimal_status.ravel()))}")


if __name__ == "__main__":
    main()
