"""Two-DOF underactuated mechanical systems: ball and beam, mass-spring-damper ([MPE 2014]).

Source: [MPE 2014], "Robust control of 2-DOF underactuated mechanical systems with
finite-time (super-twisting) observers", Mathematical Problems in Engineering. Equation
numbers are the paper's.

Plant class (1)-(2): one actuated coordinate ``q1`` and one unactuated ``q2``, states
``x = (x1, x2, x3, x4) = (q1, q1', q2, q2')``, measured outputs ``y = (x1, x3)``,

    x1' = x2,  x2' = f1(x) + g1(x1, x3) u,  x3' = x4,  x4' = f2(x) + g2 h(x1),

with ``g1 != 0``, ``g2`` a nonzero constant and ``h`` invertible on the operating range.
Every model here carries this split as a :class:`PlantClass`, obtained from its own
dynamics by differentiation (``g1 = d x2'/du``, ``f1 = x2'|_{u=0}``) and subtraction
(``f2 = x4' - g2 h(x1)``), so that laws are written once for the class. In both examples
``f2`` depends on the actuated velocity ``x2`` (ball and beam: ``5/7 x3 x2^2``; MSD:
``1.97 x2``), which the paper's class statement (written ``f2(x3, x4)``) excludes.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .registry import register
from .base import Model, build_model, real_param

__all__ = ["PlantClass", "MechanicalModel", "ball_beam", "mass_spring_damper", "lagrange_dynamics",
           "MSD_PRINTED"]

STATES = ("x1", "x2", "x3", "x4")

# (60) as printed, with the x3 coefficient of x2' read as 245.87 (the printed 10245.87 gives
# an open-loop eigenvalue at +36.1, impossible for a passive spring-mass system; a spurious
# "10" prefix). Order: x2' = a21 x1 + a22 x2 + a23 x3 + a24 x4 + b u,
#                      x4' = a41 x1 + a42 x2 + a43 x3 + a44 x4.
MSD_PRINTED = {"a21": -491.74, "a22": -15.23, "a23": 245.87, "a24": 1.55, "b": 3.69,
               "a41": 312.72, "a42": 1.97, "a43": -312.72, "a44": -1.97}


@dataclass(frozen=True)
class PlantClass:
    """The split (2) of a plant of the class: ``x2' = f1 + g1 u``, ``x4' = f2 + g2 h(x1)``.

    Attributes
    ----------
    f1, g1, f2 : casadi.Function
        ``(x) -> scalar`` (``g1`` depends on ``x1, x3`` only, ``f2`` not on ``x1``).
    g2 : float
        The constant input gain of the unactuated subsystem.
    h : casadi.Function
        ``(x1) -> h(x1)``.
    h_inv : casadi.Function
        ``(v) -> h^{-1}(v)`` on the operating range; for ``h = sin`` the argument is clipped
        to ``[-1, 1]`` first (54).
    known : casadi.Function
        ``(x3, x4) -> f2`` at ``x2 = 0``: the part of ``f2`` in the unactuated coordinates
        only, which the reading R2 of the MSD carries as known (67).
    """

    f1: ca.Function
    g1: ca.Function
    f2: ca.Function
    g2: float
    h: ca.Function
    h_inv: ca.Function
    known: ca.Function


@dataclass(frozen=True)
class MechanicalModel(Model):
    """A :class:`~ocp_chained.models.base.Model` of the class (2), with its split ``plant``."""

    plant: PlantClass | None = None


def _plant_class(f, g2, h_name):
    """Split ``f(t, x, u)`` into :class:`PlantClass` for ``h`` = ``"sin"`` or ``"id"``."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    xdot = f(0, x, u)
    g1 = ca.jacobian(xdot[1], u)
    if ca.depends_on(g1, ca.vertcat(u, x[1], x[3])):
        raise ValueError("model: x2' must be affine in u with a gain g1(x1, x3)")
    f1 = ca.substitute(xdot[1], u, 0)
    s = ca.SX.sym("s")
    if h_name == "sin":
        h_s, h_inv = ca.sin(s), ca.asin(ca.fmin(ca.fmax(s, -1.0), 1.0))  # (54), (56)
    else:
        h_s, h_inv = s, s
    # f2 from x1 = 0 (h(0) = 0 for both h), then x4' = f2 + g2 h(x1) checked at sample points
    # (structural simplification does not cancel the sin terms of the Lagrangian solve)
    f2 = ca.substitute(xdot[3], ca.vertcat(x[0], u), ca.vertcat(0, 0))
    gap = ca.Function("gap", [x, u], [xdot[3] - f2 - g2 * ca.substitute(h_s, s, x[0])])
    pts = np.random.default_rng(0).uniform(-1.0, 1.0, (8, 5))
    if max(abs(float(gap(p[:4], p[4]))) for p in pts) > 1e-9 * (1.0 + abs(g2)):
        raise ValueError("model: x4' - g2 h(x1) must not depend on x1 or u (class (2))")
    if ca.depends_on(xdot[0] - x[1], x) or ca.depends_on(xdot[2] - x[3], x):
        raise ValueError("model: expected x1' = x2 and x3' = x4")
    q3, q4 = ca.SX.sym("x3"), ca.SX.sym("x4")
    known = ca.substitute(f2, ca.vertcat(x[1], x[2], x[3]), ca.vertcat(0, q3, q4))
    return PlantClass(f1=ca.Function("f1", [x], [f1]), g1=ca.Function("g1", [x], [g1]),
                      f2=ca.Function("f2", [x], [f2]), g2=float(g2),
                      h=ca.Function("h", [s], [h_s]), h_inv=ca.Function("h_inv", [s], [h_inv]),
                      known=ca.Function("known", [q3, q4], [known]))


def _mechanical(kind, inputs, params, t, x, u, xdot, g2, h_name):
    base = build_model(kind, STATES, inputs, params, t, x, u, xdot,
                       y=ca.vertcat(x[0], x[2]))
    return MechanicalModel(**{k: getattr(base, k) for k in ("kind", "states", "inputs", "params",
                                                              "f", "output")},
                           plant=_plant_class(base.f, g2, h_name))


def lagrange_dynamics(T, V, q, qd, tau):
    """Accelerations from Lagrange's equations ``d/dt dL/dq' - dL/dq = tau``, ``L = T - V``.

    Parameters
    ----------
    T, V : casadi.SX
        Kinetic and potential energy in ``q, qd``.
    q, qd : casadi.SX
        Generalised coordinates and velocities (column vectors).
    tau : casadi.SX
        Generalised forces (inputs and friction).

    Returns
    -------
    casadi.SX
        ``q''`` solving ``M(q) q'' = tau - (d^2L/dq' dq) q' + dL/dq`` with ``M = d^2L/dq'^2``.
    """
    L = T - V
    p = ca.gradient(L, qd)
    M = ca.jacobian(p, qd)
    rhs = tau - ca.jacobian(p, q) @ qd + ca.gradient(L, q)
    return ca.simplify(ca.solve(M, rhs))


@register("ball_beam")
def ball_beam(J=0.032, m=0.06, g=9.8, delta1=0.0, delta2=0.0):
    """Ball and beam (51) of [MPE 2014], derived here from Lagrange's equations.

    ``T = 1/2 (J + m x^2) alpha'^2 + 1/2 (7/5) m x'^2`` (solid rolling ball,
    ``J_b = 2/5 m R^2``), ``V = -m g x sin(alpha)`` (``alpha > 0`` lowers the ``+x`` end),
    generalised forces ``u - delta1 alpha'`` on the beam and ``-m delta2 x'`` on the ball:

        (J + m x^2) alpha'' + 2 m x x' alpha' - m g x cos(alpha) + delta1 alpha' = u,
        7/5 x'' - x alpha'^2 - g sin(alpha) + delta2 x' = 0.

    The Coriolis factor 2 comes out of the derivation; the printed state form (52)-(53)
    shows ``m x3 x2 x4 / (J + m x3^2)`` without it (a misprint). The friction
    coefficients are not given in the paper; 0 by default ("free from uncertainties").

    Parameters
    ----------
    J : float
        Beam inertia (kg m^2).
    m : float
        Ball mass (kg).
    g : float
        Gravity (m/s^2).
    delta1, delta2 : float
        Viscous friction of the beam and (per unit mass) of the ball, >= 0.

    Returns
    -------
    MechanicalModel
        States ``(x1, x2, x3, x4) = (alpha, alpha', x, x')``, input ``u`` (N m), output
        ``(alpha, x)``; split ``f1 = (-2 m x3 x2 x4 + m g x3 cos x1 - delta1 x2)/(J + m x3^2)``,
        ``g1 = 1/(J + m x3^2)``, ``f2 = 5/7 (x3 x2^2 - delta2 x4)``, ``g2 = 5 g/7``,
        ``h = sin``.
    """
    J, m, g = real_param("J", J), real_param("m", m), real_param("g", g)
    d1, d2 = real_param("delta1", delta1, allow_zero=True), real_param("delta2", delta2, allow_zero=True)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    q, qd = ca.vertcat(x[0], x[2]), ca.vertcat(x[1], x[3])
    T = 0.5 * (J + m * x[2] ** 2) * x[1] ** 2 + 0.5 * 1.4 * m * x[3] ** 2
    V = -m * g * x[2] * ca.sin(x[0])
    acc = lagrange_dynamics(T, V, q, qd, ca.vertcat(u[0] - d1 * x[1], -m * d2 * x[3]))
    xdot = ca.vertcat(x[1], acc[0], x[3], acc[1])
    params = {"J": J, "m": m, "g": g, "delta1": d1, "delta2": d2}
    return _mechanical("ball_beam", ("u",), params, t, x, u, xdot, g2=5.0 * g / 7.0, h_name="sin")


@register("mass_spring_damper")
def mass_spring_damper(printed=1, a23=MSD_PRINTED["a23"], k1=189.65, k2=189.65, d1=10.54, d2=1.19,
                       m1=0.77, m2=0.60, km=2.85):
    """ECP two-mass spring-damper (59)/(60) of [MPE 2014].

    (59): ``m1 x'' = -k1 x - d1 x' + k2 (z - x) + d2 (z' - x') + km u`` and
    ``m2 z'' = -k2 (z - x) - d2 (z' - x')``, states ``(x, x', z, z')``, output ``(x, z)``.

    Parameters
    ----------
    printed : {1, 0}
        1 (default): the printed state form (60) with its rounded coefficients
        (:data:`MSD_PRINTED`) and the ``x3`` coefficient ``a23``; 0: the coefficients derived
        from the physical parameters of (59).
    a23 : float
        The ``x3`` coefficient of ``x2'`` in the printed form: 245.87 by default (the
        printed 10245.87 is selectable; it makes the open loop unstable).
    k1, k2, d1, d2, m1, m2, km : float
        Physical ECP parameters (N/m, kg/s, kg, N/V), used when ``printed = 0``.

    Returns
    -------
    MechanicalModel
        Split ``g1 = b``, ``g2 = a41`` (``k2/m2``), ``h = id``,
        ``f2 = a42 x2 + a43 x3 + a44 x4``.
    """
    if isinstance(printed, bool) or printed not in (0, 1):
        raise ValueError(f"model.params.printed: expected 1 (the printed form (60)) or 0 (from (59)), "
                         f"got {printed!r}")
    phys = {n: real_param(n, v) for n, v in (("k1", k1), ("k2", k2), ("d1", d1), ("d2", d2),
                                         ("m1", m1), ("m2", m2), ("km", km))}
    if printed:
        c = dict(MSD_PRINTED, a23=real_param("a23", a23, allow_negative=True))
    else:
        k1, k2, d1, d2, m1, m2, km = (phys[n] for n in ("k1", "k2", "d1", "d2", "m1", "m2", "km"))
        c = {"a21": -(k1 + k2) / m1, "a22": -(d1 + d2) / m1, "a23": k2 / m1, "a24": d2 / m1,
             "b": km / m1, "a41": k2 / m2, "a42": d2 / m2, "a43": -k2 / m2, "a44": -d2 / m2}
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    xdot = ca.vertcat(x[1], c["a21"] * x[0] + c["a22"] * x[1] + c["a23"] * x[2] + c["a24"] * x[3]
                      + c["b"] * u[0],
                      x[3], c["a41"] * x[0] + c["a42"] * x[1] + c["a43"] * x[2] + c["a44"] * x[3])
    params = {"printed": int(printed), "a23": float(c["a23"]), **phys}
    return _mechanical("mass_spring_damper", ("u",), params, t, x, u, xdot, g2=c["a41"], h_name="id")
