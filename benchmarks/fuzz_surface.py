"""Fuzzing of the command line's newer surface: Ipopt options, sweep specs, export names.

    python benchmarks/fuzz_surface.py [--n 1000] [--seed 1] [--limit 60]

Each case is one ``ocp-chained`` command run in this process (as the test suite does), with a
seeded mutation drawn from one of three families:

- ``ipopt``: ``solve`` of a small problem with one ``--ipopt NAME=VALUE`` (a name from
  Ipopt's own option list, or one of the workbench's refused ones; a value from a pool of
  numbers, strings and file paths);
- ``sweep``: ``sweep --no-optimum`` (or with the optimum) with one ``--over KEY=SPEC`` drawn
  from hostile keys (unknown, out of range, law parameters, integer and text keys) and SPECs
  (malformed calls, huge counts, overflows, non-numbers);
- ``export``: ``export --law NAME`` of a problem whose ``name`` and ``description`` are hostile
  texts (C comment terminators, preprocessor lines, control characters, non-ASCII), or of a
  hostile law name.

Every case must end with exit 0, exit 2 with exactly one line on stderr, or (``solve``) exit 3,
within ``--limit`` seconds: never a traceback, never a hang. An exit-0 ``solve`` must say
"optimal" with a cost within the certificate's tolerance of the unmutated problem's; an
exit-0 ``export`` must keep every hostile text inside C comments or strings (no code
injected: :func:`c_code`); no case
may create a file outside its ``--out`` (the working folder is checked after every case).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

from ocp_chained import cli  # noqa: E402

PROBLEMS = {"bryson_denham_bounded": {"mesh.N": 40}, "min_time_double_integrator": {"mesh.N": 40},
            "car_tracking": {"mesh.N": 40, "horizon.tf": 5.0}}
"""The small problems the ``solve`` cases run (with these overrides)."""

IPOPT_NAMES = [
    # refused by the workbench: files, libraries, what is solved
    "output_file", "option_file_name", "file_append", "file_print_level", "hsllib", "pardisolib", "some_file",
    "obj_scaling_factor", "nlp_lower_bound_inf", "nlp_upper_bound_inf", "mu_target", "fixed_variable_treatment",
    "hessian_approximation", "sb", "warm_start_init_point",
    # Ipopt's own, accepted when the value fits
    "tol", "max_iter", "print_level", "acceptable_tol", "acceptable_iter", "dual_inf_tol", "constr_viol_tol",
    "compl_inf_tol", "mu_strategy", "mu_init", "mu_min", "bound_relax_factor", "honor_original_bounds",
    "nlp_scaling_method", "nlp_scaling_max_gradient", "obj_scaling_factor", "bound_push", "bound_frac",
    "linear_solver", "mumps_pivtol", "mumps_mem_percent", "max_cpu_time", "max_wall_time", "derivative_test",
    "print_user_options", "print_options_documentation", "print_timing_statistics", "expect_infeasible_problem",
    "start_with_resto", "alpha_for_y", "recalc_y", "accept_every_trial_step", "max_soc", "watchdog_shortened_iter_trigger",
    "limited_memory_max_history", "jac_c_constant", "hessian_constant", "check_derivatives_for_naninf",
    "mehrotra_algorithm", "least_square_init_primal", "bound_mult_init_method", "nonexistent_option", "TOL",
    "tol;rm", "../tol",
]
IPOPT_VALUES = [0, 1, -1, 2, 5, 12, 100, 10 ** 12, -(10 ** 12), 1e-300, 1e300, 0.5, -0.5, 1e-12, 1e-3, 1e3,
                "yes", "no", "adaptive", "monotone", "none", "gradient-based", "mumps", "ma57", "relax_bounds",
                "make_constraint", "first-order", "limited-memory", "", "x", "/tmp/FUZZ_IPOPT", "{out}/ipopt.txt",
                "nan", "inf", "true", "[1,2]"]

SWEEP_KEYS = ["boundary.x0[0]", "boundary.x0[1]", "boundary.x0[9]", "boundary.x0", "horizon.tf", "horizon.t0",
              "mesh.N", "mesh.degree", "mesh.scheme", "name", "description", "model.params.l", "model.params.n",
              "model.kind", "cost.R", "cost.Q[0]", "laws.sfso.k", "laws.ofso.delta", "laws.bogus.x", "laws.sfso",
              "bogus", "bogus.key", "boundary.x0[-1]", "boundary.x0[a]", "ipopt.tol", "ipopt.output_file",
              "simulation.h", ""]
SWEEP_SPECS = ["[1,2]", "[-3,-2]", "[20,40]", "[2,3]", "[0.5]", "[]", "[[1,2],[3,4]]", "[\"a\",\"b\"]", "[null]",
               "[1e308,1e309]", "[NaN]", "linspace(-3,-1,2)", "linspace(1,2,0)", "linspace(1,2,2.5)",
               "linspace(1,2,1e9)", "logspace(0,400,2)", "logspace(0,1,2)", "random(2, seed=1, low=0, high=1)",
               "random(2, seed=-1, low=0, high=1)", "random(2, low=0, high=1)", "lhs(2, seed=1, low=1, high=0)",
               "lhs(2, seed=1, low=-3, high=-1)", "linspace(", "linspace(1,2,3", "range(3)",
               "__import__('os').system('touch FUZZ')", "1/(t - t)", "[" * 50 + "]" * 50, "linspace(0, 1e308, 2)",
               "random(1e9, seed=1, low=0, high=1)", "linspace(a,b,2)", "x"]

EXPORT_TEXTS = ["car */ int INJECTED = 42; /*", "*/\n#define EVIL 1\n/*", "a\\\nint EVIL2;", "??/ trigraph ??=",
                "\x00\x01\x1b[31mred", "caf\u00e9 \u2603 \U0001f680", "`README` | table |", "/* nested /* */",
                "x" * 190, "\"quoted\" 'single'", "#include </etc/passwd>", "ok name"]
EXPORT_LAWS = ["sfso", "sfno", "ofso", "ofno", "nosuch", "sfso*/", "../sfso", "", "SFSO", "sfso\n"]


def ipopt_case(rng, out):
    problem = rng.choice(sorted(PROBLEMS))
    name, value = rng.choice(IPOPT_NAMES), rng.choice(IPOPT_VALUES)
    text = value.format(out=out) if isinstance(value, str) else json.dumps(value)
    sets = [a for k, v in PROBLEMS[problem].items() for a in ("--set", f"{k}={json.dumps(v)}")]
    return ("ipopt", problem, ["solve", problem, *sets, "--quiet", "--no-checks", "--ipopt", f"{name}={text}",
                               "--out", str(out)])


def sweep_case(rng, out):
    key, spec = rng.choice(SWEEP_KEYS), rng.choice(SWEEP_SPECS)
    optimum = [] if rng.random() < 0.3 else ["--no-optimum"]
    extra = rng.choice([[], ["--zip"], ["--chunk-size", "1"], ["--chunk-size", "0"], ["--workers", "1"],
                        ["--workers", "0"], ["--laws", "none"], ["--laws", "backstepping"]])
    return ("sweep", "car_tracking", ["sweep", "car_tracking", "--set", "mesh.N=40", "--set", "horizon.tf=5",
                                      "--over", f"{key}={spec}", "--laws", "sfso", *optimum, *extra,
                                      "--quiet", "--workers", "1", "--out", str(out)])


def export_case(rng, out):
    law = rng.choice(EXPORT_LAWS)
    name, description = rng.choice(EXPORT_TEXTS), rng.choice(EXPORT_TEXTS)
    sets = ["--set", f"name={json.dumps(name)}", "--set", f"description={json.dumps(description)}"]
    return ("export", "car_tracking", ["export", "car_tracking", *sets, "--law", law, "--out", str(out)])


FAMILIES = (ipopt_case, sweep_case, export_case)


def cases(n, seed, root):
    """``n`` cases ``(family, problem, argv)``, deterministic for ``seed``; each case's --out is a
    folder of its own below ``root``."""
    rng = random.Random(seed)
    return [rng.choice(FAMILIES)(rng, Path(root) / f"out{i:05d}") for i in range(n)]


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


def run(argv, limit):
    """``(exit code, stdout, stderr, seconds)`` of ``ocp-chained argv`` in this process; an
    exception that escapes the command line is re-raised (a traceback), a hang raises."""
    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(limit)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(argv)
    except _Timeout:
        raise AssertionError(f"{argv}: no answer within {limit} s") from None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - start


def baselines(limit=120):
    """The unmutated problems' costs and tolerances: ``problem -> (J, tolerance)``."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for problem, sets in PROBLEMS.items():
            argv = ["solve", problem, *[a for k, v in sets.items() for a in ("--set", f"{k}={json.dumps(v)}")],
                    "--quiet", "--no-checks", "--out", str(Path(tmp) / problem)]
            code, _, err, _ = run(argv, limit)
            data = json.loads((Path(tmp) / problem / "solution.json").read_text())
            assert code == 0 and data["status"] == "optimal", (problem, err)
            out[problem] = (data["cost"], data["mesh_error"]["tolerance"])
    return out


def verdict(family, problem, argv, code, err, base):
    """None when the case ended as it must (module docstring), else what is wrong."""
    lines = err.strip().splitlines()
    out = Path(argv[argv.index("--out") + 1])
    if code == 2:
        if len(lines) != 1 or not lines[0].startswith("ocp-chained: error: "):
            return f"exit 2 without one error line: {err!r}"
        return None
    if code == 3 and family == "ipopt":
        return None
    if code != 0:
        return f"exit {code}: {err!r}"
    if family == "ipopt":
        data = json.loads((out / "solution.json").read_text())
        cost, tol = base[problem]
        if data["status"] != "optimal":
            return f"exit 0 with status {data['status']}"
        if abs(data["cost"] - cost) > tol * max(1.0, abs(cost)):
            return f"exit 0 'optimal' with J = {data['cost']!r}, the unmutated J = {cost!r}"
    if family == "export":
        for path in out.glob("*.[ch]"):
            code_text = c_code(path.read_text())
            for marker in MARKERS:
                if marker in code_text:
                    return f"{path.name}: {marker!r} in the C code outside comments and strings"
    return None


MARKERS = ("INJECTED", "EVIL", "passwd", "trigraph")
"""Words of the hostile export texts: none may reach C code outside a comment or a string."""


def c_code(text):
    """The C source ``text`` with its comments and string and character literals removed (a
    small lexer: ``/* */`` and ``//`` comments, ``"..."`` and ``'...'`` with escapes)."""
    out, i, n = [], 0, len(text)
    while i < n:
        two = text[i:i + 2]
        if two == "/*":
            end = text.find("*/", i + 2)
            i = n if end < 0 else end + 2
            out.append(" ")
        elif two == "//":
            end = text.find("\n", i)
            i = n if end < 0 else end
        elif text[i] in "\"'":
            quote, i = text[i], i + 1
            while i < n and text[i] != quote:
                i += 2 if text[i] == "\\" else 1
            i += 1
            out.append(" ")
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def check_all(n, seed, limit=60, progress=None):
    """Run ``n`` cases; returns ``(counts per (family, exit code), failures, slowest seconds)``."""
    base = baselines()
    counts, failures, slowest = {}, [], 0.0
    with tempfile.TemporaryDirectory() as root:
        work = Path(root) / "work"
        work.mkdir()
        cwd = os.getcwd()
        os.chdir(work)
        try:
            for i, (family, problem, argv) in enumerate(cases(n, seed, Path(root) / "outs")):
                try:
                    code, _, err, sec = run(argv, limit)
                    why = verdict(family, problem, argv, code, err, base)
                except AssertionError as exc:  # a hang
                    code, why, sec = "hang", str(exc), float(limit)
                except Exception as exc:  # noqa: BLE001 - a traceback is what the fuzz looks for
                    code, why, sec = "traceback", f"{type(exc).__name__}: {exc}", 0.0
                if any(work.iterdir()) or Path("/tmp/FUZZ_IPOPT").exists():
                    why = why or f"a file outside --out: {sorted(p.name for p in work.iterdir())}"
                counts[(family, code)] = counts.get((family, code), 0) + 1
                slowest = max(slowest, sec)
                if why is not None:
                    failures.append((i, family, argv, why))
                if progress is not None:
                    progress(i + 1, n)
        finally:
            os.chdir(cwd)
    return counts, failures, slowest


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--limit", type=int, default=60)
    args = ap.parse_args(argv)
    start = time.perf_counter()
    counts, failures, slowest = check_all(args.n, args.seed, args.limit,
                                          progress=lambda i, n: print(f"\r{i}/{n}", end="", file=sys.stderr))
    print(file=sys.stderr)
    for family in ("ipopt", "sweep", "export"):
        row = {k[1]: v for k, v in counts.items() if k[0] == family}
        print(f"{family:7s} " + ", ".join(f"exit {c}: {v}" for c, v in sorted(row.items(), key=str)))
    for i, family, case_argv, why in failures:
        print(f"case {i} ({family}): {why}\n    ocp-chained {' '.join(case_argv)}")
    print(f"{args.n} cases in {time.perf_counter() - start:.0f} s: {len(failures)} failures "
          f"(tracebacks, hangs, wrong 'optimal', injected code, files outside --out); slowest {slowest:.2f} s")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
