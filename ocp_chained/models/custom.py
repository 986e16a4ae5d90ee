"""A model declared in a problem file: ``states``, ``inputs``, ``dynamics`` strings, ``params``.

The dynamics strings are compiled by :mod:`ocp_chained.expressions` (never evaluated as
Python); they may use ``t``, the state, input and parameter names, and the whitelisted
functions.
"""
from __future__ import annotations

import casadi as ca

from .. import expressions
from .registry import register
from .base import build_model


MAX_STATES = 100
"""The most states (and inputs) of a custom model, as for the chained form (:mod:`.chained`)."""


def _names(value, field):
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{field}: expected a non-empty list of names, got {value!r}")
    if len(value) > MAX_STATES:
        raise ValueError(f"{field}: {len(value)} names; a custom model has at most {MAX_STATES}")
    if len(set(value)) != len(value):
        raise ValueError(f"{field}: names must be distinct, got {list(value)!r}")
    expressions.check_names(value, field)
    return list(value)


@register("custom")
def custom(states=None, inputs=None, dynamics=None, params=None, outputs=None):
    """Build a model from expression strings.

    Parameters
    ----------
    states, inputs : list of str
        Component names (identifiers, distinct, not ``t``, ``pi`` or a function name).
    dynamics : list of str
        One expression per state for its time derivative.
    params : dict, optional
        Named numeric constants (numbers or constant expression strings).
    outputs : list of str, optional
        Output expressions; the full state when omitted.
    """
    states = _names(states, "model.states")
    inputs = _names(inputs, "model.inputs")
    params = dict(params or {})
    if not isinstance(dynamics, (list, tuple)) or len(dynamics) != len(states):
        raise ValueError(f"model.dynamics: expected a list of {len(states)} expression strings "
                         f"(one per state), got {dynamics!r}")
    expressions.check_names(list(params), "model.params")
    values = {k: expressions.constant(v, f"model.params.{k}") for k, v in params.items()}
    clash = set(states) & set(inputs) | (set(states) | set(inputs)) & set(values) | \
        {"t"} & (set(states) | set(inputs) | set(values))
    if clash:
        raise ValueError(f"model: names used twice among t, states, inputs and params: {sorted(clash)}")
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", len(states))
    u = ca.SX.sym("u", len(inputs))
    symbols = {"t": t, **{n: x[i] for i, n in enumerate(states)},
               **{n: u[i] for i, n in enumerate(inputs)},
               **{n: ca.SX(v) for n, v in values.items()}}
    xdot = expressions.compile_expressions(dynamics, symbols, "model.dynamics")
    y = None
    if outputs is not None:
        if not isinstance(outputs, (list, tuple)) or not outputs:
            raise ValueError(f"model.outputs: expected a non-empty list of expression strings, got {outputs!r}")
        y = expressions.compile_expressions(outputs, symbols, "model.outputs")
    return build_model("custom", states, inputs, values, t, x, u, xdot, y=y)
