"""The files of one report, written into its result folder as one unit."""
from __future__ import annotations

from ..compare import write_comparison
from ..io import ResultFolder

__all__ = ["write_report"]


def write_report(comp, out_dir, figures, page):
    """Write ``comparison.json``/``.npz``, every figure as a PNG and ``report.html``.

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

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.
    """
    with ResultFolder.use(out_dir) as folder:
        write_comparison(comp, folder)
        for k, fig in enumerate(figures, 1):
            folder.write_bytes(f"figure{k:02d}_{fig.key}.png", fig.png)
        return folder.write_text("report.html", page)
