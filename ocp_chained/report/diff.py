"""The page of ``ocp-chained diff``: two runs side by side, their figures overlaid.

``diff_report(diff, out_dir)`` writes ``diff.html`` (self-contained: inline CSS, figures as
base64 PNG data URIs, no scripts, every text html-escaped) and ``diff.json`` (the table of
:meth:`RunDiff.to_dict <ocp_chained.diff.RunDiff.to_dict>`) into one result folder. The
figures read the two runs' saved arrays only: for two comparisons each state, each input
and the accumulated cost of the optimum and of every law of both runs (A solid, B dashed,
one colour per law); for two sweeps per law the gap (the cost, without the optimum)
against the swept key when both swept the same single key, else its histogram, A solid
and B dashed.
"""
from __future__ import annotations

import html

import numpy as np

from ..io import ResultFolder
from .figures import OPT_STYLE, Figure, _colors, _layout, _png, _subplots
from .html import CSS, _fmt, _table, figures_section
from .render import thin

__all__ = ["diff_figures", "diff_report", "render_diff"]

PAGE_BYTES = 8 << 20
"""A generous size of the page (checked free before writing)."""
STYLE_A, STYLE_B = {"ls": "-"}, {"ls": "--"}


def _names(arrays, key, n, stem):
    names = arrays.get(f"plot.{key}")
    return [str(s) for s in names] if names is not None and len(names) == n else [f"{stem}{i + 1}" for i in range(n)]


def _trajectory_laws(saved):
    return [name for name in saved.to_dict()["laws"] if f"{name}_t" in saved.arrays]


def _overlay(ax, pixels, runs, part, col, colors):
    """Lines of ``part`` column ``col`` for the optimum and every law of both runs."""
    for run, style, tag in zip(runs, (STYLE_A, STYLE_B), ("A", "B")):
        a = run.arrays
        if f"optimal_{part}" in a and a[f"optimal_{part}"].ndim == 2 and col < a[f"optimal_{part}"].shape[1]:
            ax.plot(*thin(a["optimal_t"], a[f"optimal_{part}"][:, col], pixels),
                    **{**OPT_STYLE, **style, "label": f"optimum ({tag})"})
        for name in _trajectory_laws(run):
            y = a[f"{name}_{part}"]
            if y.ndim == 2 and col < y.shape[1]:
                ax.plot(*thin(a[f"{name}_t"], y[:, col], pixels), color=colors[name], lw=1.2, **style,
                        label=f"{name} ({tag})")


def _series_figure(runs, part, names, title, colors, render=_png):
    n = len(names)
    cols = 2 if n > 3 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = _subplots(rows, cols, figsize=(9, 1.9 * rows + 0.9), sharex=True, squeeze=False)
    pixels = int(fig.get_figwidth() * 110)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.set_visible(False)
            continue
        _overlay(ax, pixels, runs, part, i, colors)
        ax.set_ylabel(names[i])
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, ncol=4)
    for ax in axes[-1]:
        ax.set_xlabel("t")
    fig.suptitle(title)
    _layout(fig)
    return render(fig)


def _cost_figure(runs, colors, render=_png):
    fig, ax = _subplots(figsize=(9, 3.8))
    pixels = int(fig.get_figwidth() * 110)
    for run, style, tag in zip(runs, (STYLE_A, STYLE_B), ("A", "B")):
        a = run.arrays
        if "plot.optimal_running_cost" in a:
            ax.plot(*thin(a["optimal_t"], a["plot.optimal_running_cost"], pixels),
                    **{**OPT_STYLE, **style, "label": f"optimum ({tag})"})
        for name in _trajectory_laws(run):
            ax.plot(*thin(a[f"{name}_t"], a[f"{name}_running_cost"], pixels), color=colors[name], lw=1.2,
                    **style, label=f"{name} ({tag})")
    ax.set_xlabel("t")
    ax.set_ylabel("accumulated running cost")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    ax.set_title("Accumulated running cost: A solid, B dashed")
    _layout(fig)
    return render(fig)


def _comparison_figures(diff):
    a, b = diff.runs
    colors = _colors(list(dict.fromkeys(_trajectory_laws(a) + _trajectory_laws(b))))
    figs = []
    nx = min(run.arrays["optimal_x"].shape[1] for run in diff.runs if "optimal_x" in run.arrays) \
        if all("optimal_x" in run.arrays for run in diff.runs) else 0
    nu = min(run.arrays["optimal_u"].shape[1] for run in diff.runs) if nx else 0
    if nx:
        figs.append(Figure("diff_states", "States of both runs", "Each state of the optimum (grey) and of every "
                           "law, run A solid and run B dashed.", "",
                           _series_figure(diff.runs, "x", _names(a.arrays, "state_names", nx, "x"),
                                          "States: A solid, B dashed", colors)))
        figs.append(Figure("diff_inputs", "Inputs of both runs", "Each input of the optimum (grey) and of every "
                           "law, run A solid and run B dashed.", "",
                           _series_figure(diff.runs, "u", _names(a.arrays, "input_names", nu, "u"),
                                          "Inputs: A solid, B dashed", colors)))
        figs.append(Figure("diff_cost", "Accumulated running cost of both runs",
                           "Where each law's cost is incurred in each run; at the end the curves give J.", "",
                           _cost_figure(diff.runs, colors)))
    return figs


def _sweep_figure(datas, law, render=_png):
    fig, ax = _subplots(figsize=(9, 3.8))
    one_key = all(len(d.axes) == 1 for d in datas) and datas[0].axes[0].label == datas[1].axes[0].label
    label = datas[0].measure_label
    for data, style, tag, color in zip(datas, (STYLE_A, STYLE_B), ("A", "B"), ("tab:blue", "tab:orange")):
        if law not in data.laws:
            continue
        y = data.measure(law)
        if one_key:
            x = data.axes[0].coordinate(data)
            order = np.argsort(x, kind="stable")
            ok = order[np.isfinite(y[order])]
            ax.plot(x[ok], y[ok], marker="o", ms=2.5, lw=1.2, color=color, **style, label=f"{law} ({tag})")
        else:
            ok = y[np.isfinite(y)]
            if ok.size:
                ax.hist(ok, bins=min(30, max(5, ok.size // 3)), histtype="step", lw=1.4, color=color, **style,
                        label=f"{law} ({tag}, {ok.size} points)")
    if one_key:
        ax.set_xlabel(datas[0].axes[0].label)
        ax.set_ylabel(label)
    else:
        ax.set_xlabel(label)
        ax.set_ylabel("points")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.set_title(f"{law}: {label}, A solid, B dashed")
    fig.tight_layout()
    return render(fig)


def _sweep_figures(diff):
    from .sweep import read_sweep
    datas = [read_sweep(run.path) for run in diff.runs]
    names = list(dict.fromkeys(list(datas[0].laws) + list(datas[1].laws)))
    return [Figure(f"diff_{k}", f"{law} in both sweeps",
                   f"The {datas[0].measure_label} of {law} at the points of both sweeps (ok points): "
                   "against the swept key where both swept the same one key, else its histogram.", "",
                   _sweep_figure(datas, law)) for k, law in enumerate(names, 1)]


def diff_figures(diff):
    """The figures of the page (:class:`~ocp_chained.report.figures.Figure`, PNG), read from
    the runs' saved arrays (the module docstring says which)."""
    return _comparison_figures(diff) if diff.kind == "comparison" else _sweep_figures(diff)


def _delta_cell(value):
    return "—" if value is None else html.escape(f"{value:+.6g}")


def render_diff(diff, figures):
    """The page as a string (every text escaped)."""
    a, b = diff.paths
    title = f"Diff — {diff.problems[0]}" + (f" / {diff.problems[1]}" if diff.problems[0] != diff.problems[1] else "")
    runs = _table(["run", "folder", "problem"], [["A", html.escape(str(a)), html.escape(diff.problems[0])],
                                                  ["B", html.escape(str(b)), html.escape(diff.problems[1])]], left=3)
    rows = []
    for r in (diff.optimum, *diff.laws):
        status = "—" if r.status_a is None and r.status_b is None else (
            html.escape(str(r.status_a)) if not r.status_changed
            else f'<span class="bad">{html.escape(str(r.status_a))} → {html.escape(str(r.status_b))}</span>')
        rows.append([f"<b>{html.escape(r.name)}</b>", _fmt(r.cost_a, 8), _fmt(r.cost_b, 8), _delta_cell(r.cost_delta),
                     _fmt(r.gap_a), _fmt(r.gap_b), _delta_cell(r.gap_delta), status])
    what = ("" if diff.kind == "comparison" else
            " For sweeps the cost and gap of a law are the medians over its points with a value, and its "
            "status the count of each status.")
    body = (f'<section id="runs"><h2>Runs</h2><p>Two {html.escape(diff.kind)}s; deltas are B − A.{html.escape(what)}'
            "</p>" + runs + "</section>\n"
            '<section id="laws"><h2>Laws</h2>'
            + _table(["law", "cost A", "cost B", "ΔJ", "gap A", "gap B", "Δgap", "status A → B"], rows)
            + "</section>\n" + figures_section(figures))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n" + body + "\n</body></html>\n")


def diff_report(diff, out_dir):
    """Write the page of ``diff`` into ``out_dir``.

    Parameters
    ----------
    diff : RunDiff
        From :func:`ocp_chained.diff.diff_runs`.
    out_dir : path-like or ResultFolder
        The result folder: ``diff.html`` and ``diff.json`` (a path is checked, locked and
        committed here; a :class:`~ocp_chained.io.ResultFolder` is committed by the caller).

    Returns
    -------
    pathlib.Path
        The path of ``diff.html``.
    """
    figures = diff_figures(diff)
    page = render_diff(diff, figures)
    with ResultFolder.use(out_dir, PAGE_BYTES) as folder:
        folder.write_json("diff.json", diff.to_dict())
        return folder.write_text("diff.html", page)
