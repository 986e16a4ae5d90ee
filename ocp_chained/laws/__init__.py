"""Feedback laws: one interface (:class:`FeedbackLaw`), one module per family, a registry."""
from .base import FeedbackLaw, Observer, applicable_laws, law_factory, law_names, make_law, register_law

__all__ = ["FeedbackLaw", "Observer", "applicable_laws", "law_factory", "law_names", "make_law",
           "register_law"]
from . import backstepping  # noqa: F401

from . import near_optimal  # noqa: E402,F401  (registers the seed-001 laws)
