"""The "true optimal" side: direct collocation, PMP diagnostics and an indirect cross-check.

:func:`solve_optimal` is the entry point; :class:`Collocation` keeps a built NLP for
repeated solves (other initial states, warm starts); :class:`NewtonContinuation` follows its
optimum from one initial state to a neighbouring one (sweeps).
"""
from __future__ import annotations

import numpy as np

from ..arguments import as_bool, as_callable, as_int
from ..presets import resolve_settings
from ..problem import as_problem
from .collocation import Collocation, CollocationScheme, check_memory, mesh_convergence
from .continuation import NewtonContinuation
from .mesh import refine_mesh
from .indirect import indirect_check
from .solution import OptimalSolution

__all__ = ["solve_optimal", "Collocation", "CollocationScheme", "NewtonContinuation", "OptimalSolution",
           "mesh_convergence", "indirect_check"]


def solve_optimal(problem, *, solver="default", N=None, degree=None, scheme=None, mesh=None,
                  tol=None, max_iter=None, x0=None, guess=None, warm_start=None, verbose=False,
                  expand=False, convergence=False, indirect=False, refine=None, tolerance=None,
                  ipopt=None, progress=None, derivatives="assembled"):
    """Solve ``problem`` by direct collocation and Ipopt.

    Parameters
    ----------
    problem : Problem, str or path-like
        The problem, or a built-in name / TOML file given to :func:`~ocp_chained.load_problem`.
    solver : str, path-like or SolverSettings, default "default"
        Solver preset (``ocp-chained list`` shows the built-in ones).
    N, degree, scheme, tol, max_iter : optional
        Override the preset and the problem's ``[mesh]`` table.
    mesh : array_like, optional
        Interval boundaries from ``t0`` to ``tf`` (replaces ``N``).
    x0 : array_like, optional
        Initial state (default: the problem's).
    guess : optional
        Initial guess (see :meth:`Collocation.solve`).
    warm_start : OptimalSolution, optional
        Primal-dual warm start from a solution with the same mesh, scheme and degree.
    verbose : bool, default False
        Print Ipopt's iteration lines.
    expand : bool, default False
        Expand the NLP to SX (faster iterations, slower build).
    convergence : bool or int, default False
        Also solve on meshes merged pairwise ``convergence`` times (``True``: 2, i.e.
        ``N/2`` and ``N/4``, a fraction of the solve's cost), and report the estimated
        error of this solution's cost (Richardson, with the observed order) in
        ``solution.convergence`` (:func:`mesh_convergence`).
    indirect : bool, default False
        Also solve the state-costate boundary-value problem from this solution
        (:func:`indirect_check`) and report the differences in ``solution.indirect``.
    refine : bool, optional
        Adaptive mesh refinement (:mod:`ocp_chained.optimal.mesh`) until the mesh error
        estimate meets ``tolerance``; default: the preset's ``mesh.refine``.
    tolerance : float, optional
        The mesh error estimate an ``"optimal"`` status requires (default: the preset's).
    ipopt : dict, optional
        Further Ipopt options (validated by Ipopt).
    progress : callable, optional
        Called with one line of text after each refinement round.
    derivatives : {"assembled", "casadi"}, default "assembled"
        How the NLP's derivatives are built (see :class:`Collocation`); every NLP of the
        solve (refinement rounds, the certificate's meshes) uses the same.

    Returns
    -------
    OptimalSolution
        ``status`` is ``"optimal"`` (Ipopt converged, the mesh error estimate meets the
        tolerance and every check that was asked for holds), ``"mesh_unresolved"``
        (converged, but the estimate, or the mesh-convergence check's relative cost
        difference, is above the tolerance), ``"check_failed"`` (the indirect check
        failed) or Ipopt's return status; ``status_reason`` says why. The checks run only
        for a converged solution.

    Raises
    ------
    TypeError
        For an unknown keyword (Python names it), or an argument of the wrong type (the
        message names it; ``problem`` not a problem, name or path: also a ValueError).
    ValueError
        For invalid settings, mesh, guess or initial state (the message names the field).
    """
    problem = as_problem(problem, loadable=True)  # a built-in name or a problem file is loaded
    for flag, value in (("verbose", verbose), ("expand", expand), ("indirect", indirect)):
        as_bool(value, flag)
    if not isinstance(convergence, (bool, np.bool_)):
        as_int(convergence, "convergence", lo=1)
    as_callable(progress, "progress")
    settings = resolve_settings(problem, solver, N=N, degree=degree, scheme=scheme, tol=tol,
                                max_iter=max_iter, refine=refine, tolerance=tolerance, ipopt=ipopt)
    N0 = (np.asarray(mesh).size - 1 if mesh is not None else
          problem.grid.size - 1 if problem.grid is not None else settings.N)
    check_memory(problem, settings.degree, N0)
    coll = Collocation(problem, settings, mesh=mesh, verbose=verbose, expand=expand, derivatives=derivatives)
    solution = coll.solve(x0=x0, guess=guess, warm_start=warm_start)
    if settings.refine:
        coll, solution = _refine(coll, solution, settings, x0, verbose, expand, progress)
    if solution.converged and convergence:
        # the cheap certificate: the same problem on the merged meshes N/2, N/4 (warm-started)
        refinements = 2 if convergence is True else convergence
        solution.convergence = mesh_convergence(coll, solution, refinements, x0=x0, expand=expand)
        rel = solution.convergence.get("relative_error_estimate")
        if solution.status == "optimal" and rel is not None and rel > settings.tolerance:
            solution.status = "mesh_unresolved"
            solution.status_reason = (f"the mesh-convergence check: the estimated |J_N - J*| / |J_N| = {rel:.2e} "
                                      f"({solution.convergence['estimate']}, from N = {solution.convergence['N']}) exceeds "
                                      f"the tolerance {settings.tolerance:.1e}")
    if solution.converged and indirect:
        solution.indirect = indirect_check(problem, solution)
        if solution.status == "optimal" and solution.indirect["status"] == "failed":
            solution.status = "check_failed"
            solution.status_reason = f"the indirect (TPBVP) check failed: {solution.indirect['reason']}"
    return solution


def _refine(coll, solution, settings, x0, verbose, expand, progress):
    """Adaptive h-refinement rounds (optimal/mesh.py); returns the last NLP and solution."""
    history = []

    def record(sol, note=""):
        history.append({"N": int(sol.mesh["N"]), "estimate": float(sol.mesh_error["estimate"]),
                        "cost": float(sol.cost), "iterations": int(sol.iterations),
                        "status": sol.status, **({"note": note} if note else {})})
        if progress is not None:
            progress(f"mesh round {len(history)}: N = {sol.mesh['N']}, estimate "
                     f"{sol.mesh_error['estimate']:.2e} (tolerance {settings.tolerance:.1e}), "
                     f"J = {sol.cost:.12g}, {sol.iterations} iterations, {sol.status}")

    record(solution)
    for _ in range(settings.max_rounds - 1):
        if not solution.converged or solution.mesh_error["estimate"] <= settings.tolerance:
            break
        new = refine_mesh(coll.normalised_mesh, solution.mesh_error["intervals"], settings.tolerance,
                          settings.degree, settings.max_intervals)
        if new is None:
            history[-1]["note"] = f"stopped: the next mesh would exceed mesh.max_intervals = {settings.max_intervals}"
            break
        try:
            check_memory(coll.problem, settings.degree, new.size - 1, "mesh.max_intervals")
        except ValueError as exc:
            history[-1]["note"] = f"stopped: {exc}"
            break
        p = coll.problem  # the mesh in the problem's nominal time (tf: its guess when free)
        coll = Collocation(p, settings, mesh=p.t0 + (p.tf - p.t0) * new, verbose=verbose, expand=expand,
                           derivatives=coll.derivatives)
        solution = coll.solve(x0=x0, guess=solution)
        record(solution)
    solution.refinement = history
    return coll, solution
