"""Report of a sampled-data comparison (:class:`~ocp_chained.compare_sampled.SampledComparison`).

Chosen by the problem (``[simulation] integrator = "fixed"``). Figures: the tracked output
with the reference and the optimum on its segment (the paper figure is looked up from the
model kind and the reference type, :data:`PAPER_FIGURES`), error and input, the observer
errors of the laws that declare them, the accumulated cost on the segment, and the
sample-time study. The page reuses the main report's HTML pieces.
"""
from __future__ import annotations

import datetime as _dt
import html

import numpy as np

from ..analysis import running_cost_history
from ..compare_sampled import worst_tracking_error
from .figures import OPT_STYLE, Figure, _colors, _finish, _png, _subplots
from .figures import figure_format as figure_format_of
from .html import CSS, _fmt, _matrix, _table, figures_section, notes_section
from .output import write_report

__all__ = ["sampled_report", "sampled_figures", "PAPER_FIGURES"]

# (model kind, reference type) -> the paper figure the output figure reproduces
PAPER_FIGURES = {
    ("ball_beam", "levels"): "[MPE 2014] Fig. 2",
    ("ball_beam", "sine"): "[MPE 2014] Fig. 3",
    ("mass_spring_damper", "levels"): "[MPE 2014] Fig. 5",
    ("mass_spring_damper", "sine"): "[MPE 2014] Fig. 6",
}
# the paper shows its observer errors for the MSD tracking case
OBSERVER_FIGURES = {("mass_spring_damper", "sine"): "[MPE 2014] Figs. 7-8"}


def _optimum_output(comp):
    """Optimum's time, tracked output, error and input on its segment."""
    p, o = comp.problem, comp.optimal
    ref = p.output_reference
    e = o.x[:, ref.state]
    y = e + ref.values(o.t)[:, 0]
    return o.t, y, e, o.u[:, 0]


def output_figure(comp, colors):
    p = comp.problem
    ref = p.output_reference
    fig, ax = _subplots(figsize=(9, 3.8))
    first = next(iter(comp.laws.values())).trajectory
    ax.plot(first.t, ref.values(first.t)[:, 0], color="red", lw=1.0, ls="--", label="reference y_r")
    t, y, _, _ = _optimum_output(comp)
    ax.plot(t, y, **OPT_STYLE)
    for name, r in comp.laws.items():
        tr = r.trajectory
        ax.plot(tr.t, tr.q[:, ref.state], color=colors[name], lw=1.1, label=name)
        if tr.diverged_at is not None:
            ax.axvline(tr.diverged_at, color=colors[name], ls=":", lw=1.0)
    lim = np.abs(ref.values(first.t)[:, 0]).max()
    ax.set_ylim(-1.6 * lim - 1e-12, 1.6 * lim + 1e-12)
    return _finish(fig, ax, "t (s)", p.model.states[ref.state],
                   "Tracked output (optimum on its segment; dotted: divergence time)", ncol=3)


def error_control_figure(comp, colors):
    p = comp.problem
    ref = p.output_reference
    fig, axes = _subplots(2, 1, figsize=(9, 5.4), sharex=True)
    t, _, e, u = _optimum_output(comp)
    axes[0].semilogy(t, np.maximum(np.abs(e), 1e-12), **OPT_STYLE)
    axes[1].plot(t, u, **OPT_STYLE)
    for name, r in comp.laws.items():
        tr = r.trajectory
        axes[0].semilogy(tr.t, np.maximum(tr.x_peak[:, ref.state], 1e-12), color=colors[name], lw=0.9, label=name)
        axes[1].plot(tr.t, tr.u[:, 0], color=colors[name], lw=0.8, label=name)
    axes[0].set_ylabel("|x3 - y_r| (step max)")
    axes[1].set_ylabel(p.model.inputs[0])
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title("Output error and input")
    fig.tight_layout()
    return _png(fig)


def observer_figure(comp, colors):
    labels = ("e2 - e2^", "z2* - z2", "eps1 - eps1^")
    fig, axes = _subplots(3, 1, figsize=(9, 6.2), sharex=True)
    for name, r in comp.laws.items():
        if r.observer_errors is None:
            continue
        for i, ax in enumerate(axes):
            ax.semilogy(r.trajectory.t, np.maximum(np.abs(r.observer_errors[:, i]), 1e-14),
                        color=colors[name], lw=0.8, label=name)
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(f"|{lab}|")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title("Observer errors (z2* = what z2 converges to: f2 in R1, f2 - K in R2)")
    fig.tight_layout()
    return _png(fig)


def cost_figure(comp, colors):
    o, seg = comp.optimal, comp.segment
    fig, ax = _subplots(figsize=(9, 3.6))
    ax.plot(o.t, running_cost_history(seg, o.t, o.x, o.u), **OPT_STYLE)
    for name, r in comp.laws.items():
        tr = r.trajectory
        sel = tr.t <= seg.tf + 1e-9
        ax.plot(tr.t[sel], tr.running_cost[sel], color=colors[name], lw=1.2, label=name)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("½∫₀ᵗ (x'Qx + u'Ru)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Accumulated cost on the optimum's segment [{seg.t0:g}, {seg.tf:g}] s")
    fig.tight_layout()
    return _png(fig)


def _worst(metrics):
    """The largest residual (levels) or max tracking error (sine); ``None`` if diverged."""
    return None if metrics["diverged_at"] is not None else worst_tracking_error(metrics)


def sample_time_figure(comp, colors):
    fig, axes = _subplots(1, 2, figsize=(9, 3.6))
    for name, study in comp.sample_study.items():
        hs = sorted(study)
        worst = [_worst(study[h]) for h in hs]
        ok = [(h, w) for h, w in zip(hs, worst) if w is not None]
        if ok:
            axes[0].loglog(*zip(*ok), "o-", color=colors[name], label=name)
        for h, w in zip(hs, worst):
            if w is None:
                axes[0].axvline(h, color=colors[name], ls=":", lw=1)
        tv = [(h, study[h]["chattering"]) for h in hs if study[h]["diverged_at"] is None]
        if tv:
            axes[1].loglog(*zip(*tv), "o-", color=colors[name], label=name)
    axes[0].set_xlabel("h (s)")
    axes[0].set_ylabel("worst residual / max |e| (m)")
    axes[0].set_title("Residual vs sample time (dotted: diverged)")
    axes[1].set_xlabel("h (s)")
    axes[1].set_ylabel("TV(u) per second")
    axes[1].set_title("Chattering vs sample time")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:  # (no line when every law diverged at every h)
            ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def sampled_figures(comp):
    """The figures of a sampled-data comparison, as :class:`~ocp_chained.report.figures.Figure`."""
    p = comp.problem
    colors = _colors(list(comp.laws))
    key = (p.model.kind, p.output_reference.kind)
    figs = [Figure("output", "Tracked output", "The output of each law with the reference, and the optimum "
                   "on its segment (the reference known in advance, exact states). A dotted line marks a "
                   "divergence.", PAPER_FIGURES.get(key, ""), output_figure(comp, colors)),
            Figure("error_control", "Output error and input", "Step-level maximum of |x3 - y_r| per output "
                   "interval (log scale) and the input; the chattering of the sign terms shows in u.", "",
                   error_control_figure(comp, colors))]
    if any(r.observer_errors is not None for r in comp.laws.values()):
        figs.append(Figure("observers", "Observer errors", "Errors of the outer observer (e2 and the drift "
                           "estimate z2) and of the inner one (eps1): finite-time convergence to a "
                           "chattering floor set by the sample time.", OBSERVER_FIGURES.get(key, ""),
                           observer_figure(comp, colors)))
    figs.append(Figure("cost", "Cost on the segment", "Accumulated running cost of each law and of the "
                       "optimum on the optimum's segment.", "", cost_figure(comp, colors)))
    if comp.sample_study:
        figs.append(Figure("sample_time", "Sample-time study", "Worst steady residual (levels) or maximum "
                           "tracking error (sine) and chattering against the sample time h.", "",
                           sample_time_figure(comp, colors)))
    return figs


def _laws_table(comp):
    rows = []
    for name, r in comp.laws.items():
        m = r.metrics
        status = (f'<span class="bad">diverged at t = {m["diverged_at"]:.4f} s</span>'
                  if m["diverged_at"] is not None else '<span class="ok">ok</span>')
        gap = "—" if m["gap"] is None else f"{100 * m['gap']:+.2f} %"
        settle = ", ".join("never" if s["settling"] is None else _fmt(s["settling"], 3) for s in m["segments"])
        resid = ", ".join(_fmt(s["residual"], 2) for s in m["segments"])
        if "tracking_max" in m:
            resid = f"max {_fmt(m['tracking_max'], 2)}, rms {_fmt(m['tracking_rms'], 2)}"
        rows.append([f"<b>{html.escape(name)}</b>", html.escape(r.law.title), status, _fmt(m["segment_cost"], 6),
                     gap, settle or "—", resid, _fmt(max(m["peak_u"]), 3), _fmt(m["peak_x1"], 3),
                     _fmt(m["chattering"], 3)])
    return _table(["law", "description", "status", "J on segment", "gap to J*", "2 % settling (s)",
                   "residuals (m)", "peak |u|", "peak |x1|", "TV(u)/s"], rows, left=2)


def _study_table(comp):
    rows = []
    for name, study in comp.sample_study.items():
        for h in sorted(study):
            m = study[h]
            status = f"diverged at {m['diverged_at']:.4f} s" if m["diverged_at"] is not None else "ok"
            rows.append([html.escape(name), _fmt(h, 2), html.escape(status), _fmt(m["segment_cost"], 6),
                         _fmt(_worst(m), 2), ", ".join("never" if s["settling"] is None else _fmt(s["settling"], 3)
                                                       for s in m["segments"]) or "—",
                         _fmt(max(m["peak_u"]), 3), _fmt(m["chattering"], 3)])
    return _table(["law", "h (s)", "status", "J on segment", "worst residual / max |e|", "2 % settling (s)",
                   "peak |u|", "TV(u)/s"], rows, left=1)


def _page(comp, figures, timestamp):
    p, o, seg = comp.problem, comp.optimal, comp.segment
    ref = p.output_reference
    sim = p.simulation
    prob_rows = [("model", html.escape(p.model.kind + " " + ", ".join(f"{k} = {v:g}" for k, v in p.model.params.items()))),
                 ("reference", html.escape(f"{ref.kind} for {p.model.states[ref.state]}: "
                                           + ", ".join(f"{k} = {v}" for k, v in ref.params.items()))),
                 ("horizon", f"[{_fmt(p.t0)}, {_fmt(p.tf)}] s"),
                 ("sampled data", html.escape(f"h = {sim['h']:g} s, RK4 + ZOH plant, explicit Euler observers, "
                                              f"u = 0 for t < {sim['open_loop_until']:g} s")),
                 ("cost", "J = ½∫(x'Qx + u'Ru) dt on the error state (x1, x2, x3 − y_r, x4 − y_r')"),
                 ("Q", _matrix(p.Q)), ("R", _matrix(p.R))]
    conv = o.convergence or {}
    opt_rows = [("status", f'<span class="{"ok" if o.status == "optimal" else "bad"}">{html.escape(o.status)}</span>'),
                ("segment", f"[{_fmt(seg.t0)}, {_fmt(seg.tf)}] s"), ("J*", _fmt(o.cost, 10)),
                ("mesh", html.escape(", ".join(f"{k} = {v}" for k, v in o.mesh.items())))]
    opt_rows += [(f"mesh convergence: {k.replace('_', ' ')}", _fmt(v)) for k, v in conv.items()
                 if isinstance(v, (int, float)) and not isinstance(v, bool)]
    costed = [kv for kv in comp.laws.items() if kv[1].metrics["segment_cost"] is not None]
    best = min(costed, key=lambda kv: kv[1].metrics["segment_cost"]) if costed else None
    reading = f"On the segment [{seg.t0:g}, {seg.tf:g}] s the optimum costs J* = {o.cost:.6g}; "
    if best is None:
        reading += "every law diverges before the segment's end."
    else:
        reading += (f"the cheapest law is {html.escape(best[0])} with J = {best[1].metrics['segment_cost']:.6g}"
                    + (f" ({100 * best[1].metrics['gap']:+.1f} %)." if best[1].metrics["gap"] is not None else "."))
    div = [f"{html.escape(n)} diverges at t = {r.metrics['diverged_at']:.4f} s" for n, r in comp.laws.items()
           if r.metrics["diverged_at"] is not None]
    if div:
        reading += " " + "; ".join(div) + "."
    body = (f'<section id="summary" class="summary"><h2>Reading</h2><p>{reading}</p></section>\n'
            f'<section id="problem"><h2>Problem</h2><p>{html.escape(p.data.get("description", ""))}</p>'
            + _table(["item", "value"], prob_rows, left=2) + "</section>\n"
            '<section id="optimum"><h2>The optimum on the segment</h2><p>Direct collocation and Ipopt on the '
            "problem cut to the segment, with the reference known in advance and exact states; mesh "
            "convergence by bisected meshes. Every law's zero-order-hold input is admissible there, so "
            "its segment cost is at least J*.</p>" + _table(["item", "value"], opt_rows, left=2) + "</section>\n"
            '<section id="laws"><h2>Laws</h2><p>Residual: the largest step-level |x3 − y_r| in the last 2 s of '
            "each level segment; settling: time from the switch after which x3 stays within 2 % of the step "
            "of the new level; TV(u)/s: total variation of the input per second (chattering).</p>"
            + _laws_table(comp) + "</section>\n"
            + ('<section id="sample-time"><h2>Sample-time study</h2>' + _study_table(comp) + "</section>\n"
               if comp.sample_study else "")
            + figures_section(figures))
    times = " · ".join(f"{k.removesuffix('_s')} {v:.2f} s" for k, v in comp.times.items())
    title = f"Sampled-data comparison — {p.name}"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n"
            f'<p class="timestamp" data-timestamp="1">{html.escape(f"Generated {timestamp} · {times}")}</p>\n'
            + body + "\n" + notes_section(figures, body) + "\n</body></html>\n")


def sampled_report(comp, out_dir, progress=None, timestamp=None, figure_format="png"):
    """Write ``report.html``, the figures and ``comparison.json``/``.npz`` of a sampled comparison.

    ``figure_format`` (``"png"``, ``"svg"``, ``"pdf"``): the format of the figure files, as for
    :func:`ocp_chained.report.report`.

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.
    """
    say = progress or (lambda msg: None)
    say("figures")
    with figure_format_of(figure_format):
        figures = sampled_figures(comp)
    stamp = timestamp or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    say("writing files")
    return write_report(comp, out_dir, figures, _page(comp, figures, stamp), figure_format=figure_format)

