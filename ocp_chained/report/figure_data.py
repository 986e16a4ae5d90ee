"""What the comparison figures read: the ``plot.*`` arrays of ``comparison.npz``.

The report's figures (:mod:`ocp_chained.report.figures`) compute nothing: everything they
draw beyond the trajectories (the optimum's accumulated cost, the eigenvalues of ``P(t)``,
the car's plane paths, the PPR's mechanical coordinates, the Gramian's eigenvalues, the
names of the axes) is computed once, by :func:`ocp_chained.compare.figure_arrays`, when the
comparison is written, and saved in ``comparison.npz`` under ``plot.*`` keys beside the
trajectories.
:class:`FigureData` reads them back, from a live comparison or from a saved one alike, so
:meth:`Comparison.plot <ocp_chained.compare.Comparison.plot>` and
:meth:`SavedComparison.plot <ocp_chained.notebook.SavedComparison.plot>` draw the same
figures from the same numbers.

``plot.*`` keys: ``state_names``, ``input_names``, ``tracking``, ``model_kind``,
``physical_kind`` (``""`` without a physical plant); ``optimal_running_cost``;
``LAW_residue_norm2`` (``||E(t)||^2``) and, for a law with an observer,
``LAW_observer_error`` (``||z - z_hat||``); ``riccati_t``, ``riccati_eig``; for the car
``path_reference``, ``path_optimal``, ``LAW_path`` (the guide point in the plane); for the
PPR ``ppr_law``, ``ppr_lbar``, ``ppr_reference_path``, ``ppr_snapshot_t``,
``ppr_snapshots`` (joint 3 and the link angle every 0.25 s), ``ppr_q``, ``ppr_tau``,
``ppr_chained_x``, ``ppr_chained_u``; with the controllability report ``ucc_t``,
``ucc_lambda_min``, ``ucc_lambda_max``, ``ucc_window``, ``ucc_verdict``.
"""
from __future__ import annotations

from types import SimpleNamespace

__all__ = ["FigureData"]

PREFIX = "plot."


class FigureData:
    """The figures' input, read from ``comparison.npz`` arrays (live or saved alike).

    Parameters
    ----------
    laws : sequence of str
        The comparison's laws in report order (those without a trajectory, e.g. not
        applicable ones, are left out).
    arrays : mapping
        ``comparison.npz``: the trajectories (``optimal_t``, ``LAW_x``, ...) and the
        ``plot.*`` arrays of :func:`ocp_chained.compare.figure_arrays`.

    Raises
    ------
    ValueError
        ``"arrays: ..."`` when ``arrays`` holds no figure data (a ``comparison.npz`` written
        before the figures' data was saved, or of a sampled-data comparison).

    Attributes
    ----------
    arrays : dict
        The arrays it was made from (``comparison.npz``'s: the trajectories and ``plot.*``).
    problem : SimpleNamespace
        ``nx``, ``nu``, ``state_names``, ``input_names``, ``is_tracking``, ``model_kind``,
        ``physical_kind``.
    optimal : SimpleNamespace
        ``t``, ``x``, ``u``, ``running_cost``.
    laws : dict
        Law name -> ``SimpleNamespace(t, x, u, running_cost, residue_norm2, observer_error,
        path)`` (``observer_error`` and ``path`` are ``None`` where they do not apply).
    eigen : tuple
        ``(t, eigenvalues of P(t))``.
    path : SimpleNamespace or None
        The car's ``reference`` and ``optimal`` plane paths.
    ppr : SimpleNamespace or None
        The PPR's figure data (``law``, ``lbar``, ``reference_path``, ``snapshots``, ``t``,
        ``q``, ``tau``, ``chained_x``, ``chained_u``).
    ucc : SimpleNamespace or None
        ``t``, ``lambda_min``, ``lambda_max``, ``window``, ``verdict``.
    """

    def __init__(self, laws, arrays):
        self.arrays = arrays
        a = {k[len(PREFIX):]: v for k, v in arrays.items() if k.startswith(PREFIX)}
        if "state_names" not in a or "optimal_t" not in arrays:
            raise ValueError("arrays: no figure data (comparison.npz has no plot.* arrays: it was written by "
                             "an older version, or it is a sampled-data comparison's); write the comparison "
                             "again to plot it")
        names, inputs = [str(s) for s in a["state_names"]], [str(s) for s in a["input_names"]]
        self.problem = SimpleNamespace(nx=len(names), nu=len(inputs), state_names=tuple(names),
                                       input_names=tuple(inputs), is_tracking=bool(a["tracking"]),
                                       model_kind=str(a["model_kind"]), physical_kind=str(a["physical_kind"]))
        self.optimal = SimpleNamespace(t=arrays["optimal_t"], x=arrays["optimal_x"], u=arrays["optimal_u"],
                                       running_cost=a["optimal_running_cost"])
        self.laws = {}
        for name in laws:
            if f"{name}_t" not in arrays:
                continue
            self.laws[name] = SimpleNamespace(
                t=arrays[f"{name}_t"], x=arrays[f"{name}_x"], u=arrays[f"{name}_u"],
                running_cost=arrays[f"{name}_running_cost"], residue_norm2=a[f"{name}_residue_norm2"],
                observer_error=a.get(f"{name}_observer_error"), path=a.get(f"{name}_path"))
        self.eigen = (a["riccati_t"], a["riccati_eig"])
        self.path = (SimpleNamespace(reference=a["path_reference"], optimal=a["path_optimal"])
                     if "path_reference" in a else None)
        self.ppr = None
        if "ppr_law" in a:
            law = str(a["ppr_law"])
            self.ppr = SimpleNamespace(law=law, lbar=float(a["ppr_lbar"]), reference_path=a["ppr_reference_path"],
                                       snapshot_t=a["ppr_snapshot_t"], snapshots=a["ppr_snapshots"],
                                       t=arrays[f"{law}_t"], q=a["ppr_q"], tau=a["ppr_tau"],
                                       chained_x=a["ppr_chained_x"], chained_u=a["ppr_chained_u"])
        self.ucc = (SimpleNamespace(t=a["ucc_t"], lambda_min=a["ucc_lambda_min"], lambda_max=a["ucc_lambda_max"],
                                    window=float(a["ucc_window"]), verdict=str(a["ucc_verdict"]))
                    if "ucc_t" in a else None)

    @classmethod
    def of(cls, comp, eigen, ucc=None):
        """The figure data of a live comparison: :meth:`Comparison.arrays` and
        :func:`~ocp_chained.compare.figure_arrays`, read as a saved comparison's are."""
        from ..compare import figure_arrays
        return cls(list(comp.laws), {**comp.arrays(), **figure_arrays(comp, ucc, eigen)})
