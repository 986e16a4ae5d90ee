"""Symbolic model library: a registry from model kind to factory.

Each factory takes keyword parameters and returns a :class:`~ocp_chained.models.base.Model`.
"""
from __future__ import annotations

from .base import Model, Transform, build_model, conventional_error_system

_REGISTRY = {}


def register(kind):
    """Decorator: register ``factory(**params) -> Model`` under ``kind``."""
    def deco(factory):
        _REGISTRY[kind] = factory
        return factory
    return deco


def _registry():
    """``_REGISTRY``, with the models of installed plugins (entry points, loaded on first use)."""
    from ..plugins import MODEL_GROUP, load_entry_points
    load_entry_points((MODEL_GROUP,))
    return _REGISTRY


def model_kinds():
    """Names of the registered model kinds, sorted."""
    return sorted(_registry())


def model_factory(kind):
    """The factory registered under ``kind`` (ValueError listing the known kinds otherwise)."""
    if kind not in _registry():
        raise ValueError(f"model.kind: unknown model {kind!r}; expected one of {model_kinds()}")
    return _REGISTRY[kind]


def get_model(kind, **params) -> Model:
    """Build the model ``kind`` with the given parameters.

    Raises
    ------
    ValueError
        For an unknown kind (the message lists the known ones) or bad parameters.
    """
    return model_factory(kind)(**params)


# Importing the families fills the registry.
from . import chained, custom, mechanical, second_order, vehicles  # noqa: E402,F401
from . import aerial  # noqa: E402,F401  ([Watanabe 2009])
from . import uncertain  # noqa: E402,F401  (after vehicles: the unicycle is an instance)

__all__ = ["Model", "Transform", "build_model", "conventional_error_system", "get_model",
           "model_factory", "model_kinds", "register"]
