"""Results in Jupyter and back from disk: HTML tables and saved comparisons.

- :func:`solution_html` / :func:`comparison_html`: the ``_repr_html_`` tables of
  :class:`~ocp_chained.optimal.OptimalSolution` and :class:`~ocp_chained.compare.Comparison`
  (the latter from the ``comparison.json`` content, so a saved comparison renders the same).
- :class:`SavedComparison`: a comparison read back from ``comparison.json`` (and the arrays of
  ``comparison.npz`` beside it), read-only, without recomputing anything; it plots the
  report's figures from the saved arrays.
- :func:`comparison_frame`, :func:`solution_frame`, :func:`sweep_frame`: results as pandas
  DataFrames (``pip install "ocp_chained[pandas]"``; pandas is imported on use only), with
  ``df.attrs["units"]`` and ``df.attrs["descriptions"]`` (column -> text).
- :func:`comparison_latex`: the law table as a LaTeX ``tabular`` (booktabs), ``comparison.tex``.

This module reads plain data only (numbers, dicts, files); it imports nothing of the solver.
"""
from __future__ import annotations

import copy
import html
import json
import math
import types
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .io import MANIFEST, _plain, check_manifest

__all__ = ["SavedComparison", "comparison_frame", "comparison_html", "comparison_latex", "finite_median",
           "jsonable", "latex_escape", "solution_frame", "solution_html", "status_counts", "sweep_frame",
           "sweep_html"]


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


# -- DataFrames ---------------------------------------------------------------------------------
def _pandas():
    try:
        import pandas
    except ImportError:
        raise ImportError('to_frame() needs pandas: pip install "ocp_chained[pandas]"') from None
    return pandas


_LAW_FIELDS = {  # comparison.json law entry -> (unit, description); the frame's columns, in order
    "title": ("", "what the law is (its source)"),
    "status": ("", "closed-loop status: ok / singular / diverged / failed / not applicable"),
    "status_time": ("time", "when the run became singular, diverged or failed (empty otherwise)"),
    "status_reason": ("", "why the status is not ok"),
    "cost": ("cost", "the law's cost J as the problem defines it"),
    "segment_cost": ("cost", "the law's cost on the optimum's segment [t0, optimum_until]"),
    "gap": ("1", "J / J* - 1 against the optimum"),
    "residue_l2": ("residue^2 * time", "integral of ||E(t)||^2 dt, the optimality residue with lambda = P(t) x"),
    "residue_max": ("residue^2", "max_t ||E(t)||^2"),
    "residue0": ("residue^2", "||E(t0)||^2"),
    "final_error": ("state", "||x(tf) - target||"),
    "rate": ("1/time", "fitted exponential decay rate of ||x|| on the second half of the horizon"),
    "peak_state": ("state", "max_t ||x(t)||"),
    "peak_input": ("input", "max_t ||u(t)||"),
    "chattering": ("input/time", "total variation of u per unit time, all inputs summed"),
    "singular_distance": ("1", "min_t |g(t, x)| of a law with a singular surface g = 0"),
    "stop_time": ("time", "where the run stopped on the singular surface"),
}
"""Units are those of the problem (its time, state, input and cost); ``"1"``: dimensionless."""


def _scalar(value):
    return value is None or (isinstance(value, (bool, int, float, str)))


def comparison_frame(summary):
    """The law table of a comparison as a DataFrame: one row per law (index ``law``).

    Parameters
    ----------
    summary : dict
        The ``comparison.json`` content (:meth:`Comparison.to_dict`): the numbers of the
        frame are exactly the file's (``None`` as NaN).

    Returns
    -------
    pandas.DataFrame
        Columns ``title``, ``status``, ``status_time``, ``status_reason``, ``cost``, ``gap``,
        the residues, ``final_error``, ``rate``, ``peak_state``, ``peak_input``, ... (every
        scalar entry of a law; lists and the parameters stay in the JSON file);
        ``attrs["units"]``, ``attrs["descriptions"]`` (column -> text), ``attrs["problem"]``,
        ``attrs["optimal"]`` (``cost``, ``status`` of the optimum).

    Raises
    ------
    ImportError
        Without pandas (``pip install "ocp_chained[pandas]"``).
    TypeError
        When ``summary`` is not a dict with a ``laws`` entry.
    """
    pd = _pandas()
    if not isinstance(summary, dict) or not isinstance(summary.get("laws"), dict):
        raise TypeError(f"summary: expected the comparison.json content (a dict with 'laws'), got "
                        f"{type(summary).__name__}")
    laws = summary["laws"]
    seen = {k for entry in laws.values() for k, v in entry.items() if _scalar(v)}
    columns = [k for k in _LAW_FIELDS if k in seen] + sorted(seen - set(_LAW_FIELDS))
    frame = pd.DataFrame([[entry.get(k) for k in columns] for entry in laws.values()],
                         index=pd.Index(list(laws), name="law"), columns=columns)
    for k in columns:  # numbers as floats (None as NaN), texts as objects (None kept)
        if all(isinstance(entry.get(k), (int, float)) and not isinstance(entry.get(k), bool)
               or entry.get(k) is None for entry in laws.values()):
            frame[k] = frame[k].astype(float)
    opt = summary.get("optimal", {})
    frame.attrs.update(units={k: _LAW_FIELDS.get(k, ("", ""))[0] for k in columns},
                       descriptions={k: _LAW_FIELDS.get(k, ("", k))[1] for k in columns},
                       problem=summary.get("problem"),
                       optimal={"cost": opt.get("cost"), "status": opt.get("status")})
    return frame


def solution_frame(solution, problem=None):
    """The optimal trajectory as a DataFrame: one row per point of the solution grid.

    Parameters
    ----------
    solution : OptimalSolution
    problem : Problem, optional
        Names the columns by its state and input names (default ``x1, ...``, ``u1, ...``).

    Returns
    -------
    pandas.DataFrame
        Columns ``t``, the states, the inputs and the costates ``lam_<state>``;
        ``attrs["units"]``, ``attrs["descriptions"]``, ``attrs["problem"]``, ``attrs["cost"]``.

    Raises
    ------
    ImportError
        Without pandas.
    TypeError
        ``"problem: ..."`` when it is not a problem.
    ValueError
        ``"problem: ..."`` when its dimensions are not the solution's.
    """
    pd = _pandas()
    nx, nu = solution.x.shape[1], solution.u.shape[1]
    if problem is not None and not all(hasattr(problem, a) for a in ("nx", "nu", "state_names", "input_names")):
        raise TypeError(f"problem: expected a Problem (oc.load_problem), got {type(problem).__name__}")
    if problem is None:
        states, inputs = [f"x{i + 1}" for i in range(nx)], [f"u{j + 1}" for j in range(nu)]
    elif (problem.nx, problem.nu) != (nx, nu):
        raise ValueError(f"problem: {problem.name!r} has {problem.nx} states and {problem.nu} inputs, "
                         f"the solution {nx} and {nu}")
    else:
        states, inputs = list(problem.state_names), list(problem.input_names)
    costates = [f"lam_{n}" for n in states]
    data = {"t": np.asarray(solution.t, float)}
    data.update(zip(states, np.asarray(solution.x, float).T))
    data.update(zip(inputs, np.asarray(solution.u, float).T))
    data.update(zip(costates, np.asarray(solution.lam, float).T))
    frame = pd.DataFrame(data)
    units = {"t": "time", **{n: "state" for n in states}, **{n: "input" for n in inputs},
             **{n: "cost/state" for n in costates}}
    desc = {"t": "time of the solution grid (collocation points and mesh points)",
            **{n: f"state {n}" for n in states}, **{n: f"input {n}" for n in inputs},
            **{c: f"PMP costate of {n} (H = L + lam' f)" for c, n in zip(costates, states)}}
    frame.attrs.update(units=units, descriptions=desc, problem=solution.problem, cost=float(solution.cost))
    return frame


def _sweep_unit(column):
    field = column.rpartition(".")[2]
    if column == "point" or field in ("status", "error", "method"):
        return ""
    if column.startswith("optimal."):
        return {"cost": "cost", "iterations": "1", "warm_start": "", "mesh_error": "1",
                "solve_time_s": "s"}.get(field, "1")
    if field in _LAW_FIELDS:
        return _LAW_FIELDS[field][0]
    if field == "tracking_error_max":
        return "output"
    return "problem units"


def sweep_frame(sweep):
    """The table of a finished sweep (``sweep.npz``, the columns of ``sweep.csv``) as a
    DataFrame: one row per grid point, in point order.

    Parameters
    ----------
    sweep : Sweep
        A finished sweep (:func:`ocp_chained.sweep` or :meth:`Sweep.read`).

    Returns
    -------
    pandas.DataFrame
        The columns of ``sweep.csv`` (numbers as floats, ``point`` as integers, statuses as
        text); ``attrs["units"]``, ``attrs["descriptions"]`` (``sweep.json``'s ``columns``),
        ``attrs["problem"]``, ``attrs["over"]`` (the swept keys).

    Raises
    ------
    ImportError
        Without pandas.
    ValueError
        When the sweep has no table yet (not finished: ``--resume`` completes it).
    """
    pd = _pandas()
    meta = sweep.meta
    columns = list(meta["columns"])
    if not meta.get("complete") or not (Path(sweep.path) / "sweep.npz").is_file():
        raise ValueError(f"sweep: {str(sweep.path)!r} has no table yet (the sweep has not finished; run it "
                         "again with --resume)")
    arrays = sweep.arrays(columns)
    frame = pd.DataFrame({c: arrays[c] for c in columns})
    frame.attrs.update(units={c: _sweep_unit(c) for c in columns}, descriptions=dict(meta["columns"]),
                       problem=meta["problem"], over=[o["key"] for o in meta["over"]])
    return frame


def sweep_html(sweep):
    """The HTML table of a finished sweep: the grid, then per law its statuses and gaps."""
    m = sweep.meta
    head = (f"<div><b>Sweep</b> of {html.escape(str(m['problem']))}: {int(m['n_points'])} points over "
            + html.escape(", ".join(o["key"] for o in m["over"])) + f" ({html.escape(str(m['combine']))})")
    if not m.get("complete"):
        return head + f"; {int(m.get('points_done', 0))} done, not finished</div>"
    wanted = ["optimal.status", "optimal.cost"] + [f"{law}.{f}" for law in m["laws"] for f in ("status", "gap", "cost")]
    a = sweep.arrays(wanted)
    rows = []
    if m["optimum"]:
        rows.append(["optimum", html.escape(status_counts(a["optimal.status"])), "—", "—",
                     _cell(finite_median(a["optimal.cost"]))])
    for law in m["laws"]:
        gap = a.get(f"{law}.gap", np.zeros(0))
        finite = gap[np.isfinite(gap)]
        rows.append([html.escape(law), html.escape(status_counts(a[f"{law}.status"])),
                     _cell(finite_median(gap)), _cell(float(finite.max()) if finite.size else None),
                     _cell(finite_median(a[f"{law}.cost"]))])
    return head + _table(["", "statuses", "median gap", "largest gap", "median cost"], rows) + "</div>"


def status_counts(statuses):
    """``"8 ok, 1 diverged"``: how many of ``statuses`` have each value (sorted by value)."""
    names, counts = np.unique(np.asarray(statuses, dtype=str), return_counts=True)
    return ", ".join(f"{c} {s}" for s, c in zip(names, counts))


def finite_median(values):
    """The median of the finite ``values`` (None where none is)."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


# -- LaTeX ------------------------------------------------------------------------------------
_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
        "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def latex_escape(text):
    """``text`` with LaTeX's special characters (``\\ & % $ # _ { } ~ ^``) escaped."""
    return "".join(_TEX.get(c, c) for c in str(text))


def _tex_number(value, digits=6):
    """A number with ``digits`` significant digits: ``1.23457``, ``$1.23457\\times10^{-5}$``."""
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return "---"
    text = f"{value:.{digits}g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        return f"${mantissa}\\times10^{{{int(exponent)}}}$"
    return text


_TEX_COLUMNS = (("cost", "$J$"), ("segment_cost", "$J$ (segment)"), ("gap", "$J/J^{*}-1$"),
                ("residue_l2", r"$\int\|E\|^{2}\,dt$"), ("final_error", r"$\|x(t_f)\|$"),
                ("peak_input", r"$\max\|u\|$"), ("rate", "rate"))


def comparison_latex(summary, digits=6):
    """The law table of a comparison as a LaTeX ``tabular`` in booktabs style (``comparison.tex``).

    Parameters
    ----------
    summary : dict
        The ``comparison.json`` content (:meth:`Comparison.to_dict`).
    digits : int, default 6
        Significant digits of the numbers.

    Returns
    -------
    str
        ``\\begin{tabular}`` ... ``\\end{tabular}`` (needs ``\\usepackage{booktabs}``): a
        header row, the optimum's row, one row per law (name, status, then the numbers that
        any law has: ``J``, the segment's ``J`` of a sampled-data comparison, ``J/J*-1``, the
        residue, ``||x(tf)||``, ``max ||u||``, the rate); the optimum's ``J*`` under ``J`` (under
        the segment's ``J`` for a sampled-data comparison, whose optimum is on that segment);
        names and statuses escaped (:func:`latex_escape`), missing numbers as ``---``.

    Raises
    ------
    TypeError
        When ``summary`` is not a dict with ``laws``, or ``digits`` is not an integer.
    ValueError
        When ``digits`` is not in 1..17.
    """
    if not isinstance(summary, dict) or not isinstance(summary.get("laws"), dict):
        raise TypeError(f"summary: expected the comparison.json content (a dict with 'laws'), got "
                        f"{type(summary).__name__}")
    if not isinstance(digits, int) or isinstance(digits, bool):
        raise TypeError(f"digits: expected an integer, got {digits!r}")
    if not 1 <= digits <= 17:
        raise ValueError(f"digits: expected 1..17, got {digits}")
    laws = summary["laws"]
    cols = [(k, h) for k, h in _TEX_COLUMNS
            if any(isinstance(e.get(k), (int, float)) and not isinstance(e.get(k), bool) for e in laws.values())]
    opt = summary.get("optimal", {})
    opt_key = "segment_cost" if "segment_cost" in dict(cols) else "cost"  # J* of a sampled one: its segment's

    def row(cells):
        return " & ".join(cells) + r" \\"

    def status(entry):
        text = str(entry.get("status", ""))
        if entry.get("status_time") is not None:
            text += f" at t = {entry['status_time']:.{digits}g}"
        return latex_escape(text)

    lines = [f"% {latex_escape(summary.get('problem', ''))}: feedback laws against the optimum "
             "(ocp-chained comparison.tex; needs \\usepackage{booktabs})",
             r"\begin{tabular}{ll" + "r" * len(cols) + "}", r"\toprule",
             row(["law", "status"] + [h for _, h in cols]), r"\midrule",
             row(["optimum", latex_escape(opt.get("status", ""))]
                 + [_tex_number(opt.get("cost"), digits) if k == opt_key else
                    (_tex_number(0.0, digits) if k == "gap" else "---") for k, _ in cols]),
             r"\midrule"]
    for name, entry in laws.items():
        lines.append(row([latex_escape(name), status(entry)] + [_tex_number(entry.get(k), digits) for k, _ in cols]))
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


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
            Naming the file when it is missing, not JSON, or not a comparison, or when the
            folder's manifest (where it has one: a folder that ``compare`` or ``report``
            wrote) does not match its files.
        """
        path = Path(path)
        if path.is_dir():
            path = path / "comparison.json"
        if (path.parent / MANIFEST).is_file():  # never read damaged data
            try:
                check_manifest(path.parent)
            except ValueError as exc:
                raise ValueError(f"{path.parent}: a damaged result folder ({exc})") from None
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
            try:
                with np.load(npz, allow_pickle=False) as f:
                    arrays = {k: f[k] for k in f.files}
            except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
                raise ValueError(f"{npz}: not a readable comparison.npz ({type(exc).__name__})") from None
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

    def to_frame(self):
        """The law table as a pandas DataFrame, one row per law: :func:`comparison_frame`
        of the saved ``comparison.json`` (the same frame as the live comparison's)."""
        return comparison_frame(self._data)

    def plot(self, key="errors"):
        """One figure of the report, drawn from the saved arrays (``comparison.npz``: the
        trajectories and the ``plot.*`` data the figures read), nothing recomputed: the same
        figure as the live comparison's :meth:`Comparison.plot <ocp_chained.compare.Comparison.plot>`.

        Parameters
        ----------
        key : str
            A report figure: ``"errors"``, ``"controls"``, ``"residue"``, ``"cost"``,
            ``"riccati"``, and where they apply ``"path"``, ``"observer"``, ``"ppr_motion"``,
            ``"ppr_mechanical"``, ``"ppr_chained"``, ``"ucc"`` (saved by a report only).

        Returns
        -------
        matplotlib.figure.Figure
            No pyplot state.

        Raises
        ------
        ValueError
            ``"key: ..."`` for a key that is not a figure of this comparison (listing those
            that are); when ``comparison.npz`` is absent or holds no figure data (a
            sampled-data comparison, or one written before the figures' data was saved).
        """
        from .report.figure_data import FigureData
        from .report.figures import figure_specs
        if self._data.get("kind") == "sampled":
            raise ValueError("key: a sampled-data comparison's figures are on its report page only "
                             "(ocp-chained report)")
        if not self.arrays:
            raise ValueError(f"key: no figure without comparison.npz beside {str(self.path)!r}")
        specs = {spec[0]: spec[4] for spec in figure_specs(FigureData(list(self._data["laws"]), self.arrays))}
        if key not in specs:
            raise ValueError(f"key: {key!r} is not a figure of this comparison; expected one of {list(specs)}")
        return specs[key](lambda fig: fig)

    def __repr__(self):
        return f"<SavedComparison {self.problem!r}: {len(self._data['laws'])} laws, from {str(self.path)!r}>"
