"""Closed-loop simulation of a problem under a feedback law.

The closed loop is one CasADi ODE in the augmented state
``s = [x; xhat; xd; J]`` (problem state or physical plant state, observer state, reference
state when needed, running cost), integrated by SUNDIALS CVODES (BDF, stiff-capable: the
LTV observer gain of [NearOpt] peaks near 2e4) with exact Jacobians, and reported on a fixed
output grid. A :class:`Simulator` builds the integrator once; :func:`simulate` is the
one-call convenience.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .laws.hybrid import HybridLaw

__all__ = ["Simulator", "Trajectory", "simulate"]


@dataclass
class Trajectory:
    """A closed-loop trajectory on the output grid.

    Attributes
    ----------
    law : str
        Name of the law.
    t : ndarray (K,)
    x : ndarray (K, nx)
        Problem state (tracking error for tracking problems).
    u : ndarray (K, nu)
        Problem input (the feedback part ``v`` for tracking problems).
    xhat : ndarray (K, nxhat)
        Observer state.
    xd : ndarray (K, nx) or (K, 0)
        Reference state.
    running_cost : ndarray (K,)
        ``1/2 ∫_{t0}^{t} (x'Qx + u'Ru)``.
    cost : float
        ``J`` as the problem defines it (running cost to ``tf`` plus terminal cost).
    xp : ndarray (K, nxp) or None
        Physical plant state when simulated in physical coordinates.
    coordinates : str
        ``"model"`` or ``"physical"``.
    status : str
        ``"ok"`` or the integrator's failure message.
    switch_times : tuple of float
        Switching times of a hybrid law (:class:`~ocp_chained.laws.HybridLaw`), located
        exactly (the integration stops there); empty for other laws.
    modes : tuple of str
        The hybrid law's modes in the order they were active.
    """

    law: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xhat: np.ndarray
    xd: np.ndarray
    running_cost: np.ndarray
    cost: float
    xp: np.ndarray | None = None
    coordinates: str = "model"
    status: str = "ok"
    switch_times: tuple = ()
    modes: tuple = ()


class Simulator:
    """Closed loop of ``problem`` under ``law``, built once and run for many initial states.

    The reference state is integrated with the loop (exactly the reference system of the
    problem), so laws and error maps see ``xd(t)`` at every step.

    Parameters
    ----------
    problem : Problem
    law : FeedbackLaw
    coordinates : {"model", "physical"}
        Integrate the problem's own (error) system, or the physical plant of
        ``problem.physical`` driven through its transform (``u = u_d + v`` mapped by the
        inverse input map) and mapped back to error coordinates for the outputs.
    rtol, atol : float
        CVODES tolerances.
    """

    def __init__(self, problem, law, coordinates="model", rtol=1e-10, atol=1e-12):
        if coordinates not in ("model", "physical"):
            raise ValueError(f"coordinates: expected 'model' or 'physical', got {coordinates!r}")
        if coordinates == "physical" and problem.physical is None:
            raise ValueError(f"coordinates: problem {problem.name!r} has no [physical] plant")
        self.problem, self.law, self.coordinates = problem, law, coordinates
        self.rtol, self.atol = float(rtol), float(atol)
        self._sampled = None
        if problem.simulation["integrator"] == "fixed":  # [simulation]: the sampled-data loop
            from .sampled import SampledSimulator  # (it builds on Trajectory, defined here)
            self._sampled = SampledSimulator(problem, law)
            return
        p = problem
        nh = law.nxhat
        physical = coordinates == "physical"
        plant = p.physical if physical else None
        nxd = p.nxd  # the reference state is integrated along (laws and error maps use it)
        nq = plant.nx if physical else p.nx

        t = ca.SX.sym("t")
        q = ca.SX.sym("q", nq)
        xh = ca.SX.sym("xhat", nh)
        xd = ca.SX.sym("xd", nxd)
        x = self._error_state(t, q, xd)
        s = ca.vertcat(q, xh, xd, ca.SX.sym("J"))
        self._sizes = (nq, nh, nxd)
        # one closed loop per mode of a hybrid law (HybridLaw); None: the law's single fn
        fns = law.modes if isinstance(law, HybridLaw) else {None: law.fn}
        self._loops = {}
        for mode, fn in fns.items():
            u = fn(t, x, xh, xd)
            if physical:
                ud = p.reference.ud_sx(t) if p.is_tracking else 0
                w = plant.transform.input_inv(q, ud + u)
                qdot = plant.f(t, q, w)
            else:
                qdot = p.dynamics(t, q, u, xd)
            parts = [qdot]
            if nh:
                parts.append(law.observer.f(t, xh, x, u))
            if nxd:
                parts.append(p.reference.model.f(t, xd, p.reference.ud_sx(t)))
            parts.append(p.running_cost(x, u, t))
            self._loops[mode] = ({"t": t, "x": s, "ode": ca.vertcat(*parts)},
                                 ca.Function("outputs", [t, s], [x, u], ["t", "s"], ["x", "u"]))
        self._ode, self._outputs = self._loops.get(None, (None, None))
        self._integrators = {}

    def _error_state(self, t, q, xd):
        p = self.problem
        if self.coordinates == "model":
            return q
        xc = p.physical.transform.state(q)
        if not p.is_tracking:
            return xc
        return p.model.error_map(p.error)(xc, xd)

    def _integrator(self, grid, mode=None):
        key = (grid[0], grid[-1], grid.size, hash(grid.tobytes()), mode)
        if key not in self._integrators:
            opts = {"reltol": self.rtol, "abstol": self.atol, "max_num_steps": 200000}
            self._integrators[key] = ca.integrator("closed_loop", "cvodes", self._loops[mode][0],
                                                   grid[0], grid[1:], opts)
        return self._integrators[key]

    def _run_modes(self, grid, s0, plan):
        """Integrate a hybrid law mode by mode, stopping exactly at each switching time.

        Returns the states on ``grid`` and, per grid point, the active mode (a switch at
        ``t_s`` applies from ``t_s`` on). Raises RuntimeError naming the mode and interval.
        """
        S = np.full((grid.size, s0.size), np.nan)
        S[0] = s0
        active = [(m, a) for m, a in plan if a < grid[-1]]
        mode_at = np.empty(grid.size, dtype=object)
        state = s0
        for k, (mode, a) in enumerate(active):
            b = active[k + 1][1] if k + 1 < len(active) else grid[-1]
            mode_at[grid >= a] = mode
            inside = (grid > a) & (grid <= b)
            tout = grid[inside]
            seg = np.r_[a, tout] if tout.size and tout[-1] == b else np.r_[a, tout, b]
            try:
                out = np.array(self._integrator(seg, mode)(x0=state)["xf"])
            except RuntimeError as exc:
                good, bad = self._failure_interval(seg, mode, state)
                raise RuntimeError(f"in mode {mode} between t = {good:.6g} and t = {bad:.6g} "
                                   f"(the mode ran on [{a:.6g}, {b:.6g}]): {exc}") from None
            S[inside] = out[:, :tout.size].T
            state = out[:, -1]
        return S, mode_at

    def _failure_interval(self, seg, mode, state):
        """Output times ``(last reached, first not reached)`` of a failed integration on ``seg``
        (bisection over the output grid; the law diverged or met a singular surface there)."""
        lo, hi = 0, seg.size - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            try:
                self._integrator(np.array([seg[0], seg[mid]]), mode)(x0=state)
                lo = mid
            except RuntimeError:
                hi = mid
        return float(seg[lo]), float(seg[hi])

    def run(self, x0=None, t=None, n_points=2001, xhat0=None, plant_x0=None):
        """Integrate the closed loop.

        Parameters
        ----------
        x0 : array_like, optional
            Initial problem state (default ``problem.x0``).
        t : array_like, optional
            Output grid, starting at ``problem.t0`` (default ``n_points`` uniform points).
        n_points : int
            Size of the default grid.
        xhat0 : array_like, optional
            Initial observer state (default the observer's own).
        plant_x0 : array_like, optional
            Initial physical state (physical coordinates only); by default the plant state
            that maps to ``x0`` through the transform and the error definition.

        Returns
        -------
        Trajectory
            A :class:`~ocp_chained.sampled.SampledTrajectory` on the sampled-data grid
            (``t``, ``n_points`` unused) for a problem with ``[simulation] integrator = "fixed"``.
        """
        if self._sampled is not None:
            return self._sampled.run(x0=x0, xhat0=xhat0)
        p = self.problem
        grid = np.linspace(p.t0, p.tf, int(n_points)) if t is None else np.asarray(t, dtype=float)
        if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
            raise ValueError("t: expected an increasing grid of at least two times")
        x0 = p.x0 if x0 is None else np.asarray(x0, dtype=float)
        nq, nh, nxd = self._sizes
        xd0 = p.reference.x0 if nxd else np.zeros(0)
        if self.coordinates == "physical":
            q0 = self._plant_initial(x0, xd0) if plant_x0 is None else np.asarray(plant_x0, float)
        else:
            q0 = x0
        h0 = np.zeros(0) if not nh else (self.law.observer.x0 if xhat0 is None else np.asarray(xhat0))
        s0 = np.concatenate([q0, h0, xd0, [0.0]])
        status = "ok"
        plan = self.law.segments(grid[0], x0) if isinstance(self.law, HybridLaw) else None
        if plan is not None:  # the switching times join the output grid (the jump is seen)
            grid = np.union1d(grid, [a for _, a in plan[1:] if a < grid[-1]])
        mode_at = None
        try:
            if plan is None:
                out = np.array(self._integrator(grid)(x0=s0)["xf"])
                S = np.hstack([s0[:, None], out]).T
            else:
                S, mode_at = self._run_modes(grid, s0, plan)
        except RuntimeError as exc:
            status = f"integration failed: {' '.join(str(exc).split())[:200]}"
            S = np.full((grid.size, s0.size), np.nan)
            S[0] = s0
        if mode_at is None:
            X, U = self._outputs.map(grid.size)(grid.reshape(1, -1), S.T) if plan is None else \
                self._loops[plan[0][0]][1].map(grid.size)(grid.reshape(1, -1), S.T)
            X, U = np.array(X).T, np.array(U).T
        else:
            X, U = np.empty((grid.size, p.nx)), np.empty((grid.size, p.nu))
            for mode in dict.fromkeys(mode_at):
                sel = mode_at == mode
                Xm, Um = self._loops[mode][1].map(int(sel.sum()))(grid[sel].reshape(1, -1), S[sel].T)
                X[sel], U[sel] = np.array(Xm).T, np.array(Um).T
        J = S[:, -1]
        Sw = p.terminal_weight()
        cost = float(J[-1] + (0.5 * X[-1] @ Sw @ X[-1] if Sw is not None else 0.0))
        xd = S[:, nq + nh:nq + nh + nxd]
        switches = tuple(float(a) for _, a in (plan or [])[1:] if a < grid[-1])
        return Trajectory(law=self.law.name, t=grid, x=X, u=U, xhat=S[:, nq:nq + nh], xd=xd,
                          running_cost=J, cost=cost,
                          xp=S[:, :nq] if self.coordinates == "physical" else None,
                          coordinates=self.coordinates, status=status,
                          switch_times=switches,
                          modes=tuple(m for m, a in (plan or []) if a < grid[-1]))

    def _plant_initial(self, x0, xd0):
        """Physical state mapping to the error ``x0``: invert the error, then the transform."""
        p = self.problem
        xc = np.array(p.model.error_inverse(p.error)(x0, xd0)).ravel() if p.is_tracking else x0
        return np.array(p.physical.transform.state_inv(xc)).ravel()


def simulate(problem, law, coordinates="model", t=None, n_points=2001, x0=None, rtol=1e-10,
             atol=1e-12):
    """Simulate ``problem`` in closed loop with ``law``.

    Parameters
    ----------
    problem : Problem
    law : FeedbackLaw
    coordinates : {"model", "physical"}
        See :class:`Simulator`.
    t : array_like, optional
        Output grid from ``problem.t0`` (default: ``n_points`` uniform points to ``tf``).
    n_points : int
        Size of the default grid.
    x0 : array_like, optional
        Initial problem state (default ``problem.x0``).
    rtol, atol : float
        CVODES tolerances.

    Returns
    -------
    Trajectory
    """
    return Simulator(problem, law, coordinates, rtol, atol).run(x0=x0, t=t, n_points=n_points)
