"""Validation of user-given Ipopt options (``[ipopt]`` tables, ``--ipopt KEY=VALUE``).

Ipopt itself is the authority on its options: each option is tried on a one-variable NLP
(CasADi checks the name against Ipopt's list, Ipopt checks the type, range and, for string
options, the valid settings), and a ``linear_solver`` is tried by solving it, since a
solver that is listed but not installed (e.g. ``ma57`` without HSL) only fails then.
Ipopt's own messages are kept off the terminal; the error names the field and says why.

Before Ipopt sees an option, the workbench's own policy is applied, and nothing is tried
that could touch a file or change the problem solved:

- :data:`RESERVED`: options the workbench sets itself.
- :data:`FILE_OPTIONS` and every name ending in ``_file``, ``_file_name`` or ``lib``: options
  that name a file to write (``output_file``), to read (``option_file_name``) or a library to
  load and run (``hsllib``, ``pardisolib``). They are refused: validation never creates or
  touches a file, and a solve writes only its own result folder. (Ipopt's default options
  file ``ipopt.opt`` in the working directory is never read either:
  :data:`FIXED_OPTIONS`.)
- :data:`PROBLEM_CHANGING`: options that change which problem Ipopt solves (a negative
  objective scaling maximises; bounds counted as infinite; a barrier problem at a positive
  ``mu_target``; relaxed fixed variables), so that its answer would not be the optimum the
  certificate speaks of. They are refused, with the reason. (``bound_relax_factor`` and
  ``honor_original_bounds = "no"`` are allowed: the bound violation they let through counts in
  the mesh error estimate, so it is held against the certificate.)
"""
from __future__ import annotations

import ctypes
import functools
import io
import math
import os
import re
import sys
import tempfile

import casadi as ca

__all__ = ["check_ipopt_options", "RESERVED", "FILE_OPTIONS", "PROBLEM_CHANGING", "FIXED_OPTIONS",
           "MAX_INT"]

RESERVED = {
    "hessian_approximation": "the collocation always uses the exact Hessian",
    "sb": "the banner is always suppressed",
    "warm_start_init_point": "warm starts are chosen by the solver (warm_start=...)",
}
"""Options the workbench sets itself, with the reason (they cannot be overridden)."""

FIXED_OPTIONS = {"option_file_name": ""}
"""Set on every Ipopt solver the workbench makes (without it, Ipopt reads an ``ipopt.opt``
file in the working directory, which would change a result without a trace)."""

FILE_OPTIONS = {
    "output_file": "it writes a file (the solver's output goes to the terminal with --ipopt print_level, "
                   "or is kept off it by --quiet)",
    "option_file_name": "it reads an options file (give the options in the [ipopt] table instead)",
    "file_append": "it belongs to output_file, which is refused",
    "file_print_level": "it belongs to output_file, which is refused",
    "hsllib": "it loads and runs a shared library",
    "pardisolib": "it loads and runs a shared library",
}
"""Options that name a file or a library, with the reason they are refused (any other name
ending in ``_file``, ``_file_name`` or ``lib`` is refused likewise)."""

def _never(value):
    return False


PROBLEM_CHANGING = {
    "nlp_lower_bound_inf": ("it changes which lower bounds Ipopt enforces", _never),
    "nlp_upper_bound_inf": ("it changes which upper bounds Ipopt enforces", _never),
    "mu_target": ("a positive value solves a barrier problem, not the problem (only 0 is allowed)",
                  lambda v: isinstance(v, (int, float)) and v == 0),
    "fixed_variable_treatment": ("'relax_bounds' relaxes fixed variables (only 'make_parameter', "
                                 "'make_parameter_nodual' and 'make_constraint' are allowed)",
                                 lambda v: v in ("make_parameter", "make_parameter_nodual", "make_constraint")),
    "obj_scaling_factor": ("a factor that is not positive makes Ipopt maximise (only positive values are "
                           "allowed)", lambda v: isinstance(v, (int, float)) and v > 0),
}
"""Options that would change the problem Ipopt solves: name -> (the reason, the test of the
values that leave the problem as it is); any other value is refused."""

MAX_INT = 2**31 - 1
"""The largest value of an Ipopt integer option (a C ``int``)."""


def _file_like(key):
    return key.endswith(("_file", "_file_name", "lib"))


def _flush_c_stdout():
    """Flush the C library's stdout buffer (Ipopt's output waits there when fd 1 is not a
    terminal; unflushed, it would reach the real stdout after the redirection ends)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to ask (not on a POSIX system)
        pass


class _QuietFd:
    """Redirect the process's stdout file descriptor (Ipopt prints from C++) to a file, and
    Python's ``sys.stdout`` (where CasADi's bindings may send Ipopt's journal) to a buffer."""

    def __enter__(self):
        sys.stdout.flush()
        _flush_c_stdout()
        self._python = io.StringIO()
        self._python_saved, sys.stdout = sys.stdout, self._python
        self._saved = os.dup(1)
        self._file = tempfile.TemporaryFile(mode="w+b")
        os.dup2(self._file.fileno(), 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        _flush_c_stdout()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        sys.stdout = self._python_saved
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", "replace") + self._python.getvalue()
        self._file.close()
        return False


@functools.lru_cache(maxsize=256)
def _try(key, value):
    """``None`` if Ipopt accepts ``key = value``, else the reason (one line)."""
    x = ca.SX.sym("x")
    opts = {"ipopt.sb": "yes", "ipopt.print_level": 0, "print_time": False, "error_on_fail": False,
            **{f"ipopt.{k}": v for k, v in FIXED_OPTIONS.items()}, f"ipopt.{key}": value}
    with _QuietFd() as quiet:
        try:
            solver = ca.nlpsol("option_check", "ipopt", {"x": x, "f": (x - 1) ** 2}, opts)
            solver(x0=0)
            status = str(solver.stats().get("return_status"))
        except RuntimeError as exc:
            message = str(exc)
            status = None
    if status is not None:
        if status in ("Invalid_Option", "Invalid_Number_Detected") or status.startswith("Error"):
            found = re.search(r"Exception message: ([^\n]+)", quiet.text)
            return f"Ipopt cannot use {value!r}: " + (found.group(1).strip() if found else status)
        return None
    if "No such IPOPT option" in message:
        return f"Ipopt has no option {key!r}"
    if "type mismatch" in message or "is_" in message:
        return f"wrong type {type(value).__name__} for this Ipopt option"
    found = re.search(r"Setting: (.+?) is not a valid setting for Option: (\S+)\. ", quiet.text)
    if found:
        valid = re.findall(r"^\t(\S+) \(", quiet.text, re.M)
        return f"{found.group(1)} is not a valid setting" + (f"; expected one of {valid}" if valid else "")
    found = re.search(r"Setting: (.+?) is not a valid setting for Option: \S+\. (.+)", quiet.text) or \
        re.search(r"(Tried to set .*|.*out of range.*)", quiet.text)
    if found:
        return " ".join(found.group(0).split())
    return "Ipopt rejected the value"


def check_ipopt_options(options, prefix="ipopt."):
    """Validate extra Ipopt options and return them as a plain dict.

    Parameters
    ----------
    options : dict
        Option name -> number, string or boolean (``true``/``false`` become ``"yes"``/``"no"``).
    prefix : str
        Prepended to the option name in error messages (the field at fault).

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        ``"{prefix}{key}: ..."`` for an option Ipopt does not have, a reserved option, a
        value of the wrong type or out of range, or a linear solver that is not installed.
    """
    if not isinstance(options, dict):
        raise ValueError(f"{prefix.rstrip('.')}: expected a table of Ipopt options, got {options!r}")
    out = {}
    for key, value in options.items():
        field = f"{prefix}{key}"
        if not isinstance(key, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", key):
            raise ValueError(f"{field}: not an Ipopt option name (lower-case letters, digits and '_')")
        if key in RESERVED:
            raise ValueError(f"{field}: cannot be set here: {RESERVED[key]}")
        if key in FILE_OPTIONS or _file_like(key):
            raise ValueError(f"{field}: refused: " + FILE_OPTIONS.get(key, "it names a file or a library"))
        if isinstance(value, bool):
            value = "yes" if value else "no"
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{field}: expected a finite number, got {value!r}")
        if not isinstance(value, (int, float, str)):
            raise ValueError(f"{field}: expected a number or a string, got {value!r}")
        if isinstance(value, int) and abs(value) > MAX_INT:
            raise ValueError(f"{field}: {value} is out of range (an Ipopt integer option is at most {MAX_INT})")
        if key in PROBLEM_CHANGING and not PROBLEM_CHANGING[key][1](value):
            raise ValueError(f"{field}: refused: {PROBLEM_CHANGING[key][0]}; got {value!r}")
        reason = _try(key, value)
        if reason is not None and isinstance(value, int):  # an integer given for a real option
            if _try(key, float(value)) is None:
                value, reason = float(value), None
        if reason is not None:
            raise ValueError(f"{field}: {reason}")
        out[key] = value
    return out
