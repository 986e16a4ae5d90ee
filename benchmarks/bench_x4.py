"""X4 vehicles benchmark ([Watanabe 2009]): the optimum of ``x4_flyer_dynamic`` and the closed loops.

Run ``python benchmarks/bench_x4.py [--json PATH] [--repeat N]``. It measures

* the optimum of ``x4_flyer_dynamic`` (10 states, 4 inputs, N = 200 Radau intervals of degree 3):
  NLP build time and Ipopt solve time (``OptimalSolution.build_time``, ``solve_time``) and the
  wall-clock of :func:`ocp_chained.solve_optimal` without the certificate checks;
* a 12 s closed-loop simulation (2001 output points, CVODES rtol 1e-10) of every X4 law on its
  built-in problem (the AUV's 25 s problems cut to 12 s): law build, simulator build and run.

Targets: the optimum builds and solves in <= 2 s; each 12 s simulation (simulator build + run)
in <= 0.5 s. Median of ``--repeat`` runs; wall-clock, varies with machine load.
"""
from __future__ import annotations

import argparse
import statistics
import time

import ocp_chained as oc
from ocp_chained.io import atomic_write_json
from ocp_chained.laws import applicable_laws, make_law
from ocp_chained.simulate import Simulator

PROBLEMS = ("x4_flyer_sigma", "x4_auv_manifold", "x4_flyer_dynamic", "x4_auv_dynamic")
OPTIMUM_TARGET, SIMULATION_TARGET = 2.0, 0.5


def optimum(repeat):
    """Build + solve times of the optimum of x4_flyer_dynamic (N = 200)."""
    out = []
    for _ in range(repeat):
        problem = oc.load_problem("x4_flyer_dynamic")
        t0 = time.perf_counter()
        sol = oc.solve_optimal(problem, N=200)
        out.append((time.perf_counter() - t0, sol.build_time, sol.solve_time, sol.status, sol.cost))
    wall = statistics.median(o[0] for o in out)
    return {"wall_s": wall, "build_s": statistics.median(o[1] for o in out),
            "solve_s": statistics.median(o[2] for o in out), "status": out[-1][3], "cost": out[-1][4],
            "target_s": OPTIMUM_TARGET, "met": wall <= OPTIMUM_TARGET}


def simulations(repeat):
    """Per (problem, law): law build, simulator build and run times of a 12 s closed loop."""
    rows = []
    for name in PROBLEMS:
        problem = oc.load_problem(name, {"horizon.tf": 12.0})
        for law_name in applicable_laws(problem):
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                law = make_law(law_name, problem)
                t1 = time.perf_counter()
                sim = Simulator(problem, law)
                t2 = time.perf_counter()
                traj = sim.run(n_points=2001)
                t3 = time.perf_counter()
                times.append((t1 - t0, t2 - t1, t3 - t2))
            law_s, sim_s, run_s = (statistics.median(t[i] for t in times) for i in range(3))
            rows.append({"problem": name, "law": law_name, "status": traj.status, "law_build_s": law_s,
                         "simulator_build_s": sim_s, "run_s": run_s, "total_s": sim_s + run_s,
                         "met": sim_s + run_s <= SIMULATION_TARGET})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the measurements to this file")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    opt = optimum(args.repeat)
    print(f"optimum x4_flyer_dynamic (N = 200): {opt['status']}, J* = {opt['cost']:.10g}; "
          f"build {opt['build_s']:.3f} s + solve {opt['solve_s']:.3f} s, wall {opt['wall_s']:.3f} s "
          f"(target <= {OPTIMUM_TARGET} s: {'met' if opt['met'] else 'NOT met'})")
    sims = simulations(args.repeat)
    for r in sims:
        print(f"{r['problem']:18s} {r['law']:26s} {r['status']:9s} law {r['law_build_s']:.3f} s, "
              f"simulator {r['simulator_build_s']:.3f} s + run {r['run_s']:.3f} s = {r['total_s']:.3f} s "
              f"(target <= {SIMULATION_TARGET} s: {'met' if r['met'] else 'NOT met'})")
    if args.json:
        atomic_write_json(args.json, {"optimum": opt, "simulations": sims})
    return 0 if opt["met"] and all(r["met"] for r in sims) else 1


if __name__ == "__main__":
    raise SystemExit(main())
