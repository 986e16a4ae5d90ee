"""Result files: result folders written as one unit, and the ``solution.json`` schema.

A run's files form one unit (:class:`ResultFolder`):

1. The folder is checked before any computing (it exists or can be created, is a folder,
   is writable, has room for the estimated output) and locked (``.ocp-chained.lock``,
   ``flock``): a second run into the same folder at the same time exits with an error
   saying the folder is in use, rather than mixing its files with the first run's.
2. Each file is written to a temporary file ``.NAME.RUN.tmp`` in the folder and flushed.
3. A journal ``.ocp-chained.journal`` (written atomically) names the run, every file with
   its SHA-256, and the previous run's files that the new run does not have.
4. The temporary files are moved into place (:func:`os.replace`), the previous run's other
   files removed, and ``manifest.json`` (run id and the SHA-256 of every file) written
   last; then the journal is removed.

A run killed (or failing, e.g. on a full disk) before step 3 leaves the previous run
complete, with its manifest; one killed after it is completed by the next access
(:func:`verify_result` or the next run into the folder: the journal is rolled forward).
Temporary files of dead runs are removed by the next run. A reader checks a folder with
:func:`verify_result`, which names the run and says whether every file matches the
manifest.

``solution.json`` (see docs/design.md): ``problem``, ``status``, ``cost``, ``iterations``,
``build_time_s``, ``solve_time_s``, ``mesh`` {``N``, ``degree``, ``scheme``}, ``pmp``
{``hamiltonian_spread``, ``stationarity_max``, ``costate_residual_max``, ...}, plus the
extensions ``solver`` (the settings used), ``convergence`` and ``indirect`` (``null`` when
the check was not run), ``ipopt_status`` (Ipopt's own status; ``status`` is "optimal" only
when it converged *and* the mesh error estimate met the tolerance), ``method`` (``ipopt``, or
``newton`` for a Newton continuation, whose ``iterations`` are its steps), ``final_time``,
``mesh_error`` (``estimate``, ``tolerance``, ``refers_to``, ``worst_interval``,
``bound_violation``) and ``refinement`` (the rounds of adaptive mesh refinement, or
``null``). ``solution.npz``: ``t``, ``x``, ``u``, ``lam`` (rows are times),
``mesh_points`` and ``mesh_error`` (the estimate of each mesh interval).
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import json
import math
import os
import shutil
import stat
import uuid
from pathlib import Path

import numpy as np

__all__ = ["check_manifest", "read_input_text", "MAX_INPUT_BYTES", "atomic_write_bytes", "atomic_write_text",
           "atomic_write_json", "atomic_write_npz",
           "ResultFolder", "verify_result", "solution_record", "write_solution", "SOLUTION_JSON",
           "SOLUTION_NPZ", "MANIFEST"]

SOLUTION_JSON = "solution.json"
SOLUTION_NPZ = "solution.npz"
MANIFEST = "manifest.json"
_LOCK = ".ocp-chained.lock"
_JOURNAL = ".ocp-chained.journal"


MAX_INPUT_BYTES = 1 << 20
"""The largest input file (problem, preset, mesh grid) read."""


def _value_error(field, message):
    return ValueError(f"{field}: {message}")


def read_input_text(path, field, limit=MAX_INPUT_BYTES, error=_value_error):
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes.

    Only a regular file is read: a FIFO, a device (``/dev/zero``), a socket or a folder is
    refused without blocking (it is opened non-blocking and checked by ``fstat`` on the
    open descriptor, so it cannot be swapped between the check and the read).

    Parameters
    ----------
    path : path-like
    field : str
        The field that named the file (starts the message).
    limit : int
        The most bytes read.
    error : callable, optional
        ``error(field, message)`` -> the exception raised (default a ``ValueError``
        ``"{field}: {message}"``; e.g. ``ProblemError``).

    Raises
    ------
    ValueError
        (or what ``error`` makes) naming the file and why it cannot be read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise error(field, f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise error(field, f"{str(path)!r} is not a regular file")
    with os.fdopen(fd, "rb") as fh:
        if info.st_size > limit:
            raise error(field, f"{str(path)!r} has {info.st_size} bytes; at most {limit} are read")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise error(field, f"{str(path)!r} has more than {limit} bytes; at most {limit} are read")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(field, f"{str(path)!r} is not a UTF-8 text file") from None


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path`` atomically (temporary file in the same folder + ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "xb") as fh:  # exclusive create, permissions from the umask
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path, text):
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def python_values(obj, json_ready=False):
    """A copy with numpy scalars and arrays as Python numbers and lists; with ``json_ready``
    also keys as strings and non-finite floats as ``None`` (JSON has neither)."""
    if isinstance(obj, dict):
        return {(str(k) if json_ready else k): python_values(v, json_ready) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [python_values(v, json_ready) for v in obj]
    if isinstance(obj, np.ndarray):
        return python_values(obj.tolist(), json_ready)
    if isinstance(obj, np.generic):
        return python_values(obj.item(), json_ready)
    if json_ready and isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _plain(obj):
    """JSON-ready copy (:func:`python_values` with ``json_ready``)."""
    return python_values(obj, json_ready=True)


def atomic_write_json(path, obj):
    """Write ``obj`` as indented JSON atomically (NaN and infinities become ``null``)."""
    return atomic_write_bytes(path, _json_bytes(obj))


def atomic_write_npz(path, /, **arrays):
    """Write ``arrays`` to an ``.npz`` file atomically."""
    return atomic_write_bytes(path, _npz_bytes(arrays))


def _json_bytes(obj):
    return (json.dumps(_plain(obj), indent=2, allow_nan=False) + "\n").encode("utf-8")


def _npz_bytes(arrays):
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def _fsync_dir(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class ResultFolder:
    """The files of one run, written into ``path`` as one unit (module docstring).

    Parameters
    ----------
    path : path-like
        The result folder (created, with its parents, if missing).
    expected_bytes : int, default 0
        The estimated size of the run's files: the folder must have at least twice that
        free (old and new files coexist until the commit).

    Raises
    ------
    ValueError
        ``"--out: ..."`` when the folder cannot be used (not a folder, not writable, too
        little room, in use by another run). Raised before any computing.

    Examples
    --------
    >>> with ResultFolder("out") as folder:            # doctest: +SKIP
    ...     folder.write_json("solution.json", record)
    ...     folder.write_npz("solution.npz", t=t, x=x)
    (committed on leaving the block; nothing of this run is kept if it raises)
    """

    def __init__(self, path, expected_bytes=0):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"--out: {str(self.path)!r} exists and is not a folder")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"--out: cannot create {str(self.path)!r}: {exc.strerror}") from None
        if not os.access(self.path, os.W_OK | os.X_OK):
            raise ValueError(f"--out: {str(self.path)!r} is not writable")
        free = shutil.disk_usage(self.path).free
        need = 2 * int(expected_bytes) + (1 << 16)
        if free < need:
            raise ValueError(f"--out: {str(self.path)!r} has {free} bytes free; this run needs about {need}")
        try:
            self._lock = os.open(self.path / _LOCK, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise ValueError(f"--out: cannot lock {str(self.path)!r}: {exc.strerror}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock)
            raise ValueError(f"--out: {str(self.path)!r} is in use by another ocp-chained run "
                             "(wait for it to finish, or choose another folder)") from None
        self.run_id = uuid.uuid4().hex
        self._staged = {}  # name -> (temporary path, sha256)
        self._closed = False
        _recover(self.path)

    # -- staging ---------------------------------------------------------------------------
    def write_bytes(self, name, data):
        """Stage ``data`` as the file ``name`` of this run; returns its final path."""
        if self._closed:
            raise ValueError("the result folder was already committed or abandoned")
        if "/" in name or name.startswith(".") or name in (MANIFEST, _LOCK, _JOURNAL):
            raise ValueError(f"result file name {name!r}: expected a plain file name")
        tmp = self.path / f".{name}.{self.run_id}.tmp"
        try:
            with open(tmp, "xb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise OSError(exc.errno, f"cannot write {self.path / name}: {exc.strerror}; the previous "
                                     "result in the folder is unchanged") from None
        self._staged[name] = (tmp, hashlib.sha256(data).hexdigest())
        return self.path / name

    def write_text(self, name, text):
        """Stage UTF-8 ``text`` as ``name``."""
        return self.write_bytes(name, text.encode("utf-8"))

    def write_json(self, name, obj):
        """Stage ``obj`` as indented JSON (NaN and infinities become ``null``)."""
        return self.write_bytes(name, _json_bytes(obj))

    def write_npz(self, name, /, **arrays):
        """Stage ``arrays`` as an ``.npz`` file."""
        return self.write_bytes(name, _npz_bytes(arrays))

    # -- commit ----------------------------------------------------------------------------
    def commit(self):
        """Make the staged files the folder's result (steps 3-4 of the module docstring)."""
        if self._closed:
            raise ValueError("the result folder was already committed or abandoned")
        previous = _manifest_files(self.path)
        journal = {"run": self.run_id, "files": {n: sha for n, (_, sha) in self._staged.items()},
                   "temps": {n: tmp.name for n, (tmp, _) in self._staged.items()},
                   "remove": sorted(set(previous) - set(self._staged))}
        atomic_write_bytes(self.path / _JOURNAL, _json_bytes(journal))
        _apply(self.path, journal)
        self._release()

    def abandon(self):
        """Drop the staged files; the folder keeps its previous result."""
        for tmp, _ in self._staged.values():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        self._staged.clear()
        self._release()

    def _release(self):
        if not self._closed:
            self._closed = True
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            os.close(self._lock)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self._closed:
            return False
        if exc_type is None:
            self.commit()
        else:
            self.abandon()
        return False

    @classmethod
    @contextlib.contextmanager
    def use(cls, out, expected_bytes=0):
        """``out`` as a folder to stage into: a :class:`ResultFolder` given by the caller
        (who commits it), or a path opened here and committed at the end of the block."""
        if isinstance(out, cls):
            yield out
            return
        with cls(out, expected_bytes) as folder:
            yield folder


def _manifest_files(path):
    try:
        data = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
        return dict(data.get("files", {}))
    except (OSError, ValueError, AttributeError):
        return {}


def _apply(path, journal):
    """Roll a journal forward: move the run's files into place, remove the old ones, manifest."""
    for name, tmp in journal["temps"].items():
        src = path / tmp
        if src.exists():
            os.replace(src, path / name)
    for name in journal["remove"]:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path / name)
    atomic_write_bytes(path / MANIFEST, _json_bytes({"run": journal["run"], "files": journal["files"]}))
    os.unlink(path / _JOURNAL)
    _fsync_dir(path)


def _recover(path):
    """Complete an interrupted commit and remove temporary files of dead runs (lock held)."""
    journal_path = path / _JOURNAL
    if journal_path.exists():
        try:
            journal = json.loads(journal_path.read_text(encoding="utf-8"))
            _apply(path, journal)
        except (ValueError, KeyError, TypeError):  # a journal torn before its own rename cannot exist
            os.unlink(journal_path)
    for stale in path.glob(".*.tmp"):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(stale)


def verify_result(path):
    """Check a result folder against its manifest (completing an interrupted commit first).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    dict
        ``run`` (the run id), ``files`` (name -> SHA-256) of the complete run the folder holds.

    Raises
    ------
    TypeError
        ``path`` not a string or path-like.
    ValueError
        ``path`` not a folder, or the folder holds no complete run: no manifest, or a file
        missing or not matching its hash (the message names it).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path: expected a folder path, got {type(path).__name__}")
    if not Path(path).is_dir():  # (nothing is created: ResultFolder would make the folder)
        raise ValueError(f"path: {str(path)!r} is not a folder")
    folder = ResultFolder(path)  # takes the lock and rolls a journal forward
    folder.abandon()
    return check_manifest(path)


def check_manifest(path):
    """:func:`verify_result` without the lock (for the holder of a folder's lock): the
    manifest's structure and every file's SHA-256.

    Raises
    ------
    ValueError
        No readable or well-formed manifest, or a file missing or not matching its hash.
    """
    path = Path(path)
    try:
        data = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise ValueError(f"{str(path)!r} holds no complete run (no readable {MANIFEST})") from None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or not isinstance(data.get("run"), str) or not all(
            isinstance(k, str) and isinstance(v, str) and Path(k).name == k for k, v in files.items()):
        raise ValueError(f"{str(path / MANIFEST)!r} is not a manifest of ocp-chained (damaged)")
    for name, sha in files.items():
        if not (path / name).is_file() or _sha256(path / name) != sha:
            raise ValueError(f"{str(path / name)!r} does not match the manifest of run {data['run']}")
    return data


def solution_record(solution):
    """The ``solution.json`` dictionary of an :class:`~ocp_chained.optimal.OptimalSolution`."""
    return {
        "problem": solution.problem,
        "status": solution.status,
        "status_reason": solution.status_reason,
        "cost": solution.cost,
        "iterations": solution.iterations,
        "build_time_s": solution.build_time,
        "solve_time_s": solution.solve_time,
        "mesh": dict(solution.mesh),
        "pmp": dict(solution.pmp),
        "solver": dict(solution.settings),
        "convergence": solution.convergence,
        "indirect": solution.indirect,
        "ipopt_status": solution.ipopt_status,
        "method": solution.method,
        "optimality": solution.optimality,
        "final_time": solution.tf,
        "mesh_error": {k: v for k, v in solution.mesh_error.items() if k != "intervals"},
        "refinement": solution.refinement,
    }


def write_solution(solution, out_dir):
    """Write ``solution.json`` and ``solution.npz`` into ``out_dir`` (a path, created if needed
    and committed here, or a :class:`ResultFolder` that the caller commits).

    Returns
    -------
    tuple of Path
        The JSON and NPZ paths.
    """
    with ResultFolder.use(out_dir) as folder:
        json_path = folder.write_json(SOLUTION_JSON, solution_record(solution))
        npz_path = folder.write_npz(SOLUTION_NPZ, t=solution.t, x=solution.x, u=solution.u,
                                    lam=solution.lam, mesh_points=solution.mesh_points,
                                    mesh_error=np.asarray(solution.mesh_error.get("intervals", np.zeros(0))))
    return json_path, npz_path
