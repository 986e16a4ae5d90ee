"""Sweeps: one problem over a grid of initial states, parameters or horizons.

:func:`sweep` validates the whole grid first (every point's problem, the laws, the folder,
the executor), then runs the points in chunks on a local process pool or a Dask cluster
(:mod:`~ocp_chained.sweep.executors`), each worker building the NLP and the laws once per
distinct problem and warm-starting each optimum from the chunk's previous point
(:mod:`~ocp_chained.sweep.runner`); finished chunks are written as they arrive and the
folder is assembled at the end (:mod:`~ocp_chained.sweep.store`). The folder format
(``sweep.json``, ``sweep.csv``, ``sweep.npz``) is in docs/design.md ("Sweep folders").
"""
from __future__ import annotations

import csv
import datetime
import json
import math
import platform
import tempfile
import time
import uuid
import warnings
from pathlib import Path

import numpy as np

from .runner import OPTIMAL_FIELDS, law_fields, run_chunk
from .spec import MAX_POINTS, make_grid, parse_key, point_overrides
from .store import SWEEP_CSV, SWEEP_JSON, SWEEP_NPZ, SweepFolder

__all__ = ["sweep", "Sweep", "MAX_POINTS", "OPTIMUM_CHUNK", "chunk_size_for"]

LAW_POINTS = 2001
"""Points of each law's output grid, as ``compare``'s default (its metrics equal compare's)."""

_DESCRIPTIONS = {
    "point": "index of the point in the grid (row-major for a product, last key fastest)",
    "optimal.status": "optimum status: optimal / mesh_unresolved / check_failed / an Ipopt status / error",
    "optimal.cost": "J*, the optimal cost (problem units)",
    "optimal.iterations": "iterations of the reported solve: Ipopt's, or the Newton continuation's steps",
    "optimal.method": "what solved the NLP: ipopt, or newton (continuation from the optimum of point "
                      "optimal.warm_start, second-order condition checked)",
    "optimal.warm_start": "point the solve was started from (-1: cold start)",
    "optimal.mesh_error": "mesh error estimate (relative state error between collocation points)",
    "optimal.hamiltonian_spread": "PMP certificate: spread of the Hamiltonian along the solution",
    "optimal.stationarity_max": "PMP certificate: max |dH/du|",
    "optimal.costate_residual_max": "PMP certificate: max |lam' + dH/dx|",
    "optimal.solve_time_s": "wall time of the reported solve (Ipopt's or the Newton continuation's), s "
                            "(timing: not reproducible)",
    "status": "closed-loop status: ok / diverged / singular / failed / not applicable / error",
    "status_time": "time of divergence or singularity (empty otherwise), problem time units",
    "cost": "the law's cost J (problem units)",
    "gap": "J / J* - 1 (empty without the optimum)",
    "residue_l2": "integral of |E(t)|^2 dt, the generic optimality residue (empty where it is not meaningful: "
                  "the nominal linearisation is not controllable, ocp_chained.compare.residue_note)",
    "residue_max": "max_t |E(t)|^2 (empty where the residue is not meaningful)",
    "final_error": "|x(tf) - target|",
    "rate": "fitted exponential convergence rate of |x| on the second half, 1/time",
    "peak_input": "max_t |u(t)|, the Euclidean norm of the input vector",
    "error": "why a part of the point could not be computed (empty when everything ran)",
}


_SAMPLED_DESCRIPTIONS = {
    "optimal.cost": "J*, the optimal cost on the segment [t0, simulation.optimum_until] (problem units)",
    "optimal.status": "status of the optimum on the segment [t0, simulation.optimum_until]: optimal / "
                      "mesh_unresolved / check_failed / an Ipopt status / error",
    "optimal.warm_start": "-1: each sampled-data point's optimum starts cold",
    "status": "sampled-data loop status: ok / diverged / error",
    "status_time": "time of divergence (empty otherwise), problem time units",
    "cost": "the law's cost J over the whole horizon (empty when it diverged)",
    "segment_cost": "the law's cost on the segment [t0, simulation.optimum_until] (empty when it diverged before)",
    "gap": "segment_cost / J* - 1, J* the optimum on the segment (empty without the optimum)",
    "final_error": "|x(tf) - target| of the error state at the end of the run",
    "peak_input": "max over every sample step and every input j of |u_j| (the peak_u of compare's sampled table; not the Euclidean norm)",
    "chattering": "total variation of u per second, all inputs summed",
    "tracking_error_max": "largest residual |y - y_r| over the level segments of the output reference "
                          "(or max |e| in the sine's tracking window; empty without an output reference)",
}
"""What the columns mean for a sampled-data problem (``[simulation] integrator = "fixed"``), as
``ocp-chained compare`` measures it there (:mod:`ocp_chained.compare_sampled`)."""


OPTIMUM_CHUNK = 50
"""Default least points per chunk of an optimum sweep (or half the grid, if less): a chunk's
first optimum starts cold (about 5 times the cost of a Newton-continued one on
``car_tracking``), the others from their nearest finished neighbour in the chunk."""


def chunk_size_for(n_points, optimum=False):
    """The default chunk size: a function of the number of points (and of whether the optimum
    is solved) only, never of the workers, so that the warm-start neighbours, and hence the
    rows, do not depend on the executor: ``ceil(n / 16)`` within ``[1, 64]``; for an optimum
    sweep at least :data:`OPTIMUM_CHUNK` or half the grid, whichever is less (two chunks at
    least, for two workers)."""
    size = max(1, min(64, math.ceil(n_points / 16)))
    return max(size, min(OPTIMUM_CHUNK, math.ceil(n_points / 2))) if optimum else size


def sweep(problem, over, *, laws=None, optimum=True, executor=None, workers=None, combine="product",
          out=None, resume=False, keep_trajectories=False, progress=None, solver="default",
          checks=False, scheduler=None, chunk_size=None, **unknown):
    """Run ``problem`` over a grid of key values: the optimum and each law at every point.

    Parameters
    ----------
    problem : Problem, str or path-like
        The problem (a built-in name or a file is loaded with :func:`~ocp_chained.load_problem`).
    over : dict
        Swept key -> values: a list, or a SPEC string (``linspace(a,b,n)``, ``logspace(a,b,n)``,
        ``random(n, seed=S, low=a, high=b)``, ``lhs(n, seed=S, low=a, high=b)``, a JSON list;
        its grammar: sweep/spec.py). A key is any dotted key ``--set`` accepts, or one
        component such as ``"boundary.x0[2]"``.
    laws : list of str, optional
        Laws to run at every point (default: every law that applies; ``[]``: none).
    optimum : bool, default True
        Solve the optimum at every point (the laws' gaps need it).
    executor : {"local", "dask"}, optional
        A local process pool (default) or Dask (``scheduler``, or a new LocalCluster).
    workers : int, optional
        Worker processes of the pool or LocalCluster (default: the number of cores).
    combine : {"product", "zip"}, default "product"
        The product grid of the keys (row-major, last key fastest) or their zip.
    out : path-like, optional
        The sweep folder (default: a new temporary folder, ``Sweep.path``).
    resume : bool, default False
        Continue the sweep the folder holds (the same sweep: else ``ValueError`` saying
        what differs); a finished sweep is not recomputed.
    keep_trajectories : bool, default False
        Also store every point's optimal and closed-loop ``t``, ``x``, ``u`` in ``sweep.npz``.
    progress : {None, "auto", "bar", "lines"} or callable, optional
        Progress on stderr (``"auto"``: a bar on a terminal, lines otherwise), or a
        callable ``progress(done, total)``; default none.
    solver : str, default "default"
        Solver preset of the optimum.
    checks : bool, default False
        Certify each optimum with the mesh-convergence and indirect checks (slow: each
        point is then a cold :func:`~ocp_chained.solve_optimal`).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); implies ``executor="dask"``.
    chunk_size : int, optional
        Points per task (default :func:`chunk_size_for`); warm starts run within a chunk.

    Returns
    -------
    Sweep

    Raises
    ------
    TypeError
        An unknown keyword argument (named, with the accepted ones), or an argument of the
        wrong type (named).
    ValueError
        Before any work, naming the field: an unknown or invalid key, a SPEC that does not
        parse, an empty or too large grid, a point whose problem is invalid (key and
        value), an unknown law, an unusable folder, an unreachable scheduler.
    """
    if unknown:
        raise TypeError(f"sweep() got unknown keyword argument(s) {', '.join(sorted(unknown))}; it takes "
                        "laws, optimum, executor, workers, combine, out, resume, keep_trajectories, "
                        "progress, solver, checks, scheduler, chunk_size")
    from ..arguments import as_bool, as_choice, as_int, as_names, as_path, as_str
    from ..laws import applicable_laws, check_problem_laws, law_factory
    from ..presets import load_preset
    from ..problem import as_problem
    from ..workers import start as start_workers_server
    from .executors import check_scheduler_address, make_executor
    from .progress import Progress, check_mode

    laws = as_names(laws, "laws")
    for flag, value in (("optimum", optimum), ("resume", resume), ("keep_trajectories", keep_trajectories),
                        ("checks", checks)):
        as_bool(value, flag)
    if executor is not None:
        as_choice(executor, "executor", ("local", "dask"))
    if workers is not None:
        as_int(workers, "workers", lo=1)
    if chunk_size is not None:
        chunk_size = as_int(chunk_size, "--chunk-size", lo=1)
    as_path(out, "out", optional=True)
    check_mode(progress)
    as_str(scheduler, "scheduler", optional=True, what="a Dask scheduler address")
    if scheduler:
        check_scheduler_address(scheduler)
    else:  # the local pool's and a LocalCluster's workers fork from it: it imports meanwhile
        start_workers_server()

    problem = as_problem(problem, loadable=True)
    sampled = problem.sampled_data
    if sampled and optimum:
        from ..compare_sampled import segment_problem
        segment_problem(problem)  # "simulation.optimum_until: needed ..."
    names = list(applicable_laws(problem) if laws is None else laws)
    for name in names:
        law_factory(name)  # "--laws: unknown law ..."
    if len(set(names)) != len(names):
        raise ValueError(f"--laws: a law is given twice in {names}")
    check_problem_laws(problem)
    if not optimum and not names:
        raise ValueError("--laws: nothing to compute (no laws, and the optimum is off)")
    load_preset(solver)
    grid = make_grid(over, combine)
    n = grid.size
    size = chunk_size_for(n, optimum) if chunk_size is None else chunk_size
    columns = (["point"] + grid.columns
               + ([f"optimal.{f}" for f in OPTIMAL_FIELDS] if optimum else [])
               + [f"{name}.{f}" for name in names for f in law_fields(sampled)]
               + ["error"])
    meta = {"kind": "ocp-chained sweep", "format": 1, "problem": problem.name,
            "problem_file": _problem_file(problem),
            "problem_data": json.loads(problem.to_json()),
            "over": [{"key": a.key, "spec": a.spec, "values": a.values} for a in grid.axes],
            "combine": combine, "laws": names, "optimum": bool(optimum),
            "solver": solver if isinstance(solver, str) else str(solver), "checks": bool(checks),
            "n_points": n, "points_done": 0, "complete": False,
            "columns": {c: _describe(c, sampled) for c in columns}, "versions": _versions(),
            "run_id": uuid.uuid4().hex, "started": datetime.datetime.now(datetime.timezone.utc).isoformat(),
            "elapsed_s": 0.0, "executor": None, "workers": None, "chunk_size": size,
            "law_points": LAW_POINTS, "keep_trajectories": bool(keep_trajectories)}
    out = Path(tempfile.mkdtemp(prefix="ocp-sweep-")) if out is None else Path(out)
    start = time.perf_counter()
    folder = SweepFolder(out, meta, resume, expected_bytes=_expected_bytes(n, len(columns), problem, names,
                                                                          optimum, keep_trajectories, solver))
    if folder.recomputed:
        warnings.warn(f"--resume: {len(folder.recomputed)} damaged chunk file(s) removed "
                      f"({', '.join(folder.recomputed[:3])}{', ...' if len(folder.recomputed) > 3 else ''}): "
                      "those chunks are computed again")
    if folder.finished:
        folder.close()
        return Sweep(out, folder.meta, computed=0, elapsed=time.perf_counter() - start)
    run = None
    try:
        x0s = np.full((n, problem.nx), np.nan)
        groups = {}  # each distinct problem built once for both passes
        firsts = {}
        _validate(problem, grid, x0s, groups, firsts)  # the quick errors first
        _validate_laws(grid, groups, firsts, names, explicit=laws is not None)
        run = make_executor(executor, workers, scheduler)
        _validate(problem, grid, x0s, groups)
        meta.update(executor=run.name, workers=run.workers)
        done = folder.done()
        folder.start()
        chunks = [k for k in range(math.ceil(n / size)) if k not in done]
        finished = n - sum(min(size, n - k * size) for k in chunks)
        bar = Progress(n, finished, progress)
        settings = task_settings(problem, names, optimum, meta["solver"], checks, keep_trajectories)
        tasks = (_task(settings, grid, k, size, x0s, problem) for k in chunks)
        computed = 0
        try:
            for result in run.run(run_chunk, tasks):
                for row in result["rows"]:
                    row.update(zip(grid.columns, grid.row_values(row["point"])))
                if folder.write_part(result, columns):
                    computed += len(result["rows"])
                    bar.update(len(result["rows"]))
        finally:
            bar.close()
        meta.update(points_done=n, complete=True, elapsed_s=time.perf_counter() - start,
                    worker_restarts=getattr(run, "restarts", None))
        folder.finish(columns, meta)
    except BaseException:
        folder.close()
        raise
    finally:
        if run is not None:
            run.close()
    return Sweep(out, meta, computed=computed, elapsed=time.perf_counter() - start)


def _expected_bytes(n, n_columns, problem, laws, optimum, keep_trajectories, solver):
    """About the size of a sweep's files: 40 bytes a cell (CSV text, NPZ, the parts), and with
    ``keep_trajectories`` each point's t, x, u (8 bytes a number, the parts and the final NPZ:
    twice) of the optimum (its mesh: N (degree + 1) + 1 times) and of every law
    (:data:`LAW_POINTS` times)."""
    size = n * n_columns * 40
    if keep_trajectories:
        from ..presets import resolve_settings

        width = 1 + problem.nx + problem.nu
        settings = resolve_settings(problem, solver)
        times = (len(laws) * LAW_POINTS
                 + ((settings.N if problem.grid is None else problem.grid.size - 1) * (settings.degree + 1) + 1
                    if optimum else 0))
        size += 2 * 8 * n * times * width
    return size


def _problem_file(problem):
    """The problem's file where it is not a built-in one (what a command must name), else None."""
    from ..resources import builtin_names, builtin_path
    if problem.source is None:
        return None
    if problem.name in builtin_names("problems") and Path(problem.source) == builtin_path("problems", problem.name):
        return None
    return str(Path(problem.source).resolve())


def task_settings(problem, laws, optimum, solver, checks, keep_trajectories):
    """What every task of a sweep carries besides its points (:func:`~ocp_chained.sweep.runner.run_chunk`)."""
    from ..plugins import modules_allowed
    return {"problem": {"data": problem.source_data, "name": problem.name, "source": problem.source},
            "laws": list(laws), "optimum": bool(optimum), "solver": solver, "checks": bool(checks),
            "n_points": LAW_POINTS, "keep_trajectories": bool(keep_trajectories),
            "allow_modules": modules_allowed(),  # a model named by module path: the workers too
            "sampled": problem.sampled_data}


def _task(settings, grid, chunk, size, x0s, problem):
    points = []
    for i in range(chunk * size, min((chunk + 1) * size, grid.size)):
        structural, initial = point_overrides(grid, i, problem.source_data)
        points.append({"point": i, "structural": structural, "initial": initial, "x0": x0s[i].tolist(),
                       "coordinates": grid.coordinates(i)})
    return {**settings, "chunk": chunk, "points": points}


def _validate(problem, grid, x0s, groups, firsts=None):
    """Validate every point's problem before any work, filling its initial state into the
    rows of ``x0s`` that are still NaN; with ``firsts`` (a dict, filled: structural overrides
    as JSON -> the point) only the first point of each distinct problem (initial state
    aside), which finds most bad values at once. ``groups`` (structural overrides as JSON ->
    problem, or None) is filled and reused.

    Raises
    ------
    ValueError
        ``"--over KEY=VALUE: ..."`` naming the swept key (and value) the problem rejects.
    """
    from ..problem import ProblemError
    for i in range(grid.size):
        if not np.isnan(x0s[i, 0]):
            continue
        try:
            structural, initial = point_overrides(grid, i, problem.source_data)
            key = json.dumps(structural, sort_keys=True)
            if firsts is not None:
                if key in firsts:
                    continue
                firsts[key] = i
            if key not in groups:  # each distinct problem validated in full once ...
                try:
                    groups[key] = problem.with_overrides(structural) if structural else problem
                except ProblemError:  # (it may need the point's initial state: validated whole below)
                    groups[key] = None
            if groups[key] is None:
                x0s[i] = problem.with_overrides({**structural, **initial}).x0
            else:  # ... and each point's initial state alone (Problem.with_initial: the same checks)
                x0s[i] = (groups[key].with_initial(initial) if initial else groups[key]).x0
        except ProblemError as exc:
            values = grid.values(i)
            culprit = [(a, v) for a, v in values if exc.field.startswith(parse_key(a.key)[0])] or values
            named = ", ".join(f"{a.key}={json.dumps(v)}" for a, v in culprit)
            raise ValueError(f"--over {named} (point {i}): {exc}") from None


def _validate_laws(grid, groups, firsts, names, explicit):
    """Check the laws at each distinct problem of the grid (``groups``, at their first points
    ``firsts``: :func:`_validate`) before any work: the ``[laws.NAME]`` tables (unknown keys,
    kinds, non-finite values), that every law named explicitly applies, and, where the
    problem gives a law parameters (its file or a swept ``laws.*`` key), that the law builds
    with them (the factories check the ranges).

    Raises
    ------
    ValueError
        ``"--over KEY=VALUE (point i): ..."`` for a swept law key, ``"--laws: ..."`` for a
        law that does not apply, ``"laws.NAME.KEY: ..."`` for the problem's own table.
    """
    from ..laws import applicable_laws, check_problem_laws, make_problem_law

    for key, i in firsts.items():
        group = groups.get(key)
        if group is None:  # (its problem needs the point's initial state: the workers report it)
            continue
        swept = [(a, v) for a, v in grid.values(i) if a.key.startswith("laws.")]
        try:
            check_problem_laws(group)
            if explicit:
                here = set(applicable_laws(group))
                missing = [n for n in names if n not in here]
                if missing:
                    raise ValueError(f"--laws: {missing[0]!r} does not apply to problem {group.name!r}; "
                                     f"the laws that apply: {sorted(here)}")
            for name in names:
                if name in group.law_params and (swept or i == 0):
                    make_problem_law(name, group)
        except ValueError as exc:
            if not swept:
                raise
            named = ", ".join(f"{a.key}={json.dumps(v)}" for a, v in swept)
            raise ValueError(f"--over {named} (point {i}): {exc}") from None


def _describe(column, sampled=False):
    described = {**_DESCRIPTIONS, **_SAMPLED_DESCRIPTIONS} if sampled else _DESCRIPTIONS
    if column in described:
        return described[column]
    head, _, field = column.rpartition(".")
    if field in described and field not in ("point", "error") and column.count(".") == 1 \
            and not column.startswith(("boundary.", "model.", "horizon.", "simulation.")):
        return f"law {head}: {described[field]}"
    return "swept value of this key (problem units)"


def _versions():
    import casadi

    from .. import __version__
    return {"ocp_chained": __version__, "casadi": casadi.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


class Sweep:
    """A finished sweep folder.

    Attributes
    ----------
    path : Path
        The folder (``sweep.json``, ``sweep.csv``, ``sweep.npz``, ``manifest.json``).
    meta : dict
        ``sweep.json``.
    computed : int
        Points computed by this call (0 for a finished sweep given ``resume``).
    elapsed : float
        Seconds of this call.
    """

    def __init__(self, path, meta, computed, elapsed):
        self.path, self.meta, self.computed, self.elapsed = Path(path), meta, int(computed), float(elapsed)

    @classmethod
    def read(cls, path):
        """The sweep in folder ``path``."""
        meta = json.loads((Path(path) / SWEEP_JSON).read_text(encoding="utf-8"))
        return cls(path, meta, 0, 0.0)

    @property
    def n_points(self):
        return int(self.meta["n_points"])

    def arrays(self, columns=None):
        """``sweep.npz`` as a dict of arrays (column name -> array): every array, or those of
        ``columns`` that it holds."""
        with np.load(self.path / SWEEP_NPZ) as data:
            return {k: data[k] for k in (data.files if columns is None else columns) if k in data.files}

    def rows(self):
        """The rows of ``sweep.csv`` as dicts of strings, in point order (read lazily)."""
        with open(self.path / SWEEP_CSV, newline="", encoding="utf-8") as fh:
            yield from csv.DictReader(fh)

    def summary_lines(self):
        """A short summary: points, optimum statuses, per law the status counts and gaps."""
        from ..notebook import status_counts
        m = self.meta
        wanted = ["optimal.status"] + [f"{law}.{f}" for law in m["laws"] for f in ("status", "gap")]
        a = self.arrays(wanted)  # (not the trajectories a sweep may keep)
        lines = [f"{m['problem']}: sweep of {m['n_points']} points over "
                 + ", ".join(o["key"] for o in m["over"])
                 + f" ({m['combine']}); {self.computed} computed now in {self.elapsed:.1f} s"]
        if m["optimum"]:
            lines.append("  optimum: " + status_counts(a["optimal.status"]))
        for name in m["laws"]:
            gap = a.get(f"{name}.gap", np.zeros(0))
            gap = gap[np.isfinite(gap)]
            text = f"  {name}: " + status_counts(a[f"{name}.status"])
            if gap.size:
                text += f"; gap median {100 * np.median(gap):+.3f}%, max {100 * gap.max():+.3f}%"
            lines.append(text)
        if m.get("worker_restarts"):
            lines.append(f"  a worker process died {m['worker_restarts']} time(s): the chunks it had were run "
                         "again on a new pool (each row once)")
        lines.append("  wrote " + ", ".join(str(self.path / f) for f in (SWEEP_CSV, SWEEP_NPZ, SWEEP_JSON)))
        return lines

    def to_frame(self):
        """The table as a pandas DataFrame (``pip install "ocp_chained[pandas]"``): one row per
        grid point, the columns of ``sweep.csv``, ``attrs["units"]`` and ``attrs["descriptions"]``
        (:func:`ocp_chained.notebook.sweep_frame`).

        Raises
        ------
        ImportError
            Without pandas, naming the extra.
        ValueError
            When the sweep has not finished (no table yet).
        """
        from ..notebook import sweep_frame
        return sweep_frame(self)

    def _repr_html_(self):
        from ..notebook import sweep_html
        return sweep_html(self)

    def plot(self, key):
        """One figure of the sweep's page (``ocp-chained report SWEEP_DIR``) as a
        ``matplotlib.figure.Figure`` (no pyplot state), drawn from the folder's files only.

        Parameters
        ----------
        key : str
            A figure of the page: ``"sweep_line"``, ``"sweep_optimum"`` (one swept key),
            ``"sweep_map_LAW"`` (two), ``"sweep_pairs_LAW"`` (three or more),
            ``"sweep_histogram"``.

        Raises
        ------
        ValueError
            ``"key: ..."`` for a key that is not a figure of this sweep (listing those that are).
        """
        from ..report.sweep import read_sweep, sweep_figure_specs
        specs = {spec[0]: spec[4] for spec in sweep_figure_specs(read_sweep(self.path))}
        if key not in specs:
            raise ValueError(f"key: {key!r} is not a figure of this sweep; expected one of {list(specs)}")
        return specs[key](lambda fig: fig)

