"""Time folding / unfolding, [NearOpt] Examples 1-4 (spec near_optimal.md §5, check 17).

The paper claims that Examples 1, 2 and 4 restore uniform complete controllability; the
spec found they do not (a pure time change leaves beta unchanged). These tests assert what
the numbers show: the UCC reports of Examples 1 and 4 are "not uniform"; Example 3's state
map gives a time-invariant controllable system.
"""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ocp_chained.folding import example1, example2, example3, example4, fold_time
from ocp_chained.gramians import gramian, ucc_report
from ocp_chained.ltv import Antiderivative, ChainedNominal, LTVSystem
from helpers import record

RNG = np.random.default_rng(11)



def values(fn, x):
    return np.array([float(fn(v)) for v in np.ravel(x)])


def lambda_min(system, t, window):
    return np.linalg.eigvalsh(gramian(system, t, window))[:, 0]


# ---------------------------------------------------------------------------------------
# Example 1
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kappa, t_of", [
    ("t+1", lambda tau: np.exp(tau) - 1),
    ("sqrt(t+1)", lambda tau: (1 + tau / 2) ** 2 - 1)])
def test_example1_maps_and_folded_input(kappa, t_of):
    ex = example1(omega=1.3, kappa=kappa)
    tau = RNG.uniform(0.0, 6.0, 200)
    np.testing.assert_allclose(values(ex.t_of_tau, tau), t_of(tau), rtol=1e-14)
    np.testing.assert_allclose(values(ex.tau_of_t, t_of(tau)), tau, rtol=1e-13, atol=1e-14)
    # (eq. 18): u1d'(tau) = cos(omega t(tau))
    np.testing.assert_allclose(values(ex.folded, tau), np.cos(1.3 * t_of(tau)), atol=1e-13)


@pytest.mark.parametrize("kappa", ["t+1", "sqrt(t+1)"])
def test_example1_exact_antiderivative(kappa, record_property):
    ex = example1(omega=1.0, kappa=kappa)
    u1d = ex.nominal(3, (0.0, 40.0), domain="t").u1d
    numeric = Antiderivative(lambda s: u1d.many(s)[:, 0, 0], 0.0, 40.0, panel=0.05)
    t = RNG.uniform(0.0, 40.0, 500)
    err = np.abs(numeric(t) - ex.antiderivative(t)).max()
    record(record_property, f"example1_{kappa}_antiderivative_err", err)
    assert err <= 1e-12


def test_example1_kappa_t_plus_1_not_uniform(record_property):
    """n = 3, omega = 1, delta = 5: spec 7.3e-2, 4.3e-3, 8.4e-5, 1.5e-6 at tau = 0, 2, 4, 6."""
    system = example1(1.0, "t+1").nominal(3, (0.0, 11.0))
    lam = lambda_min(system, [0.0, 2.0, 4.0, 6.0], 5.0)
    record(record_property, "example1_t+1_lambda_min", lam.tolist())
    np.testing.assert_allclose(lam, [7.3e-2, 4.3e-3, 8.4e-5, 1.5e-6], rtol=0.05)
    rep = ucc_report(system, 5.0, t=np.linspace(0.0, 6.0, 17))
    record(record_property, "example1_t+1_report", rep.summary())
    assert rep.verdict == "not uniform" and rep.trend
    assert np.all(np.diff(rep.block_minima) < 0)


def test_example1_kappa_sqrt_not_uniform(record_property):
    """spec: 0.43, 5.0e-2, 8.5e-3, 2.4e-3 at tau = 0, 10, 30, 60."""
    system = example1(1.0, "sqrt(t+1)").nominal(3, (0.0, 65.0))
    lam = lambda_min(system, [0.0, 10.0, 30.0, 60.0], 5.0)
    record(record_property, "example1_sqrt_lambda_min", lam.tolist())
    np.testing.assert_allclose(lam, [0.43, 5.0e-2, 8.5e-3, 2.4e-3], rtol=0.05)
    rep = ucc_report(system, 5.0, t=np.linspace(0.0, 60.0, 61))
    assert rep.verdict == "not uniform"


def test_time_change_leaves_beta_unchanged():
    """Spec §5 caveat: int u1d' dtau over [tau_a, tau_b] = int u1d dt over its image."""
    ex = example1(1.0, "sqrt(t+1)")
    folded = ChainedNominal(ex.folded, 3, (0.0, 20.0), panel=0.02)   # quadrature of u1d'
    original = ex.nominal(3, (0.0, float(ex.t_of_tau(20.0))), domain="t")  # exact U(t)
    a, b = RNG.uniform(0, 20, 50), RNG.uniform(0, 20, 50)
    ta, tb = values(ex.t_of_tau, a), values(ex.t_of_tau, b)
    np.testing.assert_allclose(folded.beta(a, b), original.beta(ta, tb), atol=1e-11)


# ---------------------------------------------------------------------------------------
# Example 2: the time map only (spec: eq. 19 is inconsistent, test nothing beyond the map)
# ---------------------------------------------------------------------------------------
def test_example2_time_map():
    ex = example2(1.0, 2.0, 3.0)
    ln2 = math.log(2.0)
    k = np.arange(0, 4)
    # breakpoints t = 2^j - 1 map to tau = j ln 2 (continuity, both sides)
    for j in range(0, 8):
        t = 2.0 ** j - 1
        for eps in (0.0, -1e-9, 1e-9):
            assert float(ex.tau_of_t(t + eps)) == pytest.approx(j * ln2, abs=2e-9)
    t = np.sort(RNG.uniform(0.0, 2.0 ** 8 - 1, 3000))
    tau = values(ex.tau_of_t, t)
    assert np.all(np.diff(tau) > 0)
    np.testing.assert_allclose(values(ex.t_of_tau, tau), t, rtol=1e-12, atol=1e-10)
    # first kind [2^{2k} - 1, 2^{2k+1} - 1) -> [2k ln2, (2k+1) ln2), tau = ln(1 + t)
    for kk in k:
        s = np.linspace(2.0 ** (2 * kk) - 1, 2.0 ** (2 * kk + 1) - 1, 50)[1:-1]
        np.testing.assert_allclose(values(ex.tau_of_t, s), np.log1p(s), rtol=1e-14)
        # second kind: affine with slope ln2 / 2^{2k+1}; dt/dtau = 2^{2k+1} / ln 2
        s = np.linspace(2.0 ** (2 * kk + 1) - 1, 2.0 ** (2 * kk + 2) - 1, 50)[1:-1]
        tau2 = values(ex.tau_of_t, s)
        np.testing.assert_allclose(np.diff(tau2) / np.diff(s), ln2 / 2.0 ** (2 * kk + 1), rtol=1e-9)
    tau_s = ca.SX.sym("tau")
    dt = ca.Function("dt", [tau_s], [ca.jacobian(ex.t_of_tau(tau_s), tau_s)])
    mid1, mid2 = (2 * 2 + 0.5) * ln2, (2 * 2 + 1.5) * ln2
    assert float(dt(mid1)) == pytest.approx(math.exp(mid1), rel=1e-14)
    assert float(dt(mid2)) == pytest.approx(2.0 ** 5 / ln2, rel=1e-14)


# ---------------------------------------------------------------------------------------
# Example 3
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 4, 5])
def test_example3_is_time_invariant(n, record_property):
    ex = example3(n)
    L = n - 1
    expected = np.diag(np.arange(L - 1, -1, -1.0)) + np.diag(np.ones(L - 1), 1)
    ts = np.linspace(-5.0, 25.0, 61)
    A = np.array([ex.A_w(t).full() for t in ts])
    B = np.array([ex.B_w(t).full() for t in ts])
    spread = np.abs(A - A[0]).max()
    record(record_property, f"example3_A_w_spread_n{n}", spread)
    assert spread <= 1e-12
    np.testing.assert_allclose(A[0], expected, atol=1e-14)
    np.testing.assert_array_equal(B, np.broadcast_to(np.eye(L)[:, -1:], B.shape))
    if n == 3:
        np.testing.assert_allclose(A[0], [[1.0, 1.0], [0.0, 0.0]], atol=1e-14)


def test_example3_trajectories_agree():
    """Simulate (eq. 11) with u1d = e^{-t}; w = diag(e^t, 1) z must follow dw1 = w1 + w2, dw2 = v2."""
    ex = example3(3)

    def v2(t):
        return math.sin(2 * t) - 0.3

    def z_rhs(t, z):
        return [math.exp(-t) * z[1], v2(t)]

    def w_rhs(t, w):
        return [w[0] + w[1], v2(t)]

    z0 = [0.4, -1.0]
    ts = np.linspace(0.0, 6.0, 13)
    z = solve_ivp(z_rhs, (0, 6), z0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts).y.T
    w = solve_ivp(w_rhs, (0, 6), z0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts).y.T
    mapped = np.array([ex.state_map(t).full() @ zk for t, zk in zip(ts, z)])
    np.testing.assert_allclose(mapped, w, rtol=1e-9, atol=1e-10)


def test_example3_ucc_before_and_after(record_property):
    ex = example3(3)
    before = ucc_report(ex.folding.nominal(3, (0.0, 35.0), domain="t"), 5.0,
                        t=np.linspace(0.0, 30.0, 61))
    record(record_property, "example3_original_report", before.summary())
    assert before.verdict == "not uniform"
    A, B = ex.A_w(0.0).full(), ex.B_w(0.0).full()
    after = ucc_report(LTVSystem(A, B, span=(0.0, 35.0)), 5.0, t=np.linspace(0.0, 30.0, 61))
    record(record_property, "example3_transformed_report", after.summary())
    assert after.verdict == "uniform"


# ---------------------------------------------------------------------------------------
# Example 4
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("omega, x10, u10, t0", [(1.0, 1.0, 0.0, 0.0), (2.5, -0.7, 1.3, 2.0),
                                                 (0.4, 0.0, 0.8, -1.0)])
def test_example4_closed_form_solves_eq20(omega, x10, u10, t0, record_property):
    ex = example4(omega, x10, u10, t0)
    t = ca.SX.sym("t")
    dx1 = ca.Function("dx1", [t], [ca.jacobian(ex.x1(t), t)])
    du1 = ca.Function("du1", [t], [ca.jacobian(ex.u1(t), t)])
    ts = t0 + RNG.uniform(0.0, 100.0, 400)
    x1, u1 = values(ex.x1, ts), values(ex.u1, ts)
    res_u = np.abs(values(du1, ts) - np.array([float(ex.rhs(s, a, b)) for s, a, b in zip(ts, x1, u1)]))
    res_x = np.abs(values(dx1, ts) - u1)
    record(record_property, f"example4_residual_w{omega}", float(max(res_u.max(), res_x.max())))
    assert res_u.max() <= 1e-10 and res_x.max() <= 1e-10
    assert float(ex.x1(t0)) == pytest.approx(x10, abs=1e-15)
    assert float(ex.u1(t0)) == pytest.approx(u10, abs=1e-14)
    # independent: integrate (20) with x1' = u1 from the initial conditions
    sol = solve_ivp(lambda s, y: [y[1], float(ex.rhs(s, y[0], y[1]))], (t0, t0 + 30.0), [x10, u10],
                    method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    s = np.linspace(t0, t0 + 30.0, 61)
    np.testing.assert_allclose(sol.sol(s)[0], values(ex.x1, s), atol=1e-9)
    np.testing.assert_allclose(sol.sol(s)[1], values(ex.u1, s), atol=1e-9)


def test_example4_folding_eq22():
    ex = example4(1.0, 1.0, 0.0, 0.5)
    tau = RNG.uniform(0.0, 50.0, 100)
    t = values(ex.folding.t_of_tau, tau)
    np.testing.assert_allclose(values(ex.folding.tau_of_t, t), tau, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(2 * np.sqrt(t - 0.5 + 1) - 2, tau, rtol=1e-13, atol=1e-13)
    # u1'(tau) = sqrt(t - t0 + 1) u1(t)
    np.testing.assert_allclose(values(ex.folding.folded, tau),
                               np.sqrt(t - 0.5 + 1) * values(ex.u1, t), rtol=1e-12, atol=1e-14)
    same = fold_time(ex.u1, ex.folding.t_of_tau)
    np.testing.assert_allclose(values(same, tau), values(ex.folding.folded, tau), rtol=1e-15)


def test_example4_not_uniform(record_property):
    """n = 3, omega = 1, x1(t0) = 1, u1(t0) = 0, delta = 10 (spec: 0.64, 3.5e-2, 7.8e-3,
    2.2e-3, 5.8e-4 at tau = 0, 20, 50, 100, 200)."""
    ex = example4(1.0, 1.0, 0.0)
    system = ex.folding.nominal(3, (0.0, 210.0))
    lam = lambda_min(system, [0.0, 20.0, 50.0, 100.0, 200.0], 10.0)
    record(record_property, "example4_lambda_min", lam.tolist())
    np.testing.assert_allclose(lam, [0.64, 3.5e-2, 7.8e-3, 2.2e-3, 5.8e-4], rtol=0.05)
    # the exact beta (x1(t(tau)) differences) agrees with quadrature of u1'(tau)
    numeric = ChainedNominal(ex.folding.folded, 3, (0.0, 210.0), panel=0.01)
    np.testing.assert_allclose(lambda_min(numeric, [50.0, 200.0], 10.0), lam[[2, 4]], rtol=1e-6)
    rep = ucc_report(system, 10.0, t=np.linspace(0.0, 200.0, 201))
    record(record_property, "example4_report", rep.summary())
    assert rep.verdict == "not uniform" and rep.trend


def test_errors():
    with pytest.raises(ValueError, match="kappa"):
        example1(1.0, "t**2")
    with pytest.raises(ValueError, match="omega"):
        example1(-1.0)
    with pytest.raises(ValueError, match="omega2"):
        example2(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="n:"):
        example3(2)
    with pytest.raises(ValueError, match="domain"):
        example4().folding.nominal(3, (0.0, 1.0), domain="s")
