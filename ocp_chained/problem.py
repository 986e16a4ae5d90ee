"""Problem files: loading, ``--set`` overrides, validation, and the :class:`Problem` object.

A problem is an optimal-control problem

    minimise  J = 1/2 ∫_{t0}^{tf} (x'Qx + u'Ru) dt + 1/2 x(tf)' S x(tf)      (papers' eq. 4)
    subject to x' = f(t, x, u),  x(t0) = x0,  [x(tf) = xf],  bounds.

For a tracking problem (a ``[reference]`` table) ``x`` is the tracking error of the model
with respect to the reference ``x_d`` driven by ``u_d(t)``, and ``u`` is the feedback part
``v = u - u_d``. Problem files are TOML; every string that denotes a number or a formula is
compiled by :mod:`ocp_chained.expressions`, never evaluated as Python.
"""
from __future__ import annotations

import copy
import inspect
import json
import math
import os
import re
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np

from . import expressions, signals, toml_writer
from .arguments import describe
from .io import MAX_INPUT_BYTES, python_values, read_input_text
from .ipopt_options import check_ipopt_options
from .models import get_model, model_factory, model_kinds, register_plugin
from .models.uncertain import validate_uncertainty
from .plugins import is_module_kind, resolve_module_kind
from .reference import Reference
from .resources import builtin_names, builtin_path

__all__ = ["Problem", "ProblemError", "ProblemArgumentError", "load_problem", "apply_overrides", "as_problem"]


class ProblemError(ValueError):
    """Invalid problem data. ``field`` is the dotted key at fault."""

    def __init__(self, field, message):
        super().__init__(f"{field}: {message}")
        self.field = field


# Schema: table -> {key: required?}. Unknown keys anywhere are errors (typo protection).
_SCHEMA = {
    "": {"name": False, "description": False, "model": True, "horizon": True,
         "boundary": True, "cost": True, "reference": False, "physical": False,
         "bounds": False, "mesh": False, "uncertainty": False, "output_reference": False,
         "simulation": False, "constraints": False, "ipopt": False,
         "guess": False, "laws": False},
    "model": {"kind": True, "params": False, "error": False, "states": False,
              "inputs": False, "dynamics": False, "outputs": False},
    "physical": {"kind": True, "params": False},
    "horizon": {"t0": False, "tf": True, "tf_bounds": False, "tf_guess": False},
    "boundary": {"x0": False, "model_x0": False, "plant_x0": False, "physical_x0": False, "xf": False,
                 "terminal": False},
    "cost": {"Q": False, "R": True, "terminal": False, "time": False, "x_ref": False, "u_ref": False,
             "lagrange": False, "mayer": False},
    "constraints": {"path": False, "names": False},
    "guess": {"x": False, "u": False},
    "reference": {"u": True, "x0": False},
    "bounds": {"u_min": False, "u_max": False, "x_min": False, "x_max": False},
    "mesh": {"N": False, "degree": False, "scheme": False, "grid": False, "grid_file": False,
             "refine": False, "tolerance": False, "max_rounds": False, "max_intervals": False},
    "simulation": {"integrator": False, "h": False, "open_loop_until": False, "output_dt": False,
                   "divergence_limit": False, "optimum_until": False},
}
# [simulation] defaults: the fixed-step sampled-data mode (ocp_chained.sampled)
SIMULATION_DEFAULTS = {"integrator": "adaptive", "h": 1e-4, "open_loop_until": 0.0, "output_dt": 1e-3,
                       "divergence_limit": 1e6, "optimum_until": None}
_CUSTOM_KEYS = ("states", "inputs", "dynamics", "outputs")
# The initial state, one of: the problem's own state (the tracking error of a tracking
# problem); the model's state before the error map (plant_x0 is its former name, still
# read); the state of the [physical] plant, mapped through its transform and the error map.
INITIAL_KEYS = ("x0", "model_x0", "plant_x0", "physical_x0")
SCHEMES = ("radau", "legendre")
# The description of every key of _SCHEMA (and of [output_reference], whose keys
# signals.validate checks): table -> {key: (type, default, meaning)}, default None where the
# key is required or absent means "not given". Only the documentation reads it
# (docs/_ext/ocp_docs.py renders the problem-file reference, and fails on a key of
# _SCHEMA without a description); validation reads _SCHEMA alone.
SCHEMA_DESCRIPTIONS = {
    "": {
        "name": ("string", "the file stem", "A short name (at most 200 characters), shown in results and reports."),
        "description": ("string", '""', "What the problem is, citing its paper by key and equation "
                        "(at most 10000 characters)."),
        "model": ("table", None, "The model whose state (or tracking error) is x."),
        "horizon": ("table", None, "The time interval [t0, tf]."),
        "boundary": ("table", None, "The initial state and the optional final conditions."),
        "cost": ("table", None, "The cost J."),
        "reference": ("table", None, "Makes it a tracking problem: x is the tracking error of the model "
                      "with respect to the reference x_d driven by u_d(t), u the feedback v = u - u_d."),
        "physical": ("table", None, "A physical plant with a transform into the model, used by the "
                     "closed-loop simulation."),
        "bounds": ("table", None, "Bounds on the inputs and states."),
        "mesh": ("table", None, "Overrides of the solver preset's collocation mesh."),
        "uncertainty": ("table", None, "What a robust law may know of the plant: ranges name = [min, max] "
                        "(0 < min <= max) of the model's (or [physical]'s) scalar parameters; for "
                        "uncertain_chained the gain ranges d, and growth coefficients gamma0 = [a, b] and "
                        "gamma = [[a, b], ...]. The true values stay in model.params."),
        "output_reference": ("table", None, "A C^2 output reference y_r(t) for one state; the problem "
                             "state is then the error state (y_r and y_r' subtracted). Not with [reference]."),
        "simulation": ("table", None, "How closed loops are simulated: adaptive (CVODES) or fixed-step "
                       "sampled data."),
        "constraints": ("table", None, "Path constraints."),
        "ipopt": ("table", None, "Further Ipopt options, e.g. mu_strategy = \"adaptive\" (validated by Ipopt)."),
        "guess": ("table", None, "The solver's initial guess."),
        "laws": ("table of tables", None, "[laws.NAME]: parameters of the law NAME (ocp-chained list --laws; "
                 "checked against the law)."),
    },
    "model": {
        "kind": ("string", None, "A registered model (ocp-chained list), \"custom\", or "
                 "\"pkg.module:factory\" (only with --allow-module)."),
        "params": ("table", "the factory's defaults", "The model's parameters (numbers may be constant "
                   "expressions); for a custom model, named constants of its expressions."),
        "error": ("string", "the model's first error kind", "Tracking error: \"group\" (x_d^-1 * x) or "
                  "\"conventional\" (x - x_d); tracking problems only."),
        "states": ("list of strings", None, "A custom model's state names (required for \"custom\")."),
        "inputs": ("list of strings", None, "A custom model's input names (required for \"custom\")."),
        "dynamics": ("list of expressions", None, "A custom model's x' = f(t, x, u), one expression of t, "
                     "the states, inputs and params per state (required for \"custom\")."),
        "outputs": ("list of expressions", "the full state", "A custom model's outputs y = h(x)."),
    },
    "physical": {
        "kind": ("string", None, "A registered model with a transform into [model]'s kind and dimension."),
        "params": ("table", "the factory's defaults", "The plant's parameters (the true values)."),
    },
    "horizon": {
        "t0": ("number or expression", "0", "Initial time."),
        "tf": ("number, expression or \"free\"", None, "Final time, greater than t0; \"free\": an NLP "
               "variable (problems without [reference])."),
        "tf_bounds": ("[lo, hi]", None, "Bounds t0 < lo < hi of a free final time (required with it)."),
        "tf_guess": ("number", "the middle of tf_bounds", "Initial guess of a free final time."),
    },
    "boundary": {
        "x0": ("list of numbers", None, "Initial state in the problem's coordinates (the tracking error "
               "of a tracking problem); exactly one of x0, model_x0, plant_x0, physical_x0."),
        "model_x0": ("list of numbers", None, "Initial state of the model, mapped through the error "
                     "definition (tracking problems)."),
        "plant_x0": ("list of numbers", None, "The former name of model_x0, still read."),
        "physical_x0": ("list of numbers", None, "Initial state of the [physical] plant, mapped through "
                        "its transform (chart checked)."),
        "xf": ("list of numbers or \"free\"", None, "Fixed final state; \"free\" components are left free."),
        "terminal": ("list of expressions", "[]", "Terminal constraints h(T, x(T)) = 0; names: the "
                     "states, t (the final time), params."),
    },
    "cost": {
        "Q": ("diagonal list or matrix", "zero", "State weight of L = 1/2 (x - x_ref)'Q(x - x_ref) + "
              "1/2 (u - u_ref)'R(u - u_ref) (symmetric, positive semidefinite)."),
        "R": ("diagonal list or matrix", None, "Input weight; positive definite unless every input is bounded."),
        "terminal": ("\"none\", \"riccati\", diagonal list or matrix", '"none"', "Terminal weight S of "
                     "1/2 x(T)'S x(T); \"riccati\" (tracking problems): S from the differential Riccati equation."),
        "time": ("number >= 0", "0", "Minimum time: J gets + time * tf (free final time only)."),
        "x_ref": ("list of numbers or expressions of t", "zero", "State target in L (not for tracking problems)."),
        "u_ref": ("list of numbers or expressions of t", "zero", "Input target in L (not for tracking problems)."),
        "lagrange": ("expression", None, "Added to L: any expression of t, the states and inputs."),
        "mayer": ("expression", None, "Added to J: any expression of t (= T) and the states at T."),
    },
    "constraints": {
        "path": ("list of expressions", "[]", "g(t, x, u) <= 0 at every collocation point."),
        "names": ("list of strings", '"path[i]"', "Names of the path constraints, one per constraint."),
    },
    "guess": {
        "x": ("list of expressions of s", None, "Initial guess of the states, s = (t - t0)/(tf - t0)."),
        "u": ("list of expressions of s", None, "Initial guess of the inputs."),
    },
    "reference": {
        "u": ("list of expressions of t", None, "The reference inputs u_d(t), one per input."),
        "x0": ("list of numbers", "zero", "The reference's initial state x_d(t0)."),
    },
    "bounds": {
        "u_min": ("list of numbers or \"-inf\"", "no bound", "Lower bounds of the inputs."),
        "u_max": ("list of numbers or \"inf\"", "no bound", "Upper bounds of the inputs."),
        "x_min": ("list of numbers or \"-inf\"", "no bound", "Lower bounds of the states."),
        "x_max": ("list of numbers or \"inf\"", "no bound", "Upper bounds of the states."),
    },
    "mesh": {
        "N": ("integer", "the preset's", "Number of mesh intervals (1 to 100000, MAX_INTERVALS)."),
        "degree": ("integer", "the preset's", "Collocation points per interval (1 to 9)."),
        "scheme": ("string", "the preset's", "Collocation points: \"radau\" or \"legendre\"."),
        "grid": ("list of numbers", "uniform", "Normalised mesh breakpoints 0 = s_0 < ... < s_N = 1."),
        "grid_file": ("string", None, "A file of normalised breakpoints (white space or commas), relative "
                      "to the problem file; not with grid."),
        "refine": ("boolean", "the preset's", "Adaptive mesh refinement: intervals above the tolerance are split."),
        "tolerance": ("number", "the preset's", "The mesh error estimate an \"optimal\" status requires."),
        "max_rounds": ("integer", "the preset's", "Refinement rounds at most."),
        "max_intervals": ("integer", "the preset's", "Mesh intervals at most during refinement."),
    },
    "simulation": {
        "integrator": ("string", None, "\"adaptive\" (CVODES with located events) or \"fixed\" (fixed-step "
                       "sampled data: zero-order hold, RK4 plant, Euler observers)."),
        "h": ("number", None, "Step of the fixed-step loop (s): at most a tenth of the horizon, dividing it."),
        "open_loop_until": ("number", None, "u = 0 before this time while the observers run."),
        "output_dt": ("number", None, "Output grid of the fixed-step loop (s)."),
        "divergence_limit": ("number", None, "A run whose state or input exceeds it stops as \"diverged\"."),
        "optimum_until": ("number", None, "The optimum is solved on [t0, optimum_until] and the laws are "
                          "costed there (default: tf)."),
    },
    "output_reference": {
        "state": ("string", None, "The tracked state's name."),
        "rate": ("string", None, "The name of the state that is its time derivative."),
        "type": ("string", None, "\"levels\" or \"sine\"."),
        "levels": ("list of numbers", None, "levels: the levels y_0, ..., y_n."),
        "times": ("list of numbers", None, "levels: the switch times t_1 < ... < t_n (one fewer than the levels)."),
        "transition": ("number >= 0", None, "levels: duration of the quintic smoothstep transitions (0: steps)."),
        "amplitude": ("number", None, "sine: the amplitude A."),
        "omega": ("number > 0", None, "sine: the angular frequency."),
        "start": ("number", "0", "sine: the start time t_s."),
        "fade": ("number >= 0", None, "sine: the fade-in duration T_f (0: switched on at t_s)."),
        "offset": ("number", "0", "sine: the offset added to the sine."),
    },
}


# ---------------------------------------------------------------------------------------
# Loading and overrides
# ---------------------------------------------------------------------------------------
def load_problem(name_or_path, overrides=None):
    """Load, override and validate a problem.

    Parameters
    ----------
    name_or_path : str or path-like or dict
        A built-in problem name (see ``ocp-chained list``), a path to a TOML file, or an
        already parsed problem dictionary.
    overrides : dict, optional
        Dotted key -> value, applied before validation, e.g.
        ``{"horizon.tf": 3, "boundary.xf": [0, 0, 2.5]}``.

    Returns
    -------
    Problem

    Raises
    ------
    TypeError
        ``name_or_path`` neither a string, a path nor a dict (the message names it).
    ProblemError
        With a message that names the offending field (``overrides`` for overrides that
        are not a dict).
    """
    if not isinstance(name_or_path, (str, os.PathLike, dict)):
        raise TypeError(f"name_or_path: expected a built-in problem name, a path or a dict, got {describe(name_or_path)}")
    if overrides is not None and not isinstance(overrides, dict):
        raise ProblemError("overrides", f"expected a dict of dotted key -> value, got {type(overrides).__name__}")
    overrides = python_values(overrides or {})
    if isinstance(name_or_path, dict):
        name_or_path = python_values(name_or_path)
        _check_depth(name_or_path, "problem")
        data, default, source = copy.deepcopy(name_or_path), "problem", None
    else:
        path = _resolve(name_or_path)
        text = read_input_text(path, str(path), MAX_FILE_BYTES, error=ProblemError)
        try:
            if path.suffix == ".json":  # a resolved problem saved by `ocp-chained show`
                data = json.loads(text)
                if not isinstance(data, dict):
                    raise ProblemError(str(path), "expected a JSON object (a problem)")
            else:
                data = tomllib.loads(text)
        except json.JSONDecodeError as exc:
            raise ProblemError(str(path), f"not valid JSON: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ProblemError(str(path), f"not valid TOML: {exc}") from None
        except RecursionError:
            raise ProblemError(str(path), f"nested more than {MAX_DEPTH} levels deep") from None
        _check_depth(data, str(path))
        default, source = path.stem, path
    data = apply_overrides(data, overrides or {})
    name = data.get("name", default)  # after the overrides: --set name=... counts
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise ProblemError("name", f"expected a non-empty string of at most 200 characters, got {name!r}")
    return Problem(data, name=name, source=source)


MAX_INTERVALS = 100000
"""Most mesh intervals of any solve (``mesh.N``, ``mesh.grid``, refinement)."""
MAX_STEPS = 1e8
"""Most steps of a fixed-step (sampled-data) simulation."""
MAX_TRACKING_HORIZON = 1e5
"""Longest horizon ``tf - t0`` of a tracking problem (its reference is integrated over it)."""
MAX_FILE_BYTES = MAX_INPUT_BYTES
"""Largest problem file (1 MiB: every input file's limit, :data:`ocp_chained.io.MAX_INPUT_BYTES`)."""
MAX_DEPTH = 32
"""Deepest nesting of tables and lists in a problem (and in a ``--set`` value)."""


def _check_depth(value, field):
    """Reject data nested deeper than :data:`MAX_DEPTH` (iteratively: no recursion limit)."""
    stack = [(value, 0)]
    while stack:
        node, level = stack.pop()
        if level > MAX_DEPTH:
            raise ProblemError(field, f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(node, dict):
            stack.extend((v, level + 1) for v in node.values())
        elif isinstance(node, (list, tuple)):
            stack.extend((v, level + 1) for v in node)


def _resolve(name_or_path):
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in (".toml", ".json") or path.parent != Path(".") or path.is_file():
        if not path.is_file():
            raise ProblemError("PROBLEM", f"no such problem file {text!r}")
        return path
    builtin = builtin_path("problems", text)
    if builtin is None:
        raise ProblemError("PROBLEM", f"unknown problem {text!r}; built-in problems are "
                           f"{sorted(builtin_names('problems'))} (or give a path to a .toml file)")
    return builtin


def apply_overrides(data, overrides):
    """Return a copy of ``data`` with dotted-key ``overrides`` applied.

    Intermediate tables are created as needed; setting a key inside a non-table value is
    an error naming the key.
    """
    data = copy.deepcopy(data)
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ProblemError(repr(key), "override keys must be dotted strings such as 'horizon.tf'")
        _check_depth(value, key)
        parts = key.split(".")
        if not key or any(not p for p in parts):
            raise ProblemError(key, "expected a dotted key such as horizon.tf")
        node = data
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ProblemError(".".join(parts[:i + 1]), "is a value, not a table; cannot set "
                                   f"{key!r} inside it")
            node = child
        node[parts[-1]] = copy.deepcopy(value)
    return data


# ---------------------------------------------------------------------------------------
# Field validators
# ---------------------------------------------------------------------------------------
def _check_keys(data, table):
    if not isinstance(data, dict):
        raise ProblemError(table or "problem", f"expected a table, got {type(data).__name__}")
    schema = _SCHEMA[table]
    prefix = f"{table}." if table else ""
    for key in data:
        if key not in schema:
            raise ProblemError(prefix + key, f"unknown key; expected one of {sorted(schema)}")
    for key, required in schema.items():
        if required and key not in data:
            raise ProblemError(prefix + key, "missing required key")


def _number(value, field, allow_inf=False):
    if allow_inf and isinstance(value, str) and value.strip() in ("inf", "+inf", "-inf"):
        value = float(value)
    if isinstance(value, float) and math.isinf(value) and allow_inf:
        return value
    return expressions.constant(value, field)


def _vector(value, n, field, allow_inf=False):
    if not isinstance(value, (list, tuple)):
        raise ProblemError(field, f"expected a list of {n} numbers, got {value!r}")
    if len(value) != n:
        raise ProblemError(field, f"expected {n} entries (the dimension), got {len(value)}")
    return np.array([_number(v, f"{field}[{i}]", allow_inf) for i, v in enumerate(value)])


def _weight(value, n, field, definite):
    """A diagonal list or a full n x n matrix; symmetric and semi-/definite."""
    if isinstance(value, (list, tuple)) and value and all(isinstance(r, (list, tuple)) for r in value):
        if len(value) != n or any(len(r) != n for r in value):
            raise ProblemError(field, f"expected a {n}x{n} matrix or a diagonal list of {n} numbers")
        M = np.array([[_number(v, f"{field}[{i}][{j}]") for j, v in enumerate(r)]
                      for i, r in enumerate(value)])
    else:
        M = np.diag(_vector(value, n, field))
    scale = float(np.abs(M).max()) if M.size else 0.0
    if np.abs(M - M.T).max(initial=0.0) > 1e-12 * scale:
        raise ProblemError(field, "must be symmetric")
    lam = np.linalg.eigvalsh(M).min() if n else 0.0
    if definite and (scale == 0.0 or lam <= 1e-12 * scale):
        raise ProblemError(field, f"must be positive definite (smallest eigenvalue {lam:.3g})")
    if not definite and lam < -1e-12 * scale:
        raise ProblemError(field, f"must be positive semidefinite (smallest eigenvalue {lam:.3g})")
    return M


def _final_state(value, n):
    """``boundary.xf``: numbers, or ``"free"`` for a component left free (NaN in the array)."""
    if not isinstance(value, (list, tuple)):
        raise ProblemError("boundary.xf", f"expected a list of {n} numbers or \"free\", got {value!r}")
    if len(value) != n:
        raise ProblemError("boundary.xf", f"expected {n} entries (the dimension), got {len(value)}")
    xf = np.array([math.nan if v == "free" else _number(v, f"boundary.xf[{i}]") for i, v in enumerate(value)])
    return None if np.all(np.isnan(xf)) else xf


def _expression_text(value, field):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    if not isinstance(value, str):
        raise ProblemError(field, f"expected an expression string, got {value!r}")
    return value


def _expression_list(value, field):
    if not isinstance(value, (list, tuple)):
        raise ProblemError(field, f"expected a list of expression strings, got {value!r}")
    return [_expression_text(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _reference_vector(value, n, field):
    """``cost.x_ref`` / ``u_ref``: ``n`` numbers or expression strings of ``t``."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ProblemError(field, f"expected a list of {n} numbers or expression strings of t")
    return [_expression_text(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _path_names(value, n):
    if value is None:
        return tuple(f"path[{i}]" for i in range(n))
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(isinstance(v, str) for v in value):
        raise ProblemError("constraints.names", f"expected a list of {n} names (one per path constraint)")
    return tuple(value)


def _mesh_grid(grid, grid_file, source):
    """Normalised mesh breakpoints ``0 = s_0 < ... < s_N = 1`` from ``grid`` or ``grid_file``."""
    if grid is not None and grid_file is not None:
        raise ProblemError("mesh.grid", "give mesh.grid or mesh.grid_file, not both")
    field = "mesh.grid"
    if grid_file is not None:
        field = "mesh.grid_file"
        if not isinstance(grid_file, str):
            raise ProblemError(field, f"expected a file name, got {grid_file!r}")
        path = Path(grid_file)
        if not path.is_absolute() and source is not None:
            path = Path(source).parent / path
        text = read_input_text(path, field, error=ProblemError)
        try:  # numbers separated by white space or commas; nothing is evaluated
            grid = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            raise ProblemError(field, f"{str(path)!r} must hold numbers separated by white space or commas") from None
    if grid is None:
        return None
    if not isinstance(grid, (list, tuple)) or len(grid) < 2:
        raise ProblemError(field, "expected at least two normalised breakpoints from 0 to 1")
    if len(grid) > MAX_INTERVALS + 1:
        raise ProblemError(field, f"at most {MAX_INTERVALS} intervals, got {len(grid) - 1}")
    s = np.array([_number(v, f"{field}[{i}]") for i, v in enumerate(grid)])
    if s[0] != 0.0 or s[-1] != 1.0 or np.any(np.diff(s) <= 0):
        raise ProblemError(field, "breakpoints must increase strictly from 0 to 1 (normalised time)")
    return s


def _factory_params(kind, params, field):
    """Check ``params`` against the model factory's signature."""
    if not isinstance(params, dict):
        raise ProblemError(field, f"expected a table of parameters, got {params!r}")
    if kind == "custom":  # named constants of the dynamics, checked by the custom factory
        return params
    allowed = list(inspect.signature(model_factory(kind)).parameters)
    for key in params:
        if key not in allowed:
            raise ProblemError(f"{field}.{key}", f"unknown parameter of model {kind!r}; "
                               f"expected one of {allowed}")
    out = {}
    for key, value in params.items():
        if isinstance(value, list):  # structural parameters such as chain lengths
            out[key] = value
        elif isinstance(value, int) and not isinstance(value, bool):
            out[key] = value
        else:
            out[key] = _number(value, f"{field}.{key}")
    return out


def _build_model(table, field):
    kind = table["kind"]
    if is_module_kind(kind):  # a user module: code, only if allowed
        try:
            resolve_module_kind(kind, model_kinds, register_plugin)
        except ValueError as exc:
            raise ProblemError(f"{field}.kind", str(exc)) from None
    if not isinstance(kind, str) or kind not in model_kinds():
        raise ProblemError(f"{field}.kind", f"unknown model kind {kind!r}; expected one of {model_kinds()}")
    params = _factory_params(kind, table.get("params", {}), f"{field}.params")
    extra = {k: table[k] for k in _CUSTOM_KEYS if k in table}
    if kind == "custom":
        for key in ("states", "inputs", "dynamics"):
            if key not in table:
                raise ProblemError(f"{field}.{key}", "missing required key for a custom model")
    elif extra:
        raise ProblemError(f"{field}.{next(iter(extra))}", "only a custom model takes this key")
    try:
        if kind == "custom":
            return get_model(kind, params=params, **extra)
        return get_model(kind, **params)
    except ValueError as exc:  # factories name their field; make it this table's
        field_, sep, message = str(exc).partition(": ")
        if not sep or not re.fullmatch(r"[A-Za-z_][\w.\[\]]*", field_):  # a message naming no field: kept whole
            field_, message = field, str(exc) or type(exc).__name__
        if not field_.startswith(field):
            field_ = field + field_[len("model"):] if field_.startswith("model") else field
        tail = field_[len(field) + 1:]
        if tail in params:  # a parameter's own check: name it where the file has it
            field_ = f"{field}.params.{tail}"
        raise ProblemError(field_, message) from None


def _dumps(value, level):
    pad = "  " * (level + 1)
    if isinstance(value, dict) and value:
        items = [f"{pad}{json.dumps(k)}: {_dumps(v, level + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * level + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value) and \
            not all(isinstance(v, list) and not any(isinstance(w, (dict, list)) for w in v) for v in value):
        return "[\n" + ",\n".join(pad + _dumps(v, level + 1) for v in value) + "\n" + "  " * level + "]"
    return json.dumps(value)


# ---------------------------------------------------------------------------------------
# The Problem object
# ---------------------------------------------------------------------------------------
class Problem:
    """A validated optimal-control problem.

    Parameters
    ----------
    data : dict
        The problem dictionary (as parsed from TOML, overrides applied).
    name : str, optional
        A short name (the file stem for a file).
    source : path-like, optional
        Where the data came from.

    Attributes
    ----------
    name : str
    model : Model
        The model whose state (or tracking error) is ``x``.
    physical : Model or None
        A physical plant with a transform into ``model``'s coordinates, for simulation.
    reference : Reference or None
        The reference of a tracking problem.
    error : str or None
        The tracking-error definition (``"group"`` or ``"conventional"``).
    t0, tf : float
    x0 : ndarray
        Initial state (tracking error for tracking problems).
    xf : ndarray or None
        Fixed final state, if any.
    Q, R : ndarray
        Running weights; ``S`` the terminal weight (``None`` without terminal cost).
    terminal : str
        ``"none"``, ``"matrix"`` or ``"riccati"`` (S from the differential Riccati equation).
    u_min, u_max, x_min, x_max : ndarray
        Bounds, ``±inf`` where absent.
    mesh : dict
        Overrides of the solver preset's mesh (``N``, ``degree``, ``scheme``).
    uncertainty : dict or None
        The ``[uncertainty]`` table, validated: parameter ranges ``[min, max]`` (and growth
        coefficients) that a robust law may use; the true values stay in ``model.params``
        (or ``[physical]``), which robust laws never read.
    dynamics : casadi.Function
        ``(t, x, u, xd) -> x'``, the OCP dynamics (``xd`` is the reference state; it has
        zero length for a regulation problem).
    data : dict
        The fully resolved problem, defaults included (what ``ocp-chained show`` prints).
    output_reference : OutputReference or None
        ``[output_reference]``: y_r(t) for one state (:mod:`ocp_chained.signals`); the state
        ``x`` is then the error state (plant state minus ``(y_r, y_r')`` in those entries).
    simulation : dict
        ``[simulation]`` with defaults (``integrator`` "adaptive" or "fixed", ``h``,
        ``open_loop_until``, ``output_dt``, ``divergence_limit``, ``optimum_until``).
    source_data : dict
        The problem dictionary as given (overrides applied), e.g. to re-load it on another horizon.
    """

    def __init__(self, data, name="problem", source=None):
        self.name = str(name)
        self.source = None if source is None else str(source)
        try:
            self._validate(data)
        except ProblemError:
            raise
        except ValueError as exc:  # expression and model errors name their field first
            field, _, message = str(exc).partition(": ")
            raise ProblemError(field, message) from None

    def _validate(self, data):
        _check_keys(data, "")
        description = data.get("description", "")
        if not isinstance(description, str) or len(description) > 10000:
            raise ProblemError("description", f"expected a string of at most 10000 characters, got {description!r:.60}")
        self.description = description
        for table in ("model", "horizon", "boundary", "cost", "reference", "physical", "bounds", "mesh",
                      "constraints", "guess"):
            if table in data:
                _check_keys(data[table], table)
        self.model = _build_model(data["model"], "model")
        self.physical = None
        if "physical" in data:
            self.physical = _build_model(data["physical"], "physical")
            tr = self.physical.transform
            if tr is None or tr.target != self.model.kind or \
                    tr.state.size1_out(0) != self.model.nx:
                raise ProblemError("physical.kind", f"model {self.physical.kind!r} has no transform "
                                   f"into the {self.model.kind!r} model of dimension {self.model.nx}")
        nx, nu = self.model.nx, self.model.nu

        self._horizon(data["horizon"], tracking="reference" in data)

        self.reference = None
        self.error = None
        ref = data.get("reference")
        if ref is not None:
            err = data["model"].get("error", self.model.error_kinds[0])
            if err not in self.model.error_kinds:
                raise ProblemError("model.error", f"expected one of {list(self.model.error_kinds)}, got {err!r}")
            self.error = err
            u_exprs = ref["u"]
            if not isinstance(u_exprs, list) or len(u_exprs) != nu:
                raise ProblemError("reference.u", f"expected a list of {nu} expression strings of t "
                                   f"(one per input), got {u_exprs!r}")
            u_exprs = [str(e) if isinstance(e, (int, float)) and not isinstance(e, bool) else e
                       for e in u_exprs]
            if not all(isinstance(e, str) for e in u_exprs):
                raise ProblemError("reference.u", "expected expression strings of t")
            xd0 = _vector(ref.get("x0", [0.0] * nx), nx, "reference.x0")
            self.reference = Reference(self.model, u_exprs, xd0, self.t0, chunk=self.tf - self.t0)
        elif "error" in data["model"]:
            raise ProblemError("model.error", "only a tracking problem (with a [reference] table) takes this key")

        b = data["boundary"]
        self.x0 = self._initial_state(b)
        self.xf = _final_state(b["xf"], nx) if "xf" in b else None
        self._terminal_texts = _expression_list(b.get("terminal", []), "boundary.terminal")

        c = data["cost"]
        self.Q = _weight(c.get("Q", [0.0] * nx), nx, "cost.Q", definite=False)
        self.R = _weight(c["R"], nu, "cost.R", definite=False)
        term = c.get("terminal", "none")
        if isinstance(term, str):
            if term not in ("none", "riccati"):
                raise ProblemError("cost.terminal", f"expected \"none\", \"riccati\", a diagonal list "
                                   f"or a {nx}x{nx} matrix, got {term!r}")
            self.terminal, self.S = term, None
            if term == "riccati" and self.reference is None:
                raise ProblemError("cost.terminal", "\"riccati\" needs a tracking problem")
        else:
            self.terminal, self.S = "matrix", _weight(term, nx, "cost.terminal", definite=False)
        fixed = [] if self.xf is None else [i for i in range(nx) if not np.isnan(self.xf[i])]
        if fixed and (self.terminal == "riccati" or (self.S is not None and np.any(self.S[np.ix_(fixed, fixed)] != 0))):
            # x(T) is fixed there: 1/2 x(T)'S x(T) would only add a constant to J*
            raise ProblemError("cost.terminal", f"weights the final-state component(s) {fixed} that boundary.xf "
                               "fixes (there it only adds the constant 1/2 xf'S xf to J); weight only the "
                               "components boundary.xf leaves \"free\", or drop boundary.xf")
        self.time_weight = _number(c.get("time", 0.0), "cost.time")
        if self.time_weight < 0:
            raise ProblemError("cost.time", f"must be >= 0 (a weight on the final time), got {self.time_weight:g}")
        if self.time_weight and not self.free_time:
            raise ProblemError("cost.time", "only a free final time (horizon.tf = \"free\") takes a time weight")
        self._ref_texts = {key: _reference_vector(c[key], n, f"cost.{key}")
                           for key, n in (("x_ref", nx), ("u_ref", nu)) if key in c}
        self._lagrange_text = _expression_text(c["lagrange"], "cost.lagrange") if "lagrange" in c else None
        self._mayer_text = _expression_text(c["mayer"], "cost.mayer") if "mayer" in c else None
        if self.is_tracking and (self._ref_texts or self._lagrange_text or self._mayer_text):
            key = next(k for k in ("x_ref", "u_ref", "lagrange", "mayer") if k in c)
            raise ProblemError(f"cost.{key}", "a tracking problem's cost is quadratic in the error; "
                               "general costs are for problems without [reference]")
        con = data.get("constraints", {})
        self._path_texts = _expression_list(con.get("path", []), "constraints.path")
        self.path_names = _path_names(con.get("names"), len(self._path_texts))
        laws = data.get("laws", {})  # [laws.NAME]: a law's parameters (checked against it by laws.law_params)
        if not isinstance(laws, dict) or not all(isinstance(v, dict) for v in laws.values()):
            raise ProblemError("laws", "expected tables [laws.NAME] of law parameters, e.g. [laws.backstepping] k1 = 3")
        self.law_params = copy.deepcopy(laws)
        gs = data.get("guess", {})
        self._guess_texts = {key: _reference_vector(gs[key], n, f"guess.{key}")
                             for key, n in (("x", nx), ("u", nu)) if key in gs}
        self.guess_keys = tuple(self._guess_texts)

        bd = data.get("bounds", {})
        self.u_min = _vector(bd.get("u_min", [-math.inf] * nu), nu, "bounds.u_min", allow_inf=True)
        self.u_max = _vector(bd.get("u_max", [math.inf] * nu), nu, "bounds.u_max", allow_inf=True)
        self.x_min = _vector(bd.get("x_min", [-math.inf] * nx), nx, "bounds.x_min", allow_inf=True)
        self.x_max = _vector(bd.get("x_max", [math.inf] * nx), nx, "bounds.x_max", allow_inf=True)
        for lo, hi, key in ((self.u_min, self.u_max, "u"), (self.x_min, self.x_max, "x")):
            if np.any(lo == math.inf) or np.any(hi == -math.inf):  # only "no bound" is infinite
                bad = f"{key}_min" if np.any(lo == math.inf) else f"{key}_max"
                raise ProblemError(f"bounds.{bad}", "an infinite bound means \"no bound\": -inf for a "
                                   "lower bound, inf for an upper bound")
            if np.any(lo > hi):
                raise ProblemError(f"bounds.{key}_max", f"must be >= bounds.{key}_min entrywise")
        self._check_initial()
        if np.linalg.eigvalsh(self.R).min() <= 1e-12 * np.abs(self.R).max() and \
                not (np.all(np.isfinite(self.u_min)) and np.all(np.isfinite(self.u_max))):
            raise ProblemError("cost.R", "must be positive definite unless every input is bounded "
                               "(finite bounds.u_min and bounds.u_max)")

        self.mesh = dict(data.get("mesh", {}))
        if "N" in self.mesh and (not isinstance(self.mesh["N"], int) or isinstance(self.mesh["N"], bool)
                                 or not 1 <= self.mesh["N"] <= MAX_INTERVALS):
            raise ProblemError("mesh.N", f"expected an integer from 1 to {MAX_INTERVALS}, got {self.mesh['N']!r}")
        if "degree" in self.mesh and (not isinstance(self.mesh["degree"], int)
                                      or isinstance(self.mesh["degree"], bool)
                                      or not 1 <= self.mesh["degree"] <= 9):
            raise ProblemError("mesh.degree", f"expected an integer from 1 to 9, got {self.mesh['degree']!r}")
        if "scheme" in self.mesh and self.mesh["scheme"] not in SCHEMES:
            raise ProblemError("mesh.scheme", f"expected one of {list(SCHEMES)}, got {self.mesh['scheme']!r}")
        self.grid = _mesh_grid(self.mesh.pop("grid", None), self.mesh.pop("grid_file", None), self.source)
        self.ipopt = check_ipopt_options(data.get("ipopt", {}), "ipopt.")

        # [uncertainty]: the parameter box a robust law may use (the truth stays in the plant)
        self.uncertainty = None
        if "uncertainty" in data:
            plant = self.physical if self.physical is not None else self.model
            self.uncertainty = validate_uncertainty(plant, data["uncertainty"])

        # [output_reference]: y_r(t) for one state; the OCP state is then the error state
        self.output_reference = None
        if "output_reference" in data:
            if self.reference is not None:
                raise ProblemError("output_reference", "a problem takes [reference] or [output_reference], not both")
            if not isinstance(data["output_reference"], dict):
                raise ProblemError("output_reference", "expected a table")
            self.output_reference = signals.validate(data["output_reference"], self.model)
        self.simulation = self._simulation(data.get("simulation", {}))
        self.source_data = copy.deepcopy(data)  # as given (overrides applied): see with_overrides

        self.dynamics = self._build_dynamics()
        self._build_cost()
        self._check_finite()
        self.data = self._resolved(data)

    # -- symbolic pieces -------------------------------------------------------------------
    @property
    def nx(self):
        return self.model.nx

    @property
    def nu(self):
        return self.model.nu

    @property
    def nxd(self):
        """Length of the reference-state argument of :attr:`dynamics`."""
        return 0 if self.reference is None else self.nx

    @property
    def state_names(self):
        """State names: the model's, with the paper's suffix ``e`` for the group error."""
        if self.reference is not None and self.error == "group":
            return tuple(n + "e" for n in self.model.states)
        return self.model.states

    @property
    def input_names(self):
        return tuple(f"v{i + 1}" for i in range(self.nu)) if self.reference is not None else self.model.inputs

    @property
    def is_tracking(self):
        return self.reference is not None

    @property
    def uses_reference_state(self):
        """Whether the dynamics depend on the reference state ``xd`` (not just on ``ud(t)``)."""
        return self._uses_xd

    def _build_dynamics(self):
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        xd = ca.SX.sym("xd", self.nxd)
        if self.output_reference is not None:  # error state x = plant state - offset(t)
            off, off_dot = self.output_reference.offset(t)
            rhs = self.model.f(t, x + off, u) - off_dot
        elif self.reference is None:
            rhs = self.model.f(t, x, u)
        else:
            rhs = self.model.error_system(self.error)(t, x, u, xd, self.reference.ud_sx(t))
        self._uses_xd = self.nxd > 0 and bool(ca.depends_on(rhs, xd))
        return ca.Function("f", [t, x, u, xd], [rhs], ["t", "x", "u", "xd"], ["xdot"])

    def _horizon(self, h, tracking):
        """``[horizon]``: ``t0``, and ``tf`` a number or ``"free"`` with ``tf_bounds``/``tf_guess``."""
        self.t0 = _number(h.get("t0", 0.0), "horizon.t0")
        self.free_time = h["tf"] == "free"
        self.tf_bounds = None
        if not self.free_time:
            for key in ("tf_bounds", "tf_guess"):
                if key in h:
                    raise ProblemError(f"horizon.{key}", "only a free final time (horizon.tf = \"free\") takes this key")
            self.tf = _number(h["tf"], "horizon.tf")
            if not self.tf > self.t0:
                raise ProblemError("horizon.tf", f"must be greater than horizon.t0 = {self.t0:g}, got {self.tf:g}")
            if tracking and self.tf - self.t0 > MAX_TRACKING_HORIZON:  # the reference is integrated over it
                raise ProblemError("horizon.tf", f"a tracking horizon may span at most {MAX_TRACKING_HORIZON:g} "
                                   f"time units (the reference is integrated over it), got {self.tf - self.t0:g}")
            return
        if tracking:
            raise ProblemError("horizon.tf", "a free final time needs a problem without [reference] "
                               "(the reference is sampled on a fixed horizon)")
        if "tf_bounds" not in h:
            raise ProblemError("horizon.tf_bounds", "a free final time needs bounds [lo, hi] with t0 < lo < hi")
        lo, hi = _vector(h["tf_bounds"], 2, "horizon.tf_bounds")
        if not self.t0 < lo < hi:
            raise ProblemError("horizon.tf_bounds", f"expected [lo, hi] with t0 = {self.t0:g} < lo < hi, "
                               f"got [{lo:g}, {hi:g}]")
        self.tf_bounds = (float(lo), float(hi))
        self.tf = _number(h["tf_guess"], "horizon.tf_guess") if "tf_guess" in h else 0.5 * (lo + hi)
        if not lo <= self.tf <= hi:
            raise ProblemError("horizon.tf_guess", f"must lie in horizon.tf_bounds [{lo:g}, {hi:g}], got {self.tf:g}")

    def _build_cost(self):
        """CasADi Functions of the cost, terminal and path constraints (built once)."""
        nx, nu = self.nx, self.nu
        t, T = ca.SX.sym("t"), ca.SX.sym("T")
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        consts = {k: ca.SX(v) for k, v in self.model.params.items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool)}
        names = {**consts, **{n: x[i] for i, n in enumerate(self.state_names)},
                 **{n: u[i] for i, n in enumerate(self.input_names)}}
        clash = {"t"} & set(names)
        if clash:
            raise ProblemError("model", "a state, input or parameter named 't' clashes with time in cost expressions")
        symbols = {"t": t, **names}
        refs = {key: expressions.compile_expressions(texts, {"t": t, **consts}, f"cost.{key}")
                for key, texts in self._ref_texts.items()}
        ex = x - refs["x_ref"] if "x_ref" in refs else x
        self._x_ref = ca.Function("x_ref", [t], [refs.get("x_ref", ca.SX.zeros(nx))], ["t"], ["x_ref"])
        self._u_ref = ca.Function("u_ref", [t], [refs.get("u_ref", ca.SX.zeros(nu))], ["t"], ["u_ref"])
        eu = u - refs["u_ref"] if "u_ref" in refs else u
        L = 0.5 * (ca.bilin(ca.DM(self.Q), ex, ex) + ca.bilin(ca.DM(self.R), eu, eu))
        self.general_lagrange = self._lagrange_text is not None
        if self.general_lagrange:
            L = L + expressions.compile_expression(self._lagrange_text, symbols, "cost.lagrange")
        self.lagrange = ca.Function("L", [t, x, u], [L], ["t", "x", "u"], ["L"])
        end = {"t": T, **{n: x[i] for i, n in enumerate(self.state_names)}, **consts}
        self.mayer = None
        if self._mayer_text is not None:
            phi = expressions.compile_expression(self._mayer_text, end, "cost.mayer")
            self.mayer = ca.Function("mayer", [T, x], [phi], ["T", "x"], ["phi"])
        self.terminal_constraints = None
        if self._terminal_texts:
            h = expressions.compile_expressions(self._terminal_texts, end, "boundary.terminal")
            self.terminal_constraints = ca.Function("terminal", [T, x], [h], ["T", "x"], ["h"])
        self.guess = None
        if self._guess_texts:  # initial guess of the solver, expressions of s = (t - t0)/(tf - t0)
            sn = ca.SX.sym("s")
            parts = {key: expressions.compile_expressions(texts, {"s": sn, **consts}, f"guess.{key}")
                     for key, texts in self._guess_texts.items()}
            self.guess = ca.Function("guess", [sn], [parts.get("x", ca.SX(0, 1)), parts.get("u", ca.SX(0, 1))],
                                     ["s"], ["x", "u"])
        self.path = None
        if self._path_texts:
            g = expressions.compile_expressions(self._path_texts, symbols, "constraints.path")
            self.path = ca.Function("path", [t, x, u], [g], ["t", "x", "u"], ["g"])

    def _initial_state(self, b):
        """``x0`` from the ``[boundary]`` table's one initial-state key (in the problem's
        coordinates: through the error map and the physical transform where given so)."""
        nx = self.model.nx
        given = [k for k in INITIAL_KEYS if b.get(k) is not None]  # null: "not given" (--set K=null)
        if len(given) != 1:
            raise ProblemError(f"boundary.{given[0] if given else 'x0'}",
                               f"give exactly one of {', '.join('boundary.' + k for k in INITIAL_KEYS)}")
        key = given[0]
        field = f"boundary.{key}"
        if key == "x0":
            return _vector(b["x0"], nx, field)
        if key == "physical_x0":  # the physical plant's state, through its transform
            if self.physical is None:
                raise ProblemError(field, "needs a [physical] plant (its transform maps the state)")
            xp0 = _vector(b[key], self.physical.nx, field)
            off = self.physical.transform.off_chart(xp0)
            if off is not None:
                raise ProblemError(field, off)
            xm0 = np.array(self.physical.transform.state(xp0)).ravel()
        else:  # model_x0 (plant_x0: its former name): the model state before the error map
            xm0 = _vector(b[key], nx, field)
        if self.reference is None:
            if key != "physical_x0":
                raise ProblemError(field, "only a tracking problem takes this key (use boundary.x0)")
            return xm0
        return np.array(self.model.error_map(self.error)(xm0, self.reference.x0)).ravel()

    @property
    def sampled_data(self):
        """Whether the closed loop is the sampled-data one (``[simulation] integrator = "fixed"``:
        fixed-step, zero-order hold; its comparison is :mod:`ocp_chained.compare_sampled`)."""
        return self.simulation["integrator"] == "fixed"

    def memo(self, key, build):
        """``build()``, made once and kept on this problem under ``key``: for what the solver
        layers derive from a problem alone (its Riccati solution, the collocation's SX parts).
        A problem is not changed after loading; copies made by :meth:`with_initial` share
        what was kept before them (it does not depend on the initial state)."""
        kept = self.__dict__.setdefault("_memo", {})
        if key not in kept:
            kept[key] = build()
        return kept[key]

    def with_initial(self, overrides):
        """This problem with another initial state, validated at the cost of that alone.

        Parameters
        ----------
        overrides : dict
            Dotted keys of the initial state only: ``{"boundary.x0": [...]}`` (or
            ``boundary.model_x0`` / ``plant_x0`` / ``physical_x0``; ``None`` removes one).

        Returns
        -------
        Problem
            Equal to :meth:`with_overrides` of the same keys (which re-validates everything),
            sharing this problem's compiled model, reference and costs.

        Raises
        ------
        ProblemError
            Naming the field, as loading a problem file would.
        """
        bad = [k for k in overrides if not k.startswith("boundary.") or k.split(".", 1)[1] not in INITIAL_KEYS]
        if bad:
            raise ValueError(f"{bad[0]}: not an initial-state key (expected one of "
                             f"{', '.join('boundary.' + k for k in INITIAL_KEYS)})")
        data = apply_overrides(self.source_data, overrides)
        point = copy.copy(self)
        point.source_data = data
        point.x0 = point._initial_state(data["boundary"])
        point._check_initial()
        point._check_finite(initial_only=True)
        point.data = point._resolved(data)
        return point

    def _check_initial(self):
        for vec, key in ((self.x0, "x0"), (self.xf, "xf")):
            if vec is not None and (np.any(vec < self.x_min) or np.any(vec > self.x_max)):
                raise ProblemError(f"boundary.{key}", "lies outside bounds.x_min/x_max")

    def _check_finite(self, initial_only=False):
        """Evaluate the compiled expressions at x0, u = 0 and five times of the horizon: a
        non-finite value (``a/0``, ``log(-1)``) is bad input naming the expression. With
        ``initial_only`` (:meth:`with_initial`) the reference inputs, which do not depend on
        x0, are not evaluated again."""
        times, xd, fns = self.memo(("finite_check",), self._finite_check_parts)
        u0 = np.zeros((self.nu, times.size))
        custom = self.model.kind == "custom"
        if self.reference is not None and not initial_only:
            ud = np.asarray(fns["ud"](times.reshape(1, -1)))
            bad = np.argwhere(~np.isfinite(ud))
            if bad.size:
                raise ProblemError(f"reference.u[{bad[0][0]}]", f"is not finite at t = {times[bad[0][1]]:g}")
        T, x0 = times.reshape(1, -1), np.repeat(self.x0.reshape(-1, 1), times.size, axis=1)
        f = np.asarray(fns["dynamics"](T, x0, u0, xd))
        checks = [("cost.lagrange" if self.general_lagrange else "cost", np.asarray(fns["lagrange"](T, x0, u0)))]
        if self.path is not None:
            checks.append(("constraints.path", np.asarray(fns["path"](T, x0, u0))))
        for k, t in enumerate(times):  # (the first time at which something is not finite)
            bad = np.flatnonzero(~np.isfinite(f[:, k]))
            if bad.size:
                field = f"model.dynamics[{bad[0]}]" if custom else "boundary.x0"
                raise ProblemError(field, f"the dynamics are not finite at t = {t:g}, x = x0, u = 0")
            for field, value in checks:
                if not np.all(np.isfinite(value[:, k])):
                    bad = np.flatnonzero(~np.isfinite(value[:, k]))[0]
                    where = f"{field}[{bad}]" if field == "constraints.path" else field
                    raise ProblemError(where, f"is not finite at t = {t:g}, x = x0, u = 0")
        for field, fn in (("cost.mayer", self.mayer), ("boundary.terminal", self.terminal_constraints)):
            if fn is not None and not np.all(np.isfinite(np.array(fn(self.tf, self.x0)))):
                raise ProblemError(field, f"is not finite at t = {self.tf:g}, x = x0")

    def _finite_check_parts(self):
        """``(times, reference states (nxd, 5), mapped Functions)`` of :meth:`_check_finite`,
        which do not depend on x0 (made once, kept by :meth:`memo`)."""
        times = self.t0 + (self.tf - self.t0) * np.linspace(0.0, 1.0, 5)
        xd = self.reference_state(times).T if self.uses_reference_state else np.zeros((0, times.size))
        fns = {"dynamics": self.dynamics.map(times.size), "lagrange": self.lagrange.map(times.size)}
        if self.path is not None:
            fns["path"] = self.path.map(times.size)
        if self.reference is not None:
            ts = ca.SX.sym("t")
            fns["ud"] = ca.Function("ud", [ts], [self.reference.ud_sx(ts)]).map(times.size)
        return times, xd, fns

    @property
    def is_classic(self):
        """Whether the problem is the quadratic-cost, fixed-horizon form of the papers' eq. 4
        (no free time, partly free final state, general cost, terminal or path constraints)."""
        partial = self.xf is not None and bool(np.any(np.isnan(self.xf)))
        return not (self.free_time or partial or self._ref_texts or self.general_lagrange
                    or self.mayer is not None or self.terminal_constraints is not None or self.path is not None)

    def _simulation(self, table):
        """The ``[simulation]`` table with defaults (:data:`SIMULATION_DEFAULTS`), validated."""
        _check_keys(table, "simulation")
        sim = dict(SIMULATION_DEFAULTS)
        sim.update(table)
        if sim["integrator"] not in ("adaptive", "fixed"):
            raise ProblemError("simulation.integrator", f"expected \"adaptive\" or \"fixed\", got {sim['integrator']!r}")
        if sim["integrator"] == "adaptive":
            extra = [k for k in table if k != "integrator"]
            if extra:
                raise ProblemError(f"simulation.{extra[0]}", "only the fixed-step integrator takes this key")
            return sim
        span = self.tf - self.t0
        for key in ("h", "open_loop_until", "divergence_limit"):
            sim[key] = _number(sim[key], f"simulation.{key}")
        if not sim["h"] > 0:
            raise ProblemError("simulation.h", f"must be > 0, got {sim['h']:g}")
        if span / sim["h"] > MAX_STEPS:
            raise ProblemError("simulation.h", f"the horizon {span:g} would take more than {MAX_STEPS:.0e} steps "
                               f"of h = {sim['h']:g}")
        if sim["h"] > span / 10:
            raise ProblemError("simulation.h", f"must be at most a tenth of the horizon ({span / 10:g}), got {sim['h']:g}")
        if not 0 <= sim["open_loop_until"] - self.t0 < span:
            raise ProblemError("simulation.open_loop_until", f"expected a time in [t0, tf), got {sim['open_loop_until']:g}")
        if not sim["divergence_limit"] > 0:
            raise ProblemError("simulation.divergence_limit", f"must be > 0, got {sim['divergence_limit']:g}")
        sim["output_dt"] = _number(sim["output_dt"], "simulation.output_dt")
        if not 0 < sim["output_dt"] <= span / 10:
            raise ProblemError("simulation.output_dt", f"expected a time in (0, {span / 10:g}], got {sim['output_dt']:g}")
        if sim["optimum_until"] is not None:
            sim["optimum_until"] = _number(sim["optimum_until"], "simulation.optimum_until")
            if not self.t0 < sim["optimum_until"] <= self.tf:
                raise ProblemError("simulation.optimum_until", f"expected a time in (t0, tf], got {sim['optimum_until']:g}")
        if abs(round(span / sim["h"]) * sim["h"] - span) > 1e-9 * span:
            raise ProblemError("simulation.h", f"must divide the horizon {span:g} into whole steps, got {sim['h']:g}")
        return sim

    def state_target(self, t):
        """The state target ``cost.x_ref`` on the times ``t``: array ``(K, nx)`` (0 without one)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.array(self._x_ref.map(t.size)(t.reshape(1, -1))).T

    def input_target(self, t):
        """The input target ``cost.u_ref`` on the times ``t``: array ``(K, nu)`` (0 without one)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.array(self._u_ref.map(t.size)(t.reshape(1, -1))).T

    def running_cost(self, x, u, t=0.0):
        """The running cost ``L(t, x, u)``: ``1/2 (x - x_ref)'Q(x - x_ref) + 1/2 (u - u_ref)'R(u - u_ref)``
        plus ``cost.lagrange``, for casadi or numpy column vectors (:attr:`lagrange`)."""
        return self.lagrange(t, x, u)

    def reference_state(self, t):
        """Reference state at times ``t`` as an array ``(len(t), nxd)`` (zero width without one)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.reference is None:
            return np.zeros((t.size, 0))
        return self.reference.xd(t)

    # -- presentation ----------------------------------------------------------------------
    def _resolved(self, data):
        out = {"name": self.name, **{k: v for k, v in copy.deepcopy(data).items() if k != "name"}}
        m = out["model"]
        accepted = None if self.model.kind == "custom" else set(inspect.signature(model_factory(self.model.kind)).parameters)
        m["params"] = {k: v for k, v in self.model.params.items() if accepted is None or k in accepted}
        if self.error is not None:
            m["error"] = self.error
        if self.model.kind == "custom":  # the other kinds name their own (and take no such key)
            m["states"] = list(self.model.states)
            m["inputs"] = list(self.model.inputs)
        out["horizon"] = {"t0": self.t0, "tf": self.tf} if not self.free_time else \
            {"t0": self.t0, "tf": "free", "tf_bounds": list(self.tf_bounds), "tf_guess": self.tf}
        out["boundary"] = {"x0": self.x0.tolist()} | (
            {"xf": ["free" if np.isnan(v) else v for v in self.xf.tolist()]} if self.xf is not None else {}) | (
            {"terminal": list(self._terminal_texts)} if self._terminal_texts else {})
        out["cost"] = {"Q": self.Q.tolist(), "R": self.R.tolist(),
                       "terminal": self.S.tolist() if self.S is not None else self.terminal}
        out["cost"].update({k: v for k, v in self._ref_texts.items()})
        for key, text in (("lagrange", self._lagrange_text), ("mayer", self._mayer_text)):
            if text is not None:
                out["cost"][key] = text
        if self.time_weight:
            out["cost"]["time"] = self.time_weight
        if self._path_texts:
            out["constraints"] = {"path": list(self._path_texts), "names": list(self.path_names)}
        if self.reference is not None:
            out["reference"] = {"u": list(self.reference.u_exprs), "x0": self.reference.x0.tolist()}
        out["bounds"] = {k: [v if np.isfinite(v) else str(v) for v in getattr(self, k).tolist()]
                         for k in ("u_min", "u_max", "x_min", "x_max")}
        out["mesh"] = dict(self.mesh) | ({"grid": self.grid.tolist()} if self.grid is not None else {})
        if self.ipopt:
            out["ipopt"] = dict(self.ipopt)
        if self.uncertainty is not None:
            out["uncertainty"] = self.uncertainty
        if self.output_reference is not None:
            r = self.output_reference
            out["output_reference"] = {"state": self.model.states[r.state], "rate": self.model.states[r.rate],
                                       "type": r.kind, **r.params}
        if "simulation" in data:
            out["simulation"] = dict(self.simulation)
        return out

    def to_json(self):
        """The resolved problem as indented JSON text (lists of scalars on one line)."""
        return _dumps(self.data, 0)

    def with_overrides(self, overrides):
        """This problem loaded again with dotted-key ``overrides`` (other true parameters, a
        shorter horizon, ...): a new, validated :class:`Problem` of the same name and source."""
        return Problem(apply_overrides(self.source_data, overrides), name=self.name, source=self.source)

    def to_toml(self):
        """The resolved problem as TOML text: a problem file that loads back to the same problem."""
        return toml_writer.dumps(self.data)

    def __repr__(self):
        kind = "tracking" if self.is_tracking else "regulation"
        return (f"<Problem {self.name!r}: {self.model.kind} ({kind}), nx={self.nx}, nu={self.nu}, "
                f"t in [{self.t0:g}, {self.tf:g}]>")


class ProblemArgumentError(TypeError, ValueError):
    """A ``problem`` argument that is not a problem: a :class:`TypeError`, and also a
    :class:`ValueError`, which :func:`~ocp_chained.solve_optimal` raised for it before the
    door checks (kept for callers that catch that)."""


def as_problem(value, name="problem", loadable=False):
    """The door check of a problem argument.

    Parameters
    ----------
    value : object
        A :class:`Problem`; with ``loadable`` also a built-in name or a path, loaded with
        :func:`load_problem`.
    name : str, default "problem"
        The argument's name, which starts the message.
    loadable : bool, default False
        Accept names and paths (where the function's documentation says so).

    Returns
    -------
    Problem

    Raises
    ------
    TypeError
        ``"problem: expected a Problem ..., got <type>"`` (a :class:`ProblemArgumentError`).
    ProblemError
        For a name or path that does not load.
    """
    if isinstance(value, Problem):
        return value
    if loadable and isinstance(value, (str, os.PathLike)):
        return load_problem(value)
    what = "a Problem, a built-in name or a path" if loadable else "a Problem (ocp_chained.load_problem(...))"
    raise ProblemArgumentError(f"{name}: expected {what}, got {type(value).__name__}")
