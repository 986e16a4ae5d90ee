"""ocp_chained: optimal control of chained-form, nonholonomic and underactuated systems.

The public API:

- :func:`load_problem` / :class:`Problem`: problem files (TOML) and validation.
- :mod:`ocp_chained.models`: symbolic CasADi models and their chained-form transforms.
- :func:`solve_optimal` -> :class:`OptimalSolution`: the true optimum (direct collocation).
- :func:`solve_riccati`, :func:`ucc_report`: Riccati solutions, controllability checks.
- :mod:`ocp_chained.laws`, :func:`simulate`: feedback laws and closed-loop simulation.
- :func:`compare` -> :class:`Comparison`, :func:`report`: laws against the optimum.
- :func:`to_control`, :func:`closed_loop`, :func:`linearize`: python-control systems
  (``FeedbackLaw.to_control`` for a law); :meth:`Comparison.from_json` -> :class:`SavedComparison`.
- :func:`robustness`: a robust law over the ``[uncertainty]`` box, each true plant against its own optimum.
- :func:`sweep` -> :class:`Sweep`: one problem over a grid of initial states, parameters or horizons.
"""
import importlib
import sys
import types
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ocp_chained")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"

_EXPORTS = {
    "Problem": "problem", "ProblemError": "problem", "load_problem": "problem",
    "builtin_names": "resources", "solve_optimal": "optimal", "OptimalSolution": "optimal",
    "solve_riccati": "riccati", "ucc_report": "gramians", "simulate": "simulate",
    "Trajectory": "simulate", "compare": "compare", "Comparison": "compare",
    "SavedComparison": "notebook", "report": "report", "robustness": "robustness",
    "to_control": "interop", "closed_loop": "interop", "linearize": "interop",
    "sweep": "sweep", "Sweep": "sweep",
}
"""Public name -> the module that defines it, imported on first use (so that importing
the package, e.g. for the command line's ``list``, loads neither SciPy nor matplotlib)."""


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name == "laws":
        value = importlib.import_module(".laws", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | {"laws"})


class _Package(types.ModuleType):
    """The package: importing a submodule that shares its name with the function it defines
    (``compare``, ``report``, ``robustness``, ``simulate``) keeps the function as the
    package's attribute, as eager ``from .compare import compare`` did."""

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name) == name:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


__all__ = ["Problem", "ProblemError", "load_problem", "builtin_names", "solve_optimal",
           "OptimalSolution", "solve_riccati", "ucc_report", "laws", "simulate", "Trajectory",
           "compare", "Comparison", "SavedComparison", "report", "robustness",
           "to_control", "closed_loop", "linearize", "sweep", "Sweep", "__version__"]
