"""Differential and algebraic Riccati equations of the nominal linear (error) system.

[NearOpt] Lemma 3, eqs. 23-32:

* the state-independent Riccati equation (eq. 26) / DRE (eq. 28)
  ``P' = -(P A + A' P - P B R^{-1} B' P + M)``, ``M = C' Q C`` (our ``Q`` is already the
  state weight ``C' Q_y C``), integrated **backward** from a terminal ``P(T)``; for
  periodic data, period by period until ``P(t) = P(t + T_per)``;
* for the chained Lie-group error system the block structure (eq. 27)
  ``P = diag(p1, P2(t))`` with ``p1 = sqrt(q1 r1)`` and ``P2`` from the DRE of the nominal
  subsystem (eq. 11): ``A2 = u1d(t) A*``, ``B2``, ``q2 C2' C2``, ``r2``;
* the algebraic Riccati equation of time-invariant data.

The DRE is integrated in symmetric-vectorised form (the upper triangle of P), so P is
symmetric by construction. Where the data are CasADi (the nominal systems of
:mod:`ocp_chained.ltv` always are) it is compiled: one CVODES integrator (Adams-Moulton,
Newton with the exact Jacobian; :func:`~ocp_chained.dense.cvodes_options`) in reversed time
``s = t_hi - t``, with the reference state ``x_d`` the matrices depend on carried in the
same ODE, and the whole output grid in one call; Python
only sets up. ``P(t)`` between the grid points is the quintic Hermite interpolant of ``P``,
``P'`` and ``P''`` (both from the equation), on a grid refined until the interpolant of
every other point predicts the rest to :data:`DENSE_TOL`. Python callables as data fall back to
SciPy's LSODA with the analytic Jacobian ``dF/dP [X] = -(X Acl + Acl' X)``,
``Acl = A - B R^{-1} B' P`` and its dense output. ``P'(t)`` is evaluated from the equation itself.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .arguments import as_choice, as_int, as_number
from .dense import CompiledFlow
from .ltv import TimeMatrix, nominal_system, split_applies, split_weights
from .problem import ProblemError, as_problem

__all__ = ["solve_riccati", "solve_dre", "solve_periodic_dre", "solve_are", "DRESolution",
           "ChainedRiccati", "terminal_weight", "problem_riccati"]

METHOD, RTOL, ATOL = "auto", 1e-12, 1e-14
METHODS = ("auto", "cvodes", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
"""The integrators of the Riccati equation: CVODES (compiled) and SciPy's ``solve_ivp`` methods."""
DENSE_TOL = 1e-10  # relative accuracy asked of P(t) between the compiled integrator's grid points
REFERENCE_TOL = 1e-6  # the backward reference may depart this far from the forward one


def _weight(value, name, n):
    M = value if isinstance(value, TimeMatrix) else TimeMatrix(value, name)
    if M.shape != (n, n):
        raise ValueError(f"{name}: expected a {n}x{n} matrix, got shape {M.shape}")
    return M


class _RiccatiRHS:
    """``F(t, P) = -(P A + A' P - P S P + M)`` with ``S = B R^{-1} B'`` (eq. 26/28), batched."""

    def __init__(self, A, B, Q, R):
        self.A = A if isinstance(A, TimeMatrix) else TimeMatrix(A, "A")
        self.B = B if isinstance(B, TimeMatrix) else TimeMatrix(B, "B")
        n = self.n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"A: expected a square matrix, got shape {self.A.shape}")
        if self.B.shape[0] != n:
            raise ValueError(f"B: expected {n} rows, got shape {self.B.shape}")
        self.Q = _weight(Q, "Q", n)
        self.R = _weight(R, "R", self.B.shape[1])
        if self.Q.constant:
            M = self.Q(0.0)
            if np.abs(M - M.T).max() > 1e-12 * max(1.0, np.abs(M).max()):
                raise ValueError("Q: must be symmetric")
        if self.R.constant and not np.all(np.linalg.eigvalsh(self.R(0.0)) > 0):
            raise ValueError("R: must be positive definite")
        self.iu = np.triu_indices(n)
        k = self.k = len(self.iu[0])
        self.D = np.zeros((n * n, k))            # vec(P) = D p (row-major vec)
        self.D[self.iu[0] * n + self.iu[1], np.arange(k)] = 1.0
        self.D[self.iu[1] * n + self.iu[0], np.arange(k)] = 1.0
        self.E = np.zeros((k, n * n))            # p = E vec(P)
        self.E[np.arange(k), self.iu[0] * n + self.iu[1]] = 1.0
        self._I = np.eye(n)

    def sym(self, p):
        """Symmetric matrices ``(N, n, n)`` from upper-triangle vectors ``(N, k)``."""
        p = np.atleast_2d(p)
        P = np.zeros((p.shape[0], self.n, self.n))
        P[:, self.iu[0], self.iu[1]] = p
        P[:, self.iu[1], self.iu[0]] = p
        return P

    def _data(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        A, B, Q, R = self.A.many(t), self.B.many(t), self.Q.many(t), self.R.many(t)
        S = B @ np.linalg.solve(R, np.swapaxes(B, 1, 2))
        return A, S, Q

    def pdot(self, t, P):
        """``P'`` from the equation at times ``t`` and matrices ``P`` ``(N, n, n)``."""
        A, S, M = self._data(t)
        PA = P @ A
        F = -(PA + np.swapaxes(PA, 1, 2) - P @ S @ P + M)
        return 0.5 * (F + np.swapaxes(F, 1, 2))

    def fun(self, t, p):
        return self.pdot(t, self.sym(p))[0][self.iu]

    def jac(self, t, p):
        A, S, _ = self._data(t)
        Acl = A[0] - S[0] @ self.sym(p)[0]
        K = np.kron(Acl.T, self._I) + np.kron(self._I, Acl.T)   # vec(X Acl + Acl' X), row-major
        return -self.E @ K @ self.D


class _CompiledDRE:
    """The DRE (eq. 26/28) as one CVODES integrator in reversed time ``s = t_hi - t``.

    The state is ``(p, w)``: the upper triangle of ``P`` and the auxiliary (reference) state
    the matrices depend on, with its own ODE (:class:`~ocp_chained.dense.CompiledFlow`).
    Built once; each sweep is one call over the whole output grid.
    """

    def __init__(self, rhs, rtol, atol):
        n, k = rhs.n, rhs.k
        # the matrix that carries the reference state (any of them: they share it), else A
        self._carrier = next((M for M in (rhs.A, rhs.B, rhs.Q, rhs.R) if M.aux is not None), rhs.A)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", k)
        w, wdot = self._carrier.carried(t)
        P = ca.SX.zeros(n, n)
        for j, (r, c) in enumerate(zip(*rhs.iu)):
            P[r, c] = P[c, r] = p[j]
        A, B, M, R = (X.symbolic(t, w) for X in (rhs.A, rhs.B, rhs.Q, rhs.R))
        F = -(P @ A + A.T @ P - P @ B @ ca.solve(R, B.T) @ P + M)
        f = ca.vertcat(*[F[r, c] for r, c in zip(*rhs.iu)])
        self.k, self.nw = k, w.numel()
        self._flow = CompiledFlow(t, ca.vertcat(p, w), ca.vertcat(f, wdot), rtol, atol, backward=True)

    @property
    def nfev(self):
        return self._flow.nfev

    def sweep(self, t_hi, t_lo, p_hi, span):
        """Integrate from ``P(t_hi)`` (upper triangle ``p_hi``) down to ``t_lo``; dense output."""
        dense = self._flow.solve(t_hi, t_hi - t_lo, np.r_[p_hi, self._carrier.carried_start(t_hi)], DENSE_TOL,
                                 columns=slice(0, self.k))
        self._check_reference(dense.times, dense.y, span)
        return dense.part(slice(0, self.k))  # P only (the reference has served)

    def _check_reference(self, times, Y, span):
        """The reference state integrated backward with P must be the forward one."""
        if self.nw == 0:
            return
        forward = np.asarray(self._carrier.aux(times))
        err = np.abs(Y[:, self.k:] - forward).max() / max(1.0, np.abs(forward).max())
        if not err <= REFERENCE_TOL:
            raise RuntimeError(f"Riccati integration on [{span[0]:g}, {span[1]:g}]: the reference state "
                               f"integrated backward departs from the forward one by {err:.3g} (relative); "
                               "the reference is unstable backward (method='auto' then uses LSODA)")


class DRESolution:
    """A solution ``P(t)`` of the differential Riccati equation.

    Attributes
    ----------
    n : int
    t_span : (float, float)
        Where ``P`` was integrated (one period for a periodic solution).
    period : float or None
        For a periodic solution, ``P`` is extended to all ``t`` by periodicity.
    sweeps : int
        Backward integrations performed (periods, for a periodic solution).
    periodic_error : float or None
        ``max_t ||P_k(t) - P_{k-1}(t)||_2`` of the last two period sweeps, i.e. the measured
        ``||P(t) - P(t + T)||`` of the backward integration.
    nfev : int
        Right-hand-side evaluations of the last sweep.
    method : str
        ``"cvodes"`` (compiled) or the SciPy method used.
    """

    def __init__(self, rhs, sol, t_span, period=None, sweeps=1, periodic_error=None, nfev=0, method="cvodes"):
        self._rhs, self._sol = rhs, sol
        self.n = rhs.n
        self.t_span = (float(t_span[0]), float(t_span[1]))
        self.period, self.sweeps, self.periodic_error, self.nfev = period, sweeps, periodic_error, nfev
        self.method = method

    def _times(self, t):
        t = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t).ravel()
        lo, hi = self.t_span
        if self.period is not None:
            return t, lo + np.mod(flat - lo, self.period)
        slack = 1e-10 * max(1.0, abs(lo), abs(hi))
        if flat.size and (flat.min() < lo - slack or flat.max() > hi + slack):
            raise ValueError(f"t: outside [{lo:g}, {hi:g}], where P was integrated "
                             f"(got [{flat.min():g}, {flat.max():g}])")
        return t, np.clip(flat, lo, hi)

    @staticmethod
    def _shape(t, M):
        return M[0] if np.ndim(t) == 0 else M

    def P(self, t):
        """``P(t)``: ``(n, n)`` for a scalar ``t``, ``(len(t), n, n)`` for an array."""
        t, s = self._times(t)
        return self._shape(t, self._rhs.sym(self._sol(s).T))

    def Pdot(self, t):
        """``P'(t)`` from the Riccati equation itself, shaped like :meth:`P`."""
        t, s = self._times(t)
        return self._shape(t, self._rhs.pdot(s, self._rhs.sym(self._sol(s).T)))

    def eigenvalues(self, t):
        """Eigenvalues of ``P(t)`` in ascending order, ``(n,)`` or ``(len(t), n)``."""
        return np.linalg.eigvalsh(self.P(t))


def _solver(rhs, method, rtol, atol):
    """``sweep(t_hi, t_lo, P_hi) -> (dense output, nfev, method used)`` of the chosen integrator
    (``"auto"``: CVODES, or LSODA for a sweep where CVODES fails)."""
    as_choice(method, "method", METHODS)
    rtol, atol = as_number(rtol, "rtol", positive=True), as_number(atol, "atol", positive=True)
    compiled = all(M.compiled for M in (rhs.A, rhs.B, rhs.Q, rhs.R))
    if method == "auto" and not compiled:
        method = "LSODA"
    if method in ("auto", "cvodes"):
        if not compiled:
            raise ValueError("method: 'cvodes' needs constant or CasADi data (A, B, Q, R); "
                             "use 'auto' or a SciPy method for Python callables")
        dre = _CompiledDRE(rhs, rtol, atol)
        fallback = []  # LSODA's sweep, once CVODES has failed (then used for every later sweep)

        def sweep(t_hi, t_lo, P_hi):
            if not fallback:
                try:
                    return dre.sweep(t_hi, t_lo, np.asarray(P_hi, dtype=float)[rhs.iu], (t_lo, t_hi)), dre.nfev, "cvodes"
                except RuntimeError:  # CVODES gave up, or the reference is unstable backward
                    if method != "auto":
                        raise
                    fallback.append(_solver(rhs, "LSODA", rtol, atol))  # SciPy: loaded only here
            return fallback[0](t_hi, t_lo, P_hi)
        return sweep
    from scipy.integrate import solve_ivp

    jac = rhs.jac if method in ("Radau", "BDF", "LSODA") else None

    def sweep(t_hi, t_lo, P_hi):
        sol = solve_ivp(rhs.fun, (t_hi, t_lo), np.asarray(P_hi, dtype=float)[rhs.iu], method=method,
                        rtol=rtol, atol=atol, jac=jac, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"Riccati integration on [{t_lo:g}, {t_hi:g}] failed: {sol.message}")
        return sol.sol, sol.nfev, method
    return sweep


def _terminal(rhs, terminal):
    if terminal is None:
        return np.zeros((rhs.n, rhs.n))
    P = np.asarray(terminal, dtype=float)
    if P.shape != (rhs.n, rhs.n) or np.abs(P - P.T).max() > 1e-12 * max(1.0, np.abs(P).max()):
        raise ValueError(f"terminal: expected a symmetric {rhs.n}x{rhs.n} matrix, got {terminal!r}")
    return P


def solve_dre(A, B, Q, R, t_span, terminal=None, *, method=METHOD, rtol=RTOL, atol=ATOL):
    """Differential Riccati equation (eq. 26/28) integrated backward over ``t_span``.

    Parameters
    ----------
    A, B : array_like or casadi.Function or callable or TimeMatrix
        System matrices ``A(t)`` (n x n), ``B(t)`` (n x m); see
        :class:`~ocp_chained.ltv.TimeMatrix`.
    Q, R : same
        State weight ``M = C' Q_y C`` (n x n, PSD) and input weight (m x m, PD).
    t_span : (float, float)
        ``(t_lo, t_hi)``; the equation runs from ``t_hi`` down to ``t_lo``.
    terminal : array_like, optional
        ``P(t_hi)``, symmetric; zero by default.
    method : str, default "auto"
        ``"cvodes"``: compiled (CasADi's CVODES; constant or CasADi data only);
        a :func:`scipy.integrate.solve_ivp` method (the implicit ones get the analytic
        Jacobian); ``"auto"``: ``"cvodes"`` where the data allow it, ``"LSODA"`` otherwise
        and where CVODES fails (e.g. a reference state unstable backward).
    rtol, atol : float, default 1e-12, 1e-14

    Returns
    -------
    DRESolution
    """
    rhs = _RiccatiRHS(A, B, Q, R)
    lo, hi = float(t_span[0]), float(t_span[1])
    if not hi > lo:
        raise ValueError(f"t_span: expected (t_lo, t_hi) with t_lo < t_hi, got {t_span!r}")
    sol, nfev, method = _solver(rhs, method, rtol, atol)(hi, lo, _terminal(rhs, terminal))
    return DRESolution(rhs, sol, (lo, hi), nfev=nfev, method=method)


def solve_periodic_dre(A, B, Q, R, t0, period, terminal=None, *, tol=1e-10, max_periods=100,
                       method=METHOD, rtol=RTOL, atol=ATOL, grid=257):
    """Periodic solution of the DRE for data of period ``period`` ([NearOpt] eq. 28 with periodic data).

    The equation is integrated backward over ``[t0, t0 + period]`` repeatedly, each sweep
    starting from the value the previous one reached at ``t0`` (the first from
    ``terminal``, zero by default): that is backward integration from a receding far
    terminal time. It stops when two successive sweeps differ by at most
    ``tol * max_t ||P(t)||_2`` on ``grid`` points of the period (the measured
    ``||P(t) - P(t + period)||``), and the last sweep, extended by periodicity, is the solution.

    Parameters
    ----------
    A, B, Q, R, terminal, method, rtol, atol
        As in :func:`solve_dre`; the data must have period ``period`` (not checked).
    t0 : float
        Start of the period window.
    period : float
    tol : float, default 1e-10
        Relative periodicity tolerance.
    max_periods : int, default 100
        Limit on sweeps; ``RuntimeError`` beyond it.
    grid : int, default 257
        Points per period at which successive sweeps are compared.

    Returns
    -------
    DRESolution
        With ``period``, ``sweeps`` and ``periodic_error`` set.
    """
    rhs = _RiccatiRHS(A, B, Q, R)
    if not period > 0:
        raise ValueError(f"period: expected a positive number, got {period!r}")
    lo, hi = float(t0), float(t0) + float(period)
    s = np.linspace(lo, hi, grid)
    sweep = _solver(rhs, method, rtol, atol)
    P_hi, prev, diff = _terminal(rhs, terminal), None, np.nan
    for k in range(1, max_periods + 1):
        sol, nfev, method = sweep(hi, lo, P_hi)
        vals = sol(s)
        if prev is not None:
            diff = np.linalg.norm(rhs.sym((vals - prev).T), ord=2, axis=(1, 2)).max()
            size = np.linalg.norm(rhs.sym(vals.T), ord=2, axis=(1, 2)).max()
            if diff <= tol * max(size, np.finfo(float).tiny):
                return DRESolution(rhs, sol, (lo, hi), period=float(period), sweeps=k,
                                   periodic_error=float(diff), nfev=nfev, method=method)
        prev, P_hi = vals, rhs.sym(vals[:, 0])[0]
    raise RuntimeError(f"periodic Riccati solution not reached in {max_periods} periods "
                       f"(last ||P(t) - P(t + T)|| = {diff:.3g}); raise max_periods or check "
                       "stabilisability / detectability")


def solve_are(A, B, Q, R):
    """Algebraic Riccati equation ``P A + A' P - P B R^{-1} B' P + Q = 0`` (stabilising P).

    Parameters
    ----------
    A, B, Q, R : array_like
        Constant data (n x n, n x m, n x n PSD, m x m PD).

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric (``scipy.linalg.solve_continuous_are``, symmetrised).
    """
    import scipy.linalg

    A, B, Q, R = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R))
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return 0.5 * (P + P.T)


class ChainedRiccati:
    """``P(t) = diag(p1, P2(t))`` of the chained Lie-group error system (eq. 27).

    Attributes
    ----------
    p1 : float
        ``sqrt(q1 r1)``, the stationary solution of the scalar Riccati equation of (eq. 9).
    q1, r1, r2 : float
        The weights of the split cost (eq. 24).
    Q2 : ndarray
        State weight of the nominal subsystem (the paper's ``q2 C2' C2``).
    dre : DRESolution
        ``P2`` of the nominal subsystem (eq. 11).
    n : int
    """

    def __init__(self, p1, dre, q1, Q2, r1, r2):
        self.p1, self.dre = float(p1), dre
        self.q1, self.Q2, self.r1, self.r2 = q1, Q2, r1, r2
        self.n = dre.n + 1

    def _block(self, first, M):
        out = np.zeros(M.shape[:-2] + (self.n, self.n))
        out[..., 0, 0] = first
        out[..., 1:, 1:] = M
        return out

    def P2(self, t):
        """``P2(t)``, ``(n-1, n-1)`` or ``(len(t), n-1, n-1)``."""
        return self.dre.P(t)

    def P(self, t):
        """``P(t) = diag(p1, P2(t))``: ``(n, n)`` or ``(len(t), n, n)``."""
        return self._block(self.p1, self.dre.P(t))

    def Pdot(self, t):
        """``P'(t) = diag(0, P2'(t))`` from the equation."""
        return self._block(0.0, self.dre.Pdot(t))

    def eigenvalues(self, t):
        """Eigenvalues of ``P(t)`` in ascending order."""
        return np.linalg.eigvalsh(self.P(t))


def solve_riccati(problem, *, horizon="infinite", period=None, horizon_factor=3.0,
                  nominal="auto", method=METHOD, rtol=RTOL, atol=ATOL, tol=1e-10, max_periods=100):
    """Riccati solution ``P(t)`` of a problem's nominal linear (error) system.

    Parameters
    ----------
    problem : Problem
    horizon : {"infinite", "finite"}, default "infinite"
        ``"infinite"``: the infinite-horizon solution (the limit ``T_f -> inf`` of
        [NearOpt] Lemma 3), either periodic (``period`` given) or integrated backward with ``P = 0`` from
        the far terminal time ``T_f = tf + horizon_factor (tf - t0)``; ``P`` is then defined
        on ``[t0, T_f]``. ``"finite"``: the finite-horizon LQR solution on ``[t0, tf]`` with
        ``P(tf) = S`` (the problem's terminal matrix, zero without terminal cost).
    period : float, optional
        Period of the data (``u_d``, and ``x_d`` where the dynamics use it). Periodicity is
        never guessed; with ``period`` the periodic solution of :func:`solve_periodic_dre`
        on ``[t0, t0 + period]`` is returned, extended to all ``t``.
    horizon_factor : float, default 3.0
        Far terminal time of the non-periodic infinite-horizon solution.
    nominal : {"auto", "split", "jacobian"}
        The nominal system (:func:`~ocp_chained.ltv.nominal_system`). ``"split"``
        (the default where it applies, infinite horizon only) gives
        ``P = diag(p1, P2(t))``, ``p1 = sqrt(q1 r1)``, ``P2`` from (eq. 28) with
        ``A2 = u1d A*``, ``B2``, ``Q2 = Q[1:, 1:]`` (``q2 C2' C2`` in the paper), ``r2``.
        ``"jacobian"``: ``A(t), B(t)`` of the linearised ``problem.dynamics`` at
        ``x = 0, u = 0`` along the reference, weights ``Q, R``.
    method, rtol, atol : optional
        Integrator (see :func:`solve_dre`).
    tol, max_periods : optional
        Periodic iteration (see :func:`solve_periodic_dre`).

    Returns
    -------
    ChainedRiccati or DRESolution
        Both with ``P(t)``, ``Pdot(t)``, ``eigenvalues(t)``; the former also ``p1``, ``P2(t)``.

    Raises
    ------
    ProblemError
        For ``cost.Q`` / ``cost.R`` without the split's diagonal structure (with
        ``nominal="split"`` or ``"auto"``), or ``cost.terminal = "riccati"`` with
        ``horizon="finite"``.
    TypeError, ValueError
        For a bad argument, naming it (``problem`` not a Problem: TypeError).
    """
    problem = as_problem(problem)
    as_choice(horizon, "horizon", ("infinite", "finite"))
    if period is not None:
        if horizon == "finite":
            raise ValueError(f"period: expected a positive number with horizon='infinite', got {period!r}")
        as_number(period, "period", positive=True)
    horizon_factor = as_number(horizon_factor, "horizon_factor", positive=True)
    as_choice(nominal, "nominal", ("auto", "split", "jacobian"))
    as_choice(method, "method", METHODS)  # (solve_dre checks these again: it is public too)
    as_number(rtol, "rtol", positive=True)
    as_number(atol, "atol", positive=True)
    as_number(tol, "tol", positive=True)
    as_int(max_periods, "max_periods", lo=1)
    if horizon == "finite":
        if nominal == "split":
            raise ValueError("nominal: 'split' (P = diag(p1, P2), p1 = sqrt(q1 r1)) is the "
                             "infinite-horizon solution; use horizon='infinite' or nominal='jacobian'")
        if problem.terminal == "riccati":
            raise ProblemError("cost.terminal", "\"riccati\" takes S from the infinite-horizon "
                               "solution; horizon='finite' would need S itself")
        nominal = "jacobian"
    system = nominal_system(problem, None, nominal)
    use_split = nominal != "jacobian" and split_applies(problem)
    options = dict(method=method, rtol=rtol, atol=atol)
    if use_split:
        q1, Q2, r1, r2 = split_weights(problem)
        Q, R = Q2, np.array([[r2]])
    else:
        Q, R = problem.Q, problem.R
    t0, tf = problem.t0, problem.tf
    if horizon == "finite":
        sol = solve_dre(system.A, system.B, Q, R, (t0, tf), problem.S, **options)
    elif period is not None:
        sol = solve_periodic_dre(system.A, system.B, Q, R, t0, float(period), tol=tol,
                                 max_periods=max_periods, **options)
    else:
        sol = solve_dre(system.A, system.B, Q, R, (t0, tf + horizon_factor * (tf - t0)), **options)
    if use_split:
        return ChainedRiccati(np.sqrt(q1 * r1), sol, q1, Q2, r1, r2)
    return sol


def problem_riccati(problem):
    """:func:`solve_riccati` of ``problem`` with the default settings, solved once per problem
    (:meth:`~ocp_chained.Problem.memo`: it does not depend on the initial state)."""
    return problem.memo("riccati", lambda: solve_riccati(problem))


def terminal_weight(problem):
    """The terminal weight ``S`` of a problem as an array, or ``None`` without terminal cost.

    For ``cost.terminal = "riccati"`` it is ``P(tf)`` of the infinite-horizon Riccati
    solution of the nominal linear error system (:func:`problem_riccati`), so that
    ``1/2 x(tf)' S x(tf)`` approximates the cost beyond the horizon.
    """
    if problem.terminal == "riccati":
        return problem.memo("riccati terminal", lambda: np.asarray(problem_riccati(problem).P(problem.tf)))
    return problem.S
