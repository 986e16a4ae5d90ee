"""Super-twisting (second-order sliding-mode) differentiator and the cascaded finite-time
observers of [MPE 2014] (28)-(49).

Notation ``st(v) = |v|^(1/2) sign(v)``. The super-twisting differentiator of a measured
signal ``f`` (Levant 1998) is

    s' = z + c1 st(f - s),   z' = c2 sign(f - s),

and converges in finite time to ``s = f``, ``z = f'`` when ``|f''| <= L`` and the gains are
large enough; Levant's tuning is ``c1 = 1.5 sqrt(L)``, ``c2 = 1.1 L`` (:func:`levant_gains`).

Each observer of the paper is a cascade of two such stages on a second-order subsystem
``m'' = known + unknown`` with measured ``m`` (:func:`cascade_rhs`):

    s1' = z1 + c11 st(m - s1),            z1' = c21 sign(m - s1),
    s2' = known + z2 + c12 st(z1 - s2),   z2' = c22 sign(z1 - s2).

After convergence ``z1 = s2 = m'`` and ``z2`` equals the unknown part. For the outer
(``e``) subsystem (28)-(35): ``m = e1 = x3 - y_r``, ``known = g2 h(x1) - y_r''`` and
``z2 -> f2 + gamma2``. For the inner (``epsilon``) subsystem (36)-(49): ``m = epsilon1 =
x1 - x_re``, ``known = g1 u`` and ``w2 -> f1 + gamma1 - x_re''``. The paper's text drops
every hat; the placement here is the reconstruction stated in the module docstring of
:mod:`ocp_chained.laws.sliding`. The paper gives no observer gains: the named presets
:data:`GAIN_SETS` are ours (A, B for the ball and beam, O for the MSD).
"""
from __future__ import annotations

import math

import casadi as ca

__all__ = ["st", "levant_gains", "differentiator_rhs", "cascade_rhs", "GAIN_SETS", "gain_set"]

# (c11, c21, c12, c22 | a11, a21, a12, a22): outer observer, then inner observer
GAIN_SETS = {
    "A": (8.0, 30.0, 10.0, 50.0, 10.0, 50.0, 20.0, 200.0),
    "B": (5.0, 10.0, 5.0, 10.0, 21.0, 220.0, 21.0, 220.0),
    "O": (3.0, 5.0, 5.0, 10.0, 5.0, 10.0, 5.0, 10.0),
}


def st(v):
    """``|v|^(1/2) sign(v)`` (CasADi or numbers)."""
    return ca.sqrt(ca.fabs(v)) * ca.sign(v)


def levant_gains(L):
    """Levant's super-twisting differentiator gains for a signal with ``|f''| <= L``.

    Parameters
    ----------
    L : float
        Lipschitz constant of the derivative to be estimated (> 0).

    Returns
    -------
    tuple of float
        ``(c1, c2) = (1.5 sqrt(L), 1.1 L)``.
    """
    if isinstance(L, bool) or not isinstance(L, (int, float)) or not math.isfinite(L) or L <= 0:
        raise ValueError(f"L: expected a positive finite number, got {L!r}")
    return 1.5 * math.sqrt(L), 1.1 * float(L)


def differentiator_rhs(s, z, f, c1, c2):
    """Right-hand side ``(s', z')`` of the super-twisting differentiator of ``f``."""
    return ca.vertcat(z + c1 * st(f - s), c2 * ca.sign(f - s))


def cascade_rhs(state, m, known, gains):
    """Right-hand side of one cascaded finite-time observer, (28)-(30) or (37)-(40).

    Parameters
    ----------
    state : casadi.SX (4,)
        ``(s1, z1, s2, z2)``: estimate of ``m``, its derivative from the first stage, the
        estimate of ``m'`` and the estimate of the unknown part of ``m''``.
    m : casadi.SX
        The measured signal.
    known : casadi.SX
        The known part of ``m''``.
    gains : sequence of 4 floats
        ``(c1_1, c2_1, c1_2, c2_2)``.

    Returns
    -------
    casadi.SX (4,)
    """
    c11, c21, c12, c22 = (float(g) for g in gains)
    s1, z1, s2, z2 = state[0], state[1], state[2], state[3]
    first = differentiator_rhs(s1, z1, m, c11, c21)
    second = differentiator_rhs(s2, z2, z1, c12, c22)
    return ca.vertcat(first, second[0] + known, second[1])


def gain_set(value, field="gains"):
    """Observer gains from a preset name (:data:`GAIN_SETS`) or a list of 8 positive numbers.

    Returns
    -------
    tuple of 8 floats
        ``(c11, c21, c12, c22, a11, a21, a12, a22)``.
    """
    if isinstance(value, str):
        if value not in GAIN_SETS:
            raise ValueError(f"{field}: expected a preset among {sorted(GAIN_SETS)} or 8 numbers, got {value!r}")
        return GAIN_SETS[value]
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != 8 or not all(math.isfinite(v) and v > 0 for v in out):
        raise ValueError(f"{field}: expected a preset among {sorted(GAIN_SETS)} or 8 positive numbers "
                         f"(c11, c21, c12, c22, a11, a21, a12, a22), got {value!r}")
    return out
