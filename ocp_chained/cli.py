"""The ``ocp-chained`` command line.

Exit status: 0 success; 2 bad input (one line on stderr naming the field, no traceback);
3 the optimum is not certified: Ipopt did not converge, or the mesh error estimate is above
the tolerance ("mesh_unresolved"); results are still written, with the status; 4 a sweep's
worker process died (the finished chunks are kept: ``--resume`` completes the sweep).
"""
from __future__ import annotations

import argparse
import errno
import json
import os
import signal
import sys
import warnings
import time
import tomllib

# The command line runs its work in worker processes of its own (the optimum, the UCC report
# and the figures of a report; a sweep's pool), one per core: BLAS threads inside each
# (OpenBLAS, under MUMPS) would only compete with them for the same cores (measured: report
# car_tracking 2.23 -> 2.04 s wall, 17 % less CPU). Set before NumPy and CasADi load their
# BLAS; a value the user set is kept. (The Python API leaves the process's threads alone.)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from . import __version__  # noqa: E402 - after the thread setting above
from .io import ResultFolder, write_solution  # noqa: E402
from .laws import applicable_laws, check_problem_laws, law_names, law_parameters  # noqa: E402
from .presets import load_preset, resolve_settings  # noqa: E402
from .problem import load_problem  # noqa: E402
from .plugins import allowing_modules  # noqa: E402
from .resources import builtin_names, builtin_path  # noqa: E402

# The solver, the comparison and the report (SciPy, matplotlib) are imported by the commands
# that use them, so that `list`, `show`, `--help` and bad input start fast.

EXIT_OK, EXIT_USAGE, EXIT_NOT_CONVERGED, EXIT_WORKER_DIED = 0, 2, 3, 4
REPORT_BYTES = 20 << 20
"""A generous size of a comparison's or report's files (checked free before computing)."""


class UsageError(Exception):
    """A user error the CLI reports in one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(f"{self.prog}: {message} (see --help)")


def parse_sets(items, option="--set", example="horizon.tf=3"):
    """``["a.b=JSON", ...]`` -> ``{"a.b": value}``; a value that is not JSON is a string."""
    out = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{option} {item!r}: expected KEY=VALUE, e.g. {example}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        except RecursionError:
            raise UsageError(f"{option} {key.strip()}: the value is nested too deeply") from None
        out[key.strip()] = value
    return out


def _description(kind, name):
    try:
        return tomllib.loads(builtin_path(kind, name).read_text()).get("description", "")
    except (OSError, tomllib.TOMLDecodeError):
        return ""


def cmd_list(args):
    if args.laws:  # each law's parameters: name, default, meaning
        for name, summary in law_names().items():
            print(f"{name}: {summary}")
            params = law_parameters(name)
            for p in params:
                print(f"    {p.name} = {json.dumps(p.default, default=list)}    {p.doc}".rstrip())
            if not params:
                print("    (no parameters)")
        return EXIT_OK
    rows = [("problem", n, _description("problems", n)) for n in builtin_names("problems")]
    rows += [("law", n, doc) for n, doc in law_names().items()]
    rows += [("preset", n, _description("solvers", n)) for n in builtin_names("solvers")]
    width = max(len(n) for _, n, _ in rows)
    for kind, name, desc in rows:
        print(f"{kind:8s}{name:{width}s}  {desc}".rstrip())
    return EXIT_OK


def cmd_show(args):
    problem = load_problem(args.problem, parse_sets(args.set))
    check_problem_laws(problem)  # the [laws.NAME] tables, as compare and report check them
    print(problem.to_toml() if args.format == "toml" else problem.to_json(), end="" if args.format == "toml" else "\n")
    return EXIT_OK


def _fmt(value, spec=".3g"):
    return "-" if value is None else format(value, spec)


def _print_summary(sol):
    pmp, m = sol.pmp, sol.mesh
    print(f"{sol.problem}: {sol.status}  cost {sol.cost:.12g}  ({sol.iterations} Ipopt iterations; "
          f"build {sol.build_time:.3f} s, solve {sol.solve_time:.3f} s)")
    err = sol.mesh_error
    print(f"  mesh: {m['scheme']} degree {m['degree']}, N = {m['N']}; error estimate "
          f"{_fmt(err.get('estimate'))} (tolerance {_fmt(err.get('tolerance'))})"
          + (f"; free final time {sol.tf:.12g}" if sol.pmp.get("free_time_transversality") is not None else ""))
    if sol.refinement:
        print(f"  refinement: {len(sol.refinement)} rounds, N = {[r['N'] for r in sol.refinement]}")
    kind = "autonomous" if pmp["autonomous"] else "time-varying, not expected constant"
    print(f"  PMP: H spread {_fmt(pmp['hamiltonian_spread'])} ({kind}), max |dH/du| "
          f"{_fmt(pmp['stationarity_max'])}, max |lam' + dH/dx| {_fmt(pmp['costate_residual_max'])}, "
          f"transversality {_fmt(pmp['transversality'])}"
          + (f", H(T) + dPhi/dT {_fmt(pmp['free_time_transversality'])}"
             if pmp.get("free_time_transversality") is not None else ""))
    if pmp.get("constrained_arcs"):
        print("  constrained arcs (excluded from the costate residual): "
              + ", ".join(f"[{a:.6g}, {b:.6g}]" for a, b in pmp["constrained_arcs"]))
    conv = sol.convergence
    if conv is not None and conv.get("status") == "skipped":
        print(f"  mesh convergence: skipped ({conv['reason']})")
    elif conv is not None:
        print(f"  mesh convergence ({conv['levels']} meshes N = {conv['N']}): estimated |J_N - J*| = "
              f"{_fmt(conv['error_estimate'])} ({conv['estimate']}; relative {_fmt(conv['relative_error_estimate'])}), "
              f"state {_fmt(conv['state_error_estimate'])}, observed order "
              + (_fmt(conv['observed_order'], '.2f') if conv['observed_order'] is not None
                 else conv.get('order_verdict', '-')))
    ind = sol.indirect
    if ind is not None:
        if ind["status"] in ("skipped", "failed"):
            print(f"  indirect check: {ind['status']} ({ind['reason']})")
        else:
            print(f"  indirect check ({ind['status']}, {ind['nodes']} nodes): relative differences "
                  f"cost {_fmt(ind['cost_rel_diff'])}, x {_fmt(ind['x_rel_diff'])}, "
                  f"lam {_fmt(ind['lam_rel_diff'])}")


def cmd_solve(args):
    problem = load_problem(args.problem, parse_sets(args.set))
    preset = load_preset(args.solver)
    from .optimal import solve_optimal  # after the input is checked: bad input exits fast

    checks = not args.no_checks
    ipopt = parse_sets(args.ipopt, "--ipopt", "mu_strategy=adaptive")
    with ResultFolder(args.out, expected_bytes=_solution_bytes(problem, preset)) as folder:
        sol = solve_optimal(problem, solver=preset, verbose=not args.quiet, convergence=checks,
                            indirect=checks, refine=args.refine, ipopt=ipopt or None,
                            progress=_progress(args.quiet))
        paths = write_solution(sol, folder)
    _print_summary(sol)
    print("  wrote " + ", ".join(str(p_) for p_ in paths))
    _say_uncertified(sol)
    return EXIT_OK if sol.success else EXIT_NOT_CONVERGED


def _solution_bytes(problem, preset):
    """About the size of solution.json + .npz: t, x, u, lam at every point of the mesh."""
    settings = resolve_settings(problem, preset)
    N = settings.N if problem.grid is None else problem.grid.size - 1
    return 8 * (N * (settings.degree + 1) + 1) * (1 + 2 * problem.nx + problem.nu) + 65536


def _say_uncertified(sol):
    """One line on stderr when Ipopt converged but the certificate does not hold."""
    if sol.converged and not sol.success:
        advice = ("; refine the mesh (--refine, or --solver accurate) or raise mesh.N"
                  if sol.status == "mesh_unresolved" else "")
        print(f"ocp-chained: {sol.status}: {sol.status_reason}{advice}", file=sys.stderr)


def _progress(quiet):
    """A progress printer on stderr (stdout keeps the results)."""
    if quiet:
        return None
    start = time.perf_counter()
    return lambda msg: print(f"[{time.perf_counter() - start:7.2f} s] {msg}", file=sys.stderr, flush=True)


def _law_list(text):
    names = [n.strip() for n in (text or "").split(",") if n.strip()]
    if text is not None and not names:
        raise UsageError("--laws: expected a comma-separated list of law names")
    return names or None


def _comparison_problem(args):
    """The problem of compare/report/export with ``--law-set`` applied, its [laws] tables
    checked, and every ``--law-set`` law one that runs (else it would be dropped unseen)."""
    sets = parse_sets(args.set)
    law_sets = parse_sets(args.law_set, "--law-set", "backstepping.k1=3")
    for key, value in law_sets.items():
        if key.count(".") != 1:
            raise UsageError(f"--law-set {key}: expected LAW.PARAMETER=VALUE, e.g. backstepping.k1=3")
        sets[f"laws.{key}"] = value
    problem = load_problem(args.problem, sets)
    check_problem_laws(problem)
    exported, listed = getattr(args, "law", None), _law_list(getattr(args, "laws", None))
    runs = [exported] if exported else listed or applicable_laws(problem)
    why = (f"this run exports {exported!r}" if exported else f"the laws compared are {runs}" if listed else
           f"it does not apply to problem {problem.name!r} (the laws that do: {runs})")
    for key in law_sets:
        if key.partition(".")[0] not in runs:
            raise UsageError(f"--law-set {key}: law {key.partition('.')[0]!r} does not run here: {why}")
    return problem


def _comparison(args, problem, alongside=()):
    from .compare import compare

    comp = compare(problem, laws=_law_list(args.laws), solver=args.solver,
                   progress=_progress(args.quiet), checks=not args.no_checks,
                   guess_law=args.guess_law, alongside=alongside)
    return comp


def _print_comparison(comp):
    from .compare import run_status

    if hasattr(comp, "table_lines"):  # a sampled-data comparison prints its own table
        print("\n".join(comp.table_lines()))
        return
    opt = comp.optimal
    print(f"{comp.problem.name}: optimum {opt.status}, J* = {opt.cost:.10g} "
          f"({opt.iterations} Ipopt iterations, {opt.mesh['scheme']} d = {opt.mesh['degree']}, "
          f"N = {opt.mesh['N']})")
    width = max(len(n) for n in [*comp.laws, *comp.not_applicable, "law"])
    print(f"  {'law':{width}s}  {'cost J':>12s}  {'gap':>10s}  {'∫|E|² dt':>11s}  {'max |E|²':>11s}  "
          f"{'|x(tf)|':>10s}  status")
    meaningful = comp.residue_note is None
    for name, res in comp.laws.items():
        m = res.metrics
        status, when, reason = run_status(res.trajectory)
        if status != "ok":
            status += (f" at t = {when:.6g}" if when is not None else "") + f" ({reason})"
        l2, peak = (f"{m.residue_l2:11.4g}", f"{m.residue_max:11.4g}") if meaningful else ("n/a".rjust(11),) * 2
        print(f"  {name:{width}s}  {m.cost:12.6g}  {100 * m.gap:+9.3f}%  {l2}  {peak}  {m.final_error:10.3g}  {status}")
    for name, reason in comp.not_applicable.items():
        print(f"  {name:{width}s}  not applicable: {reason}")
    if not meaningful:
        print(f"  residue n/a: {comp.residue_note}")


def cmd_compare(args):
    problem = _comparison_problem(args)
    from .compare import write_comparison

    with ResultFolder(args.out, expected_bytes=REPORT_BYTES) as folder:  # checked and locked first
        comp = _comparison(args, problem)
        paths = write_comparison(comp, folder)
    _print_comparison(comp)
    print("  wrote " + ", ".join(str(p_) for p_ in paths))
    return EXIT_OK if comp.optimal.success else EXIT_NOT_CONVERGED


def cmd_report(args):
    if os.path.isfile(os.path.join(args.problem, "sweep.json")):  # a sweep folder: its page
        if args.set or args.law_set or args.laws or args.guess_law:
            raise UsageError(f"report {args.problem}: a sweep folder takes no --set, --law-set, --laws "
                             "or --guess-law (the sweep fixed them)")
        return sweep_page(args.problem, args.out, args.quiet, args.figure_format)
    problem = _comparison_problem(args)
    from .parallel import forked

    def prepare():  # the page's code (matplotlib), imported while the optimum is solved
        from . import report  # noqa: F401

    def ucc():  # the page's UCC report: a third piece of work, in a worker of its own
        from .gramians import ucc_for_report
        return None if problem.sampled_data else ucc_for_report(problem)

    with ResultFolder(args.out or ".", expected_bytes=REPORT_BYTES) as folder:  # checked and locked first
        comp, gramians = forked([lambda: _comparison(args, problem, alongside=[prepare]), ucc])
        from .report import report  # (imported already, unless the comparison was a sampled one)
        path = report(comp, folder, progress=_progress(args.quiet), ucc=gramians, figure_format=args.figure_format)
    _print_comparison(comp)
    print(f"  wrote {path}")
    return EXIT_OK if comp.optimal.success else EXIT_NOT_CONVERGED


def sweep_page(folder, out=None, quiet=False, figure_format="png"):
    """Write the page of the sweep ``folder`` (``report SWEEP_DIR``, ``sweep --report``) into
    ``out`` (default: the sweep folder's ``report`` sub-folder); returns the exit status."""
    from .report.sweep import sweep_report  # matplotlib: loaded only for this page

    path = sweep_report(folder, out, progress=_progress(quiet), figure_format=figure_format)
    print(f"  wrote {path}")
    return EXIT_OK


def cmd_diff(args):
    from .diff import diff_runs
    from .report.diff import diff_report  # matplotlib: loaded only for this page

    out = os.path.realpath(args.out)
    for name, run in (("RUN_A", args.run_a), ("RUN_B", args.run_b)):
        if os.path.realpath(run) == out:
            raise UsageError(f"--out: {args.out!r} is {name}'s folder; the diff goes into a folder of its own")
    diff = diff_runs(args.run_a, args.run_b, force=args.force)  # the two runs read and checked first
    with ResultFolder(args.out, expected_bytes=REPORT_BYTES) as folder:  # then the folder, before any drawing
        path = diff_report(diff, folder)
    print("\n".join(diff.lines()))
    print(f"  wrote {path}")
    return EXIT_OK


def cmd_export(args):
    from .export import export_law  # CasADi code generation: loaded only for this command

    exp = export_law(_comparison_problem(args), args.law, args.out)
    print(f"{args.law}: C code of {len(exp.functions)} functions for t in [{exp.t_window[0]:g}, "
          f"{exp.t_window[1]:g}]: " + ", ".join(f.cname + "_eval" for f in exp.functions))
    print("  wrote " + ", ".join(str(p_) for p_ in (exp.source, exp.header, exp.readme)))
    return EXIT_OK


def cmd_sweep(args):
    if not args.scheduler:  # the workers' forkserver imports while this process does
        from .workers import start
        start()
    from .sweep import sweep  # the sweep engine (process pools, Dask): loaded only for this command

    over = {}
    for item in args.over or []:
        key, sep, spec = item.partition("=")
        if not sep or not key.strip() or not spec.strip():
            raise UsageError(f"--over {item!r}: expected KEY=SPEC, e.g. boundary.x0[0]=linspace(-3,-1,5)")
        if key.strip() in over:
            raise UsageError(f"--over {key.strip()}: given twice")
        over[key.strip()] = spec.strip()
    from concurrent.futures.process import BrokenProcessPool

    try:
        result = sweep(load_problem(args.problem, parse_sets(args.set)), over,
                       laws=[] if args.laws == "none" else _law_list(args.laws),
                       optimum=not args.no_optimum, executor=args.executor, workers=args.workers,
                       scheduler=args.scheduler, combine="zip" if args.zip else "product", out=args.out,
                       resume=args.resume, keep_trajectories=args.keep_trajectories, solver=args.solver,
                       checks=args.checks, chunk_size=args.chunk_size, progress=None if args.quiet else "auto")
    except BrokenProcessPool as exc:  # workers kept dying (e.g. out of memory): nothing finished is lost
        print(f"ocp-chained: sweep: {exc or 'a worker process died'}; the finished chunks are kept in "
              f"{args.out}: run the same command with --resume to complete it", file=sys.stderr)
        return EXIT_WORKER_DIED
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
        print(f"ocp-chained: error: --out {args.out}: the disk is full ({exc.strerror}); the finished chunks "
              "are kept there: free some space and run the same command with --resume to complete it",
              file=sys.stderr)
        return EXIT_USAGE
    print("\n".join(result.summary_lines()))
    return sweep_page(args.out, quiet=args.quiet) if args.report else EXIT_OK


def _add_comparison_args(p, out_help):
    _add_problem_args(p)
    p.add_argument("--laws", metavar="A,B,...",
                   help="comma-separated law names (default: every law that applies to the problem)")
    p.add_argument("--solver", default="default", metavar="PRESET",
                   help="solver preset of the optimum (default: %(default)s)")
    p.add_argument("--out", default=".", metavar="DIR", help=out_help)
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--no-checks", action="store_true",
                   help="skip the optimum's mesh-convergence and indirect cross-checks")
    p.add_argument("--law-set", action="append", metavar="LAW.KEY=VALUE",
                   help="set a law parameter (repeatable), as the problem file's [laws.LAW] table does, "
                        "e.g. --law-set backstepping.k1=3 (see 'ocp-chained list --laws')")
    p.add_argument("--guess-law", metavar="LAW",
                   help="start Ipopt from this law's closed-loop trajectory (default: the built-in guess)")


def _add_problem_args(p):
    p.add_argument("problem", metavar="PROBLEM",
                   help="a built-in problem name (see 'ocp-chained list') or a path to a TOML file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a dotted key of the problem file with a JSON value "
                        "(repeatable), e.g. --set horizon.tf=3 --set boundary.xf=[0,0,2.5]")
    p.add_argument("--allow-module", action="store_true",
                   help="let the problem file name a Python module as its model (model.kind = "
                        "\"pkg.module:factory\"): this imports and RUNS that code, so use it only for "
                        "files you trust (default: refused)")


def build_parser():
    parser = _Parser(prog="ocp-chained",
                     description="Optimal control of chained-form, nonholonomic and underactuated "
                                 "systems: true optima by collocation, and feedback laws compared with them.")
    parser.add_argument("--version", action="version", version=f"ocp-chained {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    p = sub.add_parser("list", help="list built-in problems, feedback laws and solver presets",
                       description="List built-in problems, feedback laws and solver presets, one per line.")
    p.add_argument("--laws", action="store_true",
                   help="list each feedback law with its parameters: default and meaning")
    p.set_defaults(func=cmd_list)
    p = sub.add_parser("show", help="print a validated problem with its defaults resolved",
                       description="Validate a problem and print it, defaults resolved, as JSON.")
    _add_problem_args(p)
    p.add_argument("--format", choices=("json", "toml"), default="json",
                   help="JSON (default) or TOML; either, saved to a .json or .toml file, loads back "
                        "to the same problem")
    p.set_defaults(func=cmd_show)
    p = sub.add_parser("solve", help="solve a problem by direct collocation (the true optimum)",
                       description="Solve a problem by direct collocation and Ipopt; write "
                                   "solution.json and solution.npz. Exit status 3 (files still "
                                   "written) when Ipopt does not converge or the mesh error "
                                   "estimate is above the tolerance (mesh_unresolved).")
    _add_problem_args(p)
    p.add_argument("--solver", default="default", metavar="PRESET",
                   help="solver preset: a built-in name (see 'ocp-chained list') or a TOML file "
                        "(default: %(default)s)")
    p.add_argument("--out", default=".", metavar="DIR",
                   help="folder for solution.json and solution.npz (default: the current folder)")
    p.add_argument("--quiet", action="store_true", help="do not show Ipopt's iteration lines")
    p.add_argument("--no-checks", action="store_true",
                   help="skip the mesh-convergence and indirect (TPBVP) cross-checks")
    refine = p.add_mutually_exclusive_group()
    refine.add_argument("--refine", dest="refine", action="store_const", const=True, default=None,
                        help="refine the mesh adaptively until the error estimate meets the preset's "
                             "tolerance (default: the preset's mesh.refine)")
    refine.add_argument("--no-refine", dest="refine", action="store_const", const=False,
                        help="solve on the given mesh only")
    p.add_argument("--ipopt", action="append", metavar="KEY=VALUE",
                   help="a further Ipopt option (repeatable), validated by Ipopt, e.g. "
                        "--ipopt mu_strategy=adaptive")
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser("compare", help="compare feedback laws with the optimum",
                       description="Solve the optimum, simulate each law in closed loop from the same "
                                   "initial state, and write comparison.json and comparison.npz (cost, "
                                   "gap to the optimum, optimality residue, final error per law). Exit "
                                   "status 3 (files still written) when the optimum did not converge.")
    _add_comparison_args(p, "folder for comparison.json and comparison.npz (default: the current folder)")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("report", help="write the optimality-comparison report (self-contained HTML)",
                       description="Run the comparison and write report.html (self-contained, figures "
                                   "embedded), comparison.json, comparison.npz and the figures as PNG. "
                                   "PROBLEM may also be a sweep folder (it holds sweep.json): then write "
                                   "the sweep's page, sweep.html, and its figures.")
    _add_comparison_args(p, "folder for the report files (default: the current folder; for a sweep "
                            "folder, its sub-folder 'report')")
    p.add_argument("--figure-format", choices=("png", "svg", "pdf"), default="png",
                   help="format of the figure files (default: png): svg embeds the SVGs in the page; pdf "
                        "writes the PDFs beside it and the page embeds PNGs of the same figures (browsers "
                        "show no PDF images)")
    p.set_defaults(func=cmd_report, out=None)
    p = sub.add_parser("export", help="write a feedback law as self-contained C code",
                       description="Write the law of a problem as C code (CasADi code generation; its "
                                   "tables, e.g. a Riccati spline, as static data): NAME.c, NAME.h with "
                                   "the call signatures, and README.md.")
    _add_problem_args(p)
    p.add_argument("--law", required=True, metavar="NAME", help="the law to export (see 'ocp-chained list')")
    p.add_argument("--law-set", action="append", metavar="LAW.KEY=VALUE",
                   help="set a law parameter (repeatable), as the problem file's [laws.LAW] table does")
    p.add_argument("--out", default=".", metavar="DIR", help="folder for the C files (default: the current folder)")
    p.set_defaults(func=cmd_export)
    p = sub.add_parser("sweep", help="run a problem over a grid of initial states, parameters or horizons",
                       description="Solve the optimum and run the laws at every point of a grid of problem "
                                   "keys, in chunks on a local process pool or a Dask cluster; write "
                                   "sweep.csv (one row per point), sweep.npz and sweep.json (finished chunks are kept as they arrive). "
                                   "SPEC: a JSON list, linspace(a,b,n), logspace(a,b,n), random(n, seed=S, "
                                   "low=a, high=b) (uniform) or lhs(n, seed=S, low=a, high=b) (Latin "
                                   "hypercube). Exit status 0 when every point ran (per-point statuses are "
                                   "in the table), 2 for bad input before any work.")
    _add_problem_args(p)
    p.add_argument("--over", action="append", required=True, metavar="KEY=SPEC",
                   help="a swept key (repeatable: the product grid): any --set key or a component "
                        "such as boundary.x0[2], e.g. --over 'boundary.x0[0]=linspace(-3,-1,5)'")
    p.add_argument("--zip", action="store_true", help="zip the --over keys (equal lengths) instead of "
                                                      "their product")
    p.add_argument("--laws", metavar="A,B,...",
                   help="comma-separated law names, or 'none' (default: every law that applies to the "
                        "problem)")
    p.add_argument("--no-optimum", action="store_true", help="do not solve the optimum (laws only, no gaps)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the number of cores)")
    p.add_argument("--executor", choices=("local", "dask"), help="a local process pool (default) or Dask")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a Dask scheduler, e.g. tcp://10.0.0.5:8786 (default with --executor dask: a "
                        "LocalCluster of --workers processes)")
    p.add_argument("--out", default=".", metavar="DIR", help="the sweep folder (default: the current folder)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out (the same sweep; a finished one is not rerun)")
    p.add_argument("--keep-trajectories", action="store_true",
                   help="also store every point's optimal and closed-loop t, x, u in sweep.npz")
    p.add_argument("--solver", default="default", metavar="PRESET",
                   help="solver preset of the optimum (default: %(default)s)")
    p.add_argument("--checks", action="store_true",
                   help="certify every optimum (mesh convergence, indirect check; slow: no warm starts)")
    p.add_argument("--chunk-size", type=int, metavar="K",
                   help="points per task (default: a sixteenth of the grid within 1..64; with the optimum "
                        "at least 50 or half the grid: each chunk's first optimum starts cold)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--report", action="store_true",
                   help="then write the sweep's page, sweep.html, into the sub-folder 'report' of --out "
                        "(as 'ocp-chained report DIR' does)")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("diff", help="two comparison or sweep folders side by side",
                       description="Read two comparison folders (comparison.json) or two sweep folders "
                                   "(sweep.json), print per law the cost, gap and status of each and the "
                                   "deltas B - A, and write diff.html (self-contained, both runs' figures "
                                   "overlaid: A solid, B dashed) and diff.json into --out. Exit status 2 "
                                   "when the runs are of different problems (unless --force).")
    p.add_argument("run_a", metavar="RUN_A", help="the first comparison or sweep folder")
    p.add_argument("run_b", metavar="RUN_B", help="the second folder, of the same kind")
    p.add_argument("--out", default=".", metavar="DIR",
                   help="folder for diff.html and diff.json (default: the current folder; never RUN_A or RUN_B)")
    p.add_argument("--force", action="store_true", help="also compare runs of different problems")
    p.set_defaults(func=cmd_diff)
    for name, command in sub.choices.items():  # every subcommand's --help ends with an example
        command.epilog = "example: " + EXAMPLES.get(name, f"ocp-chained {name} --help")
    return parser


EXAMPLES = {
    "list": "ocp-chained list --laws",
    "show": "ocp-chained show car_tracking --set horizon.tf=30 --format toml > my_car.toml",
    "solve": "ocp-chained solve hypersensitive --solver accurate --out runs/hyper",
    "compare": "ocp-chained compare ppr_tracking --law-set backstepping.k1=9 --out runs/ppr",
    "report": "ocp-chained report car_tracking --laws sfso,sfno --out report/",
    "export": "ocp-chained export car_tracking --law sfno --out sfno_c/",
    "diff": "ocp-chained diff runs/car_a runs/car_b --out runs/car_diff",
    "sweep": "ocp-chained sweep car_tracking --over 'boundary.x0[0]=linspace(-3,-1,5)' "
             "--over 'boundary.x0[2]=linspace(2,4,5)' --laws sfso,sfno --out sweeps/car",
}
"""One example line per subcommand, shown at the end of its --help."""


def main(argv=None):
    """Entry point of the ``ocp-chained`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_USAGE
        # user modules (code execution) only with --allow-module; warnings as one line each
        with allowing_modules(getattr(args, "allow_module", False)), warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            return args.func(args)
    except BrokenPipeError:  # e.g. `ocp-chained show X | head`: stop quietly, like other tools
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except (UsageError, ValueError, OSError) as exc:
        print(f"ocp-chained: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("ocp-chained: interrupted", file=sys.stderr)
        return 130


def run(argv=None):
    """The ``ocp-chained`` console script: :func:`main`, then end the process at once.

    When :func:`main` returns, everything of the run is written and closed (result folders,
    process pools, Dask clients and clusters); what remains is the interpreter freeing the
    CasADi and NumPy objects one by one (about 0.1 s after a report), which ``os._exit``
    skips. In-process callers (tests, notebooks) call :func:`main`, which returns the code.
    """
    code = main(argv)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:
        code = code or 128 + signal.SIGPIPE
    os._exit(code)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings (e.g. a plugin that failed to load) as one line on stderr."""
    print(f"ocp-chained: warning: {_one_line(message)}", file=sys.stderr)


def _one_line(exc):
    text = str(exc) if str(exc) else type(exc).__name__
    return " ".join(text.split())


if __name__ == "__main__":  # pragma: no cover
    run()
