"""Direct-collocation benchmark: build/solve times, accuracy, scaling, python-control comparison.

Run ``python benchmarks/bench_collocation.py [--json PATH]``. In one process it measures

* ``chained_steering`` (0 -> (0, 1, 0) on [0, 1], J* = 2 pi) with the default preset at
  N = 50, 200, 1000: build and solve times, Ipopt iterations, relative cost error;
* python-control's ``control.optimal.solve_ocp`` (``trajectory_method='collocation'``,
  SLSQP, ``maxiter`` raised to 2000 so that it converges) on the same problem with 20 and
  40 time points, from the same initial guess (our documented default), and the time
  ratios;
* the time per Ipopt iteration against N (50 ... 1000) and its log-log least-squares
  exponent;
* ``car_tracking`` at N = 200 and 800.

A small solve first loads the CasADi/Ipopt plugins, so that the timings are those of a
warm process. Each of our configurations is built and solved from scratch three times and
the run with the median total is reported; python-control runs once (it takes seconds).
Times are wall-clock (``time.perf_counter``) and vary with machine load. The speed-up
target compares python-control with our N = 50 run, the cheapest of ours, which is
already far more accurate; the ratio to N = 200 is printed too.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

import ocp_chained as oc
from ocp_chained.io import atomic_write_json
from ocp_chained.optimal import Collocation, solve_optimal
from ocp_chained.presets import resolve_settings

STEERING = {"boundary.xf": [0.0, 1.0, 0.0], "horizon.tf": 1.0}
J_STEERING = 2 * math.pi


def ours(problem, N, exact=None, repeats=3):
    """Build and solve ``repeats`` times from scratch; the run with the median total time.

    Returns the row (times, iterations and, if ``exact``, the relative cost error) and the
    solution.
    """
    runs = []
    for _ in range(repeats):
        coll = Collocation(problem, resolve_settings(problem, N=N))
        sol = coll.solve()
        runs.append((coll.build_time + sol.solve_time, coll.build_time, sol))
    runs.sort(key=lambda r: r[0])
    total, build, sol = runs[len(runs) // 2]
    row = {"N": N, "build_s": build, "solve_s": sol.solve_time, "total_s": total,
           "iterations": sol.iterations, "per_iteration_s": sol.solve_time / max(sol.iterations, 1),
           "cost": sol.cost, "status": sol.status, "repeats": repeats}
    if exact is not None:
        row["rel_error"] = abs(sol.cost - exact) / exact
    return row, sol


def python_control(problem, n_points):
    """``control.optimal.solve_ocp`` (collocation) on the steering problem, ``n_points`` intervals."""
    import control as ct
    import control.optimal as opt

    sys_ = ct.nlsys(lambda t, x, u, params: np.array([u[0], x[2] * u[0], u[1]]), None,
                    states=3, inputs=2, outputs=3, name="chained3")
    xf = np.asarray(problem.xf)
    tp = np.linspace(problem.t0, problem.tf, n_points + 1)
    s = (tp - problem.t0) / (problem.tf - problem.t0)
    phase = math.pi * (np.arange(2) + 1) / 3
    u_guess = 0.1 * np.sin(2 * math.pi * s[None, :] + phase[:, None])  # our default guess
    x_guess = problem.x0[:, None] + np.outer(xf - problem.x0, s)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = opt.solve_ocp(sys_, tp, problem.x0, lambda x, u: 0.5 * (u @ u),
                            terminal_constraints=[opt.state_range_constraint(sys_, xf, xf)],
                            trajectory_method="collocation", initial_guess=(x_guess, u_guess),
                            print_summary=False, minimize_options={"maxiter": 2000})
    elapsed = time.perf_counter() - start
    return {"N": n_points, "total_s": elapsed, "cost": float(res.cost), "success": bool(res.success),
            "message": str(res.message), "rel_error": abs(res.cost - J_STEERING) / J_STEERING,
            "final_state_error": float(np.max(np.abs(res.states[:, -1] - xf)))}


def fit_exponent(N, t):
    """Least-squares slope of log t against log N."""
    slope, _ = np.polyfit(np.log(N), np.log(t), 1)
    return float(slope)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--skip-python-control", action="store_true",
                        help="skip the (slow, ~30 s) python-control comparison")
    args = parser.parse_args(argv)

    steer = oc.load_problem("chained_steering", overrides=STEERING)
    car = oc.load_problem("car_tracking")
    solve_optimal(steer, N=10)  # warm-up: loads the Ipopt plugin

    results = {"steering": [], "scaling": [], "car_tracking": [], "python_control": []}
    for N in (50, 200, 1000):
        results["steering"].append(ours(steer, N, J_STEERING)[0])
    for N in (50, 100, 200, 400, 1000):
        results["scaling"].append(ours(steer, N, J_STEERING)[0])
    car_rows = [ours(car, N) for N in (200, 800)]
    results["car_tracking"] = [r for r, _ in car_rows]
    results["car_tracking"][1]["rel_diff_to_N200"] = abs(car_rows[1][1].cost - car_rows[0][1].cost) \
        / car_rows[1][1].cost
    if not args.skip_python_control:
        results["python_control"] = [python_control(steer, n) for n in (20, 40)]

    print("chained_steering 0 -> (0,1,0), T = 1, J* = 2 pi; default preset (radau, degree 3, tol 1e-12)")
    print(f"{'N':>6} {'build s':>9} {'solve s':>9} {'total s':>9} {'iter':>5} {'s/iter':>9} {'rel err':>9}")
    for r in results["steering"]:
        print(f"{r['N']:>6} {r['build_s']:9.4f} {r['solve_s']:9.4f} {r['total_s']:9.4f} "
              f"{r['iterations']:>5} {r['per_iteration_s']:9.5f} {r['rel_error']:9.2e}")
    ref = next(r for r in results["steering"] if r["N"] == 200)
    if results["python_control"]:
        print("\npython-control solve_ocp (collocation, SLSQP), same problem and guess")
        print(f"{'N':>6} {'total s':>9} {'rel err':>9} {'success':>8}  time ratio to ours N=50 (N=200)")
        ref50 = next(r for r in results["steering"] if r["N"] == 50)
        for r in results["python_control"]:
            r["ratio_to_ours_N200"] = r["total_s"] / ref["total_s"]
            r["ratio_to_ours_N50"] = r["total_s"] / ref50["total_s"]
            print(f"{r['N']:>6} {r['total_s']:9.3f} {r['rel_error']:9.2e} {str(r['success']):>8}  "
                  f"{r['ratio_to_ours_N50']:8.1f}x  ({r['ratio_to_ours_N200']:.1f}x)")
    Ns = np.array([r["N"] for r in results["scaling"]], dtype=float)
    per = np.array([r["per_iteration_s"] for r in results["scaling"]])
    results["per_iteration_exponent"] = fit_exponent(Ns, per)
    print("\ntime per Ipopt iteration (chained_steering)")
    for r in results["scaling"]:
        print(f"{r['N']:>6} {r['per_iteration_s']:9.5f} s  ({r['iterations']} iterations)")
    print(f"fitted exponent (log-log least squares): {results['per_iteration_exponent']:.3f}")
    print("\ncar_tracking (default preset)")
    print(f"{'N':>6} {'build s':>9} {'solve s':>9} {'total s':>9} {'iter':>5} {'cost':>18}")
    for r in results["car_tracking"]:
        print(f"{r['N']:>6} {r['build_s']:9.4f} {r['solve_s']:9.4f} {r['total_s']:9.4f} "
              f"{r['iterations']:>5} {r['cost']:18.12f}")
    print(f"relative cost difference N=200 vs N=800: {results['car_tracking'][1]['rel_diff_to_N200']:.2e}")
    targets = {
        "steering N=200 total <= 0.1 s": ref["total_s"] <= 0.1,
        "per-iteration exponent <= 1.1": results["per_iteration_exponent"] <= 1.1,
        "car_tracking N=800 total <= 0.5 s": results["car_tracking"][1]["total_s"] <= 0.5,
    }
    if results["python_control"]:
        ref50 = next(r for r in results["steering"] if r["N"] == 50)
        targets[">= 100x faster than python-control (ours N=50, more accurate)"] = all(
            r["ratio_to_ours_N50"] >= 100 and r["rel_error"] >= ref50["rel_error"]
            for r in results["python_control"])
    results["targets"] = targets
    print("\ntargets: " + "; ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in targets.items()))
    if args.json:
        atomic_write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
