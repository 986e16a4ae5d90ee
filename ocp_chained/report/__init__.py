"""The optimality-comparison report: one self-contained HTML file plus JSON, NPZ and PNGs.

``report(comparison, out_dir)`` writes ``report.html`` (figures embedded as data URIs, no
external resources), ``comparison.json`` / ``comparison.npz`` and every figure as a PNG;
all files are written atomically. The page is a function of the comparison except for one
line marked ``data-timestamp``.
"""
from __future__ import annotations

import datetime as _dt

from ..analysis import gap_time, running_cost_history
from ..gramians import ucc_for_report
from .figures import build_figures, riccati_eigenvalues
from .html import render
from .output import write_report
from .sampled import sampled_report
from .switching import robustness_for_report, switching_figures, switching_section
from .x4 import x4_figures, x4_section

__all__ = ["report", "ucc_for_report"]


def report(comparison, out_dir, progress=None, timestamp=None, ucc=None):
    """Write the report of ``comparison`` into ``out_dir``.

    Parameters
    ----------
    comparison : Comparison
        From :func:`ocp_chained.compare`.
    out_dir : path-like
        Created if missing.
    progress : callable, optional
        Called with a one-line message per stage.
    timestamp : str, optional
        The text of the marked timestamp line (default: now, UTC, ISO 8601).
    ucc : GramianReport, optional
        :func:`ucc_for_report` of the problem, if already computed (e.g. alongside the
        comparison, as the command line does).

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.
    """
    if comparison.problem.sampled_data:  # sampled-data laws: their own page
        return sampled_report(comparison, out_dir, progress, timestamp)
    say = progress or (lambda msg: None)
    comp = comparison
    if ucc is None:
        say("controllability report of the nominal linear system")
        ucc = ucc_for_report(comp.problem)
    say("figures")
    eigen = riccati_eigenvalues(comp)
    figures = build_figures(comp, eigen, ucc)
    grid = robustness_for_report(comp)  # hybrid laws on a problem with a two-parameter box
    if grid is not None:
        say("robustness over the uncertainty box")
    figures += switching_figures(comp, grid)
    figures += x4_figures(comp)  # X4 vehicles ([Watanabe 2009]): by the problem's model kind
    opt = comp.optimal
    j_opt = running_cost_history(comp.problem, opt.t, opt.x, opt.u)
    gap_times = {name: gap_time(r.trajectory.t, r.trajectory.running_cost, opt.t, j_opt)
                 for name, r in comp.laws.items()}
    stamp = timestamp or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    say("writing files")
    return write_report(comp, out_dir, figures, render(comp, figures, gap_times, eigen, ucc, stamp,
                                                       switching_section(comp, grid) + x4_section(comp)))
