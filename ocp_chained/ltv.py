"""The nominal linear time-varying system of a problem, and matrix functions of time.

One layer below :mod:`ocp_chained.riccati` and :mod:`ocp_chained.gramians`, which both build on it:

* :class:`TimeMatrix`: a matrix of ``t`` (constant, CasADi, or Python), vectorised, and,
  where it is CasADi, symbolic too, so the Riccati equation can be integrated in compiled
  code (the reference state ``w = x_d`` it depends on is carried with its own ODE);
* :class:`LTVSystem` ``x' = A(t) x + B(t) u``, ``y = C(t) x`` with its transition matrix;
* [NearOpt] eqs. 11-13: the nominal subsystem ``z' = u1d(t) A* z + B2 v2``, ``y2e = C2 z``
  of the chained Lie-group error system (:class:`ChainedNominal`, closed-form transition
  matrix ``Phi(t, tau) = exp(A* beta(t, tau))``) and the cost split of eq. 24
  (:func:`split_weights`);
* :func:`nominal_system`: that subsystem where it applies, the Jacobian linearisation of the
  problem dynamics at ``x = 0, u = 0`` along the reference otherwise.
"""
from __future__ import annotations

import math
from functools import cached_property

import casadi as ca
import numpy as np

from .arguments import as_choice
from .dense import CompiledFlow
from .models.chained import chains_of, subsystems
from .problem import ProblemError

__all__ = ["TimeMatrix", "Antiderivative", "LTVSystem", "ChainedNominal", "nominal_system",
           "split_applies", "split_weights"]

_MAP_BLOCK = 2048      # size of the one vectorised (mapped) copy of a CasADi Function


# ---------------------------------------------------------------------------------------
# Matrix-valued functions of time
# ---------------------------------------------------------------------------------------
class TimeMatrix:
    """A matrix-valued function of time, evaluated at one time or vectorised over many.

    Parameters
    ----------
    value : array_like or casadi.Function or callable
        A constant matrix; a CasADi Function of ``t`` (or of ``(t, w)`` with ``aux``)
        returning the matrix; or a Python callable ``t -> array`` (called once per time).
    name : str
        Used in error messages (e.g. ``"A"``).
    aux : callable, optional
        ``t_array -> (len(t), nw)``: a second, numeric argument ``w(t)`` of a CasADi
        Function ``(t, w) -> M`` (the reference state of a tracking problem).
    probe : float, default 0.0
        A time at which a Python callable may be evaluated to learn its shape.
    aux_rhs : casadi.Function, optional
        ``(t, w) -> w'``: the ODE that ``aux`` solves, so that the matrix can be carried
        symbolically through an integration (:meth:`symbolic`).

    Attributes
    ----------
    shape : tuple of int
    constant : bool
    aux, aux_rhs : callable or None
        As given.
    """

    def __init__(self, value, name, aux=None, probe=0.0, aux_rhs=None):
        self.name = name
        self.aux = aux
        self.aux_rhs = aux_rhs
        self._fn = self._map = self._const = self._call = None
        if isinstance(value, ca.Function):
            n_in = 2 if aux is not None else 1
            if value.n_in() != n_in or value.n_out() != 1:
                raise ValueError(f"{name}: expected a casadi Function of {n_in} input(s) "
                                 f"({'t, w' if aux is not None else 't'}) and one output, "
                                 f"got {value}")
            self._fn = value
            self._map = value.map(_MAP_BLOCK)
            self.shape = (value.size1_out(0), value.size2_out(0))
        elif callable(value):
            self._call = value
            self.shape = np.atleast_2d(np.asarray(value(probe), dtype=float)).shape
        else:
            M = np.atleast_2d(np.asarray(value, dtype=float))
            if M.ndim != 2 or not np.all(np.isfinite(M)):
                raise ValueError(f"{name}: expected a finite matrix, got {value!r}")
            self._const = M
            self.shape = M.shape
        self.constant = self._const is not None

    @property
    def compiled(self):
        """Whether :meth:`symbolic` is available (a constant, or CasADi throughout)."""
        return self._const is not None or (self._fn is not None and (self.aux is None or self.aux_rhs is not None))

    def symbolic(self, t, w):
        """The matrix as a CasADi expression of the symbols ``t`` and ``w`` (the auxiliary
        state, ignored without ``aux``); only where :attr:`compiled`."""
        if self._const is not None:
            return ca.DM(self._const)
        if not self.compiled:
            raise ValueError(f"{self.name}: a Python callable (or a CasADi Function without the ODE "
                             "of its second argument) has no symbolic form")
        return self._fn(t) if self.aux is None else self._fn(t, w)

    def carried(self, t):
        """``(w, w')``: the symbol of the auxiliary (reference) state and its ODE at the
        symbol ``t``, for an integration that carries it (both empty without one)."""
        nw = 0 if self.aux_rhs is None else self.aux_rhs.size1_in(1)
        w = ca.SX.sym("w", nw)
        return w, (self.aux_rhs(t, w) if nw else ca.SX(0, 1))

    def carried_start(self, t):
        """The auxiliary state at the time ``t``, to start such an integration (empty without one)."""
        return np.zeros(0) if self.aux_rhs is None else np.asarray(self.aux(np.array([t]))).ravel()

    def __call__(self, t):
        """The matrix at the scalar time ``t`` (2-D array)."""
        if self._const is not None:
            return self._const
        if self._fn is not None:
            args = (t,) if self.aux is None else (t, self.aux(t)[0])
            return self._fn(*args).full()
        return np.atleast_2d(np.asarray(self._call(t), dtype=float)).reshape(self.shape)

    def many(self, t):
        """The matrices at the times ``t``: array ``(len(t), rows, cols)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        r, c = self.shape
        if self._const is not None:
            return np.broadcast_to(self._const, (t.size, r, c)).copy()
        if self._fn is None or t.size == 1:
            return np.array([self(s) for s in t]).reshape(t.size, r, c)
        out = np.empty((t.size, r, c))
        aux = None if self.aux is None else np.atleast_2d(self.aux(t))
        for a in range(0, t.size, _MAP_BLOCK):
            b = min(a + _MAP_BLOCK, t.size)
            pad = _MAP_BLOCK - (b - a)
            tb = np.concatenate([t[a:b], np.full(pad, t[b - 1])])[None, :]
            args = (tb,)
            if aux is not None:
                wb = np.concatenate([aux[a:b], np.repeat(aux[b - 1:b], pad, axis=0)])
                args = (tb, wb.T)
            vals = self._map(*args).full()
            out[a:b] = vals.reshape(r, _MAP_BLOCK, c).transpose(1, 0, 2)[:b - a]
        return out


def gauss_legendre(nodes):
    """Nodes in [0, 1] and weights (summing to 1) of the ``nodes``-point Gauss-Legendre rule."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    return 0.5 * (x + 1.0), 0.5 * w


class Antiderivative:
    """``U(t) = integral_lo^t f(s) ds`` on ``[lo, hi]`` by piecewise Gauss-Legendre interpolation.

    The interval is cut into equal panels of width at most ``panel``. On each panel ``f``
    is sampled once at the ``nodes`` Gauss-Legendre points; the panel integrals (the
    Gauss-Legendre sums) are accumulated, and inside a panel ``U`` is the exact integral
    of the Legendre interpolant of degree ``nodes - 1``. A query therefore costs no new
    evaluation of ``f``. For ``f`` smooth on the panel scale the result is exact to
    round-off; highly oscillatory ``f`` needs a smaller ``panel`` (or an exact antiderivative).

    Parameters
    ----------
    f : callable
        Vectorised ``f(t_array) -> array`` of the same shape.
    lo, hi : float
        The interval.
    panel : float, default 0.1
        Largest panel width.
    nodes : int, default 16
        Gauss-Legendre nodes per panel.
    """

    def __init__(self, f, lo, hi, panel=0.1, nodes=16):
        if not hi > lo:
            raise ValueError(f"span: expected lo < hi, got ({lo!r}, {hi!r})")
        if not panel > 0:
            raise ValueError(f"panel: expected a positive width, got {panel!r}")
        self.lo, self.hi = float(lo), float(hi)
        x, w = np.polynomial.legendre.leggauss(nodes)
        K = max(1, math.ceil((self.hi - self.lo) / panel))
        self._knots = np.linspace(self.lo, self.hi, K + 1)
        self._half = 0.5 * np.diff(self._knots)
        mid = self._knots[:-1] + self._half
        vals = np.asarray(f((mid[:, None] + self._half[:, None] * x).ravel()), dtype=float)
        vals = vals.reshape(K, nodes)
        # Legendre coefficients of the interpolant (discrete transform, exact to degree nodes-1)
        P = np.polynomial.legendre.legvander(x, nodes - 1)          # P[i, j] = P_j(x_i)
        coef = vals @ (P * w[:, None] * (2 * np.arange(nodes) + 1) / 2)
        self._icoef = np.polynomial.legendre.legint(coef, lbnd=-1, axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(self._half * (vals @ w))])

    def __call__(self, t):
        """``U(t)`` for an array of times in ``[lo, hi]``."""
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        slack = 1e-12 * max(1.0, abs(self.lo), abs(self.hi))
        if flat.size and (flat.min() < self.lo - slack or flat.max() > self.hi + slack):
            raise ValueError(f"t: outside the span [{self.lo:g}, {self.hi:g}] of the antiderivative "
                             f"(got [{flat.min():g}, {flat.max():g}])")
        k = np.clip(np.searchsorted(self._knots, flat, side="right") - 1, 0, len(self._half) - 1)
        xi = (flat - self._knots[k]) / self._half[k] - 1.0
        V = np.polynomial.legendre.legvander(xi, self._icoef.shape[1] - 1)
        return (self._cum[k] + self._half[k] * np.einsum("ij,ij->i", V, self._icoef[k])).reshape(t.shape)


# ---------------------------------------------------------------------------------------
# Systems
# ---------------------------------------------------------------------------------------
def _pairs(t, tau):
    t, tau = np.broadcast_arrays(np.atleast_1d(np.asarray(t, dtype=float)),
                                 np.atleast_1d(np.asarray(tau, dtype=float)))
    return t.ravel(), tau.ravel()


class LTVSystem:
    """A linear time-varying system ``x' = A(t) x + B(t) u``, ``y = C(t) x``.

    Parameters
    ----------
    A, B : array_like or casadi.Function or callable
        See :class:`TimeMatrix` (or pass :class:`TimeMatrix` objects).
    C : same, optional
        Output matrix; the identity when omitted.
    span : (float, float), optional
        The time interval on which transition matrices and Gramians are needed (required
        for those; not for the matrices themselves).
    rtol, atol : float
        Tolerances of the numerical fundamental matrix (DOP853).
    name : str

    Notes
    -----
    For constant ``A``, ``Phi(t, tau) = expm(A (t - tau))``. Otherwise
    ``Phi(t, tau) = X(t) X(tau)^{-1}`` with the fundamental matrix ``X' = A X``,
    ``X(span[0]) = I``, integrated once with dense output. For systems with strongly
    growing or decaying modes over the span, ``X(tau)`` becomes ill-conditioned; the
    chained nominal system (:class:`ChainedNominal`) uses the closed form instead.
    """

    def __init__(self, A, B, C=None, span=None, *, rtol=1e-12, atol=1e-14, name="LTV system"):
        probe = 0.0 if span is None else float(span[0])
        self.A = A if isinstance(A, TimeMatrix) else TimeMatrix(A, "A", probe=probe)
        self.B = B if isinstance(B, TimeMatrix) else TimeMatrix(B, "B", probe=probe)
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"A: expected a square matrix, got shape {self.A.shape}")
        if self.B.shape[0] != n:
            raise ValueError(f"B: expected {n} rows (the state dimension), got shape {self.B.shape}")
        C = np.eye(n) if C is None else C
        self.C = C if isinstance(C, TimeMatrix) else TimeMatrix(C, "C", probe=probe)
        if self.C.shape[1] != n:
            raise ValueError(f"C: expected {n} columns (the state dimension), got shape {self.C.shape}")
        if span is not None and not float(span[1]) > float(span[0]):
            raise ValueError(f"span: expected (lo, hi) with lo < hi, got {span!r}")
        self.span = None if span is None else (float(span[0]), float(span[1]))
        self.n, self.m, self.p = n, self.B.shape[1], self.C.shape[0]
        self.rtol, self.atol, self.name = rtol, atol, name

    def _check_span(self, *times):
        if self.span is None:
            raise ValueError("span: this system was built without a span; give span=(lo, hi)")
        lo, hi = self.span
        slack = 1e-12 * max(1.0, abs(lo), abs(hi))
        for t in times:
            if t.size and (t.min() < lo - slack or t.max() > hi + slack):
                raise ValueError(f"t: outside the span [{lo:g}, {hi:g}] of {self.name} "
                                 f"(got [{t.min():g}, {t.max():g}])")

    @cached_property
    def _fundamental(self):
        """``t -> (n*n, len(t))``: the fundamental matrix, row by row, with dense output."""
        lo, hi = self.span
        n = self.n
        if self.A.compiled:
            return _compiled_fundamental(self.A, n, lo, hi, self.rtol, self.atol)
        from scipy.integrate import solve_ivp  # a Python A(t): SciPy's DOP853 calls it

        sol = solve_ivp(lambda t, x: (self.A(t) @ x.reshape(n, n)).ravel(), (lo, hi),
                        np.eye(n).ravel(), method="DOP853", rtol=self.rtol, atol=self.atol,
                        dense_output=True)
        if not sol.success:
            raise RuntimeError(f"fundamental matrix of {self.name} failed: {sol.message}")
        return sol.sol

    def _X(self, t):
        if t.size > 64:  # window starts repeat once per quadrature node: evaluate each once
            u, back = np.unique(t, return_inverse=True)
            if 2 * u.size <= t.size:
                return self._fundamental(u).T.reshape(u.size, self.n, self.n)[back]
        return self._fundamental(t).T.reshape(t.size, self.n, self.n)

    def transition(self, t, tau):
        """State transition matrix ``Phi(t, tau)`` (``d/dt Phi = A(t) Phi``, ``Phi(tau, tau) = I``).

        Parameters
        ----------
        t, tau : float or array_like
            Broadcast against each other.

        Returns
        -------
        ndarray, shape (N, n, n)
        """
        t, tau = _pairs(t, tau)
        self._check_span(t, tau)
        if self.A.constant:
            import scipy.linalg

            return scipy.linalg.expm(self.A(0.0) * (t - tau)[:, None, None])
        Xt, Xs = self._X(t), self._X(tau)
        # Phi = X(t) X(tau)^{-1}, i.e. Phi^T = solve(X(tau)^T, X(t)^T)
        return np.linalg.solve(np.swapaxes(Xs, 1, 2), np.swapaxes(Xt, 1, 2)).swapaxes(1, 2)

    def controllability_kernel(self, t, tau):
        """``Phi(t, tau) B(tau)``, shape ``(N, n, m)``: the integrand factor of (eq. 12)."""
        t, tau = _pairs(t, tau)
        return self.transition(t, tau) @ self.B.many(tau)

    def observability_kernel(self, t, tau):
        """``(C(tau) Phi(tau, t))^T``, shape ``(N, n, p)``: the integrand factor of (eq. 16)."""
        t, tau = _pairs(t, tau)
        return np.swapaxes(self.C.many(tau) @ self.transition(tau, t), 1, 2)


def _compiled_fundamental(A, n, lo, hi, rtol, atol):
    """``X' = A(t) X``, ``X(lo) = I`` by CVODES with ``A``'s reference state carried in the ODE
    and a checked quintic Hermite dense output (:class:`~ocp_chained.dense.CompiledFlow`)."""
    t, y = ca.SX.sym("t"), ca.SX.sym("y", n * n)
    w, wdot = A.carried(t)
    XT = ca.reshape(y, n, n)  # column-major: y holds X row by row
    ydot = ca.vertcat(ca.vec(ca.mtimes(XT, A.symbolic(t, w).T)), wdot)
    y0 = np.r_[np.eye(n).ravel(), A.carried_start(lo)]
    dense = CompiledFlow(t, ca.vertcat(y, w), ydot, rtol, atol).solve(lo, hi - lo, y0, 10 * rtol,
                                                                        columns=slice(0, n * n))
    return dense.part(slice(0, n * n))


class ChainedNominal(LTVSystem):
    """The nominal LTV subsystem (eq. 11) ``z' = u1d(t) A* z + B2 v2``, ``y2e = C2 z``.

    Parameters
    ----------
    u1d : casadi.Function or callable
        The reference input ``u1d(t)`` (a scalar function of time).
    n : int
        Dimension of the chained form; ``z`` has ``n - 1`` entries.
    span : (float, float), optional
        Interval for ``beta``, ``Phi`` and the Gramians.
    antiderivative : callable, optional
        Exact ``U(t_array)`` with ``U' = u1d``; by default ``U`` is the composite
        Gauss-Legendre :class:`Antiderivative` of ``u1d`` on ``span`` (``panel``, ``nodes``).
    panel : float, default 0.1
    nodes : int, default 16

    Notes
    -----
    ``beta(t, tau) = U(t) - U(tau)`` and ``Phi(t, tau) = exp(A* beta(t, tau))`` (eq. 13),
    the upper-triangular Toeplitz matrix with entries ``beta^(j-i)/(j-i)!``. It is exact
    because ``A2(t) = u1d(t) A*`` commutes with itself at all times.
    """

    def __init__(self, u1d, n, span=None, *, antiderivative=None, panel=0.1, nodes=16):
        if not isinstance(n, int) or isinstance(n, bool) or n < 3:
            raise ValueError(f"n: expected an integer >= 3, got {n!r}")
        blocks = subsystems(n)
        L = n - 1
        self.Astar = np.asarray(blocks["Astar"].full())
        probe = 0.0 if span is None else float(span[0])
        self.u1d = TimeMatrix(u1d, "u1d", probe=probe)
        if self.u1d.shape != (1, 1):
            raise ValueError(f"u1d: expected a scalar function of t, got shape {self.u1d.shape}")
        if isinstance(u1d, ca.Function):
            s = ca.SX.sym("t")
            A = ca.Function("A2", [s], [u1d(s) * blocks["Astar"]])
        else:
            def A(t):
                return self.u1d(t)[0, 0] * self.Astar
        super().__init__(A, blocks["B2"].full(), blocks["C2"].full(), span,
                         name=f"nominal subsystem (eq. 11), n = {n}")
        self._exact_U, self._panel, self._nodes = antiderivative, panel, nodes
        d = np.arange(L)[None, :] - np.arange(L)[:, None]       # d[i, j] = j - i
        self._power = np.clip(d, 0, None)
        fact = np.array([math.factorial(k) for k in range(L)], dtype=float)
        self._coef = np.where(d >= 0, 1.0 / fact[self._power], 0.0)

    @cached_property
    def U(self):
        """The antiderivative ``U(t)`` of ``u1d`` used for ``beta`` (callable on arrays)."""
        if self._exact_U is not None:
            return self._exact_U
        if self.span is None:
            raise ValueError("span: this system was built without a span; give span=(lo, hi)")
        return Antiderivative(lambda s: self.u1d.many(s)[:, 0, 0], *self.span,
                              panel=self._panel, nodes=self._nodes)

    def beta(self, t, tau):
        """``beta(t, tau) = integral_tau^t u1d(s) ds`` (eq. 13), broadcast over ``t, tau``."""
        t, tau = _pairs(t, tau)
        self._check_span(t, tau)
        return self.U(t) - self.U(tau)

    def transition(self, t, tau):
        """Closed-form ``Phi(t, tau) = exp(A* beta(t, tau))`` (eq. 13), shape ``(N, n-1, n-1)``.

        Entries ``beta^(j-i)/(j-i)!`` for ``j >= i`` (the numeric counterpart of
        :func:`ocp_chained.models.chained.exp_shift`).
        """
        beta = self.beta(t, tau)
        return self._coef * beta[:, None, None] ** self._power


# ---------------------------------------------------------------------------------------
# The nominal system of a problem
# ---------------------------------------------------------------------------------------
def split_applies(problem):
    """Whether the subsystem split (eqs. 8-11) describes ``problem``'s error system.

    True for a tracking problem on the (n,2) chained form with the Lie-group error.
    """
    return (problem.is_tracking and problem.model.kind == "chained" and problem.error == "group"
            and len(chains_of(problem.model)) == 1)


def _u1d_function(problem):
    t = ca.SX.sym("t")
    return ca.Function("u1d", [t], [problem.reference.ud_sx(t)[0]], ["t"], ["u1d"])


def _sqrt_psd(Q):
    lam, V = np.linalg.eigh(Q)
    return (V * np.sqrt(np.clip(lam, 0.0, None))) @ V.T


class _LastSample:
    """``f(t)`` with a one-entry memo, so that ``A(t)`` and ``B(t)`` at the same times share
    one evaluation of the reference state (the memo returns exactly ``f(t)``)."""

    def __init__(self, f):
        self.f, self._t, self._value = f, None, None

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self._t is None or self._t.shape != t.shape or not np.array_equal(self._t, t):
            self._t, self._value = t.copy(), self.f(t)
        return self._value


def _jacobian_system(problem, span):
    """Linearisation of ``problem.dynamics`` at ``x = 0, u = 0`` along the reference."""
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", problem.nx)
    u = ca.SX.sym("u", problem.nu)
    xd = ca.SX.sym("xd", problem.nxd)
    f = problem.dynamics(t, x, u, xd)
    xu, zero = ca.vertcat(x, u), ca.DM.zeros(problem.nx + problem.nu)
    A = ca.substitute(ca.jacobian(f, x), xu, zero)
    B = ca.substitute(ca.jacobian(f, u), xu, zero)
    if problem.uses_reference_state:
        args, aux = [t, xd], _LastSample(problem.reference_state)
        rhs = problem.reference.rhs  # x_d' = f(t, x_d, u_d(t)) ([NearOpt] eq. 2)
    else:
        A, B = (ca.substitute(M, xd, ca.DM.zeros(problem.nxd)) for M in (A, B))
        args, aux, rhs = [t], None, None
    probe = problem.t0
    return LTVSystem(TimeMatrix(ca.Function("A", args, [A]), "A", aux=aux, probe=probe, aux_rhs=rhs),
                     TimeMatrix(ca.Function("B", args, [B]), "B", aux=aux, probe=probe, aux_rhs=rhs),
                     _sqrt_psd(problem.Q), span,
                     name=f"linearisation of {problem.name!r} at x = 0, u = 0")


def nominal_system(problem, span=None, nominal="auto"):
    """The nominal linear time-varying system of a problem.

    Parameters
    ----------
    problem : Problem
    span : (float, float), optional
        Interval for transition matrices and Gramians.
    nominal : {"auto", "split", "jacobian"}
        ``"split"``: the (eq. 11) subsystem ``z' = u1d(t) A* z + B2 v2``, ``y2e = C2 z`` of
        the chained Lie-group error system (``x1e`` is the separate scalar subsystem
        ``x1e' = v1``, eq. 9). ``"jacobian"``: ``A(t) = df/dx``, ``B(t) = df/du`` of
        ``problem.dynamics`` at ``x = 0, u = 0`` with ``xd = problem.reference_state(t)``
        (or at the origin for regulation), and ``C = Q^(1/2)``. ``"auto"`` picks ``"split"``
        where :func:`split_applies`, ``"jacobian"`` otherwise.

    Returns
    -------
    ChainedNominal or LTVSystem
    """
    as_choice(nominal, "nominal", ("auto", "split", "jacobian"))
    if nominal == "split" and not split_applies(problem):
        raise ValueError("nominal: 'split' needs a tracking problem on the (n,2) chained form "
                         f"with the group error (got model {problem.model.kind!r}, "
                         f"error {problem.error!r})")
    if nominal == "jacobian" or not split_applies(problem):
        return _jacobian_system(problem, span)
    return ChainedNominal(_u1d_function(problem), problem.nx, span)




def split_weights(problem):
    """``(q1, Q2, r1, r2)`` of the split cost (eq. 24) of a chained problem.

    The split ``P = diag(p1, P2)`` needs ``Q = diag(q1, Q2)`` (no weight coupling ``x1e``
    with ``z``; the paper's ``Q2 = q2 C2' C2``) and a diagonal ``R = diag(r1, r2)``.

    Raises
    ------
    ProblemError
        Naming ``cost.Q`` or ``cost.R`` when the structure is missing.
    """
    Q, R = problem.Q, problem.R
    if np.any(Q[0, 1:] != 0):
        raise ProblemError("cost.Q", "the subsystem split P = diag(p1, P2) (eq. 27) needs no weight "
                           "coupling x1e with the other states (Q[0, 1:] = 0); use nominal='jacobian'")
    if R.shape != (2, 2) or R[0, 1] != 0:
        raise ProblemError("cost.R", "the subsystem split P = diag(p1, P2) (eq. 27) needs a diagonal "
                           "R = diag(r1, r2); use nominal='jacobian'")
    return float(Q[0, 0]), Q[1:, 1:], float(R[0, 0]), float(R[1, 1])
