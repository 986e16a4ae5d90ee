"""Riccati equations ([NearOpt] §6, spec near_optimal.md checks 8-11) against independent references."""
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from ocp_chained import ProblemError, load_problem, solve_riccati
from ocp_chained.riccati import ChainedRiccati, DRESolution, solve_are, solve_dre, solve_periodic_dre
from ocp_chained.riccati import terminal_weight

PERIOD = 20 * math.pi
RNG = np.random.default_rng(20240501)


def record(record_property, name, value):
    """Report a measured figure (shown with ``pytest -rP``, kept in junit XML)."""
    print(f"[measured] {name} = {value!r}")
    record_property(name, value)


def chained_problem(n, u1d, u2d="0", q=(1.0, 1.0), r=(20.0, 20.0), tf=10.0, Q=None, R=None):
    return load_problem({
        "model": {"kind": "chained", "params": {"n": n}, "error": "group"},
        "reference": {"u": [str(u1d), str(u2d)]},
        "horizon": {"t0": 0.0, "tf": tf},
        "boundary": {"x0": [0.0] * n},
        "cost": {"Q": [q[0], q[1]] + [0.0] * (n - 2) if Q is None else Q,
                 "R": list(r) if R is None else R},
    })


def relerr(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def closed_form_n3(u, q2, r2):
    """Spec §6: the ARE of (eq. 28) for n = 3, constant u1d = u != 0 (our own derivation)."""
    b = math.copysign(math.sqrt(q2 * r2), u)
    c = math.sqrt(2 * r2 * abs(u) * math.sqrt(q2 * r2))
    a = math.sqrt(q2 * r2) * c / (r2 * abs(u))
    return np.array([[a, b], [b, c]])


@pytest.fixture(scope="module")
def car():
    return load_problem("car_tracking")


@pytest.fixture(scope="module")
def car_periodic(car):
    return solve_riccati(car, period=PERIOD)


@pytest.fixture(scope="module")
def car_far(car):
    # Independent of the periodic iteration: one backward sweep from P2 = 0 at tf + 4 (tf - t0).
    return solve_riccati(car, horizon_factor=4.0)


# ---------------------------------------------------------------------------------------
# Check 8: constant u1d -> the DRE converges to the ARE
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("n, u, q2, r2", [
    (3, 1.0, 1.0, 20.0), (3, -0.5, 1.0, 20.0), (3, 2.0, 3.0, 0.5),
    (4, 0.7, 2.0, 5.0), (4, -2.0, 1.0, 10.0), (5, 1.5, 0.5, 1.0), (5, -0.8, 3.0, 20.0)])
def test_constant_input_dre_equals_are(n, u, q2, r2, record_property):
    prob = chained_problem(n, u, q=(2.0, q2), r=(3.0, r2), tf=10.0)
    sol = solve_riccati(prob, horizon_factor=40.0)
    L = n - 1
    A2 = u * np.diag(np.ones(L - 1), 1)
    B2 = np.zeros((L, 1))
    B2[-1] = 1
    Q2 = np.zeros((L, L))
    Q2[0, 0] = q2
    are = scipy.linalg.solve_continuous_are(A2, B2, Q2, np.array([[r2]]))
    err = relerr(sol.P2(0.0), are)
    record(record_property, f"dre_vs_are_relerr_n{n}_u{u}", err)
    assert err <= 1e-8
    assert relerr(solve_are(A2, B2, Q2, [[r2]]), are) <= 1e-12
    if n == 3:
        assert relerr(are, closed_form_n3(u, q2, r2)) <= 1e-10
    assert sol.p1 == pytest.approx(math.sqrt(2.0 * 3.0), rel=1e-15)


@pytest.mark.parametrize("u, printed", [
    (1.0, [[2.99070, 4.47214], [4.47214, 13.37481]]),
    (-0.5, [[4.22949, -4.47214], [-4.47214, 9.45742]])])
def test_check8_printed_values(u, printed, record_property):
    sol = solve_riccati(chained_problem(3, u, tf=10.0), horizon_factor=40.0)
    P2 = sol.P2(0.0)
    record(record_property, f"check8_P2_u{u}", P2.round(6).tolist())
    np.testing.assert_allclose(P2, printed, atol=5e-6, rtol=0)
    np.testing.assert_allclose(P2, closed_form_n3(u, 1.0, 20.0), rtol=1e-8, atol=0)


# ---------------------------------------------------------------------------------------
# Check 9: the Sec. V (car) DRE is periodic
# ---------------------------------------------------------------------------------------
P2_0 = [[4.88412, 5.70179, 3.32817], [5.70179, 11.12848, 9.10618], [3.32817, 9.10618, 12.45768]]
P2_10PI = [[10.33222, -0.28792, 0.00401], [-0.28792, 4.48016, -0.12473], [0.00401, -0.12473, 1.93917]]


def test_car_periodic_solution(car_periodic, car_far, record_property):
    sol = car_periodic
    assert isinstance(sol, ChainedRiccati)
    record(record_property, "car_periodic_sweeps", sol.dre.sweeps)
    record(record_property, "car_periodic_error", sol.dre.periodic_error)
    assert sol.dre.periodic_error < 1e-8
    t = np.linspace(0.0, PERIOD, 401)
    # Periodicity of a single long backward integration (no periodic machinery involved).
    far_gap = np.linalg.norm(car_far.P2(t) - car_far.P2(t + PERIOD), ord=2, axis=(1, 2)).max()
    record(record_property, "car_far_P2_t_minus_P2_t_plus_T", far_gap)
    assert far_gap < 1e-8
    agree = np.abs(car_far.P2(t) - sol.P2(t)).max()
    record(record_property, "car_far_vs_periodic", agree)
    assert agree < 1e-8
    for s, printed in ((0.0, P2_0), (10 * math.pi, P2_10PI)):
        record(record_property, f"car_P2({s:.4f})", sol.P2(s).round(6).tolist())
        np.testing.assert_allclose(sol.P2(s), printed, atol=5e-6, rtol=0)


def test_car_eigenvalue_range(car_periodic, record_property):
    t = np.linspace(0.0, PERIOD, 4001)
    ev = car_periodic.dre.eigenvalues(t)
    lo, hi = ev[:, 0].min(), ev[:, -1].max()
    record(record_property, "car_P2_eig_min", lo)
    record(record_property, "car_P2_eig_max", hi)
    # spec: "about [0.421, 47.50]"; the maximum on a fine grid is 47.5106
    assert 0.4205 <= lo <= 0.4215
    assert 47.49 <= hi <= 47.52
    assert np.all(ev > 0)


def test_car_symmetry_and_shapes(car_periodic):
    t = np.linspace(0.0, 2 * PERIOD, 57)
    P = car_periodic.P(t)
    assert P.shape == (57, 4, 4) and car_periodic.P(1.0).shape == (4, 4)
    assert np.array_equal(P, np.swapaxes(P, 1, 2))
    np.testing.assert_allclose(P[5], car_periodic.P(t[5]), rtol=1e-14, atol=0)
    np.testing.assert_allclose(P[:, 0, 0], math.sqrt(20.0), rtol=1e-15)
    assert np.all(P[:, 0, 1:] == 0)
    assert car_periodic.eigenvalues(t).shape == (57, 4)


def test_terminal_weight_riccati(car_periodic, record_property):
    prob = load_problem("car_tracking", {"cost.terminal": "riccati"})
    S = terminal_weight(prob)
    assert S.shape == (4, 4)
    gap = np.abs(S - car_periodic.P(prob.tf)).max()
    record(record_property, "car_terminal_weight_vs_periodic", gap)
    assert gap < 1e-8


# ---------------------------------------------------------------------------------------
# Checks 10 and 11
# ---------------------------------------------------------------------------------------
def test_p1_solves_scalar_are(car_periodic):
    sol = car_periodic
    assert -sol.p1 ** 2 / sol.r1 + sol.q1 == pytest.approx(0.0, abs=1e-13)


def test_lyapunov_identity_check11(car_periodic, record_property):
    """V2' = z'(P2' + P2 Acl + Acl' P2) z = -q2 (C2 z)^2 - (B2' P2 z)^2 / r2 along (eq. 11)."""
    sol, q2, r2 = car_periodic, 1.0, 20.0
    t = RNG.uniform(0.0, 2 * PERIOD, 200)
    z = RNG.normal(size=(200, 3))
    P2, P2dot = sol.P2(t), sol.dre.Pdot(t)
    u1d = 0.3183 + np.sin(0.1 * t)
    Astar = np.diag([1.0, 1.0], 1)
    B2 = np.array([0.0, 0.0, 1.0])
    A2 = u1d[:, None, None] * Astar
    Acl = A2 - np.einsum("i,kj->kij", B2, P2 @ B2) / r2
    M = P2dot + P2 @ Acl + np.swapaxes(Acl, 1, 2) @ P2
    lhs = np.einsum("ki,kij,kj->k", z, M, z)
    rhs = -q2 * z[:, 0] ** 2 - (np.einsum("kij,kj->ki", P2, z) @ B2) ** 2 / r2
    err = np.max(np.abs(lhs - rhs) / np.abs(rhs))
    record(record_property, "check11_relerr", err)
    assert err <= 1e-8


# ---------------------------------------------------------------------------------------
# Finite-horizon LTI problem and the integrator itself
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lqr():
    return load_problem("double_integrator_lqr")


def test_finite_horizon_lqr(lqr, record_property):
    sol = solve_riccati(lqr, horizon="finite")
    assert isinstance(sol, DRESolution) and sol.t_span == (0.0, 5.0)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q, R, S = lqr.Q, lqr.R, lqr.S
    Rinv = np.linalg.inv(R)

    def full(t, p):  # the full (non-symmetrised) matrix equation
        P = p.reshape(2, 2)
        return (-(P @ A + A.T @ P - P @ B @ Rinv @ B.T @ P + Q)).ravel()

    t = np.linspace(0.0, 5.0, 21)
    ref = solve_ivp(full, (5.0, 0.0), S.ravel(), method="DOP853", rtol=1e-13, atol=1e-14,
                    t_eval=t[::-1]).y.T[::-1].reshape(-1, 2, 2)
    P = sol.P(t)
    err = max(relerr(P[k], ref[k]) for k in range(t.size))
    record(record_property, "lqr_finite_vs_scipy_relerr", err)
    assert err <= 1e-8
    np.testing.assert_allclose(sol.P(5.0), S, rtol=1e-13)
    assert np.array_equal(P, np.swapaxes(P, 1, 2))
    # Pdot (from the equation) against a central difference of the dense output
    tm, h = np.linspace(0.2, 4.8, 47), 1e-4
    fd = (sol.P(tm + h) - sol.P(tm - h)) / (2 * h)
    fd_err = np.abs(fd - sol.Pdot(tm)).max() / np.abs(sol.Pdot(tm)).max()
    record(record_property, "lqr_Pdot_vs_fd", fd_err)
    assert fd_err <= 1e-6


def test_infinite_horizon_lti_tends_to_are(lqr, record_property):
    sol = solve_riccati(lqr, horizon_factor=10.0)
    are = solve_are([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], lqr.Q, lqr.R)
    err = relerr(sol.P(0.0), are)
    record(record_property, "lqr_infinite_vs_are", err)
    assert err <= 1e-8


def test_car_pdot_consistent_with_interpolant(car_periodic, record_property):
    tm, h = np.linspace(1.0, PERIOD - 1.0, 61), 1e-4
    fd = (car_periodic.P(tm + h) - car_periodic.P(tm - h)) / (2 * h)
    err = np.abs(fd - car_periodic.Pdot(tm)).max() / np.abs(car_periodic.Pdot(tm)).max()
    record(record_property, "car_Pdot_vs_fd", err)
    assert err <= 1e-6


def test_analytic_jacobian_matches_finite_differences():
    from ocp_chained.riccati import _RiccatiRHS

    A = RNG.normal(size=(3, 3))
    B = RNG.normal(size=(3, 2))
    rhs = _RiccatiRHS(A, B, np.eye(3), np.diag([1.0, 2.0]))
    p = RNG.normal(size=6)
    J = rhs.jac(0.0, p)
    h = 1e-6
    fd = np.column_stack([(rhs.fun(0.0, p + h * e) - rhs.fun(0.0, p - h * e)) / (2 * h)
                          for e in np.eye(6)])
    np.testing.assert_allclose(J, fd, rtol=1e-7, atol=1e-7)


def test_radau_agrees_with_lsoda():
    A = [[0.0, 1.0], [-2.0, -0.1]]
    a = solve_dre(A, [[0.0], [1.0]], np.eye(2), [[1.0]], (0.0, 10.0), method="LSODA")
    b = solve_dre(A, [[0.0], [1.0]], np.eye(2), [[1.0]], (0.0, 10.0), method="Radau", rtol=1e-11)
    t = np.linspace(0.0, 10.0, 11)
    np.testing.assert_allclose(a.P(t), b.P(t), rtol=1e-8, atol=1e-10)


# ---------------------------------------------------------------------------------------
# Jacobian linearisation path
# ---------------------------------------------------------------------------------------
def test_jacobian_path_equals_split_without_u2d(record_property):
    prob = chained_problem(4, "0.5 + 0.3*sin(t)", u2d="0")
    split = solve_riccati(prob, period=2 * math.pi)
    jac = solve_riccati(prob, period=2 * math.pi, nominal="jacobian")
    assert isinstance(jac, DRESolution)
    t = np.linspace(0.0, 2 * math.pi, 33)
    err = np.abs(jac.P(t) - split.P(t)).max()
    record(record_property, "jacobian_vs_split", err)
    assert err <= 1e-8


def test_ppr_tracking_linearisation(record_property):
    prob = load_problem("ppr_tracking", {"cost.terminal": "riccati"})
    assert prob.uses_reference_state
    sol = solve_riccati(prob)
    t = np.linspace(0.0, 30.0, 31)
    P = sol.P(t)
    assert P.shape == (31, 6, 6) and np.array_equal(P, np.swapaxes(P, 1, 2))
    assert np.linalg.eigvalsh(P).min() > 0
    S = terminal_weight(prob)
    np.testing.assert_allclose(S, sol.P(30.0), rtol=1e-12)
    tm, h = np.linspace(1.0, 29.0, 15), 1e-4
    fd = (sol.P(tm + h) - sol.P(tm - h)) / (2 * h)
    err = np.abs(fd - sol.Pdot(tm)).max() / np.abs(sol.Pdot(tm)).max()
    record(record_property, "ppr_Pdot_vs_fd", err)
    assert err <= 1e-6


# ---------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------
def test_split_needs_diagonal_weights():
    Q = np.diag([1.0, 1.0, 0.0])
    Q[0, 1] = Q[1, 0] = 0.2
    coupled = chained_problem(3, 1.0, Q=Q.tolist())
    with pytest.raises(ProblemError, match="cost.Q"):
        solve_riccati(coupled)
    assert solve_riccati(coupled, nominal="jacobian").P(0.0).shape == (3, 3)
    with pytest.raises(ProblemError, match="cost.R"):
        solve_riccati(chained_problem(3, 1.0, R=[[20.0, 1.0], [1.0, 20.0]]))


def test_option_errors(car, lqr):
    with pytest.raises(ValueError, match="horizon"):
        solve_riccati(car, horizon="forever")
    with pytest.raises(ValueError, match="nominal"):
        solve_riccati(car, horizon="finite", nominal="split")
    with pytest.raises(ValueError, match="nominal"):
        solve_riccati(lqr, nominal="split")
    with pytest.raises(ValueError, match="period"):
        solve_riccati(car, period=-1.0)
    with pytest.raises(ProblemError, match="cost.terminal"):
        solve_riccati(load_problem("car_tracking", {"cost.terminal": "riccati"}), horizon="finite")
    sol = solve_riccati(lqr, horizon="finite")
    with pytest.raises(ValueError, match="t: outside"):
        sol.P(6.0)
    with pytest.raises(RuntimeError, match="periodic"):
        solve_periodic_dre([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]], 0.0, 1.0,
                           max_periods=2)
