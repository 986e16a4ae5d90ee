"""Model and transform objects shared by every model family.

A :class:`Model` is a continuous-time control system ``x' = f(t, x, u)`` built once in
CasADi SX, with its numeric parameters substituted. Models that can be put into a chained
form carry a :class:`Transform` to it.
"""
from __future__ import annotations

import math
import numbers

from dataclasses import dataclass, field
from typing import Callable

import casadi as ca


@dataclass(frozen=True)
class Transform:
    """A state and input change of coordinates from a physical model to a chained form.

    Attributes
    ----------
    target : str
        Registry name of the chained model the transform maps into.
    state : casadi.Function
        ``(xp) -> xc``: physical state to chained state.
    state_inv : casadi.Function
        ``(xc) -> xp``: chained state back to the physical state.
    input : casadi.Function
        ``(xp, w) -> u``: physical input to chained input at the physical state ``xp``.
    input_inv : casadi.Function
        ``(xp, u) -> w``: chained input to the physical input (the feedback map).
    chart : casadi.Function or None
        ``(xp) -> margin``: positive on the chart where the transform is valid, zero or
        negative on or beyond its singular set (``None``: valid everywhere).
    chart_text : str
        The chart in words, e.g. ``"theta_c, phi_c in (-pi/2, pi/2)"``.
    """

    target: str
    state: ca.Function
    state_inv: ca.Function
    input: ca.Function
    input_inv: ca.Function
    chart: ca.Function | None = None
    chart_text: str = ""

    def off_chart(self, xp):
        """``None`` if the physical state ``xp`` lies on the chart, else a message naming it."""
        if self.chart is None:
            return None
        margin = float(self.chart(xp))
        if margin > 1e-9:
            return None
        return f"lies on or beyond the singular set of the chained-form chart {self.chart_text}"


@dataclass(frozen=True)
class Model:
    """A symbolic control system ``x' = f(t, x, u)``.

    Attributes
    ----------
    kind : str
        Registry name of the model family (``"chained"``, ``"car_like"``, ...).
    states, inputs : tuple of str
        Names of the state and input components, in order.
    params : dict
        Numeric parameter values substituted into the dynamics.
    f : casadi.Function
        ``(t, x, u) -> x'``.
    output : casadi.Function
        ``(t, x) -> y``, the measured output (identity unless the model says otherwise).
    transform : Transform or None
        Map into a chained form, where the model has one.
    error_kinds : tuple of str
        Tracking-error definitions the model supports; ``"conventional"`` (``x - x_d``)
        exists for every model, others (the chained form's Lie-group error) are built by
        the model family's own ``_error_builder(kind)``, which returns the triple
        ``(error_system, error_map, error_inverse)`` of casadi Functions.
    """

    kind: str
    states: tuple
    inputs: tuple
    params: dict
    f: ca.Function
    output: ca.Function
    transform: Transform | None = None
    error_kinds: tuple = ("conventional",)
    _error_builder: Callable | None = field(default=None, repr=False, compare=False)

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.inputs)

    @property
    def ny(self) -> int:
        return int(self.output.size1_out(0))

    def _error_functions(self, kind):
        if kind not in self.error_kinds:
            raise ValueError(
                f"model.error: {self.kind!r} supports {list(self.error_kinds)}, not {kind!r}")
        if kind == "conventional":
            return conventional_error_functions(self)
        return self._error_builder(kind)

    def error_system(self, kind: str = "conventional") -> ca.Function:
        """Tracking-error dynamics ``(t, xe, v, xd, ud) -> xe'``.

        ``v = u - ud`` is the feedback part of the input and ``xd`` the reference state,
        which obeys the same model driven by ``ud``.
        """
        return self._error_functions(kind)[0]

    def error_map(self, kind: str = "conventional") -> ca.Function:
        """The error definition ``(x, xd) -> xe`` matching :meth:`error_system`."""
        return self._error_functions(kind)[1]

    def error_inverse(self, kind: str = "conventional") -> ca.Function:
        """The state from the error, ``(xe, xd) -> x`` (the inverse of :meth:`error_map`)."""
        return self._error_functions(kind)[2]


def build_model(kind, states, inputs, params, t, x, u, xdot, y=None, **extra) -> Model:
    """Build a :class:`Model` from SX symbols ``t, x, u`` and expressions ``xdot``, ``y``."""
    f = ca.Function("f", [t, x, u], [xdot], ["t", "x", "u"], ["xdot"])
    y = x if y is None else y
    output = ca.Function("y", [t, x], [y], ["t", "x"], ["y"])
    return Model(kind=kind, states=tuple(states), inputs=tuple(inputs), params=dict(params),
                 f=f, output=output, **extra)


def conventional_error_functions(model: Model):
    """``xe = x - xd`` (the conventional alternative to the group error of [NearOpt] eq. 3): the error system
    ``xe' = f(t, xe + xd, ud + v) - f(t, xd, ud)``, the error map and its inverse."""
    t = ca.SX.sym("t")
    xe = ca.SX.sym("xe", model.nx)
    v = ca.SX.sym("v", model.nu)
    x = ca.SX.sym("x", model.nx)
    xd = ca.SX.sym("xd", model.nx)
    ud = ca.SX.sym("ud", model.nu)
    rhs = model.f(t, xe + xd, ud + v) - model.f(t, xd, ud)
    return (ca.Function("fe", [t, xe, v, xd, ud], [ca.simplify(rhs)],
                        ["t", "xe", "v", "xd", "ud"], ["xedot"]),
            ca.Function("error", [x, xd], [x - xd], ["x", "xd"], ["xe"]),
            ca.Function("state", [xe, xd], [xe + xd], ["xe", "xd"], ["x"]))


def conventional_error_system(model: Model) -> ca.Function:
    """The conventional error system of ``model`` (see :func:`conventional_error_functions`)."""
    return conventional_error_functions(model)[0]


def real_param(name, value, allow_zero=False, allow_negative=False):
    """``value`` as a float after checking it is a finite real (positive unless allowed)."""
    ok = not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(float(value))
    if ok and not allow_negative:
        ok = float(value) >= 0.0 if allow_zero else float(value) > 0.0
    if not ok:
        form = "a finite" if allow_negative else ("a non-negative finite" if allow_zero else "a positive finite")
        raise ValueError(f"model.params.{name}: expected {form} real number, got {value!r}")
    return float(value)
