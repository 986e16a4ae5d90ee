"""Closed-loop simulation of a problem under a feedback law.

The closed loop is one CasADi ODE in the augmented state
``s = [x; xhat; xd; J]`` (problem state or physical plant state, observer state, reference
state when needed, running cost), integrated by SUNDIALS CVODES (BDF, stiff-capable: the
LTV observer gain of [NearOpt] peaks near 2e4) with exact Jacobians, and reported on a fixed
output grid. A :class:`Simulator` builds the integrator once; :func:`simulate` is the
one-call convenience.

Events are located, not stepped over: a hybrid law's switching times (given by its schedule,
or the first zero of a mode's guard ``g <= 0``) and a law's singular surface (``g = 0`` of
``FeedbackLaw.singular``, where the run stops with status ``"singular"``) are found on the
output grid and then bisected to 1e-13 relative with one time-scaled integrator per mode
(``s' = h f(ta + tau h, s)``, ``tau in [0, 1]``, built once). An integration that fails
within 1e-3 of ``|g(t0)|`` of the singular surface counts as having reached it.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .arguments import as_choice, as_floats, as_int, as_number
from .dense import cvodes_options
from .laws.hybrid import HybridLaw
from .problem import as_problem
from .riccati import terminal_weight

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
        ``"ok"``, ``"singular"`` (the law's singular surface was reached at ``stop_time``;
        the trajectory ends there and ``cost`` is nan) or the integrator's failure message.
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
    stop_time: float | None = None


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
        problem = as_problem(problem)
        as_choice(coordinates, "coordinates", ("model", "physical"))
        rtol, atol = as_number(rtol, "rtol", positive=True), as_number(atol, "atol", positive=True)
        if coordinates == "physical" and problem.physical is None:
            raise ValueError(f"coordinates: problem {problem.name!r} has no [physical] plant")
        fn = getattr(law, "fn", None)
        if not isinstance(fn, ca.Function):
            raise ValueError(f"law: expected a FeedbackLaw (ocp_chained.laws.make_law), got {type(law).__name__}")
        if (fn.size1_in(1), fn.size1_in(3), fn.size1_out(0)) != (problem.nx, problem.nxd, problem.nu):
            raise ValueError(f"law: {law.name!r} was built for a problem with {fn.size1_in(1)} states and "
                             f"{fn.size1_out(0)} inputs, not for {problem.name!r} ({problem.nx} and {problem.nu})")
        self.problem, self.law, self.coordinates = problem, law, coordinates
        self.rtol, self.atol = rtol, atol
        self._sampled = None
        if problem.sampled_data:  # [simulation]: the sampled-data loop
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
        self._outputs = self._loops.get(None, (None, None))[1]
        self._integrators = {}
        # CVODES settings of every integrator (a failure becomes a status, not warnings)
        self._cvodes = cvodes_options(self.rtol, self.atol, max_num_steps=200000, adams=False)  # BDF: laws may be stiff
        # events located by the integration: a hybrid mode's guard g <= 0 (the switch) and the
        # law's singular surface (the stop); (t, s) -> [guard, surface], 0 where absent
        guards = law.guards if isinstance(law, HybridLaw) else {}
        self._events = {mode: ca.Function("events", [t, s], [ca.vertcat(
            guards[mode](t, x) if mode in guards else 0,
            law.singular(t, x) if law.singular is not None else 0)]) for mode in fns}
        self._steps = {}
        self._terminal = terminal_weight(p)  # S (for cost.terminal = "riccati": P(tf)), once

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
            self._integrators[key] = ca.integrator("closed_loop", "cvodes", self._loops[mode][0],
                                                   grid[0], grid[1:], self._cvodes)
        return self._integrators[key]

    def _step(self, mode, ta, sa, tb):
        """The state at ``tb`` from ``sa`` at ``ta`` (``None`` if the integration fails): one
        time-scaled integrator per mode, ``s' = h f(ta + tau h, s)`` on ``tau in [0, 1]``."""
        if mode not in self._steps:
            dae = self._loops[mode][0]
            tau, par = ca.SX.sym("tau"), ca.SX.sym("p", 2)
            ode = par[1] * ca.substitute(dae["ode"], dae["t"], par[0] + tau * par[1])
            self._steps[mode] = ca.integrator("event_step", "cvodes",
                                              {"t": tau, "x": dae["x"], "p": par, "ode": ode}, 0.0, 1.0,
                                              self._cvodes)
        try:
            return np.array(self._steps[mode](x0=sa, p=[ta, tb - ta])["xf"]).ravel()
        except RuntimeError:
            return None

    def _event(self, mode, guarded, t, S):
        """Per row of ``S`` at times ``t``: ``"guard"`` (``g <= 0``), ``"singular"`` (the
        surface crossed from the initial side) or ``None``."""
        E = np.array(self._events[mode](t.reshape(1, -1), S.T))  # (CasADi evaluates column by column)
        out = np.full(t.size, None, dtype=object)
        if self.law.singular is not None:
            out[~(E[1] * self._side > 0)] = "singular"
        if guarded:
            out[(E[0] <= 0) & (out == None)] = "guard"  # noqa: E711 (elementwise)
        return out

    def _locate(self, mode, guarded, ta, sa, tb, kind_b):
        """Bisect ``(ta, tb)`` for the first event (or integration failure) after ``ta``:
        ``(t_lo, s_lo, t_hi, s_hi, kind)`` with no event at ``t_lo`` and ``kind`` at ``t_hi``."""
        lo, s_lo, hi, s_hi, kind = ta, sa, tb, None, kind_b
        while hi - lo > 1e-13 * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            s_mid = self._step(mode, ta, sa, mid)
            k = "failed" if s_mid is None else self._event(mode, guarded, np.array([mid]), s_mid[None, :])[0]
            if k is None:
                lo, s_lo = mid, s_mid
            else:
                hi, s_hi, kind = mid, s_mid, k
        return lo, s_lo, hi, s_hi, kind

    def _segment(self, seg, mode, state, guarded):
        """Integrate one mode on the times ``seg``, stopping at its first event.

        Returns ``(times, states, event)``, ``event`` one of ``None``, ``"guard"`` (the last
        time is the located switch), ``"singular"`` (the last time is the last point off the
        surface). Raises RuntimeError naming the mode and interval for other failures."""
        try:
            S = np.vstack([state, np.array(self._integrator(seg, mode)(x0=state)["xf"]).T])
            reached, failed = seg.size, False
        except RuntimeError as exc:
            good, bad = self._failure_interval(seg, mode, state)
            if self.law.singular is None:
                raise RuntimeError(f"in mode {mode} between t = {good:.6g} and t = {bad:.6g} "
                                   f"(the mode ran on [{seg[0]:.6g}, {seg[-1]:.6g}]): {exc}") from None
            reached, failed = int(np.searchsorted(seg, good)) + 1, True
            S = np.vstack([state, np.array(self._integrator(seg[:reached], mode)(x0=state)["xf"]).T]) \
                if reached > 1 else state[None, :]
        if self.law.singular is None and not guarded:
            return seg, S, None
        ev = self._event(mode, guarded, seg[:reached], S)
        hit = np.flatnonzero(ev != None)  # noqa: E711 (elementwise)
        if hit.size and hit[0] == 0:  # an event at the start of the segment (the guard already holds)
            return seg[:1], S[:1], ev[0]
        if not hit.size and not failed:
            return seg, S, None
        i = int(hit[0]) if hit.size else reached  # seg[:i] are event-free
        lo, s_lo, hi, s_hi, kind = self._locate(mode, guarded, seg[i - 1], S[i - 1], seg[i],
                                                ev[i] if hit.size else "failed")
        if kind == "guard":  # the switch at the first time with g <= 0
            return np.r_[seg[:i], hi], np.vstack([S[:i], s_hi]), "guard"
        if kind == "failed":  # the integration failed: singular only if the surface is reached
            g = float(np.array(self._events[mode](lo, s_lo)).ravel()[1])
            if abs(g) > 1e-3 * abs(self._side_value):
                raise RuntimeError(f"in mode {mode} at t = {lo:.6g} (the law's singular surface "
                                   f"g = 0 is not reached there: g = {g:.3g})")
        if lo > seg[i - 1]:
            return np.r_[seg[:i], lo], np.vstack([S[:i], s_lo]), "singular"
        return seg[:i], S[:i], "singular"

    def _run_modes(self, grid, s0, plan):
        """Integrate mode by mode, stopping exactly at each switching time (a time of the
        schedule, or the located zero of the mode's guard) and at the law's singular surface.

        Returns ``(times, S, mode_at, switches, stop)``: the output grid with the switching
        times (and a stop time) joined, the states there, the active mode per point (a switch
        at ``t_s`` applies from ``t_s`` on), the switching times, and the stop time (``None``
        unless the singular surface was reached). Raises RuntimeError naming the mode and
        interval where the integration fails otherwise.
        """
        end = float(grid[-1])
        times, states, mode_at, switches = [grid[:1]], [s0[None, :]], [plan[0][0]], []
        ev0 = np.array(self._events[plan[0][0]](grid[0], s0)).ravel()
        self._side_value = float(ev0[1])  # the side of the singular surface the law lives on
        self._side = np.sign(self._side_value)
        state, a = s0, float(grid[0])
        for k, (mode, _) in enumerate(plan):
            nxt = plan[k + 1][1] if k + 1 < len(plan) else end
            guarded = nxt is None
            b = end if guarded else min(float(nxt), end)
            seg = np.r_[a, grid[(grid > a) & (grid < b)], b]
            T, S, event = self._segment(seg, mode, state, guarded)
            times.append(T[1:])
            states.append(S[1:])
            mode_at += [mode] * (T.size - 1)
            if event == "singular":
                return np.concatenate(times), np.vstack(states), np.array(mode_at, dtype=object), switches, float(T[-1])
            a, state = float(T[-1]), S[-1]
            if a >= end or (guarded and event != "guard"):
                break
            switches.append(a)
            mode_at[-1] = plan[k + 1][0]  # the last point is at a
        return np.concatenate(times), np.vstack(states), np.array(mode_at, dtype=object), switches, None

    def _failure_interval(self, seg, mode, state):
        """Output times ``(last reached, first not reached)`` of a failed integration on ``seg``
        (bisection over the output grid; the law diverged or met a singular surface there)."""
        lo, hi = 0, seg.size - 1
        while hi - lo > 1:  # the mode's one time-scaled integrator: nothing is built per step
            mid = (lo + hi) // 2
            if self._step(mode, seg[0], state, seg[mid]) is not None:
                lo = mid
            else:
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
        grid = np.linspace(p.t0, p.tf, as_int(n_points, "n_points", lo=2)) if t is None else as_floats(t, "t")
        if grid.ndim != 1 or grid.size < 2 or np.any(np.diff(grid) <= 0):
            raise ValueError("t: expected an increasing grid of at least two times")
        if abs(grid[0] - p.t0) > 1e-12 * max(1.0, abs(p.t0)) or grid[-1] > p.tf + 1e-9 * (p.tf - p.t0):
            raise ValueError(f"t: the grid must start at t0 = {p.t0:g} and end by tf = {p.tf:g}, "
                             f"got [{grid[0]:g}, {grid[-1]:g}]")
        x0 = p.x0 if x0 is None else as_floats(x0, "x0").ravel()
        if x0.shape != (p.nx,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0: expected {p.nx} finite numbers (the problem's state), got {x0.tolist()!r}")
        nq, nh, nxd = self._sizes
        xd0 = p.reference.x0 if nxd else np.zeros(0)
        if self.coordinates == "physical":
            q0 = self._plant_initial(x0, xd0) if plant_x0 is None else np.asarray(plant_x0, float)
        else:
            q0 = x0
        h0 = np.zeros(0) if not nh else (self.law.observer.x0 if xhat0 is None else np.asarray(xhat0))
        s0 = np.concatenate([q0, h0, xd0, [0.0]])
        status, stop, switches = "ok", None, []
        plan = self.law.segments(grid[0], x0) if isinstance(self.law, HybridLaw) else None
        if plan is None and self.law.singular is not None:  # one mode, stopped at the surface
            plan = [(None, float(grid[0]))]
        mode_at = None
        try:
            if plan is None:
                out = np.array(self._integrator(grid)(x0=s0)["xf"])
                S = np.hstack([s0[:, None], out]).T
            else:  # the switching (and stop) times join the output grid (the jump is seen)
                grid, S, mode_at, switches, stop = self._run_modes(grid, s0, plan)
                if stop is not None:
                    status = "singular"
        except RuntimeError as exc:
            status = f"integration failed: {' '.join(str(exc).split())[:200]}"
            S = np.full((grid.size, s0.size), np.nan)
            S[0] = s0
        if mode_at is None:
            # a Function called with K columns evaluates column by column (no map to build)
            outputs = self._outputs if plan is None else self._loops[plan[0][0]][1]
            X, U = outputs(grid.reshape(1, -1), S.T)
            X, U = np.array(X).T, np.array(U).T
        else:
            X, U = np.empty((grid.size, p.nx)), np.empty((grid.size, p.nu))
            for mode in dict.fromkeys(mode_at):
                sel = mode_at == mode
                Xm, Um = self._loops[mode][1](grid[sel].reshape(1, -1), S[sel].T)
                X[sel], U[sel] = np.array(Xm).T, np.array(Um).T
        J = S[:, -1]
        Sw = self._terminal
        cost = float(J[-1] + (0.5 * X[-1] @ Sw @ X[-1] if Sw is not None else 0.0))
        if stop is not None:  # the run ended on the singular surface: no cost on [t0, tf]
            cost = float("nan")
        xd = S[:, nq + nh:nq + nh + nxd]
        return Trajectory(law=self.law.name, t=grid, x=X, u=U, xhat=S[:, nq:nq + nh], xd=xd,
                          running_cost=J, cost=cost,
                          xp=S[:, :nq] if self.coordinates == "physical" else None,
                          coordinates=self.coordinates, status=status,
                          switch_times=tuple(float(a) for a in switches),
                          modes=tuple(m for m, _ in plan[:len(switches) + 1])
                          if plan is not None and plan[0][0] is not None else (), stop_time=stop)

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

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it (``problem`` not a Problem: TypeError; ``law`` not a
        law of this problem: ValueError).
    """
    return Simulator(problem, law, coordinates, rtol, atol).run(x0=x0, t=t, n_points=n_points)
