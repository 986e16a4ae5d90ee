"""Figures of the optimality-comparison report (matplotlib, deterministic PNG).

Figures are made as ``matplotlib.figure.Figure`` objects rendered by the Agg canvas, not
through pyplot, so building a report changes no global matplotlib state (backend, open
figures) of the caller.

Each figure is a :class:`Figure` with a key, a title, a caption saying what to look for,
the source-paper figure it reproduces (if any) and the PNG bytes. PNGs carry no software or date
metadata, so the same comparison gives byte-identical files.
"""
from __future__ import annotations

import contextlib
import contextvars
import io
from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.figure import Figure as _MplFigure
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator

from ..arguments import as_choice
from ..compare import riccati_eigenvalues  # noqa: F401 - the figures' eigenvalues, computed with the results
from ..parallel import forked
from .figure_data import FigureData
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

    @property
    def vector(self):
        """The same figure as SVG or PDF bytes (drawn from the same matplotlib figure as
        ``png``) when it was rendered inside :func:`figure_format`, else ``None``."""
        return getattr(self.png, "vector", None)

    @property
    def vector_format(self):
        """``"svg"`` or ``"pdf"`` with :attr:`vector`, else ``None``."""
        return getattr(self.png, "vector_format", None)


FIGURE_FORMATS = ("png", "svg", "pdf")
"""The formats of ``ocp-chained report --figure-format``."""

_FORMAT = contextvars.ContextVar("ocp_chained_figure_format", default="png")


class Rendered(bytes):
    """A figure's PNG bytes that also carry its SVG or PDF rendering (``vector``,
    ``vector_format``): the same matplotlib figure saved twice, so both show the same artists."""

    def __new__(cls, png, vector, vector_format):
        obj = super().__new__(cls, png)
        obj.vector, obj.vector_format = vector, vector_format
        return obj

    def __reduce__(self):  # (results of forked workers travel pickled)
        return (Rendered, (bytes(self), self.vector, self.vector_format))


@contextlib.contextmanager
def figure_format(fmt="png"):
    """Within the block, every report figure rendered (:func:`_png`) also carries its ``fmt``
    rendering (``"svg"`` or ``"pdf"``; ``"png"``: nothing more), as :class:`Rendered` bytes.

    Parameters
    ----------
    fmt : {"png", "svg", "pdf"}

    Raises
    ------
    ValueError
        ``"figure_format: ..."`` for another format.
    """
    as_choice(fmt, "figure_format", FIGURE_FORMATS)
    token = _FORMAT.set(fmt)
    try:
        yield
    finally:
        _FORMAT.reset(token)


def _vector(fig, fmt):
    """``fig`` as deterministic SVG or PDF bytes (no date, fixed SVG ids)."""
    buf = io.BytesIO()
    meta = {"Date": None} if fmt == "svg" else {"CreationDate": None, "Producer": None}
    with matplotlib.rc_context({"svg.hashsalt": "ocp_chained", "svg.fonttype": "path"}):
        fig.savefig(buf, format=fmt, dpi=DPI, metadata={**meta, "Creator": None})
    return buf.getvalue()


def _subplots(nrows=1, ncols=1, figsize=(9, 3.6), **kw):
    fig = _MplFigure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def _png(fig):
    """``fig`` as PNG bytes; inside :func:`figure_format` ``("svg")`` or ``("pdf")``, a
    :class:`Rendered` that also holds that rendering of the same figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    fmt = _FORMAT.get()
    return buf.getvalue() if fmt == "png" else Rendered(buf.getvalue(), _vector(fig, fmt), fmt)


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
    for name, run in comp.laws.items():
        t, y = get(run)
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
        _law_lines(ax, comp, lambda r, i=i: (r.t, r.x[:, i]), colors,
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
        _law_lines(ax, comp, lambda r, j=j: (r.t, r.u[:, j]), colors,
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
    for name, run in comp.laws.items():
        ax.semilogy(*thin(run.t, np.maximum(run.residue_norm2, 1e-30), _pixels(ax)), color=colors[name], lw=1.2,
                    label=name)
    return _finish(fig, ax, "t", "||E(t)||²", "Optimality residue with λ = P(t) x", log=True, render=render)


def cost_figure(comp, colors, render=_png):
    opt = comp.optimal
    fig, ax = _subplots(figsize=(9, 3.6))
    _law_lines(ax, comp, lambda r: (r.t, r.running_cost), colors, (opt.t, opt.running_cost))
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
    fig, ax = _subplots(figsize=(7.5, 5.5))
    ref, xo = comp.path.reference, comp.path.optimal
    ax.plot(ref[:, 0], ref[:, 1], color="black", lw=1.6, label="reference")
    ax.plot(xo[:, 0], xo[:, 1], **{**OPT_STYLE, "lw": 1.6})
    for name, run in comp.laws.items():
        ax.plot(run.path[:, 0], run.path[:, 1], color=colors[name], lw=1.1, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, "x_c", "y_c", "Guide-point path in the plane", render=render)


def ppr_snapshots_figure(comp, name, render=_png):
    ppr = comp.ppr
    lbar = ppr.lbar
    fig, ax = _subplots(figsize=(8, 5))
    qd = ppr.reference_path
    ax.plot(qd[:, 0], qd[:, 1], color="black", lw=1.0, ls="--", label="reference joint path")
    for rx, ry, th in ppr.snapshots:
        ax.plot([rx, rx + lbar * np.cos(th)], [ry, ry + lbar * np.sin(th)], color="tab:blue", lw=1)
        ax.plot(rx, ry, "o", mfc="none", color="tab:blue", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    return _finish(fig, ax, "x", "y", f"{name}: third joint (circle) and link 3, every 0.25 s on [0, 8] s",
                   render=render)


def ppr_coordinates_figure(comp, name, mechanical, render=_png):
    ppr = comp.ppr
    fig, (a1, a2) = _subplots(2, 1, figsize=(9, 5.4), sharex=True)
    styles = ("-", "--", "-.")
    if mechanical:
        for k, lab in enumerate(("r_x", "r_y", "θ")):
            a1.plot(ppr.t, ppr.q[:, k], ls=styles[k], label=lab)
        for k, lab in enumerate(("τ_x", "τ_y")):
            a2.plot(ppr.t, ppr.tau[:, k], ls=styles[k], label=lab)
        a1.set_title(f"{name}: mechanical coordinates (27) and torques")
    else:
        for k, lab in enumerate(("x1", "x2", "x3")):
            a1.plot(ppr.t, ppr.chained_x[:, k], ls=styles[k], label=lab)
        for k, lab in enumerate(("u1", "u2")):
            a2.plot(ppr.t, ppr.chained_u[:, k], ls=styles[k], label=lab)
        a1.set_title(f"{name}: second-order chained coordinates (32) and inputs")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
    a2.set_xlabel("t")
    _layout(fig)
    return render(fig)


def observer_figure(comp, colors, render=_png):
    fig, ax = _subplots(figsize=(9, 3.4))
    for name, run in comp.laws.items():
        if run.observer_error is None:
            continue
        ax.semilogy(*thin(run.t, np.maximum(run.observer_error, 1e-30), _pixels(ax)), color=colors[name], lw=1.2,
                    label=name)
    return _finish(fig, ax, "t", "||z - ẑ||", "Observer estimation error", log=True, render=render)


def build_figures(comp, eigen=None, ucc=None, workers=None):
    """All figures of a comparison, in report order, drawn by ``workers`` processes
    (:func:`~ocp_chained.parallel.forked`: Agg is deterministic and the PNGs carry no date,
    so the bytes are the same for any number).

    ``comp``, ``eigen`` and ``ucc`` as :func:`figure_specs` takes them (``eigen``: ``(t,
    eigenvalues of P(t))`` on the horizon, :func:`riccati_eigenvalues`, with a live comparison).
    """
    specs = figure_specs(comp, eigen, ucc)
    pngs = forked([lambda draw=draw: draw(_png) for *_, draw in specs], workers)
    return [Figure(key, title, caption, source, png) for (key, title, caption, source, _), png in zip(specs, pngs)]


def figure_specs(comp, eigen=None, ucc=None):
    """The figures of a comparison, undrawn: ``(key, title, caption, source, draw)`` in report
    order, where ``draw(render)`` makes the matplotlib figure and returns ``render(figure)``
    (:func:`build_figures` renders PNGs; ``Comparison.plot`` returns the figure itself).

    Parameters
    ----------
    comp : Comparison or FigureData
        A live comparison (read through :meth:`FigureData.of
        <ocp_chained.report.figure_data.FigureData.of>`, which computes its ``plot.*``
        arrays) or the figure data of a saved one; the figures read only the data.
    eigen : tuple, optional
        ``(t, eigenvalues of P(t))`` of a live comparison (:func:`riccati_eigenvalues`;
        required with one, unused with a :class:`FigureData`).
    ucc : GramianReport, optional
        The controllability report of a live comparison: adds the ``"ucc"`` figure.
    """
    if not isinstance(comp, FigureData):
        if eigen is None:
            raise TypeError("eigen: required with a live comparison (riccati_eigenvalues(comp))")
        comp = FigureData.of(comp, eigen, ucc)
    eigen, ucc = comp.eigen, comp.ucc
    p = comp.problem
    colors = _colors(list(comp.laws))
    chained = p.model_kind == "chained" and p.is_tracking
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
    if p.physical_kind == "car_like" and comp.path is not None:
        figs.append(("path", "Path in the plane",
                     "The car's guide point (x_c, y_c) = (x1, x2) under each law, the optimum "
                     "and the reference (black).", "[NearOpt] Fig. 1f",
                     lambda r: car_path_figure(comp, colors, render=r)))
    if any(r.observer_error is not None for r in comp.laws.values()):
        figs.append(("observer", "Observer error",
                     "Norm of the estimation error of the LTV observer (58)-(60).",
                     "[NearOpt] Fig. 2d", lambda r: observer_figure(comp, colors, render=r)))
    if comp.ppr is not None:
        name = comp.ppr.law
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
