"""Direct collocation of a :class:`~ocp_chained.problem.Problem`, solved by Ipopt.

Transcription
-------------
The horizon is split into ``N`` mesh intervals ``[t_k, t_k + h_k]`` (uniform, or a given
array of boundaries). On each, the state is the polynomial of degree ``d`` through the
interval start ``X_k0`` and the ``d`` collocation points ``t_kj = t_k + h_k tau_j``
(``casadi.collocation_points(d, scheme)``: Radau IIA points, the last one at the interval
end, or Gauss-Legendre points, all interior). The **controls are NLP variables at the
collocation points** (a polynomial of degree ``d - 1`` on each interval), the dynamics are
imposed there,

    g_kj = h_k f(t_kj, X_kj, U_kj, x_d(t_kj)) - sum_r C_rj X_kr = 0,

and the running cost is integrated with the collocation quadrature
``h_k sum_j b_j L(X_kj, U_kj)`` (Radau quadrature, exact to degree ``2d - 2``, or Gauss
quadrature, exact to degree ``2d - 1``). State continuity: for Radau points the interval
end *is* the last collocation point, so ``X_k+1,0 = X_kd`` by construction (no extra
variables); for Legendre points the end state is a variable with
``X_k+1,0 - sum_r D_r X_kr = 0``. ``X_00 = x0`` and (for a fixed final state)
``X(T) = xf`` are NLP parameters, as are the reference-state values ``x_d(t_kj)`` when the
dynamics depend on them, so one NLP serves any initial state. Input and state bounds are
bounds on the variables (controls at the collocation points, states at every node).

Build
-----
The per-interval equations and cost are one SX Function, evaluated on all intervals by
``Function.map(N)`` inside an MX graph. Its exact derivatives (constraint Jacobian,
objective gradient, Lagrangian Hessian) are assembled from the interval's own SX
derivatives (:mod:`ocp_chained.optimal.derivatives`: the same sparsity and values as
CasADi's derivatives of the whole graph, to round-off; build and solve about 2x faster
for ``car_tracking`` at N = 800), and Ipopt (MUMPS) solves. Expanding the whole NLP to SX
(``expand=True``) makes the function evaluations several times faster but the build much
slower (symbolic AD of the whole graph: about 1.5 s for ``car_tracking`` at N = 800,
against 0.2 s for the mapped MX graph, which is therefore the default).

Accuracy
--------
Orders measured on the LQR problem (``double_integrator_lqr``, errors against the Riccati
solution, N = 50, 100, 200; the observed-order test checks the cost orders):

=================  =========  ==================  ==============  ==================
scheme, degree d   cost       states, mesh pts    controls        costates, mesh pts
=================  =========  ==================  ==============  ==================
Radau, d = 2, 3    2d - 1     2d - 1              d               2d - 1
Legendre, d = 2,3  2d         2d                  d + 1           2d
=================  =========  ==================  ==============  ==================

(controls, and the costates' stage values, at the collocation points; the states there
converge with order d + 1. For Legendre d = 3 the mesh-point errors reach round-off,
~1e-12, already at N = 100.) A piecewise-constant control variant was not built or
measured.

Initial guess (default)
-----------------------
States: the straight line from ``x0`` to ``xf`` (to the origin, the minimiser of the
running state cost, for a free final state), clipped to the state bounds. Controls:
``u_i(t) = a sin(2 pi s + pi (i + 1) / (nu + 1))`` with ``s = (t - t0) / (tf - t0)`` and
``a = 0.1``, clipped to the input bounds: deterministic, smooth, and different in phase
for every input, so it avoids ``u = 0``, a degenerate point of the steering problems:
for chained-form steering from ``x0 = 0`` the linearisation at ``u = 0`` cannot move the
bracket direction (``x2' = x3 u1``), and Ipopt started there stays at ``u = 0`` and
reports the problem infeasible (a test checks this). A problem's ``[guess]`` table
(expressions of ``s``) replaces the states and/or the controls of this default.

Problem classes
---------------
A free final time is an NLP variable ``tf`` in ``horizon.tf_bounds``: the mesh is fixed in
normalised time ``s = (t - t0)/(tf - t0)`` and the interval lengths ``h_k = (tf - t0) Δs_k``
are expressions of it, so the interval Function is the same. Components of ``x(T)`` marked
``"free"`` are left out of the final-state constraint; ``boundary.terminal`` adds
``h(T, x(T)) = 0``; ``[constraints] path`` adds ``g(t, x, u) <= 0`` at every collocation
point; the objective adds ``1/2 x(T)'S x(T)``, ``cost.mayer`` and ``cost.time * tf`` to the
quadrature of ``L(t, x, u)`` (:attr:`Problem.lagrange`). Ipopt's ``bound_relax_factor`` is 0
unless a preset sets it, so bounds hold exactly at every NLP point; the controls reported
where the NLP has none (``t0``, Legendre interval ends) are the control polynomial's values
projected onto the input bounds.
"""
from __future__ import annotations

import functools
import hashlib
import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..allocator import keep_freed_memory
from ..arguments import as_choice, as_floats
from ..fastcall import FastFunction
from ..presets import resolve_settings
from ..riccati import terminal_weight
from .derivatives import assembled_derivatives, assembled_kkt_residual
from .mesh import MeshErrorEstimator, lagrange_basis
from .pmp import PMPCheck, costates_from_multipliers
from .second_order import OptimalityConditions
from .solution import OptimalSolution

__all__ = ["CollocationScheme", "Collocation", "mesh_convergence", "estimated_memory", "check_memory",
           "GUESS_AMPLITUDE"]

GUESS_AMPLITUDE = 0.1
"""Amplitude of the default control guess (see the module docstring)."""

# Ipopt options of the warm-started solver: start from the given primal-dual point and do
# not push it back into the interior.
_WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                 "ipopt.warm_start_slack_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                 "ipopt.mu_init": 1e-6}


def _split_interval(F):
    """The interval Function ``F`` as its cost and its constraints, two Functions: an
    evaluation of f (or g) by Ipopt then computes only its own part of every interval."""
    ins = F.sx_in()
    g_i, q_i, path_i = F.call(ins)
    return (ca.Function("interval_cost", ins, [q_i], F.name_in(), ["q"]),
            ca.Function("interval_constraints", ins, [g_i, path_i], F.name_in(), ["g", "path"]))


@functools.lru_cache(maxsize=16)
def _scheme(cls, name, degree):
    return cls._build(name, degree)


@dataclass(frozen=True)
class CollocationScheme:
    """Collocation points and the matrices of one interval (normalised to ``[0, 1]``).

    Attributes
    ----------
    name : str
        ``"radau"`` or ``"legendre"``.
    degree : int
    tau : ndarray, shape (d+1,)
        ``0`` followed by the collocation points.
    C : ndarray, shape (d+1, d)
        ``C[r, j] = l_r'(tau_j)``: derivative of the state basis (nodes ``tau``) at point j.
    D : ndarray, shape (d+1,)
        ``D[r] = l_r(1)``: state basis at the interval end.
    b : ndarray, shape (d,)
        Quadrature weights of the collocation points (integrals of their own basis).
    E0, E1 : ndarray, shape (d,)
        The control basis (nodes: the collocation points) at ``0`` and ``1``.
    """

    name: str
    degree: int
    tau: np.ndarray
    C: np.ndarray
    D: np.ndarray
    b: np.ndarray
    E0: np.ndarray
    E1: np.ndarray

    @classmethod
    def make(cls, name, degree):
        """The scheme ``name`` ("radau" or "legendre") of ``degree`` points (built once per
        name and degree; its arrays are read-only)."""
        return _scheme(cls, str(name), int(degree))

    @classmethod
    def _build(cls, name, d):
        pts = np.array(ca.collocation_points(d, name))
        tau = np.append(0.0, pts)
        state = [lagrange_basis(tau, r) for r in range(d + 1)]
        ctrl = [lagrange_basis(pts, j) for j in range(d)]
        C = np.array([np.polyder(p)(pts) for p in state])
        D = np.array([p(1.0) for p in state])
        b = np.array([np.polyint(p)(1.0) for p in ctrl])
        if name == "radau":  # exact values where the basis is exact
            D = np.eye(d + 1)[d]
        arrays = [tau, C, D, b, np.array([p(0.0) for p in ctrl]), np.array([p(1.0) for p in ctrl])]
        for a in arrays:
            a.setflags(write=False)
        return cls(name, d, *arrays)

    @property
    def end_is_point(self):
        """Whether the last collocation point is the interval end (Radau)."""
        return self.name == "radau"


def _check_mesh(mesh, problem):
    mesh = as_floats(mesh, "mesh")
    if mesh.ndim != 1 or mesh.size < 2 or not np.all(np.isfinite(mesh)):
        raise ValueError("mesh: expected a 1-D array of at least 2 finite interval boundaries")
    if np.any(np.diff(mesh) <= 0):
        raise ValueError("mesh: boundaries must be strictly increasing")
    span = problem.tf - problem.t0
    if abs(mesh[0] - problem.t0) > 1e-12 * span or abs(mesh[-1] - problem.tf) > 1e-12 * span:
        raise ValueError(f"mesh: must start at t0 = {problem.t0:g} and end at tf = {problem.tf:g}")
    mesh[0], mesh[-1] = problem.t0, problem.tf
    return mesh


def _normalised(mesh, problem):
    s = (mesh - problem.t0) / (problem.tf - problem.t0)
    s[0], s[-1] = 0.0, 1.0
    return s


def _interp(t_src, values, t_query, field):
    t_src = np.asarray(t_src, dtype=float).ravel()
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if values.shape[0] != t_src.size:
        raise ValueError(f"{field}: expected {t_src.size} rows (one per time), got shape {values.shape}")
    order = np.argsort(t_src, kind="stable")
    return np.column_stack([np.interp(t_query, t_src[order], values[order, i])
                            for i in range(values.shape[1])])


class Collocation:
    """A direct-collocation NLP of ``problem``, built once and solved many times.

    Parameters
    ----------
    problem : Problem
    settings : SolverSettings, optional
        Default: :func:`~ocp_chained.presets.resolve_settings` of the ``default`` preset.
    mesh : array_like, optional
        Interval boundaries from ``t0`` to ``tf`` (overrides ``settings.N``).
    verbose : bool, default False
        Show Ipopt's iteration lines (print level at least 5).
    expand : bool, default False
        Expand the NLP to SX (see the module docstring).
    derivatives : {"assembled", "casadi"}, default "assembled"
        The constraint Jacobian, objective gradient and Lagrangian Hessian handed to Ipopt:
        assembled from each interval's SX derivatives (:mod:`ocp_chained.optimal.derivatives`;
        equal to CasADi's to round-off, faster), or CasADi's derivatives of the whole graph.
        With ``expand`` CasADi's are used.

    Attributes
    ----------
    scheme : CollocationScheme
    mesh : ndarray, shape (N+1,)
    N : int
    t_collocation : ndarray, shape (N*d,)
    build_time : float
        Seconds spent building graphs and solvers so far.
    derivative_functions : dict or None
        The assembled ``grad_f``, ``jac_g``, ``hess_lag`` Functions handed to Ipopt
        (:func:`~ocp_chained.optimal.derivatives.assembled_derivatives`), or None with
        CasADi's own derivatives.
    """

    def __init__(self, problem, settings=None, mesh=None, *, verbose=False, expand=False, derivatives="assembled"):
        start = time.perf_counter()
        as_choice(derivatives, "derivatives", ("assembled", "casadi"))
        self.problem = p = problem
        self.settings = settings if settings is not None else resolve_settings(problem)
        s = self.settings
        self.scheme = sc = CollocationScheme.make(s.scheme, s.degree)
        # normalised mesh s in [0, 1]; times are t0 + (tf - t0) s, with tf an NLP variable
        # for a free final time
        if mesh is not None:
            self._s = _normalised(_check_mesh(mesh, problem), problem)
        elif problem.grid is not None:
            self._s = problem.grid.copy()
        else:
            self._s = np.linspace(0.0, 1.0, s.N + 1)
        self.N = N = self._s.size - 1
        d, nx, nu = sc.degree, p.nx, p.nu
        self._set_times(p.tf)
        self._S = terminal_weight(p)
        if p.uses_reference_state:
            self._xdc = p.reference_state(self.t_collocation)
            self._xdm = p.reference_state(self.mesh)
        else:
            self._xdc = np.zeros((N * d, p.nxd))
            self._xdm = np.zeros((N + 1, p.nxd))
        self._fixed = np.zeros(nx, bool) if p.xf is None else ~np.isnan(p.xf)
        self._nh = 0 if p.terminal_constraints is None else p.terminal_constraints.size1_out(0)
        self._npath = 0 if p.path is None else p.path.size1_out(0)
        self._nw = nx * d + nu * d + (0 if sc.end_is_point else nx)
        self._ng = nx * d + (0 if sc.end_is_point else nx)
        # calc_lam_p off: the parameters' multipliers are not used (the costates come from the
        # constraints' multipliers). no_nlp_grad: nlpsol then makes no Lagrangian-gradient
        # Function (a reverse sweep of the whole NLP graph, 2 ms of a 4 ms nlpsol at N = 200);
        # only the calc_* recomputations after the solve call it, and none is on, so Ipopt's
        # own multipliers are returned unchanged.
        self._opts = {**s.ipopt_options(verbose), "expand": bool(expand), "error_on_fail": False,
                      "calc_lam_p": False, "no_nlp_grad": True}
        graph = self._build_nlp()
        self._nlp = {k: graph[k] for k in ("x", "p", "f", "g")}
        self.derivatives = derivatives
        # grad_f, jac_g, hess_lag (also the Newton continuation's: optimal/continuation.py)
        self.derivative_functions = (assembled_derivatives(self, graph) if derivatives == "assembled" and not expand
                                     else None)
        if self.derivative_functions is not None:
            self._opts.update(self.derivative_functions)
        self._graph, self._kkt_residual = graph, None
        keep_freed_memory()  # Ipopt's per-iteration work space: no page faults (allocator.py)
        self._solver = ca.nlpsol("collocation", "ipopt", self._nlp, self._opts)
        # solves go through a buffer: no DM conversions of the NLP-sized vectors
        self._cold = FastFunction(self._solver)
        self._conditions = None  # the certificate's KKT and inertia check, made at the first optimum
        self._warm = None  # the warm-started solver, likewise, made at the first warm start
        self._lam_T = self._terminal_costate()
        self._pmp = PMPCheck(problem, N, d)
        self._estimator = self.problem_part("mesh_error", lambda: MeshErrorEstimator(problem, sc))
        self._layout = self._layout_key()
        # lbx, ubx, lbg, ubg: they do not change (made once, read-only)
        self._nlp_bounds = dict(zip(("lbx", "ubx", "lbg", "ubg"), (*self._bounds(), *self._constraint_bounds())))
        for a in self._nlp_bounds.values():
            a.flags.writeable = False
        self.build_time = time.perf_counter() - start

    @property
    def layout(self):
        """The key of the NLP's variables (dimensions, scheme, degree, mesh in normalised
        time): a solution's ``nlp["layout"]``, which a warm start must match."""
        return self._layout

    @property
    def normalised_mesh(self):
        """Interval boundaries in normalised time ``s = (t - t0) / (tf - t0)`` in ``[0, 1]``."""
        return self._s.copy()

    def _set_times(self, tf):
        """Mesh and collocation times for the final time ``tf``."""
        p, sc = self.problem, self.scheme
        self.mesh = p.t0 + (tf - p.t0) * self._s
        self.mesh[-1] = tf
        self.h = np.diff(self.mesh)
        self._tc = self.mesh[:-1, None] + self.h[:, None] * sc.tau[None, 1:]  # (N, d)
        self.t_collocation = self._tc.ravel()

    # -- NLP -------------------------------------------------------------------------------
    def problem_part(self, name, build):
        """``build()`` for this problem and scheme, made once and kept on the problem: the
        SX Functions of one interval (its constraints, cost and their derivatives, the mesh
        error estimate) do not depend on the mesh, so the NLPs of other meshes of the same
        problem (refinement rounds, the certificate's coarser levels, a sweep's points)
        reuse them (:meth:`~ocp_chained.Problem.memo`)."""
        return self.problem.memo(("collocation", name, self.scheme.name, self.scheme.degree), build)

    def _interval_function(self):
        """SX Function of one interval: (xs, w, t_k, h_k, xd) -> (defects [+ continuity], cost, path)."""
        return self.problem_part("interval", self._make_interval_function)

    def _make_interval_function(self):
        p, sc = self.problem, self.scheme
        d, nx, nu, nxd = sc.degree, p.nx, p.nu, p.nxd
        xs = ca.SX.sym("xs", nx)
        w = ca.SX.sym("w", self._nw)
        tk = ca.SX.sym("tk")
        h = ca.SX.sym("h")
        xd = ca.SX.sym("xd", nxd * d)
        xc = ca.reshape(w[:nx * d], nx, d)
        uc = ca.reshape(w[nx * d:(nx + nu) * d], nu, d)
        X = ca.horzcat(xs, xc)
        g, q, path = [], 0, []
        for j in range(d):
            tj = tk + h * sc.tau[j + 1]
            fj = p.dynamics(tj, xc[:, j], uc[:, j], xd[j * nxd:(j + 1) * nxd])
            g.append(h * fj - ca.mtimes(X, ca.DM(sc.C[:, j])))
            q += sc.b[j] * p.lagrange(tj, xc[:, j], uc[:, j])
            if p.path is not None:
                path.append(p.path(tj, xc[:, j], uc[:, j]))
        if not sc.end_is_point:
            g.append(w[(nx + nu) * d:] - ca.mtimes(X, ca.DM(sc.D)))
        return ca.Function("interval", [xs, w, tk, h, xd], [ca.vertcat(*g), h * q, ca.vertcat(ca.SX(0, 1), *path)],
                           ["xs", "w", "tk", "h", "xd"], ["g", "q", "path"])

    def _build_nlp(self):
        p, N = self.problem, self.N
        nx = p.nx
        d = self.scheme.degree
        F = self._interval_function()
        V = ca.MX.sym("w", self._nw * N + (1 if p.free_time else 0))
        n_xd = p.nxd * d * N if p.uses_reference_state else 0
        nfix = int(self._fixed.sum())
        P = ca.MX.sym("p", nx + nfix + n_xd)
        W = ca.reshape(V[:self._nw * N], self._nw, N)
        tf = V[-1] if p.free_time else p.tf
        span = tf - p.t0
        end = self._end_rows()
        XS = ca.horzcat(P[:nx], W[end, :N - 1])
        XD = (ca.reshape(P[P.numel() - n_xd:], p.nxd * d, N) if n_xd
              else ca.DM.zeros(p.nxd * d, N))
        tk = p.t0 + span * ca.DM(self._s[:-1]).T
        hk = span * ca.DM(np.diff(self._s)).T
        cost, cons = self.problem_part("interval_parts", lambda: _split_interval(F))
        Q = cost.map(N)(XS, W, tk, hk, XD)
        G, PATH = cons.map(N)(XS, W, tk, hk, XD)
        XT = W[end, N - 1]
        terminal = [XT[np.flatnonzero(self._fixed).tolist()] - P[nx:nx + nfix]] if nfix else []
        if self._nh:
            terminal.append(p.terminal_constraints(tf, XT))
        g_terminal = ca.vertcat(ca.MX(0, 1), *terminal)
        g = ca.vertcat(ca.vec(G), g_terminal, ca.vec(PATH) if self._npath else ca.MX(0, 1))
        J = ca.sum2(Q) + self._terminal_cost(tf, XT)
        return {"x": V, "p": P, "f": J, "g": g, "W": W, "XS": XS, "XD": XD, "tf": tf, "XT": XT,
                "g_terminal": g_terminal}

    def _terminal_cost(self, tf, xT):
        """``1/2 x(T)' S x(T) + mayer(T, x(T)) + weight T`` (T the final time)."""
        p = self.problem
        J = 0
        if self._S is not None:
            J += 0.5 * ca.bilin(ca.DM(self._S), xT, xT)
        if p.mayer is not None:
            J += p.mayer(tf, xT)
        if p.time_weight:
            J += p.time_weight * tf
        return J

    def _constraint_bounds(self):
        n_eq = self._ng * self.N + int(self._fixed.sum()) + self._nh
        n_path = self._npath * self.scheme.degree * self.N
        return (np.concatenate([np.zeros(n_eq), np.full(n_path, -np.inf)]),
                np.zeros(n_eq + n_path))

    def _end_rows(self):
        """Rows of an interval's variable column holding its end state."""
        nx, d, nu = self.problem.nx, self.scheme.degree, self.problem.nu
        if self.scheme.end_is_point:
            return list(range(nx * (d - 1), nx * d))
        start = (nx + nu) * d
        return list(range(start, start + nx))

    def _layout_key(self):
        p, sc = self.problem, self.scheme
        digest = hashlib.sha1(self._s.tobytes()).hexdigest()[:16]
        return (f"{p.nx}x{p.nu}:{sc.name}:{sc.degree}:{self.N}:{self._fixed.tobytes().hex()}:"
                f"{self._nh}:{self._npath}:{p.free_time}:{digest}")

    def _pack(self, xc, uc, xe, tf=None):
        """Variable vector from (N, d, nx) states, (N, d, nu) controls, (N, nx) end states."""
        cols = [xc.reshape(self.N, -1), uc.reshape(self.N, -1)]
        if not self.scheme.end_is_point:
            cols.append(xe)
        w = np.concatenate(cols, axis=1).ravel()
        return np.append(w, self.problem.tf if tf is None else tf) if self.problem.free_time else w

    def _unpack(self, w):
        p, d, N = self.problem, self.scheme.degree, self.N
        W = np.asarray(w, dtype=float)[:N * self._nw].reshape(N, self._nw)
        xc = W[:, :p.nx * d].reshape(N, d, p.nx)
        uc = W[:, p.nx * d:(p.nx + p.nu) * d].reshape(N, d, p.nu)
        xe = xc[:, -1, :] if self.scheme.end_is_point else W[:, (p.nx + p.nu) * d:]
        return xc, uc, xe

    def _bounds(self):
        p, d, N = self.problem, self.scheme.degree, self.N
        tf_lo, tf_hi = p.tf_bounds if p.free_time else (None, None)
        lo = self._pack(np.broadcast_to(p.x_min, (N, d, p.nx)), np.broadcast_to(p.u_min, (N, d, p.nu)),
                        np.broadcast_to(p.x_min, (N, p.nx)), tf_lo)
        hi = self._pack(np.broadcast_to(p.x_max, (N, d, p.nx)), np.broadcast_to(p.u_max, (N, d, p.nu)),
                        np.broadcast_to(p.x_max, (N, p.nx)), tf_hi)
        return lo, hi

    # -- guesses ---------------------------------------------------------------------------
    def _default_guess(self, x0):
        p = self.problem
        target = np.clip(np.zeros(p.nx), p.x_min, p.x_max)
        if p.xf is not None:
            target = np.where(np.isnan(p.xf), target, p.xf)
        span = self.mesh[-1] - p.t0

        def line(t):
            s = ((t - p.t0) / span)[..., None]
            return np.clip(x0 + s * (target - x0), p.x_min, p.x_max)

        s = (self._tc - p.t0) / span
        phase = math.pi * (np.arange(p.nu) + 1) / (p.nu + 1)
        uc = GUESS_AMPLITUDE * np.sin(2 * math.pi * s[..., None] + phase)
        xc, xe = line(self._tc), line(self.mesh[1:])
        if p.guess is not None:  # the problem's [guess] replaces what it gives
            gx, gu = p.guess.map(s.size)(s.reshape(1, -1))
            ge = p.guess.map(self.N)(((self.mesh[1:] - p.t0) / span).reshape(1, -1))[0]
            if "x" in p.guess_keys:
                xc = np.clip(np.asarray(gx).T.reshape(xc.shape), p.x_min, p.x_max)
                xe = np.clip(np.asarray(ge).T, p.x_min, p.x_max)
            if "u" in p.guess_keys:
                uc = np.asarray(gu).T.reshape(uc.shape)
        return xc, np.clip(uc, p.u_min, p.u_max), xe

    def _guess_from(self, guess):
        p, N, d = self.problem, self.N, self.scheme.degree
        t_nodes = np.concatenate([self.t_collocation, self.mesh[1:]])
        if callable(guess):
            xg, ug = guess(self.t_collocation)
            xe, _ = guess(self.mesh[1:])
            xg, ug, xe = (np.asarray(a, dtype=float) for a in (xg, ug, xe))
            for arr, n, what in ((xg, p.nx, "x"), (ug, p.nu, "u"), (xe, p.nx, "x")):
                if arr.ndim != 2 or arr.shape[1] != n:
                    raise ValueError(f"guess: the callable must return (x, u) with shapes (len(t), "
                                     f"{p.nx}) and (len(t), {p.nu}); got {what} of shape {arr.shape}")
        else:
            if isinstance(guess, OptimalSolution):
                tg, xg0, ug0 = guess.t, guess.x, guess.u
            elif isinstance(guess, dict):
                try:
                    tg, xg0, ug0 = guess["t"], guess["x"], guess["u"]
                except KeyError as exc:
                    raise ValueError(f"guess: missing key {exc.args[0]!r}; expected t, x, u") from None
            elif isinstance(guess, (tuple, list)) and len(guess) == 3:
                tg, xg0, ug0 = guess
            else:
                raise ValueError("guess: expected None, an OptimalSolution, (t, x, u) arrays, a dict "
                                 "with t, x, u, or a callable t -> (x, u)")
            xall = _interp(tg, xg0, t_nodes, "guess.x")
            ug = _interp(tg, ug0, self.t_collocation, "guess.u")
            if xall.shape[1] != p.nx or ug.shape[1] != p.nu:
                raise ValueError(f"guess: expected {p.nx} state and {p.nu} input columns, got "
                                 f"{xall.shape[1]} and {ug.shape[1]}")
            xg, xe = xall[:N * d], xall[N * d:]
        return xg.reshape(N, d, p.nx), ug.reshape(N, d, p.nu), xe

    # -- solving ---------------------------------------------------------------------------
    def solve(self, x0=None, guess=None, warm_start=None):
        """Solve the NLP.

        Parameters
        ----------
        x0 : array_like, optional
            Initial state (default: the problem's).
        guess : optional
            Initial guess: an :class:`OptimalSolution`, ``(t, x, u)`` arrays (rows are
            times) or a dict with those keys (interpolated linearly), or a callable
            ``t -> (x, u)`` taking an array of times and returning arrays with rows = times.
            For a free final time, the guess's last time is the guess of ``tf``.
            Default: see the module docstring.
        warm_start : OptimalSolution, optional
            A solution of an NLP with the same layout (problem dimensions, scheme, degree,
            mesh): its primal and dual values start Ipopt (``warm_start_init_point``).

        Returns
        -------
        OptimalSolution
            ``status`` is ``"optimal"`` when Ipopt converged and the mesh error estimate
            (:mod:`ocp_chained.optimal.mesh`) meets ``settings.tolerance``,
            ``"mesh_unresolved"`` when Ipopt converged but the estimate is above it, and
            Ipopt's return status otherwise.
        """
        p = self.problem
        x0 = self.initial_state(x0)
        args = self.nlp_arguments(x0)
        lbx, ubx = args["lbx"], args["ubx"]
        solver = self._cold
        if warm_start is not None:
            if guess is not None:
                raise ValueError("guess: give either guess or warm_start, not both")
            nlp = getattr(warm_start, "nlp", None) or {}
            if nlp.get("layout") != self._layout:
                raise ValueError("warm_start: the solution comes from an NLP with another layout "
                                 "(dimensions, scheme, degree or mesh); pass it as guess= instead")
            args.update(x0=nlp["x"], lam_x0=nlp["lam_x"], lam_g0=nlp["lam_g"])
            solver = self._warm_solver()
        else:
            tf_guess = p.tf
            if p.free_time and isinstance(guess, OptimalSolution):
                tf_guess = float(np.clip(guess.t[-1], *p.tf_bounds))
            self._set_times(tf_guess)
            parts = self._default_guess(x0) if guess is None else self._guess_from(guess)
            args["x0"] = np.clip(self._pack(*parts, tf_guess), lbx, ubx)
        start = time.perf_counter()
        out = solver(*(args.get(name, 0.0) for name in solver.fn.name_in()))
        res = {name: v.ravel() for name, v in zip(solver.fn.name_out(), out)}
        res["f"] = float(res["f"][0])
        solve_time = time.perf_counter() - start
        stats = solver.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        return self._solution(res, x0, ipopt_status, int(stats.get("iter_count", 0)), solve_time)

    def kkt_residual(self):
        """The assembled KKT residual Function ``(x, p, lam_f, lam_g) -> (grad_lag_x, g, f)``
        (:func:`~ocp_chained.optimal.derivatives.assembled_kkt_residual`), made at the first
        call; only with the assembled derivatives."""
        if self.derivative_functions is None:
            raise ValueError("kkt_residual: needs the assembled derivatives (derivatives='assembled', expand=False)")
        if self._kkt_residual is None:
            start = time.perf_counter()
            self._kkt_residual = assembled_kkt_residual(self, self._graph)
            self.build_time += time.perf_counter() - start
        return self._kkt_residual

    def initial_state(self, x0=None):
        """``x0`` as a checked array (default: the problem's initial state)."""
        p = self.problem
        x0 = p.x0 if x0 is None else as_floats(x0, "x0").ravel()
        if x0.shape != (p.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0: expected {p.nx} finite numbers, got {x0!r}")
        return x0

    def nlp_arguments(self, x0):
        """The NLP's parameter vector and bounds for the initial state ``x0``: ``{p, lbx,
        ubx, lbg, ubg}`` (``x0``, the fixed final-state components, the reference samples)."""
        p = self.problem
        params = [x0, p.xf[self._fixed] if self._fixed.any() else np.zeros(0)]
        if p.uses_reference_state:
            params.append(self._xdc.reshape(self.N, -1).ravel())
        return {"p": np.concatenate(params), **self._nlp_bounds}

    def _warm_solver(self):
        if self._warm is None:
            start = time.perf_counter()
            self._warm = FastFunction(ca.nlpsol("collocation_warm", "ipopt", self._nlp,
                                                {**self._opts, **_WARM_OPTIONS}))
            self.build_time += time.perf_counter() - start
        return self._warm

    def _terminal_costate(self):
        """``(T, x(T), eta, nu) -> (lam(T), d/dT)`` of the terminal Lagrangian
        ``terminal cost + eta'x(T) + nu'h(T, x(T))`` (eta: the final-state multipliers)."""
        p, nx = self.problem, self.problem.nx
        T, xT = ca.SX.sym("T"), ca.SX.sym("xT", nx)
        eta, nu = ca.SX.sym("eta", nx), ca.SX.sym("nu", self._nh)
        ell = self._terminal_cost(T, xT) + ca.dot(eta, xT)
        if self._nh:
            ell += ca.dot(nu, p.terminal_constraints(T, xT))
        return ca.Function("lam_T", [T, xT, eta, nu], [ca.gradient(ell, xT), ca.gradient(ell, T)])

    def _solution(self, res, x0, ipopt_status, iterations, solve_time, method="ipopt"):
        """The OptimalSolution of the NLP point ``res`` (``x``, ``lam_x``, ``lam_g``, ``f``), found
        by ``method`` (``"ipopt"``: converged when ``ipopt_status`` says so; ``"newton"``:
        optimal/continuation.py, converged)."""
        p, sc, N = self.problem, self.scheme, self.N
        d, nx = sc.degree, p.nx
        w = res["x"]
        tf = float(w[-1]) if p.free_time else p.tf
        self._set_times(tf)
        lam_g, lam_x = res["lam_g"], res["lam_x"]
        xc, uc, xe = self._unpack(w)
        violation = _bound_violation(p, xc, uc, xe)
        if violation:  # Ipopt's last step may cross a bound by round-off: report the bounded point
            w = np.clip(w, self._nlp_bounds["lbx"], self._nlp_bounds["ubx"])
            xc, uc, xe = self._unpack(w)
        LG = lam_g[:self._ng * N].reshape(N, self._ng)
        mu = LG[:, :nx * d].reshape(N, d, nx)
        nu_cont = None if sc.end_is_point else LG[:, nx * d:]
        x_mesh = np.vstack([x0, xe])
        k = self._ng * N
        eta = np.zeros(nx)
        eta[self._fixed] = lam_g[k:k + int(self._fixed.sum())]
        k += int(self._fixed.sum())
        nu_h = lam_g[k:k + self._nh]
        lam_T, dT = (np.asarray(v).ravel() for v in self._lam_T(tf, x_mesh[-1], eta, nu_h))
        lam_c, lam_mesh = costates_from_multipliers(sc, mu, nu_cont, lam_T)
        # controls where the NLP does not define them (t0; Legendre interval ends): the
        # control polynomial there, projected onto the input bounds
        u0 = np.clip(sc.E0 @ uc[0], p.u_min, p.u_max)
        ue = np.clip(np.einsum("j,kjn->kn", sc.E1, uc), p.u_min, p.u_max)
        x_scale = np.max(np.abs(np.vstack([x_mesh, xc.reshape(N * d, nx)])), axis=0)
        errors = self._estimator(self.mesh, x_mesh[:-1], xc, uc, x_scale)
        grid = {"h": self.h, "tc": self.t_collocation, "xc": xc.reshape(N * d, nx),
                "uc": uc.reshape(N * d, p.nu), "xdc": self._xdc, "tm": self.mesh, "xm": x_mesh,
                "um": np.vstack([u0, ue]), "xdm": self._xdm, "fixed": self._fixed,
                "lam_x_states": lam_x[:N * self._nw].reshape(N, self._nw)[:, :nx * d].reshape(N, d, nx),
                "cost": res["f"], "dT": float(dT[0]) if p.free_time else None}
        pmp, H = self._pmp.summary(sc, grid, lam_c, lam_mesh)
        estimate = max(float(errors.max()), violation / (1.0 + float(np.max(x_scale))))
        reason = ""
        if ipopt_status == "Solve_Succeeded" or method == "newton":
            status = "optimal" if estimate <= self.settings.tolerance else "mesh_unresolved"
            if status == "mesh_unresolved":
                k = int(np.argmax(errors))
                reason = (f"the mesh error estimate {estimate:.2e} exceeds the tolerance "
                          f"{self.settings.tolerance:.1e} (worst on [{self.mesh[k]:.6g}, {self.mesh[k + 1]:.6g}])")
        else:
            status = ipopt_status
        second_order = None
        if status == "optimal" and method == "ipopt":  # (the Newton continuation checks its own)
            if self._conditions is None:
                self._conditions = OptimalityConditions(self._solver, self.settings.tolerance, self.derivative_functions)
            second_order = self._conditions.check(w, self.nlp_arguments(x0)["p"], lam_g, lam_x, self._nlp_bounds)
            if second_order["verdict"] == "fail":
                status, reason = "check_failed", second_order["reason"]
        if sc.end_is_point:
            t = np.concatenate([[p.t0], self.t_collocation])
            x = np.vstack([x0, xc.reshape(N * d, nx)])
            u = np.vstack([u0, uc.reshape(N * d, p.nu)])
            lam = np.vstack([lam_mesh[0], lam_c.reshape(N * d, nx)])
        else:
            t = np.concatenate([[p.t0], np.column_stack([self._tc, self.mesh[1:]]).ravel()])
            x = np.vstack([x0, np.concatenate([xc, xe[:, None]], axis=1).reshape(-1, nx)])
            u = np.vstack([u0, np.concatenate([uc, ue[:, None]], axis=1).reshape(-1, p.nu)])
            lam = np.vstack([lam_mesh[0], np.concatenate([lam_c, lam_mesh[1:, None]], axis=1)
                             .reshape(-1, nx)])
        mesh_error = {"estimate": estimate, "tolerance": self.settings.tolerance,
                      "refers_to": "max over intervals and states of |x(t) - x0_k - ∫ f| / (1 + max|x_i|) "
                                   "between collocation points (optimal/mesh.py)",
                      "worst_interval": [float(self.mesh[int(np.argmax(errors))]),
                                         float(self.mesh[int(np.argmax(errors)) + 1])],
                      "bound_violation": violation, "intervals": errors}  # violation: before clipping
        return OptimalSolution(
            problem=p.name, status=status, cost=res["f"], t=t, x=x, u=u, lam=lam,
            iterations=iterations, build_time=self.build_time, solve_time=solve_time,
            mesh={"N": N, "degree": d, "scheme": sc.name}, mesh_points=self.mesh.copy(),
            x_mesh=x_mesh, lam_mesh=lam_mesh, pmp=pmp, hamiltonian=H,
            t_collocation=self.t_collocation.copy(), settings=self.settings.to_dict(),
            nlp={"x": w, "lam_x": lam_x, "lam_g": lam_g, "layout": self._layout},
            ipopt_status=ipopt_status, mesh_error=mesh_error, tf=tf, status_reason=reason, method=method,
            optimality=second_order)


def estimated_memory(problem, degree, N):
    """Bytes a solve of ``N`` intervals needs, about: 130 MB of libraries plus about 600 bytes
    per collocation point and squared point size (measured: car_tracking needs 182 MB at
    N = 800 and 497 MB at N = 6400, Radau degree 3)."""
    width = problem.nx + problem.nu + (0 if problem.path is None else problem.path.size1_out(0))
    return 130e6 + 600.0 * N * degree * width ** 2


def check_memory(problem, degree, N, field="mesh.N"):
    """Refuse (ValueError naming ``field``) a solve estimated above 80 % of this machine's memory."""
    need = estimated_memory(problem, degree, N)
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):  # not a POSIX system that says: no check
        return need
    if need > 0.8 * have:
        raise ValueError(f"{field}: {N} intervals of degree {degree} with {problem.nx} states and {problem.nu} "
                         f"inputs need about {need / 2**30:.1f} GiB, beyond this machine's "
                         f"{have / 2**30:.1f} GiB; use fewer intervals (or mesh refinement)")
    return need


def _bound_violation(p, xc, uc, xe):
    """Largest violation of a state or input bound at the NLP's points (0 when they hold)."""
    worst = 0.0
    for arr, lo, hi in ((xc, p.x_min, p.x_max), (xe, p.x_min, p.x_max), (uc, p.u_min, p.u_max)):
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            continue
        worst = max(worst, float(np.max(np.maximum(arr - hi, 0.0), initial=0.0)),
                    float(np.max(np.maximum(lo - arr, 0.0), initial=0.0)))
    return worst


def mesh_convergence(collocation, solution, refinements=2, x0=None, expand=False, coarser=True):
    """Solve on bisected or merged meshes and estimate the discretisation error of ``solution``.

    With ``coarser`` (the default, the cheap certificate) every pair of neighbouring
    intervals of ``collocation.mesh`` is merged ``refinements`` times (``N/2, N/4, ...``):
    those solves cost a fraction of the one certified. Otherwise every interval is halved
    (``2N, 4N, ...``: a check at the cost of larger solves). Each level starts from the
    solution it is nearest to; the points of the coarser of two levels are points of the
    finer one, so states are compared there.

    Parameters
    ----------
    collocation : Collocation
        The NLP that produced ``solution``.
    solution : OptimalSolution
    refinements : int, default 2
        Number of merges or bisections (at least 1; 2 are needed for an observed order).
    x0 : array_like, optional
        Initial state used for ``solution`` (default: the problem's).
    expand : bool, default False
    coarser : bool, default True
        Merge (``N/2, N/4``) rather than bisect (``2N, 4N``).

    Returns
    -------
    dict
        ``levels`` ("coarser" or "finer"); ``N``, ``cost``, ``status`` (lists, from the
        coarsest mesh to the finest); ``cost_diff`` (``|J_k - J_k+1|``) and ``state_diff``
        (max over the coarser level's mesh points and the components) of consecutive
        levels; ``observed_order`` (``log2`` of the ratio of the last two cost differences,
        reported only in the asymptotic range: between 0.5 and the scheme's cost order + 1,
        else ``None`` with ``order_verdict`` "not asymptotic", "round-off" (a difference
        below ``1e3 eps max(1, |J|)``) or "too few meshes") and ``state_order`` /
        ``state_order_verdict`` (the same for the state differences);
        ``error_estimate``: the estimated ``|J_N - J*|`` of ``solution`` itself (``N`` its
        mesh), ``relative_error_estimate`` (divided by ``|J_N|``), ``state_error_estimate``,
        and ``estimate`` saying how: for coarser levels "Richardson" (``|J_N/2 - J_N| /
        (2^q - 1)`` with the observed order ``q``) or "bound" (``|J_N/2 - J_N|`` itself,
        when no order is observed); for finer levels "finer mesh" (``|J_N - J_2N|``).
        "not asymptotic" usually means the differences are set by the solver tolerance,
        not by the mesh. A problem with a continuum of optima (chained steering: the
        phase of the optimal circle is free) gives meaningless state differences and orders.
    """
    if not isinstance(refinements, int) or isinstance(refinements, bool) or refinements < 1:
        raise ValueError(f"convergence: expected a number of refinements >= 1, got {refinements!r}")
    p = collocation.problem
    meshes = [collocation.normalised_mesh]
    for _ in range(refinements):
        sn = meshes[-1]
        if coarser:
            if sn.size < 3:
                break
            merged = sn[::2]
            meshes.append(merged if merged[-1] == sn[-1] else np.append(merged, sn[-1]))
        else:
            check_memory(p, collocation.scheme.degree, 2 * (sn.size - 1), "convergence")
            meshes.append(np.sort(np.concatenate([sn, 0.5 * (sn[:-1] + sn[1:])])))
    if len(meshes) < 2:
        return {"status": "skipped", "reason": f"a mesh of {collocation.N} interval(s) has no coarser level"}
    levels = [solution]
    for sn in meshes[1:]:
        other = Collocation(p, collocation.settings, mesh=p.t0 + (p.tf - p.t0) * sn, expand=expand,
                            derivatives=collocation.derivatives)
        levels.append(other.solve(x0=x0, guess=levels[-1] if not coarser else solution))
    if coarser:  # coarsest first, like the finer levels
        levels, meshes = levels[::-1], meshes[::-1]
    costs = [s.cost for s in levels]
    cost_diff = [abs(a - b) for a, b in zip(costs, costs[1:])]
    state_diff = []
    for (a, sa), (b, sb) in zip(zip(levels, meshes), zip(levels[1:], meshes[1:])):
        at = np.searchsorted(sb, sa)  # the coarser level's mesh points among the finer one's
        state_diff.append(float(np.max(np.abs(a.x_mesh - b.x_mesh[at]))))
    level = 1e3 * np.finfo(float).eps  # round-off level
    floor = level * max(1.0, abs(costs[-1]))
    xfloor = level * max(1.0, float(np.max(np.abs(solution.x))))

    sc = collocation.scheme
    top = 2 * sc.degree - (1 if sc.name == "radau" else 0)  # the scheme's cost order

    def order(diffs, tiny):
        """(order, verdict): an order only when the differences are in the asymptotic range."""
        if len(diffs) < 2:
            return None, "too few meshes"
        if diffs[-1] <= tiny or diffs[-2] <= tiny:
            return None, "round-off"
        rate = float(np.log2(diffs[-2] / diffs[-1]))
        if not 0.5 <= rate <= top + 1.0:
            return None, "not asymptotic"
        return rate, "asymptotic"

    cost_order, cost_verdict = order(cost_diff, floor)
    state_order, state_verdict = order(state_diff, xfloor)
    if not coarser:
        error, how, xerror = cost_diff[0], "finer mesh", state_diff[0]
    elif cost_order is not None:  # Richardson: J_N/2 - J_N = (2^q - 1)(J_N - J*) asymptotically
        error, how = cost_diff[-1] / (2.0 ** cost_order - 1.0), "Richardson"
        xerror = state_diff[-1] / (2.0 ** state_order - 1.0) if state_order is not None else state_diff[-1]
    else:
        error, how, xerror = cost_diff[-1], "bound", state_diff[-1]
    J = solution.cost
    return {
        "levels": "coarser" if coarser else "finer",
        "N": [int(s.mesh["N"]) for s in levels],
        "cost": costs,
        "status": [s.status for s in levels],
        "cost_diff": cost_diff,
        "state_diff": state_diff,
        "error_estimate": error,
        "relative_error_estimate": error / abs(J) if J else None,
        "state_error_estimate": xerror,
        "estimate": how,
        "observed_order": cost_order,
        "order_verdict": cost_verdict,
        "state_order": state_order,
        "state_order_verdict": state_verdict,
    }
