"""Cascaded backstepping tracker of [Aneke 2003] (spec cascaded_backstepping.md, §6-9).

Spec checks 3-9 and 11 on the ``ppr_tracking`` problem: the alpha2 forms (15), the explicit
full derivatives of §7.5, the exact D2 closed loop (23), the initial controls, the D3 closed
form, the exponential tracking figures, the mechanical tracking time of the PPR manipulator
(27) under the feedback map (30), parameter independence and robustness to the gains.
"""
import math

import casadi as ca
import numpy as np
import pytest

import ocp_chained
from ocp_chained.laws import law_names, make_law
from ocp_chained.laws.backstepping import backstepping, virtual_controls
from ocp_chained.models.second_order import (check_configuration, ppr_lbar,
                                             ppr_mechanical_reference, ppr_reference)
from ocp_chained.simulate import Simulator
from helpers import record

RTOL, ATOL = 1e-12, 1e-14
DT = 0.005  # output grid for crossing times and peaks
SQ2 = math.sqrt(2.0)



def grid(tf):
    return np.linspace(0.0, tf, int(round(tf / DT)) + 1)


def last_crossing(t, y, level):
    """Last time ``y >= level``, refined by linear interpolation of ``log y`` to the next sample."""
    i = int(np.nonzero(y >= level)[0][-1])
    assert i + 1 < t.size, "never drops below the level on the grid"
    ly0, ly1, ll = np.log(y[i]), np.log(y[i + 1]), np.log(level)
    return float(t[i] + (t[i + 1] - t[i]) * (ly0 - ll) / (ly0 - ly1))


def ppr_params(lbar, m1, m2, m3, frac):
    """PPR parameters with ``l = frac lbar`` and ``I3 = m3 l (lbar - l)``, so I/(m3 l) = lbar."""
    l = frac * lbar  # noqa: E741
    return {"m1": m1, "m2": m2, "m3": m3, "I3": m3 * l * (lbar - l), "l": l}


def run(problem, law, coordinates="model", x0=None):
    traj = Simulator(problem, law, coordinates, rtol=RTOL, atol=ATOL).run(
        x0=x0, t=grid(problem.tf))
    assert traj.status == "ok"
    return traj


@pytest.fixture(scope="module")
def problem():
    return ocp_chained.load_problem("ppr_tracking")


@pytest.fixture(scope="module")
def law(problem):
    return make_law("backstepping", problem)


@pytest.fixture(scope="module")
def traj(problem, law):
    return run(problem, law)


# ------------------------------------------------------------------ explicit formulas §7.5
def u1d_derivs(t):
    """u1d = -sin t of the example (34) and its first three derivatives."""
    return -np.sin(t), -np.cos(t), np.sin(t), np.cos(t)


def term(coef, u, n):
    """``coef u^n``; dropped when ``coef = 0`` (the negative-power terms of §7.5)."""
    return 0.0 if coef == 0 else coef * u**n


def explicit_alpha2(t, x, xd, k1, k2, c1, c2, d1, d2):
    """alpha2 (15) and the full alpha2', alpha2'' of spec §7.5, written out by hand."""
    u, du, ddu, dddu = u1d_derivs(t)
    x11, x12, x21, x22, x31, x32 = x
    p, q = 2 * d1, 2 * d2
    a = c1 * c2 * u**(p + q + 3) + c1 * (p + 2) * u**p * du
    b = c1 * u**(p + 1) + c2 * u**(q + 1)
    da = (c1 * c2 * (p + q + 3) * u**(p + q + 2) * du
          + c1 * (p + 2) * (term(p, u, p - 1) * du**2 + u**p * ddu))
    dda = (c1 * c2 * (p + q + 3) * ((p + q + 2) * u**(p + q + 1) * du**2 + u**(p + q + 2) * ddu)
           + c1 * (p + 2) * (term(p * (p - 1), u, p - 2) * du**3 + term(3 * p, u, p - 1) * du * ddu
                             + u**p * dddu))
    db = c1 * (p + 1) * u**p * du + c2 * (q + 1) * u**q * du
    ddb = (c1 * (p + 1) * (term(p, u, p - 1) * du**2 + u**p * ddu)
           + c2 * (q + 1) * (term(q, u, q - 1) * du**2 + u**q * ddu))
    e = -k1 * x11 - k2 * x12
    de = -k1 * x12 - k2 * e
    x2, dx2 = x21 + xd[2], x22 + xd[3]
    w = x21 * u + x2 * e
    dw = x22 * u + x21 * du + dx2 * e + x2 * de
    alpha2 = -a * x31 - b * x32
    dalpha2 = -da * x31 - (a + db) * x32 - b * w
    ddalpha2 = -dda * x31 - (2 * da + ddb) * x32 - (a + 2 * db) * w - b * dw
    return alpha2, dalpha2, ddalpha2, a, b


def alphas_along(problem, traj, **gains):
    """(alpha2, alpha2', alpha2'') of the law along a trajectory."""
    va = virtual_controls(problem, **gains).map(traj.t.size)
    out = va(traj.t.reshape(1, -1), traj.x.T, traj.xd.T)
    return [np.array(o).ravel() for o in out]


# ------------------------------------------------------------------------- registry, API
def test_registered_with_defaults(problem, law):
    assert "backstepping" in law_names()
    assert law.name == "backstepping" and law.nxhat == 0 and law.observer is None
    assert law.params == {"k1": 4.0, "k2": 2 * SQ2, "c1": 2.0, "c2": 2.0, "c3": 4.0,
                          "c4": 4.0, "d1": 0, "d2": 0}
    assert law.fn.size1_in(1) == 6 and law.fn.size1_in(3) == problem.nxd == 6
    assert law.fn.size1_out(0) == 2


@pytest.mark.parametrize("param, value", [("k1", 0.0), ("k2", -1.0), ("c1", 0), ("c2", -2.0),
                                          ("c3", math.inf), ("c4", math.nan), ("k1", True),
                                          ("c3", "4"), ("d1", -1), ("d2", 0.5), ("d1", True)])
def test_bad_parameter_names_it(problem, param, value):
    with pytest.raises(ValueError, match=f"{param}: expected"):
        backstepping(problem, **{param: value})


@pytest.mark.parametrize("name", ["car_tracking", "chained_steering"])
def test_wrong_problem_rejected(name):
    with pytest.raises(ValueError, match="second_order_chained"):
        make_law("backstepping", ocp_chained.load_problem(name))


# ------------------------------------------------------------------------ check 3, §7.5
@pytest.mark.parametrize("d1, d2", [(0, 0), (1, 0), (1, 2), (2, 1)])
def test_alpha2_forms_and_barred_identity(problem, d1, d2):
    """Check 3: the barred form with '+' equals -a x31 - b x32, with '-' it does not; under
    u1 = u1d, x32bar' + c2 u^(2d2+2) x32bar - x21bar u = 0."""
    rng = np.random.default_rng(10 + 3 * d1 + d2)
    c1, c2 = rng.uniform(0.5, 6, 2)
    va = virtual_controls(problem, c1=c1, c2=c2, d1=d1, d2=d2)
    p, q = 2 * d1, 2 * d2
    worst_forms = worst_identity = 0.0
    min_minus = math.inf
    for _ in range(50):
        t = rng.uniform(0, 30)
        x, xd = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
        u, du = u1d_derivs(t)[:2]
        x21, x31, x32 = x[2], x[4], x[5]
        alpha2 = float(va(t, x, xd)[0])
        a = c1 * c2 * u**(p + q + 3) + c1 * (p + 2) * u**p * du
        b = c1 * u**(p + 1) + c2 * u**(q + 1)
        x32bar = x32 + c1 * u**(p + 2) * x31
        barred = (c1**2 * u**(2 * p + 3) - c1 * (p + 2) * u**p * du) * x31 - b * x32bar
        minus = -(c1**2 * u**(2 * p + 3) - c1 * (p + 2) * u**p * du) * x31 - b * x32bar
        worst_forms = max(worst_forms, abs(alpha2 - (-a * x31 - b * x32)), abs(alpha2 - barred))
        min_minus = min(min_minus, abs(alpha2 - minus) / (1 + abs(alpha2)))
        # under u1 = u1d: x31' = x32, x32' = x21 u (4)
        dx32bar = x21 * u + c1 * (p + 2) * u**(p + 1) * du * x31 + c1 * u**(p + 2) * x32
        x21bar = x21 - alpha2
        worst_identity = max(worst_identity, abs(dx32bar + c2 * u**(q + 2) * x32bar - x21bar * u))
    assert worst_forms < 1e-12
    assert worst_identity < 1e-11
    assert min_minus > 1e-6


@pytest.mark.parametrize("d1, d2", [(0, 0), (1, 0), (0, 1), (1, 1), (2, 3)])
def test_derivatives_match_explicit_full_formulas(problem, d1, d2):
    """CasADi's total derivatives of alpha2 equal the hand-written §7.5 (full variant), and the
    law's output is (24) and (22) built from them."""
    rng = np.random.default_rng(20 + 5 * d1 + d2)
    k1, k2, c1, c2, c3, c4 = rng.uniform(0.5, 6, 6)
    gains = dict(k1=k1, k2=k2, c1=c1, c2=c2, d1=d1, d2=d2)
    va = virtual_controls(problem, **gains)
    law = backstepping(problem, c3=c3, c4=c4, **gains)
    worst = 0.0
    for _ in range(50):
        t = rng.uniform(0, 30)
        x, xd = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
        got = np.array([float(v) for v in va(t, x, xd)])
        ref = np.array(explicit_alpha2(t, x, xd, k1, k2, c1, c2, d1, d2)[:3])
        v = law(t, x, None, xd)
        v_ref = [-k1 * x[0] - k2 * x[1],  # (24)
                 -c3 * c4 * x[2] - (c3 + c4) * x[3] + c3 * c4 * ref[0] + (c3 + c4) * ref[1]
                 + ref[2]]  # (22)
        scale = 1 + np.abs(ref).max()
        worst = max(worst, np.abs(got - ref).max() / scale, np.abs(v - v_ref).max() / scale)
    assert worst < 1e-12


def test_alpha2_dot_independent_of_x22(problem):
    """No algebraic loop (§7.5): alpha2' does not depend on x22, the only state u2 drives, so
    u2 does not enter alpha2''."""
    va = virtual_controls(problem)
    t, x, xd = ca.SX.sym("t"), ca.SX.sym("x", 6), ca.SX.sym("xd", 6)
    dalpha2 = va(t, x, xd)[1]
    assert not ca.depends_on(dalpha2, x[3])


# ------------------------------------------------------------------------------ check 5
def test_initial_controls(problem, law, traj, record_property):
    """Check 5: with x(0) = x'(0) = 0, u1(0) = 2 sqrt 2 and u2(0) = -1 (u = u_d + v)."""
    np.testing.assert_allclose(problem.x0, [0, -1, -1, 0, 0, -0.25], atol=0)
    ud0 = np.array(problem.reference.ud(0.0)).ravel()
    np.testing.assert_allclose(ud0, [0.0, -1.0], atol=1e-15)
    u0 = ud0 + law(0.0, problem.x0, None, problem.reference.x0)
    u0_traj = ud0 + traj.u[0]
    record(record_property, "u1(0)", u0[0])
    record(record_property, "u2(0)", u0[1])
    np.testing.assert_allclose(u0, [2 * SQ2, -1.0], atol=1e-14)
    np.testing.assert_allclose(u0_traj, [2 * SQ2, -1.0], atol=1e-14)


# ------------------------------------------------------------------------------ check 4
def test_exact_D2_closed_loop_example(problem, traj, record_property):
    """Check 4: x22bar = -2 e^{-4t}, x21bar = (-1 - 2t) e^{-4t} (full-derivative variant)."""
    alpha2, dalpha2, _ = alphas_along(problem, traj)
    x21bar = traj.x[:, 2] - alpha2
    x22bar = traj.x[:, 3] + 4.0 * x21bar - dalpha2  # x22 - alpha3, alpha3 = -c3 x21bar + alpha2'
    t = traj.t
    err21 = np.abs(x21bar - (-1 - 2 * t) * np.exp(-4 * t)).max()
    err22 = np.abs(x22bar + 2 * np.exp(-4 * t)).max()
    record(record_property, "D2_x21bar_max_error", err21)
    record(record_property, "D2_x22bar_max_error", err22)
    assert x21bar[0] == pytest.approx(-1.0, abs=1e-15)
    assert x22bar[0] == pytest.approx(-2.0, abs=1e-15)
    assert err21 <= 1e-9 and err22 <= 1e-9


@pytest.mark.parametrize("d1, d2", [(0, 0), (1, 1)])
def test_exact_D2_closed_loop_any_solution(d1, d2, record_property):
    """Check 4 for other gains and a random initial error: x22bar = x22bar(0) e^{-c4 t} and
    x21bar = (x21bar(0) - K) e^{-c3 t} + K e^{-c4 t}, K = x22bar(0) / (c3 - c4)."""
    problem = ocp_chained.load_problem("ppr_tracking", {"horizon.tf": 10.0})
    gains = dict(k1=3.0, k2=1.5, c1=1.2, c2=2.5, d1=d1, d2=d2)
    c3, c4 = 3.0, 5.0
    law = backstepping(problem, c3=c3, c4=c4, **gains)
    x0 = np.random.default_rng(7 + d1).uniform(-0.5, 0.5, 6)
    traj = run(problem, law, x0=x0)
    alpha2, dalpha2, _ = alphas_along(problem, traj, **gains)
    x21bar = traj.x[:, 2] - alpha2
    x22bar = traj.x[:, 3] + c3 * x21bar - dalpha2
    t, K = traj.t, x22bar[0] / (c3 - c4)
    err = max(np.abs(x22bar - x22bar[0] * np.exp(-c4 * t)).max(),
              np.abs(x21bar - ((x21bar[0] - K) * np.exp(-c3 * t) + K * np.exp(-c4 * t))).max())
    record(record_property, f"D2_any_solution_max_error_d{d1}{d2}", err)
    assert err <= 1e-9


# ------------------------------------------------------------------------------ check 6
def test_D3_closed_form(traj, record_property):
    """Check 6: x11 = -(1/sqrt 2) e^{-sqrt2 t} sin(sqrt2 t), peak 0.228 at t = 0.555 s."""
    t, x11 = traj.t, traj.x[:, 0]
    closed = -np.exp(-SQ2 * t) * np.sin(SQ2 * t) / SQ2
    err = np.abs(x11 - closed).max()
    i = int(np.argmax(np.abs(x11)))
    record(record_property, "D3_x11_max_error", err)
    record(record_property, "x11_peak", abs(x11[i]))
    record(record_property, "x11_peak_time", t[i])
    assert err <= 1e-9
    # closed-form peak: tan(sqrt2 t) = 1, t = pi / (4 sqrt2), |x11| = e^{-pi/4} / 2
    assert math.pi / (4 * SQ2) == pytest.approx(0.555, abs=5e-4)
    assert math.exp(-math.pi / 4) / 2 == pytest.approx(0.228, abs=5e-4)
    assert abs(x11[i]) == pytest.approx(0.228, abs=5e-4)
    assert t[i] == pytest.approx(math.pi / (4 * SQ2), abs=DT / 2 + 1e-12)


# ------------------------------------------------------------------------------ check 7
def test_exponential_tracking(traj, record_property):
    """Check 7: crossing times of ||x~||, value at 20 s, log-slope on [10, 25] s; and the
    final error at 30 s."""
    t, n = traj.t, np.linalg.norm(traj.x, axis=1)
    t2, t1, t3 = (last_crossing(t, n, lev) for lev in (2e-2, 1e-2, 1e-3))
    sel = (t >= 10) & (t <= 25)
    slope = np.polyfit(t[sel], np.log(n[sel]), 1)[0]
    n20 = n[np.argmin(np.abs(t - 20))]
    record(record_property, "last_t_norm_ge_2e-2", t2)
    record(record_property, "last_t_norm_ge_1e-2", t1)
    record(record_property, "last_t_norm_ge_1e-3", t3)
    record(record_property, "norm_at_20", n20)
    record(record_property, "log_slope_10_25", slope)
    record(record_property, "final_error_30", n[-1])
    record(record_property, "peak_norm", n.max())
    record(record_property, "cost_J", traj.cost)
    assert t2 == pytest.approx(7.29, abs=0.2) and t2 <= 7.4 + 0.2
    assert t1 == pytest.approx(7.5, abs=0.2)
    assert t3 == pytest.approx(10.6, abs=0.2)
    assert n20 < 2e-7
    assert -1.1 <= slope <= -0.85
    assert n[-1] < 1e-8


def test_cost_matches_quadrature(problem, traj):
    """J = 1/2 ∫ (x'Qx + v'Rv) on [0, 30] (Q = I6, R = I2) agrees with Simpson's rule."""
    from scipy.integrate import simpson
    assert np.array_equal(problem.Q, np.eye(6)) and np.array_equal(problem.R, np.eye(2))
    integrand = 0.5 * (np.sum(traj.x**2, axis=1) + np.sum(traj.u**2, axis=1))
    assert traj.cost == pytest.approx(simpson(integrand, x=traj.t), rel=1e-8)


# ---------------------------------------------------------------------------- checks 8, 9
# (m1, m2, m3, l / lbar) per lbar; I3 = m3 l (lbar - l)
@pytest.mark.parametrize("lbar, masses", [(0.1, (2.0, 1.5, 0.8, 0.5)),
                                          (0.3, (1.0, 3.0, 2.0, 0.3)),
                                          (0.5, (0.7, 0.9, 1.2, 0.8)),
                                          (2.0 / 3.0, (1.0, 1.0, 1.0, 0.75)),
                                          (1.0, (3.0, 0.5, 0.6, 0.45))])
def test_mechanical_tracking_time(lbar, masses, record_property):
    """Check 8: simulate (27) under (30); ||q - q_d|| with q_d from (37) (equal to the inverse
    of (29) applied to the integrated reference) stays below 1e-2 after 5.15-5.4 s, and theta
    stays on the chart (31)."""
    params = ppr_params(lbar, *masses)
    assert ppr_lbar(**params) == pytest.approx(lbar, rel=1e-14)
    problem = ocp_chained.load_problem("ppr_tracking", {"physical.params": params})
    traj = run(problem, make_law("backstepping", problem), coordinates="physical")
    q = traj.xp[:, :3]
    qd = ppr_mechanical_reference(traj.t, lbar=lbar)
    state_inv = problem.physical.transform.state_inv.map(traj.t.size)
    qd_exact = np.array(state_inv(ppr_reference(traj.t)[0].T)).T  # (29)^-1 of (36)
    qd_loop = np.array(state_inv(traj.xd.T)).T  # (29)^-1 of the reference integrated in the loop
    check_configuration(traj.xp[:, 2])
    err = np.linalg.norm(q - qd[:, :3], axis=1)
    t_last = last_crossing(traj.t, err, 1e-2)
    peak_theta = np.abs(traj.xp[:, 2]).max()
    record(record_property, f"lbar={lbar:.3f}_qd_37_vs_loop_reference", np.abs(qd - qd_loop).max())
    record(record_property, f"lbar={lbar:.3f}_last_t_config_err_ge_1e-2", t_last)
    record(record_property, f"lbar={lbar:.3f}_peak_theta", peak_theta)
    np.testing.assert_allclose(qd, qd_exact, atol=1e-13, rtol=0)
    np.testing.assert_allclose(qd, qd_loop, atol=1e-8, rtol=0)
    assert 5.15 <= t_last <= 5.4
    assert peak_theta == pytest.approx(0.793, abs=5e-3)


def test_physical_equals_chained(problem, law, traj, record_property):
    """Check 9: the chained trajectory of (27) under (30) equals the direct simulation of (1)
    to < 1e-8, whatever the masses."""
    rng = np.random.default_rng(2003)
    dx = dv = 0.0
    for _ in range(3):
        params = dict(m1=rng.uniform(0.5, 3), m2=rng.uniform(0.5, 3), m3=rng.uniform(0.5, 3),
                      I3=rng.uniform(0.01, 0.5), l=rng.uniform(0.1, 1))
        pp = ocp_chained.load_problem("ppr_tracking", {"physical.params": params})
        tp = run(pp, make_law("backstepping", pp), coordinates="physical")
        check_configuration(tp.xp[:, 2])
        dx = max(dx, np.abs(tp.x - traj.x).max())
        dv = max(dv, np.abs(tp.u - traj.u).max())
    record(record_property, "physical_vs_chained_max_diff_x", dx)
    record(record_property, "physical_vs_chained_max_diff_v", dv)
    assert dx < 1e-8 and dv < 1e-8


# ----------------------------------------------------------------------------- check 11
def test_random_gains_converge(record_property):
    """Check 11: six random gain sets k_i, c_i in [0.5, 6], d1 = d2 = 0: ||x~(60)|| < 1e-7."""
    problem = ocp_chained.load_problem("ppr_tracking", {"horizon.tf": 60.0})
    rng = np.random.default_rng(95)
    finals = []
    for _ in range(6):
        k1, k2, c1, c2, c3, c4 = rng.uniform(0.5, 6, 6)
        law = backstepping(problem, k1=k1, k2=k2, c1=c1, c2=c2, c3=c3, c4=c4)
        finals.append(float(np.linalg.norm(run(problem, law).x[-1])))
        record(record_property, f"random_gains_{len(finals)}_final_error_60", finals[-1])
    assert max(finals) < 1e-7


def test_d1_d2_one_converges(record_property):
    """Check 11: the example gains with d1 = d2 = 1 converge, ||x~|| < 1e-2 after about 10.9 s."""
    problem = ocp_chained.load_problem("ppr_tracking", {"horizon.tf": 60.0})
    traj = run(problem, backstepping(problem, d1=1, d2=1))
    n = np.linalg.norm(traj.x, axis=1)
    t1 = last_crossing(traj.t, n, 1e-2)
    record(record_property, "d11_last_t_norm_ge_1e-2", t1)
    record(record_property, "d11_final_error_60", n[-1])
    assert t1 == pytest.approx(10.9, abs=0.2)
    assert n[-1] < 1e-12
