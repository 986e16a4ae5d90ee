"""Comparison of sampled-data laws with the optimum on one segment of an output reference.

For a problem with ``[simulation] integrator = "fixed"`` (:mod:`ocp_chained.sampled`) the
laws run over the whole horizon with their sign functions at the sample time ``h``; the
true optimum of the same cost ``1/2 ∫ (x'Qx + u'Ru)`` (on the error state, so a quadratic
tracking cost on output error and input) is computed on the segment
``[t0, simulation.optimum_until]`` with the reference known in advance and exact states,
by the ordinary collocation solver on the same problem cut to that horizon
(:func:`segment_problem`). Each law is measured by

* its cost on the segment (the running cost at ``optimum_until``) and the gap ``J / J* - 1``
  (``J >= J*`` always: the law's zero-order-hold input is admissible for the segment problem);
* per level segment: 2 % settling from the switch and the residual (largest step-level
  ``|x3 - y_r|`` in the last 2 s); for a sine: ``max |e|`` and rms after 20 s of reference;
* peak ``|u|``, peak ``|x1|`` (the beam angle / cart-1 position), the chattering measure
  (total variation of ``u`` per second), divergence (status and time);
* observer errors over time where the law declares them (:func:`ocp_chained.laws.sliding.observer_errors`);
* a sample-time study: the same metrics at several ``h``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .analysis import chattering, segment_metrics, window_error
from .laws import applicable_laws, make_problem_law
from .laws.sliding import observer_errors
from .optimal import solve_optimal
from .sampled import SampledSimulator

__all__ = ["SampledComparison", "compare_sampled", "segment_problem", "sampled_metrics", "worst_tracking_error",
           "SAMPLE_TIMES"]

SAMPLE_TIMES = (1e-5, 1e-4, 1e-3)
TRACKING_AFTER = 20.0  # s of reference before the tracking window starts


def segment_problem(problem):
    """The problem cut to ``[t0, simulation.optimum_until]`` (same model, reference, cost).

    Raises
    ------
    ValueError
        Without ``simulation.optimum_until``.
    """
    until = problem.simulation.get("optimum_until")
    if until is None:
        raise ValueError("simulation.optimum_until: needed for the optimum of a sampled-data problem")
    return problem.with_overrides({"horizon.tf": until})


def sampled_metrics(problem, traj, optimal_cost=None):
    """Metrics of one :class:`~ocp_chained.sampled.SampledTrajectory` (see the module docstring).

    Returns
    -------
    dict
        JSON-ready: ``status, diverged_at, h, cost, segment_cost, gap, peak_u, peak_x1,
        chattering, segments`` and, for a sine reference, ``tracking_max, tracking_rms``;
        costs are ``None`` where the run diverged before their end.
    """
    p = problem
    ref = p.output_reference
    until = p.simulation.get("optimum_until")
    out = {"status": traj.status, "diverged_at": traj.diverged_at, "h": traj.h, "steps": traj.steps,
           "cost": float(traj.cost) if np.isfinite(traj.cost) else None}   # None: diverged
    seg_cost = None
    if until is not None and traj.t[-1] >= until - 1e-9:
        seg_cost = float(np.interp(until, traj.t, traj.running_cost))
    out["segment_cost"] = seg_cost   # None: diverged before the segment's end
    out["gap"] = None if optimal_cost is None or seg_cost is None else float(seg_cost / optimal_cost - 1.0)
    out["peak_u"] = [float(v) for v in traj.peak_u]
    out["peak_x1"] = float(np.abs(traj.x_peak[:, 0]).max())
    out["chattering"] = chattering(traj.total_variation, traj.t[-1] - traj.t[0]) if traj.t.size > 1 else 0.0
    out["segments"] = []
    if ref is not None:
        y, e_peak = traj.q[:, ref.state], traj.x_peak[:, ref.state]
        segs = [s for s in ref.segments(p.t0, p.tf) if s[0] > p.t0]
        out["segments"] = segment_metrics(traj.t, y, e_peak, segs)
        if ref.kind == "sine":
            a = ref.params["start"] + TRACKING_AFTER
            out["tracking_window"] = [a, p.tf]
            out["tracking_max"], out["tracking_rms"] = window_error(traj.t, traj.x[:, ref.state], e_peak, a, p.tf)
    return out


def worst_tracking_error(metrics):
    """The largest residual over the level segments of :func:`sampled_metrics`, or for a sine
    reference ``max |e|`` in its tracking window; ``None`` without either."""
    res = [s["residual"] for s in metrics["segments"] if s["residual"] is not None]
    return max(res) if res else metrics.get("tracking_max")


@dataclass
class SampledLawResult:
    """One law on a sampled-data problem.

    Attributes
    ----------
    law : FeedbackLaw
    trajectory : SampledTrajectory
    metrics : dict
        :func:`sampled_metrics`.
    observer_errors : ndarray (K, 4) or None
        ``(e2 - e2^, z2* - z2, eps1 - eps1^, x_re)`` on the trajectory's grid.
    """

    law: object
    trajectory: object
    metrics: dict
    observer_errors: np.ndarray | None = None


@dataclass
class SampledComparison:
    """Laws at the sample time ``h`` and the optimum on the first segment.

    Attributes
    ----------
    problem : Problem
    segment : Problem
        The problem on ``[t0, optimum_until]`` that the optimum solves.
    optimal : OptimalSolution
    laws : dict
        Name -> :class:`SampledLawResult`.
    sample_study : dict
        Law name -> {h: metrics} (:func:`sampled_metrics`) for each studied sample time.
    times : dict
        Wall-clock seconds of each stage.
    """

    problem: object
    segment: object
    optimal: object
    laws: dict
    sample_study: dict = field(default_factory=dict)
    times: dict = field(default_factory=dict)
    guess_law: str | None = None

    def summary(self):
        """The ``comparison.json`` content."""
        opt = self.optimal
        return {
            "problem": self.problem.name,
            "kind": "sampled",
            "optimal": {"cost": float(opt.cost), "status": opt.status, "iterations": int(opt.iterations),
                        "mesh": dict(opt.mesh), "horizon": [self.segment.t0, self.segment.tf],
                        "build_time_s": float(opt.build_time), "solve_time_s": float(opt.solve_time),
                        "convergence": opt.convergence, "guess": "default"},
            "laws": {name: dict(r.metrics, title=r.law.title, params=_jsonable(r.law.params))
                     for name, r in self.laws.items()},
            "sample_study": {name: {f"{h:g}": m for h, m in study.items()}
                             for name, study in self.sample_study.items()},
            "times": dict(self.times),
        }

    def arrays(self):
        """The ``comparison.npz`` content (optimum and law trajectories)."""
        opt = self.optimal
        out = {"optimal_t": opt.t, "optimal_x": opt.x, "optimal_u": opt.u}
        for name, r in self.laws.items():
            tr = r.trajectory
            out.update({f"{name}_t": tr.t, f"{name}_x": tr.x, f"{name}_u": tr.u, f"{name}_q": tr.q,
                        f"{name}_xhat": tr.xhat, f"{name}_running_cost": tr.running_cost,
                        f"{name}_x_peak": tr.x_peak})
            if r.observer_errors is not None:
                out[f"{name}_observer_errors"] = r.observer_errors
        return out

    def table_lines(self):
        """The text table the CLI prints."""
        opt, seg = self.optimal, self.segment
        lines = [f"{self.problem.name}: optimum on [{seg.t0:g}, {seg.tf:g}] s {opt.status}, J* = {opt.cost:.10g} "
                 f"({opt.mesh['scheme']} d = {opt.mesh['degree']}, N = {opt.mesh['N']})"]
        width = max([len(n) for n in self.laws] + [3])
        lines.append(f"  {'law':{width}s}  {'status':>14s}  {'J segment':>11s}  {'gap':>10s}  {'max resid.':>10s}  "
                     f"{'peak |u|':>9s}  {'TV(u)/s':>9s}")
        for name, r in self.laws.items():
            m = r.metrics
            status = m["status"] if m["diverged_at"] is None else f"diverged {m['diverged_at']:.3f}s"
            resid = worst_tracking_error(m)
            gap = f"{100 * m['gap']:+9.2f}%" if m["gap"] is not None else f"{'-':>10s}"
            cost = f"{m['segment_cost']:11.5g}" if m["segment_cost"] is not None else f"{'-':>11s}"
            resid = f"{resid:10.3g}" if resid is not None else f"{'-':>10s}"
            lines.append(f"  {name:{width}s}  {status:>14s}  {cost}  {gap}  {resid}  {max(m['peak_u']):9.3g}  "
                         f"{m['chattering']:9.3g}")
        return lines


def _jsonable(params):
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()}


def compare_sampled(problem, laws=None, solver="default", progress=None, checks=True,
                    sample_times=SAMPLE_TIMES, **solve_options):
    """Compare laws on a sampled-data problem with the optimum on its first segment.

    Parameters
    ----------
    problem : Problem
        With ``[simulation] integrator = "fixed"`` and ``optimum_until``.
    laws : list of str, optional
        Default: every registered law that applies.
    solver : str
        Solver preset of the optimum.
    progress : callable, optional
        Called with a one-line message per stage.
    checks : bool
        Mesh-convergence check of the optimum (bisected meshes).
    sample_times : sequence of float
        Sample times of the study (empty: none); the problem's own ``h`` is always run.
    **solve_options
        Passed to :func:`ocp_chained.solve_optimal`.

    Returns
    -------
    SampledComparison
    """
    say = progress or (lambda msg: None)
    names = list(applicable_laws(problem) if laws is None else laws)
    if not names:
        raise ValueError(f"--laws: no registered law applies to problem {problem.name!r}")
    seg = segment_problem(problem)
    built = [make_problem_law(n, problem) for n in names]
    times, results, study = {}, {}, {}
    for law in built:
        say(f"law {law.name}: sampled-data loop at h = {problem.simulation['h']:g} s")
        t0 = time.perf_counter()
        traj = SampledSimulator(problem, law).run()
        errs = None
        if law.observer is not None and law.observer.errors is not None:
            fn = observer_errors(law).map(traj.t.size)
            errs = np.array(fn(traj.t.reshape(1, -1), traj.x.T, traj.xhat.T)).T
        results[law.name] = (law, traj, errs)
        times[f"{law.name}_s"] = time.perf_counter() - t0
    say(f"optimum on [{seg.t0:g}, {seg.tf:g}] s: direct collocation + Ipopt")
    t0 = time.perf_counter()
    optimal = solve_optimal(seg, solver=solver, convergence=checks, **solve_options)
    times["optimal_s"] = time.perf_counter() - t0
    out = {name: SampledLawResult(law, traj, sampled_metrics(problem, traj, optimal.cost), errs)
           for name, (law, traj, errs) in results.items()}
    for law in built:
        study[law.name] = {}
        for h in sample_times:
            if abs(h - problem.simulation["h"]) <= 1e-15:
                study[law.name][h] = out[law.name].metrics
                continue
            say(f"law {law.name}: sample-time study, h = {h:g} s")
            t0 = time.perf_counter()
            traj = SampledSimulator(problem, law, h=h).run()
            study[law.name][h] = sampled_metrics(problem, traj, optimal.cost)
            times[f"{law.name}_h{h:g}_s"] = time.perf_counter() - t0
    return SampledComparison(problem, seg, optimal, out, study, times)
