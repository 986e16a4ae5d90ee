"""Second-order chained form and the planar PPR manipulator.

Source: [Aneke 2003], Aneke, Nijmeijer and de Jager, "Tracking control of second-order chained
form systems by cascaded backstepping", Int. J. Robust Nonlinear Control 13 (2003) 95-115.
Equation numbers are the paper's.

* Second-order chained form (1): ``x1'' = u1``, ``x2'' = u2``, ``x3'' = x2 u1``. The state is
  ordered like the paper's error vector (3), ``(x1, x1', x2, x2', x3, x3')``, named
  ``(x11, x12, x21, x22, x31, x32)``; with that ordering the conventional error system is
  exactly the error dynamics (4).
* PPR manipulator: equations of motion (27), second-order nonholonomic constraint (28),
  coordinate transformation (29) with its velocities (differentiated here), feedback transformation (30),
  configuration space (31) ``theta in (-pi/2, pi/2)``, and the example reference (34)-(37).
  ``lbar = I / (m3 l)`` with ``I = I3 + m3 l^2`` (the OCR drops the bar; the transform is
  only correct with ``lbar``).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .registry import register
from .base import Transform, build_model, real_param

__all__ = ["second_order_chained", "ppr", "ppr_lbar", "check_configuration", "ppr_reference",
           "ppr_mechanical_reference"]

_CHART_MARGIN = 1e-9

SECOND_ORDER_STATES = ("x11", "x12", "x21", "x22", "x31", "x32")


def _second_order_rhs(x, u):
    """Eq. (1) in the ordering (x1, x1', x2, x2', x3, x3')."""
    return ca.vertcat(x[1], u[0], x[3], u[1], x[5], x[2] * u[0])


@register("second_order_chained")
def second_order_chained():
    """The second-order chained form (1) of [Aneke 2003].

    Returns
    -------
    Model
        ``kind="second_order_chained"``, states ``(x11, x12, x21, x22, x31, x32)`` meaning
        ``(x1, x1', x2, x2', x3, x3')``, inputs ``(u1, u2)``, dynamics
        ``x1'' = u1``, ``x2'' = u2``, ``x3'' = x2 u1``; output the full state. Its
        conventional error system (``xe = x - xd``) is the error dynamics (4):
        ``x32e' = x21e u1d + x2 (u1 - u1d)`` with ``x2 = x21e + x21d``.
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 2)
    return build_model("second_order_chained", SECOND_ORDER_STATES, ("u1", "u2"), {},
                       t, x, u, _second_order_rhs(x, u))


def ppr_lbar(m1=1.0, m2=1.0, m3=1.0, I3=1.0 / 12.0, l=0.5):  # noqa: E741
    """Effective pendulum length ``lbar = I / (m3 l)``, ``I = I3 + m3 l^2`` (Sec. 5.2; the OCR drops the bar).

    Accepts the full :func:`ppr` parameter set so that ``ppr_lbar(**model.params)`` works;
    only ``m3``, ``I3`` and ``l`` matter. The defaults give ``lbar = 2/3``.
    """
    real_param("m1", m1), real_param("m2", m2)
    m3, I3, l = real_param("m3", m3), real_param("I3", I3, allow_zero=True), real_param("l", l)  # noqa: E741
    return (I3 + m3 * l * l) / (m3 * l)


def check_configuration(theta):
    """Check that PPR angles lie on the chart (31), ``theta in (-pi/2, pi/2)``.

    Parameters
    ----------
    theta : float or array_like
        Link-3 orientation(s) in radians.

    Returns
    -------
    numpy.ndarray
        ``theta`` as a float array (unchanged), for chaining.

    Raises
    ------
    ValueError
        If any ``|theta| >= pi/2 - 1e-9`` or is not finite: the transform (29) is singular at
        ``theta = ±pi/2``.
    """
    th = np.asarray(theta, dtype=float)
    bad = ~np.isfinite(th) | (np.abs(th) >= math.pi / 2 - _CHART_MARGIN)
    if np.any(bad):
        first = th[bad].flat[0] if th.ndim else float(th)
        raise ValueError(
            f"PPR configuration leaves the chart θ ∈ (−π/2, π/2) at θ = {first!r}; "
            f"the transform (29) is singular at θ = ±π/2")
    return th


@register("ppr")
def ppr(m1=1.0, m2=1.0, m3=1.0, I3=1.0 / 12.0, l=0.5):  # noqa: E741
    """Planar PPR manipulator (eq. 27) with its map (29)-(30) to the second-order chained form.

    Parameters
    ----------
    m1, m2, m3 : float, default 1.0
        Link masses (positive).
    I3 : float, default 1/12
        Central inertia of link 3 (non-negative; 0 is a point mass).
    l : float, default 0.5
        Distance from link 3's centre of mass to joint 3 (positive).

    Returns
    -------
    Model
        ``kind="ppr"``, states ``(r_x, r_y, theta, r_x_dot, r_y_dot, theta_dot)``, inputs
        ``(tau_x, tau_y)`` (prismatic forces), output the full state. The dynamics solve the
        mass-matrix system of (27) exactly (closed form: eliminating ``theta''`` with the third
        row leaves a 2x2 symmetric system with determinant
        ``m_x m_y - k (m_x cos^2 + m_y sin^2) > 0``, ``k = (m3 l)^2 / I``). ``transform``
        (target ``"second_order_chained"``):

        * ``state``: (29) with velocities, ``xp -> (x1, x1', x2, x2', x3, x3')`` with
          ``x1 = r_x + lbar (cos theta - 1)``, ``x2 = tan theta``, ``x3 = r_y + lbar sin theta``;
        * ``state_inv``: ``theta = atan x2``, ``theta' = x2' / (1 + x2^2)``, and so on;
        * ``input``: ``(xp, tau) -> u = (x1'', x2'')``, the chained accelerations the torques
          produce (then ``x3'' = x2 u1`` by the constraint (28));
        * ``input_inv``: ``(xp, u) -> tau``, the feedback transformation (30).

    Raises
    ------
    ValueError
        If a parameter is out of range.

    Notes
    -----
    All maps are valid only on the configuration space (31), ``theta in (-pi/2, pi/2)``;
    numeric callers should guard with :func:`check_configuration`. The model's ``params``
    hold the five given values; ``lbar`` is :func:`ppr_lbar` ``(**params)``.
    """
    m1, m2, m3 = real_param("m1", m1), real_param("m2", m2), real_param("m3", m3)
    I3, l = real_param("I3", I3, allow_zero=True), real_param("l", l)  # noqa: E741
    mx, my = m1 + m2 + m3, m2 + m3
    I = I3 + m3 * l * l  # noqa: E741
    c3 = m3 * l
    lbar = I / c3
    k = c3 * c3 / I  # = I / lbar^2

    t = ca.SX.sym("t")
    xp = ca.SX.sym("xp", 6)
    tau = ca.SX.sym("tau", 2)
    th, thd = xp[2], xp[5]
    s, c = ca.sin(th), ca.cos(th)

    def accelerations(tq):
        """Exact solution of (27) for (r_x'', r_y'', theta'')."""
        bx = tq[0] + c3 * c * thd**2
        by = tq[1] + c3 * s * thd**2
        det = mx * my - k * (mx * c**2 + my * s**2)
        ax = ((my - k * c**2) * bx - k * s * c * by) / det
        ay = ((mx - k * s**2) * by - k * s * c * bx) / det
        ath = (s * ax - c * ay) / lbar  # third row of (27) divided by m3 l: (28)
        return ax, ay, ath

    ax, ay, ath = accelerations(tau)
    xdot = ca.vertcat(xp[3], xp[4], xp[5], ax, ay, ath)

    # (29) with velocities, ordered (x1, x1', x2, x2', x3, x3')
    xc = ca.vertcat(xp[0] + lbar * (c - 1), xp[3] - lbar * s * thd,
                    ca.tan(th), thd / c**2,
                    xp[1] + lbar * s, xp[4] + lbar * c * thd)
    z = ca.SX.sym("xc", 6)
    thz = ca.atan(z[2])
    sec = ca.sqrt(1 + z[2]**2)
    cz, sz = 1 / sec, z[2] / sec
    thdz = z[3] / (1 + z[2]**2)
    xp_of_xc = ca.vertcat(z[0] - lbar * (cz - 1), z[4] - lbar * sz, thz,
                          z[1] + lbar * sz * thdz, z[5] - lbar * cz * thdz, thdz)

    # torques -> chained accelerations (u1, u2) = (x1'', x2'')
    u_of_tau = ca.vertcat(ax - lbar * c * thd**2 - lbar * s * ath,
                          ath / c**2 + 2 * thd**2 * s / c**3)

    # feedback transformation (30)
    u = ca.SX.sym("u", 2)
    p = u[0] / c + lbar * thd**2
    q = lbar * (u[1] * c**2 - 2 * thd**2 * s / c)
    vx = c * p + s * q
    vy = s * p - c * q
    tau_of_u = ca.vertcat(-c3 * c * thd**2 + (mx - k * s**2) * vx + k * s * c * vy,
                          -c3 * s * thd**2 + k * s * c * vx + (my - k * c**2) * vy)

    tr = Transform(
        target="second_order_chained",
        state=ca.Function("state", [xp], [xc], ["xp"], ["xc"]),
        state_inv=ca.Function("state_inv", [z], [xp_of_xc], ["xc"], ["xp"]),
        input=ca.Function("input", [xp, tau], [u_of_tau], ["xp", "w"], ["u"]),
        input_inv=ca.Function("input_inv", [xp, u], [tau_of_u], ["xp", "u"], ["w"]),
        chart=ca.Function("chart", [xp], [math.pi / 2 - ca.fabs(xp[2])], ["xp"], ["margin"]),
        chart_text="theta in (-pi/2, pi/2) (configuration space (31))",
    )
    return build_model("ppr", ("r_x", "r_y", "theta", "r_x_dot", "r_y_dot", "theta_dot"),
                       ("tau_x", "tau_y"), {"m1": m1, "m2": m2, "m3": m3, "I3": I3, "l": l},
                       t, xp, tau, xdot, transform=tr)


def ppr_reference(t, r1=1.0, r2=1.0, a=1.0, x1d0=0.0, x3d0=0.0, lbar=None):
    """Example reference of [Aneke 2003]: chained state (36) and inputs (34).

    Parameters
    ----------
    t : float or array_like
        Time(s).
    r1, r2, a : float, default 1.0
        Amplitudes and frequency of (34).
    x1d0, x3d0 : float, default 0.0
        ``x1d(0)`` and ``x3d(0)`` of (35).
    lbar : float, optional
        Ignored: (34)-(36) do not depend on the manipulator. Accepted so that the same
        keyword set can be passed to :func:`ppr_mechanical_reference`.

    Returns
    -------
    xd : numpy.ndarray
        Shape ``(6,)`` for scalar ``t``, else ``(len(t), 6)``: ``(x1d, x1d', x2d, x2d', x3d,
        x3d')`` with ``x1d = x1d(0) + r1 sin(at)``, ``x2d = r2 cos(at)``,
        ``x3d = x3d(0) + r1 r2 sin(2at) / 8``.
    ud : numpy.ndarray
        Shape ``(2,)`` or ``(len(t), 2)``: ``u1d = -r1 a^2 sin(at)``, ``u2d = -r2 a^2 cos(at)``.
    """
    tt = np.asarray(t, dtype=float)
    sa, ca_ = np.sin(a * tt), np.cos(a * tt)
    xd = np.stack([x1d0 + r1 * sa, r1 * a * ca_,
                   r2 * ca_, -r2 * a * sa,
                   x3d0 + r1 * r2 / 8.0 * np.sin(2 * a * tt),
                   r1 * r2 * a / 4.0 * np.cos(2 * a * tt)],
                  axis=-1)
    ud = np.stack([-r1 * a * a * sa, -r2 * a * a * ca_], axis=-1)
    return xd, ud


def ppr_mechanical_reference(t, r1=1.0, r2=1.0, a=1.0, x1d0=0.0, x3d0=0.0, lbar=2.0 / 3.0):
    """Mechanical reference (37): the inverse of (29) applied to the reference (36).

    Parameters
    ----------
    t, r1, r2, a, x1d0, x3d0
        As in :func:`ppr_reference`.
    lbar : float, default 2/3
        ``I / (m3 l)`` of the manipulator (:func:`ppr_lbar`); 2/3 for the default parameters.

    Returns
    -------
    numpy.ndarray
        Shape ``(6,)`` or ``(len(t), 6)``: ``(r_xd, r_yd, theta_d, r_xd', r_yd', theta_d')`` with
        ``theta_d = atan(r2 cos at)``, ``r_xd = x1d - lbar (cos theta_d - 1)``,
        ``r_yd = x3d - lbar sin theta_d`` and their time derivatives.
    """
    lbar = real_param("lbar", lbar)
    xd, _ = ppr_reference(t, r1, r2, a, x1d0, x3d0)
    x1, x1d, x2, x2d, x3, x3d = np.moveaxis(xd, -1, 0)
    th = np.arctan(x2)
    thd = x2d / (1 + x2**2)
    c, s = np.cos(th), np.sin(th)
    return np.stack([x1 - lbar * (c - 1), x3 - lbar * s, th,
                     x1d + lbar * s * thd, x3d - lbar * c * thd, thd], axis=-1)
