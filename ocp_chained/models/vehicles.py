"""Wheeled vehicles: the car-like robot and the unicycle, with their chained-form transforms.

Car-like robot
    Kinematics (eq. 83) of the near-optimal tracking paper ([NearOpt] Sec. V) and its transformation to the 4-state (n = 4) chained form
    ``x1' = u1, x2' = x3 u1, x3' = x4 u1, x4' = u2``::

        x_c' = rho_c cos(theta_c) w_c1          theta_c' = (rho_c / l_c) tan(phi_c) w_c1
        y_c' = rho_c sin(theta_c) w_c1          phi_c'   = w_c2

    The chart is ``theta_c, phi_c in (-pi/2, pi/2)``; the transform is singular at
    ``theta_c = ±pi/2`` and at ``phi_c = ±pi/2``.

Unicycle with unknown parameters
    Example (21) of the switching input-state-scaling paper ([Xi 2003], Xi, Feng, Jiang and
    Cheng, IEEE TAC 48(10) 2003, Sec. IV)::

        x' = p1 v cos(theta),   y' = p1 v sin(theta),   theta' = p2 omega

    with the paper's coordinates ``x0 = theta``, ``x1 = x sin(theta) - y cos(theta)``,
    ``x2 = x cos(theta) + y sin(theta)`` and ``u0 = omega``, ``u = v``. These do **not** give
    the chained form (1) of the chained-systems papers but the *chained-like* form

        x0' = p2 u0,   x1' = p2 x2 u0,   x2' = p1 u - p2 x1 u0

    (the perturbed chained system (1) of [Xi 2003] with ``d0 = d1 = p2``, ``d2 = p1`` and the
    skew term ``phi_2 = -p2 x1 u0``). That target system is registered here as its own model,
    ``unicycle_chained``, so that the unicycle transform can be checked against it.
"""
from __future__ import annotations

import math

import casadi as ca

from .registry import register
from .base import Transform, build_model, real_param

__all__ = ["car_like", "unicycle", "unicycle_chained", "unicycle_xi_transform"]


def _transform(target, xp, xc, xc_sym, xp_of_xc, w, u_of_w, u, w_of_u, margin=None, chart_text=""):
    """Pack the four maps of a :class:`Transform` (and its chart) as named casadi Functions."""
    return Transform(
        target=target,
        state=ca.Function("state", [xp], [xc], ["xp"], ["xc"]),
        state_inv=ca.Function("state_inv", [xc_sym], [xp_of_xc], ["xc"], ["xp"]),
        input=ca.Function("input", [xp, w], [u_of_w], ["xp", "w"], ["u"]),
        input_inv=ca.Function("input_inv", [xp, u], [w_of_u], ["xp", "u"], ["w"]),
        chart=None if margin is None else ca.Function("chart", [xp], [margin], ["xp"], ["margin"]),
        chart_text=chart_text,
    )


@register("car_like")
def car_like(rho_c=1.0, l_c=1.0):
    """Car-like robot kinematics (eq. 83) with its map to the 4-state chained form.

    Parameters
    ----------
    rho_c : float, default 1.0
        Driving-wheel radius (positive). The paper gives no value.
    l_c : float, default 1.0
        Distance between the axles (positive). The paper gives no value.

    Returns
    -------
    Model
        ``kind="car_like"``, states ``(x_c, y_c, theta_c, phi_c)``, inputs
        ``(w_c1, w_c2)`` (driving-wheel angular velocity, steering rate), output
        ``y = (x_c, y_c)`` (the guide point). ``transform`` maps into the registry model
        ``"chained"`` with n = 4 ([NearOpt] Sec. V)::

            x1 = x_c, x2 = y_c, x3 = tan(theta_c), x4 = tan(phi_c) / (l_c cos^3(theta_c))
            u1 = rho_c cos(theta_c) w_c1
            u2 = w_c2 / (l_c cos^3 theta_c cos^2 phi_c)
                 + 3 rho_c sin(theta_c) tan^2(phi_c) w_c1 / (l_c^2 cos^4 theta_c)

        with inverses ``theta_c = atan(x3)``, ``phi_c = atan(l_c x4 (1 + x3^2)^(-3/2))``,
        ``w_c1 = u1 / (rho_c cos theta_c)`` and
        ``w_c2 = -3 sin(theta_c) sin^2(phi_c) u1 / (l_c cos^2 theta_c)
        + l_c cos^3(theta_c) cos^2(phi_c) u2``.

    Raises
    ------
    ValueError
        If a parameter is not a positive finite number.

    Notes
    -----
    Valid only on the chart ``theta_c, phi_c in (-pi/2, pi/2)``.
    """
    rho = real_param("rho_c", rho_c)
    lc = real_param("l_c", l_c)

    t = ca.SX.sym("t")
    xp = ca.SX.sym("x", 4)
    w = ca.SX.sym("w", 2)
    xc_, yc_, th, ph = xp[0], xp[1], xp[2], xp[3]
    w1, w2 = w[0], w[1]
    xdot = ca.vertcat(rho * ca.cos(th) * w1,
                      rho * ca.sin(th) * w1,
                      (rho / lc) * ca.tan(ph) * w1,
                      w2)

    c, s = ca.cos(th), ca.sin(th)
    xc = ca.vertcat(xc_, yc_, ca.tan(th), ca.tan(ph) / (lc * c**3))
    u_of_w = ca.vertcat(rho * c * w1,
                        w2 / (lc * c**3 * ca.cos(ph)**2)
                        + 3 * rho * s * ca.tan(ph)**2 * w1 / (lc**2 * c**4))
    u = ca.SX.sym("u", 2)
    w_of_u = ca.vertcat(u[0] / (rho * c),
                        -3 * s * ca.sin(ph)**2 * u[0] / (lc * c**2)
                        + lc * c**3 * ca.cos(ph)**2 * u[1])

    z = ca.SX.sym("xc", 4)
    th_z = ca.atan(z[2])
    xp_of_xc = ca.vertcat(z[0], z[1], th_z, ca.atan(lc * z[3] * (1 + z[2]**2) ** (-1.5)))

    tr = _transform("chained", xp, xc, z, xp_of_xc, w, u_of_w, u, w_of_u,
                    margin=ca.fmin(math.pi / 2 - ca.fabs(th), math.pi / 2 - ca.fabs(ph)),
                    chart_text="theta_c, phi_c in (-pi/2, pi/2)")
    return build_model("car_like", ("x_c", "y_c", "theta_c", "phi_c"), ("w_c1", "w_c2"),
                       {"rho_c": rho, "l_c": lc}, t, xp, w, xdot,
                       y=ca.vertcat(xc_, yc_), transform=tr)


@register("unicycle")
def unicycle(p1=1.0, p2=1.0):
    """Unicycle with unknown positive parameters (example (21) of [Xi 2003]).

    Parameters
    ----------
    p1 : float, default 1.0
        ``p1*`` (positive): gain from the commanded forward velocity to the speed.
    p2 : float, default 1.0
        ``p2*`` (positive): gain from the commanded angular velocity to the turn rate.

    Returns
    -------
    Model
        ``kind="unicycle"``, states ``(x, y, theta)``, inputs ``(v, omega)``, dynamics
        ``x' = p1 v cos(theta)``, ``y' = p1 v sin(theta)``, ``theta' = p2 omega``, output the
        full state. ``transform`` (target the 3-state ``"chained"`` form) uses [Xi 2003]'s
        coordinates ``x1 = theta``, ``x2 = x sin(theta) - y cos(theta)``,
        ``x3 = x cos(theta) + y sin(theta)`` and the inputs ``u1 = p2 omega``,
        ``u2 = p1 v - p2 omega x2``; it is global (no singularity), with inverse
        ``x = x2 sin(x1) + x3 cos(x1)``, ``y = -x2 cos(x1) + x3 sin(x1)``, ``theta = x1``.

    Raises
    ------
    ValueError
        If ``p1`` or ``p2`` is not a positive finite number.

    Notes
    -----
    Keeping the physical inputs instead, ``(u0, u) = (omega, v)``, gives [Xi 2003]'s
    chained-*like* system ``x0' = p2 u0, x1' = p2 x2 u0, x2' = p1 u - p2 x1 u0``
    (:func:`unicycle_chained`, map :func:`unicycle_xi_transform`), for which the
    controller of [Xi 2003] Sec. IV is designed.
    """
    a = real_param("p1", p1)
    b = real_param("p2", p2)
    t = ca.SX.sym("t")
    xp = ca.SX.sym("x", 3)
    w = ca.SX.sym("w", 2)
    th = xp[2]
    xdot = ca.vertcat(a * w[0] * ca.cos(th), a * w[0] * ca.sin(th), b * w[1])
    xc, z, xp_of_xc = _unicycle_coordinates(xp)
    u = ca.SX.sym("u", 2)
    # chained inputs: u1 = p2 omega (= x1'), u2 = p1 v - p2 omega x2 (= x3')
    u_of_w = ca.vertcat(b * w[1], a * w[0] - b * w[1] * xc[1])
    w_of_u = ca.vertcat((u[1] + u[0] * xc[1]) / a, u[0] / b)
    tr = _transform("chained", xp, xc, z, xp_of_xc, w, u_of_w, u, w_of_u)
    return build_model("unicycle", ("x", "y", "theta"), ("v", "omega"),
                       {"p1": a, "p2": b}, t, xp, w, xdot, transform=tr)


def _unicycle_coordinates(xp):
    """[Xi 2003]'s coordinates ``(theta, x sin - y cos, x cos + y sin)`` and their inverse."""
    th = xp[2]
    c, s = ca.cos(th), ca.sin(th)
    xc = ca.vertcat(th, xp[0] * s - xp[1] * c, xp[0] * c + xp[1] * s)
    z = ca.SX.sym("xc", 3)
    cz, sz = ca.cos(z[0]), ca.sin(z[0])
    return xc, z, ca.vertcat(z[1] * sz + z[2] * cz, -z[1] * cz + z[2] * sz, z[0])


def unicycle_xi_transform(p1=1.0, p2=1.0):
    """The map of the unicycle into [Xi 2003]'s chained-like form :func:`unicycle_chained`.

    Same coordinates as ``unicycle(p1, p2).transform``; inputs ``(u0, u) = (omega, v)``
    unchanged, which leaves the skew term ``-p2 x1 u0`` in the model ([Xi 2003] eq. 21).
    """
    real_param("p1", p1), real_param("p2", p2)
    xp = ca.SX.sym("x", 3)
    w = ca.SX.sym("w", 2)
    u = ca.SX.sym("u", 2)
    xc, z, xp_of_xc = _unicycle_coordinates(xp)
    return _transform("unicycle_chained", xp, xc, z, xp_of_xc,
                      w, ca.vertcat(w[1], w[0]), u, ca.vertcat(u[1], u[0]))


@register("unicycle_chained")
def unicycle_chained(p1=1.0, p2=1.0):
    """Chained-like form of the unicycle in [Xi 2003]'s coordinates (eq. 21).

    Parameters
    ----------
    p1, p2 : float, default 1.0
        The unicycle's ``p1*``, ``p2*`` (positive).

    Returns
    -------
    Model
        ``kind="unicycle_chained"``, states ``(x0, x1, x2)``, inputs ``(u0, u)``, dynamics
        ``x0' = p2 u0``, ``x1' = p2 x2 u0``, ``x2' = p1 u - p2 x1 u0`` (the perturbed chained
        system (1) of [Xi 2003] with n = 3, ``d0 = d1 = p2``, ``d2 = p1``,
        ``phi_2 = -p2 x1 u0``). It is the target of ``unicycle(p1, p2).transform``.

    Raises
    ------
    ValueError
        If ``p1`` or ``p2`` is not a positive finite number.
    """
    a = real_param("p1", p1)
    b = real_param("p2", p2)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    xdot = ca.vertcat(b * u[0], b * x[2] * u[0], a * u[1] - b * x[1] * u[0])
    return build_model("unicycle_chained", ("x0", "x1", "x2"), ("u0", "u"),
                       {"p1": a, "p2": b}, t, x, u, xdot)
