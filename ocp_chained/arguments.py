"""Door checks of the public functions' arguments.

Each check takes a value and the argument's name, and returns the value in the form the
function uses or raises :class:`TypeError` (the wrong kind of value) or :class:`ValueError`
(the right kind, a wrong value) whose message starts with the name, e.g.
``"n_points: expected a whole number >= 2, got 2.5"``. An array is never compared with
``==`` or ``in`` (its truth value is ambiguous), and ``True``/``False`` are not numbers here.

A base-layer module: it imports nothing of the package (``problem.as_problem`` checks a
problem argument).
"""
from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

__all__ = ["describe", "as_int", "as_number", "as_bool", "as_choice", "as_str", "as_path", "as_names",
           "as_callable", "as_floats"]


def describe(value):
    """A short text for ``value`` in a message: the ``repr`` of ``None``, a number or a short
    string, the shape of an array, else the type's name."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, (bool, numbers.Number)) or (isinstance(value, str) and len(value) <= 80):
        return repr(value)
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    return type(value).__name__


def _span(lo, hi):
    if lo is not None and hi is not None:
        return f" from {lo} to {hi}"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def _scalar(value):
    """``value`` as a Python scalar when it is a real number (numpy scalars and 0-d arrays
    too), else ``None``; ``bool`` is not a number."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return value


def as_int(value, name, lo=None, hi=None):
    """A whole number.

    Parameters
    ----------
    value : object
        An integer (numpy integers too) or a float with a whole value (``51.0``).
    name : str
        The argument's name, which starts the message.
    lo, hi : int, optional
        Inclusive bounds.

    Returns
    -------
    int

    Raises
    ------
    TypeError
        Not a number (``None``, a string, an array, ``True``/``False``).
    ValueError
        Not whole (``2.5``, NaN, infinity), or outside ``[lo, hi]``.
    """
    what = f"{name}: expected a whole number{_span(lo, hi)}, got {describe(value)}"
    number = _scalar(value)
    if number is None:
        raise TypeError(what)
    if not isinstance(number, numbers.Integral):
        if not math.isfinite(number) or not float(number).is_integer():
            raise ValueError(what)
    number = int(number)
    if (lo is not None and number < lo) or (hi is not None and number > hi):
        raise ValueError(what)
    return number


def as_number(value, name, lo=None, hi=None, positive=False, finite=True):
    """A real number.

    Parameters
    ----------
    value : object
        An int or float (numpy scalars and 0-d arrays too).
    name : str
        The argument's name, which starts the message.
    lo, hi : float, optional
        Inclusive bounds.
    positive : bool, default False
        Require ``value > 0``.
    finite : bool, default True
        Reject infinities (NaN is always rejected).

    Returns
    -------
    float

    Raises
    ------
    TypeError
        Not a number (``None``, a string, an array, ``True``/``False``).
    ValueError
        NaN, an infinity (with ``finite``), or out of range.
    """
    kind = "a positive number" if positive else "a finite number" if finite else "a number"
    what = f"{name}: expected {kind}{_span(lo, hi)}, got {describe(value)}"
    number = _scalar(value)
    if number is None:
        raise TypeError(what)
    number = float(number)
    if math.isnan(number) or (finite and math.isinf(number)) or (positive and not number > 0) \
            or (lo is not None and number < lo) or (hi is not None and number > hi):
        raise ValueError(what)
    return number


def as_bool(value, name):
    """``True`` or ``False`` (numpy booleans too).

    Parameters
    ----------
    value : object
    name : str
        The argument's name, which starts the message.

    Returns
    -------
    bool

    Raises
    ------
    TypeError
        Anything else (``0``/``1``, ``None``, a string, an array).
    """
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected True or False, got {describe(value)}")
    return bool(value)


def _alternatives(choices):
    quoted = [repr(c) for c in choices]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def as_choice(value, name, choices):
    """One of the strings ``choices`` (compared only when ``value`` is a string).

    Parameters
    ----------
    value : object
    name : str
        The argument's name, which starts the message.
    choices : sequence of str

    Returns
    -------
    str

    Raises
    ------
    TypeError
        Not a string.
    ValueError
        A string that is not among ``choices``.
    """
    what = f"{name}: expected {_alternatives(choices)}, got {describe(value)}"
    if not isinstance(value, str):
        raise TypeError(what)
    if value not in choices:
        raise ValueError(what)
    return value


def as_str(value, name, optional=False, what="a string"):
    """A non-empty string (or ``None`` when ``optional``).

    Parameters
    ----------
    value : object
    name : str
        The argument's name, which starts the message.
    optional : bool, default False
        Accept ``None`` (returned as is).
    what : str
        What the message says is expected.

    Returns
    -------
    str or None

    Raises
    ------
    TypeError
        Not a string.
    ValueError
        The empty string.
    """
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected {what}, got {describe(value)}")
    if not value:
        raise ValueError(f"{name}: expected {what}, got ''")
    return value


def as_path(value, name, optional=False):
    """A file or folder path: a non-empty string or an :class:`os.PathLike`.

    Parameters
    ----------
    value : object
    name : str
        The argument's name, which starts the message.
    optional : bool, default False
        Accept ``None`` (returned as is).

    Returns
    -------
    pathlib.Path or None

    Raises
    ------
    TypeError
        Neither a string nor path-like (bytes included).
    ValueError
        The empty string.
    """
    if value is None and optional:
        return None
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}: expected a path (a string or a pathlib.Path), got {describe(value)}")
    value = os.fspath(value)
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected a path (a string or a pathlib.Path), got bytes")
    if not value:
        raise ValueError(f"{name}: expected a path, got ''")
    return Path(value)


def as_names(value, name, optional=True):
    """A list of strings (e.g. law names), or ``None`` when ``optional``.

    Parameters
    ----------
    value : object
        A list, tuple or other iterable of strings; a single string is refused (it would
        be read as its characters).
    name : str
        The argument's name, which starts the message.
    optional : bool, default True
        Accept ``None`` (returned as is).

    Returns
    -------
    list of str or None

    Raises
    ------
    TypeError
        Not an iterable of strings.
    """
    if value is None and optional:
        return None
    if isinstance(value, str):
        raise TypeError(f"{name}: expected a list of names, got the string {describe(value)} "
                        f"(write [{value!r}])")
    if isinstance(value, (bytes, Mapping)) or not isinstance(value, Iterable):
        raise TypeError(f"{name}: expected a list of names, got {describe(value)}")
    names = list(value)
    for item in names:
        if not isinstance(item, str):
            raise TypeError(f"{name}: expected a list of names (strings); one item is {describe(item)}")
    return [str(item) for item in names]


def as_callable(value, name, optional=True):
    """A callable, or ``None`` when ``optional``.

    Parameters
    ----------
    value : object
    name : str
        The argument's name, which starts the message.
    optional : bool, default True
        Accept ``None`` (returned as is).

    Returns
    -------
    callable or None

    Raises
    ------
    TypeError
        Not callable.
    """
    if value is None and optional:
        return None
    if not callable(value):
        raise TypeError(f"{name}: expected a callable, got {describe(value)}")
    return value


def as_floats(value, name, optional=False):
    """An array of floats (its shape is the caller's to check).

    Parameters
    ----------
    value : object
        A number, a sequence of numbers, or an array.
    name : str
        The argument's name, which starts the message.
    optional : bool, default False
        Accept ``None`` (returned as is).

    Returns
    -------
    numpy.ndarray or None
        ``numpy.asarray(value, dtype=float)``.

    Raises
    ------
    TypeError
        Not numbers: ``None``, a string (even ``"1.5"``), a dict, or items that are not numbers.
    """
    if value is None and optional:
        return None
    if value is None or isinstance(value, (str, bytes, Mapping)):
        raise TypeError(f"{name}: expected numbers (an array), got {describe(value)}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected numbers (an array), got {describe(value)}") from None
