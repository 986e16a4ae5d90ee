"""Switching input-state-scaling laws for uncertain chained systems ([Xi 2003]).

Source: Xi, Feng, Jiang and Cheng, "A switching algorithm for global exponential
stabilization of uncertain chained systems", IEEE TAC 48(10) (2003) 1793-1798. Equation
numbers are the paper's. The plant is the perturbed chained system (1)
(:mod:`ocp_chained.models.uncertain`); a law is built from the *bounds* of Assumptions 1-2
(the problem's ``[uncertainty]`` table) and never reads the true gains or drifts.

Common structure (Theorem 3):

* ``u0``: the exponential regulator (5)/(18) ``u0 = -(lambda0 + gamma0(x0)/c01) x0``, or in
  phase 1 of the switching case (14) ``u0 = mu - gamma0(x0) x0 / c01``;
* the input-state scaling (6) ``xi_i = x_i / u0^(n-1-i)``, which turns the ``x``-subsystem
  into the lower-triangular system (7)-(9);
* a backstepping law ``u`` for the scaled system, (13);
* case selection by the initial state: (iii) ``x0(0) != 0``: the regulator from the start;
  (ii) ``(x0, x)(0) = 0``: ``u0 = u = 0`` (16)-(17); (i) ``x0(0) = 0, x(0) != 0``: phase 1 on
  ``[0, t_s)``, then the regulator, with ``u0`` jumping at ``t_s``. The modes are those of a
  :class:`~ocp_chained.laws.hybrid.HybridLaw`; the simulator stops exactly at ``t_s``.

Switching time (Theorem 3): ``t_s = min{eps, c01 / (2 c02 T0(mu c02 |x(0)|)), |x(0)|}`` with
``T0(s) = max_{|tau| <= s} (rho + gamma0(tau)) = rho + a0 + b0 s^2`` for
``gamma0 = a0 + b0 x0^2`` (``ts_rule="general"``, the default). The unicycle example prints
``min{eps, p2max / (2 rho p1min), |x(0)|}`` instead, which does not follow from the general
formula (with ``d0 = p2``, ``T0 = rho`` that gives ``p2min / (2 rho p2max)``); it is kept as
``ts_rule="printed"``, generalised as ``c02 / (2 rho c_{n-1,1})`` (``d0 = p2``,
``d_{n-1} = p1`` in the example). Any ``t_s`` in ``(0, |x(0)|]`` gives convergence when
``gamma0 = 0``.

Laws:

``scaling_switching``
    General ``n``, robust. The paper gives the virtual controls only existentially
    (``phi_ij`` "derived from backstepping"); this is a constructive instance. Scalar virtual
    gains ``k_i(x0)`` (so ``alpha_i = -k_i z_i``): ``z1 = xi_1``, ``z_{i+1} = xi_{i+1} + k_i z_i``,
    ``u = -k_{n-1} z_{n-1}``. Along (7)-(9) ``z' = H z`` with ``H`` lower Hessenberg,
    ``H_{i,i+1} = d_i`` and every entry affine in the unknowns ``d_i``, ``omega = u0'/u0``,
    ``x0'`` and ``theta`` (``phi_i = theta_i . (x1..x_i)``, ``|theta_i| <= gamma_i``). Each
    entry is bounded over the uncertainty box symbolically (CasADi), each cross term
    ``|H_ij z_i z_j|`` split by Young's inequality with weight ``eta`` onto the later index,
    and ``k_i`` chosen so that ``V = |z|^2 / 2`` obeys ``V' <= -sum_i lambda_i z_i^2``
    (the role of (12); the margins ``eta`` replace the paper's ``-i + j``).
    Bounds used: ``|omega| <= |1 + x0 g'/g| (c02 g + gamma0)`` with ``g = lambda0 + gamma0/c01``
    in the regulator phase, ``|omega| <= |gamma0 + x0 gamma0'| (c02 + |x0| gamma0 / |u0|) / c01``
    in phase 1 (both re-derived from ``u0 = -g x0`` and (14); the paper's Theorem 2 bound is an
    upper bound of the first), ``|x0'| <= c02 |u0| + |x0| gamma0``.
``scaling_ideal``
    The ideal chained case (``d_i = 1, phi_i = 0``, Remark 2), exact-cancellation
    backstepping of the linear time-invariant scaled system ``xi' = A xi + e_{n-1} u``,
    ``A_ii = (n-1-i) lambda0`` (0 in phase 1), ``A_{i,i+1} = 1``, with the gain recursion
    ``k_i = -(e_{i-1} - k_{i-2}) - lambda_i (e_i - k_{i-1}) - A_ii e_i + k_{i-1} A``, ``u = k_{n-1} xi``;
    then ``z_i' = -z_{i-1} - lambda_i z_i + z_{i+1}``.
``scaling_unicycle``
    The unicycle controller of the example (21) (the equation at the bottom of the paper's
    last page), with ``V = (z1^2 + z2^2)/2``, ``z2 = xi_2 + lambda3 xi_1`` (phase 1:
    ``lambda1``). Condition ``lambda1 > max(1/p1min, 1/p2min)``: the paper prints
    ``1/p1min``, but its own Lyapunov step needs ``p2min lambda1 > 1``.

The K-exponential (Lyapunov) stability claimed by the paper is *not* asserted: in the
direct case ``sup |x2| >= |x1(0)| / |x0(0)|`` for any law with ``u0 = -lambda0 x0``, so the
peak does not shrink with the initial state (tested).
"""
from __future__ import annotations

import math
import numbers

import casadi as ca
import numpy as np

from ..models.uncertain import chained_bounds, chained_instance, unit_bounds
from .base import register_law
from .hybrid import HybridLaw

__all__ = ["scaling_switching", "scaling_ideal", "scaling_unicycle", "switching_time",
           "ideal_gains", "robust_gains", "TS_RULES"]

TS_RULES = ("general", "printed")
_UNICYCLE = ("unicycle", "unicycle_chained")


# ---------------------------------------------------------------------------------------
# Checks and shared pieces
# ---------------------------------------------------------------------------------------
def _positive(law, name, value):
    ok = not isinstance(value, bool) and isinstance(value, numbers.Real) \
        and math.isfinite(float(value)) and float(value) > 0.0
    if not ok:
        raise ValueError(f"law {law}: {name}: expected a positive finite real number, got {value!r}")
    return float(value)


def _lambdas(law, value, m, default):
    if value is None:
        return [float(default)] * m
    if not isinstance(value, (list, tuple)) or len(value) != m:
        raise ValueError(f"law {law}: lambdas: expected a list of {m} positive numbers "
                         f"(lambda_1..lambda_{m}), got {value!r}")
    return [_positive(law, f"lambdas[{i}]", v) for i, v in enumerate(value)]


def _instance(problem, law):
    inst = None if problem.is_tracking else chained_instance(problem.model)
    if inst is None:
        raise ValueError(f"law {law}: problem {problem.name!r} is not a regulation problem of an "
                         f"uncertain chained system (model {problem.model.kind!r}); the law needs "
                         "the chained, uncertain_chained, unicycle or unicycle_chained model")
    return inst


def _bounds(problem, law):
    try:
        return chained_bounds(problem.model, problem.uncertainty)
    except ValueError as exc:
        raise ValueError(f"law {law}: {exc}") from None


def switching_time(bounds, mu, epsilon, rho, x_norm, rule="general"):
    """Theorem 3's switching time ``t_s(|x(0)|)``.

    Parameters
    ----------
    bounds : ChainedBounds
    mu, epsilon, rho : float
    x_norm : float
        ``|x(0)| = |(x1, .., x_{n-1})(0)|``.
    rule : {"general", "printed"}
        ``"general"``: ``min{eps, c01 / (2 c02 T0(mu c02 |x(0)|)), |x(0)|}``,
        ``T0(s) = rho + a0 + b0 s^2``; ``"printed"``: the unicycle example's
        ``min{eps, c02 / (2 rho c_{n-1,1}), |x(0)|}`` (= ``p2max / (2 rho p1min)``).
    """
    c01, c02 = bounds.c1[0], bounds.c2[0]
    if rule == "general":
        s = mu * c02 * x_norm
        second = c01 / (2 * c02 * (rho + bounds.gamma0[0] + bounds.gamma0[1] * s * s))
    elif rule == "printed":
        second = c02 / (2 * rho * bounds.c1[-1])
    else:
        raise ValueError(f"ts_rule: expected one of {list(TS_RULES)}, got {rule!r}")
    return float(min(epsilon, second, x_norm))


def _schedule(inst, ts_of):
    """Case selection (i)-(iii) of Theorem 3 from the initial state."""
    def schedule(t0, xp0):
        xc = np.array(inst.state(np.asarray(xp0, float))).ravel()
        if xc[0] != 0.0:
            return [("phase2", t0)]                       # (iii), (18)-(19)
        rest = float(np.linalg.norm(xc[1:]))
        if rest == 0.0:
            return [("rest", t0)]                         # (ii), (16)-(17)
        return [("phase1", t0), ("phase2", t0 + ts_of(rest))]   # (i), (14)-(15)
    return schedule


def _hybrid(name, title, problem, inst, u_modes, v_modes, params, ts_of):
    """Pack per-mode ``(u0, u)`` expressions of the chained state into a HybridLaw.

    ``u_modes``: mode -> function ``xc -> (u0, u)`` (SX); ``v_modes``: mode -> ``xc -> V``.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", problem.nx)
    xh = ca.SX.sym("xhat", 0)
    xd = ca.SX.sym("xd", problem.nxd)
    xc = inst.state(x)
    fns, lyap = {}, {}
    for mode, build in u_modes.items():
        u0, u = build(xc)
        w = inst.input_inv(x, ca.vertcat(u0, u))
        fns[mode] = ca.Function(f"{name}_{mode}", [t, x, xh, xd], [w], ["t", "x", "xhat", "xd"], ["u"])
        lyap[mode] = ca.Function(f"V_{mode}", [t, x], [v_modes[mode](xc)], ["t", "x"], ["V"])
    fns["rest"] = ca.Function(f"{name}_rest", [t, x, xh, xd], [ca.SX.zeros(problem.nu)],
                              ["t", "x", "xhat", "xd"], ["u"])
    lyap["rest"] = ca.Function("V_rest", [t, x], [ca.SX(0)], ["t", "x"], ["V"])
    return HybridLaw(name=name, title=title, fn=fns["phase2"], params=params, modes=fns,
                     schedule=_schedule(inst, ts_of), lyapunov=lyap)


def _scaled(xc, u0):
    """(6): ``xi_i = x_i / u0^(n-1-i)``, ``i = 1..n-1``."""
    n = xc.numel()
    return [xc[i] / u0 ** (n - 1 - i) for i in range(1, n)]


def _regulation_of_instance(problem):
    """A regulation problem (free final state) of an instance of (1)."""
    return (not problem.is_tracking and problem.xf is None
            and chained_instance(problem.model) is not None)


def _applies_robust(problem):
    if not _regulation_of_instance(problem):
        return False
    if problem.model.kind == "chained":
        return True
    return problem.uncertainty is not None


# ---------------------------------------------------------------------------------------
# scaling_switching: general n, robust
# ---------------------------------------------------------------------------------------
def robust_gains(bounds, lambdas, phase, eta=0.5):
    """The virtual controls ``alpha_i = sum_j A_ij(x0) z_j`` of the robust design.

    Parameters
    ----------
    bounds : ChainedBounds
    lambdas : list of float
        ``lambda_1..lambda_{n-1}``: ``V' <= -sum lambda_i z_i^2``.
    phase : callable
        ``x0 -> (u0, omega_mid, omega_spread, nu_mid, nu_spread)`` (SX): the phase's ``u0``
        and the intervals ``mid +- spread`` that contain ``omega = u0'/u0`` and ``nu = x0'``.
    eta : float
        Young's weight of the cross terms.

    Returns
    -------
    x0 : casadi.SX
        The symbol the gains depend on.
    A : casadi.SX
        ``(n-1) x (n-1)`` lower triangular: row ``i`` holds ``alpha_i``'s coefficients on
        ``z_1..z_i`` (``z_{i+1} = xi_{i+1} - alpha_i``, ``u = alpha_{n-1}``).
    """
    n = bounds.n
    m = n - 1
    x0 = ca.SX.sym("x0")
    u0, om_mid, om_spread, nu_mid, nu_spread = phase(x0)
    z = ca.SX.sym("z", m)
    d = ca.SX.sym("d", m)                          # d_1 .. d_{n-1}
    om, nu = ca.SX.sym("omega"), ca.SX.sym("nu")   # u0'/u0 and x0'
    th = [ca.SX.sym(f"theta{i}", i) for i in range(1, m + 1)]
    unc = ca.vertcat(d, om, nu, *th)
    dmid = [(bounds.c1[i] + bounds.c2[i]) / 2 for i in range(1, n)]
    mid = ca.vertcat(*dmid, om_mid, nu_mid, ca.SX.zeros(m * (m + 1) // 2))
    spread = ca.vertcat(*[(bounds.c2[i] - bounds.c1[i]) / 2 for i in range(1, n)], om_spread,
                        nu_spread, *[bounds.gamma_sx(i, u0) for i in range(1, m + 1) for _ in range(i)])

    def nominal(e):
        return ca.substitute(e, unc, mid)

    def sup(e, absolute):
        """Sup of ``e`` (or ``|e|``) over the box; ``e`` is affine in the unknowns. theta_i
        ranges over a ball of radius gamma_i; the 1-norm bound ``gamma |r|_1`` is used."""
        grad = nominal(ca.jacobian(e, unc))
        e0 = nominal(e)
        return (ca.fabs(e0) if absolute else e0) + ca.mtimes(ca.fabs(grad), spread)

    A = ca.SX.zeros(m, m)
    xi = [z[0]]
    zdot = []
    for i in range(1, m + 1):
        nxt = z[i] if i < m else 0                 # z_{i+1}; z_n = 0
        phi = sum(th[i - 1][j - 1] * u0 ** (i - j) * xi[j - 1] for j in range(1, i + 1))
        Phi = phi - (n - 1 - i) * xi[i - 1] * om   # (9)
        row = d[i - 1] * nxt + Phi                 # (8), alpha_i's own part aside
        if i > 1:                                  # - d/dt alpha_{i-1}
            arow = A[i - 2, :i - 1]
            dA = ca.jacobian(arow, x0)
            row = row - sum((dA[j] * nu * z[j] + arow[j] * zdot[j]) for j in range(i - 1))
        H = ca.jacobian(row, z)
        # cancel the nominal cross terms with z_1..z_{i-1}, the pair (i-1, i) included
        # (V' holds z_{i-1} z_i twice: H_{i,i-1} and H_{i-1,i} = d_{i-1})
        cross = [H[j] + (d[i - 2] if j == i - 2 else 0) for j in range(i - 1)]
        a = [nominal(c) / dmid[i - 1] for c in cross]   # alpha_i includes -a_j z_j
        res = [c - d[i - 1] * aj for c, aj in zip(cross, a)]
        coeff = lambdas[i - 1] + sup(H[i - 1], False)
        coeff += sum(sup(r, True) ** 2 for r in res) / (4 * eta)
        coeff += eta * (n - 1 - i)                 # margin given to the later rows
        k = ca.fmax(0, coeff / bounds.c1[i])
        for j in range(i - 1):
            A[i - 1, j] = -a[j]
        A[i - 1, i - 1] = -k
        alpha = sum(A[i - 1, j] * z[j] for j in range(i))
        zdot.append(row + d[i - 1] * alpha)         # z_i' = d_i (z_{i+1} + alpha_i) + ...
        if i < m:
            xi.append(z[i] + alpha)                # xi_{i+1} = z_{i+1} + alpha_i
    return x0, A


@register_law("scaling_switching",
              "switching input-state scaling + robust backstepping, uncertain chained systems of any n "
              "([Xi 2003] eqs. 5, 6, 13, Thm. 3)", _applies_robust)
def scaling_switching(problem, lambda0=1.0, lambdas=None, mu=1.0, epsilon=1.0, rho=1.0, eta=0.5,
                      ts_rule="general"):
    """The general-n switching controller of [Xi 2003] with a constructive robust backstepping.

    Parameters
    ----------
    problem : Problem
        A regulation problem of an instance of (1) (``uncertain_chained``, ``unicycle``,
        ``unicycle_chained``, or the ideal ``chained`` form) with an ``[uncertainty]`` table
        (not needed for ``chained``).
    lambda0 : float, default 1
        Gain of the regulator (5).
    lambdas : list of n-1 float, optional
        ``lambda_1..lambda_{n-1}`` (default all 1): ``V' <= -sum lambda_i z_i^2``.
    mu, epsilon, rho : float, default 1
        Phase-1 level of ``u0`` (14) and the constants of ``t_s`` (Theorem 3).
    eta : float, default 0.5
        Young's weight of each cross term.
    ts_rule : {"general", "printed"}, default "general"
        Switching-time formula (see :func:`switching_time`).

    Returns
    -------
    HybridLaw
        Modes ``phase1``, ``phase2`` (the regulator; case (iii) and after ``t_s``) and
        ``rest``; ``lyapunov`` gives ``V = |z|^2/2`` per mode.

    Raises
    ------
    ValueError
        If the problem does not fit, the ``[uncertainty]`` table lacks a key, or a
        parameter is out of range (named).
    """
    law = "scaling_switching"
    inst = _instance(problem, law)
    bounds = _bounds(problem, law)
    n = inst.n
    lambda0, mu, epsilon, rho, eta = (_positive(law, k, v) for k, v in (
        ("lambda0", lambda0), ("mu", mu), ("epsilon", epsilon), ("rho", rho), ("eta", eta)))
    lams = _lambdas(law, lambdas, n - 1, 1.0)
    if ts_rule not in TS_RULES:
        raise ValueError(f"law {law}: ts_rule: expected one of {list(TS_RULES)}, got {ts_rule!r}")
    c01, c02 = bounds.c1[0], bounds.c2[0]
    d0mid, d0spread = (c01 + c02) / 2, (c02 - c01) / 2
    a0, b0 = bounds.gamma0

    def nu_box(x0, u0):                                    # x0' = d0 u0 + x0 phi0
        return d0mid * u0, d0spread * ca.fabs(u0) + ca.fabs(x0) * bounds.gamma0_sx(x0)

    def phase2(x0):                                        # (5), (18): u0 = -g x0
        g = lambda0 + bounds.gamma0_sx(x0) / c01
        lift = 1 + x0 * (2 * b0 * x0 / c01) / g            # omega = lift * (x0'/x0)
        u0 = -g * x0
        return (u0, -lift * d0mid * g, ca.fabs(lift) * (d0spread * g + bounds.gamma0_sx(x0)),
                *nu_box(x0, u0))

    def phase1(x0):                                        # (14): u0 = mu - gamma0 x0 / c01
        u0 = mu - bounds.gamma0_sx(x0) * x0 / c01
        h = a0 + 3 * b0 * x0 ** 2                          # d(x0 gamma0)/dx0
        nu_mid, nu_spread = nu_box(x0, u0)
        return (u0, -h * nu_mid / (c01 * u0), ca.fabs(h) * nu_spread / (c01 * ca.fabs(u0)),
                nu_mid, nu_spread)

    def mode(phase):
        x0s, A = robust_gains(bounds, lams, phase, eta)
        afun = ca.Function("A", [x0s], [A])

        def zs(xc):
            u0 = phase(xc[0])[0]
            xi = _scaled(xc, u0)
            Am = afun(xc[0])
            z = [xi[0]]
            for i in range(1, n - 1):                      # z_{i+1} = xi_{i+1} - alpha_i
                z.append(xi[i] - sum(Am[i - 1, j] * z[j] for j in range(i)))
            return u0, z, Am

        def control(xc):
            u0, z, Am = zs(xc)
            return u0, sum(Am[n - 2, j] * z[j] for j in range(n - 1))   # (13): u = alpha_{n-1}

        def lyapunov(xc):
            return 0.5 * ca.sumsqr(ca.vertcat(*zs(xc)[1]))
        return control, lyapunov

    c2_, v2 = mode(phase2)
    c1_, v1 = mode(phase1)
    params = {"lambda0": lambda0, "lambdas": lams, "mu": mu, "epsilon": epsilon, "rho": rho,
              "eta": eta, "ts_rule": ts_rule}
    return _hybrid(law, "switching scaling, robust backstepping", problem, inst,
                   {"phase1": c1_, "phase2": c2_}, {"phase1": v1, "phase2": v2}, params,
                   lambda r: switching_time(bounds, mu, epsilon, rho, r, ts_rule))


# ---------------------------------------------------------------------------------------
# scaling_ideal: the ideal chained case
# ---------------------------------------------------------------------------------------
def ideal_gains(n, lambda0, lambdas):
    """Row gain ``K`` (``u = K xi``) of the ideal case's exact backstepping, and ``T`` (``z = T xi``).

    ``lambda0 = 0`` gives phase 1 (``u0 = mu``). Returns ``(K, T, A)`` with ``A`` the scaled
    system matrix.
    """
    m = n - 1
    A = np.diag([(n - 1 - i) * lambda0 for i in range(1, n)]) + np.eye(m, k=1)
    e = np.vstack([np.zeros(m), np.eye(m)])              # e[0] = 0, e[i] = i-th unit row
    k = [np.zeros(m), np.zeros(m)]                         # k_{-1}, k_0
    for i in range(1, n):
        ki = -(e[i - 1] - k[-2]) - lambdas[i - 1] * (e[i] - k[-1]) - A[i - 1, i - 1] * e[i] + k[-1] @ A
        k.append(ki)
    T = np.vstack([e[i] - k[i] for i in range(1, n)])      # z_i = xi_i - k_{i-1} xi
    return k[-1], T, A


def _applies_ideal(problem):
    if not _regulation_of_instance(problem):
        return False
    return problem.model.kind == "chained" or (problem.model.kind == "uncertain_chained"
                                               and problem.uncertainty is None)


@register_law("scaling_ideal",
              "switching input-state scaling, exact backstepping for the ideal chained case "
              "([Xi 2003] Remark 2, Thm. 3 with d_i = 1, phi_i = 0)", _applies_ideal)
def scaling_ideal(problem, lambda0=1.0, lambdas=None, mu=1.0, epsilon=1.0, rho=1.0):
    """The switching law for the ideal chained system ``x0' = u0, x_i' = x_{i+1} u0, x_{n-1}' = u``.

    Parameters
    ----------
    problem : Problem
        A regulation problem of an instance of (1); the law assumes ``d_i = 1, phi_i = 0``
        (a nominal law on anything else).
    lambda0 : float, default 1
        ``u0 = -lambda0 x0`` (phase 2 and case (iii)).
    lambdas : list of n-1 float, optional
        ``lambda_1..lambda_{n-1}`` (default all 1).
    mu, epsilon, rho : float, default 1
        Phase-1 level ``u0 = mu``; ``t_s = min{eps, 1/(2 rho), |x(0)|}``.

    Returns
    -------
    HybridLaw
        ``params`` has the gain rows ``K_phase1``, ``K_phase2`` (e.g. ``[-5, -3]`` for n = 3,
        ``[-33, -21, -6]`` for n = 4 with unit gains).
    """
    law = "scaling_ideal"
    inst = _instance(problem, law)
    n = inst.n
    lambda0, mu, epsilon, rho = (_positive(law, k, v) for k, v in (
        ("lambda0", lambda0), ("mu", mu), ("epsilon", epsilon), ("rho", rho)))
    lams = _lambdas(law, lambdas, n - 1, 1.0)
    K2, T2, _ = ideal_gains(n, lambda0, lams)
    K1, T1, _ = ideal_gains(n, 0.0, lams)

    def mode(u0_of, K, T):
        def control(xc):
            u0 = u0_of(xc[0])
            return u0, ca.mtimes(ca.DM(K).T, ca.vertcat(*_scaled(xc, u0)))

        def lyapunov(xc):
            return 0.5 * ca.sumsqr(ca.mtimes(ca.DM(T), ca.vertcat(*_scaled(xc, u0_of(xc[0])))))
        return control, lyapunov

    c2_, v2 = mode(lambda x0: -lambda0 * x0, K2, T2)
    c1_, v1 = mode(lambda x0: mu + 0 * x0, K1, T1)
    params = {"lambda0": lambda0, "lambdas": lams, "mu": mu, "epsilon": epsilon, "rho": rho,
              "K_phase1": K1.tolist(), "K_phase2": K2.tolist()}
    ideal = unit_bounds(n)
    return _hybrid(law, "switching scaling, ideal chained case", problem, inst,
                   {"phase1": c1_, "phase2": c2_}, {"phase1": v1, "phase2": v2}, params,
                   lambda r: switching_time(ideal, mu, epsilon, rho, r, "general"))


# ---------------------------------------------------------------------------------------
# scaling_unicycle: the example (21)
# ---------------------------------------------------------------------------------------
def _applies_unicycle(problem):
    return (_regulation_of_instance(problem) and problem.model.kind in _UNICYCLE
            and problem.uncertainty is not None)


@register_law("scaling_unicycle",
              "switching input-state scaling controller of the unicycle with unknown p1, p2 "
              "([Xi 2003] example (21))", _applies_unicycle)
def scaling_unicycle(problem, lambda0=1.0, lambda1=3.0, lambda2=1.0, lambda3=4.0, lambda4=1.0,
                     mu=1.0, epsilon=1.0, rho=1.0, ts_rule="general"):
    """The unicycle controller of [Xi 2003]'s example, built from the box of ``p1, p2``.

    Parameters
    ----------
    problem : Problem
        A regulation problem of the ``unicycle`` (or ``unicycle_chained``) model with
        ``[uncertainty]`` ranges ``p1``, ``p2``.
    lambda0 .. lambda4 : float, default 1, 3, 1, 4, 1
        Gains; need ``lambda3 > lambda0 + 1/p2min`` and ``lambda1 > max(1/p1min, 1/p2min)``.
    mu, epsilon, rho : float, default 1
        Phase-1 ``u0 = mu`` and the constants of ``t_s``.
    ts_rule : {"general", "printed"}, default "general"
        ``min{eps, p2min/(2 rho p2max), |x(0)|}`` or the printed
        ``min{eps, p2max/(2 rho p1min), |x(0)|}``.

    The defaults are the verification settings of the reconstruction (the paper's values
    are lost): with ``p1, p2 in [0.5, 2]``, ``t_s = 0.125`` (general) or ``1.0`` (printed)
    from ``(x, y, theta)(0) = (1, 1, 0)``.

    Returns
    -------
    HybridLaw

    Raises
    ------
    ValueError
        If the problem does not fit, or a gain is out of range (named).
    """
    law = "scaling_unicycle"
    if problem.is_tracking or problem.model.kind not in _UNICYCLE:
        raise ValueError(f"law {law}: problem {problem.name!r} is not a regulation problem of the "
                         f"unicycle (model {problem.model.kind!r})")
    inst = chained_instance(problem.model)
    bounds = _bounds(problem, law)
    p2lo, p2hi, p1lo = bounds.c1[0], bounds.c2[0], bounds.c1[2]   # d0 = p2, d2 = p1
    names = ("lambda0", "lambda1", "lambda2", "lambda3", "lambda4", "mu", "epsilon", "rho")
    l0, l1, l2, l3, l4, mu, epsilon, rho = (_positive(law, k, v) for k, v in zip(
        names, (lambda0, lambda1, lambda2, lambda3, lambda4, mu, epsilon, rho)))
    if not l3 > l0 + 1 / p2lo:
        raise ValueError(f"law {law}: lambda3: must exceed lambda0 + 1/p2min = {l0 + 1 / p2lo:g}, "
                         f"got {l3:g}")
    need = max(1 / p1lo, 1 / p2lo)
    if not l1 > need:
        raise ValueError(f"law {law}: lambda1: must exceed max(1/p1min, 1/p2min) = {need:g}, got {l1:g}")
    if ts_rule not in TS_RULES:
        raise ValueError(f"law {law}: ts_rule: expected one of {list(TS_RULES)}, got {ts_rule!r}")
    young = p2hi ** 2 / (4 * p1lo)

    def phase2(xc):
        u0 = -l0 * xc[0]
        xi1, xi2 = xc[1] / u0, xc[2]
        gain = l4 + young * (1 - l0 ** 2 * xc[0] ** 2 - l3 ** 2 + l3 * l0) ** 2 + l3 * p2hi / p1lo
        return u0, -gain * (xi2 + l3 * xi1)

    def phase1(xc):
        xi1, xi2 = xc[1] / mu, xc[2]
        gain = l2 + young * (1 + mu ** 2 + l1 ** 2) ** 2 + l1 * p2hi / p1lo
        return mu + 0 * xc[0], -gain * (xi2 + l1 * xi1)

    def v_of(u0_of, lam):
        def lyapunov(xc):
            xi1, xi2 = xc[1] / u0_of(xc[0]), xc[2]
            return 0.5 * (xi1 ** 2 + (xi2 + lam * xi1) ** 2)
        return lyapunov

    params = {"lambda0": l0, "lambda1": l1, "lambda2": l2, "lambda3": l3, "lambda4": l4, "mu": mu,
              "epsilon": epsilon, "rho": rho, "ts_rule": ts_rule}
    return _hybrid(law, "switching scaling, unicycle example", problem, inst,
                   {"phase1": phase1, "phase2": phase2},
                   {"phase1": v_of(lambda x0: mu, l1), "phase2": v_of(lambda x0: -l0 * x0, l3)},
                   params, lambda r: switching_time(bounds, mu, epsilon, rho, r, ts_rule))
