"""Result files: atomic writes and the ``solution.json`` / ``solution.npz`` schema.

Every file is written to a temporary file in the target folder, flushed to disk and moved
into place with :func:`os.replace`, so a reader never sees a half-written file and an
interrupted run leaves the previous file intact.

``solution.json`` (see docs/design.md): ``problem``, ``status``, ``cost``, ``iterations``,
``build_time_s``, ``solve_time_s``, ``mesh`` {``N``, ``degree``, ``scheme``}, ``pmp``
{``hamiltonian_spread``, ``stationarity_max``, ``costate_residual_max``, ...}, plus the
extensions ``solver`` (the settings used), ``convergence`` and ``indirect`` (``null`` when
the check was not run), ``ipopt_status`` (Ipopt's own status; ``status`` is "optimal" only
when it converged *and* the mesh error estimate met the tolerance), ``final_time``,
``mesh_error`` (``estimate``, ``tolerance``, ``refers_to``, ``worst_interval``,
``bound_violation``) and ``refinement`` (the rounds of adaptive mesh refinement, or
``null``). ``solution.npz``: ``t``, ``x``, ``u``, ``lam`` (rows are times),
``mesh_points`` and ``mesh_error`` (the estimate of each mesh interval).
"""
from __future__ import annotations

import io
import json
import math
import os
import uuid
from pathlib import Path

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "atomic_write_npz",
           "solution_record", "write_solution", "SOLUTION_JSON", "SOLUTION_NPZ"]

SOLUTION_JSON = "solution.json"
SOLUTION_NPZ = "solution.npz"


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


def _plain(obj):
    """JSON-ready copy: numpy scalars/arrays to Python, non-finite floats to ``None``."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return _plain(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def atomic_write_json(path, obj):
    """Write ``obj`` as indented JSON atomically (NaN and infinities become ``null``)."""
    return atomic_write_text(path, json.dumps(_plain(obj), indent=2, allow_nan=False) + "\n")


def atomic_write_npz(path, **arrays):
    """Write ``arrays`` to an ``.npz`` file atomically."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(path, buf.getvalue())


def solution_record(solution):
    """The ``solution.json`` dictionary of an :class:`~ocp_chained.optimal.OptimalSolution`."""
    return {
        "problem": solution.problem,
        "status": solution.status,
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
        "final_time": solution.tf,
        "mesh_error": {k: v for k, v in solution.mesh_error.items() if k != "intervals"},
        "refinement": solution.refinement,
    }


def write_solution(solution, out_dir):
    """Write ``solution.json`` and ``solution.npz`` into ``out_dir`` (created if needed).

    Returns
    -------
    tuple of Path
        The JSON and NPZ paths.
    """
    out = Path(out_dir)
    json_path = atomic_write_json(out / SOLUTION_JSON, solution_record(solution))
    npz_path = atomic_write_npz(out / SOLUTION_NPZ, t=solution.t, x=solution.x, u=solution.u,
                                lam=solution.lam, mesh_points=solution.mesh_points,
                                mesh_error=np.asarray(solution.mesh_error.get("intervals", np.zeros(0))))
    return json_path, npz_path
