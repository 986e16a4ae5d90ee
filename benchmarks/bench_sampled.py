"""Sampled-data simulator benchmark: 41 s of the ball-and-beam loop with both observers.

Run ``python benchmarks/bench_sampled.py [--json PATH] [--repeat N]``. For the built-in
``ballbeam_regulation`` problem and the law ``st_observer`` (plant RK4 + ZOH, the 8-state
cascaded observers by explicit Euler) it measures, at h = 1e-4 s (410 000 steps) and
h = 1e-5 s (4 100 000 steps), with the step compiled by CasADi's JIT (when a C compiler is
found) and in CasADi's virtual machine:

* the build time (step Function, JIT compilation, the two ``mapaccum`` levels);
* the run time of ``SampledSimulator.run`` (median of ``--repeat`` runs), and the time per step.

Targets: 410 000 steps in <= 2 s and 4 100 000 steps in <= 15 s (run time). Wall-clock,
varies with machine load.
"""
from __future__ import annotations

import argparse
import statistics
import time

import ocp_chained as oc
from ocp_chained.io import atomic_write_json
from ocp_chained.laws import make_law
from ocp_chained.sampled import SampledSimulator

TARGETS = {1e-4: 2.0, 1e-5: 15.0}


def measure(h, jit, repeat):
    """Build and run times of the ball-and-beam loop at step ``h``."""
    problem = oc.load_problem("ballbeam_regulation", {"simulation.h": h})
    law = make_law("st_observer", problem)
    t0 = time.perf_counter()
    sim = SampledSimulator(problem, law, jit=jit)
    build = time.perf_counter() - t0
    runs, traj = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        traj = sim.run()
        runs.append(time.perf_counter() - t0)
    run = statistics.median(runs)
    return {"h": h, "jit": sim.jit, "steps": traj.steps, "status": traj.status, "build_s": build,
            "run_s": run, "us_per_step": 1e6 * run / traj.steps,
            "target_s": TARGETS[h], "meets_target": run <= TARGETS[h]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the results to this JSON file")
    ap.add_argument("--repeat", type=int, default=3, help="runs per configuration (median reported)")
    args = ap.parse_args(argv)
    rows = []
    for jit in (True, False):
        for h in (1e-4, 1e-5):
            r = measure(h, jit, args.repeat if h == 1e-4 else 1)
            rows.append(r)
            print(f"h = {h:g} s  jit = {str(r['jit']):5s}  steps = {r['steps']:8d}  build {r['build_s']:6.2f} s  "
                  f"run {r['run_s']:6.2f} s  ({r['us_per_step']:.2f} us/step)  target {r['target_s']:g} s: "
                  f"{'met' if r['meets_target'] else 'MISSED'}  [{r['status']}]", flush=True)
    if args.json:
        atomic_write_json(args.json, {"ballbeam_regulation_st_observer": rows})


if __name__ == "__main__":
    main()
