"""Kinematic and dynamic stabilisers of the X4-flyer and the lateral X4-AUV ([Watanabe 2009]).

All kinematic laws act on the error ``e = q - q_d`` with ``q_d = (x_d, y_d, z_d, 0, 0, 0)``
(a position translation is a symmetry of ``S(q)``), through the chained-form transform of
:mod:`ocp_chained.models.aerial` (``z = Phi(e)``, ``nu = E(e)^{-1} v``) where they are designed
on the chained form ``z1' = v1, z2' = v2, z3' = z2 v1, z4' = v3, z5' = z4 v1, z6' = v4``:

``sigma_direct``
    Approach 1 (Sec. 2.2.1, eqs. 3-11; X4-flyer only): the sigma-process ``Y1 = z``,
    ``Y2 = (y/z, x/z, phi, theta, psi)`` of the physical coordinates, ``w_b = -k z / (c_phi c_theta)``
    and ``(phi', theta', psi') = -F1 Y2``; ``F1`` places the poles of the linearisation (9)-(10)
    (only locally stabilising).
``sigma_chained``
    Approach 2 (eqs. 20-25): ``v1 = -k z1``, ``Y2 = (z2, z3/z1, z4, z5/z1, z6)``,
    ``(v2, v3, v4) = -F2 Y2``; the transformed system (22)-(23) is exactly linear, so ``F2``
    places the closed-loop poles exactly.
``manifold_two_stage``
    Invariant manifolds ``s = (z3 - z1 z2 / 2, z5 - z1 z4 / 2)`` (29), (32): the attractive law
    (35) until ``||s|| < eps`` (an event located by the simulator), then the exponential law
    (27)-(28).
``quasi_continuous``
    The quasi-continuous exponential stabiliser (42), normalised so that (43)-(48) hold:
    ``w' = -2 k w`` and ``s' = -gamma s`` exactly.
``x4_backstepping``
    Partial linearisation (62)-(65) and backstepping (66)-(69) on the degenerate dynamics:
    ``tau = Bb^{-1} (Mb a + Vb nu + Gb)`` with ``a = -C nu_e + (d nu_des / dq) S(q) nu``,
    ``nu_e = nu - nu_des(q)``, ``nu_des`` any of the kinematic laws above (``d nu_des/dq`` by
    CasADi's algorithmic differentiation).

Laws that divide by ``z1`` (``Y2``, ``1 / (z1 w)``) declare the singular surface ``z1 = 0``
(``sigma_direct``: ``z = 0``): the simulator stops there with status ``"singular"``.
"""
from __future__ import annotations

import functools
import math
import numbers

import casadi as ca
import numpy as np

from ..models import get_model
from ..models.aerial import CHAINED_ORDER, VEHICLES, check_chart, degenerate_model, kinematic_matrix
from .base import FeedbackLaw, register_law
from .hybrid import HybridLaw

__all__ = ["pair_gains", "sigma_gain", "quasi_continuous_rates", "manifolds", "chained_trajectory",
           "uses_manifolds"]

KINEMATIC = ("x4_flyer", "x4_auv")
DYNAMIC = ("x4_flyer_dynamic", "x4_auv_dynamic")
DEFAULT_POLES = (-1.0, -2.0, -3.0, -4.0, -5.0)
# the paper's settings of the dynamic examples (Sec. 4.2, 4.3): the kinematic law under the
# backstepping, its parameters and C
BACKSTEPPING_DEFAULTS = {"x4_flyer": ("sigma_chained", {"k": 1.0, "poles": list(DEFAULT_POLES)}, 20.0),
                         "x4_auv": ("quasi_continuous", {"k": 0.6, "gamma": 2.0}, 5.0)}


def _number(law, key, value, positive=True):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)) \
            or (positive and float(value) <= 0):
        kind = "a positive" if positive else "a finite"
        raise ValueError(f"law {law}: {key}: expected {kind} real number, got {value!r}")
    return float(value)


def _poles(law, poles):
    """Five real negative poles, or ValueError naming the law parameter."""
    if not isinstance(poles, (list, tuple)) or len(poles) != 5:
        raise ValueError(f"law {law}: poles: expected a list of 5 real negative numbers, got {poles!r}")
    out = []
    for p in poles:
        if isinstance(p, bool) or not isinstance(p, numbers.Real) or not math.isfinite(float(p)) or float(p) >= 0:
            raise ValueError(f"law {law}: poles: expected real negative numbers (the decoupled design "
                             f"places each pole on one real mode), got {p!r} in {list(poles)!r}")
        out.append(float(p))
    return out


def pair_gains(k, p1, p2, sign):
    """Gains ``(a, b)`` of one chain pair ``(r, c)`` with ``r' = k r + sign k c`` and the input
    ``c' = -b r - a c`` (approach 2: ``c = z2``, ``r = z3/z1``, ``sign = -1``, eq. 23; approach 1:
    ``(y/z, phi)`` with ``sign = +1`` and ``(x/z, theta)`` with ``sign = -1``, eq. 10).

    The closed loop ``[[k, sign k], [-b, -a]]`` has trace ``k - a = p1 + p2`` and determinant
    ``k (sign b - a) = p1 p2``: ``a = k - (p1 + p2)``, ``b = sign (a + p1 p2 / k)``.
    """
    a = k - (p1 + p2)
    return a, sign * (a + p1 * p2 / k)


def sigma_gain(approach, k, poles):
    """The decoupled 3x5 gain ``F1`` (approach 1) or ``F2`` (approach 2) for ``poles``.

    For ``k = 1`` and poles ``-1..-5``: ``F2 = [[4, -6, 0, 0, 0], [0, 0, 8, -20, 0], [0, 0, 0, 0, 5]]``,
    ``F1 = [[6, 0, 4, 0, 0], [0, -20, 0, 8, 0], [0, 0, 0, 0, 5]]``.
    """
    p1, p2, p3, p4, p5 = poles
    F = np.zeros((3, 5))
    if approach == 2:  # Y2 = (z2, z3/z1, z4, z5/z1, z6); A2 entries (2,1) = -k, (2,2) = k, (4,3) = -k, (4,4) = k
        F[0, 0], F[0, 1] = pair_gains(k, p1, p2, -1)
        F[1, 2], F[1, 3] = pair_gains(k, p3, p4, -1)
    else:  # Y2 = (y/z, x/z, phi, theta, psi); A1 entries (1,1) = k, (1,3) = k, (2,2) = k, (2,4) = -k
        F[0, 2], F[0, 0] = pair_gains(k, p1, p2, +1)
        F[1, 3], F[1, 1] = pair_gains(k, p3, p4, -1)
    F[2, 4] = -p5
    return F


def manifolds(zs):
    """``s = (z3 - z1 z2 / 2, z5 - z1 z4 / 2)`` (29), (32) and ``w = z1^2 + z2^2`` (39)."""
    return (ca.vertcat(zs[2] - 0.5 * zs[0] * zs[1], zs[4] - 0.5 * zs[0] * zs[3]),
            zs[0] ** 2 + zs[1] ** 2)


def quasi_continuous_rates(zs, k, gamma, normalised=True):
    """Chained inputs ``v`` of the quasi-continuous stabiliser.

    ``normalised``: (42) as reconstructed from (43)-(48), ``v1 = -k z1 - 2 gamma s1 z2 / w``,
    ``v2 = -k z2 + 2 gamma s1 z1 / w``, ``v3 = -k z4 + 2 gamma (s2 w - s1 z2 z4) / (z1 w)``,
    ``v4 = -k z6``. Otherwise the plain sum (27)+(28)+(38), for which ``s' = -gamma w s / 2``
    and ``s`` stalls at ``s0 exp(-gamma w0 / (4 k))``.
    """
    s, w = manifolds(zs)
    s1, s2 = s[0], s[1]
    z1, z2, z4, z6 = zs[0], zs[1], zs[3], zs[5]
    c = 2 * gamma / w if normalised else gamma
    return ca.vertcat(-k * z1 - c * s1 * z2, -k * z2 + c * s1 * z1,
                      -k * z4 + c * (s2 * w - s1 * z2 * z4) / z1, -k * z6)


def chained_trajectory(vehicle, q, q_d):
    """Chained coordinates along a trajectory: ``(z, s, w)`` of ``e = q - q_d`` (``q``: ``(K, 6)``),
    ``z`` ``(K, 6)`` in the paper's order, the manifolds ``s`` ``(K, 2)`` and ``w`` ``(K,)``."""
    fn = _chained_function(vehicle).map(int(np.shape(q)[0]))
    Z, Sv, W = fn((np.asarray(q) - np.asarray(q_d)).T)
    return np.array(Z).T, np.array(Sv).T, np.array(W).ravel()


@functools.lru_cache(maxsize=None)
def _chained_function(vehicle):
    """``e -> (z, s, w)`` of one vehicle (built once per vehicle: the model and its transform)."""
    e = ca.SX.sym("e", 6)
    xc = get_model(vehicle).transform.state(e)
    zs = ca.vertcat(*[xc[j] for j in CHAINED_ORDER])
    sv, w = manifolds(zs)
    return ca.Function("chained_trajectory", [e], [zs, sv, w])


def uses_manifolds(law):
    """Whether a law of this module is (or backsteps on) an invariant-manifold law."""
    name = law.params.get("kinematic", law.name)
    return name in ("manifold_two_stage", "quasi_continuous")


# ---------------------------------------------------------------------------------------
# Kinematic laws as maps e -> nu (per mode), shared by the kinematic problems and the
# backstepping law
# ---------------------------------------------------------------------------------------
class _Kinematic:
    """A kinematic law of one vehicle: per-mode ``nu(e)`` (SX), guards, singular surface."""

    def __init__(self, vehicle, name, params):
        self.vehicle, self.name = vehicle, name
        tr = get_model(vehicle).transform
        self.e = ca.SX.sym("e", 6)
        xc = tr.state(self.e)
        zs = ca.vertcat(*[xc[j] for j in CHAINED_ORDER])  # the paper's order z1..z6
        s, w = manifolds(zs)

        def from_v(v):
            return tr.input_inv(self.e, v)

        self.guards, self.order, self.singular = {}, None, zs[0]
        if name == "sigma_direct":
            if vehicle != "x4_flyer":
                raise ValueError("law sigma_direct: approach 1 ([Watanabe 2009] eqs. 3-11) is the "
                                 "X4-flyer's; use sigma_chained for the X4-AUV")
            k = _number(name, "k", params["k"])
            F1 = sigma_gain(1, k, _poles(name, params["poles"]))
            e = self.e
            Y2 = ca.vertcat(e[1] / e[2], e[0] / e[2], e[3], e[4], e[5])  # (4)-(5): exchange x and z
            w_b = -k * e[2] / (ca.cos(e[3]) * ca.cos(e[4]))                # (3), (8)
            self.modes = {None: ca.vertcat(w_b, -ca.DM(F1) @ Y2)}
            self.singular = e[2]
            self.params = {"k": k, "poles": list(params["poles"]), "F1": F1.tolist()}
        elif name == "sigma_chained":
            k = _number(name, "k", params["k"])
            F2 = sigma_gain(2, k, _poles(name, params["poles"]))
            Y2 = ca.vertcat(zs[1], zs[2] / zs[0], zs[3], zs[4] / zs[0], zs[5])   # (20)
            self.modes = {None: from_v(ca.vertcat(-k * zs[0], -ca.DM(F2) @ Y2))}  # (21), (24)
            self.params = {"k": k, "poles": list(params["poles"]), "F2": F2.tolist()}
        elif name == "quasi_continuous":
            k, gamma = _number(name, "k", params["k"]), _number(name, "gamma", params["gamma"])
            normalised = params["normalised"]
            if not isinstance(normalised, bool):
                raise ValueError(f"law {name}: normalised: expected true or false, got {normalised!r}")
            self.modes = {None: from_v(quasi_continuous_rates(zs, k, gamma, normalised))}
            self.params = {"k": k, "gamma": gamma, "normalised": normalised}
        elif name == "manifold_two_stage":
            k, gamma = _number(name, "k", params["k"]), _number(name, "gamma", params["gamma"])
            eps = _number(name, "eps", params["eps"])
            z1, z2, z4, z6 = zs[0], zs[1], zs[3], zs[5]
            attract = ca.vertcat(-gamma * (s[0] * z2 + s[1] * z4), gamma * s[0] * z1,
                                 gamma * s[1] * z1, -k * z6)                          # (35)
            self.modes = {"attract": from_v(attract),
                          "exponential": from_v(ca.vertcat(-k * z1, -k * z2, -k * z4, -k * z6))}  # (27)-(28)
            self.guards = {"attract": ca.norm_2(s) - eps}
            self.order = ("attract", "exponential")
            self.singular = None
            self.params = {"k": k, "gamma": gamma, "eps": eps}
        else:
            raise ValueError(f"law x4_backstepping: kinematic: expected one of {list(_KINEMATIC_DEFAULTS)}, "
                             f"got {name!r}")


_KINEMATIC_DEFAULTS = {
    "sigma_direct": {"k": 1.0, "poles": list(DEFAULT_POLES)},
    "sigma_chained": {"k": 1.0, "poles": list(DEFAULT_POLES)},
    "manifold_two_stage": {"k": 0.6, "gamma": 2.0, "eps": 1e-3},
    "quasi_continuous": {"k": 0.6, "gamma": 2.0, "normalised": True},
}


def _target(problem, law, q_d):
    """``q_d`` (6 numbers, zero angles): given, or the problem's constant ``cost.x_ref``, or 0."""
    if q_d is None:
        ref = problem.state_target([problem.t0, 0.5 * (problem.t0 + problem.tf), problem.tf])[:, :6]
        if np.ptp(ref, axis=0).max() > 0:
            raise ValueError(f"law {law}: q_d: the problem's cost.x_ref depends on t; give a constant q_d")
        q_d = ref[0].tolist()
    if not isinstance(q_d, (list, tuple, np.ndarray)) or len(q_d) != 6:
        raise ValueError(f"law {law}: q_d: expected 6 numbers (x, y, z, phi, theta, psi), got {q_d!r}")
    q_d = np.array([_number(law, "q_d", v, positive=False) for v in q_d])
    if np.any(q_d[3:] != 0):
        raise ValueError(f"law {law}: q_d: the target attitude must be 0 (only a position "
                         f"translation is a symmetry of S(q)), got {q_d[3:].tolist()}")
    return q_d


def _pack(name, title, problem, kin, rhs_of_mode, params, x, q_part):
    """A FeedbackLaw (or HybridLaw for a two-stage kinematic law) from per-mode expressions of ``x``."""
    t = ca.SX.sym("t")
    xh = ca.SX.sym("xhat", 0)
    xd = ca.SX.sym("xd", problem.nxd)
    e = q_part
    fns = {mode: ca.Function(f"{name}_{mode or 'law'}", [t, x, xh, xd], [rhs_of_mode(mode)],
                             ["t", "x", "xhat", "xd"], ["u"]) for mode in kin.modes}
    singular = None if kin.singular is None else ca.Function(
        "singular", [t, x], [ca.substitute(kin.singular, kin.e, e)], ["t", "x"], ["g"])
    if kin.order is None:
        return FeedbackLaw(name=name, title=title, fn=fns[None], params=params, singular=singular)
    guards = {m: ca.Function(f"guard_{m}", [t, x], [ca.substitute(g, kin.e, e)], ["t", "x"], ["g"])
              for m, g in kin.guards.items()}
    first, second = kin.order

    def schedule(t0, x0):
        if float(guards[first](t0, x0)) <= 0:  # already on the manifold's neighbourhood
            return [(second, t0)]
        return [(first, t0), (second, None)]

    return HybridLaw(name=name, title=title, fn=fns[second], params=params, modes=fns,
                     schedule=schedule, guards=guards, singular=singular)


def _kinematic_law(name, title, problem, q_d, params):
    kind = problem.model.kind
    if kind not in KINEMATIC:
        raise ValueError(f"law {name}: for the kinematic X4 models {list(KINEMATIC)}, not {kind!r}")
    q_d = _target(problem, name, q_d)
    check_chart(kind, problem.x0 - q_d, "boundary.x0")
    kin = _Kinematic(kind, name, params)
    x = ca.SX.sym("x", 6)
    e = x - ca.DM(q_d)
    law = _pack(name, title, problem, kin, lambda mode: ca.substitute(kin.modes[mode], kin.e, e),
                {**kin.params, "q_d": q_d.tolist()}, x, e)
    _check_start(law, problem)
    return law


def _check_start(law, problem):
    """The initial state must lie off the law's singular surface (bad input otherwise)."""
    if law.singular is not None and float(law.singular(problem.t0, problem.x0)) == 0.0:
        raise ValueError(f"boundary.x0: lies on the singular surface z1 = 0 of law {law.name}")


def _applies(kinds):
    return lambda problem: problem.model.kind in kinds and not problem.is_tracking


@register_law("sigma_direct", "X4-flyer: sigma-process without canonical form, approach 1 ([Watanabe 2009] eqs. 3-11)",
              applies=_applies(("x4_flyer",)))
def sigma_direct(problem, k=1.0, poles=DEFAULT_POLES, q_d=None):
    """Approach 1 (eqs. 3-11): ``w_b = -k z / (c_phi c_theta)``, ``(phi', theta', psi') = -F1 Y2``.

    Parameters
    ----------
    problem : Problem
        An ``x4_flyer`` regulation problem.
    k : float, default 1
        Rate of ``z = z0 exp(-k t)`` (8).
    poles : list of 5 real negative numbers, default -1..-5
        Poles of the linearisation (9)-(10) placed by the decoupled ``F1``.
    q_d : list of 6 numbers, optional
        Target (zero angles); default the problem's ``cost.x_ref`` or 0.
    """
    return _kinematic_law("sigma_direct", "sigma-process, approach 1 (F1)", problem, q_d,
                          {"k": k, "poles": poles})


@register_law("sigma_chained", "X4: sigma-process on the chained form, exactly linear, approach 2 ([Watanabe 2009] eqs. 20-25)",
              applies=_applies(KINEMATIC))
def sigma_chained(problem, k=1.0, poles=DEFAULT_POLES, q_d=None):
    """Approach 2 (eqs. 20-25): ``v1 = -k z1``, ``(v2, v3, v4) = -F2 (z2, z3/z1, z4, z5/z1, z6)``.

    Parameters
    ----------
    problem : Problem
        An ``x4_flyer`` or ``x4_auv`` regulation problem.
    k : float, default 1
    poles : list of 5 real negative numbers, default -1..-5
        Closed-loop poles of the exactly linear system (22)-(23): pairs for the two chains,
        the last for ``z6`` (:func:`sigma_gain`).
    q_d : list of 6 numbers, optional
    """
    return _kinematic_law("sigma_chained", "sigma-process on the chained form, approach 2 (F2)", problem, q_d,
                          {"k": k, "poles": poles})


@register_law("manifold_two_stage", "X4: invariant manifolds, attractive law then exponential law ([Watanabe 2009] eqs. 27-37)",
              applies=_applies(KINEMATIC))
def manifold_two_stage(problem, k=0.6, gamma=2.0, eps=1e-3, q_d=None):
    """Two-stage manifold law: (35) until ``||s|| < eps`` (located switch), then (27)-(28).

    Parameters
    ----------
    problem : Problem
    k : float, default 0.6
        Rate of the exponential law (27)-(28) (and of ``z6`` in stage 1).
    gamma : float, default 2
        Gain of the attractive law (35).
    eps : float, default 1e-3
        Switching threshold on ``||s||``; the residual ``s(T)`` is frozen afterwards.
    q_d : list of 6 numbers, optional
    """
    return _kinematic_law("manifold_two_stage", "invariant manifolds, two stages", problem, q_d,
                          {"k": k, "gamma": gamma, "eps": eps})


@register_law("quasi_continuous", "X4: quasi-continuous exponential stabiliser ([Watanabe 2009] eqs. 38-50)",
              applies=_applies(KINEMATIC))
def quasi_continuous(problem, k=0.6, gamma=2.0, normalised=True, q_d=None):
    """The quasi-continuous stabiliser (42) (:func:`quasi_continuous_rates`).

    Parameters
    ----------
    problem : Problem
    k : float, default 0.6
    gamma : float, default 2
        ``1 / (z1 w)`` decays only for ``gamma > 3 k`` (49)-(50).
    normalised : bool, default True
        The law (42) with ``w' = -2 k w``, ``s' = -gamma s``; ``False``: the plain sum
        (27)+(28)+(38), whose ``s`` stalls (kept to show it).
    q_d : list of 6 numbers, optional
    """
    title = "quasi-continuous (42)" if normalised is True else "quasi-continuous, un-normalised sum"
    return _kinematic_law("quasi_continuous", title, problem, q_d,
                          {"k": k, "gamma": gamma, "normalised": normalised})


@register_law("x4_backstepping", "X4 dynamics: partial linearisation and backstepping on a kinematic law ([Watanabe 2009] eqs. 62-69)",
              applies=_applies(DYNAMIC))
def x4_backstepping(problem, kinematic=None, kinematic_params=None, C=None, q_d=None):
    """Backstepping (66)-(69) on the partially linearised degenerate model (62)-(65).

    Parameters
    ----------
    problem : Problem
        An ``x4_flyer_dynamic`` or ``x4_auv_dynamic`` regulation problem (state ``(q, nu)``).
    kinematic : str, optional
        The kinematic law ``nu_des(q)``: ``sigma_direct`` (flyer), ``sigma_chained``,
        ``manifold_two_stage``, ``quasi_continuous``. Default the paper's: ``sigma_chained``
        (flyer, Sec. 4.2), ``quasi_continuous`` (AUV, Sec. 4.3).
    kinematic_params : dict, optional
        Its parameters (default the paper's: flyer ``k = 1``, poles -1..-5; AUV ``k = 0.6``,
        ``gamma = 2``; otherwise the kinematic law's own defaults).
    C : float or list of 4, optional
        ``C = diag(C)`` (positive): ``nu_e' = -C nu_e`` (69). Default 20 (flyer), 5 (AUV).
    q_d : list of 6 numbers, optional
        Target (zero angles); default the problem's ``cost.x_ref`` (first six) or 0.
    """
    name = "x4_backstepping"
    kind = problem.model.kind
    if kind not in DYNAMIC:
        raise ValueError(f"law {name}: for the dynamic X4 models {list(DYNAMIC)}, not {kind!r}")
    vehicle = VEHICLES[kind][0]
    d_kin, d_par, d_C = BACKSTEPPING_DEFAULTS[vehicle]
    if kinematic is None:
        kinematic = d_kin
    if kinematic not in _KINEMATIC_DEFAULTS:
        raise ValueError(f"law {name}: kinematic: expected one of {list(_KINEMATIC_DEFAULTS)}, got {kinematic!r}")
    base = dict(d_par) if kinematic == d_kin else dict(_KINEMATIC_DEFAULTS[kinematic])
    base = {**_KINEMATIC_DEFAULTS[kinematic], **base}
    if kinematic_params is not None:
        if not isinstance(kinematic_params, dict) or set(kinematic_params) - set(base):
            raise ValueError(f"law {name}: kinematic_params: expected a dict with keys from {sorted(base)}, "
                             f"got {kinematic_params!r}")
        base.update(kinematic_params)
    C = d_C if C is None else C
    Cv = [C] * 4 if not isinstance(C, (list, tuple)) else list(C)
    if len(Cv) != 4:
        raise ValueError(f"law {name}: C: expected a positive number or 4 positive numbers, got {C!r}")
    Cv = np.array([_number(name, "C", c) for c in Cv])
    q_d = _target(problem, name, q_d)
    check_chart(kind, problem.x0[:6] - q_d, "boundary.x0")
    kin = _Kinematic(vehicle, kinematic, base)
    dyn = degenerate_model(vehicle, problem.model.params)
    x = ca.SX.sym("x", 10)
    q, nu = x[:6], x[6:]
    e = q - ca.DM(q_d)
    S = kinematic_matrix(vehicle, q)
    Mb, Vb, Gb, Bb = dyn["Mb"](q), dyn["Vb"](q, nu), dyn["Gb"](q), dyn["Bb"](q)

    def tau(mode):
        nu_des = ca.substitute(kin.modes[mode], kin.e, e)
        a = -ca.DM(Cv) * (nu - nu_des) + ca.jacobian(nu_des, q) @ (S @ nu)   # (68)
        return ca.solve(Bb, Mb @ a + Vb @ nu + Gb)                            # (62)

    title = f"backstepping on {kinematic} (C = {', '.join(f'{c:g}' for c in Cv)})"
    law = _pack(name, title, problem, kin, tau,
                {"kinematic": kinematic, "kinematic_params": kin.params, "C": Cv.tolist(), "q_d": q_d.tolist()},
                x, e)
    _check_start(law, problem)
    return law


@register_law("x4_backstepping_direct", "X4-flyer dynamics: backstepping on the approach-1 sigma-process law "
              "([Watanabe 2009] eqs. 3-11, 62-69)", applies=_applies(("x4_flyer_dynamic",)))
def x4_backstepping_direct(problem, kinematic_params=None, C=None, q_d=None):
    """:func:`x4_backstepping` with ``kinematic = "sigma_direct"`` (the flyer's approach 1)."""
    return _variant("x4_backstepping_direct", problem, "sigma_direct", kinematic_params, C, q_d)


@register_law("x4_backstepping_two_stage", "X4 dynamics: backstepping on the two-stage manifold law "
              "([Watanabe 2009] eqs. 27-37, 62-69)", applies=_applies(DYNAMIC))
def x4_backstepping_two_stage(problem, kinematic_params=None, C=None, q_d=None):
    """:func:`x4_backstepping` with ``kinematic = "manifold_two_stage"`` (a hybrid law: the
    switch of ``nu_des`` at ``||s|| < eps`` is located by the simulator)."""
    return _variant("x4_backstepping_two_stage", problem, "manifold_two_stage", kinematic_params, C, q_d)


def _variant(name, problem, kinematic, kinematic_params, C, q_d):
    from dataclasses import replace
    law = x4_backstepping(problem, kinematic=kinematic, kinematic_params=kinematic_params, C=C, q_d=q_d)
    return replace(law, name=name)
