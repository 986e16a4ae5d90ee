"""Two runs side by side: the numbers of ``ocp-chained diff RUN_A RUN_B``.

:func:`diff_runs` reads two comparison folders (``comparison.json``, with ``comparison.npz``
beside it for the figures) or two sweep folders (``sweep.json``, ``sweep.npz``), nothing
recomputed, and pairs their laws: per law the status, cost and gap of each run and the
deltas ``B - A``. For sweeps a law's cost and gap are the medians over its points with a
finite value, and its status the counts of each status. The page with both runs' figures
overlaid is :func:`ocp_chained.report.diff.diff_report`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .io import check_manifest
from .notebook import SavedComparison, finite_median, status_counts

__all__ = ["LawDelta", "RunDiff", "diff_runs", "read_run"]


def _delta(a, b):
    return None if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) else b - a


@dataclass(frozen=True)
class LawDelta:
    """One law (or the optimum) in both runs.

    Attributes
    ----------
    name : str
        The law's name (``"optimum"`` for the optimum's row).
    status_a, status_b : str or None
        Its status in each run (``None`` where the run does not have it); for a sweep the
        counts, e.g. ``"8 ok, 1 diverged"``.
    cost_a, cost_b, gap_a, gap_b : float or None
        Its cost ``J`` and gap ``J/J* - 1`` in each run (for a sweep the medians).
    """

    name: str
    status_a: str | None
    status_b: str | None
    cost_a: float | None
    cost_b: float | None
    gap_a: float | None
    gap_b: float | None

    @property
    def cost_delta(self):
        """``cost_b - cost_a`` (``None`` unless both are numbers)."""
        return _delta(self.cost_a, self.cost_b)

    @property
    def gap_delta(self):
        """``gap_b - gap_a`` (``None`` unless both are numbers)."""
        return _delta(self.gap_a, self.gap_b)

    @property
    def status_changed(self):
        return self.status_a != self.status_b

    def as_dict(self):
        return {"name": self.name, "status_a": self.status_a, "status_b": self.status_b,
                "cost_a": self.cost_a, "cost_b": self.cost_b, "cost_delta": self.cost_delta,
                "gap_a": self.gap_a, "gap_b": self.gap_b, "gap_delta": self.gap_delta}


@dataclass(frozen=True)
class RunDiff:
    """Two runs of the same kind, side by side.

    Attributes
    ----------
    kind : {"comparison", "sweep"}
    paths : tuple of Path
        The two folders, A then B.
    problems : tuple of str
        Their problems' names.
    runs : tuple
        The runs as read: two :class:`~ocp_chained.notebook.SavedComparison` or two
        :class:`~ocp_chained.sweep.Sweep`.
    optimum : LawDelta
        The optimum's row (status, ``J*``; for sweeps the median ``J*``; gaps ``None``).
    laws : tuple of LawDelta
        Every law of either run: A's order, then B's others.
    """

    kind: str
    paths: tuple
    problems: tuple
    runs: tuple
    optimum: LawDelta
    laws: tuple

    def law(self, name):
        """The :class:`LawDelta` of ``name``.

        Raises
        ------
        ValueError
            ``"name: ..."`` when neither run has that law.
        """
        for row in self.laws:
            if row.name == name:
                return row
        raise ValueError(f"name: {name!r} is in neither run; they have {[r.name for r in self.laws]}")

    def lines(self):
        """The terminal table: one line per law with both runs' numbers and the deltas."""
        a, b = self.paths
        head = [f"diff of two {self.kind}s: A = {a} ({self.problems[0]}), B = {b} ({self.problems[1]})"]
        rows = [self.optimum, *self.laws]
        width = max(len(r.name) for r in rows + [LawDelta("law", *(None,) * 6)])
        head.append(f"  {'law':{width}s}  {'cost A':>12s}  {'cost B':>12s}  {'ΔJ (B-A)':>12s}  {'gap A':>10s}  "
                    f"{'gap B':>10s}  {'Δgap (B-A)':>11s}  status A -> B")
        for r in rows:
            status = (f"{r.status_a}" if not r.status_changed else f"{r.status_a} -> {r.status_b}") \
                if r.status_a is not None or r.status_b is not None else "-"
            head.append(f"  {r.name:{width}s}  {_num(r.cost_a):>12s}  {_num(r.cost_b):>12s}  "
                        f"{_num(r.cost_delta, signed=True):>12s}  {_num(r.gap_a):>10s}  {_num(r.gap_b):>10s}  "
                        f"{_num(r.gap_delta, signed=True):>11s}  {status}")
        return head

    def to_dict(self):
        """The diff as plain data (``diff.json``)."""
        return {"kind": self.kind, "paths": [str(p) for p in self.paths], "problems": list(self.problems),
                "optimum": self.optimum.as_dict(), "laws": [r.as_dict() for r in self.laws]}


def _num(value, signed=False):
    if value is None:
        return "-"
    return f"{value:+.6g}" if signed else f"{value:.6g}"


def read_run(path, which="RUN"):
    """``("comparison", SavedComparison)`` or ``("sweep", Sweep)`` of the folder ``path``.

    Parameters
    ----------
    path : path-like
        A comparison folder (``comparison.json``) or a sweep folder (``sweep.json``); a
        ``comparison.json`` file itself also works.
    which : str
        The argument's name in messages (``"RUN_A"``, ``"RUN_B"``).

    Raises
    ------
    TypeError
        When ``path`` is not a path.
    ValueError
        ``"WHICH: ..."`` when it is neither kind of folder, or a sweep that has not finished.
    """
    if not isinstance(path, (str, Path)):
        raise TypeError(f"{which}: expected a folder path, got {type(path).__name__}")
    path = Path(path)
    if path.is_file() and path.name == "comparison.json":
        path = path.parent
    if (path / "comparison.json").is_file():
        try:
            return "comparison", SavedComparison.read(path)
        except ValueError as exc:
            raise ValueError(f"{which}: {exc}") from None
    if (path / "sweep.json").is_file():
        from .sweep import Sweep
        try:
            run = Sweep.read(path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{which}: {path / 'sweep.json'} cannot be read ({exc})") from None
        if not run.meta.get("complete") or not (path / "sweep.npz").is_file():
            raise ValueError(f"{which}: the sweep in {str(path)!r} has not finished (complete it with --resume)")
        try:  # never a diff of damaged data
            check_manifest(path)
        except ValueError as exc:
            raise ValueError(f"{which}: {str(path)!r} holds a damaged sweep ({exc})") from None
        return "sweep", run
    raise ValueError(f"{which}: {str(path)!r} holds neither a comparison.json nor a sweep.json")


def diff_runs(run_a, run_b, force=False):
    """The two runs side by side.

    Parameters
    ----------
    run_a, run_b : path-like
        Two comparison folders or two sweep folders (:func:`read_run`).
    force : bool, default False
        Also compare runs of different problems.

    Returns
    -------
    RunDiff

    Raises
    ------
    TypeError
        When ``force`` is not a bool, or a run is not a path.
    ValueError
        ``"problem: ..."`` when the runs are of different problems (without ``force``);
        ``"RUN_B: ..."`` when the two are not of the same kind; as :func:`read_run`.
    """
    if not isinstance(force, bool):
        raise TypeError(f"force: expected True or False, got {force!r}")
    (kind_a, a), (kind_b, b) = read_run(run_a, "RUN_A"), read_run(run_b, "RUN_B")
    if kind_a != kind_b:
        raise ValueError(f"RUN_B: a {kind_b} folder, and RUN_A a {kind_a} folder: diff compares two comparisons "
                         "or two sweeps")
    problems = (a.problem, b.problem) if kind_a == "comparison" else (a.meta["problem"], b.meta["problem"])
    if problems[0] != problems[1] and not force:
        raise ValueError(f"problem: RUN_A is of problem {problems[0]!r} and RUN_B of {problems[1]!r} "
                         "(--force compares them anyway)")
    rows = _comparison_rows if kind_a == "comparison" else _sweep_rows
    ra, rb = rows(a), rows(b)
    names = list(ra) + [n for n in rb if n not in ra and n != "optimum"]
    empty = (None, None, None)

    def pair(name):
        (sa, ca, ga), (sb, cb, gb) = ra.get(name, empty), rb.get(name, empty)
        return LawDelta(name, sa, sb, ca, cb, ga, gb)

    return RunDiff(kind_a, (Path(run_a), Path(run_b)), problems, (a, b), pair("optimum"),
                   tuple(pair(n) for n in names if n != "optimum"))


def _comparison_rows(saved):
    """``{name: (status, cost, gap)}`` of a saved comparison, the optimum first (as in the JSON file)."""
    data = saved.to_dict()
    opt = data["optimal"]
    out = {"optimum": (opt.get("status"), opt.get("cost"), None)}
    for name, entry in data["laws"].items():
        out[name] = (entry.get("status"), entry.get("cost"), entry.get("gap"))
    return out


def _sweep_rows(sweep):
    """``{name: (status counts, median cost, median gap)}`` of a finished sweep."""
    m = sweep.meta
    laws = list(m["laws"])
    a = sweep.arrays(["optimal.status", "optimal.cost"] + [f"{law}.{f}" for law in laws
                                                           for f in ("status", "cost", "gap")])
    out = {"optimum": ((status_counts(a["optimal.status"]), finite_median(a["optimal.cost"]), None) if m["optimum"]
                       else (None, None, None))}
    for law in laws:
        gap = a.get(f"{law}.gap")
        out[law] = (status_counts(a[f"{law}.status"]), finite_median(a[f"{law}.cost"]),
                    finite_median(gap) if gap is not None else None)
    return out
