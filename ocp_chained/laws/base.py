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
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..arguments import describe
from ..fastcall import FastFunction
from ..plugins import LAW_GROUP, guarded_applies, load_entry_points
from ..problem import as_problem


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
    errors : casadi.Function or None
        ``(t, x, xhat) -> errors``: the estimation errors the observer's design drives to
        zero, where the law declares them (shown by the comparison and the report).
    """

    f: ca.Function
    x0: np.ndarray
    estimate: ca.Function
    gain: ca.Function | None = None
    errors: ca.Function | None = None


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
        """Evaluate ``u`` numerically at one time (through a buffer: no DM conversions)."""
        fast = self.__dict__.get("_fast")
        if fast is None:
            fast = FastFunction(self.fn)
            object.__setattr__(self, "_fast", fast)  # built on first use, not part of the value
        xhat = np.zeros(self.fn.nnz_in(2)) if xhat is None else xhat
        xd = np.zeros(self.fn.nnz_in(3)) if xd is None else xd
        return fast(t, x, xhat, xd)[0].ravel()

    def __getstate__(self):  # the buffer is rebuilt where the law is used
        return {k: v for k, v in self.__dict__.items() if k != "_fast"}

    def to_control(self, problem=None, name=None):
        """The law as a python-control controller (``control.NonlinearIOSystem``).

        Its states are the observer's (``xhat1, ...``; none for state feedback), evolving by
        ``xhat' = f(t, xhat, x, u)`` with ``u`` the law's own output, as in
        :func:`ocp_chained.simulate`; its output is ``u = fn(t, x, xhat, x_d)``.

        Parameters
        ----------
        problem : Problem, optional
            The problem the law was built for: inputs are named ``problem.state_names`` and
            outputs ``problem.input_names`` (matching :func:`ocp_chained.interop.to_control`,
            so ``ct.interconnect`` connects them by name), and ``x_d(t)`` is the problem's
            reference state. Without it the ports are ``x[i]`` (then ``xd[i]`` for a law that
            reads the reference state) and ``u[i]``.
        name : str, optional
            The system's name (default: the law's name).

        Returns
        -------
        control.NonlinearIOSystem

        Raises
        ------
        ValueError
            For a hybrid law (its mode schedule is not a state-space system) or a problem of
            other dimensions. The singular surface of a law is not watched: python-control
            integrates through it.
        """
        import control as ct  # the one law method that needs python-control

        if hasattr(self, "modes"):
            raise ValueError(f"law {self.name}: a hybrid law (modes switched by a schedule) has no "
                             "python-control form; simulate it with ocp_chained.simulate")
        fn, nh = self.fn, self.nxhat
        nx, nxd, nu = fn.size1_in(1), fn.size1_in(3), fn.size1_out(0)
        t, x, xh, xd = (ca.SX.sym(s, n) for s, n in (("t", 1), ("x", nx), ("xhat", nh), ("xd", nxd)))
        u = fn(t, x, xh, xd)
        dxh = self.observer.f(t, xh, x, u) if nh else ca.SX(0, 1)
        both = ca.Function("law", [t, x, xh, xd], [u, dxh])
        if problem is not None:
            if (problem.nx, problem.nxd, problem.nu) != (nx, nxd, nu):
                raise ValueError(f"problem: law {self.name} was built for {nx} states and {nu} inputs, "
                                 f"not for {problem.name!r} ({problem.nx} and {problem.nu})")
            inputs, outputs = list(problem.state_names), list(problem.input_names)
            ref = (lambda tk, w: problem.reference_state(tk)[0]) if nxd else (lambda tk, w: np.zeros(0))
        else:
            inputs = [f"x[{i}]" for i in range(nx)] + [f"xd[{i}]" for i in range(nxd)]
            outputs = [f"u[{i}]" for i in range(nu)]
            ref = lambda tk, w: w[nx:]  # noqa: E731 (x_d is an input)

        def evaluate(tk, s, w):
            return both(tk, w[:nx], s, ref(tk, w))

        def output(tk, s, w, params):
            return np.array(evaluate(tk, s, w)[0]).ravel()

        def update(tk, s, w, params):
            return np.array(evaluate(tk, s, w)[1]).ravel()

        return ct.NonlinearIOSystem(update if nh else None, output, inputs=inputs, outputs=outputs,
                                    states=[f"xhat{i + 1}" for i in range(nh)] if nh else None,
                                    name=name or self.name)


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


def _register_plugin(name, factory):
    """Register a plugin's law: its summary from ``factory.summary`` or the docstring's first
    line, its ``applies`` guarded (a raising ``applies`` means not applicable)."""
    summary = getattr(factory, "summary", None) or (inspect.getdoc(factory) or name).splitlines()[0]
    applies = getattr(factory, "applies", None)
    register_law(name, summary, applies and guarded_applies(name, applies))(factory)


def _registry():
    """``_LAWS``, with the laws of installed plugins (entry points, loaded on first use)."""
    load_entry_points(LAW_GROUP, _LAWS.keys, _register_plugin)
    return _LAWS


def law_names():
    """Registered law names with a one-line summary each, sorted by name."""
    return {name: entry[1] for name, entry in sorted(_registry().items())}


def applicable_laws(problem):
    """Names of the registered laws meant for ``problem``, in registration order."""
    return [name for name, entry in _registry().items() if entry[2](problem)]


def law_factory(name, argument="--laws"):
    """The factory registered under ``name`` (TypeError for a name that is not a string,
    ValueError naming the known laws for an unknown one; the message starts with
    ``argument``, the name of the argument that gave it)."""
    if not isinstance(name, str):
        raise TypeError(f"{argument}: expected a law's name (ocp_chained.laws.law_names()), got {describe(name)}")
    if name not in _registry():
        raise ValueError(f"{argument}: unknown law {name!r}; expected one of {sorted(_LAWS)}")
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
    TypeError
        ``name`` not a string, or ``problem`` not a Problem (the message names it).
    ValueError
        For an unknown law (listing the known ones), a law that does not apply to the
        problem, or an unknown parameter.
    """
    factory = law_factory(name, "name")
    problem = as_problem(problem)
    allowed = [p for p in inspect.signature(factory).parameters if p != "problem"]
    for key in params:
        if key not in allowed:
            raise ValueError(f"law {name}: unknown parameter {key!r}; expected one of {allowed}")
    return factory(problem, **params)


SHARED = ("riccati", "workspace")
"""Factory arguments that the comparison hands over (one Riccati solution and one
:class:`Workspace` for every law), not parameters a user sets."""


class Workspace:
    """What the laws of one problem and one Riccati solution share, built once.

    A comparison makes one and hands it to every factory that takes ``workspace``; a
    factory asks it for a piece by a key that names everything the piece depends on
    besides the problem and the Riccati solution (e.g. the observer's window), so two laws
    with the same key get the same object and nothing else.
    """

    def __init__(self):
        self._pieces = {}

    def get(self, key, build):
        """The piece ``key``, built by ``build()`` the first time it is asked for."""
        if key not in self._pieces:
            self._pieces[key] = build()
        return self._pieces[key]


def shared_arguments(name, riccati, workspace):
    """The :data:`SHARED` arguments that law ``name``'s factory takes."""
    taken = inspect.signature(law_factory(name)).parameters
    return {k: v for k, v in (("riccati", riccati), ("workspace", workspace)) if k in taken}


@dataclass(frozen=True)
class LawParameter:
    """One settable parameter of a law: ``name``, ``default`` and ``doc`` (from the factory's
    numpydoc "Parameters" section: type, default and meaning, units where the docstring says)."""

    name: str
    default: object
    doc: str


def law_parameters(name):
    """The settable parameters of the law ``name``, in the factory's order.

    Returns
    -------
    list of LawParameter
    """
    factory = law_factory(name)
    docs = _parameter_docs(inspect.getdoc(factory) or "")
    return [LawParameter(p.name, p.default, docs.get(p.name, ""))
            for p in inspect.signature(factory).parameters.values()
            if p.name != "problem" and p.name not in SHARED]


def _parameter_docs(doc):
    """``{name: "type, default ...: meaning"}`` from a numpydoc Parameters section."""
    lines = doc.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Parameters") + 2
    except StopIteration:
        return {}
    out, names, text = {}, [], []

    def flush():
        for n in names:
            out[n] = " ".join(" ".join(text).split())

    for line in lines[start:]:
        if line.strip() and set(line.strip()) == {"-"}:  # the next section's underline
            break
        if line and not line.startswith(" "):
            if names:
                flush()
                if not line.strip():
                    break
            head, _, kind = line.partition(":")
            names, text = [n.strip() for n in head.split(",")], [kind.strip() + ":"] if kind.strip() else []
        elif names:
            text.append(line.strip())
    if names:
        flush()
    return {k: v.rstrip(":") for k, v in out.items()}


def check_law_params(name, params, field):
    """Validate user-given parameters of the law ``name`` (from ``[laws.NAME]`` or ``--law-set``).

    A key must be a settable parameter; a value must have the kind of its default (a
    number for a number, ``true``/``false`` for a flag, a string for a string; any JSON value
    where the default is ``None`` or a list). The factory checks ranges when the law is built.

    Raises
    ------
    ValueError
        ``"{field}.KEY: ..."`` naming the key and listing the valid ones.
    """
    if not isinstance(params, dict):
        raise ValueError(f"{field}: expected a table of the law's parameters, got {params!r}")
    known = {p.name: p for p in law_parameters(name)}
    for key, value in params.items():
        if key not in known:
            raise ValueError(f"{field}.{key}: unknown parameter of law {name!r}; expected one of {sorted(known)}")
        default = known[key].default
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, (int, float)):
            ok = number
        elif isinstance(default, str):
            ok = isinstance(value, str)
        else:
            ok = value is None or number or isinstance(value, (str, bool, list, tuple, dict))
        if not ok:
            raise ValueError(f"{field}.{key}: expected a value like the default {default!r} "
                             f"({type(default).__name__}), got {value!r}")
        if not _finite(value):
            raise ValueError(f"{field}.{key}: expected finite numbers, got {value!r}")
    return dict(params)


def _finite(value):
    """Whether every number in ``value`` (nested lists and tables too) is finite."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    return True


def law_params(problem, name):
    """The parameters the problem's ``[laws.NAME]`` table gives the law ``name``, validated
    (:func:`check_law_params`, field ``laws.NAME``); ``{}`` when it gives none."""
    return check_law_params(name, problem.law_params.get(name, {}), f"laws.{name}")


def check_problem_laws(problem):
    """Validate every ``[laws.NAME]`` table of ``problem`` (before any computing).

    Raises
    ------
    ValueError
        ``"laws.NAME: unknown law ..."`` or ``"laws.NAME.KEY: ..."``.
    """
    for name in problem.law_params:
        if name not in _registry():
            raise ValueError(f"laws.{name}: unknown law; expected one of {sorted(_LAWS)}")
        law_params(problem, name)


def make_problem_law(name, problem, **extra):
    """:func:`make_law` with the parameters of the problem's ``[laws.NAME]`` table (and
    ``extra``, e.g. a shared Riccati solution); a parameter the factory rejects is named as
    the problem file names it (``laws.NAME.KEY``)."""
    params = law_params(problem, name)
    try:
        return make_law(name, problem, **params, **extra)
    except ValueError as exc:
        text = str(exc)
        head = f"law {name}: "
        if params and text.startswith(head):
            rest = text[len(head):]
            key = next((k for k in params if rest.startswith((f"{k}:", f"{k} "))), None)
            if key is not None:
                raise ValueError(f"laws.{name}.{key}: {rest[len(key):].lstrip(': ')}") from None
            raise ValueError(f"laws.{name}: {rest}") from None
        raise
