"""Fixed-step sampled-data closed loop: plant by RK4 with zero-order hold, observers by Euler.

For laws with sign functions (sliding modes, super-twisting observers) an adaptive
integrator is unsuitable, and the sample time changes the answer ([MPE 2014]: "a real-time
platform with sample time <= 1 ms is needed"). One step of length ``h`` from ``t_k`` is,
in this order:

1. measure: the problem state ``x_k = q_k - offset(t_k)`` (plant state ``q``, error state
   ``x`` of an output reference), which the law and observer read through their outputs;
2. the law: ``u_k = law(t_k, x_k, xhat_k)`` (for the laws of
   :mod:`ocp_chained.laws.sliding`: ``x_re`` from the outer observer, ``eps1 = x1 - x_re``,
   then ``u`` from the inner observer); ``u_k = 0`` while ``t_k < open_loop_until`` (the
   staged start: the observers run, the loop is open);
3. advance the observer: ``xhat_{k+1} = xhat_k + h xhat'(t_k, xhat_k, x_k, u_k)``;
4. advance the plant: classical RK4 on ``q' = f(t, q, u_k)`` with ``u_k`` held, together with
   the running cost ``1/2 (x'Qx + u'Ru)`` (so the cost is exact to RK4 order for the held input).

Along the way the step accumulates the total variation of ``u`` and the peak ``|u|``, and
checks that every state and ``u`` are finite and below ``divergence_limit``; at the first
step that fails, the state is frozen and the time recorded: the run ends with status
``"diverged"`` at that time (arrays cut there), never with NaN.

The step is one CasADi SX Function; the steps of one output interval (``output_dt``, at
least one step) are chained by ``mapaccum``
into one block Function, and the blocks by a second ``mapaccum``: the whole run is a
single call of compiled CasADi code, no Python loop per step.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .simulate import Trajectory
from .riccati import terminal_weight

__all__ = ["SampledSimulator", "SampledTrajectory", "simulate_sampled"]


@dataclass
class SampledTrajectory(Trajectory):
    """A :class:`~ocp_chained.simulate.Trajectory` of the fixed-step simulator, with:

    Attributes
    ----------
    q : ndarray (K, nx)
        Plant state (model coordinates; ``x`` is the error state of an output reference).
    h : float
        Step.
    total_variation : float
        ``sum_k |u_k - u_{k-1}|`` over every step (all inputs summed).
    peak_u : ndarray (nu,)
        ``max_k |u_k|`` over every step.
    diverged_at : float or None
        Time of the first step with a non-finite or too large state or input.
    steps : int
        Steps actually taken.
    x_peak, u_peak : ndarray (K, nx), (K, nu)
        ``max |x_i|``, ``max |u_i|`` over the steps from each output time to the next
        (step-level extremes; the last row is the final state itself).
    """

    q: np.ndarray | None = None
    h: float = 0.0
    total_variation: float = 0.0
    peak_u: np.ndarray | None = None
    diverged_at: float | None = None
    steps: int = 0
    x_peak: np.ndarray | None = None
    u_peak: np.ndarray | None = None


class SampledSimulator:
    """The fixed-step closed loop of ``problem`` under ``law``, built once, run many times.

    Parameters
    ----------
    problem : Problem
        A regulation or output-reference problem (no ``[reference]`` table).
    law : FeedbackLaw
    h, open_loop_until, output_dt, divergence_limit : optional
        Override the problem's ``[simulation]`` values (see the README).
    jit : bool, optional
        Compile the step to C with CasADi's JIT (``-O2``, about 3.5x faster than CasADi's
        virtual machine); default: when a C compiler (``gcc`` or ``cc``) is on the path.
    """

    def __init__(self, problem, law, h=None, open_loop_until=None, output_dt=None, divergence_limit=None,
                 jit=None):
        if problem.is_tracking:
            raise ValueError("simulation.integrator: the fixed-step mode takes regulation and "
                             "[output_reference] problems, not a [reference] table")
        sim = problem.simulation
        self.h = float(sim["h"] if h is None else h)
        span = problem.tf - problem.t0
        if not self.h > 0:
            raise ValueError(f"simulation.h: must be > 0, got {self.h:g}")
        if self.h > span / 10:
            raise ValueError(f"simulation.h: must be at most a tenth of the horizon ({span / 10:g}), got {self.h:g}")
        self.open_loop_until = float(sim["open_loop_until"] if open_loop_until is None else open_loop_until)
        self.output_dt = float(sim["output_dt"] if output_dt is None else output_dt)
        if not self.output_dt > 0:
            raise ValueError(f"simulation.output_dt: must be > 0, got {self.output_dt:g}")
        self.every = max(1, int(round(self.output_dt / self.h)))  # steps per output interval
        self.limit = float(sim["divergence_limit"] if divergence_limit is None else divergence_limit)
        self.problem, self.law = problem, law
        self.n_steps = int(round(span / self.h))
        p = problem
        nx, nu, nh = p.nx, p.nu, law.nxhat
        self._sizes = (nx, nu, nh)
        ref = p.output_reference

        def offset(t):
            return ref.offset(t)[0] if ref is not None else ca.DM.zeros(nx)

        t = ca.SX.sym("t")
        q = ca.SX.sym("q", nx)
        xh = ca.SX.sym("xhat", nh)
        acc = ca.SX.sym("acc", 2 + nu)       # running cost J, total variation, previous u
        peak = ca.SX.sym("peak", nu)
        tdiv = ca.SX.sym("tdiv")             # < 0 while finite
        s = ca.vertcat(q, xh, acc, peak, tdiv)
        h = self.h
        x = q - offset(t)                                                 # 1. measure
        u_law = law.fn(t, x, xh, ca.SX(p.nxd, 1))                        # 2. the law
        u = ca.if_else(t < self.open_loop_until, ca.SX.zeros(nu), u_law)
        xh_next = xh + h * law.observer.f(t, xh, x, u) if nh else xh     # 3. observers (Euler)

        def rhs(tt, z):                                                   # 4. plant + cost (RK4, ZOH)
            qq = z[:nx]
            return ca.vertcat(p.model.f(tt, qq, u), p.running_cost(qq - offset(tt), u, tt))

        z = ca.vertcat(q, acc[0])
        k1 = rhs(t, z)
        k2 = rhs(t + h / 2, z + h / 2 * k1)
        k3 = rhs(t + h / 2, z + h / 2 * k2)
        k4 = rhs(t + h, z + h * k3)
        z_next = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        du = ca.sum1(ca.fabs(u - acc[2:]))
        cand = ca.vertcat(z_next[:nx], xh_next, z_next[nx], acc[1] + du, u, ca.fmax(peak, ca.fabs(u)))
        ok = 1
        for i in range(cand.numel()):   # every state and u (in cand); |v| < limit is false for NaN, inf
            ok = ca.logic_and(ok, ca.fabs(cand[i]) < self.limit)
        running = tdiv < 0
        advance = ca.logic_and(ok, running)
        s_next = ca.vertcat(ca.if_else(advance, cand, s[:-1]),
                            ca.if_else(ca.logic_and(running, ca.logic_not(ok)), t, tdiv))
        record = ca.vertcat(x, u, xh, acc[0], q)
        self._record = ca.Function("record", [s, t], [ca.vertcat(record, ca.fabs(x), ca.fabs(u))])
        if jit is None:
            jit = shutil.which("gcc") is not None or shutil.which("cc") is not None
        self.jit = bool(jit)
        # the C file and library go to the temporary folder (never the caller's working folder)
        opts = ({"jit": True, "compiler": "shell",
                 "jit_options": {"flags": ["-O2"], "directory": tempfile.gettempdir() + os.sep}}
                if self.jit else {})
        step = ca.Function("step", [s, t], [s_next, record], ["s", "t"], ["s_next", "record"], opts)
        self._step = step

        n_out, rem = divmod(self.n_steps, self.every)
        self._n_out, self._rem = n_out, rem
        self._run_blocks = self._block(self.every).mapaccum("blocks", n_out) if n_out else None
        self._tail = self._block(rem) if rem else None

    def _block(self, n):
        """``(s, k) -> (s after n steps, record at the first step, block max of |x|, |u|)``.

        n steps by ``mapaccum``; the block maxima keep step-level extremes (chattering
        residuals) that the once-per-block samples would miss.
        """
        s = ca.MX.sym("s", self._step.size1_in(0))
        k = ca.MX.sym("k")  # index of the block's first step (an integer held exactly)
        steps = self._step.mapaccum("steps", n)
        # t_j = t0 + (k + j) h for every step j: the same rounding whatever the block length
        times = self.problem.t0 + (k + ca.DM(np.arange(n, dtype=float)).T) * self.h
        S, R = steps(s, times)
        nxu = self._sizes[0] + self._sizes[1]
        peaks = ca.vertcat(*[ca.mmax(ca.fabs(R[i, :])) for i in range(nxu)])
        return ca.Function(f"block{n}", [s, k], [S[:, -1], ca.vertcat(R[:, 0], peaks)])

    def run(self, x0=None, xhat0=None):
        """Simulate from ``x0`` (problem state, default ``problem.x0``).

        Returns
        -------
        SampledTrajectory
            On the grid ``t0 + k * m * h`` (``m = max(1, round(output_dt / h))``) and ``tf``;
            cut at the divergence
            time (status ``"diverged"``) if the loop diverged.
        """
        p = self.problem
        nx, nu, nh = self._sizes
        x0 = p.x0 if x0 is None else np.asarray(x0, dtype=float)
        ref = p.output_reference
        q0 = x0 + (np.array(ca.evalf(ref.offset(p.t0)[0])).ravel() if ref is not None else 0.0)
        h0 = np.zeros(0) if not nh else (self.law.observer.x0 if xhat0 is None else np.asarray(xhat0, float))
        s = np.concatenate([q0, h0, np.zeros(2 + nu), np.zeros(nu), [-1.0]])
        records, times = [], []
        if self._run_blocks is not None:
            k_blocks = np.arange(self._n_out, dtype=float) * self.every
            S, R = self._run_blocks(s, k_blocks.reshape(1, -1))
            s = np.array(S[:, -1]).ravel()
            records.append(np.array(R))
            times.append(p.t0 + k_blocks * self.h)
        if self._tail is not None:
            k_tail = float(self._n_out * self.every)
            s_new, r = self._tail(s, k_tail)
            s = np.array(s_new).ravel()
            records.append(np.array(r))
            times.append([p.t0 + k_tail * self.h])
        records.append(np.array(self._record(s, p.tf)))
        times.append([p.tf])
        R = np.hstack(records).T
        t = np.concatenate([np.asarray(v, float) for v in times])
        tdiv = float(s[-1])
        diverged = tdiv >= 0
        if diverged:
            keep = t <= tdiv
            R, t = R[keep], t[keep]
        x, u = R[:, :nx], R[:, nx:nx + nu]
        xh = R[:, nx + nu:nx + nu + nh]
        J = R[:, nx + nu + nh]
        q = R[:, nx + nu + nh + 1:2 * nx + nu + nh + 1]
        peaks = R[:, 2 * nx + nu + nh + 1:]
        Sw = terminal_weight(p)
        cost = float(J[-1] + (0.5 * x[-1] @ Sw @ x[-1] if Sw is not None and not diverged else 0.0))
        acc = s[nx + nh:nx + nh + 2]
        peak = s[nx + nh + 2 + nu:nx + nh + 2 + 2 * nu]
        steps = int(round((tdiv - p.t0) / self.h)) if diverged else self.n_steps
        return SampledTrajectory(law=self.law.name, t=t, x=x, u=u, xhat=xh, xd=np.zeros((t.size, 0)),
                                 running_cost=J, cost=cost if not diverged else float("inf"),
                                 status="diverged" if diverged else "ok", q=q, h=self.h,
                                 total_variation=float(acc[1]), peak_u=np.asarray(peak, float),
                                 diverged_at=tdiv if diverged else None, steps=steps,
                                 x_peak=peaks[:, :nx], u_peak=peaks[:, nx:])


def simulate_sampled(problem, law, **options):
    """One fixed-step run of ``problem`` under ``law`` (see :class:`SampledSimulator`).

    Parameters
    ----------
    problem : Problem
    law : FeedbackLaw
    **options
        ``h``, ``open_loop_until``, ``output_dt``, ``divergence_limit``, ``jit`` (override the
        problem's ``[simulation]`` table), ``x0``, ``xhat0`` (initial states).

    Returns
    -------
    SampledTrajectory
    """
    run = {k: options.pop(k) for k in ("x0", "xhat0") if k in options}
    return SampledSimulator(problem, law, **options).run(**run)
