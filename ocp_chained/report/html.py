"""The self-contained HTML page of the optimality-comparison report.

One file: inline CSS, figures as base64 PNG data URIs, no scripts, no external resources.
Everything but the line marked ``data-timestamp`` is a function of the comparison only.
"""
from __future__ import annotations

import base64
import html
import math

import numpy as np

from ..analysis import cost_split
from ..references import cited, format_reference
from ..riccati import terminal_weight

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;max-width:1040px;margin:2em auto;
padding:0 1em;color:#1d1d1f;line-height:1.45}
h1{font-size:1.7em;margin-bottom:.2em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #d0d0d0;padding:.3em .6em;text-align:right}
th{background:#f3f4f6}td.l,th.l{text-align:left}
.timestamp{color:#777;font-size:.85em}.bad{color:#b00020;font-weight:600}.ok{color:#046c00;font-weight:600}
figure{margin:1.4em 0;border:1px solid #e4e4e4;padding:.6em;border-radius:6px}
figure img{max-width:100%;height:auto;display:block;margin:auto}
figcaption{font-size:.9em;color:#333;margin-top:.4em}.source{color:#555;font-style:italic}
code{background:#f5f5f5;padding:0 .2em;border-radius:3px}
.summary{background:#f7f9fc;border-left:4px solid #3b6fd8;padding:.6em 1em}
"""


def _fmt(value, digits=6):
    if value is None:
        return "—"
    if isinstance(value, str):
        return html.escape(value)
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    value = float(value)
    if not math.isfinite(value):
        return html.escape(str(value))
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:.{digits - 2}e}"
    return f"{value:.{digits}g}"


def _table(header, rows, left=1):
    head = "".join(f'<th class="{"l" if i < left else ""}">{html.escape(h)}</th>'
                   for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(f'<td class="{"l" if i < left else ""}">{c}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _matrix(M):
    M = np.asarray(M)
    if np.allclose(M, np.diag(np.diag(M))):
        return "diag(" + ", ".join(_fmt(v, 4) for v in np.diag(M)) + ")"
    return "[" + "; ".join(", ".join(_fmt(v, 4) for v in row) for row in M) + "]"


def _vector(v):
    return "(" + ", ".join(_fmt(x, 5) for x in np.asarray(v).ravel()) + ")"


def _is_timing(key):
    """Wall-clock entries vary from run to run; they go on the marked timestamp line only."""
    return key.endswith("time_s") or key.endswith("_time")


def _timing_line(comp, timestamp):
    o = comp.optimal
    parts = [f"Generated {timestamp}", f"optimum built in {o.build_time:.3f} s and solved in "
             f"{o.solve_time:.3f} s"]
    parts += [f"{k.removesuffix('_s')} {v:.2f} s" for k, v in comp.times.items()]
    return " · ".join(parts)


def problem_section(comp):
    p = comp.problem
    S = terminal_weight(p)
    rows = [("name", html.escape(p.name)), ("model", html.escape(p.model.kind)),
            ("states x", ", ".join(map(html.escape, p.state_names))),
            ("inputs u", ", ".join(map(html.escape, p.input_names))),
            ("horizon", f"[{_fmt(p.t0)}, {_fmt(p.tf)}]"), ("x(t0)", _vector(p.x0)),
            ("x(tf)", "free" if p.xf is None else _vector(p.xf)),
            ("Q", _matrix(p.Q)), ("R", _matrix(p.R)),
            ("terminal weight S", "none" if S is None else _matrix(S))]
    if p.is_tracking:
        rows[1:1] = [("tracking error", html.escape(p.error)),
                     ("reference u_d(t)", "; ".join(f"<code>{html.escape(e)}</code>"
                                                    for e in p.reference.u_exprs)),
                     ("reference x_d(t0)", _vector(p.reference.x0))]
    if p.physical is not None:
        rows.append(("physical plant", f"{html.escape(p.physical.kind)} "
                     + html.escape(", ".join(f"{k} = {v:g}" for k, v in p.physical.params.items()))))
    cost = ("J = ½∫(x'Qx + u'Ru) dt + ½ x(tf)'S x(tf)"
            + ("; x is the tracking error and u the feedback part v = u − u_d" if p.is_tracking else ""))
    desc = p.data.get("description", "")
    return (f'<section id="problem"><h2>Problem</h2><p>{html.escape(desc)}</p><p>{html.escape(cost)}.</p>'
            + _table(["item", "value"], rows, left=2) + "</section>")


def optimum_section(comp):
    o = comp.optimal
    status_cls = "ok" if o.status == "optimal" else "bad"
    rows = [("status", f'<span class="{status_cls}">{html.escape(o.status)}</span>'),
            ("optimal cost J*", _fmt(o.cost, 10)), ("Ipopt iterations", str(o.iterations)),
            ("mesh", html.escape(", ".join(f"{k} = {v}" for k, v in o.mesh.items()))),
            ("mesh error estimate (tolerance)",
             f"{_fmt(o.mesh_error.get('estimate'))} ({_fmt(o.mesh_error.get('tolerance'))})")]
    if o.status_reason:
        rows.append(("why not optimal", html.escape(o.status_reason)))
    rows += [(f"PMP {k.replace('_', ' ')}", _fmt(v)) for k, v in o.pmp.items()
             if not isinstance(v, (list, dict))]  # lists (e.g. constrained arcs): not a scalar cell
    for label, data in (("mesh convergence", o.convergence), ("indirect cross-check", o.indirect)):
        if data:
            rows += [(f"{label}: {k.replace('_', ' ')}", _fmt(v)) for k, v in data.items()
                     if (isinstance(v, (int, float, str, bool)) or v is None) and not _is_timing(k)]
    text = ("The reference optimum is the direct-collocation solution of the problem, solved by "
            "Ipopt with exact derivatives. Its certificate: the costates recovered from the "
            "collocation multipliers satisfy Pontryagin's conditions to the residuals below; the "
            "cost is re-computed on meshes of merged intervals (N/2, N/4), which estimates the "
            "error of J* by Richardson extrapolation; the state-costate boundary-value problem is "
            "solved independently (scipy <code>solve_bvp</code>) from it.")
    return (f'<section id="optimum"><h2>The optimum and its certificate</h2><p>{text}</p>'
            + _table(["item", "value"], rows, left=2) + "</section>")


def laws_section(comp):
    rows = []
    for name, res in comp.laws.items():
        m = res.metrics
        gap = "—" if m.gap is None else f"{100 * m.gap:+.3f} %"
        rows.append([f"<b>{html.escape(name)}</b>", html.escape(res.law.title), _fmt(m.cost, 8), gap,
                     *((_fmt(m.residue_l2), _fmt(m.residue_max), _fmt(m.residue0))
                       if comp.residue_note is None else ("n/a",) * 3), _fmt(m.final_error),
                     _fmt(m.rate, 4), html.escape(res.trajectory.status)])
    header = ["law", "description", "cost J", "gap to J*", "∫‖E‖² dt", "max ‖E‖²", "‖E(t0)‖²",
              "‖x(tf)‖", "rate", "status"]
    return ('<section id="laws"><h2>Feedback laws against the optimum</h2>'
            f"<p>Optimal cost J* = {_fmt(comp.optimal.cost, 10)}. The gap is J/J* − 1 on the same "
            "horizon, initial state and cost. The residue E(t) = Ṗx + P f + Qx + (∂f/∂x)'Px measures "
            "how far λ = P(t)x is from the costate equation; the rate is the fitted exponential "
            "decay of ‖x(t)‖ on the second half of the horizon.</p>"
            + _table(header, rows, left=2) + _parameters_list(comp) + "</section>")


def _parameters_list(comp):
    """Each law's parameters as it ran (defaults resolved), and the laws not simulated."""
    items = []
    for name, res in comp.laws.items():
        params = ", ".join(f"{k} = {_param(v)}" for k, v in res.law.params.items())
        items.append(f"<li><b>{html.escape(name)}</b>: {html.escape(params) or 'no parameters'}</li>")
    for name, reason in getattr(comp, "not_applicable", {}).items():
        items.append(f"<li><b>{html.escape(name)}</b>: not applicable, {html.escape(reason)}</li>")
    return "<p>Parameters each law ran with:</p><ul class=\"params\">" + "".join(items) + "</ul>"


def _param(value):
    if isinstance(value, float):
        return _fmt(value, 6)
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        return "[" + ", ".join(_param(v) for v in (value.tolist() if hasattr(value, "tolist") else value)) + "]"
    return str(value)


def summary_section(comp, gap_times):
    """Plain-language reading of the numbers: how far each law is from the optimum, and why."""
    p, o = comp.problem, comp.optimal
    ox, ou = cost_split(p, o.t, o.x, o.u)
    parts = [f"The optimum costs J* = {_fmt(o.cost, 8)} (status {html.escape(o.status)}): "
             f"{_fmt(ox, 4)} from the tracking error and {_fmt(ou, 4)} from the control effort."]
    ranked = sorted(comp.laws.items(), key=lambda kv: kv[1].metrics.cost)
    for name, res in ranked:
        m, tr = res.metrics, res.trajectory
        if getattr(tr, "stop_time", None) is not None:  # stopped on its singular surface: no cost
            parts.append(f"<b>{html.escape(name)}</b> ({html.escape(res.law.title)}) has no cost on the "
                         f"horizon: it reaches its singular surface at t = {_fmt(tr.stop_time, 6)} and stops.")
            continue
        lx, lu = cost_split(p, tr.t, tr.x, tr.u)
        extra = (lx - ox) + (lu - ou)
        why = ""
        if extra > 0:
            why = (f" Against the optimum, its tracking-error part changes by {lx - ox:+.4g} and its "
                   f"control-effort part by {lu - ou:+.4g}")
            t90 = gap_times.get(name)
            if t90 is not None:
                early = t90 < p.t0 + 0.35 * (p.tf - p.t0)
                why += (f"; 90 % of the extra cost is incurred by t = {_fmt(t90, 3)}, "
                        + ("so the gap comes from the transient." if early
                           else "so it builds up over the whole horizon."))
            else:
                why += "."
        parts.append(f"<b>{html.escape(name)}</b> ({html.escape(res.law.title)}) costs {_fmt(m.cost, 6)}, "
                     f"{100 * m.gap:.2f} % above the optimum; ∫‖E‖² = {_fmt(m.residue_l2, 4)}.{why}")
    if len(ranked) > 1:
        lo = min(comp.laws.items(), key=lambda kv: kv[1].metrics.residue_l2)[0]
        cheap = ranked[0][0]
        if lo != cheap:
            parts.append(f"The smallest residue ({html.escape(lo)}) does not give the smallest cost "
                         f"({html.escape(cheap)}): minimising the residue pointwise in time is not the "
                         "same as minimising J.")
    return '<section id="summary" class="summary"><h2>Reading</h2><p>' + "</p><p>".join(parts) + "</p></section>"


def figures_section(figures):
    """The figures as ``<figure>`` elements with data URIs: the SVG of a figure rendered with
    ``--figure-format svg``, else the PNG (also for PDF figures: browsers do not show PDF images)."""
    items = []
    for k, fig in enumerate(figures, 1):
        svg = getattr(fig, "vector_format", None) == "svg"
        data = base64.b64encode(fig.vector if svg else bytes(fig.png)).decode("ascii")
        mime = "image/svg+xml" if svg else "image/png"
        source = f' <span class="source">Reproduces {html.escape(fig.source)}.</span>' if fig.source else ""
        items.append(f'<figure id="fig-{fig.key}"><img alt="{html.escape(fig.title)}" '
                     f'src="data:{mime};base64,{data}"><figcaption><b>Figure {k}. '
                     f"{html.escape(fig.title)}.</b> {html.escape(fig.caption)}{source}</figcaption></figure>")
    return '<section id="figures"><h2>Figures</h2>' + "".join(items) + "</section>"


def notes_section(figures, page):
    """Reproduced figures and the references cited anywhere on ``page``."""
    sources = [f"<li>{html.escape(f.source)}: Figure “{html.escape(f.title)}”</li>" for f in figures if f.source]
    body = ("<p>Figures of the source papers reproduced here (same quantities, our computation):</p><ul>"
            + "".join(sources) + "</ul>") if sources else "<p>No figure of the source papers applies to this problem.</p>"
    refs = cited(page + body)
    if refs:
        body += ('<h3>References</h3><ul class="references">'
                 + "".join(f"<li>{html.escape(format_reference(r))}</li>" for r in refs) + "</ul>")
    return '<section id="notes"><h2>Notes</h2>' + body + "</section>"


def analysis_section(eigen, ucc):
    """Riccati and controllability facts behind the residue."""
    eig = eigen[1]
    rows = [("eigenvalues of P(t) on the horizon", f"[{_fmt(eig.min())}, {_fmt(eig.max())}]")]
    if ucc is not None:
        rows += [("controllability window δ", _fmt(ucc.window)),
                 ("min λ_min W_c(t, t+δ)", f"{_fmt(ucc.lambda_min_min)} at t = {_fmt(ucc.t_lambda_min, 4)}"),
                 ("max λ_max W_c(t, t+δ)", _fmt(ucc.lambda_max_max)),
                 ("max ‖Φ(t, t+δ)‖", _fmt(ucc.phi_norm_max)),
                 ("verdict", html.escape(ucc.verdict + (f" (λ_min falls from t = {_fmt(ucc.trend_start, 4)})"
                                                        if ucc.trend else "")))]
    return ('<section id="analysis"><h2>Riccati solution and controllability</h2><p>P(t) solves the '
            "differential Riccati equation of the nominal linear error system ([NearOpt] eq. 28 for "
            "the chained form; the linearisation along the reference otherwise). The controllability "
            "Gramian over sliding windows tests uniform complete controllability ([NearOpt] Def. 1).</p>"
            + _table(["item", "value"], rows, left=2) + "</section>")


def render(comp, figures, gap_times, eigen, ucc, timestamp, family=""):
    """The report page as a string (``family``: an HTML section of a law family, after the reading)."""
    title = f"Optimality comparison — {comp.problem.name}"
    body = (summary_section(comp, gap_times) + "\n" + family + problem_section(comp) + "\n"
            + optimum_section(comp) + "\n" + laws_section(comp) + "\n" + analysis_section(eigen, ucc) + "\n"
            + figures_section(figures))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n"
            f'<p class="timestamp" data-timestamp="1">{html.escape(_timing_line(comp, timestamp))}</p>\n'
            + body + "\n" + notes_section(figures, body) + "\n</body></html>\n")
