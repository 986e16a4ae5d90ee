"""Transition matrices, Gramians and UCC/UCO reports ([NearOpt] §4, spec checks 6-7)."""
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad_vec

from ocp_chained import load_problem, ucc_report
from ocp_chained.gramians import gramian, uco_report
from ocp_chained.ltv import Antiderivative, ChainedNominal, LTVSystem, TimeMatrix, nominal_system
from ocp_chained.models.chained import exp_shift
from helpers import record

A0 = 0.3183
PERIOD = 20 * math.pi
RNG = np.random.default_rng(7)



def car_u1d():
    t = ca.SX.sym("t")
    return ca.Function("u1d", [t], [A0 + ca.sin(0.1 * t)])


def car_U(t):
    """Exact antiderivative of the Sec. V u1d."""
    return A0 * t + 10 * (1 - np.cos(0.1 * t))


def brute_gramian(U, t, window, n, kind="controllability"):
    """Independent reference: scipy's adaptive quad_vec of the spec §4.4 integrands."""
    L = n - 1

    def integrand(s):
        if kind == "controllability":   # Phi(t, s) B2 = [b^(L-1)/(L-1)!, ..., b, 1], b = beta(t, s)
            b = U(t) - U(s)
            v = np.array([b ** k / math.factorial(k) for k in range(L - 1, -1, -1)])
        else:                           # (C2 Phi(s, t))^T = [1, b, b^2/2, ...], b = beta(s, t)
            b = U(s) - U(t)
            v = np.array([b ** k / math.factorial(k) for k in range(L)])
        return np.outer(v, v)

    return quad_vec(integrand, t, t + window, epsabs=1e-16, epsrel=1e-13)[0]


@pytest.fixture(scope="module")
def car():
    return load_problem("car_tracking")


@pytest.fixture(scope="module")
def car_nominal():
    return ChainedNominal(car_u1d(), 4, (0.0, PERIOD + 25.0))


# ---------------------------------------------------------------------------------------
# beta and Phi (check 6)
# ---------------------------------------------------------------------------------------
def test_antiderivative_is_exact(record_property):
    U = Antiderivative(lambda s: A0 + np.sin(0.1 * s), 0.0, 90.0)
    t = RNG.uniform(0.0, 90.0, 2000)
    err = np.abs(U(t) - car_U(t)).max()
    record(record_property, "antiderivative_abs_err", err)
    assert err <= 1e-12
    assert U(np.array([0.0]))[0] == 0.0
    with pytest.raises(ValueError, match="t: outside"):
        U(np.array([91.0]))


def test_beta_of_problem_nominal(car, record_property):
    system = nominal_system(car, (0.0, 80.0))
    assert isinstance(system, ChainedNominal)
    t, tau = RNG.uniform(0, 80, 300), RNG.uniform(0, 80, 300)
    err = np.abs(system.beta(t, tau) - (car_U(t) - car_U(tau))).max()
    record(record_property, "beta_abs_err", err)
    assert err <= 1e-12


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_transition_identities_check6(n, record_property):
    system = ChainedNominal(car_u1d(), n, (0.0, 90.0))
    t, s, tau = (RNG.uniform(0, 90, 200) for _ in range(3))
    I = system.transition(t, t)
    assert np.array_equal(I, np.broadcast_to(np.eye(n - 1), I.shape))
    lhs = system.transition(t, s) @ system.transition(s, tau)
    rhs = system.transition(t, tau)
    semi = np.abs(lhs - rhs).max() / np.abs(rhs).max()
    record(record_property, f"semigroup_relerr_n{n}", semi)
    assert semi <= 1e-12
    # closed form (eq. 13) equals the model's symbolic exp(beta A*)
    b = system.beta(t[:5], tau[:5])
    for k in range(5):
        np.testing.assert_allclose(system.transition(t[k], tau[k])[0],
                                   np.array(exp_shift(ca.DM(b[k]), n - 1).full()),
                                   rtol=1e-14, atol=1e-14)
    # d/dt Phi(t, tau) = u1d(t) A* Phi(t, tau), by central differences
    h = 1e-4
    tt, ss = RNG.uniform(1, 89, 50), RNG.uniform(1, 89, 50)
    fd = (system.transition(tt + h, ss) - system.transition(tt - h, ss)) / (2 * h)
    ode = (A0 + np.sin(0.1 * tt))[:, None, None] * (system.Astar @ system.transition(tt, ss))
    der = np.abs(fd - ode).max() / np.abs(ode).max()
    record(record_property, f"dPhi_dt_fd_relerr_n{n}", der)
    assert der <= 1e-7


def test_closed_form_matches_numerical_transition(car_nominal, record_property):
    numeric = LTVSystem(car_nominal.A, car_nominal.B, car_nominal.C, car_nominal.span)
    t, tau = RNG.uniform(0, 85, 100), RNG.uniform(0, 85, 100)
    a, b = car_nominal.transition(t, tau), numeric.transition(t, tau)
    err = np.abs(a - b).max() / np.abs(a).max()
    record(record_property, "closed_vs_numeric_Phi", err)
    assert err <= 1e-9
    # and the Gramians built on either
    ts = np.array([3.0, 34.0, 59.0])
    Wa, Wb = gramian(car_nominal, ts, 10.0), gramian(numeric, ts, 10.0)
    assert np.abs(Wa - Wb).max() / np.abs(Wa).max() <= 1e-8


def test_time_matrix_vectorised_equals_scalar():
    t = ca.SX.sym("t")
    f = ca.Function("M", [t], [ca.vertcat(ca.horzcat(t, ca.sin(t)), ca.horzcat(1, t ** 2))])
    M = TimeMatrix(f, "M")
    ts = RNG.uniform(-3, 3, 5000)
    many = M.many(ts)
    assert many.shape == (5000, 2, 2)
    for k in (0, 2047, 2048, 4999):
        np.testing.assert_array_equal(many[k], M(ts[k]))
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    with pytest.raises(ValueError, match="A: expected a casadi Function of 1 input"):
        TimeMatrix(ca.Function("g", [a, b], [a * b]), "A")


# ---------------------------------------------------------------------------------------
# UCC of the Sec. V input (check 7)
# ---------------------------------------------------------------------------------------
# spec §4.4 values ("≈"), and the tolerance we hold them to (see the test docstring)
SPEC_UCC = {20.0: (0.537, 2e-3), 10.0: (1.76e-2, 1.5e-2), 5.0: (5.3e-5, 1e-2), 2.0: (3.2e-8, None)}


@pytest.mark.parametrize("window", [20.0, 10.0, 5.0, 2.0])
def test_ucc_sec5_input(car, window, record_property):
    """min_t lambda_min W_c(t, t+delta) over t in [0, 20 pi] (n = 4).

    Our minimum is refined between grid points and confirmed by an independent adaptive
    quadrature. For delta = 2 the dip at t ~ 58.6 is sharp: the true minimum 1.46e-8 is
    below the spec's 3.2e-8 (a coarser t grid gives larger values), so only the order of
    magnitude is asserted there.
    """
    rep = ucc_report(car, window)
    record(record_property, f"ucc_min_lambda_min_d{window:g}", rep.lambda_min_min)
    record(record_property, f"ucc_t_of_min_d{window:g}", rep.t_lambda_min)
    record(record_property, f"ucc_max_lambda_max_d{window:g}", rep.lambda_max_max)
    record(record_property, f"ucc_phi_norm_max_d{window:g}", rep.phi_norm_max)
    ref = np.linalg.eigvalsh(brute_gramian(car_U, rep.t_lambda_min, window, 4))[0]
    assert rep.lambda_min_min == pytest.approx(ref, rel=1e-6)
    spec, tol = SPEC_UCC[window]
    if tol is None:
        assert 1e-8 < rep.lambda_min_min < spec
    else:
        assert rep.lambda_min_min == pytest.approx(spec, rel=tol)
    assert rep.verdict == "uniform" and not rep.trend
    assert rep.lambda_min.shape == rep.t.shape == (401,)
    assert np.all(rep.lambda_min <= rep.lambda_max)
    # ||Phi(t, t+delta)|| at the grid maximum, against the closed form of (eq. 13)
    b = car_U(rep.t) - car_U(rep.t + window)
    phi = max(np.linalg.norm(np.array(exp_shift(ca.DM(x), 3).full()), 2) for x in b)
    assert rep.phi_norm_max == pytest.approx(phi, rel=1e-12)


def test_uco_sec5_input_and_duality(car, car_nominal, record_property):
    """Lemma 2: W_o of (A2, C2) equals J W_c J of the reversed system driven by -u1d."""
    t = np.array([0.0, 20.0, 34.7, 59.6])
    Wo = gramian(car_nominal, t, 10.0, "observability")
    tt = ca.SX.sym("t")
    minus = ChainedNominal(ca.Function("m", [tt], [-car_u1d()(tt)]), 4, car_nominal.span)
    J = np.eye(3)[::-1]
    Wc = J @ gramian(minus, t, 10.0) @ J
    assert np.abs(Wo - Wc).max() / np.abs(Wo).max() <= 1e-12
    for k in (1, 3):
        ref = brute_gramian(car_U, t[k], 10.0, 4, "observability")
        assert np.abs(Wo[k] - ref).max() / np.abs(ref).max() <= 1e-9
    # For (eq. 11) W_o(t, t+d) = (J D) W_c(t, t+d) (J D)^T with D = diag(1, -1, 1): C2 Phi(s, t)
    # reverses Phi(t, s) B2 and flips the sign of beta. Same spectrum, hence the same report.
    D = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(Wo, (J @ D) @ gramian(car_nominal, t, 10.0) @ (J @ D).T,
                               rtol=1e-12, atol=1e-12 * np.abs(Wo).max())
    rep = uco_report(car, 10.0)
    record(record_property, "uco_min_lambda_min_d10", rep.lambda_min_min)
    assert rep.kind == "observability" and rep.verdict == "uniform"
    assert rep.lambda_min_min == pytest.approx(ucc_report(car, 10.0).lambda_min_min, rel=1e-9)


# ---------------------------------------------------------------------------------------
# The verdict and its trend test
# ---------------------------------------------------------------------------------------
def _nominal(expr, n=3, span=(0.0, 45.0)):
    t = ca.SX.sym("t")
    return ChainedNominal(ca.Function("u1d", [t], [expr(t)]), n, span)


def test_verdicts_on_known_cases(record_property):
    t = np.linspace(0.0, 40.0, 81)
    constant = ucc_report(_nominal(lambda s: 1.0 + 0 * s), 5.0, t=t)
    assert constant.verdict == "uniform"
    assert constant.lambda_min.std() <= 1e-12 * constant.lambda_min.mean()
    # |u1d| in L1: beta over a window tends to 0, so lambda_min decays to 0
    vanishing = ucc_report(_nominal(lambda s: ca.exp(-0.2 * s)), 5.0, t=t)
    record(record_property, "vanishing_trend_decay", vanishing.trend_decay)
    assert vanishing.verdict == "not uniform" and vanishing.trend
    # a decaying transient onto a uniform plateau is uniform
    plateau = ucc_report(_nominal(lambda s: 1.0 + ca.exp(-s)), 5.0, t=t)
    assert plateau.verdict == "uniform" and not plateau.trend
    # a sign-changing periodic input (uniformly nonvanishing, Lemma 1): the dips of
    # lambda_min at its zeros recover, so there is no trend
    dips = ucc_report(_nominal(lambda s: ca.sin(0.2 * s)), 5.0, t=t)
    record(record_property, "periodic_sign_change_min", dips.lambda_min_min)
    assert dips.verdict == "uniform" and not dips.trend


def test_ltv_report_on_constant_system():
    A = np.array([[1.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    system = LTVSystem(A, B, span=(0.0, 12.0))
    rep = ucc_report(system, 2.0)
    assert rep.verdict == "uniform"
    np.testing.assert_allclose(rep.lambda_min, rep.lambda_min[0], rtol=1e-10)

    def integrand(s):  # Phi(0, s) B = expm(-A s) B
        v = scipy.linalg.expm(-A * s) @ B[:, 0]
        return np.outer(v, v)

    ref = quad_vec(integrand, 0.0, 2.0, epsabs=1e-16, epsrel=1e-13)[0]
    np.testing.assert_allclose(np.linalg.eigvalsh(ref)[0], rep.lambda_min[0], rtol=1e-9)


def test_jacobian_nominal_of_ppr_matches_finite_differences():
    prob = load_problem("ppr_tracking")
    system = nominal_system(prob, (0.0, 30.0))
    assert not isinstance(system, ChainedNominal)
    h = 1e-6
    for t in (0.3, 7.1, 22.9):
        xd = prob.reference_state(t)[0]

        def f(x, u):
            return np.array(prob.dynamics(t, x, u, xd).full()).ravel()

        x0, u0 = np.zeros(6), np.zeros(2)
        A = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(6)])
        B = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(system.A(t), A, atol=1e-8)
        np.testing.assert_allclose(system.B(t), B, atol=1e-8)
        np.testing.assert_allclose(system.B.many(np.array([t, t]))[1], B, atol=1e-8)
    np.testing.assert_allclose(system.C(0.0) @ system.C(0.0), prob.Q, atol=1e-14)


def test_errors(car, car_nominal):
    with pytest.raises(ValueError, match="window"):
        gramian(car_nominal, [0.0], 0.0)
    with pytest.raises(ValueError, match="kind"):
        gramian(car_nominal, [0.0], 1.0, kind="reachability")
    with pytest.raises(ValueError, match="t: outside"):
        car_nominal.transition(0.0, 200.0)
    with pytest.raises(ValueError, match="nominal"):
        nominal_system(car, None, "exact")
    with pytest.raises(ValueError, match="nominal"):
        nominal_system(load_problem("ppr_tracking"), None, "split")
    with pytest.raises(ValueError, match="span"):
        ChainedNominal(car_u1d(), 4).beta(0.0, 1.0)
    with pytest.raises(ValueError, match="n:"):
        ChainedNominal(car_u1d(), 2)
    with pytest.raises(TypeError, match="source"):
        ucc_report("car_tracking", 5.0)
