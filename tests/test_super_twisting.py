"""Super-twisting differentiator and cascaded observers ([MPE 2014] (28)-(49), Levant's tuning)."""
import math

import casadi as ca
import numpy as np
import pytest

from ocp_chained.observers.super_twisting import GAIN_SETS, cascade_rhs, differentiator_rhs, gain_set, levant_gains, st


def _euler_differentiator(c1, c2, h, T):
    """Explicit Euler on the differentiator of f = sin t + sin(2t)/2, one mapaccum over the steps."""
    s, t = ca.SX.sym("s", 2), ca.SX.sym("t")
    f = ca.sin(t) + 0.5 * ca.sin(2 * t)
    step = ca.Function("step", [s, t], [s + h * differentiator_rhs(s[0], s[1], f, c1, c2)])
    n = int(round(T / h))
    times = np.arange(n) * h
    S = np.array(step.mapaccum("run", n)(np.zeros(2), times.reshape(1, -1)))
    # z after step k is the estimate from the measurements up to t_k: compare with f'(t_k)
    return times, S[1], np.cos(times) + np.cos(2 * times)


def test_levant_gains_and_check_5_differentiator_bounds():
    c1, c2 = levant_gains(3.0)
    assert (c1, c2) == pytest.approx((1.5 * math.sqrt(3), 3.3))
    t, z, fdot = _euler_differentiator(c1, c2, 1e-4, 8.0)
    err = np.abs(z - fdot)
    assert err[t >= 1.3].max() < 1e-2          # check 5: |z - f'| < 1e-2 for t >= 1.3 s
    assert err[t >= 5.0].max() < 1e-3          # and below 1e-3 after 5 s
    assert err[t >= 5.0].max() == pytest.approx(7.7e-4, rel=0.3)   # the reference figure of the tuning


def test_st_and_cascade_structure():
    assert float(st(-4.0)) == -2.0 and float(st(9.0)) == 3.0 and float(st(0.0)) == 0.0
    x = ca.SX.sym("x", 4)
    m, known = ca.SX.sym("m"), ca.SX.sym("k")
    rhs = ca.Function("r", [x, m, known], [cascade_rhs(x, m, known, (2.0, 3.0, 5.0, 7.0))])
    out = np.array(rhs([0.5, 0.2, 0.1, -0.3], 1.5, 0.25)).ravel()
    # s1' = z1 + c11 st(m - s1), z1' = c21 sign(m - s1), s2' = known + z2 + c12 st(z1 - s2), z2' = c22 sign(.)
    np.testing.assert_allclose(out, [0.2 + 2.0 * 1.0, 3.0, 0.25 - 0.3 + 5.0 * math.sqrt(0.1), 7.0], rtol=1e-14)


def test_gain_presets():
    assert gain_set("A") == (8, 30, 10, 50, 10, 50, 20, 200)
    assert gain_set("B") == (5, 10, 5, 10, 21, 220, 21, 220)
    assert gain_set("O") == (3, 5, 5, 10, 5, 10, 5, 10)
    assert set(GAIN_SETS) == {"A", "B", "O"}
    assert gain_set([1] * 8) == (1.0,) * 8
    for bad in ("Z", [1, 2, 3], [1, 2, 3, 4, 5, 6, 7, -8], "x" * 3):
        with pytest.raises(ValueError, match="gains"):
            gain_set(bad)
    with pytest.raises(ValueError, match="L"):
        levant_gains(0.0)
