"""Cost, optimality residue and convergence metrics of closed-loop trajectories.

The **generic optimality residue** ([NearOpt] eqs. 6-7): with the
costate parametrised as ``lambda = P(t) x``, a symmetric state-independent ``P``, and the
control ``u`` held fixed while differentiating the Hamiltonian,

    E(t) = P'(t) x + P(t) f(t, x, u) + Q x + (df/dx)' P(t) x,

which is ``d(lambda)/dt + dH/dx``; it vanishes along the optimum of the linear problem and
measures, for any law, how far ``lambda = P x`` is from satisfying the costate equation.
For output feedback (eqs. 73-76) it is evaluated at the estimate ``xhat`` with the
estimate's own dynamics (the observer's innovation included) and the running-cost term on
the measured output, ``Q x`` (``= Q xhat + C'Q_y (y - C xhat)`` because ``Q = C'Q_y C``).
Everything is one CasADi Function, built once per (problem, law) and mapped over the grid.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import cumulative_trapezoid, trapezoid

__all__ = ["LawMetrics", "residue_function", "residue", "law_metrics", "convergence_rate",
           "running_cost_history", "cost_split", "gap_time"]


def residue_function(problem, law=None):
    """CasADi Function of the generic residue ``E``.

    With a law: ``(t, x, xhat, xd, P, Pdot) -> E``, the law supplying ``u``; with
    ``law=None``: ``(t, x, u, xd, P, Pdot) -> E`` for a given input. ``P`` and ``Pdot`` are
    the ``n x n`` matrices at ``t``.
    """
    n, nu = problem.nx, problem.nu
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    xd = ca.SX.sym("xd", problem.nxd)
    P = ca.SX.sym("P", n, n)
    Pdot = ca.SX.sym("Pdot", n, n)
    f = problem.dynamics
    Q = ca.DM(problem.Q)
    if law is None:
        u = ca.SX.sym("u", nu)
        xa, xa_dot, second = x, f(t, x, u, xd), u
    else:
        second = ca.SX.sym("xhat", law.nxhat)
        u = law.fn(t, x, second, xd)
        if law.observer is None:
            xa, xa_dot = x, f(t, x, u, xd)
        else:  # eq. (73): the estimate's dynamics, innovation included
            obs = law.observer
            xa = obs.estimate(t, second, x)
            xa_dot = (ca.jacobian(xa, second) @ obs.f(t, second, x, u)
                      + ca.jacobian(xa, x) @ f(t, x, u, xd) + ca.jacobian(xa, t))
    xs = ca.SX.sym("xs", n)  # differentiate f in x with u held fixed ([NearOpt] eq. 7)
    dfdx = ca.substitute(ca.jacobian(f(t, xs, u, xd), xs), xs, xa)
    E = Pdot @ xa + P @ xa_dot + Q @ x + dfdx.T @ (P @ xa)
    name2 = "u" if law is None else "xhat"
    return ca.Function("residue", [t, x, second, xd, P, Pdot], [E],
                       ["t", "x", name2, "xd", "P", "Pdot"], ["E"])


def residue(problem, law, traj, riccati):
    """``E(t)`` along a trajectory: array ``(K, n)``.

    Parameters
    ----------
    problem : Problem
    law : FeedbackLaw
    traj : Trajectory
        From :func:`ocp_chained.simulate.simulate` with this law.
    riccati : object
        With vectorised ``P(t)`` and ``Pdot(t)`` (``(K, n, n)``), e.g. from
        :func:`ocp_chained.riccati.solve_riccati`.
    """
    K = traj.t.size
    fn = residue_function(problem, law).map(K)
    P = np.asarray(riccati.P(traj.t)).reshape(K, problem.nx, problem.nx)
    Pd = np.asarray(riccati.Pdot(traj.t)).reshape(K, problem.nx, problem.nx)
    # a mapped matrix input is the horizontal concatenation [P(t_1), ..., P(t_K)]
    Pm, Pdm = np.hstack(list(P)), np.hstack(list(Pd))
    E = fn(traj.t.reshape(1, -1), traj.x.T, traj.xhat.T, traj.xd.T, Pm, Pdm)
    return np.array(E).T


def convergence_rate(t, x, floor=1e-10, window=(0.5, 1.0)):
    """Exponential rate ``-d log||x|| / dt`` fitted on a fraction ``window`` of the horizon.

    Points with ``||x|| <= floor`` (round-off level) are left out; ``nan`` when fewer than
    three remain.
    """
    t = np.asarray(t)
    nrm = np.linalg.norm(np.asarray(x), axis=1)
    a, b = t[0] + window[0] * (t[-1] - t[0]), t[0] + window[1] * (t[-1] - t[0])
    sel = (t >= a) & (t <= b) & (nrm > floor)
    if sel.sum() < 3:
        return float("nan")
    slope = np.polyfit(t[sel], np.log(nrm[sel]), 1)[0]
    return float(-slope)


@dataclass
class LawMetrics:
    """How a law did on a problem.

    Attributes
    ----------
    cost : float
        ``J`` as the problem defines it.
    gap : float or None
        ``cost / J* - 1`` against the optimum (``None`` without one).
    residue_l2 : float
        ``∫ ||E(t)||^2 dt`` (trapezoid on the output grid).
    residue_max : float
        ``max_t ||E(t)||^2``.
    residue0 : float
        ``||E(t0)||^2``.
    final_error : float
        ``||x(tf)||``.
    rate : float
        Fitted exponential convergence rate of ``||x||`` on the second half.
    """

    cost: float
    gap: float | None
    residue_l2: float
    residue_max: float
    residue0: float
    final_error: float
    rate: float

    def as_dict(self):
        return dict(self.__dict__)


def law_metrics(traj, E, optimal_cost=None):
    """:class:`LawMetrics` of a trajectory with residue ``E`` (array ``(K, n)``)."""
    e2 = np.sum(np.asarray(E) ** 2, axis=1)
    gap = None if optimal_cost is None else float(traj.cost / optimal_cost - 1.0)
    return LawMetrics(cost=float(traj.cost), gap=gap,
                      residue_l2=float(trapezoid(e2, traj.t)), residue_max=float(e2.max()),
                      residue0=float(e2[0]), final_error=float(np.linalg.norm(traj.x[-1])),
                      rate=convergence_rate(traj.t, traj.x))


def running_cost_history(problem, t, x, u):
    """``1/2 ∫_{t0}^{t} (x'Qx + u'Ru)`` on the grid ``t`` (cumulative trapezoid)."""
    state, control = cost_split(problem, t, x, u, cumulative=True)
    return state + control


def cost_split(problem, t, x, u, cumulative=False):
    """The running cost's state part ``1/2 ∫ x'Qx`` and control part ``1/2 ∫ u'Ru`` (trapezoid).

    With ``cumulative=True`` both are arrays over ``t``; otherwise their final values.
    """
    x, u = np.asarray(x), np.asarray(u)
    parts = [cumulative_trapezoid(0.5 * np.einsum("ki,ij,kj->k", a, W, a), t, initial=0.0)
             for a, W in ((x, problem.Q), (u, problem.R))]
    return tuple(parts) if cumulative else (float(parts[0][-1]), float(parts[1][-1]))


def gap_time(t, running_cost, t_opt, running_cost_opt, fraction=0.9):
    """First time by which ``fraction`` of the final excess cost over the optimum is incurred.

    The excess is ``J_law(t) - J*(t)`` (running costs, the optimum's interpolated onto
    ``t``); ``None`` when the law is not more expensive than the optimum.
    """
    excess = np.asarray(running_cost) - np.interp(t, t_opt, running_cost_opt)
    if excess[-1] <= 0:
        return None
    return float(t[np.argmax(excess >= fraction * excess[-1])])
