"""Does starting Ipopt from a feedback law's closed-loop trajectory cut iterations?

Run ``python benchmarks/bench_warm_start.py``. For each built-in tracking problem and each
law that applies to it, the optimum is solved twice on the same (already built) NLP: from
the documented default guess and from the law's simulated trajectory. Printed: Ipopt
iterations, solve times (median of three) and the cost difference between the two optima.
"""
from __future__ import annotations

import time

import numpy as np

import ocp_chained as oc
from ocp_chained.laws import applicable_laws, make_law
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings
from ocp_chained.simulate import simulate


def timed_solve(coll, guess, repeats=3):
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = coll.solve(guess=guess)
        runs.append((time.perf_counter() - t0, sol))
    runs.sort(key=lambda r: r[0])
    return runs[len(runs) // 2]


def main():
    print(f"{'problem':14s} {'guess':14s} {'iterations':>10s} {'solve s':>9s} {'cost':>16s}")
    for name in ("car_tracking", "ppr_tracking"):
        problem = oc.load_problem(name)
        coll = Collocation(problem, resolve_settings(problem, "default"))
        t_def, base = timed_solve(coll, None)
        print(f"{name:14s} {'default':14s} {base.iterations:10d} {t_def:9.4f} {base.cost:16.10f}")
        ric = oc.solve_riccati(problem)
        for law_name in applicable_laws(problem):
            kw = {"riccati": ric} if law_name != "backstepping" else {}
            traj = simulate(problem, make_law(law_name, problem, **kw))
            t_law, sol = timed_solve(coll, (traj.t, traj.x, traj.u))
            print(f"{name:14s} {law_name:14s} {sol.iterations:10d} {t_law:9.4f} {sol.cost:16.10f}"
                  f"   |dJ| = {abs(sol.cost - base.cost):.1e}, iterations {sol.iterations - base.iterations:+d}")


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
