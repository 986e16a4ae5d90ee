"""Results in Jupyter and back from disk: HTML tables and saved comparisons.

- :func:`solution_html` / :func:`comparison_html`: the ``_repr_html_`` tables of
  :class:`~ocp_chained.optimal.OptimalSolution` and :class:`~ocp_chained.compare.Comparison`
  (the latter from the ``comparison.json`` content, so a saved comparison renders the same).
- :class:`SavedComparison`: a comparison read back from ``comparison.json`` (and the arrays of
  ``comparison.npz`` beside it), read-only, without recomputing anything.

This module reads plain data only (numbers, dicts, files); it imports nothing of the solver.
"""
from __future__ import annotations

import copy
import html
import json
import math
import types
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .io import _plain

__all__ = ["SavedComparison", "comparison_html", "jsonable", "solution_html"]


def jsonable(obj):
    """``obj`` as ``comparison.json`` / ``solution.json`` hold it: numpy values as Python
    numbers and lists, tuples as lists, non-finite floats as ``None`` (the writer's own
    conversion, :mod:`ocp_chained.io`)."""
    return _plain(obj)


def _cell(value, digits=6):
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float, np.integer, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return html.escape(str(v))
        if isinstance(value, (int, np.integer)):
            return str(int(value))
        return f"{v:.{digits - 2}e}" if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5) else f"{v:.{digits}g}"
    if isinstance(value, dict):
        return html.escape(", ".join(f"{k} = {_text(v)}" for k, v in value.items()))
    return html.escape(_text(value))


def _text(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return str(value)


def _table(header, rows):
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def solution_html(solution):
    """The HTML table of an :class:`~ocp_chained.optimal.OptimalSolution`."""
    s = solution
    status = s.status + (f" ({s.status_reason})" if s.status_reason else "")
    mesh = f"{s.mesh.get('scheme', '')} degree {s.mesh.get('degree', '')}, N = {s.mesh.get('N', '')}"
    solver = (f"{s.ipopt_status}, {s.iterations} iterations" if s.method == "ipopt"
              else f"not run: Newton continuation, {s.iterations} steps")
    rows = [("problem", html.escape(s.problem)), ("status", html.escape(status)), ("cost J*", _cell(s.cost, 12)),
            ("final time", _cell(s.tf)), ("Ipopt", html.escape(solver)),
            ("mesh", html.escape(mesh)), ("mesh error estimate", _cell(s.mesh_error.get("estimate"))),
            ("mesh tolerance", _cell(s.mesh_error.get("tolerance")))]
    rows += [(f"PMP {k}", _cell(v)) for k, v in s.pmp.items() if not isinstance(v, (dict, list))]
    for name, check in (("mesh convergence", s.convergence), ("indirect check", s.indirect)):
        if isinstance(check, dict):
            rows.append((name, _cell({k: v for k, v in check.items() if not isinstance(v, (dict, list))})))
    rows.append(("build / solve time", html.escape(f"{s.build_time:.3f} s / {s.solve_time:.3f} s")))
    return "<div><b>OptimalSolution</b>" + _table(("quantity", "value"), [(html.escape(a), b) for a, b in rows]) + "</div>"


_LAW_COLUMNS = (("cost", "J"), ("gap", "J/J* − 1"), ("final_error", "‖x(tf)‖"), ("peak_input", "max ‖u‖"),
                ("rate", "rate"))


def comparison_html(summary):
    """The HTML tables of a comparison from its ``comparison.json`` content: the optimum, then
    one row per law (status, cost, gap and the parameters it ran with)."""
    opt = summary.get("optimal", {})
    head = (f"<div><b>Comparison</b> of {html.escape(str(summary.get('problem', '')))}: optimum "
            f"J* = {_cell(opt.get('cost'), 12)} ({html.escape(str(opt.get('status', '')))}, "
            f"{_cell(opt.get('iterations'))} Ipopt iterations)")
    rows = []
    for name, entry in summary.get("laws", {}).items():
        status = str(entry.get("status", ""))
        if entry.get("status_time") is not None:
            status += f" at t = {entry['status_time']:.6g}"
        if entry.get("status_reason"):
            status += f": {entry['status_reason']}"
        rows.append([html.escape(name), html.escape(str(entry.get("title", ""))), html.escape(status)]
                    + [_cell(entry.get(key)) for key, _ in _LAW_COLUMNS] + [_cell(entry.get("params"))])
    table = _table(["law", "title", "status"] + [label for _, label in _LAW_COLUMNS] + ["parameters"], rows)
    notes = "".join(f"<p>{html.escape(str(w))}</p>" for w in summary.get("warnings", []))
    if summary.get("residue_note"):
        notes += f"<p>{html.escape(summary['residue_note'])}</p>"
    return head + table + notes + "</div>"


_PARTS = ("t", "x", "u", "lam", "xhat", "xd", "residue", "running_cost")  # comparison.npz per trajectory


def _frozen(arrays):
    out = {}
    for key, value in arrays.items():
        a = np.array(value)
        a.setflags(write=False)
        out[key] = a
    return types.MappingProxyType(out)


@dataclass(frozen=True)
class SavedComparison:
    """A comparison read back from its result folder: the numbers, not the objects.

    Made by :meth:`Comparison.from_json <ocp_chained.compare.Comparison.from_json>`. It holds
    exactly the content of ``comparison.json`` (the same numbers a fresh
    :meth:`Comparison.to_dict` gives) and, where ``comparison.npz`` lies beside it, the saved
    trajectories; nothing is recomputed and nothing can be changed (accessors return copies,
    arrays are read-only).

    Attributes
    ----------
    path : pathlib.Path
        The ``comparison.json`` read.
    arrays : mapping
        ``comparison.npz``: ``optimal_t``, ``optimal_x``, ..., ``{law}_t``, ``{law}_x``,
        ``{law}_u``, ... (read-only arrays; empty without the file).
    """

    path: Path
    _data: dict = field(repr=False)
    arrays: types.MappingProxyType = field(repr=False, default_factory=lambda: types.MappingProxyType({}))

    @classmethod
    def read(cls, path):
        """Read ``path`` (``comparison.json``, or the folder holding it).

        Raises
        ------
        ValueError
            Naming the file when it is missing, not JSON, or not a comparison.
        """
        path = Path(path)
        if path.is_dir():
            path = path / "comparison.json"
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not a JSON file ({exc})") from None
        missing = [k for k in ("problem", "optimal", "laws") if not isinstance(data, dict) or k not in data]
        if missing:
            raise ValueError(f"{path}: not a comparison.json (no {missing[0]!r} entry)")
        npz = path.with_suffix(".npz")
        arrays = {}
        if npz.is_file():
            with np.load(npz) as f:
                arrays = {k: f[k] for k in f.files}
        return cls(path, data, _frozen(arrays))

    @property
    def problem(self):
        """The problem's name."""
        return self._data["problem"]

    @property
    def optimal(self):
        """The optimum's entry (cost, status, iterations, mesh, PMP summary, checks): a copy."""
        return copy.deepcopy(self._data["optimal"])

    @property
    def laws(self):
        """Law name -> its entry (metrics, status, parameters): a copy."""
        return copy.deepcopy(self._data["laws"])

    @property
    def warnings(self):
        return tuple(self._data.get("warnings", ()))

    def cost(self, law=None):
        """``J`` of ``law`` (the optimum's ``J*`` without one); ``None`` where not finite."""
        return self._data["optimal"]["cost"] if law is None else self._entry(law).get("cost")

    def gap(self, law):
        """``J / J* - 1`` of ``law``."""
        return self._entry(law).get("gap")

    def trajectory(self, law):
        """``{"t", "x", "u", ...}`` of ``law`` (``"optimal"`` for the optimum) from
        ``comparison.npz`` (read-only arrays)."""
        out = {part: self.arrays[f"{law}_{part}"] for part in _PARTS if f"{law}_{part}" in self.arrays}
        if not out:
            where = "has none" if self.arrays else "is absent"
            raise ValueError(f"law: no saved trajectory of {law!r} (comparison.npz {where}; the laws are "
                             f"{list(self._data['laws'])}, and 'optimal')")
        return out

    def _entry(self, law):
        if law not in self._data["laws"]:
            raise ValueError(f"law: {law!r} is not in this comparison; it has {list(self._data['laws'])}")
        return self._data["laws"][law]

    def to_dict(self):
        """The ``comparison.json`` content (a copy)."""
        return copy.deepcopy(self._data)

    def _repr_html_(self):
        return comparison_html(self._data)

    def __repr__(self):
        return f"<SavedComparison {self.problem!r}: {len(self._data['laws'])} laws, from {str(self.path)!r}>"
