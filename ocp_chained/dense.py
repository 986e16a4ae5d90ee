"""Dense output of compiled integrations: quintic Hermite interpolation on a checked grid.

A CasADi integrator (CVODES) returns the solution only on its output grid. Between the
grid points the solution is the quintic Hermite interpolant of ``y``, ``y'`` and ``y''``
(both derivatives from the ODE itself, so they are exact for the computed ``y``); its error
is ``O(h^6)``. The grid is chosen by measurement: the interpolant through every other point
predicts the points in between, that gap estimates the half grid's error, and the full
grid's is ``2^-6`` of it; the grid is refined until the estimate meets the tolerance.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["CompiledFlow", "HermiteDense", "cvodes_options", "dense_output", "first_grid"]

FIRST_GRID, MAX_GRID = 1025, (1 << 19) + 1
POINTS_PER_TIME = 32  # where a first grid starts on a long span (then refined by measurement)


def cvodes_options(rtol, atol, max_num_steps=10_000_000, adams=True):
    """CVODES settings of the compiled integrations: Adams-Moulton (smooth, non-stiff data;
    ``adams=False``: CVODES' BDF), Newton with the exact Jacobian, by default no step limit
    to speak of, failures reported as exceptions only (no solver chatter on stderr)."""
    return {"reltol": rtol, "abstol": atol, "max_num_steps": max_num_steps,
            **({"linear_multistep_method": "adams"} if adams else {}),
            "disable_internal_warnings": True, "show_eval_warnings": False}


def first_grid(length):
    """A first grid size ``2^j + 1`` for a span of ``length`` time units: ``POINTS_PER_TIME``
    points a unit, at least ``FIRST_GRID``, at most 16385 (the check refines it if need be)."""
    need = max(FIRST_GRID - 1, min(16384, POINTS_PER_TIME * length))
    return 2 ** math.ceil(math.log2(need)) + 1


def _hermite5(s, h, y0, d0, c0, y1, d1, c1):
    """Quintic Hermite interpolant on one interval: values, first and second derivatives
    at both ends (``(N, k)`` each), at the local coordinates ``s`` in ``[0, 1]`` (``(N, 1)``)."""
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    return ((1 - 10 * s3 + 15 * s4 - 6 * s5) * y0 + h * (s - 6 * s3 + 8 * s4 - 3 * s5) * d0
            + h * h * 0.5 * (s2 - 3 * s3 + 3 * s4 - s5) * c0 + (10 * s3 - 15 * s4 + 6 * s5) * y1
            + h * (-4 * s3 + 7 * s4 - 3 * s5) * d1 + h * h * 0.5 * (s3 - 2 * s4 + s5) * c1)


def _power_coefficients(h, y0, d0, c0, y1, d1, c1):
    """The interpolant of :func:`_hermite5` as ``sum_p a_p s^p``: ``a`` of shape ``(N, 6, k)``."""
    d0, d1, c0, c1 = h * d0, h * d1, 0.5 * h * h * c0, 0.5 * h * h * c1
    dy = y1 - y0
    return np.stack([y0, d0, c0, 10 * dy - 6 * d0 - 4 * d1 - 3 * c0 + c1,
                     -15 * dy + 8 * d0 + 7 * d1 + 3 * c0 - 2 * c1, 6 * dy - 3 * d0 - 3 * d1 - c0 + c1], axis=1)


COEFFICIENT_BYTES = 64 << 20
"""Above this size a :class:`HermiteDense` keeps no power coefficients (it evaluates the
Hermite form from the samples instead, a little slower)."""


class HermiteDense:
    """``y(t)`` from samples ``y``, ``y'``, ``y''`` (``(K, k)`` each) at increasing ``times``.

    The first call turns the samples into power-basis coefficients per interval (six times
    the samples' memory, up to :data:`COEFFICIENT_BYTES`), so that a call is one gather and
    one small product; the values equal the Hermite form's to rounding.

    Attributes
    ----------
    times : ndarray (K,)
    error_estimate : float or None
        The measured relative interpolation error (:func:`dense_output`).
    """

    def __init__(self, times, y, dy, ddy, error_estimate=None):
        self.times, self.y, self.dy, self.ddy = times, y, dy, ddy
        self.error_estimate = error_estimate
        self._coefficients = None

    def part(self, columns):
        """The interpolant of the components ``columns`` (a slice or index array) only."""
        return HermiteDense(self.times, self.y[:, columns], self.dy[:, columns], self.ddy[:, columns],
                            self.error_estimate)

    def __call__(self, t):
        """``y(t)`` as ``(k, len(t))``, like SciPy's dense output (clamped to the end intervals)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = self.times
        i = np.clip(np.searchsorted(x, t, side="right") - 1, 0, x.size - 2)
        j = i + 1
        h = x[j] - x[i]
        s = (t - x[i]) / h
        if self._coefficients is None and 6 * self.y.nbytes <= COEFFICIENT_BYTES:
            hh = np.diff(x)[:, None]
            self._coefficients = _power_coefficients(hh, self.y[:-1], self.dy[:-1], self.ddy[:-1],
                                                     self.y[1:], self.dy[1:], self.ddy[1:])
        if self._coefficients is not None:
            return np.einsum("np,npk->kn", np.vander(s, 6, increasing=True), self._coefficients[i])
        h, s = h[:, None], s[:, None]
        return _hermite5(s, h, self.y[i], self.dy[i], self.ddy[i], self.y[j], self.dy[j], self.ddy[j]).T


def dense_output(run, derivatives, tol, columns=None, first=FIRST_GRID):
    """A checked quintic Hermite dense output of a compiled integration.

    Parameters
    ----------
    run : callable
        ``m -> (times (m,), Y (m, k))``: the solution on ``m`` equally spaced points.
    derivatives : callable
        ``(times, Y) -> (Y', Y'')``, each ``(m, k)``, from the ODE.
    tol : float
        Relative accuracy asked of the interpolant (relative to ``max |y|`` of ``columns``).
    columns : slice, optional
        The components the accuracy is asked of (default: all).
    first : int
        The first grid's size (odd).

    Returns
    -------
    HermiteDense
        On the first grid whose estimate meets ``tol`` (or the largest allowed,
        ``MAX_GRID``, with its estimate recorded).
    """
    columns = slice(None) if columns is None else columns
    m = first
    while True:
        times, Y = run(m)
        d1, d2 = derivatives(times, Y)
        coarse = HermiteDense(times[::2], Y[::2], d1[::2], d2[::2])
        gap = np.abs(coarse(times[1::2]).T[:, columns] - Y[1::2, columns]).max(initial=0.0)
        scale = max(np.abs(Y[:, columns]).max(initial=0.0), np.finfo(float).tiny)
        estimate = gap / scale / 64.0  # error ~ h^6: the full grid's is 2^-6 of the half grid's
        if estimate <= tol or m >= MAX_GRID:
            return HermiteDense(times, Y, d1, d2, float(estimate))
        # the next grid from the h^6 law (a little beyond it), as 2^j + 1 points
        need = (m - 1) * 1.2 * (estimate / tol) ** (1.0 / 6.0)
        m = min(MAX_GRID, 2 ** max(math.ceil(math.log2(need)), int(math.log2(m - 1)) + 1) + 1)


class CompiledFlow:
    """``y' = f(t, y)`` (CasADi SX) integrated by CVODES, forward or backward in time, with a
    checked quintic Hermite dense output (:func:`dense_output`).

    One integrator per output-grid size is built and kept; the start time is a parameter,
    so integrations from other starts or states reuse it.

    Parameters
    ----------
    t, y : casadi.SX
        The time symbol and the state.
    ydot : casadi.SX
        ``f(t, y)``.
    rtol, atol : float
        CVODES tolerances (:func:`cvodes_options`).
    backward : bool
        Integrate from the start time down (``s = t_start - t``).

    Attributes
    ----------
    nfev : int
        Right-hand-side evaluations of the last integration.
    """

    def __init__(self, t, y, ydot, rtol, atol, backward=False):
        start, s = ca.SX.sym("t_start"), ca.SX.sym("s")
        self._sign = -1.0 if backward else 1.0
        self._dae = {"x": y, "p": start, "t": s, "ode": self._sign * ca.substitute(ydot, t, start + self._sign * s)}
        # y'' = dy'/dt + dy'/dy y' along the flow
        self._rates = ca.Function("rates", [t, y], [ydot, ca.jacobian(ydot, t) + ca.jtimes(ydot, y, ydot)])
        self._options = cvodes_options(rtol, atol)
        self._integrators = {}
        self.nfev = 0

    def solve(self, t_start, length, y_start, tol, columns=None):
        """The solution over ``length`` time units from ``y(t_start) = y_start``.

        Returns
        -------
        HermiteDense
            On increasing times (``[t_start - length, t_start]`` backward); its rows ``y``
            are the states there. Raises ``RuntimeError`` where CVODES cannot continue.
        """
        y_start = np.asarray(y_start, dtype=float).ravel()

        def run(m):
            key = (float(length), m)
            if key not in self._integrators:
                grid = np.linspace(0.0, length, m)[1:]
                self._integrators[key] = ca.integrator("flow", "cvodes", self._dae, 0.0, grid, self._options)
            integrator = self._integrators[key]
            out = np.asarray(integrator(x0=y_start, p=t_start)["xf"])
            self.nfev = int(integrator.stats().get("nfevals", 0))
            Y = np.column_stack([y_start, out]).T
            times = t_start + self._sign * np.linspace(0.0, length, m)
            return (times, Y) if self._sign > 0 else (times[::-1].copy(), Y[::-1].copy())

        def derivatives(times, Y):
            return tuple(np.asarray(v).T for v in self._rates(times[None, :], Y.T))

        return dense_output(run, derivatives, tol, columns=columns, first=first_grid(length))
