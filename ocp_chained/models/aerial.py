"""Six-state, four-input underactuated vehicles: the X4-flyer and the lateral X4-AUV.

[Watanabe 2009] (K. Watanabe, K. Izumi, ICA 2009). Generalised coordinates
``q = (x, y, z, phi, theta, psi)``: position of the centre of mass in an inertial frame whose
z axis points **down**, and roll-pitch-yaw (ZYX) Euler angles, ``R = Rz(psi) Ry(theta) Rx(phi)``
(eq. 1).

Kinematics ``q' = S(q) nu`` (eqs. 2, 51)
    ``S = [[R e_i, 0], [0, I3]]`` with ``e_i = e3`` (flyer: thrust along body z, input
    ``nu = (w_b, phi', theta', psi')``) or ``e1`` (AUV: thrust along body x,
    ``nu = (u_b, phi', theta', psi')``). The angular inputs are the Euler-angle *rates*: the
    printed ``S`` has an identity block although the text speaks of body rates; we follow
    the matrix. ``S'S = I4``.

Chained form (eqs. 13-19, 53)
    ``z = Phi(q)``, ``v = E(q) nu`` give ``z1' = v1, z2' = v2, z3' = z2 v1, z4' = v3,
    z5' = z4 v1, z6' = v4`` (the paper's ``(xi0, zeta0, zeta1, eta0, eta1, gamma0)`` in the
    order of eq. 26): two chains driven by ``v1`` and a free ``z6``. In the registry's
    ``chained`` model (``chains = [2, 2, 1]``) the state is ``(z1, z3, z2, z5, z4, z6)``.
    Flyer: ``Phi = (z, t_th s_psi - t_phi c_psi / c_th, y, t_th c_psi + t_phi s_psi / c_th, x, psi)``,
    chart ``|phi|, |theta| < pi/2``. AUV: ``Phi = (x, tan psi, y, -tan theta / cos psi, z, phi)``,
    chart ``|theta|, |psi| < pi/2``. ``E`` is built here as the rows ``(z1, z2, z4, z6)`` of
    ``dPhi/dq S`` (its closed form, printed in the paper, is checked in the tests).

Dynamics (eqs. 54-61)
    The full model ``M q'' + V_m(q, q') q' + G(q) = B(q) tau`` and the *degenerate* model on
    ``(q, nu)`` derived from it: ``q' = S nu`` and ``Mb nu' + Vb nu + Gb = Bb tau`` with
    ``Mb = S'MS``, ``Vb = S'(M S' + V_m S)``, ``Gb = S'G``, ``Bb = S'B`` (computed here
    symbolically from ``M, V_m, G, B``, not typed). The degenerate model keeps the kinematic
    constraint (no velocity across the thrust axis); the paper's simulations are of it.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .registry import register
from .base import Transform, build_model, real_param

__all__ = ["rotation", "kinematic_matrix", "chained_coordinates", "chained_input_matrix",
           "full_model", "degenerate_model", "auv_constants", "rotor_map", "chart_violation",
           "check_chart", "get_transform", "CHAINED_ORDER", "VEHICLES", "x4_flyer", "x4_auv", "x4_flyer_dynamic",
           "x4_auv_dynamic"]

G0 = 9.80665
# the paper's order z = (z1..z6) -> the chained model's state (x1, x2_1, x2_2, x3_1, x3_2, x4_1)
CHAINED_ORDER = (0, 2, 1, 4, 3, 5)
# the kinematic kind of each vehicle and the two angles that bound its chart
VEHICLES = {"x4_flyer": ("x4_flyer", (3, 4)), "x4_auv": ("x4_auv", (4, 5)),
            "x4_flyer_dynamic": ("x4_flyer", (3, 4)), "x4_auv_dynamic": ("x4_auv", (4, 5))}
_ANGLE = ("x", "y", "z", "phi", "theta", "psi")
_CHART_MARGIN = 1e-6  # |angle| >= pi/2 - margin: on (numerically at) the singular set


def rotation(phi, theta, psi):
    """``R = Rz(psi) Ry(theta) Rx(phi)`` (eq. 1), body to inertial, as a 3x3 casadi matrix."""
    cf, sf, ct, st, cp, sp = ca.cos(phi), ca.sin(phi), ca.cos(theta), ca.sin(theta), ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        ca.horzcat(ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        ca.horzcat(-st, sf * ct, cf * ct))


def _vehicle(kind):
    if kind not in VEHICLES:
        raise ValueError(f"model.kind: expected one of {sorted(VEHICLES)}, got {kind!r}")
    return VEHICLES[kind][0]


def kinematic_matrix(kind, q):
    """``S(q)`` (6x4) of eq. (2) (``kind`` "x4_flyer": thrust axis ``R e3``) or eq. (51)
    ("x4_auv": ``R e1``)."""
    R = rotation(q[3], q[4], q[5])
    axis = R[:, 2] if _vehicle(kind) == "x4_flyer" else R[:, 0]
    return ca.vertcat(ca.horzcat(axis, ca.SX.zeros(3, 3)), ca.horzcat(ca.SX.zeros(3, 1), ca.SX.eye(3)))


def chained_coordinates(kind, q):
    """``z = Phi(q)`` in the paper's order ``(z1, ..., z6)`` (eqs. 18, 53)."""
    x, y, z, f, th, p = (q[i] for i in range(6))
    if _vehicle(kind) == "x4_flyer":
        return ca.vertcat(z, ca.tan(th) * ca.sin(p) - ca.tan(f) * ca.cos(p) / ca.cos(th), y,
                          ca.tan(th) * ca.cos(p) + ca.tan(f) * ca.sin(p) / ca.cos(th), x, p)
    return ca.vertcat(x, ca.tan(p), y, -ca.tan(th) / ca.cos(p), z, f)


def _coordinates_inverse(kind, zs):
    """``q = Phi^{-1}(z)`` on the chart (``zs`` in the paper's order)."""
    if _vehicle(kind) == "x4_flyer":
        # z4 c_psi + z2 s_psi = tan(theta); z4 s_psi - z2 c_psi = tan(phi) / cos(theta)
        p = zs[5]
        th = ca.atan(zs[3] * ca.cos(p) + zs[1] * ca.sin(p))
        f = ca.atan(ca.cos(th) * (zs[3] * ca.sin(p) - zs[1] * ca.cos(p)))
        return ca.vertcat(zs[4], zs[2], zs[0], f, th, p)
    p = ca.atan(zs[1])
    th = ca.atan(-zs[3] * ca.cos(p))
    return ca.vertcat(zs[0], zs[2], zs[4], zs[5], th, p)


def chained_input_matrix(kind, q):
    """``E(q)`` (eqs. 17, 53): ``v = E nu``, the rows ``(z1, z2, z4, z6)`` of ``dPhi/dq S``."""
    qs = ca.SX.sym("qs", 6)
    J = ca.jacobian(chained_coordinates(kind, qs), qs) @ kinematic_matrix(kind, qs)
    E = ca.simplify(J[[0, 1, 3, 5], :])
    return ca.substitute(E, qs, q) if isinstance(q, ca.SX) else ca.Function("E", [qs], [E])(q)


def chart_violation(kind, q):
    """``None`` on the chart of ``kind``'s chained-form transform, else a message naming the
    angles at fault and the chart (the transform's ``chart`` margin, :class:`Transform`)."""
    q = np.asarray(q, dtype=float).ravel()
    i, j = VEHICLES[kind][1]
    bad = [k for k in (i, j) if not abs(q[k]) < math.pi / 2 - _CHART_MARGIN]  # the chart's margin, in numpy
    if not bad:
        return None
    names = " and ".join(f"{_ANGLE[k]} = {q[k]:.6g}" for k in bad)
    return f"{names} lies on the singular set of the {_vehicle(kind)} chained-form chart {_chart_text(kind)}"


def _chart_text(kind):
    i, j = VEHICLES[kind][1]
    return f"|{_ANGLE[i]}|, |{_ANGLE[j]}| < pi/2"


def get_transform(kind):
    """The chained-form :class:`Transform` of the vehicle of ``kind`` (kinematic or dynamic)."""
    q, nu = ca.SX.sym("q", 6), ca.SX.sym("nu", 4)
    return _kinematic_transform(_vehicle(kind), q, nu)


def check_chart(kind, q, field):
    """Raise ``ValueError("field: ...")`` if ``q`` is off the chart of ``kind`` (see :func:`chart_violation`)."""
    msg = chart_violation(kind, q)
    if msg is not None:
        raise ValueError(f"{field}: {msg}")


def _kinematic_transform(kind, q, nu):
    """The :class:`Transform` into ``chained`` with ``chains = [2, 2, 1]``."""
    zs = chained_coordinates(kind, q)
    E = chained_input_matrix(kind, q)
    order = list(CHAINED_ORDER)
    xc = zs[order]
    zc = ca.SX.sym("xc", 6)
    zpaper = ca.SX.zeros(6)
    for paper_index, model_index in enumerate(order):
        zpaper[paper_index] = zc[model_index]
    u = ca.SX.sym("u", 4)
    i, j = VEHICLES[kind][1]
    return Transform(
        target="chained",
        state=ca.Function("state", [q], [xc], ["xp"], ["xc"]),
        state_inv=ca.Function("state_inv", [zc], [_coordinates_inverse(kind, zpaper)], ["xc"], ["xp"]),
        input=ca.Function("input", [q, nu], [E @ nu], ["xp", "w"], ["u"]),
        input_inv=ca.Function("input_inv", [q, u], [ca.solve(E, u)], ["xp", "u"], ["w"]),
        chart=ca.Function("chart", [q], [ca.fmin(math.pi / 2 - ca.fabs(q[i]), math.pi / 2 - ca.fabs(q[j]))],
                          ["xp"], ["margin"]),
        chart_text=_chart_text(kind))


def _kinematic_model(kind, inputs):
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", 6)
    nu = ca.SX.sym("nu", 4)
    return build_model(kind, _ANGLE, inputs, {}, t, q, nu, kinematic_matrix(kind, q) @ nu,
                       transform=_kinematic_transform(kind, q, nu))


@register("x4_flyer")
def x4_flyer():
    """X4-flyer kinematics ``q' = S(q) nu`` ([Watanabe 2009] eq. 2).

    Returns
    -------
    Model
        States ``(x, y, z, phi, theta, psi)`` (z down), inputs ``(w_b, phi_dot, theta_dot,
        psi_dot)`` (velocity along the body z axis, Euler-angle rates). ``transform`` maps
        into ``chained`` with ``chains = [2, 2, 1]`` (eqs. 13-19); it is singular at
        ``|phi| = pi/2`` and ``|theta| = pi/2`` (``det E = -1 / (c_phi c_theta^2)``).
    """
    return _kinematic_model("x4_flyer", ("w_b", "phi_dot", "theta_dot", "psi_dot"))


@register("x4_auv")
def x4_auv():
    """Lateral X4-AUV kinematics ``q' = S(q) nu`` ([Watanabe 2009] eq. 51).

    Returns
    -------
    Model
        States ``(x, y, z, phi, theta, psi)``, inputs ``(u_b, phi_dot, theta_dot, psi_dot)``
        (velocity along the body x axis, Euler-angle rates). ``transform`` maps into
        ``chained`` with ``chains = [2, 2, 1]`` (eq. 53); singular at ``|theta| = pi/2`` and
        ``|psi| = pi/2`` (``det E = 1 / (c_psi^2 c_theta)``).
    """
    return _kinematic_model("x4_auv", ("u_b", "phi_dot", "theta_dot", "psi_dot"))


# ---------------------------------------------------------------------------------------
# Dynamics
# ---------------------------------------------------------------------------------------
def auv_constants(rho=1023.0, radius=0.1):
    """Mass properties of a neutrally buoyant solid sphere (Table II, eqs. 72-73).

    Returns
    -------
    dict
        ``m0 = rho 4/3 pi r^3`` (dry mass), ``added_mass = 2/3 rho pi r^3`` (half the
        displaced mass, per axis), ``m = m0 + added_mass`` and ``inertia = 2/5 m0 r^2``.
    """
    rho, r = real_param("rho", rho), real_param("radius", radius)
    m0 = rho * 4.0 / 3.0 * math.pi * r ** 3
    added = 2.0 / 3.0 * rho * math.pi * r ** 3
    return {"m0": m0, "added_mass": added, "m": m0 + added, "inertia": 0.4 * m0 * r ** 2}


def _skew_block(Ix, Iy, Iz, rates, gyro):
    """``V_omega`` of eq. (54): skew, ``V_omega eta' = eta' x (I eta')`` for ``gyro = 0``."""
    fd, td, pd = rates[0], rates[1], rates[2]
    return ca.vertcat(ca.horzcat(0, Iz * pd + gyro, -Iy * td),
                      ca.horzcat(-Iz * pd - gyro, 0, Ix * fd),
                      ca.horzcat(Iy * td, -Ix * fd, 0))


def full_model(kind, params):
    """The full model (54) ``M q'' + V_m(q, q') q' + G(q) = B(q) tau`` of a vehicle.

    Parameters
    ----------
    kind : {"x4_flyer", "x4_auv"}
    params : dict
        Flyer: ``m, g, l, Ix, Iy, Iz, Jr, omega_r`` (``Jr omega_r`` is the rotor gyroscopic
        term of ``V_omega``). AUV: ``rho, radius`` (the mass with added mass, ``m`` of
        :func:`auv_constants`), ``l``, ``inertia``.

    Returns
    -------
    dict of casadi.Function
        ``M(q)``, ``Vm(q, qdot)``, ``G(q)``, ``B(q)``.
    """
    q, qd = ca.SX.sym("q", 6), ca.SX.sym("qdot", 6)
    R = rotation(q[3], q[4], q[5])
    Z3 = ca.SX.zeros(3, 3)
    if _vehicle(kind) == "x4_flyer":
        I = (params["Ix"], params["Iy"], params["Iz"])
        gyro = params["Jr"] * params["omega_r"]
        G = ca.vertcat(0, 0, -params["m"] * params["g"], 0, 0, 0)  # z down
        # thrust T along -z_b (up), roll/pitch forces at arm l, yaw torque
        B = ca.vertcat(ca.horzcat(-R[:, 2], ca.SX.zeros(3, 3)),
                       ca.horzcat(ca.SX.zeros(3, 1), ca.diag(ca.vertcat(params["l"], params["l"], 1))))
    else:
        I = (params["inertia"],) * 3
        gyro = 0.0
        G = ca.SX.zeros(6)  # neutral buoyancy
        # thrust along x_b; roll a reaction torque, pitch and yaw differential thrust at arm l
        B = ca.vertcat(ca.horzcat(R[:, 0], ca.SX.zeros(3, 3)),
                       ca.horzcat(ca.SX.zeros(3, 1), ca.diag(ca.vertcat(1, params["l"], params["l"]))))
    m = params["m"] if _vehicle(kind) == "x4_flyer" else auv_constants(params["rho"], params["radius"])["m"]
    M = ca.diag(ca.vertcat(m, m, m, *I))
    Vm = ca.vertcat(ca.horzcat(Z3, Z3), ca.horzcat(Z3, _skew_block(*I, qd[3:], gyro)))
    return {"M": ca.Function("M", [q], [M]), "Vm": ca.Function("Vm", [q, qd], [Vm]),
            "G": ca.Function("G", [q], [G]), "B": ca.Function("B", [q], [B])}


def degenerate_model(kind, params):
    """The degenerate model (55)-(61) derived from :func:`full_model` and ``S``.

    ``Mb = S'MS``, ``Vb = S'(M dS/dt + V_m(q, S nu) S)`` (``dS/dt`` along ``q' = S nu``),
    ``Gb = S'G``, ``Bb = S'B``.

    Returns
    -------
    dict of casadi.Function
        ``Mb(q)``, ``Vb(q, nu)``, ``Gb(q)``, ``Bb(q)`` and ``accel(q, nu, tau) -> nu'``.
    """
    full = full_model(kind, params)
    q, nu, tau = ca.SX.sym("q", 6), ca.SX.sym("nu", 4), ca.SX.sym("tau", 4)
    S = kinematic_matrix(kind, q)
    qdot = S @ nu
    Sdot = ca.reshape(ca.jacobian(ca.vec(S), q) @ qdot, 6, 4)
    M = full["M"](q)
    Mb = ca.simplify(S.T @ M @ S)
    Vb = ca.simplify(S.T @ (M @ Sdot + full["Vm"](q, qdot) @ S))
    Gb = ca.simplify(S.T @ full["G"](q))
    Bb = ca.simplify(S.T @ full["B"](q))
    accel = ca.solve(Mb, Bb @ tau - Vb @ nu - Gb)  # Mb is structurally diagonal
    return {"Mb": ca.Function("Mb", [q], [Mb]), "Vb": ca.Function("Vb", [q, nu], [Vb]),
            "Gb": ca.Function("Gb", [q], [Gb]), "Bb": ca.Function("Bb", [q], [Bb]),
            "accel": ca.Function("accel", [q, nu, tau], [accel])}


def rotor_map(b=2.9e-5, d=1.1e-6):
    """Squared rotor speeds to the flyer's ``tau = (T, f_phi, f_theta, tau_psi)`` (standard X4 map).

    ``T = b sum Omega_i^2``, ``f_phi = b (Omega_4^2 - Omega_2^2)``, ``f_theta = b (Omega_3^2 - Omega_1^2)``,
    ``tau_psi = d (Omega_2^2 + Omega_4^2 - Omega_1^2 - Omega_3^2)``; a casadi Function ``Omega2 -> tau``.
    """
    w = ca.SX.sym("Omega2", 4)
    tau = ca.vertcat(b * ca.sum1(w), b * (w[3] - w[1]), b * (w[2] - w[0]), d * (w[1] + w[3] - w[0] - w[2]))
    return ca.Function("rotor_map", [w], [tau], ["Omega2"], ["tau"])


def _dynamic_model(kind, vehicle, params, rates, inputs):
    dyn = degenerate_model(vehicle, params)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 10)
    tau = ca.SX.sym("tau", 4)
    q, nu = x[:6], x[6:]
    xdot = ca.vertcat(kinematic_matrix(vehicle, q) @ nu, dyn["accel"](q, nu, tau))
    return build_model(kind, _ANGLE + rates, inputs, params, t, x, tau, xdot)


@register("x4_flyer_dynamic")
def x4_flyer_dynamic(m=0.468, g=G0, l=0.225, Ix=4.9e-3, Iy=4.9e-3, Iz=8.8e-3, Jr=3.4e-5, omega_r=0.0,
                     b=2.9e-5, d=1.1e-6):
    """X4-flyer degenerate dynamics on ``(q, nu)`` with input ``tau`` ([Watanabe 2009] eqs. 55-61).

    Parameters
    ----------
    m, g, l, Ix, Iy, Iz, Jr : float
        Table I: mass (kg), gravity (m/s^2), arm (m), inertias (kg m^2), rotor inertia.
    omega_r : float, default 0
        Signed residual rotor speed of the gyroscopic term ``Jr omega_r`` in ``V_omega``
        (unreadable in the paper; 0 unless rotor speeds are modelled).
    b, d : float
        Thrust and drag factors of :func:`rotor_map` (Table I; the exponent of ``b`` is
        garbled, -5 is taken: ``d / b = 0.038 m`` as in the common X4 set). Not used by the
        dynamics, which take ``tau`` directly.

    Returns
    -------
    Model
        States ``(x, y, z, phi, theta, psi, w_b, phi_dot, theta_dot, psi_dot)``, inputs
        ``(T, f_phi, f_theta, tau_psi)``: thrust along ``-z_b`` (up), roll and pitch forces
        at the arm, yaw torque. Hover needs ``T = m g``.
    """
    p = {k: real_param(k, v) for k, v in dict(m=m, g=g, l=l, Ix=Ix, Iy=Iy, Iz=Iz, Jr=Jr, b=b, d=d).items()}
    p["omega_r"] = real_param("omega_r", omega_r, allow_negative=True)
    return _dynamic_model("x4_flyer_dynamic", "x4_flyer", p, ("w_b", "phi_dot", "theta_dot", "psi_dot"),
                          ("T", "f_phi", "f_theta", "tau_psi"))


@register("x4_auv_dynamic")
def x4_auv_dynamic(rho=1023.0, radius=0.1, l=0.1, inertia=1.714e-2):
    """Lateral X4-AUV degenerate dynamics on ``(q, nu)`` with input ``tau`` (eqs. 55-61, 72-73).

    Parameters
    ----------
    rho : float, default 1023
        Water density (kg/m^3, Table II).
    radius : float, default 0.1
        Radius of the (spherical) hull; the mass is not printed, so neutral buoyancy gives
        ``m0 = rho 4/3 pi r^3 = 4.2851 kg`` and the added mass ``2/3 rho pi r^3 = 2.1426 kg``
        per axis (:func:`auv_constants`); the paper's "distance 0.1 m" is taken as both the
        radius and the arm.
    l : float, default 0.1
        Arm of the pitch and yaw differential thrust (m).
    inertia : float, default 1.714e-2
        Roll, pitch and yaw inertia (kg m^2); of the OCR's "7.774", "7.714", "1.714" only
        1.714e-2 = 2/5 m0 r^2 fits the sphere. No added inertia (``J_f = 0``).

    Returns
    -------
    Model
        States ``(x, y, z, phi, theta, psi, u_b, phi_dot, theta_dot, psi_dot)``, inputs
        ``(T, tau_phi, f_theta, f_psi)``: thrust along ``x_b``, roll torque, pitch and yaw
        forces at the arm (the printed angular block of ``B`` is unreadable; the partial
        linearisation makes the closed loop independent of it). ``G = 0``.
    """
    auv_constants(rho, radius)  # validates rho and radius
    p = {"rho": float(rho), "radius": float(radius), "l": real_param("l", l), "inertia": real_param("inertia", inertia)}
    return _dynamic_model("x4_auv_dynamic", "x4_auv", p, ("u_b", "phi_dot", "theta_dot", "psi_dot"),
                          ("T", "tau_phi", "f_theta", "f_psi"))
