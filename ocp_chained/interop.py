"""python-control interoperability: models, laws and linearisations as ``control`` systems.

- :func:`to_control` gives a problem's model (or its ``[physical]`` plant, driven through the
  chained-form feedback map) as a :class:`control.NonlinearIOSystem` with the problem's state,
  input and output names, so that ``ct.interconnect`` matches signals by name.
- :meth:`FeedbackLaw.to_control <ocp_chained.laws.base.FeedbackLaw.to_control>` gives a law
  (with its observer states, for output feedback) as the matching controller; :func:`closed_loop`
  connects the two.
- :func:`linearize` gives ``A = df/dx``, ``B = df/du`` of the problem's dynamics along the
  reference (``cost.x_ref`` / ``cost.u_ref``, zero error and zero feedback for tracking) or
  along an optimal solution, as a :class:`control.StateSpace`.

The right-hand sides are the problem's own CasADi Functions (built once per system, called with
numbers), so a python-control simulation integrates exactly the equations of
:func:`ocp_chained.simulate`. The reference state ``x_d(t)`` of a tracking problem comes from
the problem's dense reference solution (:meth:`Problem.reference_state`).

python-control integrates with ``scipy.integrate.solve_ivp`` at its default tolerances
(``rtol = 1e-3``); to reproduce :func:`ocp_chained.simulate` to 1e-6 pass
``solve_ivp_method="DOP853", solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13}`` (``"Radau"`` for
the stiff LTV observer of the output-feedback laws)::

    sys, X0 = oc.closed_loop(problem, law)
    r = ct.input_output_response(sys, t, 0, X0, solve_ivp_method="DOP853",
                                 solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13})
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .arguments import as_bool, as_choice, as_floats, as_str
from .optimal import OptimalSolution, solve_optimal
from .problem import as_problem

__all__ = ["to_control", "closed_loop", "linearize"]


def _tunable(params):
    """The real-valued parameters of a model (python-control ``params``; structural integers and
    lists such as a chain length stay fixed)."""
    return {k: float(v) for k, v in params.items() if isinstance(v, float)}


class _Plant:
    """The numeric right-hand side and output of one (problem, coordinates) pair.

    ``params`` other than the problem's rebuild the problem once per distinct set (from its
    ``source_data`` with ``model.params.K`` or ``physical.params.K`` overridden) and cache it.
    """

    def __init__(self, problem, physical):
        self.problem, self.physical = problem, physical
        self.table = "physical" if physical else "model"
        self.defaults = _tunable((problem.physical if physical else problem.model).params)
        self._built = {}
        self._functions(problem, tuple(sorted(self.defaults.items())))

    def _functions(self, problem, key):
        t = ca.SX.sym("t")
        xd = ca.SX.sym("xd", problem.nxd)
        v = ca.SX.sym("v", problem.nu)
        if not self.physical:
            x = ca.SX.sym("x", problem.nx)
            rhs, out = problem.dynamics(t, x, v, xd), x
            q = x
        else:  # as Simulator(coordinates="physical"): u = u_d + v through the inverse input map
            plant = problem.physical
            q = ca.SX.sym("q", plant.nx)
            ud = problem.reference.ud_sx(t) if problem.is_tracking else 0
            rhs = plant.f(t, q, plant.transform.input_inv(q, ud + v))
            xc = plant.transform.state(q)
            out = problem.model.error_map(problem.error)(xc, xd) if problem.is_tracking else xc
        self._built[key] = (problem, ca.Function("plant", [t, q, v, xd], [rhs, out]))
        return self._built[key]

    def _get(self, params):
        values = {**self.defaults, **{k: float(v) for k, v in (params or {}).items() if k in self.defaults}}
        key = tuple(sorted(values.items()))
        if key in self._built:
            return self._built[key]
        changed = {f"{self.table}.params.{k}": v for k, v in values.items()}  # rebuilt once per set
        return self._functions(self.problem.with_overrides(changed), key)

    def _eval(self, t, q, v, params):
        problem, fn = self._get(params)
        xd = problem.reference_state(t)[0] if problem.nxd else np.zeros(0)
        return fn(t, q, v, xd)

    def update(self, t, q, v, params):
        return np.array(self._eval(t, q, v, params)[0]).ravel()

    def output(self, t, q, v, params):
        return np.array(self._eval(t, q, v, params)[1]).ravel()


def to_control(problem, physical=False, name=None):
    """The problem's model (or physical plant) as a python-control system.

    Parameters
    ----------
    problem : Problem
    physical : bool, default False
        ``False``: the problem's own system ``x' = f(t, x, u, x_d(t))`` (the tracking-error
        system of a tracking problem), states and outputs named ``problem.state_names``.
        ``True``: the ``[physical]`` plant in its own coordinates (states
        ``problem.physical.states``), driven by the problem's input through the transform's
        feedback map (``w = input_inv(q, u_d(t) + v)``) and putting out the problem's state
        (the error of the transformed state), as :class:`~ocp_chained.simulate.Simulator` does
        with ``coordinates="physical"``.
    name : str, optional
        The system's name (default: the problem's name, with ``_physical`` for the plant).

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``problem.input_names``, outputs ``problem.state_names``; ``params`` the
        model's (or plant's) real-valued parameters. Other values passed as ``params`` to
        python-control (e.g. ``ct.input_output_response(..., params={"l": 0.6})``) are used:
        the problem is rebuilt once for each new set.

    Raises
    ------
    TypeError
        For an argument of the wrong type, naming it.
    ValueError
        ``physical=True`` for a problem without a ``[physical]`` plant.
    """
    import control as ct  # imported on use: it adds ~0.6 s to the package's import

    problem = as_problem(problem)
    physical = as_bool(physical, "physical")
    as_str(name, "name", optional=True)
    if physical and problem.physical is None:
        raise ValueError(f"physical: problem {problem.name!r} has no [physical] plant")
    plant = _Plant(problem, physical)
    states = problem.physical.states if physical else problem.state_names
    return ct.NonlinearIOSystem(plant.update, plant.output, inputs=list(problem.input_names),
                                outputs=list(problem.state_names), states=list(states),
                                params=dict(plant.defaults),
                                name=name or (problem.name + ("_physical" if physical else "")))


def closed_loop(problem, law, physical=False):
    """The closed loop of ``problem`` under ``law`` in python-control, with its initial state.

    Parameters
    ----------
    problem : Problem
    law : FeedbackLaw
    physical : bool
        The plant of :func:`to_control`.

    Returns
    -------
    system : control.InterconnectedSystem
        ``ct.interconnect`` of the plant and the law's controller (signals matched by name),
        no external inputs, outputs the problem's state then the input.
    X0 : ndarray
        The plant's initial state (``problem.x0``, or the physical state mapping to it) followed
        by the observer's initial state.

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it (``physical`` as :func:`to_control`).
    """
    import control as ct
    from .laws import FeedbackLaw

    problem = as_problem(problem)
    physical = as_bool(physical, "physical")
    if not isinstance(law, FeedbackLaw):
        raise TypeError(f"law: expected a FeedbackLaw (ocp_chained.laws.make_law(name, problem)), "
                        f"got {type(law).__name__}")
    plant = to_control(problem, physical)
    ctrl = law.to_control(problem)
    sys = ct.interconnect([plant, ctrl], inplist=[], outlist=list(problem.state_names) + list(problem.input_names),
                          name=f"{problem.name}_{law.name}")
    q0 = problem.x0
    if physical:
        xd0 = problem.reference.x0 if problem.is_tracking else None
        xc = np.array(problem.model.error_inverse(problem.error)(q0, xd0)).ravel() if problem.is_tracking else q0
        q0 = np.array(problem.physical.transform.state_inv(xc)).ravel()
    xh0 = np.asarray(law.observer.x0, float) if law.observer is not None else np.zeros(0)
    return sys, np.concatenate([q0, xh0])


def _operating_points(problem, t, along, solution):
    """``(x, u)`` arrays ``(K, nx)``, ``(K, nu)`` at the times ``t``."""
    if along == "reference":  # (else "optimum": linearize checked it)
        return problem.state_target(t), problem.input_target(t)
    if solution is None:
        solution = solve_optimal(problem)
    ts = np.asarray(solution.t, float)
    if np.any(np.diff(ts) <= 0):
        raise ValueError("solution: its time grid must increase strictly")
    if t.min() < ts[0] - 1e-12 or t.max() > ts[-1] + 1e-12:
        raise ValueError(f"t: expected times in the solution's [{ts[0]:g}, {ts[-1]:g}]")
    # linear interpolation between the solution's samples (exact at its grid points)
    lin = lambda Y: np.array([np.interp(t, ts, col) for col in np.asarray(Y).T]).T  # noqa: E731
    return lin(solution.x), lin(solution.u)


MAX_LINEARIZATIONS = 100000
"""The most times :func:`linearize` takes in one call."""


def linearize(problem, t, along="reference", solution=None):
    """The linearisation of the problem's dynamics at time ``t``.

    Parameters
    ----------
    problem : Problem
    t : float or array_like
        One time, or several (one system each; the Jacobian graph is built once), within
        the horizon (``horizon.t0`` to ``horizon.tf``, or the upper ``tf_bounds`` for a free
        final time); at most :data:`MAX_LINEARIZATIONS`.
    along : {"reference", "optimum"}
        ``"reference"``: at ``x = cost.x_ref(t)``, ``u = cost.u_ref(t)`` (zero without them;
        for a tracking problem zero error and zero feedback, i.e. along the reference
        trajectory). ``"optimum"``: at the optimal state and control, linearly interpolated
        between the samples of ``solution``.
    solution : OptimalSolution, optional
        The optimum for ``along="optimum"`` (solved with the default preset when omitted).

    Returns
    -------
    control.StateSpace or list of control.StateSpace
        ``A = df/dx``, ``B = df/du`` (exact, by CasADi's automatic differentiation), ``C = I``,
        ``D = 0``, signals named like :func:`to_control`'s.

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it (``t`` outside the horizon: ValueError).
    """
    import control as ct

    problem = as_problem(problem)
    as_choice(along, "along", ("reference", "optimum"))
    if solution is not None and not isinstance(solution, OptimalSolution):
        raise TypeError(f"solution: expected an OptimalSolution (ocp_chained.solve_optimal), got {type(solution).__name__}")
    times = np.atleast_1d(as_floats(t, "t"))
    if times.ndim != 1 or not np.all(np.isfinite(times)):
        raise ValueError(f"t: expected a finite time or a list of times, got {t!r}")
    if times.size > MAX_LINEARIZATIONS:
        raise ValueError(f"t: {times.size} times; at most {MAX_LINEARIZATIONS} linearisations a call")
    t_end = max(problem.tf_bounds) if problem.free_time else problem.tf
    outside = times[(times < problem.t0) | (times > t_end)]
    if outside.size:
        raise ValueError(f"t: {float(outside[0])!r} is outside the horizon [{problem.t0!r}, {t_end!r}]")
    X, U = _operating_points(problem, times, along, solution)
    ts, x, u = ca.SX.sym("t"), ca.SX.sym("x", problem.nx), ca.SX.sym("u", problem.nu)
    xd = ca.SX.sym("xd", problem.nxd)
    f = problem.dynamics(ts, x, u, xd)
    jac = ca.Function("AB", [ts, x, u, xd], [ca.jacobian(f, x), ca.jacobian(f, u)])
    XD = problem.reference_state(times) if problem.nxd else np.zeros((times.size, 0))
    names = dict(states=list(problem.state_names), inputs=list(problem.input_names),
                 outputs=list(problem.state_names))
    out = []
    for k, tk in enumerate(times):
        A, B = (np.array(M) for M in jac(tk, X[k], U[k], XD[k]))
        out.append(ct.ss(A, B, np.eye(problem.nx), np.zeros((problem.nx, problem.nu)),
                         name=f"{problem.name}_lin_{k}" if times.size > 1 else f"{problem.name}_lin", **names))
    return out if np.ndim(t) else out[0]
