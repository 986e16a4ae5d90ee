"""What users wait for, timed: commands, the Riccati solve, NLP build + solve, and the
per-iteration scaling; optionally the same set on another checkout, interleaved, as ratios.

    python benchmarks/bench_speed.py [--repeat 5] [--against PATH] [--only NAME,...] [--json FILE]

Each measurement runs in a fresh Python process (``python -m ocp_chained.cli ...`` for a
command, a short script for the rest) with ``PYTHONPATH`` set to the checkout under test,
so two checkouts are measured in the same process tree, alternately, run by run (the
machine's load then affects both alike); the figures are medians over ``--repeat`` runs
(the per-iteration exponent too: the median of the runs' fits, each run's listed in the
JSON) and the ratio is ``other / this``. ``--against`` takes a source tree (e.g. ``git worktree
add /tmp/prev HEAD~1`` or ``git archive``) of ocp_chained.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

COMMANDS = {
    "list": ["list"],
    "compare car_tracking": ["compare", "car_tracking", "--quiet"],
    "report car_tracking": ["report", "car_tracking", "--quiet"],
    "report ppr_tracking": ["report", "ppr_tracking", "--quiet"],
}
TARGETS = {"list": 0.3, "compare car_tracking": 1.5, "report car_tracking": 2.0, "report ppr_tracking": 2.5,
           "riccati ppr_tracking": None, "car_tracking N=800 build+solve": 0.2,
           "chained_steering N=200 build+solve": 0.045}

# One script per in-process figure: prints a JSON dict of seconds (and extras).
SCRIPTS = {
    "riccati ppr_tracking": """
import json, time, statistics
import ocp_chained as oc
from ocp_chained.riccati import solve_riccati
p = oc.load_problem("ppr_tracking")
p.reference_state([p.t0, p.tf + 3 * (p.tf - p.t0)])  # the reference, integrated once (not the Riccati)
t = time.perf_counter(); solve_riccati(p); first = time.perf_counter() - t
print(json.dumps({"seconds": first}))
""",
    "car_tracking N=800 build+solve": """
import json, time
import ocp_chained as oc
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings
p = oc.load_problem("car_tracking"); s = resolve_settings(p, "default", N=800)
w = oc.load_problem("car_tracking")  # CasADi/Ipopt loaded and warm on another problem object, so the
Collocation(w, resolve_settings(w, "default", N=20)).solve()  # timed build makes all its own parts
t = time.perf_counter(); sol = Collocation(p, s).solve(); dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "cost": sol.cost, "iterations": sol.iterations}))
""",
    "chained_steering N=200 build+solve": """
import json, time
import ocp_chained as oc
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings
p = oc.load_problem("chained_steering"); s = resolve_settings(p, "default", N=200)
w = oc.load_problem("chained_steering")  # warm-up on another problem object (see above)
Collocation(w, resolve_settings(w, "default", N=20)).solve()
t = time.perf_counter(); sol = Collocation(p, s).solve(); dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "cost": sol.cost, "iterations": sol.iterations}))
""",
    "seconds per Ipopt iteration vs N (car_tracking)": """
import json, math
import numpy as np
import ocp_chained as oc
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings
p = oc.load_problem("car_tracking")
Ns, per = [200, 400, 800, 1600], []
for N in Ns:
    sol = Collocation(p, resolve_settings(p, "default", N=N)).solve()
    per.append(sol.solve_time / max(sol.iterations, 1))
slope = float(np.polyfit(np.log(Ns), np.log(per), 1)[0])
print(json.dumps({"seconds": per[-1], "exponent": slope, "per_iteration": per}))
""",
}


def _env(root):
    env = dict(os.environ, PYTHONPATH=str(root), MPLBACKEND="Agg")
    return env


def _run_command(root, argv, workdir):
    out = Path(workdir) / "out"
    start = time.perf_counter()
    args = argv + (["--out", str(out)] if argv[0] in ("compare", "report") else [])
    proc = subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], env=_env(root), cwd=workdir,
                          capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode not in (0, 3):
        raise RuntimeError(f"{root}: {' '.join(args)} failed: {proc.stderr.strip()[-300:]}")
    return {"seconds": seconds}


def _run_script(root, code, workdir):
    proc = subprocess.run([sys.executable, "-c", code], env=_env(root), cwd=workdir, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{root}: script failed: {proc.stderr.strip()[-300:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure(name, root, workdir):
    if name in COMMANDS:
        return _run_command(root, COMMANDS[name], workdir)
    return _run_script(root, SCRIPTS[name], workdir)


def _summary(runs):
    """One figure of several runs: ``median_s`` and, per extra field, the median of its values
    (element by element for a list; an ``exponent`` also keeps every run's value), or the
    value itself when the runs agree on it (a cost, an iteration count)."""
    out = {"median_s": statistics.median(r["seconds"] for r in runs)}
    for key in runs[0]:
        if key == "seconds":
            continue
        values = [r[key] for r in runs]
        if isinstance(values[0], list):
            out[key] = [statistics.median(v) for v in zip(*values)]
        elif key == "exponent":
            out[key], out["exponent_runs"] = statistics.median(values), values
        elif all(v == values[0] for v in values):
            out[key] = values[0]
        else:
            out[key] = statistics.median(values)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--against", type=Path, help="another ocp_chained source tree, measured interleaved")
    ap.add_argument("--only", help="comma-separated measurement names")
    ap.add_argument("--json", type=Path, help="write the figures here too")
    args = ap.parse_args(argv)
    names = list(COMMANDS) + list(SCRIPTS)
    if args.only:
        names = [n for n in names if any(k.strip() in n for k in args.only.split(","))]
    roots = {"this": HERE} | ({"other": args.against.resolve()} if args.against else {})
    results = {}
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            runs = {k: [] for k in roots}
            for _ in range(args.repeat):
                for key, root in roots.items():  # interleaved: this, other, this, other, ...
                    runs[key].append(measure(name, root, work))
            row = {key: _summary(rs) for key, rs in runs.items()}
            if "other" in row:
                row["ratio_other_over_this"] = row["other"]["median_s"] / row["this"]["median_s"]
            results[name] = row
            target = TARGETS.get(name)
            line = f"{name:50s} {row['this']['median_s']:8.3f} s"
            if "exponent" in row["this"]:
                line += f"  exponent {row['this']['exponent']:.3f}"
            if target:
                line += f"  (target <= {target:g} s: {'met' if row['this']['median_s'] <= target else 'NOT met'})"
            if "other" in row:
                line += f"   other {row['other']['median_s']:8.3f} s   ratio {row['ratio_other_over_this']:6.2f}x"
                if "exponent" in row["other"]:
                    line += f" (other exponent {row['other']['exponent']:.3f})"
            print(line, flush=True)
    print(json.dumps({"repeat": args.repeat, "cpus": os.cpu_count(), "results": results}))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
