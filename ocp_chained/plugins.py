"""Models and laws of other packages: entry points, and user modules named by a problem file.

**Entry points.** A package registers models and laws in its ``pyproject.toml``::

    [project.entry-points."ocp_chained.models"]
    my_robot = "mypkg.models:my_robot"        # factory(**params) -> Model

    [project.entry-points."ocp_chained.laws"]
    my_law = "mypkg.laws:my_law"              # factory(problem, **params) -> FeedbackLaw

The entry point's name is the registered name. A law factory may carry the attributes
``summary`` (one line for ``ocp-chained list``; default: the first line of its docstring)
and ``applies`` (``applies(problem) -> bool``, the problems it is meant for; default: every
problem). The entry points are loaded once, the first time a registry is used
(:func:`load_entry_points`); one that raises at import, is not callable or takes a name
already registered gives a :class:`PluginWarning` naming it and is skipped: the rest of the
workbench keeps working.

**User modules** (code execution). A problem file may name a model factory by module path,
``model.kind = "mypkg.models:my_robot"``. Importing a module runs its code, so this is
refused unless explicitly allowed: ``ocp-chained ... --allow-module``, or in Python the
:func:`allowing_modules` context. Problem text is otherwise never executed.
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import importlib
import importlib.metadata
import re
import warnings

__all__ = ["LAW_GROUP", "MODEL_GROUP", "PluginWarning", "allowing_modules", "guarded_applies",
           "load_entry_points", "model_with_kind", "resolve_module_kind"]

MODEL_GROUP, LAW_GROUP = "ocp_chained.models", "ocp_chained.laws"
_MODULE_KIND = re.compile(r"[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*\Z")
_loaded = set()
_allow_modules = contextvars.ContextVar("ocp_chained_allow_modules", default=False)


class PluginWarning(UserWarning):
    """A plugin could not be loaded (it is skipped)."""


def _warn(group, name, value, why):
    warnings.warn(f"ocp_chained plugin {name!r} ({value}, entry point group {group}) skipped: {why}",
                  PluginWarning, stacklevel=3)


def model_with_kind(factory, kind):
    """``factory`` registered as ``kind``: the models it builds say ``kind`` (same signature)."""
    @functools.wraps(factory)
    def build(**params):
        model = factory(**params)
        return model if model.kind == kind else dataclasses.replace(model, kind=kind)
    return build


def guarded_applies(name, applies):
    """``applies`` of the plugin law ``name``; where it raises: not applicable, with a warning."""
    def check(problem):
        try:
            return bool(applies(problem))
        except Exception as exc:  # noqa: BLE001 - foreign code
            warnings.warn(f"ocp_chained plugin law {name!r}: applies() raised {type(exc).__name__}: {exc}; "
                          "taken as not applicable", PluginWarning, stacklevel=2)
            return False
    return check


def load_entry_points(group, names, register):
    """Register the factories of every installed plugin of one entry-point group, once.

    The registry calls this with its own functions (so this module knows no registry).

    Parameters
    ----------
    group : str
        ``MODEL_GROUP`` or ``LAW_GROUP``.
    names : callable
        ``() -> collection`` of the names registered so far.
    register : callable
        ``(name, factory)``: registers a plugin's factory.

    Warns
    -----
    PluginWarning
        For each entry point that raises at import, is not callable or clashes with a
        registered name (it is skipped).
    """
    if group in _loaded:
        return
    _loaded.add(group)  # first: a plugin that uses the registries does not load again
    for ep in sorted(importlib.metadata.entry_points(group=group), key=lambda e: e.name):
        try:
            factory = ep.load()
        except Exception as exc:  # noqa: BLE001 - any failure of foreign code is reported
            _warn(group, ep.name, ep.value, f"import failed: {type(exc).__name__}: {exc}")
            continue
        if not callable(factory):
            _warn(group, ep.name, ep.value, f"{type(factory).__name__} is not a factory (not callable)")
            continue
        if ep.name in names():
            kind = "model kind" if group == MODEL_GROUP else "law"
            _warn(group, ep.name, ep.value, f"the {kind} {ep.name!r} is already registered")
            continue
        register(ep.name, factory)


@contextlib.contextmanager
def allowing_modules(allowed=True):
    """Within the block, problem files may name user modules (``model.kind = "pkg.mod:fn"``).

    This imports and runs the named module's code: allow it only for problem files you
    trust. ``ocp-chained --allow-module`` runs the command in this context.
    """
    token = _allow_modules.set(bool(allowed))
    try:
        yield
    finally:
        _allow_modules.reset(token)


def modules_allowed():
    """Whether user modules are allowed here (inside :func:`allowing_modules`): what a sweep
    hands to its worker processes, which build the problem again."""
    return _allow_modules.get()


def is_module_kind(text):
    """Whether ``text`` has the form ``package.module:factory`` of a user module."""
    return isinstance(text, str) and _MODULE_KIND.match(text) is not None


def resolve_module_kind(text, kinds, register, allowed=None):
    """Register the model factory named ``"package.module:factory"`` under that very text.

    Parameters
    ----------
    text : str
        ``"package.module:factory"``.
    kinds : callable
        ``() -> collection`` of the registered model kinds.
    register : callable
        ``(kind, factory)``: registers a model factory (its models then say ``kind``).
    allowed : bool, optional
        Whether importing user modules is allowed (default: inside :func:`allowing_modules`,
        i.e. ``--allow-module``).

    Returns
    -------
    str
        ``text``, now a registered model kind.

    Raises
    ------
    ValueError
        If modules are not allowed, or the module or factory is missing or raises (the
        problem file's loader adds the field, ``model.kind``).
    """
    allowed = _allow_modules.get() if allowed is None else allowed
    if text in kinds():
        return text
    if not allowed:
        raise ValueError(f"{text!r} names a Python module; importing it runs its code, which "
                         "is refused unless allowed: pass --allow-module (Python: "
                         "ocp_chained.plugins.allowing_modules()) for a problem file you trust")
    module_name, _, attr = text.partition(":")
    try:
        obj = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r}: {exc}") from None
    except AttributeError:
        raise ValueError(f"module {module_name!r} has no {attr!r}") from None
    except Exception as exc:  # noqa: BLE001 - the module's own code failed
        raise ValueError(f"importing {module_name!r} raised {type(exc).__name__}: {exc}") from None
    if not callable(obj):
        raise ValueError(f"{text!r} is not a model factory (not callable)")
    register(text, obj)  # (the registry makes its models say the kind)
    return text
