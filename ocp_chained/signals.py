"""Output references ``y_r(t)`` for one state of a mechanical model, with analytic derivatives.

Two types, both twice continuously differentiable (C^2) when smoothed ([MPE 2014] needs
``y_r'``, ``y_r''`` in its virtual input (13)/(50)):

* ``levels``: constant levels ``y_0, y_1, ..., y_n`` switched at ``t_1 < ... < t_n`` by
  quintic smoothstep transitions ``S(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` of duration
  ``T``: ``y_r = y_0 + sum_k (y_k - y_{k-1}) S(clip((t - t_k)/T, 0, 1))``. ``S'`` and
  ``S''`` vanish at both ends, so ``y_r`` is C^2. ``transition = 0`` gives true steps (not
  even continuous).
* ``sine``: ``y_r = offset + A sin(omega (t - t_s)) S(clip((t - t_s)/T_f, 0, 1))``, the sine
  faded in over ``T_f`` from ``t_s`` (C^2 for ``T_f > 0``; ``fade = 0`` gives a sine switched on
  at ``t_s``, continuous but with a kink).

``y_r``, ``y_r'`` and ``y_r''`` are CasADi SX expressions of ``t`` (exact derivatives by
differentiation of the smoothstep composition, which is exact at the clip points because
``S', S''`` vanish there).

A problem with an output reference tracks ``x[state] -> y_r`` with ``x[rate] = x[state]'``;
its optimal-control state is the error state ``x - offset(t)`` with
``offset = y_r e_state + y_r' e_rate`` (:meth:`OutputReference.offset`).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import expressions

__all__ = ["OutputReference", "smoothstep", "TYPES"]

TYPES = ("levels", "sine")
_KEYS = {"levels": ("levels", "times", "transition"),
         "sine": ("amplitude", "omega", "start", "fade", "offset")}


def smoothstep(tau):
    """Quintic smoothstep ``10 tau^3 - 15 tau^4 + 6 tau^5`` of ``tau`` clipped to ``[0, 1]``."""
    s = ca.fmin(ca.fmax(tau, 0.0), 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s ** 2)


class OutputReference:
    """A C^2 (or deliberately rough) reference for one state of a model.

    Parameters
    ----------
    kind : {"levels", "sine"}
    state, rate : int
        Indices of the tracked state and of its time derivative in the model state.
    params : dict
        ``levels``: ``levels`` (list), ``times`` (list, increasing, one fewer), ``transition``
        (>= 0). ``sine``: ``amplitude``, ``omega``, ``start``, ``fade`` (>= 0), ``offset``.
    nx : int
        Model state dimension.

    Attributes
    ----------
    smoothness : int
        2 when ``y_r`` is C^2, 0 when only continuous, -1 when it jumps.
    rough_field : str or None
        The key that makes it rough (``transition`` or ``fade``), for error messages.
    y : casadi.Function
        ``t -> (y_r, y_r', y_r'')``.
    """

    def __init__(self, kind, state, rate, params, nx):
        if kind not in TYPES:
            raise ValueError(f"type: expected one of {list(TYPES)}, got {kind!r}")
        self.kind, self.state, self.rate, self.nx = kind, int(state), int(rate), int(nx)
        self.params = dict(params)
        t = ca.SX.sym("t")
        if kind == "levels":
            lv, tk, T = self.params["levels"], self.params["times"], self.params["transition"]
            y = ca.SX(float(lv[0]))
            for k, tt in enumerate(tk):
                step = smoothstep((t - tt) / T) if T > 0 else ca.if_else(t >= tt, 1.0, 0.0)
                y = y + (float(lv[k + 1]) - float(lv[k])) * step
            self.smoothness, self.rough_field = (2, None) if T > 0 else (-1, "transition")
        else:
            A, w, ts = self.params["amplitude"], self.params["omega"], self.params["start"]
            Tf = self.params["fade"]
            env = smoothstep((t - ts) / Tf) if Tf > 0 else ca.if_else(t >= ts, 1.0, 0.0)
            y = self.params["offset"] + A * ca.sin(w * (t - ts)) * env
            self.smoothness, self.rough_field = (2, None) if Tf > 0 else (0, "fade")
        yd = ca.jacobian(y, t)
        ydd = ca.jacobian(yd, t)
        self._t, self._y = t, ca.vertcat(y, yd, ydd)
        self.y = ca.Function("y_r", [t], [self._y], ["t"], ["y"])

    def sx(self, t):
        """``(y_r, y_r', y_r'')`` as SX of the symbol (or number) ``t``."""
        return ca.substitute(self._y, self._t, t)

    def offset(self, t):
        """``(offset(t), offset'(t))``: model state minus error state, and its derivative."""
        y = self.sx(t)
        e_s = ca.DM.zeros(self.nx)
        e_r = ca.DM.zeros(self.nx)
        e_s[self.state] = 1.0
        e_r[self.rate] = 1.0
        return e_s * y[0] + e_r * y[1], e_s * y[1] + e_r * y[2]

    def values(self, t):
        """``y_r, y_r', y_r''`` at the times ``t``: array ``(len(t), 3)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.array(self.y.map(t.size)(t.reshape(1, -1))).T

    def segments(self, t0, tf):
        """Segments ``[(a, b, level_before, level_after)]`` of a ``levels`` reference.

        The first segment starts at ``t0``; segment ``k`` starts at the switch ``t_k`` and
        ends at the next switch (or ``tf``). Empty for a ``sine``.
        """
        if self.kind != "levels":
            return []
        lv, tk = [float(v) for v in self.params["levels"]], [float(v) for v in self.params["times"]]
        starts = [t0] + tk
        ends = tk + [tf]
        before = [lv[0]] + lv[:-1]
        return [(a, b, y0, y1) for a, b, y0, y1 in zip(starts, ends, before, lv) if b > a]


def validate(table, model, field="output_reference"):
    """Build an :class:`OutputReference` from a problem table, with one-line errors naming the field.

    Parameters
    ----------
    table : dict
        ``state``, ``rate`` (state names), ``type`` and the type's keys (numbers may be
        constant expressions).
    model : Model
        The tracked model; ``x[rate]`` must be the time derivative of ``x[state]``.
    field : str
        The table's name in messages.

    Returns
    -------
    OutputReference

    Raises
    ------
    ValueError
        ``"<field>.<key>: message"`` (the problem turns it into a ProblemError).
    """
    def fail(key, message):
        raise ValueError(f"{field}.{key}: {message}")

    states = model.states
    allowed = {"state", "rate", "type"}
    kind = table.get("type")
    if kind not in TYPES:
        fail("type", f"expected one of {list(TYPES)}, got {kind!r}")
    allowed |= set(_KEYS[kind])
    for key in table:
        if key not in allowed:
            fail(key, f"unknown key for type {kind!r}; expected one of {sorted(allowed)}")
    idx = {}
    for key in ("state", "rate"):
        name = table.get(key)
        if name not in states:
            fail(key, f"expected a state name among {list(states)}, got {name!r}")
        idx[key] = list(states).index(name)
    x, u = ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu)
    if not ca.is_equal(ca.simplify(model.f(0, x, u)[idx["state"]] - x[idx["rate"]]), ca.SX(0)):
        fail("rate", f"{states[idx['rate']]} is not the time derivative of {states[idx['state']]} "
                     f"in the {model.kind!r} model")

    def num(key, default=None, minimum=None, positive=False):
        if key not in table:
            if default is None:
                fail(key, "missing required key")
            return float(default)
        v = expressions.constant(table[key], f"{field}.{key}")
        if not math.isfinite(v) or (minimum is not None and v < minimum) or (positive and v <= 0):
            need = "> 0" if positive else (f">= {minimum:g}" if minimum is not None else "finite")
            fail(key, f"expected a finite number {need}, got {table[key]!r}")
        return v

    if kind == "levels":
        lv, tk = table.get("levels"), table.get("times")
        if not isinstance(lv, list) or not lv:
            fail("levels", f"expected a non-empty list of numbers, got {lv!r}")
        if not isinstance(tk, list) or len(tk) != len(lv) - 1:
            fail("times", f"expected a list of {len(lv) - 1} switch times "
                               f"(one fewer than the levels), got {tk!r}")
        lv = [expressions.constant(v, f"{field}.levels[{i}]") for i, v in enumerate(lv)]
        tk = [expressions.constant(v, f"{field}.times[{i}]") for i, v in enumerate(tk)]
        T = num("transition", minimum=0.0)
        if any(b <= a or b - a < T for a, b in zip(tk, tk[1:])):
            fail("times", f"switch times must increase by at least the transition {T:g}")
        params = {"levels": lv, "times": tk, "transition": T}
    else:
        params = {"amplitude": num("amplitude"), "omega": num("omega", positive=True),
                  "start": num("start", 0.0), "fade": num("fade", minimum=0.0),
                  "offset": num("offset", 0.0)}
    return OutputReference(kind, idx["state"], idx["rate"], params, model.nx)
