"""Sub-optimal and near-optimal tracking laws of (n,2) chained systems ([NearOpt]).

State feedback (Theorem 1, Theorem 2)::

    v_sfso = -R^{-1} B' P(t) x_e                                             (39)
    v_sfno = v_sfso + [0; -(P2 B2)^+ Y_s]                                    (49), (52)
    Y_s    = -r1^{-1} p1 x1e [(A*)' P2 z + P2 G2(z)] + P2 F2 x1e              (53)

Output feedback (Theorem 3), with the LTV observer (58)-(60) and ``x̂_e = (x1e, ẑ)``::

    v_ofso = -R^{-1} B' P(t) x̂_e                                             (70)
    v_ofno = v_ofso + [0; -(P2 B2)^+ Y_o]                                    (69), (71)
    Y_o    = -r1^{-1} p1 x1e [(A*)' P2 ẑ + P2 G2(ẑ)] + q2 C2'(z1 - ẑ1)
             + P2 L(t)(z1 - ẑ1) + P2 F2 x1e                                   (72)

``P = diag(p1, P2(t))`` is the Riccati solution of the nominal LTV system (eqs. 26-28),
from :func:`ocp_chained.riccati.solve_riccati`, sampled once on a fine grid and turned into
a CasADi B-spline so that each law is one CasADi Function of ``(t, x, xhat, xd)``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..ltv import split_applies
from ..models.chained import subsystems
from ..observers.ltv import ltv_observer
from ..riccati import problem_riccati
from .base import FeedbackLaw, register_law

GRID_STEP = 0.01  # spacing of the P2 samples behind the B-spline (error ~ h^4)

MAX_SPLINE_VALUES = 2_000_000
"""The most numbers the P2 spline may hold (16 MB as doubles, about 50 MB as exported C):
checked before the Riccati equation is solved."""


def _check_problem(problem, law):
    if not split_applies(problem):
        raise ValueError(f"law {law}: needs a tracking problem of the (n,2) chained form with the "
                         f"group error ([NearOpt]); {problem.name!r} is not one")


def riccati_spline(problem, riccati=None, step=GRID_STEP):
    """``(p1, P2)``: the scalar ``p1 = sqrt(q1 r1)`` and a CasADi Function ``t -> P2(t)``.

    ``P2`` is a cubic B-spline through samples of the Riccati solution on
    ``[t0, tf]`` (a little beyond, so the integrator may step past ``tf``).
    """
    n = problem.nx
    span = problem.tf - problem.t0
    K = int(np.ceil(1.02 * span / step)) + 1
    if K * (n - 1) ** 2 > MAX_SPLINE_VALUES:
        raise ValueError(f"horizon.tf: the near-optimal laws' Riccati spline would hold {K} samples of a "
                         f"{n - 1}x{n - 1} matrix ({K * (n - 1) ** 2 * 8 / 1e6:.0f} MB), more than "
                         f"{MAX_SPLINE_VALUES} numbers ({MAX_SPLINE_VALUES * 8 / 1e6:.0f} MB); shorten the horizon")
    if riccati is None:  # the problem's one Riccati solution
        riccati = problem_riccati(problem)
    grid = problem.t0 + np.linspace(0.0, 1.02 * span, K)
    P = np.asarray(riccati.P(grid)).reshape(K, n, n)
    P2 = P[:, 1:, 1:]
    # casadi interpolant: values ordered by grid point, each matrix flattened column-major
    values = np.concatenate([m.ravel(order="F") for m in P2])
    spline = ca.interpolant("P2", "bspline", [grid], values)
    t = ca.SX.sym("t")
    return float(P[0, 0, 0]), ca.Function("P2", [t], [ca.reshape(spline(t), n - 1, n - 1)])


def _pieces(problem, riccati, workspace):
    n = problem.nx
    sub = subsystems(n)
    p1, P2f = _shared(workspace, ("P2 spline",), lambda: riccati_spline(problem, riccati))  # (one Riccati a workspace)
    q2, r1, r2 = problem.Q[1, 1], problem.R[0, 0], problem.R[1, 1]
    return n, sub, p1, P2f, q2, r1, r2


def _pinv_term(P2, Y):
    """``-(P2 B2)^+ Y``: least-squares scalar along the last column ``b`` of P2 (eq. 52)."""
    b = P2[:, -1]
    return -ca.dot(b, Y) / ca.dot(b, b)


def _shared(workspace, key, build):
    return build() if workspace is None else workspace.get(key, build)


def _state_feedback(problem, name, title, near, riccati, workspace):
    _check_problem(problem, name)
    n, sub, p1, P2f, q2, r1, r2 = _pieces(problem, riccati, workspace)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    xd = ca.SX.sym("xd", problem.nxd)
    xh = ca.SX.sym("xhat", 0)
    x1e, z = x[0], x[1:]
    P2 = P2f(t)
    u2d = problem.reference.ud_sx(t)[1]
    v1 = -p1 / r1 * x1e                                    # (29), (39)
    v2 = -(sub["B2"].T @ P2 @ z) / r2
    if near:                                               # (52)-(53)
        Ys = (-p1 / r1 * x1e * (sub["Astar"].T @ P2 @ z + P2 @ sub["G2"](z))
              + P2 @ sub["F2"](x1e, u2d) * x1e)
        v2 = v2 + _pinv_term(P2, Ys)
    fn = ca.Function(name, [t, x, xh, xd], [ca.vertcat(v1, v2)], ["t", "x", "xhat", "xd"], ["u"])
    return FeedbackLaw(name=name, title=title, fn=fn, params={"p1": p1})


def _output_feedback(problem, name, title, near, delta, zhat0, riccati, workspace):
    _check_problem(problem, name)
    n, sub, p1, P2f, q2, r1, r2 = _pieces(problem, riccati, workspace)
    key = ("LTV observer", float(delta), None if zhat0 is None else tuple(np.ravel(zhat0).tolist()))
    observer = _shared(workspace, key, lambda: ltv_observer(problem, delta=delta, zhat0=zhat0))
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    xd = ca.SX.sym("xd", problem.nxd)
    zh = ca.SX.sym("xhat", n - 1)
    x1e, z1 = x[0], x[1]                                   # the measured output y_e
    P2 = P2f(t)
    u2d = problem.reference.ud_sx(t)[1]
    v1 = -p1 / r1 * x1e                                    # (70)
    v2 = -(sub["B2"].T @ P2 @ zh) / r2
    if near:                                               # (71)-(72)
        innov = z1 - zh[0]
        Yo = (-p1 / r1 * x1e * (sub["Astar"].T @ P2 @ zh + P2 @ sub["G2"](zh))
              + q2 * sub["C2"].T * innov + P2 @ observer.gain(t) * innov
              + P2 @ sub["F2"](x1e, u2d) * x1e)
        v2 = v2 + _pinv_term(P2, Yo)
    fn = ca.Function(name, [t, x, zh, xd], [ca.vertcat(v1, v2)], ["t", "x", "xhat", "xd"], ["u"])
    return FeedbackLaw(name=name, title=title, fn=fn, observer=observer,
                       params={"p1": p1, "delta": float(delta)})


@register_law("sfso", "state-feedback sub-optimal tracking, chained form ([NearOpt] eq. 39)",
              split_applies)
def sfso(problem, riccati=None, workspace=None):
    """State-feedback sub-optimal law (39): the linear optimal control of the nominal system.

    Parameters
    ----------
    problem : Problem
        A tracking problem of the (n,2) chained form with the group error.
    riccati : object, optional
        A Riccati solution with vectorised ``P(t)``; solved here when omitted.
    workspace : Workspace, optional
        Pieces shared with the other laws of a comparison (the ``P2`` spline, the observer).
    """
    return _state_feedback(problem, "sfso", "state feedback, sub-optimal (39)", False, riccati, workspace)


@register_law("sfno", "state-feedback near-optimal tracking, chained form ([NearOpt] eqs. 49, 52)",
              split_applies)
def sfno(problem, riccati=None, workspace=None):
    """State-feedback near-optimal law (49)+(52): (39) plus the residue-minimising term.

    Parameters
    ----------
    problem : Problem
    riccati : object, optional
    workspace : Workspace, optional
        Pieces shared with the other laws of a comparison (the ``P2`` spline, the observer).
    """
    return _state_feedback(problem, "sfno", "state feedback, near-optimal (49)+(52)", True, riccati, workspace)


@register_law("ofso", "output-feedback sub-optimal tracking with LTV observer ([NearOpt] eqs. 58-60, 70)",
              split_applies)
def ofso(problem, delta=2.0, zhat0=None, riccati=None, workspace=None):
    """Output-feedback sub-optimal law (70) with the observer (58)-(60).

    Parameters
    ----------
    problem : Problem
    delta : float
        Observer window ``delta_o``.
    zhat0 : array_like, optional
        Initial estimate of ``z``.
    riccati : object, optional
    workspace : Workspace, optional
        Pieces shared with the other laws of a comparison (the ``P2`` spline, the observer).
    """
    return _output_feedback(problem, "ofso", "output feedback, sub-optimal (70)", False, delta,
                            zhat0, riccati, workspace)


@register_law("ofno", "output-feedback near-optimal tracking with LTV observer ([NearOpt] eqs. 69, 71, 72)",
              split_applies)
def ofno(problem, delta=2.0, zhat0=None, riccati=None, workspace=None):
    """Output-feedback near-optimal law (69)+(71)+(72) with the observer (58)-(60).

    Parameters
    ----------
    problem : Problem
    delta : float
    zhat0 : array_like, optional
    riccati : object, optional
    workspace : Workspace, optional
        Pieces shared with the other laws of a comparison (the ``P2`` spline, the observer).
    """
    return _output_feedback(problem, "ofno", "output feedback, near-optimal (69)+(71)", True, delta,
                            zhat0, riccati, workspace)
