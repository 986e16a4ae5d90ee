"""Comparison of feedback laws against the true optimum of the same problem.

``compare(problem, laws)`` solves the optimal-control problem (direct collocation, with its
PMP certificate), simulates each law in closed loop from the same initial state over the
same horizon, and measures each law by the problem's own cost ``J``, the gap
``J / J* - 1``, and the generic optimality residue with ``lambda = P(t) x`` (``P`` from the
Riccati equation of the nominal linear error system).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import LawMetrics, law_metrics, linearisation_controllable, residue
from .arguments import as_bool, as_callable, as_int, as_names, as_path, as_str
from .compare_sampled import compare_sampled
from .io import ResultFolder
from .laws import HybridLaw, Workspace, applicable_laws, law_factory, make_problem_law, shared_arguments
from .models.uncertain import uncertainty_violations
from .optimal import solve_optimal
from .parallel import forked
from .presets import SolverSettings, load_preset
from .problem import as_problem
from .riccati import problem_riccati
from .simulate import Simulator, Trajectory

__all__ = ["Comparison", "LawResult", "compare", "figure_arrays", "residue_note", "riccati_eigenvalues", "run_status",
           "undefined_law", "uncertainty_warnings", "write_comparison"]


@dataclass
class LawResult:
    """One law's closed loop and its metrics.

    Attributes
    ----------
    law : FeedbackLaw
    trajectory : Trajectory
    residue : ndarray (K, n)
        ``E(t)`` on the trajectory's grid.
    metrics : LawMetrics
    """

    law: object
    trajectory: Trajectory
    residue: np.ndarray
    metrics: LawMetrics


@dataclass
class Comparison:
    """The optimum and every law's result on one problem.

    Attributes
    ----------
    problem : Problem
    optimal : OptimalSolution
    laws : dict
        Law name -> :class:`LawResult`, in the order asked for.
    riccati : object
        The Riccati solution behind the residues.
    times : dict
        Wall-clock seconds of each stage.
    guess_law : str or None
        The law whose trajectory started Ipopt (``None``: the default guess).
    warnings : list of str
        Where the true plant lies outside the ``[uncertainty]`` box (the robust laws'
        guarantee does not cover it).
    residue_note : str or None
        Why the optimality residue is not meaningful for this problem, if it is not.
    not_applicable : dict
        Law name -> why it was not simulated (:func:`undefined_law`); such a law has no
        :class:`LawResult` in ``laws``.
    """

    problem: object
    optimal: object
    laws: dict
    riccati: object
    times: dict = field(default_factory=dict)
    guess_law: str | None = None
    warnings: list = field(default_factory=list)
    residue_note: str | None = None
    not_applicable: dict = field(default_factory=dict)

    def summary(self):
        """The ``comparison.json`` content (the result-folder contract of docs/design.md)."""
        opt = self.optimal
        out = {
            "problem": self.problem.name,
            "optimal": {"cost": float(opt.cost), "status": opt.status,
                        "iterations": int(opt.iterations), "mesh": dict(opt.mesh),
                        "build_time_s": float(opt.build_time), "solve_time_s": float(opt.solve_time),
                        "pmp": dict(opt.pmp), "convergence": opt.convergence,
                        "indirect": opt.indirect, "guess": self.guess_law or "default"},
            "laws": {},
            "warnings": list(self.warnings),
            "residue_note": self.residue_note,
        }
        for name, res in self.laws.items():
            entry = res.metrics.as_dict()
            entry["title"] = res.law.title
            entry["params"] = dict(res.law.params)  # what the law ran with (defaults resolved)
            entry["status"], entry["status_time"], entry["status_reason"] = run_status(res.trajectory)
            out["laws"][name] = entry
        for name, reason in self.not_applicable.items():
            out["laws"][name] = {"status": "not applicable", "status_time": None, "status_reason": reason}
        return out

    def arrays(self):
        """The ``comparison.npz`` content: the optimum's and each law's trajectories."""
        opt = self.optimal
        out = {"optimal_t": opt.t, "optimal_x": opt.x, "optimal_u": opt.u, "optimal_lam": opt.lam}
        for name, res in self.laws.items():
            tr = res.trajectory
            out.update({f"{name}_t": tr.t, f"{name}_x": tr.x, f"{name}_u": tr.u,
                        f"{name}_xhat": tr.xhat, f"{name}_xd": tr.xd,
                        f"{name}_residue": res.residue,
                        f"{name}_running_cost": tr.running_cost})
        return out

    def to_dict(self):
        """The ``comparison.json`` content as plain data (what the file holds: non-finite
        numbers as ``None``); :meth:`from_json` of the saved file gives it back."""
        from .notebook import jsonable
        return jsonable(self.summary())

    @staticmethod
    def from_json(path):
        """A saved comparison (``comparison.json``, or its folder), read without recomputing.

        Returns
        -------
        ocp_chained.notebook.SavedComparison
            Read-only; ``to_dict()`` equals the saving comparison's, ``arrays`` holds
            ``comparison.npz`` where it lies beside the JSON file.

        Raises
        ------
        TypeError
            ``path`` not a string or path-like.
        ValueError
            ``"path: FILE: ..."``: the file is missing, not JSON, or not a comparison.
        """
        from .notebook import SavedComparison

        path = as_path(path, "path")
        try:
            return SavedComparison.read(path)
        except ValueError as exc:
            raise ValueError(f"path: {exc}") from None

    def _repr_html_(self):
        from .notebook import comparison_html
        return comparison_html(self.to_dict())

    def to_frame(self):
        """The law table as a pandas DataFrame (``pip install "ocp_chained[pandas]"``): one
        row per law (index ``law``), the scalar entries of ``comparison.json`` as columns
        (status, cost, gap, residues, final error, peak input, ...), exactly the file's numbers;
        ``attrs["units"]`` and ``attrs["descriptions"]`` per column
        (:func:`ocp_chained.notebook.comparison_frame`).

        Raises
        ------
        ImportError
            Without pandas, naming the extra.
        """
        from .notebook import comparison_frame
        return comparison_frame(self.to_dict())

    def plot(self, key="errors"):
        """One figure of the report as a ``matplotlib.figure.Figure`` (no pyplot state).

        Parameters
        ----------
        key : str
            A report figure: ``"errors"``, ``"controls"``, ``"residue"``, ``"cost"``,
            ``"riccati"``, ``"ucc"``, and where they apply ``"path"`` (car), ``"observer"``
            (output feedback), ``"ppr_motion"``, ``"ppr_mechanical"``, ``"ppr_chained"`` (PPR).

        Raises
        ------
        ValueError
            For a key that is not a figure of this comparison (listing those that are).
        """
        from .gramians import ucc_for_report
        from .report.figures import figure_specs, riccati_eigenvalues
        ucc = ucc_for_report(self.problem) if key == "ucc" else None
        specs = {spec[0]: spec[4] for spec in figure_specs(self, riccati_eigenvalues(self), ucc)}
        if key not in specs:
            raise ValueError(f"key: {key!r} is not a figure of this comparison; expected one of "
                             f"{list(specs) + ['ucc']}")
        return specs[key](lambda fig: fig)


def write_comparison(comp, out_dir, ucc=None, arrays=None):
    """Write ``comparison.json``, ``comparison.npz`` and ``comparison.tex`` into ``out_dir``.

    ``comparison.npz`` holds the trajectories (:meth:`Comparison.arrays`) and, for a
    continuous-time comparison, the ``plot.*`` arrays its figures read
    (:func:`figure_arrays`), so a saved comparison plots without recomputing;
    ``comparison.tex`` is the law table as a LaTeX ``tabular`` (:func:`comparison_latex`).

    Parameters
    ----------
    comp : Comparison or SampledComparison
    out_dir : path-like or ResultFolder
        A path (the run's result folder, committed here) or a
        :class:`~ocp_chained.io.ResultFolder` the caller commits.
    ucc : GramianReport, optional
        The controllability report, if computed (the report's): saved for the ``"ucc"`` figure.
    arrays : dict, optional
        The NPZ's arrays if already made (a report's figures read them:
        :attr:`FigureData.arrays <ocp_chained.report.figure_data.FigureData.arrays>`); else
        made here.

    Returns
    -------
    tuple of Path
        The JSON, NPZ and TeX paths.
    """
    from .notebook import comparison_latex, jsonable
    summary = comp.summary()
    if arrays is None:
        arrays = comp.arrays()
        if not comp.problem.sampled_data:
            arrays.update(figure_arrays(comp, ucc))
    with ResultFolder.use(out_dir) as folder:
        return (folder.write_json("comparison.json", summary),
                folder.write_npz("comparison.npz", **arrays),
                folder.write_text("comparison.tex", comparison_latex(jsonable(summary))))


def riccati_eigenvalues(comp, num=600):
    """``(t, eig)``: the eigenvalues of ``P(t)`` at ``num`` times on the horizon."""
    p = comp.problem
    t = np.linspace(p.t0, p.tf, num)
    return t, np.linalg.eigvalsh(np.asarray(comp.riccati.P(t)).reshape(t.size, p.nx, p.nx))


def figure_arrays(comp, ucc=None, eigen=None):
    """The ``plot.*`` arrays of a (continuous-time) comparison: what its figures draw besides
    the trajectories of :meth:`Comparison.arrays <ocp_chained.compare.Comparison.arrays>`.

    Parameters
    ----------
    comp : Comparison
    ucc : GramianReport, optional
        The controllability report (:func:`~ocp_chained.gramians.ucc_for_report`); without
        it no ``ucc_*`` arrays (and no ``"ucc"`` figure).
    eigen : tuple of ndarray, optional
        ``(t, eigenvalues of P(t))`` if already computed (default :func:`riccati_eigenvalues`).

    Returns
    -------
    dict
        ``"plot.KEY"`` -> array (:mod:`ocp_chained.report.figure_data` lists the keys).
    """
    from .analysis import physical_path, running_cost_history

    p, opt = comp.problem, comp.optimal
    eigen = riccati_eigenvalues(comp) if eigen is None else eigen
    out = {"state_names": np.array(p.state_names, dtype=str), "input_names": np.array(p.input_names, dtype=str),
           "tracking": np.array(bool(p.is_tracking)), "model_kind": np.array(str(p.model.kind)),
           "physical_kind": np.array("" if p.physical is None else str(p.physical.kind)),
           "optimal_running_cost": running_cost_history(p, opt.t, opt.x, opt.u),
           "riccati_t": np.asarray(eigen[0]), "riccati_eig": np.asarray(eigen[1])}
    for name, res in comp.laws.items():
        tr = res.trajectory
        out[f"{name}_residue_norm2"] = np.sum(np.asarray(res.residue) ** 2, axis=1)
        if res.law.observer is not None:
            out[f"{name}_observer_error"] = np.linalg.norm(tr.x[:, 1:] - tr.xhat, axis=1)
    if p.physical is not None and p.physical.kind == "car_like":
        out["path_reference"] = p.reference_state(np.linspace(p.t0, p.tf, 800))[:, :2]
        out["path_optimal"] = physical_path(p, opt.t, opt.x, p.reference_state(opt.t))[:, :2]
        for name, res in comp.laws.items():
            tr = res.trajectory
            out[f"{name}_path"] = physical_path(p, tr.t, tr.x, tr.xd)[:, :2]
    if p.physical is not None and p.physical.kind == "ppr" and comp.laws:
        from .models.second_order import ppr_lbar
        name = "backstepping" if "backstepping" in comp.laws else next(iter(comp.laws))
        tr = comp.laws[name].trajectory
        ts = np.arange(tr.t[0], min(tr.t[-1], tr.t[0] + 8.0) + 1e-9, 0.25)  # [Aneke 2003] Fig. 2
        at = lambda a: np.array([np.interp(ts, tr.t, col) for col in a.T]).T  # noqa: E731
        x = tr.x + tr.xd
        out.update({"ppr_law": np.array(name), "ppr_lbar": np.array(float(ppr_lbar(**p.physical.params))),
                    "ppr_reference_path": physical_path(p, tr.t, np.zeros_like(tr.x), tr.xd)[:, :2],
                    "ppr_snapshot_t": ts, "ppr_snapshots": physical_path(p, ts, at(tr.x), at(tr.xd))[:, :3],
                    "ppr_q": physical_path(p, tr.t, tr.x, tr.xd)[:, :3],
                    "ppr_tau": physical_path(p, tr.t, tr.x, tr.xd, u=tr.u)[:, :2],
                    "ppr_chained_x": x[:, [0, 2, 4]],
                    "ppr_chained_u": p.reference.ud_values(tr.t)[:, :2] + tr.u[:, :2]})
    if ucc is not None:
        out.update({"ucc_t": np.asarray(ucc.t), "ucc_lambda_min": np.asarray(ucc.lambda_min),
                    "ucc_lambda_max": np.asarray(ucc.lambda_max), "ucc_window": np.array(float(ucc.window)),
                    "ucc_verdict": np.array(str(ucc.verdict))})
    return {f"plot.{k}": v for k, v in out.items()}


def compare(problem, laws=None, n_points=2001, solver="default", riccati=None, progress=None,
            checks=True, guess_law=None, workers=None, alongside=(), **solve_options):
    """Compare feedback laws with the optimum on ``problem``.

    Parameters
    ----------
    problem : Problem
    laws : list of str, optional
        Law names (``ocp-chained list``); default: every registered law that applies.
    n_points : int
        Points of the closed-loop output grid on ``[t0, tf]``.
    solver : str, path-like or SolverSettings
        Solver preset of the optimum.
    riccati : object, optional
        A Riccati solution (``P(t)``, ``Pdot(t)``) to reuse; solved when omitted.
    progress : callable, optional
        Called with a one-line message at each stage.
    checks : bool
        Certify the optimum: mesh convergence and the indirect TPBVP cross-check.
    guess_law : str, optional
        Start Ipopt from this law's closed-loop trajectory instead of the default guess.
    workers : int, optional
        Without ``guess_law`` the optimum and the laws are independent: with 2 or more
        workers (default: the cores available) the optimum is solved in a forked worker
        process while the laws are simulated here (:func:`ocp_chained.parallel.forked`;
        the results are the same as in one process).
    alongside : sequence of callable, optional
        Run here after the laws, while the optimum is solved (e.g. the preparations of a
        report); their results are discarded.
    **solve_options
        Passed to :func:`ocp_chained.solve_optimal`.

    Returns
    -------
    Comparison
        A :class:`~ocp_chained.compare_sampled.SampledComparison` for a problem with
        ``[simulation] integrator = "fixed"`` (optimum on its first segment, no residue).

    Raises
    ------
    TypeError, ValueError
        For a bad argument, before any work, naming it (``--laws`` for an unknown law,
        ``solver`` for an unknown preset); ``**solve_options`` as :func:`solve_optimal`.
    """
    problem = as_problem(problem)
    laws = as_names(laws, "laws")
    for name in laws or ():
        law_factory(name)  # "--laws: unknown law ..."
    n_points = as_int(n_points, "n_points", lo=2)
    if not isinstance(solver, SolverSettings):  # read and checked once, here: "solver: ..."
        solver = load_preset(solver)
    if riccati is not None and not all(callable(getattr(riccati, a, None)) for a in ("P", "Pdot")):
        raise TypeError(f"riccati: expected a Riccati solution with P(t) and Pdot(t) (ocp_chained.solve_riccati), "
                        f"got {type(riccati).__name__}")
    as_callable(progress, "progress")
    as_bool(checks, "checks")
    as_str(guess_law, "guess_law", optional=True, what="a law's name")
    if workers is not None:
        as_int(workers, "workers", lo=1)
    if not isinstance(alongside, (list, tuple)) or not all(callable(call) for call in alongside):
        raise TypeError(f"alongside: expected a list of callables, got {type(alongside).__name__}")
    if problem.sampled_data:
        if guess_law is not None:
            raise ValueError("--guess-law: not used for a sampled-data problem (the optimum is on one segment)")
        return compare_sampled(problem, laws, solver=solver, progress=progress, checks=checks, **solve_options)

    say = progress or (lambda msg: None)
    names = list(applicable_laws(problem) if laws is None else laws)
    if not names:
        raise ValueError(f"--laws: no registered law applies to problem {problem.name!r}")
    if guess_law is not None and guess_law not in names:
        raise ValueError(f"--guess-law: {guess_law!r} is not among the compared laws {names}")
    times = {}

    def laws_here():
        """The Riccati solution, the laws and their closed loops (then ``alongside``)."""
        t0 = time.perf_counter()
        ric = riccati
        if ric is None:
            say("Riccati equation of the nominal linear error system")
            ric = problem_riccati(problem)  # (the solver's terminal weight, if any, shares it)
        times["riccati_s"] = time.perf_counter() - t0
        workspace = Workspace()  # the P2 spline and observers, built once for all the laws
        built = [make_problem_law(name, problem, **shared_arguments(name, ric, workspace)) for name in names]
        undefined = {law.name: why for law in built if (why := undefined_law(problem, law)) is not None}
        if guess_law in undefined:
            raise ValueError(f"--guess-law: {guess_law!r} is not applicable here: {undefined[guess_law]}")
        runs = {}
        for law in (law for law in built if law.name not in undefined):
            say(f"law {law.name}: closed-loop simulation and residue")
            t0 = time.perf_counter()
            traj = Simulator(problem, law).run(n_points=n_points)
            runs[law.name] = (law, traj, residue(problem, law, traj, ric))
            times[f"{law.name}_s"] = time.perf_counter() - t0
        for call in alongside:
            call()
        return ric, undefined, runs

    def optimum(guess=None):
        say("optimum: direct collocation + Ipopt" + (f" from the {guess_law} trajectory" if guess else ""))
        t0 = time.perf_counter()
        sol = solve_optimal(problem, solver=solver, convergence=checks, indirect=checks, guess=guess,
                            **solve_options)
        return sol, time.perf_counter() - t0

    if guess_law is None:  # independent: the laws here, the optimum at once in a forked worker
        (riccati, not_applicable, runs), (optimal, times["optimal_s"]) = forked([laws_here, optimum], workers)
    else:
        riccati, not_applicable, runs = laws_here()
        tr = runs[guess_law][1]
        optimal, times["optimal_s"] = optimum((tr.t, tr.x, tr.u))
    results = {name: LawResult(law, traj, E, law_metrics(traj, E, optimal.cost, problem.state_target(traj.t), law))
               for name, (law, traj, E) in runs.items()}
    return Comparison(problem, optimal, results, riccati, times, guess_law,
                      uncertainty_warnings(problem), residue_note(problem), not_applicable)


def undefined_law(problem, law, samples=9):
    """Why ``law`` cannot run on ``problem`` (``None`` when it can): its output is not finite
    at the initial state at some of ``samples`` times of the horizon (e.g. a law that divides
    by a reference input that vanishes), so it is reported as not applicable instead of
    being simulated into NaN."""
    fn = law.fn
    if isinstance(law, HybridLaw):  # the mode it starts in, at the start (later modes see other states)
        samples, fn = 1, law.modes[law.segments(problem.t0, problem.x0)[0][0]]
    t = problem.t0 + (problem.tf - problem.t0) * np.linspace(0.0, 1.0, samples)
    xd = problem.reference_state(t) if problem.nxd else np.zeros((samples, 0))
    xh = law.observer.x0 if law.observer is not None else np.zeros(0)
    U = np.asarray(fn.map(samples)(t.reshape(1, -1), np.tile(problem.x0[:, None], samples),
                                   np.tile(np.asarray(xh, float)[:, None], samples), xd.T))
    bad = np.flatnonzero(~np.all(np.isfinite(U), axis=0))
    if not bad.size:
        return None
    return (f"the law's output is not finite at t = {t[bad[0]]:.6g} (x = x0): it is not defined for this "
            "problem (e.g. it divides by a reference input that vanishes)")


def run_status(traj):
    """``(status, time, reason)`` of a closed-loop run: ``"ok"``; ``"singular"`` (the law's
    singular surface was reached at ``time``); ``"diverged"`` (the state or input became
    non-finite or too large at ``time``); ``"failed"`` (the integrator gave up; ``reason``)."""
    status = traj.status
    if status == "ok":
        return "ok", None, ""
    if status == "singular":
        return "singular", getattr(traj, "stop_time", None), "the law's singular surface was reached"
    if status == "diverged":
        return "diverged", getattr(traj, "diverged_at", None), "a state or the input became non-finite or too large"
    finite = np.flatnonzero(np.all(np.isfinite(traj.x), axis=1))
    when = float(traj.t[finite[-1]]) if finite.size else None
    return "failed", when, status


def uncertainty_warnings(problem):
    """Where the true plant lies outside the ``[uncertainty]`` box the robust laws assume."""
    if problem.uncertainty is None:
        return []
    plant = problem.physical if problem.physical is not None else problem.model
    msgs = uncertainty_violations(plant, problem.uncertainty, problem.t0, problem.tf)
    if not msgs:
        return []
    true = [f"{k}* = {plant.params[k]:g}" for k in problem.uncertainty
            if isinstance(plant.params.get(k), float)]
    what = f"p* = ({', '.join(true)})" if true else "the true plant"
    return [f"the law's guarantee does not cover {what}: " + "; ".join(msgs)]


def residue_note(problem):
    """Why the optimality residue is meaningless on ``problem``, or ``None`` where it is
    meaningful (see :func:`~ocp_chained.analysis.linearisation_controllable`): the CLI table
    and a sweep's residue columns are then empty, and the page shows n/a."""
    ok, ratio = linearisation_controllable(problem)
    if ok:
        return None
    return ("the nominal linearisation is not controllable on the horizon (Gramian "
            f"lambda_min/lambda_max = {ratio:.2g}), so lambda = P(t) x is no costate model and the "
            "optimality residue is not meaningful")

