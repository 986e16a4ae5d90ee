"""Time folding / unfolding of the nominal subsystem ([NearOpt] Sec. II-F, Examples 1-4).

A time change ``t = t(tau)`` maps the nominal subsystem
(eq. 11) ``dz/dt = u1d(t) A* z + B2 v2`` into (eq. 18)
``dz/dtau = u1d'(tau) A* z + B2 v2'`` with ``u1d'(tau) = (dt/dtau) u1d(t(tau))`` and
``v2' = (dt/dtau) v2`` (chain rule; :func:`fold_time`).

A pure time change leaves ``beta`` unchanged (``int u1d' dtau = int u1d dt``), so it cannot
restore a uniform Gramian bound when ``int u1d dt`` over the images of fixed-length
``tau``-windows tends to zero. The UCC reports of
:func:`~ocp_chained.gramians.ucc_report` on :meth:`Folding.nominal` show this for
Examples 1 and 4 (the paper claims the opposite); Example 3's state map does give a
time-invariant, controllable system.

* Example 1: ``u1d = cos(omega t)/kappa(t)``, ``tau = int_0^t ds/kappa``, ``kappa = t + 1`` or
  ``sqrt(t + 1)``: ``u1d'(tau) = cos(omega t(tau))``.
* Example 2: piecewise ``u1d``, the folding map of the paper (time maps only are reliable;
  the OCR'd (eq. 19) lacks the chain-rule factor on its second kind of interval).
* Example 3: ``u1d = e^{-t}``, the state map ``w = diag(e^{(n-2)t}, ..., e^t, 1) z``
  (the paper's ``diag(e^t, 1)`` for n = 3) gives an LTI system.
* Example 4: regulation with the dynamic ``u1`` (eq. 20), its closed-form solution, and
  the folding ``tau = 2 sqrt(t - t0 + 1) - 2`` of (eq. 22).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import numpy as np

from .ltv import ChainedNominal, TimeMatrix
from .models.chained import subsystems

__all__ = ["fold_time", "Folding", "example1", "example2", "example3", "example4",
           "StateUnfolding", "DynamicRegulation"]


def fold_time(u1d, t_of_tau, name="u1d_folded"):
    """``u1d'(tau) = (dt/dtau) u1d(t(tau))`` of (eq. 18), by CasADi differentiation of ``t(tau)``.

    Parameters
    ----------
    u1d : casadi.Function
        ``t -> u1d``.
    t_of_tau : casadi.Function
        ``tau -> t``, increasing.
    name : str

    Returns
    -------
    casadi.Function
        ``tau -> u1d'``.
    """
    tau = ca.SX.sym("tau")
    t = t_of_tau(tau)
    return ca.Function(name, [tau], [ca.jacobian(t, tau) * u1d(t)], ["tau"], [name])


def _vectorised(fn):
    """A CasADi scalar Function of one argument as a vectorised numpy callable."""
    tm = TimeMatrix(fn, fn.name())
    return lambda s: tm.many(np.ravel(s))[:, 0, 0].reshape(np.shape(s))


@dataclass(frozen=True)
class Folding:
    """A time folding/unfolding of a nominal input ``u1d``.

    Attributes
    ----------
    name : str
    u1d : casadi.Function
        The original input, ``t -> u1d(t)``.
    folded : casadi.Function
        ``tau -> u1d'(tau)`` (eq. 18).
    t_of_tau, tau_of_t : casadi.Function
        The time maps.
    antiderivative : callable or None
        Exact ``U(t) = int_{t_ref}^t u1d`` on numpy arrays, where known.
    """

    name: str
    u1d: ca.Function
    folded: ca.Function
    t_of_tau: ca.Function
    tau_of_t: ca.Function
    antiderivative: Callable | None = None

    def nominal(self, n, span, domain="tau", **options):
        """The nominal subsystem (eq. 11 or eq. 18) driven by this input.

        Parameters
        ----------
        n : int
            Chained-form dimension.
        span : (float, float)
            Interval in the chosen domain.
        domain : {"tau", "t"}
            ``"tau"``: the folded system (eq. 18) with ``u1d'``; ``"t"``: the original.
        **options
            Passed to :class:`~ocp_chained.ltv.ChainedNominal` (``panel``, ``nodes``)
            when no exact antiderivative is known.

        Returns
        -------
        ChainedNominal
            With the exact ``beta`` when ``antiderivative`` is known: ``U(t)`` in the
            original domain, ``U(t(tau))`` in the folded one (a time change leaves
            ``beta`` unchanged).
        """
        if domain not in ("tau", "t"):
            raise ValueError(f"domain: expected 'tau' or 't', got {domain!r}")
        U = self.antiderivative
        if domain == "t":
            return ChainedNominal(self.u1d, n, span, antiderivative=U, **options)
        if U is not None:
            t_of = _vectorised(self.t_of_tau)
            U = (lambda s, U=U: U(t_of(s)))
        return ChainedNominal(self.folded, n, span, antiderivative=U, **options)


def _positive(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 \
            or not math.isfinite(value):
        raise ValueError(f"{name}: expected a positive finite number, got {value!r}")
    return float(value)


def example1(omega=1.0, kappa="t+1"):
    """Example 1: ``u1d(t) = cos(omega t)/kappa(t)``, unfolded by ``tau = int_0^t ds/kappa(s)``.

    Parameters
    ----------
    omega : float, default 1.0
    kappa : {"t+1", "sqrt(t+1)"}
        ``t + 1`` gives ``tau = ln(1 + t)``; ``sqrt(t + 1)`` gives ``tau = 2 (sqrt(1 + t) - 1)``.
        ``1/kappa`` is not integrable, so the map is onto ``[0, inf)`` (the OCR's
        "1/kappa in L1" must read "not in L1").

    Returns
    -------
    Folding
        ``u1d'(tau) = cos(omega t(tau))``; ``v2 = v2'/kappa(t)``. ``antiderivative`` is
        ``int_0^t u1d`` through the sine/cosine integrals (``kappa = t + 1``) or the
        Fresnel integrals (``kappa = sqrt(t + 1)``).
    """
    w = _positive(omega, "omega")
    t, tau = ca.SX.sym("t"), ca.SX.sym("tau")
    if kappa == "t+1":
        k, tau_t, t_tau = t + 1, ca.log(1 + t), ca.exp(tau) - 1

        def U(s):
            from scipy.special import sici  # the sine/cosine integrals: loaded when used
            si1, ci1 = sici(w * (1 + np.asarray(s)))
            si0, ci0 = sici(w)
            # cos(w (r-1)) = cos(w r) cos w + sin(w r) sin w,  r = 1 + s
            return math.cos(w) * (ci1 - ci0) + math.sin(w) * (si1 - si0)
    elif kappa == "sqrt(t+1)":
        k, tau_t, t_tau = ca.sqrt(t + 1), 2 * (ca.sqrt(1 + t) - 1), (1 + tau / 2) ** 2 - 1

        def U(s):
            # int cos(w r)/sqrt(r) dr = sqrt(2 pi / w) C(sqrt(2 w r / pi)), likewise sin and S
            from scipy.special import fresnel  # loaded when used
            S1, C1 = fresnel(np.sqrt(2 * w * (1 + np.asarray(s)) / math.pi))
            S0, C0 = fresnel(math.sqrt(2 * w / math.pi))
            return math.sqrt(2 * math.pi / w) * (math.cos(w) * (C1 - C0) + math.sin(w) * (S1 - S0))
    else:
        raise ValueError(f"kappa: expected 't+1' or 'sqrt(t+1)', got {kappa!r}")
    u1d = ca.Function("u1d", [t], [ca.cos(w * t) / k], ["t"], ["u1d"])
    t_of_tau = ca.Function("t_of_tau", [tau], [t_tau], ["tau"], ["t"])
    tau_of_t = ca.Function("tau_of_t", [t], [tau_t], ["t"], ["tau"])
    return Folding(f"example 1, kappa = {kappa}", u1d, fold_time(u1d, t_of_tau), t_of_tau,
                   tau_of_t, U)


def example2(omega0=1.0, omega1=1.0, omega2=1.0):
    """Example 2: a piecewise ``u1d`` and the paper's time-folding map.

    ``u1d(t) = omega0 (1+t)^{-3} cos(omega1 t)`` on ``[2^{2k} - 1, 2^{2k+1} - 1)`` and
    ``cos(omega2 t)`` on ``[2^{2k+1} - 1, 2^{2k+2} - 1)`` (the amplitude is our best
    reading of garbled OCR). The map is ``tau = ln(1 + t)`` on the first kind and
    ``tau = (2k+1) ln 2 + ln 2 (t - 2^{2k+1} + 1)/2^{2k+1}`` on the second; it sends the
    intervals onto ``[2k ln2, (2k+1) ln2)`` and ``[(2k+1) ln2, (2k+2) ln2)``.

    Returns
    -------
    Folding
        ``folded`` follows the chain rule, so on the second kind it carries the factor
        ``dt/dtau = 2^{2k+1}/ln 2``, which (eq. 19) as printed lacks (the paper is inconsistent here;
        only the time maps are reliable).
    """
    w0, w1, w2 = (_positive(v, f"omega{i}") for i, v in enumerate((omega0, omega1, omega2)))
    ln2 = math.log(2.0)
    t, tau = ca.SX.sym("t"), ca.SX.sym("tau")
    j = ca.floor(ca.log(1 + t) / ln2)           # t in [2^j - 1, 2^{j+1} - 1)
    first = ca.fmod(j, 2) == 0
    u1d = ca.if_else(first, w0 * (1 + t) ** -3 * ca.cos(w1 * t), ca.cos(w2 * t))
    tau_t = ca.if_else(first, ca.log(1 + t), j * ln2 + ln2 * (t - 2 ** j + 1) / 2 ** j)
    i = ca.floor(tau / ln2)                     # tau in [i ln2, (i+1) ln2)
    t_tau = ca.if_else(ca.fmod(i, 2) == 0, ca.exp(tau) - 1, 2 ** i * (tau / ln2 - i) + 2 ** i - 1)
    u1d = ca.Function("u1d", [t], [u1d], ["t"], ["u1d"])
    t_of_tau = ca.Function("t_of_tau", [tau], [t_tau], ["tau"], ["t"])
    tau_of_t = ca.Function("tau_of_t", [t], [tau_t], ["t"], ["tau"])
    return Folding("example 2", u1d, fold_time(u1d, t_of_tau), t_of_tau, tau_of_t)


@dataclass(frozen=True)
class StateUnfolding:
    """Example 3: a time-dependent state map ``w = T(t) z`` of the nominal subsystem.

    Attributes
    ----------
    n : int
    folding : Folding
        The original input ``u1d = e^{-t}`` (identity time map) with its exact antiderivative.
    state_map : casadi.Function
        ``t -> T(t) = diag(e^{(n-2)t}, ..., e^t, 1)``.
    A_w, B_w : casadi.Function
        ``t -> (T' + T A2(t)) T^{-1}`` and ``t -> T B2``: the transformed system
        ``w' = A_w w + B_w nu`` with ``nu = v2``.
    """

    n: int
    folding: Folding
    state_map: ca.Function
    A_w: ca.Function
    B_w: ca.Function


def example3(n=3):
    """Example 3: ``u1d(t) = e^{-t}`` (``|u1d|`` integrable) and ``w = T(t) z``.

    With ``T(t) = diag(e^{(n-2)t}, ..., e^t, 1)`` (for n = 3 the paper's ``diag(e^t, 1)``),
    ``w_k' = (n-1-k) w_k + w_{k+1}`` and ``w_{n-1}' = nu``: for n = 3,
    ``dw1/dt = w1 + w2``, ``dw2/dt = nu``. The matrices are computed from the definition
    ``A_w = (T' + T A2) T^{-1}``, ``B_w = T B2`` (CasADi differentiation), not assumed.

    Parameters
    ----------
    n : int, default 3

    Returns
    -------
    StateUnfolding
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 3:
        raise ValueError(f"n: expected an integer >= 3, got {n!r}")
    blocks = subsystems(n)
    L = n - 1
    t, tau = ca.SX.sym("t"), ca.SX.sym("tau")
    u1d = ca.Function("u1d", [t], [ca.exp(-t)], ["t"], ["u1d"])
    ident = ca.Function("t_of_tau", [tau], [tau], ["tau"], ["t"])
    folding = Folding("example 3", u1d, fold_time(u1d, ident), ident,
                      ca.Function("tau_of_t", [t], [t], ["t"], ["tau"]),
                      lambda s: 1.0 - np.exp(-np.asarray(s)))
    T = ca.diag(ca.vertcat(*[ca.exp((L - 1 - k) * t) for k in range(L)]))
    Tinv = ca.diag(ca.vertcat(*[ca.exp(-(L - 1 - k) * t) for k in range(L)]))
    Tdot = ca.reshape(ca.jacobian(ca.vec(T), t), L, L)
    A2 = u1d(t) * blocks["Astar"]
    A_w = ca.simplify(ca.mtimes(Tdot + ca.mtimes(T, A2), Tinv))
    B_w = ca.mtimes(T, blocks["B2"])
    return StateUnfolding(n, folding, ca.Function("T", [t], [T], ["t"], ["T"]),
                          ca.Function("A_w", [t], [A_w], ["t"], ["A_w"]),
                          ca.Function("B_w", [t], [B_w], ["t"], ["B_w"]))


@dataclass(frozen=True)
class DynamicRegulation:
    """Example 4: regulation (``u_d = 0``) with the dynamic feedback (eq. 20).

    Attributes
    ----------
    omega, x1_0, u1_0, t0 : float
        ``u1(t0) = u1_0`` is the paper's ``c_u ||x(t0)||``.
    rhs : casadi.Function
        ``(t, x1, u1) -> u1'`` of (eq. 20):
        ``u1' = -u1/(t - t0 + 1) - [omega^2 - 1/(4 (t - t0 + 1)^2)] x1``.
    x1, u1 : casadi.Function
        The closed-form closed-loop solution (``x1' = u1``), ``t -> x1``, ``t -> u1``.
    folding : Folding
        ``u1'(tau) = sqrt(t - t0 + 1) u1(t)``, ``tau = 2 sqrt(t - t0 + 1) - 2`` (eq. 22),
        with the exact antiderivative ``x1(t) - x1(t0)``.
    """

    omega: float
    x1_0: float
    u1_0: float
    t0: float
    rhs: ca.Function
    x1: ca.Function
    u1: ca.Function
    folding: Folding


def example4(omega=1.0, x1_0=1.0, u1_0=0.0, t0=0.0):
    """Example 4: the dynamic ``u1`` of (eq. 20) and the folding of (eq. 22).

    With ``s = t - t0 + 1`` and ``c = (u1(t0) + x1(t0)/2)/omega``:
    ``x1 = s^{-1/2} [x1(t0) cos(omega (t - t0)) + c sin(omega (t - t0))]`` and ``u1 = x1'``
    (derived here; the bracket in (eq. 20) carries a minus sign).

    Parameters
    ----------
    omega : float, default 1.0
    x1_0, u1_0 : float
        ``x1(t0)``, ``u1(t0)``.
    t0 : float, default 0.0

    Returns
    -------
    DynamicRegulation
    """
    w = _positive(omega, "omega")
    x10, u10, t0 = float(x1_0), float(u1_0), float(t0)
    t, tau, x1s, u1s = ca.SX.sym("t"), ca.SX.sym("tau"), ca.SX.sym("x1"), ca.SX.sym("u1")
    s = t - t0 + 1
    rhs = -u1s / s - (w ** 2 - 1 / (4 * s ** 2)) * x1s
    c = (u10 + 0.5 * x10) / w
    ph = w * (t - t0)
    x1 = s ** -0.5 * (x10 * ca.cos(ph) + c * ca.sin(ph))
    u1 = -0.5 * s ** -1.5 * (x10 * ca.cos(ph) + c * ca.sin(ph)) \
        + w * s ** -0.5 * (-x10 * ca.sin(ph) + c * ca.cos(ph))
    x1f = ca.Function("x1", [t], [x1], ["t"], ["x1"])
    u1f = ca.Function("u1", [t], [u1], ["t"], ["u1"])
    t_of_tau = ca.Function("t_of_tau", [tau], [t0 + (tau / 2 + 1) ** 2 - 1], ["tau"], ["t"])
    tau_of_t = ca.Function("tau_of_t", [t], [2 * ca.sqrt(s) - 2], ["t"], ["tau"])
    x1v = _vectorised(x1f)
    folding = Folding("example 4", u1f, fold_time(u1f, t_of_tau), t_of_tau, tau_of_t,
                      lambda q: x1v(q) - x10)
    return DynamicRegulation(w, x10, u10, t0,
                             ca.Function("u1dot", [t, x1s, u1s], [rhs], ["t", "x1", "u1"], ["u1dot"]),
                             x1f, u1f, folding)
