"""Robustness of a law over its uncertainty box: the closed loop and the optimum per true plant.

``robustness(problem, law, grid)`` runs one law, built once from the problem's
``[uncertainty]`` bounds, against plants whose true parameters sweep a grid inside the box.
Per point it measures convergence, ``|x(T)|``, the fitted rate, the peak input, the law's
cost and its gap to *that point's* optimum (the clairvoyant benchmark solved with the true
parameters). The law is not rebuilt per point: a robust law does not read the truth, and
reusing one Function makes that so.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import convergence_rate
from .laws import make_problem_law
from .optimal import solve_optimal
from .problem import ProblemError
from .simulate import Simulator

__all__ = ["RobustnessGrid", "box_grid", "robustness"]


@dataclass
class RobustnessGrid:
    """Per-point results of :func:`robustness`.

    Attributes
    ----------
    law : str
    names : tuple of str
        The swept true parameters.
    values : tuple of ndarray
        The grid values of each parameter (the grid is their product, ``indexing="ij"``).
    converged, final_error, rate, peak_input, cost, optimal_cost, gap : ndarray
        One entry per grid point, shaped ``(len(values[0]), len(values[1]), ...)``;
        ``converged`` is ``|x(T)| < tol`` with a successful integration.
    optimal_status : ndarray of str
    tol : float
    times : dict
        Wall-clock seconds: ``simulation_s``, ``optimal_s``, ``total_s``.
    """

    law: str
    names: tuple
    values: tuple
    converged: np.ndarray
    final_error: np.ndarray
    rate: np.ndarray
    peak_input: np.ndarray
    cost: np.ndarray
    optimal_cost: np.ndarray
    gap: np.ndarray
    optimal_status: np.ndarray
    tol: float
    times: dict = field(default_factory=dict)

    def worst(self):
        """``(point, final_error)`` of the grid point with the largest ``|x(T)|``."""
        k = np.unravel_index(np.nanargmax(np.where(np.isfinite(self.final_error),
                                                   self.final_error, np.inf)), self.final_error.shape)
        point = {n: float(v[i]) for n, v, i in zip(self.names, self.values, k)}
        return point, float(self.final_error[k])

    def summary(self):
        """A JSON-ready dictionary (arrays as nested lists)."""
        point, err = self.worst()
        return {"law": self.law, "parameters": list(self.names),
                "values": [v.tolist() for v in self.values], "tol": self.tol,
                "all_converged": bool(self.converged.all()), "worst_point": point,
                "worst_final_error": err,
                **{k: getattr(self, k).tolist() for k in ("converged", "final_error", "rate",
                                                            "peak_input", "cost", "optimal_cost",
                                                            "gap", "optimal_status")}}


def _grid(problem, grid):
    if not isinstance(grid, dict) or not grid:
        raise ValueError("grid: expected {parameter: values} for one or more true parameters")
    unc = problem.uncertainty or {}
    names, values = [], []
    for name, vals in grid.items():
        if name not in unc or not isinstance(unc[name][0], float):
            raise ValueError(f"grid.{name}: not a parameter range of the problem's [uncertainty] table "
                             f"(ranges: {[k for k, v in unc.items() if isinstance(v[0], float)]})")
        vals = np.asarray(vals, dtype=float).ravel()
        if vals.size == 0:
            raise ValueError(f"grid.{name}: expected at least one value")
        names.append(name)
        values.append(vals)
    return tuple(names), tuple(values)


def box_grid(problem, points=11):
    """``{name: points values from min to max}`` for every scalar range of ``[uncertainty]``."""
    return {k: np.linspace(v[0], v[1], points) for k, v in (problem.uncertainty or {}).items()
            if isinstance(v[0], float)}


def robustness(problem, law, grid=None, tol=1e-3, n_points=2001, optimum=True, progress=None,
               **solve_options):
    """Evaluate ``law`` over a grid of true parameters inside the uncertainty box.

    Parameters
    ----------
    problem : Problem
        With an ``[uncertainty]`` table; its plant parameters are replaced point by point.
    law : str or FeedbackLaw
        A law name (built once for ``problem``) or a built law.
    grid : dict, optional
        ``{parameter: values}`` (default: 11 values per scalar range of the box).
    tol : float, default 1e-3
        Convergence threshold on ``|x(T)|``.
    n_points : int
        Closed-loop output grid.
    optimum : bool, default True
        Also solve each point's optimum (the gap); ``False`` leaves ``nan``.
    progress : callable, optional
        Called with a one-line message per point.
    **solve_options
        Passed to :func:`ocp_chained.solve_optimal` (e.g. ``N``).

    Returns
    -------
    RobustnessGrid

    Raises
    ------
    ValueError
        For a problem without ``[uncertainty]``, or a grid key that is not one of its
        ranges (named).
    """
    if problem.uncertainty is None:
        raise ProblemError("uncertainty", f"problem {problem.name!r} has no [uncertainty] table")
    names, values = _grid(problem, grid if grid is not None else box_grid(problem))
    fb = make_problem_law(law, problem) if isinstance(law, str) else law
    table = "physical" if problem.physical is not None else "model"
    shape = tuple(v.size for v in values)
    out = {k: np.full(shape, np.nan) for k in ("final_error", "rate", "peak_input", "cost",
                                               "optimal_cost", "gap")}
    converged = np.zeros(shape, dtype=bool)
    status = np.full(shape, "", dtype=object)
    times = {"simulation_s": 0.0, "optimal_s": 0.0}
    start = time.perf_counter()
    prev = None
    for idx in itertools.product(*(range(s) for s in shape)):
        over = {f"{table}.params.{n}": float(values[k][i]) for k, (n, i) in enumerate(zip(names, idx))}
        pk = problem.with_overrides(over)
        t0 = time.perf_counter()
        tr = Simulator(pk, fb).run(n_points=n_points)
        times["simulation_s"] += time.perf_counter() - t0
        err = float(np.linalg.norm(tr.x[-1]))
        out["final_error"][idx] = err
        out["rate"][idx] = convergence_rate(tr.t, tr.x)
        out["peak_input"][idx] = float(np.linalg.norm(tr.u, axis=1).max())
        out["cost"][idx] = tr.cost
        converged[idx] = tr.status == "ok" and err < tol
        if optimum:
            t0 = time.perf_counter()
            guess = None if prev is None else (prev.t, prev.x, prev.u)   # the neighbour's optimum
            opt = solve_optimal(pk, guess=guess, **solve_options)
            times["optimal_s"] += time.perf_counter() - t0
            status[idx] = opt.status
            out["optimal_cost"][idx] = opt.cost
            out["gap"][idx] = tr.cost / opt.cost - 1.0
            prev = opt if opt.success else None
        if progress:
            progress(f"{over}: |x(T)| = {err:.3g}" + (f", J/J* - 1 = {out['gap'][idx]:.4g}" if optimum else ""))
    times["total_s"] = time.perf_counter() - start
    return RobustnessGrid(fb.name, names, values, converged, out["final_error"], out["rate"],
                          out["peak_input"], out["cost"], out["optimal_cost"], out["gap"], status,
                          float(tol), times)
