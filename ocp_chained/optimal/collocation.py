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
``Function.map(N)`` inside an MX graph; CasADi differentiates the small SX function (exact
Jacobian and Hessian) and Ipopt (MUMPS) solves. Expanding the whole NLP to SX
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
reports the problem infeasible (a test checks this).
"""
from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..presets import resolve_settings
from .pmp import PMPCheck, costates_from_multipliers
from .solution import OptimalSolution

__all__ = ["CollocationScheme", "Collocation", "mesh_convergence", "GUESS_AMPLITUDE"]

GUESS_AMPLITUDE = 0.1
"""Amplitude of the default control guess (see the module docstring)."""

# Ipopt options of the warm-started solver: start from the given primal-dual point and do
# not push it back into the interior.
_WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                 "ipopt.warm_start_slack_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                 "ipopt.mu_init": 1e-6}


def _lagrange(nodes, r):
    """The Lagrange basis polynomial of ``nodes`` that is 1 at ``nodes[r]``."""
    p = np.poly1d([1.0])
    for s, node in enumerate(nodes):
        if s != r:
            p *= np.poly1d([1.0, -node]) / (nodes[r] - node)
    return p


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
        """Build the scheme ``name`` ("radau" or "legendre") of ``degree`` points."""
        d = int(degree)
        pts = np.array(ca.collocation_points(d, name))
        tau = np.append(0.0, pts)
        state = [_lagrange(tau, r) for r in range(d + 1)]
        ctrl = [_lagrange(pts, j) for j in range(d)]
        C = np.array([np.polyder(p)(pts) for p in state])
        D = np.array([p(1.0) for p in state])
        b = np.array([np.polyint(p)(1.0) for p in ctrl])
        if name == "radau":  # exact values where the basis is exact
            D = np.eye(d + 1)[d]
        return cls(name, d, tau, C, D, b, np.array([p(0.0) for p in ctrl]),
                   np.array([p(1.0) for p in ctrl]))

    @property
    def end_is_point(self):
        """Whether the last collocation point is the interval end (Radau)."""
        return self.name == "radau"


def _check_mesh(mesh, problem):
    mesh = np.asarray(mesh, dtype=float)
    if mesh.ndim != 1 or mesh.size < 2 or not np.all(np.isfinite(mesh)):
        raise ValueError("mesh: expected a 1-D array of at least 2 finite interval boundaries")
    if np.any(np.diff(mesh) <= 0):
        raise ValueError("mesh: boundaries must be strictly increasing")
    span = problem.tf - problem.t0
    if abs(mesh[0] - problem.t0) > 1e-12 * span or abs(mesh[-1] - problem.tf) > 1e-12 * span:
        raise ValueError(f"mesh: must start at t0 = {problem.t0:g} and end at tf = {problem.tf:g}")
    mesh[0], mesh[-1] = problem.t0, problem.tf
    return mesh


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

    Attributes
    ----------
    scheme : CollocationScheme
    mesh : ndarray, shape (N+1,)
    N : int
    t_collocation : ndarray, shape (N*d,)
    build_time : float
        Seconds spent building graphs and solvers so far.
    """

    def __init__(self, problem, settings=None, mesh=None, *, verbose=False, expand=False):
        start = time.perf_counter()
        self.problem = problem
        self.settings = settings if settings is not None else resolve_settings(problem)
        s = self.settings
        self.scheme = sc = CollocationScheme.make(s.scheme, s.degree)
        self.mesh = (np.linspace(problem.t0, problem.tf, s.N + 1) if mesh is None
                     else _check_mesh(mesh, problem))
        self.N = N = self.mesh.size - 1
        self.h = np.diff(self.mesh)
        d, nx, nu = sc.degree, problem.nx, problem.nu
        self._tc = self.mesh[:-1, None] + self.h[:, None] * sc.tau[None, 1:]  # (N, d)
        self.t_collocation = self._tc.ravel()
        self._S = problem.terminal_weight()
        if problem.uses_reference_state:
            self._xdc = problem.reference_state(self.t_collocation)
            self._xdm = problem.reference_state(self.mesh)
        else:
            self._xdc = np.zeros((N * d, problem.nxd))
            self._xdm = np.zeros((N + 1, problem.nxd))
        self._nw = nx * d + nu * d + (0 if sc.end_is_point else nx)
        self._ng = nx * d + (0 if sc.end_is_point else nx)
        self._opts = {**s.ipopt_options(verbose), "expand": bool(expand), "error_on_fail": False}
        self._nlp = self._build_nlp()
        self._solver = ca.nlpsol("collocation", "ipopt", self._nlp, self._opts)
        self._solver_warm = None
        self._pmp = PMPCheck(problem, N, d)
        self._layout = self._layout_key()
        self.build_time = time.perf_counter() - start

    # -- NLP -------------------------------------------------------------------------------
    def _interval_function(self):
        """SX Function of one interval: (xs, w, t_k, h_k, xd) -> (defects [+ continuity], cost)."""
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
        g, q = [], 0
        for j in range(d):
            fj = p.dynamics(tk + h * sc.tau[j + 1], xc[:, j], uc[:, j], xd[j * nxd:(j + 1) * nxd])
            g.append(h * fj - ca.mtimes(X, ca.DM(sc.C[:, j])))
            q += sc.b[j] * p.running_cost(xc[:, j], uc[:, j])
        if not sc.end_is_point:
            g.append(w[(nx + nu) * d:] - ca.mtimes(X, ca.DM(sc.D)))
        return ca.Function("interval", [xs, w, tk, h, xd], [ca.vertcat(*g), h * q],
                           ["xs", "w", "tk", "h", "xd"], ["g", "q"])

    def _build_nlp(self):
        p, N = self.problem, self.N
        nx = p.nx
        d = self.scheme.degree
        F = self._interval_function()
        V = ca.MX.sym("w", self._nw * N)
        n_xd = p.nxd * d * N if p.uses_reference_state else 0
        P = ca.MX.sym("p", nx + (nx if p.xf is not None else 0) + n_xd)
        W = ca.reshape(V, self._nw, N)
        end = self._end_rows()
        XS = ca.horzcat(P[:nx], W[end, :N - 1])
        XD = (ca.reshape(P[P.numel() - n_xd:], p.nxd * d, N) if n_xd
              else ca.DM.zeros(p.nxd * d, N))
        G, Q = F.map(N)(XS, W, ca.DM(self.mesh[:-1]).T, ca.DM(self.h).T, XD)
        XT = W[end, N - 1]
        g = [ca.vec(G)]
        if p.xf is not None:
            g.append(XT - P[nx:2 * nx])
        J = ca.sum2(Q)
        if self._S is not None:
            J += 0.5 * ca.bilin(ca.DM(self._S), XT, XT)
        return {"x": V, "p": P, "f": J, "g": ca.vertcat(*g)}

    def _end_rows(self):
        """Rows of an interval's variable column holding its end state."""
        nx, d, nu = self.problem.nx, self.scheme.degree, self.problem.nu
        if self.scheme.end_is_point:
            return list(range(nx * (d - 1), nx * d))
        start = (nx + nu) * d
        return list(range(start, start + nx))

    def _layout_key(self):
        p, sc = self.problem, self.scheme
        digest = hashlib.sha1(self.mesh.tobytes()).hexdigest()[:16]
        return f"{p.nx}x{p.nu}:{sc.name}:{sc.degree}:{self.N}:{p.xf is not None}:{digest}"

    def _pack(self, xc, uc, xe):
        """Variable vector from (N, d, nx) states, (N, d, nu) controls, (N, nx) end states."""
        cols = [xc.reshape(self.N, -1), uc.reshape(self.N, -1)]
        if not self.scheme.end_is_point:
            cols.append(xe)
        return np.concatenate(cols, axis=1).ravel()

    def _unpack(self, w):
        p, d, N = self.problem, self.scheme.degree, self.N
        W = np.asarray(w, dtype=float).reshape(N, self._nw)
        xc = W[:, :p.nx * d].reshape(N, d, p.nx)
        uc = W[:, p.nx * d:(p.nx + p.nu) * d].reshape(N, d, p.nu)
        xe = xc[:, -1, :] if self.scheme.end_is_point else W[:, (p.nx + p.nu) * d:]
        return xc, uc, xe

    def _bounds(self):
        p, d, N = self.problem, self.scheme.degree, self.N
        lo = self._pack(np.broadcast_to(p.x_min, (N, d, p.nx)), np.broadcast_to(p.u_min, (N, d, p.nu)),
                        np.broadcast_to(p.x_min, (N, p.nx)))
        hi = self._pack(np.broadcast_to(p.x_max, (N, d, p.nx)), np.broadcast_to(p.u_max, (N, d, p.nu)),
                        np.broadcast_to(p.x_max, (N, p.nx)))
        return lo, hi

    # -- guesses ---------------------------------------------------------------------------
    def _default_guess(self, x0):
        p = self.problem
        target = p.xf if p.xf is not None else np.clip(np.zeros(p.nx), p.x_min, p.x_max)
        span = p.tf - p.t0

        def line(t):
            s = ((t - p.t0) / span)[..., None]
            return np.clip(x0 + s * (target - x0), p.x_min, p.x_max)

        s = (self._tc - p.t0) / span
        phase = math.pi * (np.arange(p.nu) + 1) / (p.nu + 1)
        uc = GUESS_AMPLITUDE * np.sin(2 * math.pi * s[..., None] + phase)
        return line(self._tc), np.clip(uc, p.u_min, p.u_max), line(self.mesh[1:])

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
            Default: see the module docstring.
        warm_start : OptimalSolution, optional
            A solution of an NLP with the same layout (problem dimensions, scheme, degree,
            mesh): its primal and dual values start Ipopt (``warm_start_init_point``).

        Returns
        -------
        OptimalSolution
        """
        p = self.problem
        x0 = p.x0 if x0 is None else np.asarray(x0, dtype=float).ravel()
        if x0.shape != (p.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0: expected {p.nx} finite numbers, got {x0!r}")
        params = [x0] + ([p.xf] if p.xf is not None else [])
        if p.uses_reference_state:
            params.append(self._xdc.reshape(self.N, -1).ravel())
        lbx, ubx = self._bounds()
        args = {"p": np.concatenate(params), "lbx": lbx, "ubx": ubx, "lbg": 0.0, "ubg": 0.0}
        solver = self._solver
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
            parts = self._default_guess(x0) if guess is None else self._guess_from(guess)
            args["x0"] = np.clip(self._pack(*parts), lbx, ubx)
        start = time.perf_counter()
        res = solver(**args)
        solve_time = time.perf_counter() - start
        stats = solver.stats()
        status = "optimal" if stats.get("return_status") == "Solve_Succeeded" else \
            str(stats.get("return_status", "unknown"))
        return self._solution(res, x0, status, int(stats.get("iter_count", 0)), solve_time)

    def _warm_solver(self):
        if self._solver_warm is None:
            start = time.perf_counter()
            self._solver_warm = ca.nlpsol("collocation_warm", "ipopt", self._nlp,
                                          {**self._opts, **_WARM_OPTIONS})
            self.build_time += time.perf_counter() - start
        return self._solver_warm

    def _solution(self, res, x0, status, iterations, solve_time):
        p, sc, N = self.problem, self.scheme, self.N
        d, nx = sc.degree, p.nx
        w = np.asarray(res["x"]).ravel()
        lam_g = np.asarray(res["lam_g"]).ravel()
        xc, uc, xe = self._unpack(w)
        LG = lam_g[:self._ng * N].reshape(N, self._ng)
        mu = LG[:, :nx * d].reshape(N, d, nx)
        nu_cont = None if sc.end_is_point else LG[:, nx * d:]
        x_mesh = np.vstack([x0, xe])
        lam_T = np.zeros(nx) if self._S is None else self._S @ x_mesh[-1]
        if p.xf is not None:
            lam_T = lam_T + lam_g[self._ng * N:]
        lam_c, lam_mesh = costates_from_multipliers(sc, mu, nu_cont, lam_T)
        u0 = sc.E0 @ uc[0]
        ue = np.einsum("j,kjn->kn", sc.E1, uc)  # control polynomials at the interval ends
        grid = {"h": self.h, "tc": self.t_collocation, "xc": xc.reshape(N * d, nx),
                "uc": uc.reshape(N * d, p.nu), "xdc": self._xdc, "tm": self.mesh, "xm": x_mesh,
                "um": np.vstack([u0, ue]), "xdm": self._xdm}
        pmp, H = self._pmp.summary(sc, grid, lam_c, lam_mesh)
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
        return OptimalSolution(
            problem=p.name, status=status, cost=float(res["f"]), t=t, x=x, u=u, lam=lam,
            iterations=iterations, build_time=self.build_time, solve_time=solve_time,
            mesh={"N": N, "degree": d, "scheme": sc.name}, mesh_points=self.mesh.copy(),
            x_mesh=x_mesh, lam_mesh=lam_mesh, pmp=pmp, hamiltonian=H,
            t_collocation=self.t_collocation.copy(), settings=self.settings.to_dict(),
            nlp={"x": w, "lam_x": np.asarray(res["lam_x"]).ravel(), "lam_g": lam_g,
                 "layout": self._layout})


def mesh_convergence(collocation, solution, refinements=2, x0=None, expand=False):
    """Solve on meshes refined by bisection and estimate the discretisation error.

    Every interval of ``collocation.mesh`` is halved ``refinements`` times (``N, 2N, 4N,
    ...``); each level starts from the previous level's solution. The coarse mesh points
    are mesh points of every finer mesh, so states are compared there.

    Parameters
    ----------
    collocation : Collocation
        The NLP that produced ``solution``.
    solution : OptimalSolution
    refinements : int, default 2
        Number of bisections (at least 1; 2 are needed for an observed order).
    x0 : array_like, optional
        Initial state used for ``solution`` (default: the problem's).
    expand : bool, default False

    Returns
    -------
    dict
        ``N`` (list), ``cost`` (list), ``status`` (list), ``cost_diff`` (``|J_k - J_k+1|``),
        ``state_diff`` (max over the coarse mesh points and components of the state
        difference between consecutive levels), ``error_estimate`` (``|J_N - J_2N|``, the
        estimate for ``solution``), ``relative_error_estimate``, ``state_error_estimate``,
        ``observed_order`` (``log2`` of the ratio of the last two cost differences; ``None``
        with fewer than two differences or when one is at round-off level,
        ``1e3 eps max(1, |J|)``) and ``state_order`` (the same for the state differences).
        An order near zero or negative means the differences are set by the solver
        tolerance, not by the mesh (the mesh is already converged to that level). A problem
        with a continuum of optima (chained steering: the phase of the optimal circle is
        free) gives meaningless state differences and state orders.
    """
    if not isinstance(refinements, int) or isinstance(refinements, bool) or refinements < 1:
        raise ValueError(f"convergence: expected a number of refinements >= 1, got {refinements!r}")
    levels = [solution]
    mesh = collocation.mesh
    for _ in range(refinements):
        mesh = np.sort(np.concatenate([mesh, 0.5 * (mesh[:-1] + mesh[1:])]))
        fine = Collocation(collocation.problem, collocation.settings, mesh=mesh, expand=expand)
        levels.append(fine.solve(x0=x0, guess=levels[-1]))
    N0 = collocation.N
    costs = [s.cost for s in levels]
    cost_diff = [abs(a - b) for a, b in zip(costs, costs[1:])]
    state_diff = []
    for i, (a, b) in enumerate(zip(levels, levels[1:])):
        # level i has N0 2^i intervals; the coarse points are every 2^(i+1)-th of level i+1
        state_diff.append(float(np.max(np.abs(a.x_mesh[::2 ** i] - b.x_mesh[::2 ** (i + 1)]))))
    level = 1e3 * np.finfo(float).eps  # round-off level
    floor = level * max(1.0, abs(costs[-1]))
    xfloor = level * max(1.0, float(np.max(np.abs(solution.x))))

    def order(diffs, tiny):
        if len(diffs) < 2 or diffs[-1] <= tiny or diffs[-2] <= tiny:
            return None
        return float(np.log2(diffs[-2] / diffs[-1]))

    return {
        "N": [N0 * 2 ** i for i in range(len(levels))],
        "cost": costs,
        "status": [s.status for s in levels],
        "cost_diff": cost_diff,
        "state_diff": state_diff,
        "error_estimate": cost_diff[0],
        "relative_error_estimate": cost_diff[0] / abs(costs[0]) if costs[0] else None,
        "state_error_estimate": state_diff[0],
        "observed_order": order(cost_diff, floor),
        "state_order": order(state_diff, xfloor),
    }
