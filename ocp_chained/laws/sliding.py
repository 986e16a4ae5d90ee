"""Sliding-mode laws with super-twisting observers for the 2-DOF class of [MPE 2014].

Source: [MPE 2014], "Robust control of 2-DOF underactuated mechanical systems with
finite-time (super-twisting) observers", Mathematical Problems in Engineering. Equation
numbers are the paper's; its equations (1)-(30) are missing from the available text and
are rebuilt from (31)-(69), its hats are all lost (the placement below is a reading).

Class (2) (:class:`~ocp_chained.models.mechanical.PlantClass`): ``x2' = f1 + g1 u``,
``x4' = f2 + g2 h(x1)``, measured ``x1, x3``; output ``x3 -> y_r(t)``. Errors
``e1 = x3 - y_r``, ``e2 = x4 - y_r'``; virtual input (13)
``h(x_re) = (-f2 + y_r'' - k1 e1 - k2 e2)/g2``; inner errors (14) ``eps1 = x1 - x_re``,
``eps2 = x2 - x_re'``; control (16) ``u = (-f1 + x_re'' - a1 eps1 - a2 eps2 - a3 sign eps1)/g1``.
With exact values the loop is (17): ``eps1'' + a2 eps1' + a1 eps1 + a3 sign eps1 = 0`` and
``e1'' + k2 e1' + k1 e1 = g2 (h(x1) - h(x_re))``.

Implementation (50) with the cascaded observers (28)-(49)
(:func:`~ocp_chained.observers.super_twisting.cascade_rhs`), observer state
``xhat = (e1^, z1, e2^, z2, eps1^, w1, eps2^, w2)``:

    x_re = h^{-1}((-z2 + y_r'' - k1 e1 - k2 e2^)/g2),     eps1 = x1 - x_re,
    u = (-w2 - a1 eps1 - a2 eps2^ - a3 sign(eps1))/g1(x1, x3),

(hats: ``e2^`` for ``e2``, ``eps2^`` for ``eps2``; ``z1`` for ``e2`` is equivalent after
convergence). For ``h = sin`` the argument of ``asin`` is clipped to ``[-1, 1]`` (54), (56).
The outer observer carries ``g2 h(x1) - y_r''`` (reading R1, (50)/(69): ``z2 -> f2``), or
also the part of ``f2`` in the unactuated coordinates, ``K(x3, x4) = f2|_{x2=0}`` evaluated
at ``(x3, e2^ + y_r')`` (reading R2, the MSD's (63)/(67): ``z2 -> f2 - K``, and
``x_re = h^{-1}((-z2 - K(y_r, y_r') + y_r'' - c1 e1 - c2 e2^)/g2)``, which keeps the
plant's own spring and damper). The inner observer carries ``g1 u`` only (pairing (i)
of the MSD's (68), which double-counts the position terms as printed).

Both examples have an ``f2`` that depends on the unmeasured ``x2`` (ball and beam
``5/7 x3 x2^2``, MSD ``1.97 x2``): then ``x_re'`` contains ``u`` and the "ideal" law (58)
is not a static state feedback. ``xre = "none"`` drops ``z2`` from ``x_re`` (the robust
variant of the ball-and-beam study).
"""
from __future__ import annotations

import math
import numbers

import casadi as ca
import numpy as np

from ..models.mechanical import MechanicalModel
from ..observers.super_twisting import cascade_rhs, gain_set
from .base import FeedbackLaw, Observer, register_law

__all__ = ["st_observer", "st_observer_no_z2", "st_observer_r2", "st_state_feedback", "observer_errors",
           "PAPER_GAINS", "is_mechanical"]

# The paper's gains per model kind: outer (k1, k2), inner (alpha1, alpha2, alpha3), and
# our observer preset. Ball and beam (55), (58); MSD simulation (69) for R1, (63) for R2.
PAPER_GAINS = {
    "ball_beam": {"k": (30.0, 10.0), "k_R2": (30.0, 10.0), "alpha": (40.0, 10.0, 0.7), "gains": "A",
                  "compensation": "no_x2"},
    "mass_spring_damper": {"k": (10.0, 1.0), "k_R2": (10.0, 10.0), "alpha": (20.0, 20.0, 0.4),
                           "gains": "O", "compensation": "reference"},
}
READINGS = ("R1", "R2")
COMPENSATIONS = ("no_x2", "full", "none", "reference")


def is_mechanical(problem):
    """Whether ``problem`` is a regulation/output-tracking problem of a model of the class (2)."""
    return isinstance(problem.model, MechanicalModel) and not problem.is_tracking


def _positive(law, name, values, n):
    try:
        vals = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) and v >= 0 for v in vals) or not vals[0] > 0:
        raise ValueError(f"law {law}: {name}: expected {n} non-negative finite numbers (the first > 0), "
                         f"got {values!r}")
    return vals


def _setup(law, problem, k, alpha, reading="R1"):
    """Common checks; returns the plant split, gains and the reference signal ``(y, y', y'')``."""
    if not is_mechanical(problem):
        raise ValueError(f"law {law}: needs a model of the 2-DOF class (ball_beam, mass_spring_damper) "
                         f"without a [reference] table, got {problem.model.kind!r}")
    ref = problem.output_reference
    if ref is not None and ref.smoothness < 2:
        raise ValueError(f"output_reference.{ref.rough_field}: law {law} needs y_r'' (a C^2 reference); "
                         f"give a positive {ref.rough_field}")
    if ref is not None and (ref.state, ref.rate) != (2, 3):
        raise ValueError(f"output_reference.state: law {law} tracks the unactuated coordinate x3 (rate x4)")
    if reading not in READINGS:
        raise ValueError(f"law {law}: reading: expected one of {list(READINGS)}, got {reading!r}")
    defaults = PAPER_GAINS.get(problem.model.kind, PAPER_GAINS["ball_beam"])
    k = _positive(law, "k", defaults["k" if reading == "R1" else "k_R2"] if k is None else k, 2)
    alpha = _positive(law, "alpha", defaults["alpha"] if alpha is None else alpha, 3)
    return problem.model.plant, k, alpha, defaults


def _plant_and_reference(problem, t, x):
    """Plant state ``q`` from the problem state ``x`` and ``(y_r, y_r', y_r'')`` at ``t``."""
    ref = problem.output_reference
    if ref is None:
        return x, ca.SX.zeros(3)
    off, _ = ref.offset(t)
    return x + off, ref.sx(t)


def _symbols(problem, nh):
    return (ca.SX.sym("t"), ca.SX.sym("x", problem.nx), ca.SX.sym("xhat", nh),
            ca.SX.sym("xd", problem.nxd), ca.SX.sym("u", problem.nu))


@register_law("st_observer",
              "output feedback with cascaded super-twisting observers, 2-DOF class ([MPE 2014] eqs. 28-50)",
              is_mechanical)
def st_observer(problem, k=None, alpha=None, gains=None, reading="R1", xre="z2"):
    """The implementation (50) of [MPE 2014] with the observers (28)-(49).

    Parameters
    ----------
    problem : Problem
        A problem of a model of the class (2) (``ball_beam``, ``mass_spring_damper``), with
        a C^2 ``[output_reference]`` for ``x3`` (or none: regulation to 0).
    k : (float, float), optional
        Outer gains ``(k1, k2)`` (``(c1, c2)`` of (63) in reading R2). Default: the
        paper's, (30, 10) for the ball and beam (55), (10, 1) for the MSD (69) in R1 and
        (10, 10) in R2 (63).
    alpha : (float, float, float), optional
        Inner gains ``(alpha1, alpha2, alpha3)``: (40, 10, 0.7) for the ball and beam (58),
        (20, 20, 0.4) for the MSD.
    gains : str or sequence of 8 floats, optional
        Observer gains ``(c11, c21, c12, c22, a11, a21, a12, a22)`` or a preset of
        :data:`~ocp_chained.observers.super_twisting.GAIN_SETS` (default "A" for the ball
        and beam, "O" for the MSD).
    reading : {"R1", "R2"}
        What the outer observer carries as known (see the module docstring).
    xre : {"z2", "none"}
        ``"z2"``: the paper's ``x_re`` with the drift estimate; ``"none"``: without ``z2``.

    Returns
    -------
    FeedbackLaw
        With an :class:`Observer` of 8 states (all 0 initially except ``e1^(0) = e1(0)``).
    """
    return _st_observer("st_observer", problem, k, alpha, gains, reading, xre)


def observer_errors(law):
    """Observer errors of an :func:`st_observer` law: a Function ``(t, x, xhat) -> errors``.

    ``errors = (e2 - e2^, z2* - z2, eps1 - eps1^, x_re)`` with ``z2* = f2`` (R1) or
    ``f2 - K(x3, x4)`` (R2), what ``z2`` converges to (35): the observer's ``errors``, built
    with the law.
    """
    if law.observer is None or law.observer.errors is None:
        raise ValueError(f"law {law.name}: declares no observer errors")
    return law.observer.errors


def _st_observer(name, problem, k, alpha, gains, reading, xre):
    plant, (k1, k2), (a1, a2, a3), defaults = _setup(name, problem, k, alpha, reading)
    if xre not in ("z2", "none"):
        raise ValueError(f"law {name}: xre: expected \"z2\" or \"none\", got {xre!r}")
    c = gain_set(defaults["gains"] if gains is None else gains, f"law {name}: gains")
    t, x, xh, xd, u = _symbols(problem, 8)
    q, y = _plant_and_reference(problem, t, x)
    e1 = q[2] - y[0]
    eh2, z2, ph2, w2 = xh[2], xh[3], xh[6], xh[7]
    drift = z2 if xre == "z2" else 0
    if reading == "R2":
        drift = drift + plant.known(y[0], y[1])
    x_re = plant.h_inv((-drift + y[2] - k1 * e1 - k2 * eh2) / plant.g2)          # (50), (56)
    eps1 = q[0] - x_re
    g1 = plant.g1(q)
    law_u = (-w2 - a1 * eps1 - a2 * ph2 - a3 * ca.sign(eps1)) / g1                # (50), (58)
    known1 = plant.g2 * plant.h(q[0]) - y[2]                                        # (28)-(30)
    if reading == "R2":
        known1 = known1 + plant.known(q[2], eh2 + y[1])                            # (67)
    rhs = ca.vertcat(cascade_rhs(xh[:4], e1, known1, c[:4]),
                     cascade_rhs(xh[4:], eps1, g1 * u, c[4:]))                      # (37)-(40)
    f_obs = ca.Function("st_observer", [t, xh, x, u], [rhs], ["t", "xhat", "x", "u"], ["xhatdot"])
    # estimate of the problem state: x2 = eps2^ + x_re', x_re' along the estimated motion
    # (e1' = e2^, xhat' from the observer under this law's u)
    xh_dot = ca.substitute(rhs, u, law_u)
    xre_dot = ca.jacobian(x_re, t) + ca.jacobian(x_re, x[2]) * eh2 + ca.jacobian(x_re, xh) @ xh_dot
    est = ca.vertcat(x[0], ph2 + xre_dot, x[2], eh2)
    estimate = ca.Function("estimate", [t, xh, x], [est], ["t", "xhat", "x"], ["x_hat"])
    x0 = np.zeros(8)
    x0[0] = float(problem.x0[2])  # e1^(0) = e1(0), everything else 0
    fn = ca.Function("st_observer", [t, x, xh, xd], [law_u], ["t", "x", "xhat", "xd"], ["u"])
    e2 = q[3] - y[1]
    target = plant.f2(q) - (plant.known(q[2], q[3]) if reading == "R2" else 0)
    errors = ca.Function("observer_errors", [t, x, xh], [ca.vertcat(e2 - eh2, target - z2, eps1 - xh[4], x_re)],
                         ["t", "x", "xhat"], ["errors"])
    params = {"k": [k1, k2], "alpha": [a1, a2, a3], "gains": list(c), "reading": reading, "xre": xre}
    title = "super-twisting observers" + (" R2" if reading == "R2" else "") + \
        (", x_re without z2" if xre == "none" else "")
    return FeedbackLaw(name, title, fn, params, Observer(f_obs, x0, estimate, errors=errors))


@register_law("st_state_feedback",
              "2-DOF class law (13), (16) with exact states, no observers ([MPE 2014] eqs. 55-58)",
              is_mechanical)
def st_state_feedback(problem, k=None, alpha=None, compensation=None, derivatives="exact", tau=1e-4):
    """The law (13), (16) of [MPE 2014] on exact states (the cost of estimation, by contrast).

    Parameters
    ----------
    problem : Problem
        As for :func:`st_observer`.
    k, alpha : optional
        Outer and inner gains (defaults as for :func:`st_observer`: reading R1, or R2's
        ``(10, 10)`` with ``compensation = "reference"``).
    compensation : {"no_x2", "full", "none", "reference"}, optional
        What ``x_re`` cancels of ``f2``: ``"full"`` the whole ``f2(x)`` (the ball-and-beam
        instance (55) with ``5/7 x3 x2^2``), ``"no_x2"`` ``f2`` at ``x2 = 0`` (the
        well-posed version), ``"none"`` nothing, ``"reference"`` ``K(y_r, y_r')`` (the exact-state
        counterpart of reading R2, (63): the plant's own spring and damper kept; use it with
        ``k = (10, 10)``). Default: ``"no_x2"`` for the ball and beam, ``"reference"`` for the
        MSD (with (10, 1) and ``"no_x2"`` the uncompensated ``1.97 x2`` destabilises the loop).
    derivatives : {"exact", "filter"}
        ``"exact"``: ``x_re'`` and ``x_re''`` by symbolic differentiation along the model;
        ``x_re''`` is then affine in ``u`` and the loop is solved for ``u`` (needs
        ``compensation != "full"``, where ``x_re'`` itself contains ``u``). ``"filter"``:
        first-order derivative filters ``xi' = (v - xi)/tau`` (``(v - xi)/tau`` estimates
        ``v'``); with the fixed-step simulator's explicit Euler at ``h = tau`` these are the
        backward differences of the paper's exact-derivative test.
    tau : float
        Filter time constant (``derivatives = "filter"``).

    Returns
    -------
    FeedbackLaw
        Without observer for ``"exact"``; with the 2-state filter as its observer otherwise.
    """
    defaults = PAPER_GAINS.get(problem.model.kind, PAPER_GAINS["ball_beam"])
    compensation = defaults["compensation"] if compensation is None else compensation
    plant, (k1, k2), (a1, a2, a3), _ = _setup("st_state_feedback", problem, k, alpha,
                                              "R2" if compensation == "reference" else "R1")
    if compensation not in COMPENSATIONS:
        raise ValueError(f"law st_state_feedback: compensation: expected one of {list(COMPENSATIONS)}, "
                         f"got {compensation!r}")
    if derivatives not in ("exact", "filter"):
        raise ValueError(f"law st_state_feedback: derivatives: expected \"exact\" or \"filter\", got {derivatives!r}")
    if derivatives == "exact" and compensation == "full":
        raise ValueError("law st_state_feedback: derivatives: \"exact\" is impossible with compensation "
                         "\"full\" (x_re' depends on u through x2'); use \"filter\"")
    if isinstance(tau, bool) or not isinstance(tau, numbers.Real) or not tau > 0:
        raise ValueError(f"law st_state_feedback: tau: expected a positive number, got {tau!r}")
    nh = 0 if derivatives == "exact" else 2
    t, x, xh, xd, u = _symbols(problem, nh)
    q, y = _plant_and_reference(problem, t, x)
    e1, e2 = q[2] - y[0], q[3] - y[1]
    F = {"full": plant.f2(q), "no_x2": plant.known(q[2], q[3]), "none": 0,
         "reference": plant.known(y[0], y[1])}[compensation]
    x_re = plant.h_inv((-F + y[2] - k1 * e1 - k2 * e2) / plant.g2)               # (13), (55)-(56)
    f1, g1 = plant.f1(q), plant.g1(q)
    if derivatives == "exact":
        # d/dt along the model: x_re(t, q) -> x_re' = dX/dt + dX/dq q'(q, u)
        xdot = problem.dynamics(t, x, u, xd)
        d1 = ca.jacobian(x_re, t) + ca.jacobian(x_re, x) @ xdot
        if ca.depends_on(d1, u):
            raise ValueError("law st_state_feedback: x_re' depends on u; use derivatives = \"filter\"")
        d2 = ca.jacobian(d1, t) + ca.jacobian(d1, x) @ xdot
        b = ca.jacobian(d2, u)
        a = ca.substitute(d2, u, 0)
        eps1, eps2 = q[0] - x_re, q[1] - d1
        # u g1 = -f1 + a + b u - a1 eps1 - a2 eps2 - a3 sign eps1, solved for u      (16)
        law_u = (-f1 + a - a1 * eps1 - a2 * eps2 - a3 * ca.sign(eps1)) / (g1 - b)
        observer = None
    else:
        xi1, xi2 = xh[0], xh[1]
        d1 = (x_re - xi1) / tau
        d2 = (d1 - xi2) / tau
        eps1, eps2 = q[0] - x_re, q[1] - d1
        law_u = (-f1 + d2 - a1 * eps1 - a2 * eps2 - a3 * ca.sign(eps1)) / g1       # (57)-(58)
        rhs = ca.vertcat(d1, (d1 - xi2) / tau)
        f_obs = ca.Function("derivative_filter", [t, xh, x, u], [rhs], ["t", "xhat", "x", "u"], ["xhatdot"])
        x0 = np.array([float(ca.evalf(ca.substitute(x_re, ca.vertcat(t, x), ca.vertcat(problem.t0, problem.x0)))),
                       0.0])
        observer = Observer(f_obs, x0, ca.Function("estimate", [t, xh, x], [x], ["t", "xhat", "x"], ["x_hat"]))
    fn = ca.Function("st_state_feedback", [t, x, xh, xd], [law_u], ["t", "x", "xhat", "xd"], ["u"])
    params = {"k": [k1, k2], "alpha": [a1, a2, a3], "compensation": compensation, "derivatives": derivatives,
              "tau": float(tau)}
    return FeedbackLaw("st_state_feedback", f"exact-state sliding law ({compensation})", fn, params, observer)


@register_law("st_observer_no_z2",
              "st_observer with x_re without the drift estimate z2 (robust variant; [MPE 2014] eq. 50 modified)",
              is_mechanical)
def st_observer_no_z2(problem, k=None, alpha=None, gains=None, reading="R1"):
    """:func:`st_observer` with ``xre = "none"`` (same parameters otherwise).

    Dropping the ``x2``-dependent compensation from ``x_re`` keeps ``x_re''`` free of the
    discontinuous ``z2'`` (the theoretical gap of the inner observer's bound on
    ``x_re'''``); for the ball and beam this survives fast references and coarse steps.
    """
    return _st_observer("st_observer_no_z2", problem, k, alpha, gains, reading, "none")


def _has_known_part(problem):
    """Whether the reading R2 differs from R1: ``f2`` has a part in ``(x3, x4)`` alone."""
    if not is_mechanical(problem):
        return False
    known = problem.model.plant.known
    pts = np.random.default_rng(1).uniform(-1.0, 1.0, (4, 2))
    return any(abs(float(known(a, b))) > 0 for a, b in pts)


@register_law("st_observer_r2",
              "st_observer in reading R2: known spring/damper terms carried by the outer observer ([MPE 2014] eqs. 63, 67)",
              _has_known_part)
def st_observer_r2(problem, k=None, alpha=None, gains=None, xre="z2"):
    """:func:`st_observer` with ``reading = "R2"`` (default outer gains ``c1 = c2 = 10`` of (63))."""
    return _st_observer("st_observer_r2", problem, k, alpha, gains, "R2", xre)
