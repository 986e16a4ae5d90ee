"""Feedback laws: one interface, one module per family, a registry by name."""
from __future__ import annotations

_LAWS = {}


def law_names():
    """Registered law names with a one-line description each."""
    return {name: doc for name, (factory, doc) in sorted(_LAWS.items())}
