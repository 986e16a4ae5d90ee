"""Symbolic model library: a registry from model kind to factory.

Each factory takes keyword parameters and returns a :class:`~ocp_chained.models.base.Model`.
"""
from __future__ import annotations

from .base import Model, Transform, build_model, conventional_error_system
from .registry import get_model, model_factory, model_kinds, register, register_plugin

# Importing the families fills the registry.
from . import chained, custom, mechanical, second_order, vehicles  # noqa: E402,F401
from . import aerial  # noqa: E402,F401  ([Watanabe 2009])
from . import uncertain  # noqa: E402,F401  (after vehicles: the unicycle is an instance)

__all__ = ["Model", "Transform", "build_model", "conventional_error_system", "get_model",
           "model_factory", "model_kinds", "register", "register_plugin"]
