"""The optimality-comparison report: one self-contained HTML file plus JSON, NPZ and PNGs.

``report(comparison, out_dir)`` writes ``report.html`` (figures embedded as data URIs, no
external resources), ``comparison.json`` / ``comparison.npz`` / ``comparison.tex`` and every
figure as a PNG (or SVG or PDF: ``figure_format``);
all files are written atomically. The page is a function of the comparison except for one
line marked ``data-timestamp``.
"""
from __future__ import annotations

import datetime as _dt

from ..analysis import gap_time
from ..arguments import as_callable, as_choice, as_path, as_str
from ..compare import Comparison
from ..compare_sampled import SampledComparison
from ..gramians import GramianReport, ucc_for_report
from ..io import ResultFolder
from .figure_data import FigureData
from .figures import FIGURE_FORMATS, build_figures, riccati_eigenvalues
from .figures import figure_format as figure_format_of
from .html import render
from .output import write_report
from .sampled import sampled_report
from .switching import robustness_for_report, switching_figures, switching_section
from .x4 import x4_figures, x4_section

__all__ = ["report", "ucc_for_report"]


def report(comparison, out_dir, progress=None, timestamp=None, ucc=None, figure_format="png"):
    """Write the report of ``comparison`` into ``out_dir``.

    Parameters
    ----------
    comparison : Comparison
        From :func:`ocp_chained.compare`.
    out_dir : path-like or ResultFolder
        Created if missing; or a :class:`~ocp_chained.io.ResultFolder` already open (the
        command line's, checked and locked first), which the caller commits.
    progress : callable, optional
        Called with a one-line message per stage.
    timestamp : str, optional
        The text of the marked timestamp line (default: now, UTC, ISO 8601).
    ucc : GramianReport, optional
        :func:`ucc_for_report` of the problem, if already computed (e.g. alongside the
        comparison, as the command line does).
    figure_format : {"png", "svg", "pdf"}, default "png"
        The format of the figure files. ``"svg"``: the page embeds the SVGs; ``"pdf"``: the
        PDFs are written beside the page, which embeds the PNGs of the same figures (browsers
        show no PDF images). The same matplotlib figure is rendered in both, so the PNG and
        the SVG or PDF show the same artists.

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.

    Raises
    ------
    TypeError, ValueError
        For a bad argument, before any work, naming it.
    """
    if not isinstance(comparison, (Comparison, SampledComparison)):
        raise TypeError(f"comparison: expected a Comparison (ocp_chained.compare(...)), got {type(comparison).__name__}")
    if not isinstance(out_dir, ResultFolder):
        as_path(out_dir, "out_dir")
    as_callable(progress, "progress")
    as_str(timestamp, "timestamp", optional=True)
    if ucc is not None and not isinstance(ucc, GramianReport):
        raise TypeError(f"ucc: expected a GramianReport (ocp_chained.report.ucc_for_report), got {type(ucc).__name__}")
    as_choice(figure_format, "figure_format", FIGURE_FORMATS)
    if comparison.problem.sampled_data:  # sampled-data laws: their own page
        return sampled_report(comparison, out_dir, progress, timestamp, figure_format)
    say = progress or (lambda msg: None)
    comp = comparison
    if ucc is None:
        say("controllability report of the nominal linear system")
        ucc = ucc_for_report(comp.problem)
    say("figures")
    eigen = riccati_eigenvalues(comp)
    data = FigureData.of(comp, eigen, ucc)  # what the figures draw: also comparison.npz's arrays
    with figure_format_of(figure_format):  # (the forked workers inherit it)
        figures = build_figures(data)
        grid = robustness_for_report(comp)  # hybrid laws on a problem with a two-parameter box
        if grid is not None:
            say("robustness over the uncertainty box")
        figures += switching_figures(comp, grid)
        figures += x4_figures(comp)  # X4 vehicles ([Watanabe 2009]): by the problem's model kind
    opt = data.optimal
    gap_times = {name: gap_time(r.trajectory.t, r.trajectory.running_cost, opt.t, opt.running_cost)
                 for name, r in comp.laws.items()}
    stamp = timestamp or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    say("writing files")
    page = render(comp, figures, gap_times, eigen, ucc, stamp, switching_section(comp, grid) + x4_section(comp))
    return write_report(comp, out_dir, figures, page, ucc=ucc, figure_format=figure_format, arrays=data.arrays)
