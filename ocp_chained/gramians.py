"""Linear time-varying nominal systems: transition matrices, Gramians and UCC/UCO reports.

[NearOpt] (near-optimal tracking of (n,2) chained systems), eqs. 11-16 and Def. 1:

* the nominal LTV subsystem (eq. 11) ``z' = u1d(t) A* z + B2 v2``, ``y2e = C2 z``, whose
  transition matrix is closed form (eq. 13): ``Phi(t, tau) = exp(A* beta(t, tau))`` with
  ``beta(t, tau) = integral_tau^t u1d``;
* any LTV system ``x' = A(t) x + B(t) u``, ``y = C(t) x`` with a numerical transition matrix;
* the controllability Gramian (eq. 12) ``W_c(t, t+d) = int_t^{t+d} Phi(t,s) B B' Phi(t,s)' ds``
  and the observability Gramian (eq. 16) ``W_o(t, t+d) = int_t^{t+d} Phi(s,t)' C' C Phi(s,t) ds``
  by adaptive composite Gauss-Legendre quadrature;
* a uniform-complete-controllability / observability report over a horizon (Def. 1, tested numerically):
  ``lambda_min``, ``lambda_max`` of the Gramian against the window start, their extremes,
  ``max ||Phi(t, t+d)||`` and a verdict that includes a trend test (see :func:`gramian_report`).

The nominal system of a :class:`~ocp_chained.problem.Problem` is built by
:func:`nominal_system`: the (eq. 11) subsystem for the chained form with the Lie-group error,
the Jacobian linearisation of the problem dynamics at ``x = 0, u = 0`` otherwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from .models.chained import chains_of, subsystems

__all__ = ["TimeMatrix", "Antiderivative", "LTVSystem", "ChainedNominal", "nominal_system",
           "split_applies", "gramian", "GramianReport", "gramian_report", "ucc_report",
           "uco_report"]

_EPS = np.finfo(float).eps
_MAP_BLOCK = 2048      # size of the one vectorised (mapped) copy of a CasADi Function
_QUAD_CHUNK = 1 << 18  # quadrature nodes evaluated per batch (memory bound)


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

    Attributes
    ----------
    shape : tuple of int
    constant : bool
    """

    def __init__(self, value, name, aux=None, probe=0.0):
        self.name = name
        self._aux = aux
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

    def __call__(self, t):
        """The matrix at the scalar time ``t`` (2-D array)."""
        if self._const is not None:
            return self._const
        if self._fn is not None:
            args = (t,) if self._aux is None else (t, self._aux(t)[0])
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
        aux = None if self._aux is None else np.atleast_2d(self._aux(t))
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


def _gauss_legendre(nodes):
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
        lo, hi = self.span
        n = self.n
        sol = solve_ivp(lambda t, x: (self.A(t) @ x.reshape(n, n)).ravel(), (lo, hi),
                        np.eye(n).ravel(), method="DOP853", rtol=self.rtol, atol=self.atol,
                        dense_output=True)
        if not sol.success:
            raise RuntimeError(f"fundamental matrix of {self.name} failed: {sol.message}")
        return sol.sol

    def _X(self, t):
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
    else:
        A, B = (ca.substitute(M, xd, ca.DM.zeros(problem.nxd)) for M in (A, B))
        args, aux = [t], None
    probe = problem.t0
    return LTVSystem(TimeMatrix(ca.Function("A", args, [A]), "A", aux=aux, probe=probe),
                     TimeMatrix(ca.Function("B", args, [B]), "B", aux=aux, probe=probe),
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
    if nominal not in ("auto", "split", "jacobian"):
        raise ValueError(f"nominal: expected 'auto', 'split' or 'jacobian', got {nominal!r}")
    if nominal == "split" and not split_applies(problem):
        raise ValueError("nominal: 'split' needs a tracking problem on the (n,2) chained form "
                         f"with the group error (got model {problem.model.kind!r}, "
                         f"error {problem.error!r})")
    if nominal == "jacobian" or not split_applies(problem):
        return _jacobian_system(problem, span)
    return ChainedNominal(_u1d_function(problem), problem.nx, span)


# ---------------------------------------------------------------------------------------
# Gramians
# ---------------------------------------------------------------------------------------
_KINDS = ("controllability", "observability")


def _kernel(system, kind):
    if kind not in _KINDS:
        raise ValueError(f"kind: expected one of {list(_KINDS)}, got {kind!r}")
    return system.controllability_kernel if kind == "controllability" else system.observability_kernel


def _composite(kernel, t, window, panels, x, w):
    """Composite Gauss-Legendre ``int_t^{t+window} g g^T`` with ``g = kernel(t, s)``."""
    per = panels * x.size
    s = (t[:, None] + window * ((np.arange(panels)[:, None] + x) / panels).ravel()).ravel()
    tt = np.repeat(t, per)
    wts = np.tile(np.tile(w, panels) * (window / panels), t.size)
    parts = []
    step = max(per, (_QUAD_CHUNK // per) * per)
    for a in range(0, s.size, step):
        g = kernel(tt[a:a + step], s[a:a + step])
        # nodes on the last, contiguous axis, so that numpy sums them pairwise
        G = np.ascontiguousarray(np.einsum("k,kir,kjr->ijk", wts[a:a + step], g, g))
        G = G.reshape(G.shape[0], G.shape[1], -1, per).sum(axis=-1)
        parts.append(np.moveaxis(G, -1, 0))
    out = np.concatenate(parts)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def gramian(system, t, window, kind="controllability", *, rtol=1e-8, nodes=16, panel=1.0,
            max_panels=1 << 17):
    """Controllability (eq. 12) or observability (eq. 16) Gramian over ``[t, t + window]``.

    Parameters
    ----------
    system : LTVSystem
    t : float or array_like
        Window starts.
    window : float
        The window length ``delta > 0``.
    kind : {"controllability", "observability"}
    rtol : float, default 1e-8
        Each window's panel count is doubled until two successive composite
        Gauss-Legendre results differ by at most ``rtol * lambda_min(W) + 64 eps ||W||``
        (spectral norm), so that even ``lambda_min`` is accurate.
    nodes : int, default 16
        Gauss-Legendre nodes per panel.
    panel : float, default 1.0
        Initial panel width.
    max_panels : int
        Limit of the doubling; exceeding it raises ``RuntimeError``.

    Returns
    -------
    ndarray, shape (N, n, n)
    """
    if not window > 0:
        raise ValueError(f"window: expected a positive length, got {window!r}")
    t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
    kernel = _kernel(system, kind)
    x, w = _gauss_legendre(nodes)
    panels = max(2, math.ceil(window / panel))
    W = _composite(kernel, t, window, panels, x, w)
    active = np.arange(t.size)
    while active.size:
        panels *= 2
        if panels > max_panels:
            raise RuntimeError(f"gramian: no convergence with {max_panels} panels for window "
                               f"starts {t[active][:5]} (window = {window:g})")
        Wn = _composite(kernel, t[active], window, panels, x, w)
        lam = np.linalg.eigvalsh(Wn)
        err = np.abs(np.linalg.eigvalsh(Wn - W[active])).max(axis=1)
        scale = np.abs(lam).max(axis=1)
        done = err <= rtol * np.clip(lam[:, 0], 0.0, None) + 64 * _EPS * scale
        W[active] = Wn
        active = active[~done]
    return W


# ---------------------------------------------------------------------------------------
# UCC / UCO report
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GramianReport:
    """Uniform complete controllability / observability over a horizon ([NearOpt] Def. 1).

    Attributes
    ----------
    kind : str
        ``"controllability"`` (UCC, eq. 12) or ``"observability"`` (UCO, eq. 16).
    window : float
        ``delta``.
    t : ndarray
        Window starts.
    lambda_min, lambda_max : ndarray
        Extreme eigenvalues of the Gramian over ``[t, t + delta]``.
    lambda_min_min : float
        ``a1 = min_t lambda_min`` (refined between grid points when asked).
    t_lambda_min : float
        Where it is attained.
    lambda_max_max : float
        ``a2 = max_t lambda_max``.
    phi_norm_max : float
        ``a3 = max_t ||Phi(t, t + delta)||_2``.
    block_t : ndarray
        Start times of the trend-test blocks.
    block_minima : ndarray
        ``min lambda_min`` over each block.
    trend_decay : float
        ``block_minima[-1] / block_minima[K//2 - 1]``: the factor by which the block
        minimum fell over the second half of the horizon.
    trend : bool
        Whether a downward trend was found (see :func:`gramian_report`).
    trend_start : float or None
        Start of the last run of blocks in which ``lambda_min`` kept falling
        (where uniformity is lost), ``None`` without a trend.
    verdict : str
        ``"uniform"`` or ``"not uniform"``.
    """

    kind: str
    window: float
    t: np.ndarray
    lambda_min: np.ndarray
    lambda_max: np.ndarray
    lambda_min_min: float
    t_lambda_min: float
    lambda_max_max: float
    phi_norm_max: float
    block_t: np.ndarray
    block_minima: np.ndarray
    trend_decay: float
    trend: bool
    trend_start: float | None
    verdict: str

    def summary(self):
        """One line: the extremes, the trend and the verdict."""
        tag = "UCC" if self.kind == "controllability" else "UCO"
        trend = (f"downward trend from t = {self.trend_start:g} (decay {self.trend_decay:.3g})"
                 if self.trend else f"no downward trend (decay {self.trend_decay:.3g})")
        return (f"{tag}, window {self.window:g} on [{self.t[0]:g}, {self.t[-1]:g}]: "
                f"min lambda_min = {self.lambda_min_min:.4g} at t = {self.t_lambda_min:.4g}, "
                f"max lambda_max = {self.lambda_max_max:.4g}, max ||Phi|| = {self.phi_norm_max:.4g}; "
                f"{trend}: {self.verdict}")


def _trend(t, lam, n_blocks, trend_ratio):
    """Block-minimum trend test (see :func:`gramian_report`)."""
    blocks = np.array_split(np.arange(t.size), n_blocks)
    minima = np.array([lam[b].min() for b in blocks])
    starts = np.array([t[b[0]] for b in blocks])
    half = n_blocks // 2
    falling = minima[1:] < minima[:-1]           # block k sets a new low against block k-1
    decay = minima[-1] / minima[half - 1] if minima[half - 1] > 0 else 0.0
    trend = bool(np.all(falling[half - 1:]) and decay < trend_ratio)
    start = None
    if trend:
        k = n_blocks - 1
        while k > 0 and falling[k - 1]:
            k -= 1
        start = float(starts[k])
    return starts, minima, float(decay), trend, start


def gramian_report(system, window, t, *, kind="controllability", refine=True, tol=1e-12,
                   n_blocks=8, trend_ratio=0.5, rtol=1e-8):
    """UCC / UCO report of an LTV system over window starts ``t`` ([NearOpt] Def. 1).

    Parameters
    ----------
    system : LTVSystem
        Its span must contain ``[t[0], t[-1] + window]``.
    window : float
        ``delta > 0``.
    t : array_like
        Increasing window starts (at least ``2 n_blocks`` of them).
    kind : {"controllability", "observability"}
    refine : bool, default True
        Refine ``min lambda_min`` between the neighbours of the grid minimum (bounded
        Brent search) when that minimum is interior; a minimum at the first or last
        window start is a boundary value of the horizon and is kept.
    tol : float, default 1e-12
        ``a1`` must exceed ``tol * a2``: below that the Gramian is singular in double
        precision.
    n_blocks : int, default 8
        Blocks of the trend test (even, >= 2).
    trend_ratio : float, default 0.5
        Threshold of the trend test.
    rtol : float
        Quadrature tolerance, see :func:`gramian`.

    Returns
    -------
    GramianReport

    Notes
    -----
    Trend test ("no downward trend as t grows": uniformity in Def. 1 over a finite horizon). The window starts are
    split into ``n_blocks`` equal consecutive blocks and ``m_k = min lambda_min`` is taken
    on each. A downward trend is declared when (i) every block of the second half sets a
    new low against the block before it (``m_k < m_{k-1}`` for ``k >= K/2``), and (ii) the
    minimum fell by more than ``trend_ratio`` over the second half
    (``m_K / m_{K/2} < trend_ratio``). (i) separates a sustained decay from isolated dips
    (a periodic ``u1d`` passing slowly through zero gives dips that recover); (ii)
    ignores a levelling-off plateau. The verdict is ``"uniform"`` when ``a1 > tol * a2``
    and there is no downward trend; a finite horizon can only support, not prove,
    uniformity.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
    if n_blocks < 2 or n_blocks % 2:
        raise ValueError(f"n_blocks: expected an even integer >= 2, got {n_blocks!r}")
    if t.size < 2 * n_blocks or np.any(np.diff(t) <= 0):
        raise ValueError(f"t: expected at least {2 * n_blocks} increasing window starts")
    W = gramian(system, t, window, kind, rtol=rtol)
    lam = np.linalg.eigvalsh(W)
    lmin, lmax = lam[:, 0], lam[:, -1]
    i = int(np.argmin(lmin))
    a1, t_a1 = float(lmin[i]), float(t[i])
    if refine and 0 < i < t.size - 1:
        lo, hi = t[i - 1], t[i + 1]
        res = minimize_scalar(
            lambda s: np.linalg.eigvalsh(gramian(system, s, window, kind, rtol=rtol))[0, 0],
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-4 * (hi - lo)})
        if res.fun < a1:
            a1, t_a1 = float(res.fun), float(res.x)
    a2 = float(lmax.max())
    phi = float(np.linalg.norm(system.transition(t, t + window), ord=2, axis=(1, 2)).max())
    starts, minima, decay, trend, start = _trend(t, lmin, n_blocks, trend_ratio)
    uniform = a1 > tol * a2 and not trend
    return GramianReport(kind, float(window), t, lmin, lmax, a1, t_a1, a2, phi, starts, minima,
                         decay, trend, start, "uniform" if uniform else "not uniform")


def _report(source, window, kind, t, num, nominal, options):
    from .problem import Problem

    if isinstance(source, Problem):
        if t is None:
            t = np.linspace(source.t0, source.tf, num)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        system = nominal_system(source, (float(t.min()), float(t.max()) + window), nominal)
    elif isinstance(source, LTVSystem):
        system = source
        if t is None:
            if system.span is None:
                raise ValueError("t: give the window starts (the system has no span)")
            t = np.linspace(system.span[0], system.span[1] - window, num)
    else:
        raise TypeError(f"source: expected a Problem or an LTVSystem, got {type(source).__name__}")
    return gramian_report(system, window, t, kind=kind, **options)


def ucc_report(source, window, *, t=None, num=401, nominal="auto", **options):
    """Uniform complete controllability report ([NearOpt] Def. 1).

    Parameters
    ----------
    source : Problem or LTVSystem
        For a problem, its nominal system (:func:`nominal_system`; for the chained
        Lie-group error this is the (eq. 11) subsystem).
    window : float
        ``delta``.
    t : array_like, optional
        Window starts; default ``num`` points on ``[t0, tf]`` for a problem, on
        ``[span[0], span[1] - window]`` for a system.
    num : int, default 401
    nominal : {"auto", "split", "jacobian"}
        For a problem, see :func:`nominal_system`.
    **options
        Passed to :func:`gramian_report` (``refine``, ``tol``, ``n_blocks``,
        ``trend_ratio``, ``rtol``).

    Returns
    -------
    GramianReport
    """
    return _report(source, window, "controllability", t, num, nominal, options)


def uco_report(source, window, *, t=None, num=401, nominal="auto", **options):
    """Uniform complete observability report (Def. 4, eq. 16); as :func:`ucc_report`."""
    return _report(source, window, "observability", t, num, nominal, options)
