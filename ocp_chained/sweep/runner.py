"""The work of one chunk of sweep points, run in a worker process (local pool or Dask).

Per point it does what ``ocp-chained compare`` and ``solve`` do for that point's problem,
with the same functions (``solve_riccati``, ``make_problem_law``, ``undefined_law``,
``Simulator.run``, ``analysis.Residue``, ``law_metrics``, ``run_status``,
``Collocation.solve``), so its numbers equal theirs; what it saves is building:

- **Groups.** Points whose swept keys differ only in the initial state (``boundary.x0``,
  its components, ``model_x0``, ``physical_x0``) share one *group* problem; the point's
  problem is the group problem with its ``x0`` replaced by the validated point problem's
  (the parent validated every point: each distinct problem in full, each initial state by
  ``Problem.with_initial``, the same checks; consumers read the initial state only through
  ``Problem.x0``). Keys that change the model or horizon make one group per
  distinct value.
- **The one process-local cache** (:data:`_GROUPS`, keyed by a SHA-256 of the group
  problem's data and the sweep settings, at most :data:`MAX_GROUPS` entries): per group
  the Riccati solution, the collocation NLP (``x0`` is an NLP parameter) and each law with
  its Simulator and residue Function. A cached object is one that a fresh build would make
  identically, so the cache cannot change a result: a law is reused across initial states
  only after the builds for two different ``x0`` serialise to the same CasADi Functions
  and observer start (laws whose observer or gains use ``x0``, e.g. the LTV observer of
  ``ofso``, are rebuilt per point).
- **Warm starts.** Within a chunk, each optimum starts from the nearest converged optimum
  of the chunk whose NLP has the same layout (the same group, or another value of a swept
  parameter or horizon on the same mesh; nearest in the grid coordinates,
  :meth:`Grid.coordinates <ocp_chained.sweep.spec.Grid.coordinates>`): by Newton
  continuation on the KKT equations (:mod:`ocp_chained.optimal.continuation`) where the
  NLP has only equality constraints and no bounds, else, or when that does not converge,
  by Ipopt warm-started there (primal-dual); one that does not converge is retried cold.
  Chunks are fixed by point index and run in point order, so the start, and the result,
  does not depend on which worker runs what. With ``checks`` or a preset that refines the mesh, each point is a plain
  :func:`~ocp_chained.solve_optimal` (cold).
- **Sampled-data problems** (``[simulation] integrator = "fixed"``): each point is what
  ``compare`` does there (:mod:`~ocp_chained.compare_sampled`, without its sample-time
  study): the optimum of the point's segment problem (cold), each law by the fixed-step
  simulator, the fields :data:`SAMPLED_LAW_FIELDS`.
- **No batched simulation.** A CasADi ``map`` of the closed-loop integrator over many
  initial states costs the same per state as one call (CVODES does the same steps: 3 ms
  a point of ``car_tracking``/``sfso``), so each point is one ``Simulator.run`` on the
  cached simulator.
"""
from __future__ import annotations

import copy
import functools
import hashlib
import json
import threading
import time
from collections import OrderedDict
from types import SimpleNamespace

import numpy as np

__all__ = ["run_chunk", "prime", "watch_parent", "group_key", "law_fields", "LAW_FIELDS",
           "SAMPLED_LAW_FIELDS", "OPTIMAL_FIELDS", "MAX_GROUPS"]

MAX_GROUPS = 8
"""Groups (distinct problems) a worker keeps built; the least recently used is dropped."""

OPTIMAL_FIELDS = ("status", "cost", "iterations", "method", "warm_start", "mesh_error", "hamiltonian_spread",
                  "stationarity_max", "costate_residual_max", "solve_time_s")
LAW_FIELDS = ("status", "status_time", "cost", "gap", "residue_l2", "residue_max", "final_error",
              "rate", "peak_input")
SAMPLED_LAW_FIELDS = ("status", "status_time", "cost", "segment_cost", "gap", "final_error", "peak_input",
                      "chattering", "tracking_error_max")
"""A sampled-data law's fields (``[simulation] integrator = "fixed"``), as ``compare`` measures it
(:func:`~ocp_chained.compare_sampled.sampled_metrics`): no residue or rate there."""


def law_fields(sampled):
    """A law's fields on a sampled-data problem (:data:`SAMPLED_LAW_FIELDS`) or another one
    (:data:`LAW_FIELDS`)."""
    return SAMPLED_LAW_FIELDS if sampled else LAW_FIELDS


_GROUPS = OrderedDict()
_LOCK = threading.Lock()


def group_key(problem_data, structural, settings):
    """SHA-256 naming a group: the base problem data, its structural overrides, the settings."""
    text = json.dumps([problem_data, structural, settings], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class _LawSlot:
    """One law of a group: built once and reused while it does not depend on ``x0``."""

    def __init__(self, name):
        self.name, self.shared, self.first = name, None, None  # shared: None = not known yet

    def get(self, group, problem):
        if self.shared is False:  # (known to depend on x0: no fingerprint needed)
            return _BuiltLaw(self.name, problem, group, fingerprint=False)
        if self.first is None:
            self.first = _BuiltLaw(self.name, problem, group)
            return self.first
        if self.shared or np.array_equal(self.first.x0, problem.x0):
            return self.first
        other = _BuiltLaw(self.name, problem, group)
        self.shared = other.fingerprint == self.first.fingerprint
        return self.first if self.shared else other


class _BuiltLaw:
    """A law with its simulator (a :class:`~ocp_chained.sampled.SampledSimulator` on a
    sampled-data problem) and residue Function, for one problem."""

    def __init__(self, name, problem, group, fingerprint=True):
        from ..laws import HybridLaw, make_problem_law, shared_arguments
        self.x0 = problem.x0.copy()
        if group.sampled:  # as compare_sampled builds it (no Riccati solution handed over)
            from ..sampled import SampledSimulator
            self.law = make_problem_law(name, problem)
            self.simulator = SampledSimulator(problem, self.law)
        else:
            from ..simulate import Simulator
            self.law = make_problem_law(name, problem, **shared_arguments(name, group.riccati, None))
            self.simulator = Simulator(problem, self.law)
        self.hybrid = isinstance(self.law, HybridLaw)
        self._residue = None
        # before any evaluation (it changes a serialisation)
        self.fingerprint = self._fingerprint() if fingerprint else None

    def _fingerprint(self):
        """SHA-256 of the law's serialised Functions, observer start and parameters."""
        law = self.law
        fns = [law.fn, law.singular] + ([] if law.observer is None else [law.observer.f, law.observer.estimate])
        modes = getattr(law, "modes", None) or {}
        fns += [modes[m] for m in sorted(modes, key=str)]
        h = hashlib.sha256(repr(law.params).encode())
        for f in fns:
            h.update(b"-" if f is None else f.serialize().encode())
        if law.observer is not None:
            h.update(np.asarray(law.observer.x0, float).tobytes())
        return h.hexdigest()

    def residue(self, problem, traj, riccati):
        """:func:`ocp_chained.analysis.residue`, its Functions built once for every point."""
        if self._residue is None:
            from ..analysis import Residue
            self._residue = Residue(problem, self.law)
        return self._residue(traj, riccati)


class _Group:
    """The built objects of one group problem (see the module docstring)."""

    def __init__(self, problem, task):
        self.problem = problem
        self.solver = task["solver"]
        self.sampled = problem.sampled_data
        self.laws = {name: _LawSlot(name) for name in task["laws"]}
        self._riccati = self._collocation = None
        self._newton = self._newton_chunk = None  # (False: the NLP does not qualify)
        self._targets = {}

    def target(self, t):
        """``problem.state_target(t)``, once per output grid (it does not depend on x0)."""
        key = t.tobytes()
        if key not in self._targets:
            if len(self._targets) >= 4:
                self._targets.pop(next(iter(self._targets)))
            self._targets[key] = self.problem.state_target(t)
        return self._targets[key]

    @property
    def riccati(self):
        if self._riccati is None:
            from ..riccati import problem_riccati
            self._riccati = problem_riccati(self.problem)
        return self._riccati

    @functools.cached_property
    def residue_meaningful(self):
        """Whether the optimality residue means anything on the group problem
        (:func:`~ocp_chained.compare.residue_note`): else its columns are left empty."""
        from ..compare import residue_note
        return residue_note(self.problem) is None

    @functools.cached_property
    def optimum_problem(self):
        """The problem the optimum solves: the group problem, or for a sampled-data problem
        its segment ``[t0, simulation.optimum_until]`` (as ``compare`` solves it)."""
        if not self.sampled:
            return self.problem
        from ..compare_sampled import segment_problem
        return segment_problem(self.problem)

    @functools.cached_property
    def settings(self):
        from ..presets import resolve_settings
        return resolve_settings(self.optimum_problem, self.solver)

    def newton(self, chunk):
        """The group's :class:`~ocp_chained.optimal.continuation.NewtonContinuation`, reset for
        a new ``chunk`` (a token), or None where its NLP does not qualify."""
        if self._newton is None:
            from ..optimal.continuation import NewtonContinuation, continuation_unavailable
            coll = self.collocation
            self._newton = False if continuation_unavailable(coll) else NewtonContinuation(coll)
        if self._newton and self._newton_chunk is not chunk:
            self._newton.reset()
            self._newton_chunk = chunk
        return self._newton or None

    @property
    def collocation(self):
        if self._collocation is None:
            from ..optimal import Collocation
            from ..optimal.collocation import check_memory
            p, settings = self.optimum_problem, self.settings
            check_memory(p, settings.degree, p.grid.size - 1 if p.grid is not None else settings.N)
            self._collocation = Collocation(p, settings)
        return self._collocation

    def fast_optimum(self, checks):
        """Whether the cached NLP gives :func:`solve_optimal`'s answer (no refinement, no checks)."""
        return not checks and not self.settings.refine


def _group(task, point):
    from ..plugins import allowing_modules
    from ..problem import Problem, apply_overrides
    key = group_key(task["problem"]["data"], point["structural"],
                    [task["solver"], task["laws"], task["checks"]])
    if key in _GROUPS:
        _GROUPS.move_to_end(key)
        return _GROUPS[key]
    spec = task["problem"]
    data = apply_overrides(spec["data"], {**point["structural"], **point["initial"]})
    with allowing_modules(task["allow_modules"]):  # as the parent allowed it
        problem = Problem(data, name=spec["name"], source=spec["source"])
    group = _Group(problem, task)
    _GROUPS[key] = group
    while len(_GROUPS) > MAX_GROUPS:
        _GROUPS.popitem(last=False)
    return group


def _at_x0(problem, x0):
    """The point's problem: ``problem`` with its (validated) initial state ``x0``."""
    point = copy.copy(problem)
    point.x0 = np.asarray(x0, dtype=float)
    return point


def watch_parent(sweep_pid):
    """Pool initializer: end this worker when the sweep process ``sweep_pid`` is gone (a killed
    sweep must not leave workers behind; ``--resume`` starts new ones): when its own parent
    changes (the sweep process, or the forkserver that forked it, which ends with the sweep
    process) or ``sweep_pid`` no longer exists."""
    import os
    parent = os.getppid()

    def alive():
        if os.getppid() != parent:
            return False
        try:
            os.kill(sweep_pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # (exists, another user's: not ours, but not gone)
            pass
        return True

    def watch():
        while alive():
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="sweep-parent-watch").start()


def prime(_=None):
    """Import :data:`~ocp_chained.workers.WORKER_MODULES` (a worker does it while the parent
    validates, unless its forkserver has)."""
    import importlib

    from ..workers import WORKER_MODULES
    for name in WORKER_MODULES:
        importlib.import_module(name)
    return True


def run_chunk(task):
    """Run one chunk of points.

    Parameters
    ----------
    task : dict
        Built by :func:`ocp_chained.sweep.sweep._task`: ``chunk`` (index), ``points``
        (each with ``point``, ``structural`` and ``initial`` overrides, validated ``x0``),
        ``problem`` (``data``, ``name``, ``source``), ``laws``, ``optimum``, ``solver``,
        ``checks``, ``n_points``, ``keep_trajectories``, ``allow_modules`` (whether the
        problem may name a user module: as the parent process allowed it), ``sampled``
        (a sampled-data problem: :data:`SAMPLED_LAW_FIELDS`).

    Returns
    -------
    dict
        ``chunk``; ``rows``: per point a dict of ``sweep.csv`` columns (the swept values
        excepted); ``trajectories``: name -> array (``p<point>.<part>_<t|x|u>``), empty
        unless asked.
    """
    with _LOCK:  # the cache and CasADi's solvers are not shared between threads of a worker
        return _run_chunk(task)


def _run_chunk(task):
    rows, arrays = [], {}
    chunk = object()  # this run of the chunk (the Newton continuations start afresh)
    finished = []  # (coordinates, point, NLP layout, nlp vectors) of the chunk's converged optima
    for point in task["points"]:
        row = {"point": point["point"], "error": ""}
        try:
            group = _group(task, point)
            problem = _at_x0(group.problem, point["x0"])
        except Exception as exc:  # noqa: BLE001 - one point's failure is its row's status
            _fail(row, task, _why(exc))
            rows.append(row)
            continue
        cost = None
        if task["optimum"]:
            sol, warm = _optimum(group, problem, task, finished, point, chunk)
            _optimal_row(row, sol, warm)
            if sol is not None and not isinstance(sol, str):
                cost = sol.cost
                if sol.converged:
                    finished.append((np.asarray(point["coordinates"], dtype=float), point["point"],
                                     sol.nlp["layout"], SimpleNamespace(nlp=sol.nlp)))
                if task["keep_trajectories"]:
                    arrays.update(_arrays(point["point"], "optimal", sol))
            elif isinstance(sol, str):
                row["error"] = sol
        for name in task["laws"]:
            traj = (_sampled_law_row if group.sampled else _law_row)(row, name, group, problem, cost, task)
            if traj is not None and task["keep_trajectories"]:
                arrays.update(_arrays(point["point"], name, traj))
        rows.append(row)
    return {"chunk": task["chunk"], "rows": rows, "trajectories": arrays}


def _nearest(finished, point, layout):
    """``(point, nlp holder)`` of the finished optimum of an NLP of ``layout`` nearest to
    ``point`` (L1 distance of the grid coordinates, to 9 decimals; of equals the latest), or
    None."""
    here, best, found = np.asarray(point["coordinates"], dtype=float), np.inf, None
    for coords, index, their_layout, holder in reversed(finished):
        distance = round(float(np.abs(coords - here).sum()), 9)
        if their_layout == layout and distance < best:
            best, found = distance, (index, holder)
    return found


def _optimum(group, problem, task, finished, point, chunk):
    """``(solution or error text, warm-start point or -1)``: the optimum of the point's problem
    (of its segment on a sampled-data problem, always started cold there, as ``compare``
    solves it). From the nearest finished optimum of an NLP of the same layout (this group's,
    or that of another value of a swept parameter or horizon: the same variables): Newton
    continuation where the NLP qualifies, else (or when it fails) Ipopt warm-started there,
    else Ipopt cold."""
    from ..optimal import solve_optimal
    try:
        if not group.fast_optimum(task["checks"]):
            return solve_optimal(_at_x0(group.optimum_problem, problem.x0), solver=task["solver"],
                                 convergence=task["checks"], indirect=task["checks"] and not group.sampled), -1
        coll = group.collocation
        start = None if group.sampled else _nearest(finished, point, coll.layout)
        if start is not None:
            newton = group.newton(chunk)
            sol = None if newton is None else newton.solve(problem.x0, start[1])
            if sol is None:
                sol = coll.solve(x0=problem.x0, warm_start=start[1])
            if sol.converged:
                return sol, start[0]
        return coll.solve(x0=problem.x0), -1
    except Exception as exc:  # noqa: BLE001
        return f"optimal: {_why(exc)}", -1


def _optimal_row(row, sol, warm):
    if sol is None or isinstance(sol, str):
        row.update({f"optimal.{f}": np.nan for f in OPTIMAL_FIELDS})
        row["optimal.status"], row["optimal.method"], row["optimal.warm_start"] = "error", "", -1
        return
    pmp = sol.pmp
    row.update({"optimal.status": sol.status, "optimal.cost": sol.cost,
                "optimal.iterations": sol.iterations, "optimal.method": sol.method, "optimal.warm_start": warm,
                "optimal.mesh_error": sol.mesh_error.get("estimate", np.nan),
                "optimal.hamiltonian_spread": pmp.get("hamiltonian_spread", np.nan),
                "optimal.stationarity_max": pmp.get("stationarity_max", np.nan),
                "optimal.costate_residual_max": pmp.get("costate_residual_max", np.nan),
                "optimal.solve_time_s": sol.solve_time})


def _law_row(row, name, group, problem, cost, task):
    """Fill ``NAME.*`` of the row (as ``compare`` measures the law); the trajectory or None."""
    from ..analysis import law_metrics
    from ..compare import run_status, undefined_law
    row.update({f"{name}.{f}": np.nan for f in LAW_FIELDS})
    try:
        built = group.laws[name].get(group, problem)
        why = undefined_law(problem, built.law)
        if why is not None:
            row[f"{name}.status"] = "not applicable"
            return None
        traj = built.simulator.run(x0=problem.x0, n_points=task["n_points"])
        E = built.residue(problem, traj, group.riccati)
        m = law_metrics(traj, E, cost, group.target(traj.t), built.law)
    except Exception as exc:  # noqa: BLE001
        row[f"{name}.status"] = "error"
        row["error"] = row["error"] or f"{name}: {_why(exc)}"
        return None
    status, when, _ = run_status(traj)
    row.update({f"{name}.status": status, f"{name}.status_time": np.nan if when is None else when,
                f"{name}.cost": m.cost, f"{name}.gap": np.nan if m.gap is None else m.gap,
                f"{name}.final_error": m.final_error, f"{name}.rate": m.rate,
                f"{name}.peak_input": m.peak_input})
    if group.residue_meaningful:  # (else empty: the residue means nothing on this problem)
        row.update({f"{name}.residue_l2": m.residue_l2, f"{name}.residue_max": m.residue_max})
    return traj


def _sampled_law_row(row, name, group, problem, cost, task):
    """Fill ``NAME.*`` of a sampled-data point's row (as :func:`~ocp_chained.compare_sampled.compare_sampled`
    measures the law, without its sample-time study: over the horizon by the group's
    fixed-step simulator); the trajectory or None."""
    from ..compare_sampled import sampled_metrics, worst_tracking_error
    row.update({f"{name}.{f}": np.nan for f in SAMPLED_LAW_FIELDS})
    try:
        traj = group.laws[name].get(group, problem).simulator.run(x0=problem.x0)
        m = sampled_metrics(problem, traj, cost)
    except Exception as exc:  # noqa: BLE001
        row[f"{name}.status"] = "error"
        row["error"] = row["error"] or f"{name}: {_why(exc)}"
        return None
    final = group.target(traj.t[-1:])[0]
    row.update({f"{name}.status": m["status"], f"{name}.status_time": _number(m["diverged_at"]),
                f"{name}.cost": _number(m["cost"]), f"{name}.segment_cost": _number(m["segment_cost"]),
                f"{name}.gap": _number(m["gap"]),
                f"{name}.final_error": float(np.linalg.norm(traj.x[-1] - final)),
                f"{name}.peak_input": float(max(m["peak_u"])), f"{name}.chattering": m["chattering"],
                f"{name}.tracking_error_max": _number(worst_tracking_error(m))})
    return traj


def _why(exc):
    """An exception as one line: ``Type: message``."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _number(value):
    return np.nan if value is None else float(value)


def _fail(row, task, message):
    """A point whose problem could not be built: every status ``error``."""
    if task["optimum"]:
        _optimal_row(row, None, -1)
    fields = law_fields(task["sampled"])
    for name in task["laws"]:
        row.update({f"{name}.{f}": np.nan for f in fields})
        row[f"{name}.status"] = "error"
    row["error"] = " ".join(message.split())


def _arrays(point, part, obj):
    return {f"p{point}.{part}_{k}": np.asarray(getattr(obj, k)) for k in ("t", "x", "u")}
