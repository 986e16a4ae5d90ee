"""The files of one report, written into its result folder as one unit."""
from __future__ import annotations

from ..arguments import as_choice
from ..compare import write_comparison
from ..io import ResultFolder
from .figures import FIGURE_FORMATS

__all__ = ["write_figures", "write_report"]


def write_figures(folder, figures, figure_format="png"):
    """Stage every figure as ``figureNN_KEY.EXT`` in ``folder`` (a :class:`ResultFolder`).

    Parameters
    ----------
    folder : ResultFolder
    figures : list of Figure
    figure_format : {"png", "svg", "pdf"}
        The files' format; ``"svg"`` and ``"pdf"`` need figures rendered inside
        :func:`~ocp_chained.report.figures.figure_format` of that format.

    Raises
    ------
    ValueError
        ``"figure_format: ..."`` for another format, or a figure not rendered in it.
    """
    as_choice(figure_format, "figure_format", FIGURE_FORMATS)
    for k, fig in enumerate(figures, 1):
        if figure_format == "png":
            data = bytes(fig.png)
        elif fig.vector_format == figure_format:
            data = fig.vector
        else:
            raise ValueError(f"figure_format: figure {fig.key!r} was not rendered as {figure_format} "
                             "(draw it inside figure_format())")
        folder.write_bytes(f"figure{k:02d}_{fig.key}.{figure_format}", data)


def write_report(comp, out_dir, figures, page, ucc=None, figure_format="png", arrays=None):
    """Write ``comparison.json``/``.npz``/``.tex``, every figure and ``report.html``.

    Parameters
    ----------
    comp : Comparison
    out_dir : path-like or ResultFolder
        A path (committed here: the folder afterwards holds exactly this report's files,
        the previous run's others removed) or a :class:`~ocp_chained.io.ResultFolder` that
        the caller commits.
    figures : list of Figure
    page : str
        The HTML text.
    ucc : GramianReport, optional
        The controllability report, saved in ``comparison.npz`` for the ``"ucc"`` figure.
    figure_format : {"png", "svg", "pdf"}, default "png"
        The format of the figure files (:func:`write_figures`).
    arrays : dict, optional
        ``comparison.npz``'s arrays if the figures already made them (:func:`write_comparison
        <ocp_chained.compare.write_comparison>`).

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.
    """
    with ResultFolder.use(out_dir) as folder:
        write_comparison(comp, folder, ucc=ucc, arrays=arrays)
        write_figures(folder, figures, figure_format)
        return folder.write_text("report.html", page)
