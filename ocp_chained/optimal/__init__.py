"""The "true optimal" side: direct collocation, PMP diagnostics and an indirect cross-check.

:func:`solve_optimal` is the entry point; :class:`Collocation` keeps a built NLP for
repeated solves (other initial states, warm starts).
"""
from __future__ import annotations

from ..presets import resolve_settings
from .collocation import Collocation, CollocationScheme, mesh_convergence
from .indirect import indirect_check
from .solution import OptimalSolution

__all__ = ["solve_optimal", "Collocation", "CollocationScheme", "OptimalSolution",
           "mesh_convergence", "indirect_check"]


def solve_optimal(problem, *, solver="default", N=None, degree=None, scheme=None, mesh=None,
                  tol=None, max_iter=None, x0=None, guess=None, warm_start=None, verbose=False,
                  expand=False, convergence=False, indirect=False):
    """Solve ``problem`` by direct collocation and Ipopt.

    Parameters
    ----------
    problem : Problem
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
        Also solve on meshes bisected ``convergence`` times (``True``: 2) and report the
        error estimate and observed order in ``solution.convergence``.
    indirect : bool, default False
        Also solve the state-costate boundary-value problem from this solution
        (:func:`indirect_check`) and report the differences in ``solution.indirect``.

    Returns
    -------
    OptimalSolution
        ``status`` is ``"optimal"`` or Ipopt's return status; the checks run only for an
        optimal solution.

    Raises
    ------
    TypeError
        For an unknown keyword (Python names it).
    ValueError
        For invalid settings, mesh, guess or initial state (the message names the field).
    """
    settings = resolve_settings(problem, solver, N=N, degree=degree, scheme=scheme, tol=tol,
                                max_iter=max_iter)
    coll = Collocation(problem, settings, mesh=mesh, verbose=verbose, expand=expand)
    solution = coll.solve(x0=x0, guess=guess, warm_start=warm_start)
    if solution.success and convergence:
        refinements = 2 if convergence is True else convergence
        solution.convergence = mesh_convergence(coll, solution, refinements, x0=x0, expand=expand)
    if solution.success and indirect:
        solution.indirect = indirect_check(problem, solution)
    return solution
