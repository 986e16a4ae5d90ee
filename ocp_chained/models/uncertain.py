"""Uncertain chained systems ([Xi 2003] eq. 1) and the design bounds of Assumptions 1-2.

Source: Xi, Feng, Jiang and Cheng, "A switching algorithm for global exponential
stabilization of uncertain chained systems", IEEE Trans. Automatic Control 48(10) (2003)
1793-1798 ([Xi 2003]). Equation numbers are the paper's.

The perturbed chained system (1), of any dimension ``n >= 3``, state ``(x0, x1, ..., x_{n-1})``
and inputs ``(u0, u)``::

    x0'      = d0(t) u0 + x0 phi0(t, x0)
    x_i'     = d_i(t) x_{i+1} u0 + phi_i(t, x0, x, u0)        1 <= i <= n-2
    x_{n-1}' = d_{n-1}(t) u + phi_{n-1}(t, x0, x, u0)

The unknown gains ``d_i(t)`` and drifts ``phi_i`` are the *true* plant; a robust law may use
only their bounds (Assumption 1: ``0 < c_i1 <= d_i(t) <= c_i2``; Assumption 2:
``|phi0| <= gamma0(x0)``, ``|phi_i| <= |(x1..x_i)| gamma_i``), which a problem states in its
``[uncertainty]`` table. This module holds both sides:

* :func:`uncertain_chained`, the registered model ``uncertain_chained`` (the truth);
* :class:`ChainedBounds` and :func:`chained_instance`, which say how a registered model is an
  instance of (1) (coordinates, input map) and turn an ``[uncertainty]`` table into the
  bounds of Assumptions 1-2. The unicycle (21) of [Xi 2003] is such an instance:
  ``d0 = d1 = p2``, ``d2 = p1``, ``phi_2 = -p2 x1 u0`` (checked symbolically in the tests).

Growth bounds are of the concrete forms ``gamma0(x0) = a0 + b0 x0^2`` and
``gamma_i(u0) = a_i + b_i |u0|`` (``i >= 1``); the paper allows any smooth functions, these
cover its example (``gamma_2 = p2max |u0|``) and polynomial drifts.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import expressions
from .registry import register
from .base import build_model
from .vehicles import unicycle_xi_transform

__all__ = ["uncertain_chained", "ChainedBounds", "ChainedInstance", "chained_instance",
           "chained_bounds", "unit_bounds", "uncertainty_keys", "uncertainty_violations", "validate_uncertainty"]

# random points where the lower-triangular structure of phi_i (Assumption 2) is checked
_STRUCTURE_SAMPLES = 8


def _dimension(n):
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 3:
        raise ValueError(f"model.params.n: expected an integer >= 3, got {n!r}")
    return int(n)


def _texts(value, n, default, field):
    if value is None:
        return [default] * n
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f"{field}: expected a list of {n} expression strings, got {value!r}")
    return [str(v) if isinstance(v, numbers.Real) and not isinstance(v, bool) else v for v in value]


@register("uncertain_chained")
def uncertain_chained(n=3, d=None, phi=None):
    """The perturbed chained system (1) of [Xi 2003] with given true gains and drifts.

    Parameters
    ----------
    n : int, default 3
        Dimension (``n >= 3``): states ``x0 .. x_{n-1}``.
    d : list of n str, optional
        The true gains ``d_0(t) .. d_{n-1}(t)``, expression strings of ``t`` (default all
        ``"1"``, the ideal chained case of Remark 2).
    phi : list of n str, optional
        The true drifts: ``phi[0]`` is ``phi0(t, x0)`` (it enters as ``x0 phi0``), ``phi[i]``
        (``i >= 1``) is ``phi_i(t, x0, x1, .., x_i, u0)``, expression strings of ``t``, the
        state names and ``u0`` (default all ``"0"``).

    Returns
    -------
    Model
        ``kind="uncertain_chained"``, states ``(x0, .., x_{n-1})``, inputs ``(u0, u)``.

    Raises
    ------
    ValueError
        Naming ``model.params.n``, ``.d[i]`` or ``.phi[i]``: a bad dimension, an expression
        that does not compile, a gain that depends on the state, or a drift that breaks the
        lower-triangular structure of Assumption 2 (``phi_i`` must not depend on
        ``x_{i+1}..`` and must vanish when ``x1 = .. = x_i = 0``).
    """
    n = _dimension(n)
    d_txt = _texts(d, n, "1", "model.params.d")
    phi_txt = _texts(phi, n, "0", "model.params.phi")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", 2)
    names = [f"x{i}" for i in range(n)]
    sym_t = {"t": t}
    sym_all = {"t": t, **{nm: x[i] for i, nm in enumerate(names)}, "u0": u[0]}
    dv = expressions.compile_expressions(d_txt, sym_t, "model.params.d")
    ph = expressions.compile_expressions(phi_txt, sym_all, "model.params.phi")
    _check_structure(ph, t, x, u, n)
    rows = [dv[0] * u[0] + x[0] * ph[0]]
    rows += [dv[i] * x[i + 1] * u[0] + ph[i] for i in range(1, n - 1)]
    rows.append(dv[n - 1] * u[1] + ph[n - 1])
    return build_model("uncertain_chained", names, ("u0", "u"),
                       {"n": n, "d": list(d_txt), "phi": list(phi_txt)}, t, x, u, ca.vertcat(*rows))


def _check_structure(ph, t, x, u, n):
    """Assumption 2's lower-triangular structure of the drifts, or ValueError naming phi[i]."""
    if ca.depends_on(ph[0], ca.vertcat(x[1:], u)):
        raise ValueError("model.params.phi[0]: phi0 may depend on t and x0 only (Assumption 2)")
    rng = np.random.default_rng(0)
    for i in range(1, n):
        later = ca.vertcat(x[i + 1:], u[1]) if i + 1 < n else u[1]
        if ca.depends_on(ph[i], later):
            raise ValueError(f"model.params.phi[{i}]: phi_{i} may depend on t, x0, x1..x{i} and u0 "
                             "only (Assumption 2)")
        at_zero = ca.Function("phi0", [t, x, u], [ca.substitute(ph[i], x[1:i + 1], ca.SX.zeros(i))])
        for _ in range(_STRUCTURE_SAMPLES):
            val = float(at_zero(rng.uniform(0, 10), rng.uniform(-2, 2, n), rng.uniform(-2, 2, 2)))
            if abs(val) > 1e-12:
                raise ValueError(f"model.params.phi[{i}]: phi_{i} must vanish when x1 = .. = x{i} = 0 "
                                 f"(Assumption 2); it is {val:.3g} there")


# ---------------------------------------------------------------------------------------
# Design bounds (Assumptions 1-2) and instances of (1)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ChainedBounds:
    """The known bounds of Assumptions 1-2 that a robust law of [Xi 2003] may use.

    Attributes
    ----------
    c1, c2 : tuple of float
        ``0 < c_i1 <= d_i(t) <= c_i2``, ``i = 0..n-1`` (Assumption 1, eq. 2).
    gamma0 : (float, float)
        ``(a0, b0)``: ``|phi0(t, x0)| <= gamma0(x0) = a0 + b0 x0^2``.
    gamma : tuple of (float, float)
        ``(a_i, b_i)`` for ``i = 1..n-1``: ``|phi_i| <= |(x1..x_i)| (a_i + b_i |u0|)``.
    """

    c1: tuple
    c2: tuple
    gamma0: tuple
    gamma: tuple

    @property
    def n(self):
        return len(self.c1)

    def gamma0_sx(self, x0):
        """``gamma0(x0)`` as a CasADi expression."""
        return self.gamma0[0] + self.gamma0[1] * x0 ** 2

    def gamma_sx(self, i, u0):
        """``gamma_i(u0)`` (``i >= 1``) as a CasADi expression."""
        a, b = self.gamma[i - 1]
        return a + b * ca.fabs(u0)


@dataclass(frozen=True)
class ChainedInstance:
    """How a model's state and input map into the coordinates of (1).

    Attributes
    ----------
    n : int
    state : casadi.Function
        ``(xp) -> (x0, .., x_{n-1})``.
    input_inv : casadi.Function
        ``(xp, (u0, u)) -> w``: the model's input from the inputs of (1).
    bounds : callable
        ``bounds(uncertainty) -> ChainedBounds`` from the problem's ``[uncertainty]`` table.
    keys : tuple of str
        The ``[uncertainty]`` keys the instance needs.
    """

    n: int
    state: ca.Function
    input_inv: ca.Function
    bounds: object
    keys: tuple


def _identity(n):
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", 2)
    return (ca.Function("state", [x], [x], ["xp"], ["xc"]),
            ca.Function("input_inv", [x, u], [u], ["xp", "u"], ["w"]))


def _chained_table_bounds(n):
    def bounds(unc):
        d = unc["d"]
        g0 = unc.get("gamma0", [0.0, 0.0])
        g = unc.get("gamma", [[0.0, 0.0]] * (n - 1))
        return ChainedBounds(tuple(r[0] for r in d), tuple(r[1] for r in d), tuple(g0),
                             tuple(tuple(r) for r in g))
    return bounds


def unit_bounds(n):
    """The ideal chained case: d_i = 1, phi_i = 0."""
    return ChainedBounds((1.0,) * n, (1.0,) * n, (0.0, 0.0), ((0.0, 0.0),) * (n - 1))


def _unicycle_bounds(unc):
    """[Xi 2003] §10.1: d0 = d1 = p2, d2 = p1, phi_2 = -p2 x1 u0, so gamma_2 = p2max |u0|."""
    (p1lo, p1hi), (p2lo, p2hi) = unc["p1"], unc["p2"]
    return ChainedBounds((p2lo, p2lo, p1lo), (p2hi, p2hi, p1hi), (0.0, 0.0),
                         ((0.0, 0.0), (0.0, p2hi)))


def chained_instance(model):
    """The map of ``model`` into (1), or ``None`` when the model is not an instance of it.

    Instances: the (n,2) ``chained`` form (identity; the ideal case d_i = 1, phi_i = 0, no
    ``[uncertainty]`` keys), ``uncertain_chained`` itself (identity; bounds from the ``[uncertainty]`` keys
    ``d``, ``gamma0``, ``gamma``), ``unicycle_chained`` (identity) and ``unicycle`` (the
    coordinates ``x0 = theta, x1 = x sin - y cos, x2 = x cos + y sin``, ``(u0, u) = (omega, v)``,
    independent of ``p1, p2``), both with bounds from the keys ``p1``, ``p2``.
    """
    kind = model.kind
    if kind == "chained" and model.nu == 2 and model.nx >= 3:  # the ideal case (Remark 2)
        n = model.nx
        return ChainedInstance(n, *_identity(n), lambda unc: unit_bounds(n), ())
    if kind == "uncertain_chained":
        n = model.params["n"]
        return ChainedInstance(n, *_identity(n), _chained_table_bounds(n), ("d",))
    if kind == "unicycle_chained":
        return ChainedInstance(3, *_identity(3), _unicycle_bounds, ("p1", "p2"))
    if kind == "unicycle":
        tr = unicycle_xi_transform()  # the coordinates do not use p1, p2
        return ChainedInstance(3, tr.state, tr.input_inv, _unicycle_bounds, ("p1", "p2"))
    return None


def chained_bounds(model, uncertainty):
    """:class:`ChainedBounds` of ``model`` from an ``[uncertainty]`` table.

    Raises
    ------
    ValueError
        If the model is no instance of (1) or the table lacks a key the instance needs.
    """
    inst = chained_instance(model)
    if inst is None:
        raise ValueError(f"model.kind: {model.kind!r} is not an instance of the uncertain chained "
                         "system (1) of [Xi 2003]")
    missing = [k for k in inst.keys if k not in (uncertainty or {})]
    if missing:
        raise ValueError(f"uncertainty.{missing[0]}: missing; a robust law for the {model.kind!r} "
                         f"model needs the [uncertainty] keys {list(inst.keys)}")
    return inst.bounds(uncertainty)


def uncertainty_keys(model):
    """``{key: shape}`` of the ``[uncertainty]`` keys ``model`` understands.

    ``shape`` is ``"range"`` (``[min, max]``), ``("ranges", k)`` (``k`` ranges) or
    ``("coefficients", k)`` (``k`` pairs ``[a, b]`` of non-negative growth coefficients;
    ``k = 0`` for one pair). Scalar numeric model parameters are ranges; the
    ``uncertain_chained`` model takes ``d`` (n ranges of the gains), ``gamma0`` and
    ``gamma`` (n - 1 pairs).
    """
    if model.kind == "uncertain_chained":
        n = model.params["n"]
        return {"d": ("ranges", n), "gamma0": ("coefficients", 0), "gamma": ("coefficients", n - 1)}
    return {k: "range" for k, v in model.params.items()
            if isinstance(v, float) and not isinstance(v, bool)}


def uncertainty_violations(model, uncertainty, t0, tf, samples=401):
    """Where the true plant lies outside the ``[uncertainty]`` box: a list of messages.

    Scalar parameters are compared with their ranges; the gains ``d_i(t)`` of an
    ``uncertain_chained`` model are sampled at ``samples`` times on ``[t0, tf]``. (Drift
    bounds depend on the state and are not checked here.)
    """
    out = []
    if model.kind == "uncertain_chained":
        t = ca.SX.sym("t")
        dv = expressions.compile_expressions(model.params["d"], {"t": t}, "model.params.d")
        ts = np.linspace(t0, tf, samples)
        vals = np.array(ca.Function("d", [t], [dv]).map(samples)(ts.reshape(1, -1)))
        for i, (lo, hi) in enumerate(uncertainty.get("d", [])):
            a, b = float(vals[i].min()), float(vals[i].max())
            if a < lo - 1e-12 or b > hi + 1e-12:
                out.append(f"d_{i}(t) ranges over [{a:.4g}, {b:.4g}] on the horizon, outside "
                           f"uncertainty.d[{i}] = [{lo:g}, {hi:g}]")
        return out
    for key, rng in uncertainty.items():
        value = model.params.get(key)
        if isinstance(value, float) and not (rng[0] <= value <= rng[1]):
            out.append(f"{key}* = {value:g} lies outside uncertainty.{key} = [{rng[0]:g}, {rng[1]:g}]")
    return out


def _number(value, field):
    if isinstance(value, str):
        return expressions.constant(value, field)
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok:
        raise ValueError(f"{field}: expected a finite number, got {value!r}")
    return float(value)


def _range(value, field):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"{field}: expected a range [min, max], got {value!r}")
    lo, hi = _number(value[0], f"{field}[0]"), _number(value[1], f"{field}[1]")
    if lo <= 0:
        raise ValueError(f"{field}[0]: the lower bound must be positive, got {lo:g}")
    if lo > hi:
        raise ValueError(f"{field}: min {lo:g} > max {hi:g}")
    return [lo, hi]


def _coefficients(value, field):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"{field}: expected a pair [a, b] of growth coefficients, got {value!r}")
    out = [_number(v, f"{field}[{j}]") for j, v in enumerate(value)]
    for j, v in enumerate(out):
        if v < 0:
            raise ValueError(f"{field}[{j}]: growth coefficients must be non-negative, got {v:g}")
    return out


def validate_uncertainty(model, table, field="uncertainty"):
    """The validated ``[uncertainty]`` table of ``model`` (numbers resolved).

    Raises
    ------
    ValueError
        Naming the field: an unknown key, a range that is not ``[min, max]`` with
        ``0 < min <= max``, a wrong number of ranges, or a negative growth coefficient.
    """
    if not isinstance(table, dict):
        raise ValueError(f"{field}: expected a table, got {type(table).__name__}")
    keys = uncertainty_keys(model)
    out = {}
    for key, value in table.items():
        f = f"{field}.{key}"
        if key not in keys:
            raise ValueError(f"{f}: unknown key; the {model.kind!r} model takes {sorted(keys)}")
        shape = keys[key]
        if shape == "range":
            out[key] = _range(value, f)
            continue
        kind, k = shape
        if kind == "coefficients" and k == 0:
            out[key] = _coefficients(value, f)
            continue
        if not isinstance(value, (list, tuple)) or len(value) != k:
            raise ValueError(f"{f}: expected a list of {k} {'ranges' if kind == 'ranges' else 'pairs'}, "
                             f"got {value!r}")
        check = _range if kind == "ranges" else _coefficients
        out[key] = [check(v, f"{f}[{i}]") for i, v in enumerate(value)]
    return out
