"""Reference trajectories: ``x_d' = f(t, x_d, u_d(t))``, ``x_d(t0) = x_d0`` ([NearOpt] eq. 2).

``u_d(t)`` is given by expression strings of ``t`` and stays symbolic (CasADi), so any
derivative of it is exact. ``x_d(t)`` is integrated once, on demand, by CVODES (Adams, at
tight tolerance; compiled, one integrator reused) with a checked quintic Hermite dense
output (:mod:`ocp_chained.dense`), in consecutive chunks of a fixed length (the horizon),
so a value never depends on which times were asked for before.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import expressions
from .dense import CompiledFlow

RTOL = 1e-12
ATOL = 1e-13
DENSE_TOL = 1e-12


class Reference:
    """A reference driven by ``u_d(t)``.

    Parameters
    ----------
    model : Model
        The reference system (the plant model in the problem's coordinates).
    u_exprs : list of str
        One expression of ``t`` per input.
    x0 : array_like
        Reference state at ``t0``.
    t0 : float
        Start time.
    chunk : float
        Length of each integration chunk (the problem's horizon length).

    Attributes
    ----------
    ud : casadi.Function
        ``(t) -> u_d``.
    rhs : casadi.Function
        ``(t, x_d) -> x_d'``, the reference ODE.
    """

    def __init__(self, model, u_exprs, x0, t0=0.0, chunk=10.0):
        self.model = model
        self.u_exprs = list(u_exprs)
        self.x0 = np.asarray(x0, dtype=float)
        self.t0 = float(t0)
        t = ca.SX.sym("t")
        self._ud_expr = expressions.compile_expressions(self.u_exprs, {"t": t}, "reference.u")
        self._t = t
        self.ud = ca.Function("ud", [t], [self._ud_expr], ["t"], ["ud"])
        xd = ca.SX.sym("xd", model.nx)
        self.rhs = ca.Function("fd", [t, xd], [model.f(t, xd, self._ud_expr)])
        self.chunk = float(chunk)
        self._chunks = []  # dense solutions on [t0 + k chunk, t0 + (k+1) chunk]
        self._flow = None

    def ud_sx(self, t):
        """``u_d`` as an SX expression of the symbol (or number) ``t``."""
        return ca.substitute(self._ud_expr, self._t, t) if isinstance(t, ca.SX) else self.ud(t)

    def ud_values(self, t):
        """``u_d`` at the times ``t``: array ``(len(t), nu)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.array(self.ud.map(t.size)(t.reshape(1, -1))).T

    def _extend(self, t_end):
        if self._flow is None:  # one compiled integrator for every chunk (its start a parameter)
            t, x = ca.SX.sym("t"), ca.SX.sym("xd", self.model.nx)
            self._flow = CompiledFlow(t, x, self.rhs(t, x), RTOL, ATOL)
        while self.t0 + len(self._chunks) * self.chunk < t_end:
            k = len(self._chunks)
            a, b = self.t0 + k * self.chunk, self.t0 + (k + 1) * self.chunk
            xa = self.x0 if k == 0 else self._chunks[-1].y[-1]
            try:
                dense = self._flow.solve(a, self.chunk, xa, DENSE_TOL)
            except RuntimeError:  # CVODES gave up: the solution is not finite on the chunk
                dense = None
            if dense is None or not np.all(np.isfinite(dense.y)):
                raise ValueError(f"reference.u: the reference state cannot be integrated on "
                                 f"[{a:g}, {b:g}] (it blows up: the integrator cannot continue)")
            self._chunks.append(dense)

    def xd(self, t):
        """Reference state at the times ``t`` (``t >= t0``): array ``(len(t), nx)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.size == 1 and self._chunks and self.t0 < t[0] <= self.t0 + len(self._chunks) * self.chunk:
            k = min(int((t[0] - self.t0) // self.chunk), len(self._chunks) - 1)
            return self._chunks[k](t[0]).reshape(1, -1)  # the integrators' hot path
        if t.size and t.min() < self.t0 - 1e-12:
            raise ValueError(f"reference state requested at t = {t.min():g} before t0 = {self.t0:g}")
        out = np.tile(self.x0, (t.size, 1))
        if t.size and t.max() > self.t0:
            self._extend(t.max())
            k = np.clip(((t - self.t0) // self.chunk).astype(int), 0, len(self._chunks) - 1)
            for j in np.unique(k[t > self.t0]):
                sel = (k == j) & (t > self.t0)
                out[sel] = self._chunks[j](t[sel]).T
        return out
