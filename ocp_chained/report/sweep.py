"""The sweep page: one self-contained HTML file of a sweep folder, with its figures as PNGs.

``sweep_report(sweep_dir, out_dir)`` reads only the sweep's files (``sweep.json`` and
``sweep.npz`` when the sweep is complete, else the chunks finished so far, in
``.sweep-parts``, or the rows of a ``sweep.csv``; the format is the sweep engine's, see
:mod:`ocp_chained.sweep`) and writes ``sweep.html``
(figures embedded as PNG data, inline CSS, no scripts, no external resources) and every
figure as a PNG, as one unit (:class:`~ocp_chained.io.ResultFolder`), by default into the
sub-folder ``report`` of the sweep folder. The page is a function of the sweep files only
(no timestamp of its own): the same files give the same page and byte-identical PNGs.

What is shown depends on the swept keys: one key, the gap (the cost, without the
optimum) of every law against the key and J* against the key; two keys on a product grid,
a heat map per law with the points of every other status marked and the region within 5 %
of the optimum outlined; two keys on scattered points (zip or random), a scatter per law;
three keys or more, per law the points projected onto each pair of keys, the worst value
over the other keys on top (at most ``MAX_PAIRS`` pairs). Always: the histogram of
the gap per law, and the worst points of each law with the ``ocp-chained compare`` command
that reproduces each.
"""
from __future__ import annotations

import csv
import functools
import html
import json
import math
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..arguments import as_choice
from ..io import ResultFolder, check_manifest
from ..references import cited, format_reference
from ..sweep.spec import lookup
from ..sweep.store import PARTS, damaged_part, part_files
from .figures import FIGURE_FORMATS, Figure
from .figures import figure_format as figure_format_of
from .html import CSS, _fmt, _table, figures_section
from .output import write_figures
from .sweep_figures import (MAX_DRAWN, MAX_PAIRS, WITHIN, heat_map_figure, histogram_figure, line_figure,
                            optimum_figure, pairs_figure, scatter_figure)

__all__ = ["SweepData", "read_sweep", "reproduce_command", "sweep_figure_specs", "sweep_report"]

LAW_FIELDS = ("status", "status_time", "cost", "gap", "final_error", "peak_input")
"""The per-law columns the page reads (``NAME.FIELD``); ``status`` is a text column."""
WORST = 10
"""Rows per law in the table of the worst points (largest values)."""
NOT_OK_LISTED = 20
"""Points per law listed in the table for statuses other than ``ok``."""
PAGE_BYTES = 16 << 20
"""A generous size of the page and its PNGs (checked free before writing)."""
_COMPONENT = re.compile(r"(.+)\[(\d+)\]")
PAGE_CSS = CSS + (".reproduce{list-style:none;padding-left:0;font-size:.88em}"
                  ".reproduce code{display:inline-block;max-width:calc(100% - 6em);vertical-align:bottom;"
                  "white-space:nowrap;overflow-x:auto}\n")
"""The report's style, with the commands under each table of worst points one per line."""


@dataclass(frozen=True)
class Statuses:
    """A text column as codes into ``labels`` (one small integer per point)."""

    labels: tuple
    codes: np.ndarray

    def counts(self):
        """``{label: number of points}``, labels sorted."""
        numbers = np.bincount(self.codes, minlength=len(self.labels))
        return {label: int(k) for label, k in sorted(zip(self.labels, numbers)) if k}

    def mask(self, label):
        """Points whose status is ``label``."""
        return self.codes == (self.labels.index(label) if label in self.labels else -1)

    def __getitem__(self, i):
        return self.labels[self.codes[i]]


@dataclass(frozen=True)
class LawColumns:
    """One law's columns: its ``status`` and the numeric :data:`LAW_FIELDS` (NaN: no value)."""

    status: Statuses
    numbers: dict


@dataclass
class Axis:
    """One ``over`` entry of the sweep: its key, spec, values and ``sweep.csv`` columns."""

    key: str
    spec: str
    values: list
    columns: list
    index: int
    centres: np.ndarray = field(init=False)
    scalar: bool = field(init=False)
    log: bool = field(init=False)

    def __post_init__(self):
        self.scalar = len(self.columns) == 1 and all(_is_number(v) for v in self.values)
        self.centres = (np.asarray(self.values, dtype=float) if self.scalar
                        else np.arange(len(self.values), dtype=float))
        self.log = self.scalar and str(self.spec).startswith("logspace") and bool(np.all(self.centres > 0))

    @property
    def label(self):
        """The key, or ``KEY (value number)`` for a key whose values are vectors."""
        return self.key if self.scalar else f"{self.key} (value number)"

    def coordinate(self, data):
        """The coordinate of each point along this axis."""
        if self.scalar:
            return data.values[self.columns[0]]
        if data.is_grid:
            return self.centres[np.unravel_index(data.point, data.shape)[self.index]]
        return self.centres[np.minimum(data.point, len(self.values) - 1)]


@dataclass
class SweepData:
    """The rows of a sweep that the page shows, one array entry per point, in point order.

    Attributes
    ----------
    info : dict
        ``sweep.json``.
    axes : list of Axis
        The swept keys.
    point : ndarray of int
        The point index of each row.
    values : dict
        Swept column name -> its value at each point.
    opt_status : Statuses or None
    opt_cost : ndarray or None
        The optimum's status and J* (``None`` for a law-only sweep).
    laws : dict
        Law name -> :class:`LawColumns`, in the order of ``info["laws"]``.
    errors : Statuses
        The ``error`` column: why a part of the point could not be computed ("" when all ran).
    """

    info: dict
    axes: list
    point: np.ndarray
    values: dict
    opt_status: Statuses | None
    opt_cost: np.ndarray | None
    laws: dict
    errors: Statuses

    @property
    def n(self):
        """The number of points with a row."""
        return self.point.size

    @property
    def optimum(self):
        """Whether the optimum was solved (the measure is the gap, else the cost)."""
        return self.opt_cost is not None

    @property
    def shape(self):
        return tuple(len(a.values) for a in self.axes)

    @property
    def is_grid(self):
        """A product grid whose every point is a row of the full grid."""
        return (self.info.get("combine", "product") == "product"
                and math.prod(self.shape) == int(self.info["n_points"]))

    @property
    def measure_label(self):
        return "gap J/J* − 1" if self.optimum else "cost J"

    @property
    def measure_title(self):
        return "Gap to the optimum" if self.optimum else "Cost (law-only sweep, no optimum)"

    @functools.cached_property
    def named(self):
        """The named problem (:func:`named_problem`), loaded once."""
        return named_problem(self.info)

    @functools.cached_property
    def base_sets(self):
        """The sweep's own overrides of the named problem (:func:`base_sets`)."""
        return base_sets(self.info, self.named)

    def measure(self, law):
        """The gap (or, without the optimum, the cost) of ``law`` where its status is ``ok``."""
        cols = self.laws[law]
        values = cols.numbers["gap" if self.optimum else "cost"]
        return np.where(cols.status.mask("ok"), values, np.nan)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _wanted(info):
    """The numeric and text columns the page reads."""
    numbers, texts = [], ["error"]
    if info.get("optimum"):
        numbers.append("optimal.cost")
        texts.append("optimal.status")
    for law in info["laws"]:
        texts.append(f"{law}.status")
        numbers += [f"{law}.{f}" for f in LAW_FIELDS if f != "status"]
    return numbers, texts


def _axis_columns(entry, header):
    key = entry["key"]
    if key in header:
        return [key]
    columns = [h for h in header if h.startswith(key + "[")]
    if not columns:
        raise ValueError(f"sweep.csv has no column for the swept key {key!r}")
    return columns


def _header(path):
    """The column names of ``sweep.npz`` or ``sweep.csv``."""
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            return list(z.files)
    with open(path, newline="", encoding="utf-8") as fh:
        return next(csv.reader(fh), [])


def _read_npz(paths, numbers, texts):
    """The columns of ``sweep.npz``, or of the chunk files of an unfinished sweep, joined."""
    points, cols, raw = [], {name: [] for name in numbers}, {name: [] for name in texts}
    for path in paths:
        with np.load(path, allow_pickle=False) as z:
            point = np.asarray(z["point"], dtype=int)
            get = lambda name, fill: z[name] if name in z.files else np.full(point.size, fill)  # noqa: E731
            points.append(point)
            for name in numbers:
                cols[name].append(np.asarray(get(name, np.nan), dtype=float))
            for name in texts:
                raw[name].append(np.asarray(get(name, ""), dtype=str))
    text = {}
    for name, parts in raw.items():
        labels, codes = np.unique(np.concatenate(parts), return_inverse=True)
        text[name] = Statuses(tuple(str(s) for s in labels), codes.astype(np.int32))
    return np.concatenate(points), {k: np.concatenate(v) for k, v in cols.items()}, text


def _read_csv(path, numbers, texts, n_max):
    """Stream the rows of ``sweep.csv`` into preallocated arrays (at most ``n_max`` rows)."""
    point = np.zeros(n_max, dtype=int)
    cols = {name: np.full(n_max, np.nan) for name in numbers}
    codes = {name: np.zeros(n_max, dtype=np.int32) for name in texts}
    labels = {name: {} for name in texts}
    count = 0
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        where = {name: k for k, name in enumerate(header)}
        for row in reader:
            if len(row) != len(header) or count == n_max:  # a torn last line (a CSV cut while written)
                continue
            point[count] = int(row[where["point"]])
            for name, arr in cols.items():
                cell = row[where[name]] if name in where else ""
                arr[count] = float(cell) if cell else np.nan
            for name, arr in codes.items():
                cell = row[where[name]] if name in where else ""
                arr[count] = labels[name].setdefault(cell, len(labels[name]))
            count += 1
    text = {name: Statuses(tuple(labels[name]), codes[name][:count]) for name in texts}
    return point[:count], {k: v[:count] for k, v in cols.items()}, text


def read_sweep(sweep_dir):
    """Read a sweep folder's rows (only the columns the page shows, in one pass), in point order.

    Parameters
    ----------
    sweep_dir : path-like
        A folder holding ``sweep.json`` and ``sweep.npz`` or ``sweep.csv``.

    Returns
    -------
    SweepData

    Raises
    ------
    ValueError
        When the folder is not a sweep folder or holds no rows yet.
    """
    sweep_dir = Path(sweep_dir)
    try:
        info = json.loads((sweep_dir / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{str(sweep_dir)!r} is not a sweep folder (sweep.json: {exc})") from None
    if not isinstance(info, dict) or info.get("kind") != "ocp-chained sweep" or not isinstance(info.get("over"), list):
        raise ValueError(f"{str(sweep_dir)!r} is not a sweep folder (sweep.json is not a sweep's)")
    path = sweep_dir / "sweep.npz"
    parts = [path]
    if info.get("complete"):  # never a page of damaged data: the files must match the manifest
        try:
            check_manifest(sweep_dir)
        except ValueError as exc:
            raise ValueError(f"{str(sweep_dir)!r} holds a damaged sweep: {exc}") from None
    if not (info.get("complete") and path.is_file()):  # rows so far: the finished chunks (or a CSV)
        parts = part_files(sweep_dir / PARTS)
        for part in parts:
            why = damaged_part(part, ["point"])
            if why is not None:
                raise ValueError(f"{str(part)!r} is damaged ({why}): run the sweep again with --resume, "
                                 "which computes that chunk again, then write its page")
        path = parts[0] if parts else sweep_dir / "sweep.csv"
        if not path.is_file():
            raise ValueError(f"{str(sweep_dir)!r} holds no table yet: the sweep is not finished "
                             f"({info.get('points_done', 0)} of {info.get('n_points', '?')} points); finish it "
                             "with 'ocp-chained sweep ... --resume', then write its page")
    header = _header(path)
    axes = [Axis(e["key"], e.get("spec", ""), list(e["values"]), _axis_columns(e, header), k)
            for k, e in enumerate(info["over"])]
    swept = [c for a in axes for c in a.columns]
    numbers, texts = _wanted(info)
    if path.suffix == ".npz":
        point, cols, text = _read_npz(parts, numbers + swept, texts)
    else:
        point, cols, text = _read_csv(path, numbers + swept, texts, int(info["n_points"]))
    if point.size == 0:
        raise ValueError(f"{str(sweep_dir)!r} holds no rows yet ({path.name} is empty)")
    order = np.argsort(point, kind="stable")
    take = lambda s: Statuses(s.labels, s.codes[order])  # noqa: E731
    laws = {law: LawColumns(take(text[f"{law}.status"]),
                            {f: cols[f"{law}.{f}"][order] for f in LAW_FIELDS if f != "status"})
            for law in info["laws"]}
    optimum = bool(info.get("optimum"))
    return SweepData(info, axes, point[order], {c: cols[c][order] for c in swept},
                     take(text["optimal.status"]) if optimum else None,
                     cols["optimal.cost"][order] if optimum else None, laws, take(text["error"]))


# -- reproducing a point -----------------------------------------------------------------------
def _differences(base, data, prefix=""):
    """``(dotted key, value)`` of every leaf of ``data`` that ``base`` does not have equal."""
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            yield from _differences(base[key], value, f"{prefix}{key}.")
        elif base.get(key) != value:
            yield f"{prefix}{key}", value


def problem_argument(info):
    """What a command names the sweep's problem by: its file, or its built-in name."""
    return str(info.get("problem_file") or info["problem"])


def named_problem(info):
    """The problem of ``sweep.json``'s name loaded afresh (its file, not the sweep's results):
    ``(resolved data, data as given)``, or ``None`` when no such problem loads."""
    from ..problem import load_problem  # the named problem file only: no solve

    try:
        problem = load_problem(problem_argument(info))
    except (ValueError, OSError):
        return None
    return json.loads(problem.to_json()), problem.source_data


def base_sets(info, named):
    """The ``--set`` values that turn the named problem into the sweep's problem.

    ``sweep.json`` holds the sweep's problem resolved (``problem_data``), with the overrides
    it was run with applied; they are the leaves where it differs from the ``named`` problem
    (:func:`named_problem`; ``{}`` without it).
    """
    if named is None:
        return {}
    data = {k: v for k, v in info["problem_data"].items() if k not in ("name", "description")}
    return dict(_differences(named[0], data))


def point_sets(data, i):
    """The ``--set`` values that make row ``i``'s problem from the named problem.

    The sweep's own overrides (:func:`base_sets`) come first; then every swept key at the
    row's value. A vector component (``boundary.x0[2]``) becomes a whole-vector value (the
    vector of the sweep's problem with the row's components), since ``--set`` takes whole
    keys; an integer-valued key keeps integer values.
    """
    sets = dict(data.base_sets)
    vectors = {}
    for axis in data.axes:
        row = [float(data.values[c][i]) for c in axis.columns]
        match = _COMPONENT.fullmatch(axis.key)
        if match:
            name, k = match.group(1), int(match.group(2))
            if name not in vectors:
                vectors[name] = list(_base_vector(data, name))
            vectors[name][k] = row[0]
        elif axis.scalar:
            sets[axis.key] = int(row[0]) if all(isinstance(v, int) for v in axis.values) else row[0]
        else:
            sets[axis.key] = row
    sets.update(vectors)
    return sets


def _base_vector(data, name):
    """The vector a swept component belongs to: the sweep's problem's, else the named file's
    as given (``model_x0`` is resolved into ``x0`` in ``problem_data``)."""
    vector = lookup(data.info["problem_data"], name)
    if vector is None and data.named is not None:
        vector = lookup(data.named[1], name)
    if not isinstance(vector, list):
        raise ValueError(f"no vector {name!r} in the sweep's problem to give the whole vector to --set")
    return vector


def reproduce_command(data, i, law):
    """The ``ocp-chained compare`` command line that reproduces row ``i`` for ``law``."""
    args = ["ocp-chained", "compare", problem_argument(data.info)]
    for key, value in point_sets(data, i).items():
        args += ["--set", f"{key}={json.dumps(value, separators=(',', ':'))}"]
    args += ["--laws", law]
    if data.info.get("solver", "default") != "default":
        args += ["--solver", str(data.info["solver"])]
    if not data.info.get("checks"):
        args.append("--no-checks")
    return shlex.join(args)


# -- the page ----------------------------------------------------------------------------------
def _law_titles(names):
    from ..laws import law_names  # the registry's one-line summaries (they cite their papers)

    known = law_names()
    return {name: known.get(name, "") for name in names}


def _spec_rows(data):
    rows = []
    for a in data.axes:
        c = np.concatenate([data.values[col] for col in a.columns])
        rows.append([f"<code>{html.escape(a.key)}</code>", f"<code>{html.escape(str(a.spec))}</code>",
                     str(len(a.values)), _fmt(np.nanmin(c)), _fmt(np.nanmax(c))])
    return rows


def header_section(data, titles):
    info = data.info
    problem = info.get("problem_data") or {}
    done = f"{info['points_done'] if info.get('complete') else data.n} of {info['n_points']}"
    rows = [("problem", f"{html.escape(str(info['problem']))}"
             + (f" — {html.escape(problem['description'])}" if problem.get("description") else "")),
            ("grid", html.escape(("product of the swept keys" if info.get("combine", "product") == "product"
                                  else "the swept keys zipped") + f", {info['n_points']} points")),
            ("points done", done + (" (complete)" if info.get("complete") else
                                    ' <span class="bad">(incomplete: the page shows the rows written so far)</span>')),
            ("laws", ", ".join(f"<b>{html.escape(n)}</b>" + (f" ({html.escape(t)})" if t else "")
                               for n, t in titles.items())),
            ("optimum", ("solved at every point (solver preset "
                         f"{html.escape(str(info.get('solver', 'default')))}, checks "
                         f"{'on' if info.get('checks') else 'off'})") if data.optimum
             else "not solved (law-only sweep): the page shows costs, not gaps"),
            ("executor", html.escape(f"{info.get('executor', '?')}, {info.get('workers', '?')} workers")),
            ("started, elapsed", html.escape(f"{info.get('started', '?')}, {_fmt(info.get('elapsed_s'), 4)} s")),
            ("run", html.escape(str(info.get("run_id", "")))),
            ("versions", html.escape(", ".join(f"{k} {v}" for k, v in (info.get("versions") or {}).items())))]
    if data.optimum:
        counts = data.opt_status.counts()
        rows.insert(5, ("optimum status", html.escape(", ".join(f"{k or 'none'}: {v}" for k, v in counts.items()))))
        finite = data.opt_cost[np.isfinite(data.opt_cost)]
        if finite.size:
            rows.insert(6, ("J* (min, median, max)", ", ".join(_fmt(v) for v in
                                                             (finite.min(), np.median(finite), finite.max()))))
    return ('<section id="summary" class="summary"><h2>The sweep</h2>'
            + _table(["item", "value"], rows, left=2)
            + "<p>Swept keys (the values of a point are these keys' values, everything else is the problem's):</p>"
            + _table(["key", "spec", "values", "min", "max"], _spec_rows(data), left=2) + "</section>")


def laws_section(data):
    statuses = sorted({s for c in data.laws.values() for s in c.status.labels} - {"ok"})
    rows = []
    for law in data.laws:
        y = data.measure(law)
        finite = y[np.isfinite(y)]
        counts = data.laws[law].status.counts()
        stats = ([_fmt(np.median(finite)), _fmt(np.quantile(finite, 0.9)), _fmt(finite.max())]
                 if finite.size else ["—"] * 3)
        near = ([f"{100 * np.mean(finite <= WITHIN):.1f} %" if finite.size else "—"] if data.optimum else [])
        rows.append([f"<b>{html.escape(law)}</b>", str(counts.get("ok", 0)),
                     *(str(counts.get(s, 0)) for s in statuses), *stats, *near])
    what = "gap" if data.optimum else "cost"
    header = ["law", "ok", *(s or "no status" for s in statuses), f"median {what}", f"90 % {what}",
              f"max {what}"] + (["ok points within 5 %"] if data.optimum else [])
    text = ("The gap is J/J* − 1 of each point against that point's own optimum; statistics over the "
            "points with status ok." if data.optimum else
            "Law-only sweep: no optimum was solved, so the columns are costs J, not gaps; statistics "
            "over the points with status ok.")
    return (f'<section id="laws"><h2>Laws over the sweep</h2><p>{text}</p>'
            + _table(header, rows, left=1) + "</section>")


def _worst_rows(data, law):
    """The ``WORST`` points of largest value, then up to ``NOT_OK_LISTED`` other statuses."""
    y = data.measure(law)
    finite = np.flatnonzero(np.isfinite(y))
    top = finite[np.argsort(-y[finite], kind="stable")[:WORST]]
    status = data.laws[law].status
    bad = np.flatnonzero(~status.mask("ok"))
    return top, bad[:NOT_OK_LISTED], bad.size - min(bad.size, NOT_OK_LISTED)


def _command(data, i, law):
    try:
        return f"<code>{html.escape(reproduce_command(data, i, law))}</code>"
    except ValueError as exc:
        return f"not reproducible by one command: {html.escape(str(exc))}"


def _number(value):
    return _fmt(value) if np.isfinite(value) else "—"


def worst_section(data):
    keys = [c for a in data.axes for c in a.columns]
    parts = []
    for law in data.laws:
        top, bad, more = _worst_rows(data, law)
        cols = data.laws[law]
        rows, commands = [], []
        for i in [*top, *bad]:
            st = cols.status[i] or "no status"
            if st == "error" and data.errors[i]:
                st += f" ({data.errors[i]})"
            when = cols.numbers["status_time"][i]
            gap = cols.numbers["gap"][i]
            commands.append(f"<li>point {int(data.point[i])}: {_command(data, i, law)}</li>")
            rows.append([str(int(data.point[i])), *(_fmt(data.values[c][i]) for c in keys),
                         html.escape(st) + (f" at t = {_fmt(when)}" if np.isfinite(when) else ""),
                         *([_number(data.opt_cost[i]), f"{100 * gap:+.3f} %" if np.isfinite(gap) else "—"]
                           if data.optimum else []),
                         *(_number(cols.numbers[f][i]) for f in ("cost", "final_error", "peak_input"))])
        header = ["point", *keys, "status", *(["J*", "gap"] if data.optimum else []), "cost J", "‖x(tf)‖",
                  "peak |u|"]
        tail = f"<p>… and {more} more points whose status is not ok.</p>" if more else ""
        parts.append(f'<h3 id="worst-{html.escape(law)}">{html.escape(law)}</h3>'
                     + (_table(header, rows, left=0) + '<ul class="reproduce">' + "".join(commands) + "</ul>"
                        if rows else "<p>No points.</p>") + tail)
    what = "gap" if data.optimum else "cost"
    return ('<section id="worst"><h2>Worst points</h2>'
            f"<p>For each law: the {WORST} points of largest {what} (status ok), then up to "
            f"{NOT_OK_LISTED} points with any other status; under the table, the single "
            "<code>ocp-chained compare</code> command that reproduces each (a swept vector component "
            "is given as the whole vector).</p>" + "".join(parts) + "</section>")


def notes_section(data, body):
    simulation = data.info.get("problem_data", {}).get("simulation", {})
    sampled = simulation.get("integrator") == "fixed"
    items = [
        ("Sampled-data problem (the laws run at the sample time h with a zero-order hold): the gap "
         "is J/J* − 1 on the segment [t0, " + f"{simulation.get('optimum_until', '?')}" + "] of the "
         "optimum, the law's cost J there (its column segment_cost; cost is over the whole "
         "horizon), as <code>ocp-chained compare</code> measures it on such a problem. A gap at a "
         "point whose optimum is not certified is measured against an uncertified J*."
         if sampled else
         "Gap: J/J* − 1, the law's cost J over the same horizon, from the same initial state and "
         "with the same cost as the optimum J* of that point. A gap at a point whose optimum is not "
         "certified (optimum status other than optimal) is measured against an uncertified J*.")
        if data.optimum else
        "Law-only sweep: no optimum was solved, so the figures and tables show the cost J of each "
        "law instead of its gap to the optimum.",
        "Law statuses: ok (simulated over the whole horizon); diverged (the state or input became "
        "non-finite or exceeded the divergence limit, at the time shown); singular (the law reached "
        "its singular surface and stopped); failed (the simulation stopped, at the time shown); not "
        "applicable (the law's output is not finite on the point's problem, which is then not "
        "simulated); error (the point could not be computed; the table gives why). Only ok points "
        "carry a value in the figures; the others are marked by status.",
        f"Figures draw at most {MAX_DRAWN} points (or heat-map cells), evenly spaced over the grid; "
        "the histograms and tables use every point.",
    ]
    text = "".join(f"<li>{t}</li>" for t in items)
    refs = cited(body)
    if refs:
        text += ('</ul><h3>References</h3><ul class="references">'
                 + "".join(f"<li>{html.escape(format_reference(r))}</li>" for r in refs))
    return f'<section id="notes"><h2>Notes</h2><ul>{text}</ul></section>'


# -- figures and files -------------------------------------------------------------------------
def sweep_figures(data):
    """The figures of the page, in order (see the module docstring), rendered."""
    return [Figure(key, title, caption, source, draw(None)) for key, title, caption, source, draw
            in sweep_figure_specs(data)]


def sweep_figure_specs(data):
    """The figures of the page, undrawn: ``(key, title, caption, source, draw)`` in page order,
    where ``draw(render)`` makes the matplotlib figure and returns ``render(figure)`` (``None``:
    its PNG; :meth:`Sweep.plot <ocp_chained.sweep.Sweep.plot>` returns the figure itself)."""
    measure, what = data.measure, ("gap" if data.optimum else "cost")
    figs = []
    if len(data.axes) == 1:
        key = data.axes[0].label
        figs.append(("sweep_line", f"{data.measure_title} against {key}",
                     f"The {what} of each law at each value of {key} (points with status ok); "
                     "points with another status are marked at the bottom by status."
                     + (" Dashed: gap = 5 %." if data.optimum else ""), "",
                     lambda r: line_figure(data, measure, r)))
        if data.optimum:
            figs.append(("sweep_optimum", f"Optimal cost J* against {key}",
                         "J* of each point; circled: points whose optimum is not certified.", "",
                         lambda r: optimum_figure(data, r)))
    elif len(data.axes) == 2:
        grid = data.is_grid
        a, b = data.axes[0].label, data.axes[1].label
        for law in data.laws:
            if grid:
                caption = (f"Heat map of the {what} of {law} over ({a}, {b}); hatched cells have no value, "
                     "markers give their status."
                     + (" The white contour gap = 5 % outlines where the law is within 5 % of the "
                              "optimum." if data.optimum else ""))
                draw = functools.partial(heat_map_figure, data, law, measure)
            else:
                caption = (f"The {what} of {law} at each point of the scattered grid over ({a}, {b}); "
                     "points with another status than ok are marked by status."
                     + (" Ringed: gap ≤ 5 %." if data.optimum else ""))
                draw = functools.partial(scatter_figure, data, law, measure)
            figs.append((f"sweep_map_{_file_stem(law)}", f"{law}: {data.measure_title.lower()} over "
                         f"({a}, {b})", caption, "", draw))
    else:
        shown = min(math.comb(len(data.axes), 2), MAX_PAIRS)
        for law in data.laws:
            figs.append((f"sweep_pairs_{_file_stem(law)}", f"{law}: {data.measure_title.lower()} "
                         f"over pairs of the {len(data.axes)} keys",
                         f"Every point projected onto each pair of swept keys ({shown} pair"
                         f"{'s' if shown > 1 else ''}"
                         + (f", the first {MAX_PAIRS} of {math.comb(len(data.axes), 2)}"
                                  if shown < math.comb(len(data.axes), 2) else "")
                         + f"), coloured by the {what} of {law}; the largest value is drawn on top, "
                         "so each spot shows the worst over the other keys. Points with another "
                         "status than ok are marked by status.", "",
                         functools.partial(pairs_figure, data, law, measure)))
    figs.append(("sweep_histogram", f"Distribution of the {what}",
                 f"Histogram of the {what} of each law over its ok points (log bins when all are "
                 "positive)" + ("; dashed: gap = 5 %." if data.optimum else "."), "",
                 lambda r: histogram_figure(data, measure, r)))
    return figs


def _file_stem(name):
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name)


def render(data, figures):
    """The sweep page as a string."""
    title = f"Sweep — {data.info['problem']}"
    titles = _law_titles(list(data.laws))
    body = (header_section(data, titles) + "\n" + laws_section(data) + "\n" + figures_section(figures)
            + "\n" + worst_section(data))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{html.escape(title)}</title>"
            f"<style>{PAGE_CSS}</style></head><body>\n<h1>{html.escape(title)}</h1>\n"
            + body + "\n" + notes_section(data, body) + "\n</body></html>\n")


def sweep_report(sweep_dir, out_dir=None, progress=None, figure_format="png"):
    """Write the page of a sweep folder.

    Parameters
    ----------
    sweep_dir : path-like
        A sweep folder (``sweep.json`` with ``sweep.npz`` or ``sweep.csv``); only its files
        are read. An unfinished sweep gives the page of the rows written so far.
    out_dir : path-like or ResultFolder, optional
        Where ``sweep.html`` and its PNGs go (default: ``sweep_dir/report``). It must not be
        the sweep folder itself: a result folder holds one run's files only.
    progress : callable, optional
        Called with a one-line message per stage.
    figure_format : {"png", "svg", "pdf"}, default "png"
        The format of the figure files, as for :func:`ocp_chained.report.report` (``"svg"``:
        embedded in the page; ``"pdf"``: beside it, the page embedding the PNGs).

    Returns
    -------
    pathlib.Path
        The path of ``sweep.html``.

    Raises
    ------
    ValueError
        When ``sweep_dir`` is not a sweep folder, holds no rows, or ``out_dir`` is it.
    """
    as_choice(figure_format, "figure_format", FIGURE_FORMATS)
    say = progress or (lambda msg: None)
    sweep_dir = Path(sweep_dir)
    out_dir = sweep_dir / "report" if out_dir is None else out_dir
    if not isinstance(out_dir, ResultFolder) and Path(out_dir).resolve() == sweep_dir.resolve():
        raise ValueError(f"--out: {str(out_dir)!r} is the sweep folder; the page goes into its own "
                         "folder (default: the sweep folder's 'report')")
    say("reading the sweep")
    data = read_sweep(sweep_dir)
    say(f"figures of {data.n} points")
    with figure_format_of(figure_format):
        figures = sweep_figures(data)
    say("writing files")
    page = render(data, figures)
    with ResultFolder.use(out_dir, PAGE_BYTES) as folder:
        write_figures(folder, figures, figure_format)
        return folder.write_text("sweep.html", page)
