"""Validation of user-given Ipopt options (``[ipopt]`` tables, ``--ipopt KEY=VALUE``).

Ipopt itself is the authority on its options: each option is tried on a one-variable NLP
(CasADi checks the name against Ipopt's list, Ipopt checks the type, range and, for string
options, the valid settings), and a ``linear_solver`` is tried by solving it, since a
solver that is listed but not installed (e.g. ``ma57`` without HSL) only fails then.
Ipopt's own messages are kept off the terminal; the error names the field and says why.
"""
from __future__ import annotations

import functools
import math
import os
import re
import sys
import tempfile

import casadi as ca

__all__ = ["check_ipopt_options", "RESERVED"]

RESERVED = {
    "hessian_approximation": "the collocation always uses the exact Hessian",
    "sb": "the banner is always suppressed",
    "warm_start_init_point": "warm starts are chosen by the solver (warm_start=...)",
}
"""Options the workbench sets itself, with the reason (they cannot be overridden)."""


class _QuietFd:
    """Redirect the process's stdout file descriptor (Ipopt prints from C++) to a file."""

    def __enter__(self):
        sys.stdout.flush()
        self._saved = os.dup(1)
        self._file = tempfile.TemporaryFile(mode="w+b")
        os.dup2(self._file.fileno(), 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode("utf-8", "replace")
        self._file.close()
        return False


@functools.lru_cache(maxsize=256)
def _try(key, value):
    """``None`` if Ipopt accepts ``key = value``, else the reason (one line)."""
    x = ca.SX.sym("x")
    opts = {"ipopt.sb": "yes", "ipopt.print_level": 0, "print_time": False, "error_on_fail": False,
            f"ipopt.{key}": value}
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
        if isinstance(value, bool):
            value = "yes" if value else "no"
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{field}: expected a finite number, got {value!r}")
        if not isinstance(value, (int, float, str)):
            raise ValueError(f"{field}: expected a number or a string, got {value!r}")
        reason = _try(key, value)
        if reason is not None and isinstance(value, int):  # an integer given for a real option
            if _try(key, float(value)) is None:
                value, reason = float(value), None
        if reason is not None:
            raise ValueError(f"{field}: {reason}")
        out[key] = value
    return out
