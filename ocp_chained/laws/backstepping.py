"""Cascaded backstepping tracker for the second-order chained form ([Aneke 2003]).

Source: Aneke, Nijmeijer and de Jager, "Tracking control of second-order chained form
systems by cascaded backstepping", Int. J. Robust Nonlinear Control 13 (2003) 95-115.
Equation numbers are the paper's.

The error state is ``x = (x11, x12, x21, x22, x31, x32)`` of (3), the conventional error of
the second-order chained form, with error dynamics (4). The law is

* (24) ``u1 = u1d - k1 x11 - k2 x12`` (stabilises ``D3``);
* (15) ``alpha2 = -a(t) x31 - b(t) x32`` with
  ``a = c1 c2 u^(2d1+2d2+3) + c1 (2d1+2) u^(2d1) u'`` and
  ``b = c1 u^(2d1+1) + c2 u^(2d2+1)``, ``u = u1d(t)``;
* (22) ``u2 = u2d - c3 c4 x21 - (c3+c4) x22 + c3 c4 alpha2 + (c3+c4) alpha2' + alpha2''``.

``alpha2'`` and ``alpha2''`` are total time derivatives along the *full* error dynamics (4)
under (24) (the "full" reading of the paper's Sec. 3.2, derived here), which makes the ``D2`` closed loop (23) exact. They
are obtained by CasADi differentiation of the symbolic ``alpha2(t, x31, x32)``, whose
``t``-dependence is the reference expression ``u1d(t)`` itself, so every derivative of
``u1d`` is exact for any reference. ``alpha2'`` does not depend on ``x22``, so ``u2`` does
not enter ``alpha2''`` (no algebraic loop).
"""
from __future__ import annotations

import math
import numbers

import casadi as ca

from .base import FeedbackLaw, register_law

__all__ = ["backstepping", "virtual_controls"]

_MODEL = "second_order_chained"


def _gain(name, value):
    """``value`` as a float after checking it is a positive finite real."""
    ok = not isinstance(value, bool) and isinstance(value, numbers.Real) \
        and math.isfinite(float(value)) and float(value) > 0.0
    if not ok:
        raise ValueError(f"law backstepping: {name}: expected a positive finite real number, "
                         f"got {value!r}")
    return float(value)


def _exponent(name, value):
    """``value`` as an int after checking it is a non-negative integer."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"law backstepping: {name}: expected a non-negative integer, got {value!r}")
    return int(value)


def is_second_order_tracking(problem):
    """Whether ``problem`` tracks a reference of the second-order chained form (error x - x_d)."""
    return problem.is_tracking and problem.model.kind == _MODEL and problem.error == "conventional"


def _check_problem(problem):
    if not is_second_order_tracking(problem):
        kind = "tracking" if problem.is_tracking else "regulation"
        raise ValueError(
            f"law backstepping: problem {problem.name!r} is a {kind} problem of the "
            f"{problem.model.kind!r} model (error {problem.error!r}); the law needs a tracking "
            f"problem of the {_MODEL!r} model with error 'conventional'")


def _symbols(problem, k1, k2, c1, c2, d1, d2):
    """Symbols and the expressions of (24), (15) and the full-derivative alpha2', alpha2''.

    Returns
    -------
    tuple
        ``(t, x, xd, v1, alpha2, dalpha2, ddalpha2)``: SX symbols ``t``, ``x`` (6), ``xd`` (6),
        and the SX expressions ``v1 = u1 - u1d`` of (24), ``alpha2`` of (15) and its first two
        total time derivatives along (4) closed by (24).
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 6)
    xd = ca.SX.sym("xd", 6)
    ud = problem.reference.ud_sx(t)
    u = ud[0]
    du = ca.jacobian(u, t)

    v1 = -k1 * x[0] - k2 * x[1]  # (24): u1 - u1d
    a = c1 * c2 * u**(2 * d1 + 2 * d2 + 3) + c1 * (2 * d1 + 2) * u**(2 * d1) * du  # (15)
    b = c1 * u**(2 * d1 + 1) + c2 * u**(2 * d2 + 1)  # (15)
    alpha2 = -a * x[4] - b * x[5]  # (15), second form

    # Total time derivative along the full error dynamics (4) under (24) and the reference
    # system (2). u2 only drives x22, on which alpha2' does not depend.
    xdot = problem.dynamics(t, x, ca.vertcat(v1, 0), xd)
    xddot = problem.reference.model.f(t, xd, ud)

    def ddt(expr):
        return (ca.jacobian(expr, t) + ca.jacobian(expr, x) @ xdot
                + ca.jacobian(expr, xd) @ xddot)

    dalpha2 = ddt(alpha2)
    ddalpha2 = ddt(dalpha2)
    return t, x, xd, v1, alpha2, dalpha2, ddalpha2


def virtual_controls(problem, k1=4.0, k2=2 * math.sqrt(2), c1=2.0, c2=2.0, d1=0, d2=0):
    """The virtual control ``alpha2`` of (15) and its full total time derivatives.

    Parameters
    ----------
    problem : Problem
        A tracking problem of the ``second_order_chained`` model, error ``"conventional"``.
    k1, k2 : float
        Gains of (24) (enter ``alpha2'`` and ``alpha2''`` through ``u1 - u1d``).
    c1, c2 : float
        Backstepping gains of (15).
    d1, d2 : int
        Exponents of (15).

    Returns
    -------
    casadi.Function
        ``(t, x, xd) -> (alpha2, alpha2_dot, alpha2_ddot)``: ``x`` the error state (3), ``xd``
        the reference chained state; derivatives along (4) closed by (24) (the full reading).

    Raises
    ------
    ValueError
        If the problem does not fit or a parameter is out of range.
    """
    _check_problem(problem)
    k1, k2, c1, c2 = (_gain(n, v) for n, v in (("k1", k1), ("k2", k2), ("c1", c1), ("c2", c2)))
    d1, d2 = _exponent("d1", d1), _exponent("d2", d2)
    t, x, xd, _, alpha2, dalpha2, ddalpha2 = _symbols(problem, k1, k2, c1, c2, d1, d2)
    return ca.Function("alpha2", [t, x, xd], [alpha2, dalpha2, ddalpha2],
                       ["t", "x", "xd"], ["alpha2", "alpha2_dot", "alpha2_ddot"])


@register_law("backstepping",
              "cascaded backstepping tracker, second-order chained form ([Aneke 2003] eqs. 15, 22, 24)",
              is_second_order_tracking)
def backstepping(problem, k1=4.0, k2=2 * math.sqrt(2), c1=2.0, c2=2.0, c3=4.0, c4=4.0, d1=0, d2=0):
    """Cascaded backstepping tracking law (24), (22) of [Aneke 2003].

    Parameters
    ----------
    problem : Problem
        A tracking problem of the ``second_order_chained`` model with error
        ``"conventional"`` (e.g. ``ppr_tracking``).
    k1, k2 : float, default 4 and 2 sqrt(2)
        Gains of (24), positive (closed-loop ``D3`` polynomial ``s^2 + k2 s + k1``).
    c1, c2, c3, c4 : float, default 2, 2, 4, 4
        Backstepping gains of (15) and (22), positive.
    d1, d2 : int, default 0
        Exponents of (15), non-negative; Prop. 4 needs ``min(d1, d2) >= r``, the
        persistence-of-excitation order (14) of ``u1d``.

    The defaults are the paper's example (Sec. 6).

    Returns
    -------
    FeedbackLaw
        ``fn: (t, x, xhat, xd) -> v = u - u_d`` (the problem's input), ``xhat`` of length 0.

    Raises
    ------
    ValueError
        If the problem does not fit, or naming the parameter that is out of range.
    """
    _check_problem(problem)
    k1, k2, c1, c2, c3, c4 = (_gain(n, v) for n, v in (("k1", k1), ("k2", k2), ("c1", c1),
                                                       ("c2", c2), ("c3", c3), ("c4", c4)))
    d1, d2 = _exponent("d1", d1), _exponent("d2", d2)
    t, x, xd, v1, alpha2, dalpha2, ddalpha2 = _symbols(problem, k1, k2, c1, c2, d1, d2)
    # (22): u2 - u2d
    v2 = (-c3 * c4 * x[2] - (c3 + c4) * x[3] + c3 * c4 * alpha2 + (c3 + c4) * dalpha2
          + ddalpha2)
    xhat = ca.SX.sym("xhat", 0)
    fn = ca.Function("backstepping", [t, x, xhat, xd], [ca.vertcat(v1, v2)],
                     ["t", "x", "xhat", "xd"], ["u"])
    params = {"k1": k1, "k2": k2, "c1": c1, "c2": c2, "c3": c3, "c4": c4, "d1": d1, "d2": d2}
    return FeedbackLaw(name="backstepping", title="cascaded backstepping", fn=fn, params=params)
