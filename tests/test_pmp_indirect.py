"""PMP diagnostics (:mod:`ocp_chained.optimal.pmp`) and the indirect TPBVP cross-check."""
import casadi as ca
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.optimal import solve_optimal
from ocp_chained.optimal.indirect import IndirectCheck, indirect_check
from ocp_chained.riccati import terminal_weight


@pytest.fixture(scope="module")
def car():
    """car_tracking (Lie-group error, n = 4, horizon 20 pi, free final state) at N and 2N."""
    p = oc.load_problem("car_tracking")
    return p, solve_optimal(p, N=400), solve_optimal(p, N=800, indirect=True)


def test_car_tracking_problem_data(car):
    p, _, _ = car
    assert (p.nx, p.nu, p.t0, p.tf) == (4, 2, 0.0, pytest.approx(20 * np.pi))
    np.testing.assert_allclose(p.x0, [-2.0, -1.0, np.pi, 0.0])
    np.testing.assert_allclose(np.diag(p.Q), [1, 1, 0, 0])
    np.testing.assert_allclose(np.diag(p.R), [20, 20])
    assert p.xf is None and terminal_weight(p) is None


def test_car_tracking_converges_and_agrees_between_N_and_2N(car):
    _, coarse, fine = car
    assert coarse.status == fine.status == "optimal"
    assert abs(coarse.cost - fine.cost) / fine.cost < 5e-8  # 7 significant digits
    assert f"{coarse.cost:.7g}" == f"{fine.cost:.7g}"
    assert fine.cost == pytest.approx(47.0402542, rel=1e-8)
    assert np.max(np.abs(coarse.x_mesh - fine.x_mesh[::2])) < 1e-6


def test_car_tracking_pmp_residuals_shrink_with_N(car):
    _, coarse, fine = car
    a, b = coarse.pmp, fine.pmp
    assert a["autonomous"] is False and b["autonomous"] is False  # u_d(t) in the dynamics
    assert b["costate_residual_max"] < a["costate_residual_max"] / 3  # order ~2 or more
    assert b["transversality"] < a["transversality"] / 4
    assert b["transversality"] < 1e-10
    assert max(a["stationarity_max"], b["stationarity_max"]) < 1e-10


def test_car_tracking_indirect_cross_check(car):
    _, _, fine = car
    ind = fine.indirect
    assert ind["status"] == "converged" and ind["control_affine"] is True
    assert ind["cost_rel_diff"] <= 1e-6
    assert ind["x_rel_diff"] <= 1e-6
    assert ind["lam_rel_diff"] <= 1e-6


def test_costate_sign_convention_on_a_scalar_problem():
    # x' = u, J = 1/2 ∫ (x^2 + u^2) + 1/2 s x(T)^2: lam = p(t) x with p' = p^2 - 1, p(T) = s,
    # i.e. p = tanh-type solution; here s = 1 makes p = 1 exactly, so lam = x, u = -x.
    p = oc.load_problem({"name": "scalar", "model": {"kind": "custom", "states": ["x"], "inputs": ["u"],
                                                     "dynamics": ["u"]},
                         "horizon": {"tf": 2.0}, "boundary": {"x0": [1.5]},
                         "cost": {"Q": [1.0], "R": [1.0], "terminal": [1.0]}})
    sol = solve_optimal(p, N=40)
    np.testing.assert_allclose(sol.u[1:, 0], -sol.lam[1:, 0], atol=1e-10)  # H_u = u + lam = 0
    np.testing.assert_allclose(sol.lam[:, 0], sol.x[:, 0], atol=1e-5)  # stage values, order d
    np.testing.assert_allclose(sol.lam_mesh[:, 0], sol.x_mesh[:, 0], atol=1e-10)
    np.testing.assert_allclose(sol.x_mesh[:, 0], 1.5 * np.exp(-sol.mesh_points), rtol=1e-9)
    assert sol.cost == pytest.approx(0.5 * 1.5 ** 2, rel=1e-10)  # J* = 1/2 p(0) x0^2
    assert sol.lam[0, 0] > 0  # lam = dJ*/dx0, not its negative


def test_hamiltonian_summary_on_lqr():
    p = oc.load_problem("double_integrator_lqr")
    sol = solve_optimal(p)
    pmp = sol.pmp
    assert pmp["autonomous"] is True
    assert set(pmp) >= {"hamiltonian_spread", "stationarity_max", "costate_residual_max", "transversality"}
    assert pmp["hamiltonian_spread"] < 1e-10 < pmp["hamiltonian_spread_collocation"]
    assert sol.hamiltonian.shape == (sol.mesh["N"] + 1,)
    assert pmp["stationarity_max"] < 1e-10
    assert pmp["transversality"] < 1e-7
    # the Legendre scheme is symplectic: its costate polynomial solves the adjoint exactly
    leg = solve_optimal(p, scheme="legendre").pmp
    assert leg["costate_residual_max"] < 1e-10 < pmp["costate_residual_max"]


def test_indirect_check_lqr_and_fixed_final_state():
    p = oc.load_problem("double_integrator_lqr")
    ind = solve_optimal(p, indirect=True).indirect
    assert ind["status"] == "converged"
    assert max(ind["cost_rel_diff"], ind["x_rel_diff"], ind["lam_rel_diff"]) < 1e-7
    q = oc.load_problem("chained_steering", {"boundary.xf": [0.0, 0.0, 1.0]})  # x3' = u2: J = 1/2
    sol = solve_optimal(q, indirect=True)
    assert sol.cost == pytest.approx(0.5, rel=1e-10)
    assert sol.indirect["status"] == "converged" and sol.indirect["cost_rel_diff"] < 1e-9


def test_indirect_rhs_and_jacobian_are_vectorised_and_consistent():
    p = oc.load_problem("car_tracking")
    chk = IndirectCheck(p)
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 5.0, 7)
    y = rng.normal(size=(8, 7))
    f = chk.fun(t, y)
    J = chk.fun_jac(t, y)
    assert f.shape == (8, 7) and J.shape == (8, 8, 7)
    for k in range(7):
        np.testing.assert_allclose(chk.fun(t[k:k + 1], y[:, k:k + 1])[:, 0], f[:, k])
        eps = 1e-6
        fd = np.column_stack([(chk.fun(t[k:k + 1], y[:, k:k + 1] + eps * e[:, None])[:, 0]
                               - chk.fun(t[k:k + 1], y[:, k:k + 1] - eps * e[:, None])[:, 0]) / (2 * eps)
                              for e in np.eye(8)])
        np.testing.assert_allclose(J[:, :, k], fd, atol=1e-6)


def test_non_affine_dynamics_use_a_newton_rootfinder():
    p = oc.load_problem({"name": "nonaffine", "model": {"kind": "custom", "states": ["p", "w"],
                                                        "inputs": ["a"],
                                                        "dynamics": ["w", "a + 0.2*sin(a)"]},
                         "horizon": {"tf": 3.0}, "boundary": {"x0": [1.0, 0.0]},
                         "cost": {"Q": [1.0, 0.1], "R": [0.5], "terminal": [2.0, 1.0]}})
    sol = solve_optimal(p, indirect=True)
    ind = sol.indirect
    assert ind["control_affine"] is False and ind["status"] == "converged"
    assert max(ind["cost_rel_diff"], ind["x_rel_diff"], ind["lam_rel_diff"]) < 1e-7
    assert sol.pmp["stationarity_max"] < 1e-10


def test_bounded_problems_are_skipped_by_the_indirect_check():
    p = oc.load_problem("double_integrator_lqr", {"bounds.u_max": [0.3]})
    ind = indirect_check(p, solve_optimal(p, N=40))
    assert ind["status"] == "skipped" and "bounds.u_max" in ind["reason"]


def test_pmp_functions_are_built_once_per_collocation():
    from ocp_chained.optimal import Collocation
    from ocp_chained.presets import resolve_settings
    p = oc.load_problem("double_integrator_lqr")
    coll = Collocation(p, resolve_settings(p, N=20))
    check = coll._pmp
    coll.solve()
    at_points, estimator = check._at_points, coll._estimator
    mapped = dict(estimator._mapped)
    coll.solve(x0=[0.5, 0.5])
    assert coll._pmp is check and check._at_points is at_points
    assert isinstance(at_points.fn, ca.Function) and at_points.fn.name() == "map60_H"
    # the mesh error estimate: one map (through its buffer) per number of intervals, reused
    assert list(mapped) == [20] and estimator._mapped == mapped
