"""Grid specifications of a sweep: swept keys, SPEC strings, the grid and its points.

A swept KEY is any dotted key that ``--set`` accepts (``boundary.x0``, ``model.params.p1``,
``horizon.tf``, ...) or one component of a list-valued key, ``boundary.x0[2]``. A SPEC is
parsed by a small grammar here (never evaluated as Python):

- a JSON list: ``[1, 2, 3]`` (for a whole-vector key, a list of lists);
- ``linspace(a, b, n)`` and ``logspace(a, b, n)`` (``10**a`` to ``10**b``), as numpy;
- ``random(n, seed=S, low=a, high=b)``: ``n`` independent uniform draws in ``[a, b)``;
- ``lhs(n, seed=S, low=a, high=b)``: a Latin hypercube sample: ``[a, b)`` cut into ``n``
  equal strata, one uniform draw in each, in a random order. Under ``combine="zip"``
  several ``lhs`` keys of the same ``n`` form a joint Latin hypercube (each key's order is
  drawn from ``(seed, key)``, so two keys with the same seed still get independent orders).

Numbers ``a``, ``b`` may be constant expressions (``-pi/2``; :func:`ocp_chained.expressions.constant`).
Several keys form the product grid (row-major: the last key varies fastest) or, with
``combine="zip"``, the element-wise zip (equal lengths required).
"""
from __future__ import annotations

import functools
import json
import math
import re
import zlib
from dataclasses import dataclass

import numpy as np

from ..expressions import constant
from ..problem import INITIAL_KEYS as _PROBLEM_INITIAL_KEYS

__all__ = ["Axis", "Grid", "MAX_POINTS", "INITIAL_KEYS", "parse_spec", "parse_key", "make_grid", "point_overrides",
           "lookup"]

MAX_POINTS = 1_000_000
"""The most points a sweep may have (checked before any work)."""

MAX_KEYS = 16
"""The most swept keys."""

INITIAL_KEYS = tuple("boundary." + key for key in _PROBLEM_INITIAL_KEYS)
"""Keys of the initial state: sweeping only these keeps the problem (and its NLP) the same."""

_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[(\d+)\])?$")
_CALL = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.S)
_FUNCTIONS = {"linspace": (("a", "b", "n"), ()), "logspace": (("a", "b", "n"), ()),
              "random": (("n",), ("seed", "low", "high")), "lhs": (("n",), ("seed", "low", "high"))}


def parse_key(key):
    """``"boundary.x0[2]"`` -> ``("boundary.x0", 2)``; ``"horizon.tf"`` -> ``("horizon.tf", None)``.

    Raises
    ------
    ValueError
        ``"--over KEY: ..."`` for a key that is not a dotted name with an optional ``[index]``.
    """
    m = _KEY.match(key.strip()) if isinstance(key, str) else None
    if m is None:
        raise ValueError(f"--over {key!r}: expected a dotted problem key such as horizon.tf or "
                         "boundary.x0[2]")
    return m.group(1), None if m.group(2) is None else int(m.group(2))


def _split_args(text):
    """Top-level comma-separated arguments of a call (commas inside parentheses kept)."""
    args, depth, cur = [], 0, []
    for ch in text:
        if ch == "," and depth == 0:
            args.append("".join(cur).strip())
            cur = []
            continue
        depth += (ch == "(") - (ch == ")")
        cur.append(ch)
    args.append("".join(cur).strip())
    return [] if args == [""] else args


def _count(value, what):
    n = constant(value, what)
    if n != int(n) or n < 1:
        raise ValueError(f"{what}: expected a whole number of points >= 1, got {value}")
    if n > MAX_POINTS:
        raise ValueError(f"{what}: {int(n)} points; a sweep may have at most {MAX_POINTS}")
    return int(n)


def parse_spec(key, spec):
    """The values of one swept key from its SPEC (module docstring).

    Parameters
    ----------
    key : str
        The swept key (for messages and for the ``lhs`` order).
    spec : str or list
        A SPEC string, or already a list of values.

    Returns
    -------
    list
        Floats (a component or scalar key) or lists of floats (a whole-vector key, from a
        JSON list of lists); the integers of a JSON list stay integers (integer keys such as
        ``mesh.N`` or ``model.params.n`` can be swept); never empty.

    Raises
    ------
    ValueError
        ``"--over KEY=SPEC: ..."`` naming the key and the SPEC when it does not parse or
        gives no values.
    """
    where = f"--over {key}={spec if isinstance(spec, str) else json.dumps(spec)}"
    if isinstance(spec, str) and spec.strip().startswith("["):
        try:
            spec = json.loads(spec)
        except (json.JSONDecodeError, RecursionError):
            raise ValueError(f"{where}: not a JSON list") from None
    if isinstance(spec, (list, tuple, np.ndarray)):
        values = [_value(v, where) for v in spec]
    elif isinstance(spec, str):
        values = _call(key, spec, where)
    else:
        raise ValueError(f"{where}: expected a list or a SPEC string such as linspace(-3,-1,5)")
    if not values:
        raise ValueError(f"{where}: the grid is empty")
    return values


def _value(v, where):
    if isinstance(v, (list, tuple)):
        return [_value(c, where) for c in v]
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):  # an integer stays one (mesh.N, model.params.n)
        return int(v)
    try:
        return constant(v, where)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _call(key, spec, where):
    m = _CALL.match(spec)
    if m is None or m.group(1) not in _FUNCTIONS:
        raise ValueError(f"{where}: expected a JSON list, linspace(a,b,n), logspace(a,b,n), "
                         "random(n, seed=S, low=a, high=b) or lhs(n, seed=S, low=a, high=b)")
    name, text = m.group(1), m.group(2)
    positional, keywords = _FUNCTIONS[name]
    args, kwargs = [], {}
    for arg in _split_args(text):
        k, sep, v = arg.partition("=")
        if sep:
            if k.strip() not in keywords or k.strip() in kwargs:
                raise ValueError(f"{where}: unexpected argument {k.strip()!r} of {name}()")
            kwargs[k.strip()] = v.strip()
        elif kwargs:
            raise ValueError(f"{where}: a positional argument after a keyword argument")
        else:
            args.append(arg)
    if len(args) != len(positional) or not all(args):
        raise ValueError(f"{where}: {name}() takes {len(positional)} positional argument(s) "
                         f"({', '.join(positional)})")
    try:
        if name in ("linspace", "logspace"):
            a, b = constant(args[0], where), constant(args[1], where)
            n = _count(args[2], where)
            with np.errstate(over="ignore", invalid="ignore"):
                values = getattr(np, name)(a, b, n)
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{name}({args[0]}, {args[1]}, {n}) overflows: its values must be finite "
                                 "(10^a and 10^b at most about 1.8e308 for logspace)")
            return [float(v) for v in values]
        missing = [k for k in keywords if k not in kwargs]
        if missing:
            raise ValueError(f"{name}() needs {', '.join(k + '=' for k in missing)} "
                             f"(e.g. {name}(100, seed=1, low=-1, high=1))")
        n = _count(args[0], where)
        seed = constant(kwargs["seed"], where)
        if seed != int(seed) or seed < 0:
            raise ValueError(f"seed: expected a whole number >= 0, got {kwargs['seed']}")
        low, high = constant(kwargs["low"], where), constant(kwargs["high"], where)
        if not high > low:
            raise ValueError(f"expected low < high, got low={low:g}, high={high:g}")
    except ValueError as exc:
        text = str(exc)
        raise ValueError(text if text.startswith(where) else f"{where}: {text}") from None
    rng = np.random.default_rng([int(seed), zlib.crc32(key.encode())])
    if name == "random":
        u = rng.random(n)
    else:  # Latin hypercube: one draw per stratum, strata in a random order
        u = (rng.permutation(n) + rng.random(n)) / n
    return [float(v) for v in low + (high - low) * u]


@dataclass(frozen=True)
class Axis:
    """One swept key with its values.

    Attributes
    ----------
    key : str
        As given (``boundary.x0[0]``).
    spec : str
        The SPEC it came from (JSON of a given list).
    values : list
        Floats, or lists of floats for a whole-vector key.
    """

    key: str
    spec: str
    values: list

    @property
    def columns(self):
        """The ``sweep.csv`` columns of this key: itself, or one per component."""
        first = self.values[0]
        if isinstance(first, list):
            return [f"{self.key}[{i}]" for i in range(len(first))]
        return [self.key]

    @functools.cached_property
    def scaled(self):
        """``(len(values), n)``: each column of the values divided by its spread (where it has
        one), or the values' indices where they are not numbers (:meth:`Grid.coordinates`)."""
        try:
            values = np.asarray(self.values, dtype=float).reshape(len(self.values), -1)
        except (TypeError, ValueError):
            return np.arange(len(self.values), dtype=float).reshape(-1, 1)
        spread = np.ptp(values, axis=0)
        return values / np.where(spread > 0, spread, 1.0)


@dataclass(frozen=True)
class Grid:
    """The points of a sweep: a product (row-major, last axis fastest) or a zip of axes."""

    axes: tuple
    combine: str

    @property
    def shape(self):
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self):
        return math.prod(self.shape) if self.combine == "product" else len(self.axes[0].values)

    def indices(self, point):
        """The value index of each axis at ``point``."""
        if self.combine == "zip":
            return (point,) * len(self.axes)
        return tuple(int(i) for i in np.unravel_index(point, self.shape))

    def values(self, point):
        """``[(axis, value), ...]`` at ``point``."""
        return [(a, a.values[i]) for a, i in zip(self.axes, self.indices(point))]

    def row_values(self, point):
        """The point's swept values as the flat list of its ``sweep.csv`` columns."""
        out = []
        for _, v in self.values(point):
            out.extend(v if isinstance(v, list) else [v])
        return out

    @property
    def columns(self):
        return [c for a in self.axes for c in a.columns]

    def coordinates(self, point):
        """The point's place in the grid for nearness (warm starts): per column its swept
        value divided by the spread of that column's values along its axis (the value's
        index along the axis where the values are not numbers)."""
        return [float(v) for a, i in zip(self.axes, self.indices(point)) for v in a.scaled[i]]


def make_grid(over, combine="product"):
    """A :class:`Grid` from ``over`` (``{key: SPEC or list}``), validated before any work.

    Raises
    ------
    TypeError
        ``over`` not a dict.
    ValueError
        Naming the key and SPEC: unknown combine, no keys, too many keys or points, a SPEC
        that does not parse or is empty, ragged vectors, unequal lengths for ``zip``, a key
        given twice.
    """
    if not isinstance(combine, str) or combine not in ("product", "zip"):  # (an array is never compared)
        raise ValueError(f"combine: expected 'product' or 'zip', got {combine!r}")
    if not isinstance(over, dict):
        raise TypeError(f"over: expected a dict of key -> values or SPEC (e.g. {{'boundary.x0[0]': "
                        f"'linspace(-3,-1,5)'}}), got {type(over).__name__}")
    if not over:
        raise ValueError("--over: give at least one KEY=SPEC (e.g. --over boundary.x0[0]=linspace(-3,-1,5))")
    if len(over) > MAX_KEYS:
        raise ValueError(f"--over: {len(over)} keys; a sweep may sweep at most {MAX_KEYS}")
    axes, parsed = [], []
    for raw, spec in over.items():
        base, index = parse_key(raw)
        key = base if index is None else f"{base}[{index}]"  # one spelling per key
        if (base, index) in parsed:
            raise ValueError(f"--over {key}: given twice")
        parsed.append((base, index))
        values = parse_spec(key, spec)
        where = f"--over {key}={spec if isinstance(spec, str) else json.dumps(spec)}"
        vectors = [isinstance(v, list) for v in values]
        if any(vectors) and (index is not None or not all(vectors)
                             or len({len(v) for v in values}) != 1
                             or any(isinstance(c, list) for v in values for c in v)):
            raise ValueError(f"{where}: expected numbers, or (for a whole-vector key) lists of "
                             "numbers of one length")
        axes.append(Axis(key, spec if isinstance(spec, str) else json.dumps(spec), values))
    clash = {base for base, index in parsed if index is None} & {base for base, index in parsed if index is not None}
    if clash:
        raise ValueError(f"--over {sorted(clash)[0]}: swept both whole and by component")
    if combine == "zip" and len({len(a.values) for a in axes}) != 1:
        raise ValueError("--zip: every --over needs the same number of values, got "
                         + ", ".join(f"{a.key}: {len(a.values)}" for a in axes))
    grid = Grid(tuple(axes), combine)
    n = grid.size  # (exact integers: no overflow before the check)
    if n > MAX_POINTS:
        raise ValueError(f"--over: the grid has {n} points; a sweep may have at most {MAX_POINTS}")
    return grid


def point_overrides(grid, point, source_data):
    """The ``--set`` overrides of ``point``: ``(structural, initial)`` dicts (dotted key ->
    value), component keys merged into their list (its other entries from ``source_data``).

    Raises
    ------
    ValueError
        ``"--over KEY: ..."`` when a component key's list is missing or too short.
    """
    structural, initial = {}, {}
    for axis, value in grid.values(point):
        base, index = parse_key(axis.key)
        target = initial if base in INITIAL_KEYS else structural
        if index is None:
            target[base] = value
            continue
        if base not in target:
            target[base] = list(_lookup(source_data, base, axis.key))
        vec = target[base]
        if index >= len(vec):
            raise ValueError(f"--over {axis.key}: {base} has {len(vec)} components (index 0..{len(vec) - 1})")
        vec[index] = value
    return structural, initial


def lookup(tree, dotted):
    """The value at the dotted key ``dotted`` in nested dicts (problem data), or ``None``."""
    for part in dotted.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


def _lookup(data, dotted, key):
    node = lookup(data, dotted)
    if node is None:
        raise ValueError(f"--over {key}: the problem has no list {dotted} to set a component of")
    if not isinstance(node, list):
        raise ValueError(f"--over {key}: {dotted} is not a list")
    return node
