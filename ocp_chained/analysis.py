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

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from .gramians import gramian
from .ltv import nominal_system

__all__ = ["LawMetrics", "Residue", "residue_function", "residue", "law_metrics", "convergence_rate",
           "linearisation_controllable", "physical_path",
           "running_cost_history", "cost_split", "gap_time", "segment_metrics", "window_error",
           "chattering", "settling_times"]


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
        From :func:`ocp_chained.simulate.simulate` with this law (a hybrid law's modes are
        taken from ``traj.modes`` and ``traj.switch_times``).
    riccati : object
        With vectorised ``P(t)`` and ``Pdot(t)`` (``(K, n, n)``), e.g. from
        :func:`ocp_chained.riccati.solve_riccati`.
    """
    return Residue(problem, law)(traj, riccati)


class Residue:
    """The residue of one law on one problem, its CasADi Functions built once and reused for
    every trajectory (a sweep's points): ``Residue(problem, law)(traj, riccati)`` equals
    :func:`residue`.

    Mapped Functions and the ``P(t)``, ``P'(t)`` samples are kept for the last few output
    grids (most trajectories of a problem share one).
    """

    GRIDS = 4

    def __init__(self, problem, law):
        self.problem, self.law = problem, law
        modes = getattr(law, "modes", None) or {}
        self._functions = {None: residue_function(problem, law)}
        self._functions.update({mode: residue_function(problem, replace(law, fn=fn)) for mode, fn in modes.items()})
        self._grids = {}

    def _sampled(self, t, riccati):
        key = t.tobytes()
        entry = self._grids.get(key)
        if entry is None or entry[0] is not riccati:  # (the entry keeps its Riccati solution)
            if len(self._grids) >= self.GRIDS:
                self._grids.pop(next(iter(self._grids)))
            K, n = t.size, self.problem.nx
            P = np.asarray(riccati.P(t)).reshape(K, n, n)
            Pd = np.asarray(riccati.Pdot(t)).reshape(K, n, n)
            entry = self._grids[key] = (riccati, P, Pd, {})
        return entry[1:]

    def __call__(self, traj, riccati):
        P, Pd, mapped = self._sampled(traj.t, riccati)
        K = traj.t.size
        modes = getattr(self.law, "modes", None)
        if not modes or not traj.modes:
            if None not in mapped:
                # a mapped matrix input is the horizontal concatenation [P(t_1), ..., P(t_K)]
                mapped[None] = (self._functions[None].map(K), np.hstack(list(P)), np.hstack(list(Pd)))
            fn, Pm, Pdm = mapped[None]
            return np.array(fn(traj.t.reshape(1, -1), traj.x.T, traj.xhat.T, traj.xd.T, Pm, Pdm)).T
        # a hybrid law: each grid point with the mode active there (a switch applies from t_s on)
        starts = np.array((traj.t[0],) + tuple(traj.switch_times))
        active = np.searchsorted(starts, traj.t, side="right") - 1
        E = np.empty((K, self.problem.nx))
        for k, mode in enumerate(traj.modes):
            sel = active == k
            m = int(sel.sum())
            if not m:
                continue
            if (mode, m) not in mapped:
                mapped[(mode, m)] = self._functions[mode].map(m)
            E[sel] = np.array(mapped[(mode, m)](traj.t[sel].reshape(1, -1), traj.x[sel].T, traj.xhat[sel].T,
                                 traj.xd[sel].T, np.hstack(list(P[sel])), np.hstack(list(Pd[sel])))).T
        return E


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


trapezoid = getattr(np, "trapezoid", None) or np.trapz  # (NumPy < 2 names it trapz)


def cumulative_trapezoid(y, t):
    """``int_t0^t y`` at every ``t`` by the trapezoidal rule, starting at 0 (the arithmetic of
    ``scipy.integrate.cumulative_trapezoid(y, t, initial=0)``, without importing SciPy)."""
    return np.concatenate([[0.0], np.cumsum(np.diff(t) * (y[1:] + y[:-1]) / 2.0)])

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
    peak_state : float
        ``max_t ||x(t)||``.
    peak_input : float
        ``max_t ||u(t)||`` (on the output grid, which holds a hybrid law's switching times).
    switch_times : list of float
        Switching times of a hybrid law (empty otherwise).
    settling : list
        Per state, the 2 % settling time: after it ``|x_i - target_i|`` stays within 2 % of its
        initial value (of its peak where it starts at the target); ``None`` if the run ends
        outside the band (:func:`settling_times`).
    input_min, input_max : list of float
        Per input, the extremes of ``u_j(t)`` (e.g. the thrust range of a vehicle).
    singular_distance : float or None
        ``min_t |g(t, x)|`` of a law with a singular surface ``g = 0`` (``FeedbackLaw.singular``).
    stop_time : float or None
        Where the run stopped on the singular surface (status ``"singular"``).
    """

    cost: float
    gap: float | None
    residue_l2: float
    residue_max: float
    residue0: float
    final_error: float
    rate: float
    peak_state: float = float("nan")
    peak_input: float = float("nan")
    switch_times: list = None
    settling: list = None
    input_min: list = None
    input_max: list = None
    singular_distance: float | None = None
    stop_time: float | None = None

    def as_dict(self):
        return dict(self.__dict__)


def law_metrics(traj, E, optimal_cost=None, target=None, law=None):
    """:class:`LawMetrics` of a trajectory with residue ``E`` (array ``(K, n)``).

    ``target`` (array ``(K, n)``, default 0) is the state the problem drives ``x`` to (its
    ``cost.x_ref``, :meth:`Problem.state_target`): the final error, rate and settling times are of
    ``x - target``. ``law`` supplies a singular surface's distance, where it has one.
    """
    e2 = np.sum(np.asarray(E) ** 2, axis=1)
    gap = None if optimal_cost is None else float(traj.cost / optimal_cost - 1.0)
    err = traj.x if target is None else traj.x - target
    sing = getattr(law, "singular", None)
    dist = None if sing is None else \
        float(np.min(np.abs(np.array(sing.map(traj.t.size)(traj.t.reshape(1, -1), traj.x.T)))))
    return LawMetrics(cost=float(traj.cost), gap=gap,
                      residue_l2=float(trapezoid(e2, traj.t)), residue_max=float(e2.max()),
                      residue0=float(e2[0]), final_error=float(np.linalg.norm(err[-1])),
                      rate=convergence_rate(traj.t, err),
                      peak_state=float(np.linalg.norm(traj.x, axis=1).max()),
                      peak_input=float(np.linalg.norm(traj.u, axis=1).max()),
                      switch_times=list(traj.switch_times),
                      settling=settling_times(traj.t, err) if traj.status in ("ok", "singular") else None,
                      input_min=np.min(traj.u, axis=0).tolist(), input_max=np.max(traj.u, axis=0).tolist(),
                      singular_distance=dist, stop_time=traj.stop_time)


def settling_times(t, e, band=0.02):
    """Per column of ``e`` (an error, ``(K, n)``): the first time after which ``|e_i|`` stays
    within ``band`` times ``|e_i(t0)|`` (times ``max |e_i|`` where ``e_i(t0) = 0``); ``0`` for a
    column that is identically 0, ``None`` where the last sample is still outside the band."""
    t, e = np.asarray(t), np.abs(np.asarray(e))
    out = []
    for col in e.T:
        scale = col[0] if col[0] > 0 else col.max()
        if not scale > 0:
            out.append(0.0)
            continue
        outside = np.flatnonzero(col > band * scale)
        out.append(None if outside.size and outside[-1] == col.size - 1 else
                   float(t[outside[-1] + 1]) if outside.size else float(t[0]))
    return out


def linearisation_controllable(problem, tol=1e-10):
    """Whether the nominal linear system behind the residue is controllable on the horizon.

    The controllability Gramian of :func:`~ocp_chained.ltv.nominal_system` over
    ``[t0, tf]``; ``(controllable, lambda_min / lambda_max)``, controllable when the ratio
    exceeds ``tol``. Where it is not (e.g. a unicycle linearised at rest: ``y`` cannot be
    moved), ``lambda = P(t) x`` is no costate model and the residue means nothing.
    """
    system = nominal_system(problem, (problem.t0, problem.tf))
    lam = np.linalg.eigvalsh(gramian(system, problem.t0, problem.tf - problem.t0)[0])
    ratio = float(max(lam[0], 0.0) / lam[-1]) if lam[-1] > 0 else 0.0
    return ratio > tol, ratio


def running_cost_history(problem, t, x, u):
    """``∫_{t0}^{t} L(s, x, u) ds`` on the grid ``t`` (cumulative trapezoid; ``L`` is the
    problem's running cost, :attr:`Problem.lagrange`)."""
    t = np.asarray(t, dtype=float)
    L = np.asarray(problem.lagrange.map(t.size)(t.reshape(1, -1), np.asarray(x).T, np.asarray(u).T)).ravel()
    return cumulative_trapezoid(L, t)


def cost_split(problem, t, x, u, cumulative=False):
    """The running cost's state part ``1/2 ∫ x'Qx`` and control part ``1/2 ∫ u'Ru`` (trapezoid).

    With ``cumulative=True`` both are arrays over ``t``; otherwise their final values. With
    targets ``cost.x_ref``, ``cost.u_ref`` the parts are of ``x - x_ref`` and ``u - u_ref``.
    """
    x, u = np.asarray(x) - problem.state_target(t), np.asarray(u) - problem.input_target(t)
    parts = [cumulative_trapezoid(0.5 * np.einsum("ki,ij,kj->k", a, W, a), t)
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


def segment_metrics(t, y, e_peak, segments, band=0.02, window=2.0):
    """Per-segment settling and residual of an output following constant levels.

    Parameters
    ----------
    t : ndarray (K,)
    y : ndarray (K,)
        The tracked output (e.g. the ball position ``x3``).
    e_peak : ndarray (K,)
        ``max |y - y_r|`` over each output interval (step-level extremes).
    segments : list of (a, b, level_before, level_after)
        From :meth:`ocp_chained.signals.OutputReference.segments`.
    band : float
        Settling band as a fraction of the step ``|level_after - level_before|``.
    window : float
        The residual is ``max |y - y_r|`` over the last ``window`` seconds of each segment.

    Returns
    -------
    list of dict
        ``start, end, level, settling`` (time from ``start`` after which ``|y - level|``
        stays within the band up to ``end``; ``None`` if it never does, ``0`` without a
        step), ``residual`` and ``max_error`` (``max |y - y_r|`` on the segment).
    """
    t, y, e_peak = np.asarray(t), np.asarray(y), np.asarray(e_peak)
    out = []
    for a, b, y0, y1 in segments:
        sel = (t >= a) & (t <= b)
        last = sel & (t >= b - window)
        step = abs(y1 - y0)
        settling = 0.0 if sel.any() else None  # no samples: the run ended (diverged) before
        if step > 0 and sel.any():
            outside = np.abs(y[sel] - y1) > band * step
            if outside[-1]:
                settling = None
            elif outside.any():
                settling = float(t[sel][np.nonzero(outside)[0][-1] + 1] - a)
        out.append({"start": float(a), "end": float(b), "level": float(y1), "settling": settling,
                    "residual": float(e_peak[last].max()) if last.any() else None,
                    "max_error": float(e_peak[sel].max()) if sel.any() else None})
    return out


def window_error(t, e, e_peak, a, b):
    """``max |e|`` (step-level, from ``e_peak``) and the rms of ``e`` (samples) on ``[a, b]``."""
    t = np.asarray(t)
    sel = (t >= a) & (t <= b)
    if not sel.any():
        return None, None
    return float(np.asarray(e_peak)[sel].max()), float(np.sqrt(np.mean(np.asarray(e)[sel] ** 2)))


def chattering(total_variation, duration):
    """Chattering measure: total variation of ``u`` per second, ``sum |u_k - u_{k-1}| / T``."""
    return float(total_variation) / float(duration)


def physical_path(problem, t, x, xd, u=None):
    """Physical states ``(K, nxp)`` of the error trajectory ``x`` (or inputs when ``u`` is given).

    The model state from the error by the model's inverse error map (``x = x_d * x_e`` for the
    group error, [NearOpt] eq. 3; ``x = x_e + x_d`` otherwise), the physical state through the
    inverse transform, the physical inputs through the inverse input map (e.g. the PPR
    feedback map (30) gives the torques).

    Parameters
    ----------
    problem : Problem
        With a ``[physical]`` plant.
    t : ndarray (K,)
    x : ndarray (K, nx)
        Problem (error) states.
    xd : ndarray (K, nx)
        Reference states at ``t`` (ignored for regulation problems).
    u : ndarray (K, nu), optional
        Problem inputs (feedback parts ``v``); then the physical inputs are returned.
    """
    p = problem
    fn = p.memo(("physical_path", u is not None), lambda: _physical_function(p, u is not None))
    xd = np.zeros((len(t), p.nx)) if not p.is_tracking else np.asarray(xd)
    uu = np.zeros((len(t), 0)) if u is None else np.asarray(u)
    return np.array(fn.map(len(t))(np.asarray(t).reshape(1, -1), np.asarray(x).T, xd.T, uu.T)).T


def _physical_function(p, inputs):
    """``(t, x, x_d, v) -> q`` (or the physical inputs with ``inputs``) of :func:`physical_path`,
    made once per problem (:meth:`Problem.memo <ocp_chained.problem.Problem.memo>`)."""
    tr = p.physical.transform
    xs = ca.SX.sym("x", p.nx)
    xds = ca.SX.sym("xd", p.nx)
    xc = p.model.error_inverse(p.error)(xs, xds) if p.is_tracking else xs
    ts = ca.SX.sym("t")
    q = tr.state_inv(xc)
    if not inputs:
        return ca.Function("phys", [ts, xs, xds, ca.SX.sym("u", 0)], [q])
    us = ca.SX.sym("u", p.nu)
    ud = p.reference.ud_sx(ts) if p.is_tracking else 0
    return ca.Function("phys", [ts, xs, xds, us], [tr.input_inv(q, ud + us)])
