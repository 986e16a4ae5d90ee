"""Report pieces for robust hybrid laws ([Xi 2003]) and problems with an ``[uncertainty]`` box.

Chosen by what the comparison declares, not by problem name: the figures on hybrid laws
appear when a compared law is a :class:`~ocp_chained.laws.HybridLaw`; the robustness heat
maps when the problem's ``[uncertainty]`` table has (at least) two scalar ranges.

* ``log |x(t)|`` of each hybrid law for four true plants of the box (the problem's own, the
  two anti-corners ``(min, max)``, ``(max, min)`` and the geometric centre; for the unicycle
  box ``[0.5, 2]^2`` these are the four plants of the reconstruction's table), switching
  times marked;
* ``V(t)``, the law's Lyapunov function per mode (non-increasing in the regulator phase);
* the path in the plane of the first two states, law against optimum;
* ``|u_j(t)|`` on a log scale, law against optimum (the price of robustness is here);
* heat maps over the box: ``log10 |x(T)|`` and ``log10 (J / J*)`` per true plant.
"""
from __future__ import annotations

import html
import math

import numpy as np

from ..laws import HybridLaw
from ..robustness import box_grid, robustness
from ..simulate import Simulator
from .figures import OPT_STYLE, Figure, _colors, _finish, _png, _subplots

__all__ = ["hybrid_laws", "robustness_for_report", "switching_figures", "switching_section"]


def hybrid_laws(comp):
    """The compared laws that are hybrid (have modes) with a Lyapunov function per mode, in order."""
    return {n: r for n, r in comp.laws.items() if isinstance(r.law, HybridLaw) and r.law.lyapunov}


def _scalar_ranges(problem):
    return {k: v for k, v in (problem.uncertainty or {}).items() if isinstance(v[0], float)}


def _plants(problem):
    """Four true plants of a two-parameter box (see the module docstring)."""
    ranges = _scalar_ranges(problem)
    if len(ranges) != 2:
        return []
    (a, (alo, ahi)), (b, (blo, bhi)) = ranges.items()
    plant = problem.physical if problem.physical is not None else problem.model
    own = (plant.params[a], plant.params[b])
    pts = [own, (alo, bhi), (ahi, blo), (math.sqrt(alo * ahi), math.sqrt(blo * bhi))]
    return [dict(zip((a, b), p)) for p in dict.fromkeys(pts)]


def robustness_for_report(comp, points=11):
    """The robustness grid of the cheapest hybrid law over the box (``None`` if it does not apply)."""
    laws = hybrid_laws(comp)
    if not laws or len(_scalar_ranges(comp.problem)) != 2:
        return None
    res = min(laws.values(), key=lambda r: r.metrics.cost)
    return robustness(comp.problem, res.law, box_grid(comp.problem, points))


def _with(problem, params):
    table = "physical" if problem.physical is not None else "model"
    over = {f"{table}.params.{k}": float(v) for k, v in params.items()}
    return problem.with_overrides(over)


def _label(params):
    return ", ".join(f"{k}* = {v:.3g}" for k, v in params.items())


def plants_figure(comp, name):
    res = comp.laws[name]
    fig, ax = _subplots(figsize=(9, 3.8))
    for params in _plants(comp.problem):
        tr = Simulator(_with(comp.problem, params), res.law).run()
        line, = ax.semilogy(tr.t, np.maximum(np.linalg.norm(tr.x, axis=1), 1e-300), lw=1.2,
                            label=_label(params))
        for ts in tr.switch_times:
            ax.axvline(ts, color=line.get_color(), ls=":", lw=1)
    return _finish(fig, ax, "t", "|x(t)|", f"{name}: |x(t)| for four true plants (dotted: t_s)", log=True)


def lyapunov_figure(comp, colors):
    fig, ax = _subplots(figsize=(9, 3.6))
    for name, res in hybrid_laws(comp).items():
        tr, lyap = res.trajectory, res.law.lyapunov
        plan = [(m, a) for m, a in zip(tr.modes, (tr.t[0],) + tr.switch_times)]
        V = np.full(tr.t.size, np.nan)
        for k, (mode, a) in enumerate(plan):
            b = plan[k + 1][1] if k + 1 < len(plan) else np.inf
            sel = (tr.t >= a) & (tr.t < b) if b < np.inf else tr.t >= a
            V[sel] = np.array(lyap[mode].map(int(sel.sum()))(tr.t[sel].reshape(1, -1), tr.x[sel].T)).ravel()
        ax.semilogy(tr.t, np.maximum(V, 1e-300), color=colors[name], lw=1.2, label=name)
        for ts in tr.switch_times:
            ax.axvline(ts, color=colors[name], ls=":", lw=1)
    return _finish(fig, ax, "t", "V(t)", "Lyapunov function of each mode (dotted: switching time)", log=True)


def path_figure(comp, colors):
    p, opt = comp.problem, comp.optimal
    fig, ax = _subplots(figsize=(7.5, 5.5))
    ax.plot(opt.x[:, 0], opt.x[:, 1], **OPT_STYLE)
    for name, res in comp.laws.items():
        ax.plot(res.trajectory.x[:, 0], res.trajectory.x[:, 1], color=colors[name], lw=1.1, label=name)
    ax.plot(*p.x0[:2], "ko", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, p.state_names[0], p.state_names[1], "Path in the plane, law against optimum")


def inputs_figure(comp, colors):
    p, opt = comp.problem, comp.optimal
    fig, axes = _subplots(p.nu, 1, figsize=(9, 2.3 * p.nu + 0.6), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.semilogy(opt.t, np.maximum(np.abs(opt.u[:, j]), 1e-300), **OPT_STYLE)
        for name, res in comp.laws.items():
            tr = res.trajectory
            ax.semilogy(tr.t, np.maximum(np.abs(tr.u[:, j]), 1e-300), color=colors[name], lw=1.1, label=name)
        ax.set_ylabel(f"|{p.input_names[j]}|")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("t")
    fig.suptitle("Inputs, log scale: law against optimum")
    fig.tight_layout()
    return _png(fig)


def heatmap_figure(grid):
    (a, b), (va, vb) = grid.names, grid.values
    fig, axes = _subplots(1, 2, figsize=(10, 4.2))
    panels = ((np.log10(np.maximum(grid.final_error, 1e-300)), "log10 |x(T)|"),
              (np.log10(1 + grid.gap), "log10 J/J*"))
    for ax, (data, title) in zip(axes, panels):
        im = ax.pcolormesh(vb, va, data, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax)
        ax.set_xlabel(f"{b}*")
        ax.set_ylabel(f"{a}*")
        ax.set_title(title)
    point, _ = grid.worst()
    axes[0].plot(point[b], point[a], "rx", ms=9)
    fig.suptitle(f"{grid.law} over the uncertainty box (x: worst |x(T)|)")
    fig.tight_layout()
    return _png(fig)


def switching_figures(comp, grid=None):
    """The family's figures (empty when no law is hybrid)."""
    laws = hybrid_laws(comp)
    if not laws:
        return []
    colors = _colors(list(comp.laws))
    figs = []
    if _plants(comp.problem):
        name = min(laws, key=lambda n: laws[n].metrics.cost)
        figs.append(Figure("plants", "Convergence for four true plants",
                           "log |x(t)| of the law, built once from the box, against plants with "
                           "different true parameters; dotted lines mark the switching time t_s. "
                           "Below about 1e-12 (the integrator's absolute tolerance) the curves are "
                           "integration noise.",
                           "[Xi 2003] ex. (21), reconstructed table", plants_figure(comp, name)))
    figs += [
        Figure("lyapunov", "Lyapunov function V(t)",
               "V = |z|²/2 of the scaled backstepping coordinates of the active mode; it may jump "
               "at the switch and is non-increasing in the regulator phase. z1 = x1/u0 is a ratio of "
               "two vanishing numbers: where x1 reaches the integrator's absolute tolerance (1e-12) "
               "V shows a noise floor instead of its decay.", "",
               lyapunov_figure(comp, colors)),
        Figure("plane", "Path in the plane",
               "The first two states under each law and along the optimum (grey); the dot is the start.",
               "", path_figure(comp, colors)),
        Figure("inputs_log", "Input magnitudes (log scale)",
               "|u_j(t)| of each law and of the optimum: the robust gains are sized for the worst "
               "plant of the box, which the optimum, knowing the plant, does not need.", "",
               inputs_figure(comp, colors)),
    ]
    if grid is not None:
        figs.append(Figure("robustness", "Robustness over the uncertainty box",
                           "Final error and cost ratio to each plant's own optimum, per true plant of "
                           "the box; the red cross is the worst final error.", "", heatmap_figure(grid)))
    return figs


def _fmt(v):
    return f"{v:.3g}"


def switching_section(comp, grid=None):
    """HTML: the price of robustness in plain numbers, warnings, and the robustness grid."""
    laws = hybrid_laws(comp)
    parts = [f'<p class="bad">Warning: {html.escape(w)}.</p>' for w in comp.warnings]
    o = comp.optimal
    x_opt = float(np.linalg.norm(o.x[-1]))
    for name, res in laws.items():
        m, tr = res.metrics, res.trajectory
        ratio = m.cost / o.cost
        ts = (f"; it switches at t_s = {', '.join(_fmt(t) for t in tr.switch_times)}"
              if tr.switch_times else "")
        parts.append(
            f"<b>{html.escape(name)}</b> reaches |x({_fmt(comp.problem.tf)})| = {_fmt(m.final_error)} "
            f"(rate {_fmt(m.rate)}) but spends {_fmt(ratio)} × the optimal cost ({_fmt(m.cost)} against "
            f"J* = {_fmt(o.cost)}, whose final state is {_fmt(x_opt)} away from the origin); its peak "
            f"input is {_fmt(m.peak_input)} against {_fmt(float(np.linalg.norm(o.u, axis=1).max()))} "
            f"for the optimum{ts}. That is the price of a law built from the box alone: the "
            "optimum knows the true plant.")
    if grid is not None:
        point, err = grid.worst()
        verdict = "every point converges" if grid.converged.all() else \
            f"{int((~grid.converged).sum())} of {grid.converged.size} points do not converge"
        parts.append(
            f"Over the {' × '.join(str(v.size) for v in grid.values)} grid of true "
            f"{', '.join(n + '*' for n in grid.names)} in the box, {verdict} "
            f"(|x(T)| &lt; {grid.tol:g}); the worst point is {html.escape(_label(point))} with "
            f"|x(T)| = {_fmt(err)}; J/J* ranges over [{_fmt(np.nanmin(grid.gap) + 1)}, "
            f"{_fmt(np.nanmax(grid.gap) + 1)}].")
    if comp.residue_note:
        parts.append(f"The residue columns are not shown: {html.escape(comp.residue_note)}.")
    if not parts:
        return ""
    return ('<section id="robustness" class="summary"><h2>Price of robustness</h2><p>'
            + "</p><p>".join(parts) + "</p></section>")
