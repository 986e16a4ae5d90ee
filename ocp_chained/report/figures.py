"""Figures of the optimality-comparison report (matplotlib, deterministic PNG).

Figures are made as ``matplotlib.figure.Figure`` objects rendered by the Agg canvas, not
through pyplot, so building a report changes no global matplotlib state (backend, open
figures) of the caller.

Each figure is a :class:`Figure` with a key, a title, a caption saying what to look for,
the source-paper figure it reproduces (if any) and the PNG bytes. PNGs carry no software or date
metadata, so the same comparison gives byte-identical files.
"""
from __future__ import annotations

import io
from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.figure import Figure as _MplFigure
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator

from ..analysis import running_cost_history
from ..models.second_order import ppr_lbar
from .physical import physical_path
from ..parallel import forked
from .render import thin

DPI = 110
OPT_STYLE = {"color": "black", "lw": 2.2, "alpha": 0.55, "label": "optimum"}


@dataclass(frozen=True)
class Figure:
    """One report figure: ``key`` (file stem), ``title``, ``caption``, ``source`` (the paper
    figure it reproduces, e.g. ``"[NearOpt] Fig. 1e"``, or ``""``) and ``png``."""

    key: str
    title: str
    caption: str
    source: str
    png: bytes


def _subplots(nrows=1, ncols=1, figsize=(9, 3.6), **kw):
    fig = _MplFigure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_label(value, _pos=None):
    """A log axis's tick label as plain text: ``10⁻⁵`` (no mathtext, which is slow to lay out)."""
    if not value > 0:
        return ""
    exponent = np.log10(value)
    if abs(exponent - round(exponent)) < 1e-9:
        return "10" + str(int(round(exponent))).translate(_SUPERSCRIPT)
    return f"{value:.3g}"


MARGINS_IN = {"left": 0.95, "right": 0.2, "bottom": 0.55, "top": 0.42, "wspace": 1.0, "hspace": 0.22}
"""The page's figure margins in inches: room for tick labels of up to about seven characters
and an axis label on the left and below, a title above, the next column's labels between
columns; rows share their x axis (no tick labels between them)."""


def _layout(fig):
    """Fixed margins (:data:`MARGINS_IN`) for the subplot grid of ``fig``.

    ``tight_layout`` measures every text of the figure first, about 40 % of its drawing time;
    the page's figures are few shapes with short labels, so fixed margins do (a test checks
    that no text leaves the figure and that no two axes overlap on the built-in problems)."""
    w, h = fig.get_size_inches()
    rows, cols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry()
    m = MARGINS_IN
    width = (w - m["left"] - m["right"] - (cols - 1) * m["wspace"]) / cols
    height = (h - m["bottom"] - m["top"] - (rows - 1) * m["hspace"]) / rows
    fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w, bottom=m["bottom"] / h,
                        top=1 - m["top"] / h, wspace=m["wspace"] / width, hspace=m["hspace"] / height)


def _finish(fig, ax, xlabel, ylabel, title, log=False, ncol=1, render=_png):
    """Labels, grid, legend and layout of a one-axis figure; returns ``render(fig)`` (its PNG)."""
    if log:
        ax.yaxis.set_major_formatter(FuncFormatter(_power_label))
        ax.yaxis.set_minor_formatter(NullFormatter())
        low, high = ax.get_ylim()
        if low > 0 and np.log10(high / low) > 6:  # many decades: minor ticks are clutter (and slow)
            ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both" if log else "major")
    ax.legend(fontsize=8, ncol=ncol)
    ax.set_title(title)
    _layout(fig)
    return render(fig)


def _colors(names):
    cycle = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    return {name: cycle[i % len(cycle)] for i, name in enumerate(names)}


def _pixels(ax):
    """About the width of the axes in pixels (what a line can show)."""
    return max(100, int(ax.figure.get_figwidth() * DPI))


def _law_lines(ax, comp, get, colors, optimum=None):
    if optimum is not None:
        ax.plot(*thin(*optimum, _pixels(ax)), **OPT_STYLE)
    for name, res in comp.laws.items():
        t, y = get(res)
        ax.plot(*thin(t, y, _pixels(ax)), color=colors[name], lw=1.2, label=name)


def errors_figure(comp, colors, render=_png):
    p, opt = comp.problem, comp.optimal
    n = p.nx
    cols = 2 if n > 3 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = _subplots(rows, cols, figsize=(9, 1.9 * rows + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.set_visible(False)
            continue
        _law_lines(ax, comp, lambda r, i=i: (r.trajectory.t, r.trajectory.x[:, i]), colors,
                   (opt.t, opt.x[:, i]))
        ax.set_ylabel(p.state_names[i])
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8, ncol=3)
    for ax in axes[-1]:
        ax.set_xlabel("t")
    fig.suptitle("Tracking errors" if p.is_tracking else "States")
    _layout(fig)
    return render(fig)


def controls_figure(comp, colors, render=_png):
    p, opt = comp.problem, comp.optimal
    fig, axes = _subplots(p.nu, 1, figsize=(9, 2.2 * p.nu + 0.6), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        _law_lines(ax, comp, lambda r, j=j: (r.trajectory.t, r.trajectory.u[:, j]), colors,
                   (opt.t, opt.u[:, j]))
        ax.set_ylabel(p.input_names[j])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel("t")
    fig.suptitle("Feedback controls" + (" v = u - u_d" if p.is_tracking else ""))
    _layout(fig)
    return render(fig)


def residue_figure(comp, colors, render=_png):
    fig, ax = _subplots(figsize=(9, 3.6))
    for name, res in comp.laws.items():
        e2 = np.sum(res.residue ** 2, axis=1)
        ax.semilogy(*thin(res.trajectory.t, np.maximum(e2, 1e-30), _pixels(ax)), color=colors[name], lw=1.2,
                    label=name)
    return _finish(fig, ax, "t", "||E(t)||²", "Optimality residue with λ = P(t) x", log=True, render=render)


def cost_figure(comp, colors, render=_png):
    opt = comp.optimal
    fig, ax = _subplots(figsize=(9, 3.6))
    _law_lines(ax, comp, lambda r: (r.trajectory.t, r.trajectory.running_cost), colors,
               (opt.t, running_cost_history(comp.problem, opt.t, opt.x, opt.u)))
    return _finish(fig, ax, "t", "½∫₀ᵗ (x'Qx + u'Ru)", "Accumulated running cost", render=render)


def riccati_figure(comp, eigen, render=_png):
    p = comp.problem
    t, eig = eigen
    fig, ax = _subplots(figsize=(9, 3.4))
    for k in range(eig.shape[1]):
        ax.semilogy(t, eig[:, k], lw=1.2, label=f"λ{k + 1}")
    return _finish(fig, ax, "t", "eigenvalues of P(t)",
                   "Riccati solution of the nominal linear error system", log=True, ncol=p.nx, render=render)


def ucc_figure(ucc, render=_png):
    fig, ax = _subplots(figsize=(9, 3.4))
    ax.semilogy(ucc.t, ucc.lambda_min, lw=1.4, label="λ_min W_c(t, t+δ)")
    ax.semilogy(ucc.t, ucc.lambda_max, lw=1.0, ls="--", label="λ_max W_c(t, t+δ)")
    return _finish(fig, ax, "t", None, f"Controllability Gramian over windows δ = {ucc.window:g} ({ucc.verdict})", log=True,
                   render=render)


def car_path_figure(comp, colors, render=_png):
    p, opt = comp.problem, comp.optimal
    fig, ax = _subplots(figsize=(7.5, 5.5))
    ref = p.reference_state(np.linspace(p.t0, p.tf, 800))
    ax.plot(ref[:, 0], ref[:, 1], color="black", lw=1.6, label="reference")
    xo = physical_path(p, opt.t, opt.x, p.reference_state(opt.t))
    ax.plot(xo[:, 0], xo[:, 1], **{**OPT_STYLE, "lw": 1.6})
    for name, res in comp.laws.items():
        tr = res.trajectory
        xp = physical_path(p, tr.t, tr.x, tr.xd)
        ax.plot(xp[:, 0], xp[:, 1], color=colors[name], lw=1.1, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, "x_c", "y_c", "Guide-point path in the plane", render=render)


def ppr_snapshots_figure(comp, name, render=_png):
    p = comp.problem
    tr = comp.laws[name].trajectory
    lbar = _ppr_lbar(p)
    fig, ax = _subplots(figsize=(8, 5))
    qd = physical_path(p, tr.t, np.zeros_like(tr.x), tr.xd)
    ax.plot(qd[:, 0], qd[:, 1], color="black", lw=1.0, ls="--", label="reference joint path")
    ts = np.arange(tr.t[0], min(tr.t[-1], tr.t[0] + 8.0) + 1e-9, 0.25)
    at = lambda a: np.array([np.interp(ts, tr.t, col) for col in a.T]).T  # noqa: E731
    q = physical_path(p, ts, at(tr.x), at(tr.xd))
    for rx, ry, th in q[:, :3]:
        ax.plot([rx, rx + lbar * np.cos(th)], [ry, ry + lbar * np.sin(th)], color="tab:blue", lw=1)
        ax.plot(rx, ry, "o", mfc="none", color="tab:blue", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, "x", "y", f"{name}: third joint (circle) and link 3, every 0.25 s on [0, 8] s",
                   render=render)


def ppr_coordinates_figure(comp, name, mechanical, render=_png):
    p = comp.problem
    tr = comp.laws[name].trajectory
    fig, (a1, a2) = _subplots(2, 1, figsize=(9, 5.4), sharex=True)
    styles = ("-", "--", "-.")
    if mechanical:
        q = physical_path(p, tr.t, tr.x, tr.xd)
        tau = physical_path(p, tr.t, tr.x, tr.xd, u=tr.u)
        for k, lab in enumerate(("r_x", "r_y", "θ")):
            a1.plot(tr.t, q[:, k], ls=styles[k], label=lab)
        for k, lab in enumerate(("τ_x", "τ_y")):
            a2.plot(tr.t, tau[:, k], ls=styles[k], label=lab)
        a1.set_title(f"{name}: mechanical coordinates (27) and torques")
    else:
        x = tr.x + tr.xd
        ud = p.reference.ud_values(tr.t)
        for k, lab in enumerate(("x1", "x2", "x3")):
            a1.plot(tr.t, x[:, 2 * k], ls=styles[k], label=lab)
        for k, lab in enumerate(("u1", "u2")):
            a2.plot(tr.t, ud[:, k] + tr.u[:, k], ls=styles[k], label=lab)
        a1.set_title(f"{name}: second-order chained coordinates (32) and inputs")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
    a2.set_xlabel("t")
    _layout(fig)
    return render(fig)


def observer_figure(comp, colors, render=_png):
    fig, ax = _subplots(figsize=(9, 3.4))
    for name, res in comp.laws.items():
        if res.law.observer is None:
            continue
        tr = res.trajectory
        err = np.linalg.norm(tr.x[:, 1:] - tr.xhat, axis=1)
        ax.semilogy(*thin(tr.t, np.maximum(err, 1e-30), _pixels(ax)), color=colors[name], lw=1.2, label=name)
    return _finish(fig, ax, "t", "||z - ẑ||", "Observer estimation error", log=True, render=render)


def riccati_eigenvalues(comp, num=600):
    """``(t, eig)``: the eigenvalues of ``P(t)`` at ``num`` times on the horizon."""
    p = comp.problem
    t = np.linspace(p.t0, p.tf, num)
    return t, np.linalg.eigvalsh(np.asarray(comp.riccati.P(t)).reshape(t.size, p.nx, p.nx))


def _ppr_lbar(problem):
    return ppr_lbar(**problem.physical.params)


def build_figures(comp, eigen, ucc=None, workers=None):
    """All figures of a comparison, in report order, drawn by ``workers`` processes
    (:func:`~ocp_chained.parallel.forked`: Agg is deterministic and the PNGs carry no date,
    so the bytes are the same for any number).

    ``eigen`` is ``(t, eigenvalues of P(t))`` on the horizon (:func:`riccati_eigenvalues`).
    """
    specs = figure_specs(comp, eigen, ucc)
    pngs = forked([lambda draw=draw: draw(_png) for *_, draw in specs], workers)
    return [Figure(key, title, caption, source, png) for (key, title, caption, source, _), png in zip(specs, pngs)]


def figure_specs(comp, eigen, ucc=None):
    """The figures of a comparison, undrawn: ``(key, title, caption, source, draw)`` in report
    order, where ``draw(render)`` makes the matplotlib figure and returns ``render(figure)``
    (:func:`build_figures` renders PNGs; ``Comparison.plot`` returns the figure itself)."""
    p = comp.problem
    colors = _colors(list(comp.laws))
    chained = p.model.kind == "chained" and p.is_tracking
    source_err = "[NearOpt] Fig. 1a/1c, 2a" if chained else ""
    figs = [
        ("errors", "Tracking errors against time",
         "Each state of the error system under each law (thin) and along the true optimum "
         "(thick grey). A law close to optimal follows the grey curve.", source_err,
         lambda r: errors_figure(comp, colors, render=r)),
        ("controls", "Controls against time",
         "The feedback part of the input. Differences here are where a law spends more "
         "control effort than the optimum.", "[NearOpt] Fig. 1b/1d" if chained else "",
         lambda r: controls_figure(comp, colors, render=r)),
        ("residue", "Optimality residue ||E(t)||²",
         "How far λ = P(t)x is from satisfying the costate equation under each law (zero "
         "along the optimum of the linear problem). Log scale.",
         "[NearOpt] Fig. 1e" if chained else "", lambda r: residue_figure(comp, colors, render=r)),
        ("cost", "Accumulated running cost",
         "Where each law's cost is incurred; the vertical distance to the grey curve at the "
         "end is the gap to the optimum.", "", lambda r: cost_figure(comp, colors, render=r)),
    ]
    if p.physical is not None and p.physical.kind == "car_like":
        figs.append(("path", "Path in the plane",
                     "The car's guide point (x_c, y_c) = (x1, x2) under each law, the optimum "
                     "and the reference (black).", "[NearOpt] Fig. 1f",
                     lambda r: car_path_figure(comp, colors, render=r)))
    if any(r.law.observer is not None for r in comp.laws.values()):
        figs.append(("observer", "Observer error",
                     "Norm of the estimation error of the LTV observer (58)-(60).",
                     "[NearOpt] Fig. 2d", lambda r: observer_figure(comp, colors, render=r)))
    if p.physical is not None and p.physical.kind == "ppr":
        name = "backstepping" if "backstepping" in comp.laws else next(iter(comp.laws))
        figs += [
            ("ppr_motion", "Motion of the third joint and link",
             "Snapshots every 0.25 s of joint 3 (circle) and link 3 (to its centre of "
             "percussion) under the law, with the reference joint path.", "[Aneke 2003] Fig. 2",
             lambda r: ppr_snapshots_figure(comp, name, render=r)),
            ("ppr_mechanical", "Mechanical coordinates and torques",
             "r_x, r_y, θ and the actuator forces τ_x, τ_y from the feedback map (30).",
             "[Aneke 2003] Fig. 3", lambda r: ppr_coordinates_figure(comp, name, True, render=r)),
            ("ppr_chained", "Second-order chained coordinates and inputs",
             "x1, x2, x3 and u1, u2 of the chained form (32).", "[Aneke 2003] Fig. 4",
             lambda r: ppr_coordinates_figure(comp, name, False, render=r)),
        ]
    figs.append(("riccati", "Eigenvalues of the Riccati solution P(t)",
                 "The weight of the costate parametrisation λ = P(t)x used by the residue "
                 "(and by the [NearOpt] laws).", "", lambda r: riccati_figure(comp, eigen, render=r)))
    if ucc is not None:
        figs.append(("ucc", "Uniform complete controllability",
                     "Smallest and largest eigenvalue of the controllability Gramian of the "
                     "nominal linear system over sliding windows; a downward trend of λ_min "
                     "means controllability is not uniform.", "", lambda r: ucc_figure(ucc, render=r)))
    return figs
