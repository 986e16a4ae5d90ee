"""The result of a direct-collocation solve: :class:`OptimalSolution`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["OptimalSolution"]


@dataclass
class OptimalSolution:
    """An optimal trajectory with its costates and optimality diagnostics.

    Arrays are sampled on the solution grid ``t``: the initial time, then for every mesh
    interval its collocation points (and, for Legendre points, the interval end). Rows are
    times.

    Attributes
    ----------
    problem : str
        Problem name.
    status : str
        ``"optimal"`` (the NLP solver converged and the mesh error estimate meets the preset's
        tolerance), ``"mesh_unresolved"`` (it converged, the estimate is above the
        tolerance: the numbers are those of a mesh too coarse for the solution), or Ipopt's
        return status (e.g. ``"Infeasible_Problem_Detected"``,
        ``"Maximum_Iterations_Exceeded"``) when it did not converge.
    cost : float
        ``J``: the running cost by the collocation quadrature plus the terminal cost
        (``1/2 x(T)' S x(T)``, ``cost.mayer``, ``cost.time`` times the final time).
    t : ndarray, shape (m,)
    x : ndarray, shape (m, nx)
    u : ndarray, shape (m, nu)
        Controls; at the collocation points they are NLP variables, elsewhere (``t0``, and
        Legendre interval ends) the value of the interval's control polynomial.
    lam : ndarray, shape (m, nx)
        PMP costates (``H = L + lam' f``): the stage values at the collocation points (where
        ``H_u = 0`` holds with ``u``), the mesh-point values elsewhere; see
        :mod:`ocp_chained.optimal.pmp`.
    iterations : int
        Iterations of ``method``: Ipopt's, or the Newton continuation's steps.
    build_time, solve_time : float
        Seconds to build the NLP (graph, derivatives, solver) and to run Ipopt.
    mesh : dict
        ``N``, ``degree``, ``scheme``.
    mesh_points : ndarray, shape (N+1,)
        Interval boundaries.
    x_mesh, lam_mesh : ndarray, shape (N+1, nx)
        State and costate at the mesh points.
    pmp : dict
        Summary of the PMP residuals (:func:`ocp_chained.optimal.pmp.summary`).
    hamiltonian : ndarray, shape (N+1,)
        ``H`` at the mesh points.
    t_collocation : ndarray, shape (N*degree,)
        The collocation times (a subset of ``t``).
    settings : dict
        The solver settings used.
    convergence, indirect : dict or None
        Mesh-convergence and indirect (TPBVP) cross-checks, when run.
    ipopt_status : str
        Ipopt's own return status (``"not run"`` for a Newton continuation).
    method : str
        What solved the NLP: ``"ipopt"``, or ``"newton"``: Newton's method on the KKT
        equations from a neighbouring point's optimum, converged to Ipopt's tolerance with
        the second-order condition checked (:mod:`ocp_chained.optimal.continuation`).
    mesh_error : dict
        The mesh error estimate (:mod:`ocp_chained.optimal.mesh`): ``estimate`` (what the
        status compares with ``tolerance``), ``refers_to``, ``worst_interval``,
        ``bound_violation`` and the per-interval ``intervals`` array.
    tf : float
        The final time (an NLP variable for a free final time).
    refinement : list of dict or None
        The mesh-refinement history, one entry per round (``N``, ``estimate``, ``cost``,
        ``iterations``, ``status``), when the mesh was refined.
    optimality : dict or None
        The first- and second-order conditions checked at Ipopt's point
        (:mod:`ocp_chained.optimal.second_order`: the KKT error, the directions of negative
        curvature and the flat ones of the Lagrangian's Hessian on the active constraints,
        ``verdict``); None where they were not checked (not
        converged, or a Newton continuation, which checks the inertia itself).
    status_reason : str
        Why the status is not ``"optimal"`` (empty when it is, and for Ipopt's own statuses).
    nlp : dict
        Raw NLP vectors ``x``, ``lam_x``, ``lam_g`` and a ``layout`` key, for warm starts
        of a solver with the same layout.
    """

    problem: str
    status: str
    cost: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    iterations: int
    build_time: float
    solve_time: float
    mesh: dict
    mesh_points: np.ndarray
    x_mesh: np.ndarray
    lam_mesh: np.ndarray
    pmp: dict
    hamiltonian: np.ndarray
    t_collocation: np.ndarray
    settings: dict
    convergence: dict | None = None
    indirect: dict | None = None
    nlp: dict = field(default_factory=dict, repr=False)
    ipopt_status: str = ""
    mesh_error: dict = field(default_factory=dict, repr=False)
    tf: float = float("nan")
    refinement: list | None = None
    status_reason: str = ""
    method: str = "ipopt"
    optimality: dict | None = None

    @property
    def success(self):
        """Whether the solution is certified optimal (``status == "optimal"``)."""
        return self.status == "optimal"

    @property
    def converged(self):
        """Whether the NLP solver converged (``"optimal"`` or ``"mesh_unresolved"``): Ipopt
        succeeded, or the Newton continuation (which returns converged solutions only)."""
        return self.ipopt_status == "Solve_Succeeded" or self.method == "newton"

    def _repr_html_(self):
        from ..notebook import solution_html
        return solution_html(self)

    def to_frame(self, problem=None):
        """The trajectory as a pandas DataFrame (``pip install "ocp_chained[pandas]"``): one
        row per point of the solution grid, columns ``t``, the states, the inputs and the
        costates ``lam_<state>``, with ``attrs["units"]`` and ``attrs["descriptions"]``
        (:func:`ocp_chained.notebook.solution_frame`).

        Parameters
        ----------
        problem : Problem, optional
            Names the columns by its state and input names (default ``x1, ...``, ``u1, ...``).

        Raises
        ------
        ImportError
            Without pandas, naming the extra.
        ValueError
            ``"problem: ..."`` when its dimensions are not the solution's.
        """
        from ..notebook import solution_frame
        return solution_frame(self, problem)

    def plot(self, kind="states", problem=None):
        """The optimal states or controls against time as a ``matplotlib.figure.Figure`` (the
        report's figure with the optimum alone; no pyplot state).

        Parameters
        ----------
        kind : {"states", "controls"}
        problem : Problem, optional
            Names the axes (default ``x1, x2, ...`` / ``u1, u2, ...``).
        """
        from types import SimpleNamespace

        from ..report.figures import controls_figure, errors_figure
        draw = {"states": errors_figure, "controls": controls_figure}
        if kind not in draw:
            raise ValueError(f"kind: expected one of {list(draw)}, got {kind!r}")
        nx, nu = self.x.shape[1], self.u.shape[1]
        if problem is None:
            problem = SimpleNamespace(nx=nx, nu=nu, is_tracking=False,
                                      state_names=tuple(f"x{i + 1}" for i in range(nx)),
                                      input_names=tuple(f"u{j + 1}" for j in range(nu)))
        elif (problem.nx, problem.nu) != (nx, nu):
            raise ValueError(f"problem: {problem.name!r} has {problem.nx} states and {problem.nu} inputs, "
                             f"the solution {nx} and {nu}")
        return draw[kind](SimpleNamespace(problem=problem, optimal=self, laws={}), {}, render=lambda fig: fig)

    def __repr__(self):
        return (f"<OptimalSolution {self.problem!r}: {self.status}, cost={self.cost:.12g}, "
                f"{self.iterations} iterations, {self.mesh['scheme']} d={self.mesh['degree']} "
                f"N={self.mesh['N']}>")
