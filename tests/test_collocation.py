"""Direct collocation (:mod:`ocp_chained.optimal.collocation`) and solver presets.

Independent checks: the closed-form minimum-energy steering cost, the LQR cost and
costates from a separately integrated Riccati equation, and observed mesh-convergence
orders.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ocp_chained as oc
from ocp_chained.optimal import Collocation, CollocationScheme, mesh_convergence, solve_optimal
from ocp_chained.presets import PresetError, SolverSettings, load_preset, resolve_settings


def steering(a, T, **extra):
    """Chained-form steering 0 -> (0, a, 0) on [0, T]: x2 is the bracket direction
    (x2' = x3 u1), J* = 2 pi |a| / T, reached on a circle of radius sqrt(4 pi |a|) / T."""
    return oc.load_problem("chained_steering", overrides={"boundary.xf": [0.0, a, 0.0],
                                                          "horizon.tf": T, **extra})


@pytest.fixture(scope="module")
def lqr():
    """The double-integrator LQR problem and its Riccati solution P(t) (backward DOP853)."""
    p = oc.load_problem("double_integrator_lqr")
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    BRB = B @ np.linalg.solve(p.R, B.T)

    def rhs(t, y):
        P = y.reshape(2, 2)
        return -(A.T @ P + P @ A - P @ BRB @ P + p.Q).ravel()

    sol = solve_ivp(rhs, (p.tf, p.t0), p.S.ravel(), method="DOP853", rtol=1e-13, atol=1e-14,
                    dense_output=True)
    return p, (lambda t: np.array([sol.sol(ti).reshape(2, 2) for ti in np.atleast_1d(t)]))


# ---------------------------------------------------------------------------------------
# the scheme
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["radau", "legendre"])
@pytest.mark.parametrize("d", [1, 2, 3, 5, 9])
def test_scheme_matrices_are_exact_on_polynomials(name, d):
    sc = CollocationScheme.make(name, d)
    assert sc.tau[0] == 0 and np.all(np.diff(sc.tau) > 0)
    if name == "radau":
        assert sc.tau[-1] == 1.0 and sc.end_is_point
    rng = np.random.default_rng(d)
    coef = rng.normal(size=d + 1)  # a polynomial of degree d
    p = np.polynomial.Polynomial(coef)
    vals = p(sc.tau)
    np.testing.assert_allclose(sc.C.T @ vals, p.deriv()(sc.tau[1:]), atol=1e-9 * np.abs(coef).sum())
    np.testing.assert_allclose(sc.D @ vals, p(1.0), atol=1e-11 * np.abs(coef).sum())
    # quadrature exact to degree 2d-2 (Radau) / 2d-1 (Legendre)
    q = np.polynomial.Polynomial(rng.normal(size=2 * d - (1 if name == "radau" else 0)))
    np.testing.assert_allclose(sc.b @ q(sc.tau[1:]), q.integ()(1.0) - q.integ()(0.0), atol=1e-12)
    # control basis at the ends reproduces degree d-1
    r = np.polynomial.Polynomial(coef[:d])
    np.testing.assert_allclose([sc.E0 @ r(sc.tau[1:]), sc.E1 @ r(sc.tau[1:])], [r(0.0), r(1.0)],
                               atol=1e-9 * np.abs(coef).sum())


# ---------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("a,T", [(1.0, 1.0), (2.5, 3.0), (-0.7, 2.0)])
def test_chained_steering_closed_form(a, T):
    sol = solve_optimal(steering(a, T))
    assert sol.status == "optimal"
    assert sol.mesh == {"N": 200, "degree": 3, "scheme": "radau"}
    J = 2 * math.pi * abs(a) / T
    assert abs(sol.cost - J) / J <= 1e-8
    assert sol.pmp["autonomous"] is True
    assert sol.pmp["hamiltonian_spread"] / abs(sol.pmp["hamiltonian_mean"]) <= 1e-6
    assert sol.pmp["stationarity_max"] <= 1e-8
    # the optimum is a circle: |u| = sqrt(4 pi |a|) / T, constant
    speed = np.linalg.norm(sol.u[1:], axis=1)
    np.testing.assert_allclose(speed, math.sqrt(4 * math.pi * abs(a)) / T, rtol=1e-6)
    # H = L + lam'f = -|u|^2 / 2 on the optimum (u = -f_u' lam)
    assert sol.pmp["hamiltonian_mean"] == pytest.approx(-J / T, rel=1e-8)
    np.testing.assert_allclose(sol.x[-1], [0.0, a, 0.0], atol=1e-10)


@pytest.mark.parametrize("scheme,degree,tol_lam", [("radau", 3, 1e-6), ("legendre", 3, 1e-9)])
def test_lqr_cost_and_costates_match_riccati(lqr, scheme, degree, tol_lam):
    p, P = lqr
    sol = solve_optimal(p, scheme=scheme, degree=degree)
    assert sol.status == "optimal"
    J = 0.5 * p.x0 @ P(p.t0)[0] @ p.x0
    assert abs(sol.cost - J) / J <= 1e-8
    lam_exact = np.einsum("kij,kj->ki", P(sol.t), sol.x)
    assert np.max(np.abs(sol.lam - lam_exact)) <= tol_lam
    # mesh-point costates are superconvergent
    lam_mesh = np.einsum("kij,kj->ki", P(sol.mesh_points), sol.x_mesh)
    assert np.max(np.abs(sol.lam_mesh - lam_mesh)) <= 1e-9
    # sign convention: lam(T) = S x(T) at the free final state, lam(0) = P(0) x0 = dJ*/dx0
    np.testing.assert_allclose(sol.lam_mesh[-1], p.S @ sol.x_mesh[-1], atol=1e-12)
    np.testing.assert_allclose(sol.lam[0], P(p.t0)[0] @ p.x0, atol=1e-9)
    assert sol.pmp["transversality"] <= 1e-7


@pytest.mark.parametrize("scheme,degree,order", [("radau", 3, 5), ("legendre", 2, 4)])
def test_observed_order_matches_theory(lqr, scheme, degree, order):
    p, P = lqr
    sol = solve_optimal(p, scheme=scheme, degree=degree, N=48, convergence=True)
    conv = sol.convergence  # the cheap certificate: merged meshes N/4, N/2 below the solve's N
    assert conv["levels"] == "coarser" and conv["N"] == [12, 24, 48]
    # coarse meshes of this test are honestly reported as unresolved; Ipopt converged on all
    assert set(conv["status"]) <= {"optimal", "mesh_unresolved"} and conv["order_verdict"] == "asymptotic"
    assert conv["observed_order"] == pytest.approx(order, abs=0.3)
    assert conv["state_order"] == pytest.approx(order, abs=0.5)
    q = conv["observed_order"]
    assert conv["estimate"] == "Richardson"
    assert conv["error_estimate"] == pytest.approx(abs(conv["cost"][1] - conv["cost"][2]) / (2 ** q - 1))
    # against the exact error: J* = x0' P(0) x0 / 2 (finite-horizon LQR)
    J = 0.5 * p.x0 @ P(p.t0)[0] @ p.x0
    assert conv["error_estimate"] == pytest.approx(abs(sol.cost - J), rel=0.5)
    # the bisected meshes (2N, 4N) observe the same order
    coll = Collocation(p, resolve_settings(p, scheme=scheme, degree=degree, N=12))
    fine = mesh_convergence(coll, coll.solve(), coarser=False)
    assert fine["levels"] == "finer" and fine["N"] == [12, 24, 48] and fine["estimate"] == "finer mesh"
    assert fine["observed_order"] == pytest.approx(order, abs=0.3)
    assert fine["error_estimate"] == pytest.approx(abs(fine["cost"][0] - fine["cost"][1]))
    np.testing.assert_allclose(fine["cost"], conv["cost"], rtol=1e-10)  # the same three meshes


def test_nonuniform_mesh_and_refinement(lqr):
    p, P = lqr
    mesh = p.t0 + (p.tf - p.t0) * np.linspace(0, 1, 41) ** 1.5
    sol = solve_optimal(p, mesh=mesh)
    assert sol.mesh["N"] == 40
    np.testing.assert_array_equal(sol.mesh_points, mesh)
    J = 0.5 * p.x0 @ P(p.t0)[0] @ p.x0
    assert abs(sol.cost - J) / J <= 1e-7
    coll = Collocation(p, resolve_settings(p), mesh=mesh)
    conv = mesh_convergence(coll, coll.solve(), refinements=1)
    assert conv["N"] == [20, 40] and conv["observed_order"] is None and conv["estimate"] == "bound"
    assert conv["error_estimate"] < 1e-6


# ---------------------------------------------------------------------------------------
# one NLP, many solves
# ---------------------------------------------------------------------------------------
def test_resolve_from_other_initial_state_reuses_the_nlp(lqr):
    p, P = lqr
    coll = Collocation(p, resolve_settings(p, N=50))
    first = coll.solve()
    build = coll.build_time
    x0 = np.array([-0.5, 2.0])
    other = coll.solve(x0=x0)
    assert coll.build_time == build  # nothing rebuilt
    assert other.status == "optimal"
    assert other.cost == pytest.approx(0.5 * x0 @ P(p.t0)[0] @ x0, rel=1e-8)
    np.testing.assert_allclose(other.x[0], x0)
    assert first.cost != pytest.approx(other.cost)


def test_warm_start_primal_dual(lqr):
    p, _ = lqr
    coll = Collocation(p, resolve_settings(p, N=50))
    car = oc.load_problem("car_tracking")
    cc = Collocation(car, resolve_settings(car, N=100))
    base = cc.solve()
    x0 = car.x0 + np.array([0.05, -0.05, 0.02, 0.0])
    cold = cc.solve(x0=x0)
    warm = cc.solve(x0=x0, warm_start=base)
    assert warm.status == cold.status and warm.converged and cold.converged
    assert warm.cost == pytest.approx(cold.cost, rel=1e-10)
    assert warm.iterations < cold.iterations
    with pytest.raises(ValueError, match="warm_start"):
        coll.solve(warm_start=base)  # another layout
    with pytest.raises(ValueError, match="guess"):
        cc.solve(guess=base, warm_start=base)


def test_guesses_callable_arrays_and_default_determinism():
    p = steering(1.0, 1.0)
    coll = Collocation(p, resolve_settings(p, N=40))
    a, b = coll.solve(), coll.solve()
    np.testing.assert_array_equal(a.x, b.x)  # deterministic default guess
    assert a.iterations == b.iterations
    J = 2 * math.pi
    w = 2 * math.pi
    r = math.sqrt(4 * math.pi)

    def circle(t):  # an exact optimum (a = 1: clockwise in the (x1, x3) plane) as a guess
        u = np.column_stack([r * np.cos(w * t), -r * np.sin(w * t)])
        x1, x3 = r / w * np.sin(w * t), -r / w * (1 - np.cos(w * t))
        x2 = r * r / w * (t / 2 + np.sin(2 * w * t) / (4 * w)) - r * r / w ** 2 * np.sin(w * t)
        return np.column_stack([x1, x2, x3]), u

    from_callable = coll.solve(guess=circle)
    assert from_callable.status == "optimal" and abs(from_callable.cost - J) / J < 1e-6
    assert from_callable.iterations <= 3
    from_arrays = coll.solve(guess=(a.t, a.x, a.u))
    assert from_arrays.iterations <= 2 and from_arrays.cost == pytest.approx(a.cost, rel=1e-10)
    from_solution = coll.solve(guess=a)
    assert from_solution.cost == pytest.approx(a.cost, rel=1e-10)
    with pytest.raises(ValueError, match="guess"):
        coll.solve(guess=(a.t, a.x[:, :2], a.u))
    with pytest.raises(ValueError, match="guess"):
        coll.solve(guess=lambda t: (np.zeros((t.size, 2)), np.zeros((t.size, 2))))
    with pytest.raises(ValueError, match="guess"):
        coll.solve(guess="circle")


def test_zero_control_is_degenerate_and_the_default_guess_avoids_it():
    # at u = 0 (and x3 = 0) the linearised dynamics cannot move x2 (x2' = x3 u1), so Ipopt
    # started there stays at u = 0 and declares the problem infeasible
    p = steering(1.0, 1.0)
    coll = Collocation(p, resolve_settings(p, N=40))
    for states in (lambda t: np.zeros((t.size, 3)), lambda t: np.outer(t, [0.0, 1.0, 0.0])):
        stuck = coll.solve(guess=lambda t: (states(t), np.zeros((t.size, 2))))
        assert stuck.status == "Infeasible_Problem_Detected"
        assert np.max(np.abs(stuck.u)) == 0.0
    assert coll.solve().cost == pytest.approx(2 * math.pi, rel=1e-7)


def test_expand_gives_the_same_solution(lqr):
    p, _ = lqr
    a = solve_optimal(p, N=30)
    b = solve_optimal(p, N=30, expand=True)
    assert b.cost == pytest.approx(a.cost, rel=1e-12)
    np.testing.assert_allclose(b.lam, a.lam, atol=1e-10)


# ---------------------------------------------------------------------------------------
# bounds, infeasibility, reference state
# ---------------------------------------------------------------------------------------
def test_input_and_state_bounds_are_enforced(lqr):
    p = oc.load_problem("double_integrator_lqr", {"bounds.u_min": [-0.3], "bounds.u_max": [0.3],
                                                  "bounds.x_min": [-1.0, -0.45]})
    sol = solve_optimal(p, N=60)
    assert sol.status == "optimal"
    tc = np.isin(sol.t, sol.t_collocation)
    assert np.all(np.abs(sol.u[tc]) <= 0.3 + 1e-7) and np.max(np.abs(sol.u[tc])) > 0.299
    assert np.all(sol.x[:, 1] >= -0.45 - 1e-7) and sol.x[:, 1].min() < -0.449
    assert sol.cost > solve_optimal(lqr[0], N=60).cost
    assert sol.pmp["stationarity_max"] <= 1e-6  # sign condition on the active bound


def test_infeasible_data_is_reported_as_a_status():
    p = steering(1.0, 1.0, **{"bounds.u_max": [0.01, 0.01], "bounds.u_min": [-0.01, -0.01]})
    sol = solve_optimal(p, N=50, convergence=True, indirect=True)
    assert sol.status != "optimal" and not sol.success
    assert sol.status in ("Infeasible_Problem_Detected", "Maximum_Iterations_Exceeded",
                          "Restoration_Failed", "Local_Infeasibility")
    assert sol.convergence is None and sol.indirect is None  # checks only for an optimum


def test_reference_state_enters_as_parameter():
    p = oc.load_problem("ppr_tracking", {"horizon.tf": 6.0})
    assert p.uses_reference_state
    coll = Collocation(p, resolve_settings(p, N=60))
    n_par = coll._nlp["p"].numel()
    assert n_par == p.nx + p.nxd * 3 * 60
    sol = coll.solve()
    assert sol.converged and sol.pmp["autonomous"] is False
    fine = solve_optimal(p, N=120)
    assert abs(sol.cost - fine.cost) / fine.cost < 1e-6


# ---------------------------------------------------------------------------------------
# options, presets and errors
# ---------------------------------------------------------------------------------------
def test_unknown_option_and_bad_values_are_named(lqr):
    p, _ = lqr
    with pytest.raises(TypeError, match="degre"):
        solve_optimal(p, degre=3)
    with pytest.raises(ValueError, match="degree"):
        solve_optimal(p, degree=12)
    with pytest.raises(ValueError, match="scheme"):
        solve_optimal(p, scheme="lobatto")
    with pytest.raises(ValueError, match="mesh"):
        solve_optimal(p, mesh=[0.0, 2.0, 1.0, 5.0])
    with pytest.raises(ValueError, match="mesh"):
        solve_optimal(p, mesh=[0.0, 4.0])
    with pytest.raises(ValueError, match="x0"):
        solve_optimal(p, x0=[1.0])
    with pytest.raises(ValueError, match="solver"):
        solve_optimal(p, solver="nosuchpreset")


def test_presets_load_validate_and_merge(tmp_path):
    for name in ("default", "accurate", "fast"):
        s = load_preset(name)
        assert isinstance(s, SolverSettings) and s.name == name
    d = load_preset("default")
    assert (d.scheme, d.degree, d.N, d.tol) == ("radau", 3, 200, 1e-12)
    text = Path(d.source).read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text.replace("degree = 3", "degree = 4"))
    assert load_preset(path).degree == 4 and load_preset(str(path)).name == "mine"
    for bad, field in (("degree = 3", "degree = 0"), ("tol = 1e-12", "tol = -1"),
                       ('linear_solver = "mumps"', 'linear_solver = "nope"'),
                       ("N = 200", "N = 2.5"), ("N = 200", "M = 200")):
        path.write_text(text.replace(bad, field))
        with pytest.raises(PresetError) as err:
            load_preset(path)
        key = field.split(" =")[0]
        assert err.value.field.endswith(key if key != "M" else "M")
    path.write_text(text.replace("N = 200\n", ""))
    with pytest.raises(PresetError, match="mesh.N"):
        load_preset(path)
    p = oc.load_problem("double_integrator_lqr", {"mesh.N": 30, "mesh.scheme": "legendre"})
    s = resolve_settings(p, "fast")
    assert (s.N, s.scheme, s.degree, s.tol) == (30, "legendre", 2, 1e-7)  # problem over preset
    assert resolve_settings(p, "fast", N=7).N == 7  # explicit over problem
    with pytest.raises(PresetError, match="tol"):
        resolve_settings(p, tol=0)
    assert solve_optimal(p, solver="fast").mesh == {"N": 30, "degree": 2, "scheme": "legendre"}


def test_iteration_lines_shown_when_verbose(lqr, capsys):
    p, _ = lqr
    solve_optimal(p, N=10)
    assert capsys.readouterr().out == ""
    solve_optimal(p, N=10, verbose=True)
    out = capsys.readouterr().out
    assert "iter" in out and "inf_pr" in out
