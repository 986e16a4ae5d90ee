"""Solver presets: collocation mesh and Ipopt settings (``solvers/*.toml``).

A preset file has two tables, every key required::

    description = "..."          # optional, shown by ``ocp-chained list``
    [mesh]
    scheme = "radau"             # "radau" or "legendre" collocation points
    degree = 3                   # 1 .. 9 collocation points per interval
    N = 200                      # number of mesh intervals
    tolerance = 1e-6             # mesh error estimate an "optimal" status requires
    refine = false               # adaptive mesh refinement (optimal/mesh.py)
    max_rounds = 12              # refinement rounds at most
    max_intervals = 5000         # intervals at most
    [ipopt]
    tol = 1e-10                  # Ipopt's overall NLP error tolerance
    max_iter = 500
    print_level = 0              # 0 .. 12 (5 shows one line per iteration)
    linear_solver = "mumps"
    # any other Ipopt option, e.g. mu_strategy = "adaptive", validated by Ipopt itself

``tolerance``, ``refine``, ``max_rounds`` and ``max_intervals`` are optional (the defaults
above). The mesh error estimate is described in :mod:`ocp_chained.optimal.mesh`.

Precedence when solving (:func:`resolve_settings`): the preset, then the problem's own
``[mesh]`` table (``--set mesh.N=...`` goes there), then explicit keyword options.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .io import read_input_text
from .ipopt_options import FIXED_OPTIONS, MAX_INT, check_ipopt_options
from .problem import MAX_INTERVALS, SCHEMES
from .resources import builtin_names, builtin_path

__all__ = ["PresetError", "SolverSettings", "load_preset", "resolve_settings"]

LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl",
                  "spral", "wsmp")


class PresetError(ValueError):
    """Invalid solver settings. ``field`` is the dotted key at fault."""

    def __init__(self, field, message):
        super().__init__(f"{field}: {message}")
        self.field = field


def _int(value, field, lo, hi=None):
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)  # numpy integers too
    if not isinstance(value, int) or isinstance(value, bool) or value < lo or (hi is not None and value > hi):
        span = f"from {lo} to {hi}" if hi is not None else f">= {lo}"
        raise PresetError(field, f"expected an integer {span}, got {value!r}")
    return value


def _positive(value, field):
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = float(value)  # numpy floats too
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value <= 0:
        raise PresetError(field, f"expected a positive number, got {value!r}")
    return float(value)


def _choice(value, field, choices):
    if not isinstance(value, str) or value not in choices:  # (an array is never compared)
        raise PresetError(field, f"expected one of {list(choices)}, got {value!r}")
    return value


def _bool(value, field):
    if not isinstance(value, bool):
        raise PresetError(field, f"expected true or false, got {value!r}")
    return value


def _linear_solver(value, field):
    _choice(value, field, LINEAR_SOLVERS)
    if value == "mumps":  # built into CasADi's Ipopt
        return value
    try:
        check_ipopt_options({"linear_solver": value}, "")
    except ValueError:
        raise PresetError(field, f"linear solver {value!r} is not available in this Ipopt build; "
                          "'mumps' always is") from None
    return value


# field -> (table, validator)
_FIELDS = {
    "scheme": ("mesh", lambda v, f: _choice(v, f, SCHEMES)),
    "degree": ("mesh", lambda v, f: _int(v, f, 1, 9)),
    "N": ("mesh", lambda v, f: _int(v, f, 1, MAX_INTERVALS)),
    "tolerance": ("mesh", _positive),
    "refine": ("mesh", _bool),
    "max_rounds": ("mesh", lambda v, f: _int(v, f, 1, 50)),
    "max_intervals": ("mesh", lambda v, f: _int(v, f, 2, MAX_INTERVALS)),
    "tol": ("ipopt", _positive),
    "max_iter": ("ipopt", lambda v, f: _int(v, f, 0, MAX_INT)),
    "print_level": ("ipopt", lambda v, f: _int(v, f, 0, 12)),
    "linear_solver": ("ipopt", _linear_solver),
}
_OPTIONAL = {"tolerance": 1e-6, "refine": False, "max_rounds": 12, "max_intervals": 5000}



@dataclass(frozen=True)
class SolverSettings:
    """Validated solver settings.

    Attributes
    ----------
    scheme : str
        ``"radau"`` (Radau IIA points, the last one at the interval end) or ``"legendre"``
        (Gauss-Legendre points, interior).
    degree : int
        Collocation points per interval (1 to 9); states are polynomials of this degree,
        controls of one less.
    N : int
        Number of mesh intervals (ignored when an explicit mesh is given to the solver).
    tolerance : float
        The mesh error estimate (:mod:`ocp_chained.optimal.mesh`) that an ``"optimal"``
        status requires; above it the status is ``"mesh_unresolved"``.
    refine : bool
        Refine the mesh adaptively until the estimate meets ``tolerance``.
    max_rounds, max_intervals : int
        Limits of the refinement.
    tol, max_iter, print_level, linear_solver
        The Ipopt options of the same names (``print_level`` applies to verbose solves only,
        at least 5 there: a quiet solve prints nothing).
    ipopt : dict
        Further Ipopt options (validated by Ipopt, after the workbench's policy:
        :mod:`ocp_chained.ipopt_options`); ``bound_relax_factor`` is 0 unless
        given here, so bounds hold exactly in the reported solution.
    name : str
        Preset name (file stem) the settings came from.
    description : str
    source : str or None
        Path of the preset file.
    """

    scheme: str
    degree: int
    N: int
    tol: float
    max_iter: int
    print_level: int
    linear_solver: str
    tolerance: float = 1e-6
    refine: bool = False
    max_rounds: int = 12
    max_intervals: int = 5000
    ipopt: dict = dataclasses.field(default_factory=dict)
    name: str = "custom"
    description: str = ""
    source: str | None = None

    def replace(self, prefix="", **changes):
        """A copy with ``changes`` applied and validated (``None`` values are ignored).

        ``prefix`` is prepended to field names in error messages (e.g. ``"mesh."`` for
        a problem's mesh table).
        """
        clean = {}
        for key, value in changes.items():
            if value is None:
                continue
            if key == "ipopt":  # further Ipopt options, merged over the present ones
                try:
                    extra = check_ipopt_options(value, "ipopt.")
                except ValueError as exc:
                    field, _, message = str(exc).partition(": ")
                    raise PresetError(field, message) from None
                for name in [k for k in extra if k in _FIELDS]:
                    clean[name] = _FIELDS[name][1](extra.pop(name), "ipopt." + name)
                clean["ipopt"] = {**self.ipopt, **extra}
                continue
            if key not in _FIELDS:
                raise PresetError(prefix + key, f"unknown solver setting; expected one of {sorted(_FIELDS)}")
            clean[key] = _FIELDS[key][1](value, prefix + key)
        return dataclasses.replace(self, **clean)

    def ipopt_options(self, verbose=False):
        """Options for ``casadi.nlpsol("ipopt")``: these settings, the exact Hessian, no CasADi
        timing output, and print level at least 5 (one line per iteration) when ``verbose``;
        not ``verbose`` (e.g. ``--quiet``), Ipopt prints nothing whatever ``print_level`` says."""
        level = max(self.print_level, 5) if verbose else 0
        extra = {f"ipopt.{k}": v for k, v in self.ipopt.items()}
        # MUMPS with the AMD ordering (unless the [ipopt] table says otherwise): its symbolic
        # analysis, redone at every solve, takes 4 ms where Ipopt's automatic choice took up to
        # 22 ms (car_tracking, N = 400, a warm start: 47 -> 28 ms); iterations and optima
        # (to 1e-15) are the same on every built-in problem
        ordering = {"ipopt.mumps_pivot_order": 0} if self.linear_solver == "mumps" else {}
        return {"ipopt.tol": self.tol, "ipopt.max_iter": self.max_iter,
                "ipopt.print_level": level, "ipopt.linear_solver": self.linear_solver,
                "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes", **ordering, **extra,
                "ipopt.hessian_approximation": "exact", "ipopt.sb": "yes",
                **{f"ipopt.{k}": v for k, v in FIXED_OPTIONS.items()},
                "print_time": False}

    @property
    def bound_relaxation(self):
        """Ipopt's ``bound_relax_factor`` in force (0: bounds hold exactly)."""
        return float(self.ipopt.get("bound_relax_factor", 0.0))

    def to_dict(self):
        """Plain dictionary of the settings (for result files)."""
        return dataclasses.asdict(self)


def load_preset(name_or_path="default"):
    """Load and validate a preset.

    Parameters
    ----------
    name_or_path : str or path-like
        A built-in preset name (``default``, ``accurate``, ``fast``; see ``ocp-chained list``)
        or a path to a TOML file.

    Returns
    -------
    SolverSettings

    Raises
    ------
    TypeError
        ``"solver: ..."`` for a value that is neither a string nor a path.
    PresetError
        Naming the offending field (``"solver"`` for an unknown preset).
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise TypeError(f"solver: expected a preset name, a path or SolverSettings, got {type(name_or_path).__name__}")
    text = str(name_or_path)
    path = Path(text)
    if not (path.suffix == ".toml" or path.parent != Path(".") or path.is_file()):
        path = builtin_path("solvers", text)
        if path is None:
            raise PresetError("solver", f"unknown preset {text!r}; built-in presets are "
                              f"{builtin_names('solvers')} (or give a path to a .toml file)")
    if not path.is_file():
        raise PresetError("solver", f"no such preset file {text!r}")
    text = read_input_text(path, "solver", error=PresetError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PresetError("solver", f"{path} is not valid TOML: {exc}") from None
    for key in data:
        if key not in ("description", "mesh", "ipopt"):
            raise PresetError(key, f"unknown key in preset {path.name}; expected description, mesh, ipopt")
    values = {}
    for table in ("mesh", "ipopt"):
        section = data.get(table)
        if not isinstance(section, dict):
            raise PresetError(table, f"missing table [{table}] in preset {path.name}")
        known = [k for k, (t, _) in _FIELDS.items() if t == table]
        for key in section:
            if key not in known and table == "mesh":
                raise PresetError(f"{table}.{key}",
                                  f"unknown key in preset {path.name}; expected one of {known}")
        for key in known:
            if key not in section:
                if key in _OPTIONAL:
                    continue
                raise PresetError(f"{table}.{key}", f"missing required key in preset {path.name}")
            values[key] = _FIELDS[key][1](section[key], f"{table}.{key}")
        if table == "ipopt":
            try:
                values["ipopt"] = check_ipopt_options({k: v for k, v in section.items() if k not in known},
                                                      "ipopt.")
            except ValueError as exc:
                field, _, message = str(exc).partition(": ")
                raise PresetError(field, f"{message} (preset {path.name})") from None
    description = data.get("description", "")
    if not isinstance(description, str):
        raise PresetError("description", "expected a string")
    return SolverSettings(**values, name=path.stem, description=description, source=str(path))


def resolve_settings(problem, solver="default", **overrides):
    """Settings for solving ``problem``: preset, then ``problem.mesh``, then ``overrides``.

    Parameters
    ----------
    problem : Problem
    solver : str, path-like or SolverSettings
        A preset name or file, or settings already loaded.
    **overrides
        Any :class:`SolverSettings` field (``N``, ``degree``, ``scheme``, ``tol``, ``refine``,
        ...; ``ipopt`` a dict of further Ipopt options); ``None`` means "not given".

    Returns
    -------
    SolverSettings
    """
    settings = solver if isinstance(solver, SolverSettings) else load_preset(solver)
    settings = settings.replace(prefix="mesh.", **problem.mesh)
    if problem.ipopt:
        settings = settings.replace(ipopt=problem.ipopt)
    return settings.replace(**overrides)
