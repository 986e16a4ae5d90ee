"""Figures of the sweep page (matplotlib, deterministic PNG, no pyplot state).

Each function draws one figure from a :class:`~ocp_chained.report.sweep.SweepData` and
returns ``render(figure)``, by default its PNG (rendered
as the comparison report renders its figures: Agg canvas, no
software or date metadata, so the same sweep files give byte-identical PNGs). Only points
whose law status is ``ok`` carry a colour or a value; every other status is drawn as its
own marker (:data:`STATUS_MARKERS`). At most :data:`MAX_DRAWN` points or grid cells are
drawn per figure (evenly spaced in point order); histograms and tables use every point.
"""
from __future__ import annotations

import math

import numpy as np
from matplotlib import patheffects
from matplotlib.colors import LogNorm, Normalize
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import FuncFormatter

from .figures import _colors, _png, _power_label, _subplots

MAX_DRAWN = 10_000
"""The most points (or heat-map cells) a figure draws."""

WITHIN = 0.05
"""The gap that outlines the region where a law is near-optimal (5 %)."""

STATUS_MARKERS = {
    "diverged": {"marker": "x", "color": "#b00020"},
    "singular": {"marker": "^", "color": "#6a1b9a"},
    "not applicable": {"marker": "s", "color": "#555555"},
    "error": {"marker": "D", "color": "#e65100"},
}
OTHER_MARKER = {"marker": "*", "color": "#000000"}
HALO = [patheffects.withStroke(linewidth=3.2, foreground="black")]
NO_VALUE = {"facecolor": "#f2f2f2", "edgecolor": "#a0a0a0", "hatch": "///", "lw": 0}


def drawn(n, cap=MAX_DRAWN):
    """Indices of at most ``cap`` of ``n`` points, evenly spaced (all of them when ``n <= cap``)."""
    return np.arange(n) if n <= cap else np.unique(np.linspace(0, n - 1, cap).astype(int))


def _marker(status):
    return STATUS_MARKERS.get(status, OTHER_MARKER)


def _status_markers(ax, data, law, x, y, keep, size=22):
    """Markers (area ``size``) at ``(x, y)`` of the kept points whose status is not ``ok``;
    returns their legend handles."""
    handles = []
    status = data.laws[law].status
    for label in sorted(status.labels):
        if label == "ok":
            continue
        sel = keep[status.codes[keep] == status.labels.index(label)]
        if sel.size:
            style = _marker(label)
            ax.scatter(x[sel], np.full(sel.size, y) if np.isscalar(y) else y[sel], s=size, lw=1.1, zorder=4,
                       transform=ax.get_xaxis_transform() if np.isscalar(y) else ax.transData,
                       clip_on=False, **style)
            handles.append(Line2D([], [], ls="none", **style, label=label or "no status"))
    return handles


def _legend_below(ax, handles):
    if handles:
        ax.legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  ncol=len(handles), frameon=False)


def _none_within(data, values):
    """A title's note when no point of a law is within 5 % of the optimum."""
    return " (no point within 5 %)" if data.optimum and not np.any(values <= WITHIN) else ""


def _norm(values):
    """A log colour scale over the positive finite values (linear when there are none)."""
    finite = values[np.isfinite(values)]
    positive = finite[finite > 0]
    if positive.size and positive.size == finite.size and positive.max() > positive.min():
        return LogNorm(max(positive.min(), positive.max() * 1e-8), positive.max(), clip=True)
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    return Normalize(lo, hi if hi > lo else lo + 1)


def _log_scale(ax, which):
    """A log axis labelled as the report's are (plain text, no mathtext); minor ticks are
    labelled at 2 and 5 only (no overlapping labels)."""
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis = ax.xaxis if which == "x" else ax.yaxis
    axis.set_major_formatter(FuncFormatter(_power_label))
    axis.set_minor_formatter(FuncFormatter(_minor_label))


def _minor_label(value, _):
    """``2×10⁻³`` or ``5×10⁻³`` at those minor ticks, nothing at the others."""
    if not value > 0:
        return ""
    exponent = math.floor(math.log10(value) + 1e-9)
    mantissa = value / 10.0 ** exponent
    for m in (2, 5):
        if abs(mantissa - m) < 1e-6 * m:
            return f"{m}×{_power_label(10.0 ** exponent)}"
    return ""


def _short_label(value, _):
    return f"{value:.3g}"


def _colorbar(fig, mappable, ax, data):
    """The measure's colour bar; on a log scale labelled as the log axes are (plain text)."""
    bar = fig.colorbar(mappable, ax=ax, label=data.measure_label)
    norm = mappable.norm
    if isinstance(norm, LogNorm):
        narrow = norm.vmax < 10 * norm.vmin  # within a decade: few powers of ten, label every tick
        bar.ax.yaxis.set_major_formatter(FuncFormatter(_short_label if narrow else _power_label))
        bar.ax.yaxis.set_minor_formatter(FuncFormatter(_short_label if narrow else _minor_label))
    return bar


def _axis_scale(ax, which, axis):
    if axis.log:
        _log_scale(ax, which)


def line_figure(data, measure, render=None):
    """One swept key: the measure of every law against the key (non-ok points on the axis)."""
    axis = data.axes[0]
    x = axis.coordinate(data)
    keep = drawn(data.n)
    keep = keep[np.argsort(x[keep], kind="stable")]
    colors = _colors(list(data.laws))
    fig, ax = _subplots(figsize=(9, 4.2))
    handles = []
    for law in data.laws:
        y = measure(law)
        ok = keep[np.isfinite(y[keep])]
        ax.plot(x[ok], y[ok], "-o", ms=2.5, lw=1.1, color=colors[law], label=law)
    for law in data.laws:
        handles += [h for h in _status_markers(ax, data, law, x, 0.02, keep)
                    if h.get_label() not in [g.get_label() for g in handles]]
    values = np.concatenate([measure(law)[keep] for law in data.laws])
    if isinstance(_norm(values), LogNorm):
        _log_scale(ax, "y")
    if data.optimum:
        ax.axhline(WITHIN, color="black", ls="--", lw=0.9, label="gap = 5 %")
    _axis_scale(ax, "x", axis)
    ax.set_xlabel(axis.label)
    ax.set_ylabel(data.measure_label)
    ax.grid(alpha=0.3, which="both")
    ax.legend(handles=ax.get_legend_handles_labels()[0] + handles, fontsize=8, ncol=3)
    ax.set_title(f"{data.measure_title} against {axis.label}")
    fig.tight_layout()
    return (render or _png)(fig)


def optimum_figure(data, render=None):
    """One swept key: J* against the key, points whose optimum is not certified marked."""
    axis = data.axes[0]
    x = axis.coordinate(data)
    keep = drawn(data.n)
    keep = keep[np.argsort(x[keep], kind="stable")]
    fig, ax = _subplots(figsize=(9, 3.6))
    cost = data.opt_cost
    ok = keep[np.isfinite(cost[keep])]
    ax.plot(x[ok], cost[ok], "-o", ms=2.5, lw=1.2, color="black", label="J*")
    status = data.opt_status
    bad = keep[status.codes[keep] != (status.labels.index("optimal") if "optimal" in status.labels else -1)]
    if bad.size:
        y = np.where(np.isfinite(cost[bad]), cost[bad], np.nanmin(cost) if np.isfinite(cost).any() else 0)
        ax.scatter(x[bad], y, marker="o", s=40, facecolor="none", edgecolor="#b00020", zorder=4,
                   label="not certified (status other than optimal)")
    if isinstance(_norm(cost[ok]), LogNorm):
        _log_scale(ax, "y")
    _axis_scale(ax, "x", axis)
    ax.set_xlabel(axis.label)
    ax.set_ylabel("J*")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"Optimal cost J* against {axis.label}")
    fig.tight_layout()
    return (render or _png)(fig)


def _edges(centres, log):
    """Cell edges around sorted centres: midpoints (geometric on a log axis)."""
    c = np.log(centres) if log else centres
    if c.size == 1:
        e = np.array([c[0] - 0.5, c[0] + 0.5])
    else:
        mid = (c[1:] + c[:-1]) / 2
        e = np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
    return np.exp(e) if log else e


def heat_map_figure(data, law, measure, render=None):
    """Two swept keys on a product grid: the measure of ``law`` over the grid.

    Cells without a value (status not ``ok``) are hatched and marked by status; with the
    optimum, the contour gap = 5 % outlines where the law is near-optimal (a point with
    another status than ``ok`` counts as outside). Each axis is
    thinned to every k-th value so that at most :data:`MAX_DRAWN` cells are drawn.
    """
    ax0, ax1 = data.axes
    shape = (len(ax0.values), len(ax1.values))
    stride = max(1, int(np.ceil(np.sqrt(shape[0] * shape[1] / MAX_DRAWN))))
    rows, cols = np.arange(0, shape[0], stride), np.arange(0, shape[1], stride)
    index = np.full(shape, -1)
    index.flat[data.point] = np.arange(data.n)
    index = index[np.ix_(rows, cols)]
    order0, order1 = np.argsort(ax0.centres[rows], kind="stable"), np.argsort(ax1.centres[cols], kind="stable")
    index = index[np.ix_(order0, order1)]
    xc, yc = ax0.centres[rows][order0], ax1.centres[cols][order1]
    y = measure(law)
    grid = np.where(index >= 0, y[np.maximum(index, 0)], np.nan)
    grid = np.ma.masked_invalid(grid)
    fig, ax = _subplots(figsize=(7.8, 5.6))
    xe, ye = _edges(xc, ax0.log), _edges(yc, ax1.log)
    ax.add_patch(Rectangle((xe[0], ye[0]), xe[-1] - xe[0], ye[-1] - ye[0], zorder=0, **NO_VALUE))
    norm = _norm(grid.compressed())
    mesh = ax.pcolormesh(xe, ye, grid.T, norm=norm, cmap="viridis", shading="flat", zorder=1)
    _colorbar(fig, mesh, ax, data)
    handles = [Patch(**NO_VALUE, label="no value")] if np.ma.count_masked(grid) else []
    finite = grid.compressed()
    if data.optimum and finite.size and finite.min() < WITHIN < finite.max() and min(grid.shape) > 1:
        region = np.where(index >= 0, grid.filled(np.inf), np.nan)  # a point without a value is outside
        region = np.ma.masked_invalid(np.minimum(region, 2 * max(finite.max(), WITHIN)))
        lines = ax.contour(xc, yc, region.T, levels=[WITHIN], colors="white", linewidths=1.6, zorder=3)
        lines.set(path_effects=HALO)
        handles.append(Line2D([], [], color="white", lw=1.6, path_effects=HALO, label="gap = 5 %"))
    sel = index >= 0
    gx, gy = np.meshgrid(xc, yc, indexing="ij")
    px, py = np.full(data.n, np.nan), np.full(data.n, np.nan)
    px[index[sel]], py[index[sel]] = gx[sel], gy[sel]
    size = min(22.0, (250 / max(index.shape)) ** 2)  # a marker about half a cell wide
    handles += _status_markers(ax, data, law, px, py, np.sort(index[sel]), size)
    _axis_scale(ax, "x", ax0)
    _axis_scale(ax, "y", ax1)
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xlabel(ax0.label)
    ax.set_ylabel(ax1.label)
    _legend_below(ax, handles)
    ax.set_title(f"{law}: {data.measure_title.lower()}" + _none_within(data, finite)
                 + (f" (one value in {stride} per axis)" if stride > 1 else ""))
    fig.tight_layout()
    return (render or _png)(fig)


def scatter_figure(data, law, measure, render=None):
    """Two swept keys on scattered points (zip or random grids): points coloured by the
    measure of ``law``; with the optimum, points within 5 % get a black ring."""
    ax0, ax1 = data.axes
    x, yk = ax0.coordinate(data), ax1.coordinate(data)
    keep = drawn(data.n)
    y = measure(law)
    ok = keep[np.isfinite(y[keep])]
    fig, ax = _subplots(figsize=(7.8, 5.6))
    norm = _norm(y[ok])
    sc = ax.scatter(x[ok], yk[ok], c=y[ok], norm=norm, cmap="viridis", s=26, zorder=2)
    _colorbar(fig, sc, ax, data)
    handles = []
    if data.optimum:
        near = ok[y[ok] <= WITHIN]
        ax.scatter(x[near], yk[near], s=46, facecolor="none", edgecolor="black", lw=1.0, zorder=3)
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="black", label="gap ≤ 5 %"))
    handles += _status_markers(ax, data, law, x, yk, keep)
    _axis_scale(ax, "x", ax0)
    _axis_scale(ax, "y", ax1)
    ax.set_xlabel(ax0.label)
    ax.set_ylabel(ax1.label)
    _legend_below(ax, handles)
    ax.grid(alpha=0.3)
    ax.set_title(f"{law}: {data.measure_title.lower()} at each point" + _none_within(data, y[ok]))
    fig.tight_layout()
    return (render or _png)(fig)


MAX_PAIRS = 6
"""The most key pairs a projection figure shows (the first keys' pairs, in key order)."""


def pairs_figure(data, law, measure, render=None):
    """Three swept keys or more: one panel per pair of keys, every point projected onto the
    pair and coloured by the measure of ``law``, the largest drawn last (on top), so that a
    cell shows the worst value over the other keys; points of another status are marked."""
    pairs = [(i, j) for i in range(len(data.axes)) for j in range(i + 1, len(data.axes))][:MAX_PAIRS]
    cols = 2 if len(pairs) > 1 else 1
    rows = int(np.ceil(len(pairs) / cols))
    fig, axes = _subplots(rows, cols, figsize=(9.6, 3.4 * rows + 0.7), squeeze=False)
    keep = drawn(data.n)
    y = measure(law)
    ok = keep[np.isfinite(y[keep])]
    ok = ok[np.argsort(y[ok], kind="stable")]  # the worst on top
    norm = _norm(y[ok])
    handles = []
    for ax, (i, j) in zip(axes.flat, pairs):
        a, b = data.axes[i], data.axes[j]
        x, yk = a.coordinate(data), b.coordinate(data)
        sc = ax.scatter(x[ok], yk[ok], c=y[ok], norm=norm, cmap="viridis", s=24, zorder=2)
        marks = _status_markers(ax, data, law, x, yk, keep)
        handles = handles or marks
        _axis_scale(ax, "x", a)
        _axis_scale(ax, "y", b)
        ax.set_xlabel(a.label, fontsize=9)
        ax.set_ylabel(b.label, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(pairs):]:
        ax.set_visible(False)
    fig.subplots_adjust(left=0.09, right=0.86, bottom=0.1 if handles else 0.07, top=0.9, wspace=0.4, hspace=0.38)
    _colorbar(fig, sc, axes.ravel().tolist(), data)
    if handles:
        fig.legend(handles=handles, fontsize=8, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle(f"{law}: {data.measure_title.lower()}, worst over the other keys" + _none_within(data, y[ok]))
    return (render or _png)(fig)


def histogram_figure(data, measure, render=None):
    """One panel per law: the histogram of the measure over its ``ok`` points (every point)."""
    names = list(data.laws)
    cols = 2 if len(names) > 1 else 1
    rows = int(np.ceil(len(names) / cols))
    fig, axes = _subplots(rows, cols, figsize=(9, 2.6 * rows + 0.6), squeeze=False)
    colors = _colors(names)
    for ax, law in zip(axes.flat, names):
        y = measure(law)
        values = y[np.isfinite(y)]
        log = isinstance(_norm(values), LogNorm)
        if values.size:
            bins = (np.geomspace(values.min(), values.max(), 41) if log
                    else np.linspace(values.min(), values.max() + (values.max() == values.min()), 41))
            counts, _ = np.histogram(values, bins)
            ax.stairs(counts, bins, fill=True, color=colors[law], alpha=0.8)
        if log:
            _log_scale(ax, "x")
        if data.optimum:
            ax.axvline(WITHIN, color="black", ls="--", lw=0.9)
        other = data.n - values.size
        ax.set_title(f"{law}: {values.size} points with a value" + (f", {other} without" if other else ""),
                     fontsize=9)
        ax.set_xlabel(data.measure_label, fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle(f"Distribution of the {data.measure_title.lower()} over the sweep")
    fig.tight_layout()
    return (render or _png)(fig)
