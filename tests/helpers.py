"""Small helpers shared by the tests (pytest puts this folder on sys.path)."""
import casadi as ca
import numpy as np


def record(record_property, name, value):
    """Report a measured figure (shown with ``pytest -s`` / ``-rP``, kept in junit XML)."""
    print(f"[measured] {name} = {value:.6g}" if isinstance(value, float) else f"[measured] {name} = {value!r}")
    record_property(name, value)


def dm(x):
    """A CasADi value as a flat float array."""
    return np.asarray(ca.DM(x).full(), dtype=float).ravel()
