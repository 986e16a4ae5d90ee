"""Feedback laws: one interface (:class:`FeedbackLaw`), one module per family, a registry."""
from .base import (FeedbackLaw, LawParameter, Observer, applicable_laws, check_law_params, check_problem_laws,
                   Workspace, law_factory, law_names, law_parameters, law_params, make_law, make_problem_law,
                   register_law, shared_arguments)

# Importing the families registers their laws (in this order: [NearOpt], then [Aneke 2003]).
from . import near_optimal  # noqa: E402,F401
from . import backstepping  # noqa: E402,F401
from . import scaling_switching  # noqa: E402,F401  ([Xi 2003])
from . import sliding  # noqa: E402,F401  ([MPE 2014])
from . import x4  # noqa: E402,F401  ([Watanabe 2009])
from .hybrid import HybridLaw  # noqa: E402

__all__ = ["FeedbackLaw", "HybridLaw", "LawParameter", "Observer", "Workspace", "shared_arguments", "applicable_laws", "check_law_params",
           "check_problem_laws", "law_factory", "law_names", "law_parameters", "law_params", "make_law",
           "make_problem_law", "register_law"]
