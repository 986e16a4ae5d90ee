"""A sweep folder: its lock, ``sweep.json``, the finished chunks, resume and the final files.

Layout while a sweep runs (the final files are described in docs/design.md, "Sweep
folders"):

- ``sweep.json`` is written (atomically) before any point runs, with ``complete: false``;
- each finished chunk is one file ``.sweep-parts/part-NNNNNN.npz`` (the chunk's rows as
  columns, written atomically: a temporary file and ``os.replace``), so the set of part
  files *is* the journal of completed chunks: a kill loses at most the chunks in flight,
  and a chunk that arrives twice (a resubmitted Dask task) is written once;
- at the end the parts are read in chunk order into ``sweep.csv`` and ``sweep.npz``, and
  these with the final ``sweep.json`` are committed as one unit by
  :class:`ocp_chained.io.ResultFolder` (journal, ``manifest.json``); then the parts are
  removed.

The folder is locked (``ResultFolder``) for the whole run. The parent process holds no
rows while points run; the final assembly holds the table (about 8 bytes per cell, and
the CSV text) once, which is the only memory that grows with the number of points.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import shutil
import zipfile
from pathlib import Path

import numpy as np

from ..io import ResultFolder, atomic_write_json, atomic_write_npz, check_manifest, python_values

__all__ = ["SweepFolder", "IDENTITY", "SWEEP_JSON", "SWEEP_CSV", "SWEEP_NPZ", "PARTS", "part_path",
           "part_files", "damaged_part"]

SWEEP_JSON, SWEEP_CSV, SWEEP_NPZ = "sweep.json", "sweep.csv", "sweep.npz"
PARTS = ".sweep-parts"
"""The folder of a sweep's finished chunks (one ``.npz`` each) until the sweep is complete."""
IDENTITY = ("problem", "problem_data", "over", "combine", "laws", "optimum", "solver", "checks",
            "chunk_size", "law_points", "keep_trajectories")
"""The ``sweep.json`` fields that make two runs the same sweep (``--resume`` checks them)."""


def part_path(parts, chunk):
    """The file of the finished chunk ``chunk`` in the parts folder ``parts``."""
    return Path(parts) / f"part-{chunk:06d}.npz"


def part_files(parts):
    """The files of the finished chunks in the parts folder ``parts``, in chunk order."""
    return sorted(Path(parts).glob("part-*.npz"))


class SweepFolder:
    """The result folder of one sweep (module docstring).

    Parameters
    ----------
    path : path-like
    meta : dict
        The ``sweep.json`` content (``complete`` false).
    resume : bool
        Continue the sweep the folder holds (it must be the same sweep, :data:`IDENTITY`).
    expected_bytes : int
        Estimated size of the final files (checked free by ``ResultFolder``).

    Raises
    ------
    ValueError
        ``"--out: ..."`` (folder not usable or in use), a folder holding a sweep without
        ``resume``, or ``"--resume: ..."`` naming what differs. Raised before any work.
    """

    def __init__(self, path, meta, resume, expected_bytes=0):
        self.path = Path(path)
        self.meta = meta
        self._folder = ResultFolder(self.path, expected_bytes)
        self.parts = self.path / PARTS
        try:
            old = _read_json(self.path / SWEEP_JSON)
            if old is not None and not resume:
                state = ("a finished sweep" if old.get("complete") else
                         f"an unfinished sweep ({len(self.done())} chunks of {old.get('chunk_size', '?')} "
                         f"of its {old.get('n_points', '?')} points done)")
                raise ValueError(f"--out: {str(self.path)!r} holds {state}; pass --resume to continue "
                                 "it, or choose another --out")
            if old is not None:
                differ = [k for k in IDENTITY if _canonical(old.get(k)) != _canonical(meta.get(k))]
                if differ:
                    raise ValueError(f"--resume: {str(self.path)!r} holds another sweep: it differs in "
                                     + ", ".join(differ) + " (choose another --out to run this one)")
            self.finished = bool(old and old.get("complete"))
            if self.finished:
                try:  # a finished sweep's files must match its manifest (its parts are gone)
                    check_manifest(self.path)
                except ValueError as exc:
                    raise ValueError(f"--resume: {str(self.path)!r} holds a damaged sweep ({exc}); its "
                                     "chunks were removed when it finished, so run it again into another "
                                     "--out") from None
                self.meta = old
            self.recomputed = (_remove_damaged_parts(self.parts, list(meta.get("columns", ())))
                               if old and not self.finished else [])
        except BaseException:
            self._folder.abandon()
            raise
        if self.finished or old is None:  # parts of a committed sweep, or of no sweep.json (a dead start)
            shutil.rmtree(self.parts, ignore_errors=True)
        for stale in self.parts.glob(".*.tmp"):
            with contextlib.suppress(FileNotFoundError):
                stale.unlink()

    def done(self):
        """Indices of the chunks already written."""
        return {int(p.stem.split("-")[1]) for p in part_files(self.parts)}

    def start(self):
        """Write ``sweep.json`` (``complete: false``) before any point runs."""
        self.parts.mkdir(exist_ok=True)
        atomic_write_json(self.path / SWEEP_JSON, self.meta)

    def write_part(self, result, columns):
        """Write one chunk's rows (once: a chunk already written is skipped); True if written."""
        path = part_path(self.parts, result["chunk"])
        if path.exists():
            return False
        rows = result["rows"]
        arrays = {c: _column([r.get(c, np.nan) for r in rows]) for c in columns}
        arrays.update(result["trajectories"])
        atomic_write_npz(path, **arrays)
        return True

    def finish(self, columns, meta):
        """Assemble ``sweep.csv`` / ``sweep.npz`` from the parts, commit them with ``sweep.json``."""
        text, table, trajectories = io.StringIO(), {c: [] for c in columns}, {}
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(columns)
        for chunk in sorted(self.done()):
            with np.load(part_path(self.parts, chunk)) as part:
                cols = [part[c] for c in columns]
                for c, arr in zip(columns, cols):
                    table[c].append(arr)
                for row in zip(*cols):
                    writer.writerow([_cell(v) for v in row])
                trajectories.update({k: part[k] for k in part.files if k not in table})
        arrays = {c: np.concatenate(v) if v else np.zeros(0) for c, v in table.items()}
        arrays["point"] = arrays["point"].astype(np.int64)
        self.meta = meta
        try:
            self._folder.write_text(SWEEP_CSV, text.getvalue())
            self._folder.write_npz(SWEEP_NPZ, **arrays, **trajectories)
            self._folder.write_json(SWEEP_JSON, meta)
        except BaseException:
            self._folder.abandon()
            raise
        self._folder.commit()
        shutil.rmtree(self.parts, ignore_errors=True)

    def close(self):
        """Release the folder (after a failure or a finished sweep: nothing is committed)."""
        self._folder.abandon()


def damaged_part(path, columns=()):
    """Why the chunk file ``path`` is unusable (a text), or None when it loads with every
    column in ``columns`` of one length."""
    try:
        with np.load(path, allow_pickle=False) as part:
            names = set(part.files)
            missing = [c for c in columns if c not in names]
            if missing:
                return f"it lacks the column {missing[0]!r}"
            lengths = {part[c].shape[0] for c in columns}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        return f"it does not load ({type(exc).__name__})"
    if len(lengths) > 1:
        return "its columns have different lengths"
    return None


def _remove_damaged_parts(parts, columns):
    """Remove the chunk files that do not load (they are the journal: those chunks run again);
    returns their names."""
    removed = []
    for path in part_files(parts):
        if damaged_part(path, columns) is not None:
            path.unlink()
            removed.append(path.name)
    return removed


def _read_json(path):
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        raise ValueError(f"--out: {str(path)!r} is not a readable sweep.json") from None
    if not isinstance(data, dict) or data.get("kind") != "ocp-chained sweep":
        raise ValueError(f"--out: {str(path)!r} is not a sweep.json of ocp-chained")
    return data


def _canonical(value):
    """A value as its JSON text (NaN as null), so read-back and new metadata compare equal."""
    return json.dumps(python_values(value, json_ready=True), sort_keys=True)


def _column(values):
    """A table column: float (NaN for missing) when every value is a number, else unicode."""
    if all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray(["" if isinstance(v, float) and math.isnan(v) else str(v) for v in values])


def _cell(value):
    """A CSV cell: numbers round-trip (``repr``), integers as integers, NaN empty."""
    if isinstance(value, (np.floating, float)):
        v = float(value)
        if math.isnan(v):
            return ""
        return str(int(v)) if v.is_integer() and abs(v) < 2 ** 53 else repr(v)
    return str(value)
