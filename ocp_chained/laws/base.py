"""The feedback-law interface.

A law is built once for a problem and is a CasADi Function ``(t, x, xhat, xd) -> u`` where
``x`` is the problem's state (the tracking error for tracking problems), ``u`` the
problem's input (the feedback part ``v = u - u_d``), ``xhat`` the state of the law's
observer (zero length for state feedback) and ``xd`` the reference state (``problem.nxd``
entries: zero length for regulation problems). Output-feedback laws read ``x`` only through the
measured output and say so by carrying an :class:`Observer`.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Observer:
    """An observer ``xhat' = f(t, xhat, x, u)`` that uses ``x`` only through the output.

    Attributes
    ----------
    f : casadi.Function
        ``(t, xhat, x, u) -> xhat'``.
    x0 : ndarray
        Initial observer state.
    estimate : casadi.Function
        ``(t, xhat, x) -> x_hat``: the full-state estimate (measured components from
        the output, the rest from ``xhat``).
    gain : casadi.Function or None
        ``t -> L(t)``, the output-injection gain, where the observer has one.
    """

    f: ca.Function
    x0: np.ndarray
    estimate: ca.Function
    gain: ca.Function | None = None


@dataclass(frozen=True)
class FeedbackLaw:
    """A feedback law for one problem.

    Attributes
    ----------
    name : str
        Registry name (``"sfso"``, ``"backstepping"``, ...).
    title : str
        Readable name for tables and plots.
    fn : casadi.Function
        ``(t, x, xhat, xd) -> u``.
    params : dict
        The law's own parameters (gains, windows), as used.
    observer : Observer or None
        Present for output feedback.
    singular : casadi.Function or None
        ``(t, x) -> g`` (scalar) for a law with a singular surface ``g = 0`` (a division by
        it): the law is defined on the side of ``g(t0, x0)``, and the simulator stops where
        ``g`` reaches 0 with status ``"singular"`` and the time.
    """

    name: str
    title: str
    fn: ca.Function
    params: dict = field(default_factory=dict)
    observer: Observer | None = None
    singular: ca.Function | None = None

    @property
    def nxhat(self) -> int:
        return 0 if self.observer is None else int(self.fn.size1_in(2))

    def __call__(self, t, x, xhat=None, xd=None):
        """Evaluate ``u`` numerically at one time."""
        xhat = np.zeros(0) if xhat is None else xhat
        xd = np.zeros(self.fn.size1_in(3)) if xd is None else xd
        return np.array(self.fn(t, x, xhat, xd)).ravel()


_LAWS = {}


def register_law(name, summary, applies=None):
    """Decorator: register ``factory(problem, **params) -> FeedbackLaw`` under ``name``.

    ``applies(problem) -> bool`` tells whether the law is meant for a problem (used to
    choose the default laws of a comparison); by default a law applies everywhere.
    """
    def deco(factory):
        _LAWS[name] = (factory, summary, applies or (lambda problem: True))
        return factory
    return deco


def law_names():
    """Registered law names with a one-line summary each, sorted by name."""
    return {name: entry[1] for name, entry in sorted(_LAWS.items())}


def applicable_laws(problem):
    """Names of the registered laws meant for ``problem``, in registration order."""
    return [name for name, entry in _LAWS.items() if entry[2](problem)]


def law_factory(name):
    """The factory registered under ``name`` (ValueError naming the known laws otherwise)."""
    if name not in _LAWS:
        raise ValueError(f"--laws: unknown law {name!r}; expected one of {sorted(_LAWS)}")
    return _LAWS[name][0]


def make_law(name, problem, **params):
    """Build the law ``name`` for ``problem``.

    Parameters
    ----------
    name : str
        A registered law (:func:`law_names`).
    problem : Problem
    **params
        The law's own parameters (see its factory).

    Returns
    -------
    FeedbackLaw

    Raises
    ------
    ValueError
        For an unknown law (listing the known ones), a law that does not apply to the
        problem, or an unknown parameter.
    """
    factory = law_factory(name)
    allowed = [p for p in inspect.signature(factory).parameters if p != "problem"]
    for key in params:
        if key not in allowed:
            raise ValueError(f"law {name}: unknown parameter {key!r}; expected one of {allowed}")
    return factory(problem, **params)
