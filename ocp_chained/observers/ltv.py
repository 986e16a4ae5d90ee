"""LTV observer of the chained error system from the output ``y_e = (x1e, x2e)`` ([NearOpt], eqs. 58-60).

    zhat' = A2(u1d) zhat + B2 v2 + G2(zhat) v1 + F2(x1e, u2d) x1e + L(t) (z1 - zhat1)     (58)
    L(t)  = S_o(t - delta_o, t)^{-1} C2'                                                  (60)
    [S_o]_ij = ∫_{t-delta_o}^{t} beta_mu(s, t)^(i+j-2) / ((i-1)! (j-1)!) ds,   beta_mu(s, t) = ∫_t^s mu

with ``mu = u1d + v1*`` and ``v1*(t) = -sqrt(q1/r1) x1e(t0) exp(-sqrt(q1/r1)(t - t0))``, the
exact first-subsystem input of every [NearOpt] law (eq. 39 applied to the first subsystem (8)). Both integrals are
Gauss-Legendre quadratures written symbolically in ``t`` (CasADi), so ``L(t)`` is a
closed-form expression of ``t``; for ``t < t0 + delta_o`` the window reaches before ``t0``
and ``mu`` is extrapolated analytically, as the paper's closed form implies (our reading; the text is ambiguous here).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..laws.base import Observer
from ..ltv import gauss_legendre
from ..models.chained import subsystems

N_GAUSS = 24  # nodes of each Gauss-Legendre rule; exact to round-off for these smooth mu


def mu_expression(problem, t):
    """``mu(t) = u1d(t) + v1*(t)`` as an SX expression of ``t``."""
    q1, r1 = problem.Q[0, 0], problem.R[0, 0]
    c = math.sqrt(q1 / r1)
    x1e0 = problem.x0[0]
    return problem.reference.ud_sx(t)[0] - c * x1e0 * ca.exp(-c * (t - problem.t0))


def gain_expressions(problem, delta):
    """``(t, S_o(t - delta, t), L(t))`` as SX: the observability Gramian of (60) and the gain."""
    n = problem.nx
    m = n - 1
    t = ca.SX.sym("t")
    nodes, weights = gauss_legendre(N_GAUSS)
    mu_fun = ca.Function("mu", [t], [mu_expression(problem, t)])
    s_vals = t - delta + delta * nodes  # outer nodes s_k in [t - delta, t]
    mu_nodes = mu_fun.map(N_GAUSS)  # mu at the inner nodes of one s_k, in one call
    inner_r, inner_w = ca.DM(nodes).T, ca.DM(weights)
    S = ca.SX.zeros(m, m)
    for sk, wk in zip(ca.vertsplit(s_vals), weights):
        # beta_mu(s, t) = ∫_t^s mu = (s - t) ∫_0^1 mu(t + (s - t) r) dr
        beta = (sk - t) * ca.mtimes(mu_nodes(t + (sk - t) * inner_r), inner_w)
        for i in range(m):
            for j in range(m):
                S[i, j] += float(delta * wk) * beta ** (i + j) / (math.factorial(i) * math.factorial(j))
    C2T = ca.DM(subsystems(n)["C2"]).T
    L = ca.solve(S, C2T)
    return t, S, L


def ltv_observer(problem, delta=2.0, zhat0=None):
    """The observer (58)-(60) for a chained group-error tracking problem.

    Parameters
    ----------
    problem : Problem
        A tracking problem of the ``chained`` model with the group error.
    delta : float
        The window ``delta_o`` of the Gramian (60) ([NearOpt] Sec. V: 2).
    zhat0 : array_like, optional
        Initial estimate of ``z = (x2e, ..., xne)``; by default the measured ``x2e(0)``
        followed by zeros ([NearOpt] Sec. V: ``(-1, 0, 0)``).

    Returns
    -------
    Observer
        With ``f(t, zhat, x, u)`` using ``x`` only through ``y_e = (x1e, x2e)``,
        ``estimate(t, zhat, x) = (x1e, zhat)`` and ``gain`` (``t -> L(t)``).
    """
    if not delta > 0:
        raise ValueError(f"delta: expected a positive window length, got {delta!r}")
    n = problem.nx
    sub = subsystems(n)
    t, S, L = gain_expressions(problem, float(delta))
    zh = ca.SX.sym("zhat", n - 1)
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", 2)
    ud = problem.reference.ud_sx(t)
    x1e, z1 = x[0], x[1]  # the measured output
    zdot = (ud[0] * sub["Astar"] @ zh + sub["B2"] * u[1] + sub["G2"](zh) * u[0]
            + sub["F2"](x1e, ud[1]) * x1e + L * (z1 - zh[0]))
    f = ca.Function("ltv_observer", [t, zh, x, u], [zdot], ["t", "xhat", "x", "u"], ["xhat_dot"])
    estimate = ca.Function("estimate", [t, zh, x], [ca.vertcat(x1e, zh)], ["t", "xhat", "x"], ["xe_hat"])
    z0 = np.zeros(n - 1)
    z0[0] = problem.x0[1]
    if zhat0 is not None:
        z0 = np.asarray(zhat0, dtype=float)
        if z0.shape != (n - 1,):
            raise ValueError(f"zhat0: expected {n - 1} numbers, got {zhat0!r}")
    return Observer(f=f, x0=z0, estimate=estimate, gain=ca.Function("L", [t], [L]))


def observer_gramian(problem, delta=2.0):
    """CasADi Function ``t -> S_o(t - delta, t)`` of (60)."""
    t, S, _ = gain_expressions(problem, float(delta))
    return ca.Function("S_o", [t], [S])
