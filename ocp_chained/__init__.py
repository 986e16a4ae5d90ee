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
"""
from importlib.metadata import PackageNotFoundError, version

from . import laws
from .compare import Comparison, compare
from .gramians import ucc_report
from .interop import closed_loop, linearize, to_control
from .notebook import SavedComparison
from .optimal import OptimalSolution, solve_optimal
from .problem import Problem, ProblemError, load_problem
from .report import report
from .robustness import robustness
from .resources import builtin_names
from .riccati import solve_riccati
from .simulate import Trajectory, simulate

try:
    __version__ = version("ocp_chained")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0"

__all__ = ["Problem", "ProblemError", "load_problem", "builtin_names", "solve_optimal",
           "OptimalSolution", "solve_riccati", "ucc_report", "laws", "simulate", "Trajectory",
           "compare", "Comparison", "SavedComparison", "report", "robustness",
           "to_control", "closed_loop", "linearize", "__version__"]
