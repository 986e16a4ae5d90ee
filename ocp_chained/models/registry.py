"""The registry from model kind to factory (filled by the model families and by plugins)."""
from __future__ import annotations

from ..plugins import MODEL_GROUP, load_entry_points, model_with_kind

_REGISTRY = {}


def register(kind):
    """Decorator: register ``factory(**params) -> Model`` under ``kind``."""
    def deco(factory):
        _REGISTRY[kind] = factory
        return factory
    return deco


def register_plugin(kind, factory):
    """Register a plugin's (or a user module's) factory: its models say ``kind``."""
    _REGISTRY[kind] = model_with_kind(factory, kind)


def _registry():
    """``_REGISTRY``, with the models of installed plugins (entry points, loaded on first use)."""
    load_entry_points(MODEL_GROUP, _REGISTRY.keys, register_plugin)
    return _REGISTRY


def model_kinds():
    """Names of the registered model kinds, sorted."""
    return sorted(_registry())


def model_factory(kind):
    """The factory registered under ``kind`` (ValueError listing the known kinds otherwise)."""
    if kind not in _registry():
        raise ValueError(f"model.kind: unknown model {kind!r}; expected one of {model_kinds()}")
    return _REGISTRY[kind]


def get_model(kind, **params):
    """Build the model ``kind`` with the given parameters.

    Raises
    ------
    ValueError
        For an unknown kind (the message lists the known ones) or bad parameters.
    """
    return model_factory(kind)(**params)
