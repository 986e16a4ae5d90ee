"""Second-order chained form (1)/(4) and the PPR manipulator (27)-(37) of [Aneke 2003]
(spec cascaded_backstepping.md §1-2, §9)."""
import math

import casadi as ca
import numpy as np
import pytest

import ocp_chained.models as models
from ocp_chained.models import get_model
from ocp_chained.models.second_order import (check_configuration, ppr_lbar,
                                             ppr_mechanical_reference, ppr_reference)
from helpers import dm, record

N_POINTS = 60




def random_ppr_params(rng):
    return dict(m1=rng.uniform(0.5, 3), m2=rng.uniform(0.5, 3), m3=rng.uniform(0.5, 3),
                I3=rng.uniform(0.01, 0.5), l=rng.uniform(0.1, 1))


def random_ppr_state(rng):
    return np.r_[rng.uniform(-3, 3, 2), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3, 3)]


# --------------------------------------------------------------------- second-order chained
def test_second_order_chained_model():
    soc = get_model("second_order_chained")
    assert soc.states == ("x11", "x12", "x21", "x22", "x31", "x32")
    assert soc.inputs == ("u1", "u2")
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_allclose(dm(soc.f(0, x, [0.5, -0.25])), [2.0, 0.5, 4.0, -0.25, 6.0, 1.5])


def test_second_order_conventional_error_is_eq4(record_property):
    """xe' of the conventional error system equals (4) at random points."""
    fe = get_model("second_order_chained").error_system("conventional")
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        xe, xd = rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6)
        v, ud = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        u1, u1d = ud[0] + v[0], ud[0]
        x2 = xe[2] + xd[2]
        eq4 = [xe[1], u1 - u1d, xe[3], (ud[1] + v[1]) - ud[1], xe[5],
               xe[2] * u1d + x2 * (u1 - u1d)]
        worst = max(worst, float(np.max(np.abs(dm(fe(rng.uniform(0, 9), xe, v, xd, ud)) - eq4))))
    record(record_property, "second_order_error_eq4_residual", worst)
    assert worst <= 1e-13


def test_second_order_conventional_error_symbolic():
    """Symbolically: fe - (4) is a polynomial of degree <= 2 that vanishes with its gradient
    and Hessian at 0 (its third derivatives are structurally zero), hence identically 0."""
    fe = get_model("second_order_chained").error_system()
    t, xe, v = ca.SX.sym("t"), ca.SX.sym("xe", 6), ca.SX.sym("v", 2)
    xd, ud = ca.SX.sym("xd", 6), ca.SX.sym("ud", 2)
    x2 = xe[2] + xd[2]
    eq4 = ca.vertcat(xe[1], v[0], xe[3], v[1], xe[5], xe[2] * ud[0] + x2 * v[0])
    diff = fe(t, xe, v, xd, ud) - eq4
    z = ca.vertcat(t, xe, v, xd, ud)
    for i in range(6):
        H, g = ca.hessian(diff[i], z)
        assert ca.jacobian(ca.vec(H), z).nnz() == 0
        d0, g0, H0 = ca.Function("d", [z], [diff[i], g, H])(np.zeros(z.shape[0]))
        assert float(d0) == 0.0 and not np.any(dm(g0)) and not np.any(ca.DM(H0).full())


# ----------------------------------------------------------------------------------- PPR
def test_ppr_model_basics():
    p = get_model("ppr")
    assert p.states == ("r_x", "r_y", "theta", "r_x_dot", "r_y_dot", "theta_dot")
    assert p.inputs == ("tau_x", "tau_y")
    assert p.transform.target == "second_order_chained"
    assert p.transform.target in models.model_kinds()
    assert ppr_lbar(**p.params) == pytest.approx(2.0 / 3.0, abs=1e-15)
    # q = 0 maps to x = 0 (spec §9.3)
    np.testing.assert_allclose(dm(p.transform.state(np.zeros(6))), np.zeros(6), atol=0)


@pytest.mark.parametrize("bad", [{"m1": 0}, {"m2": -1}, {"m3": float("nan")}, {"I3": -0.1},
                                 {"l": 0.0}, {"l": "0.5"}])
def test_ppr_param_validation(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=rf"model\.params\.{name}: expected a"):
        get_model("ppr", **bad)


def _ppr_symbolic_checks(model):
    """Functions of (xp, u) / (xp, tau) for the transform identities."""
    tr = model.transform
    soc = get_model("second_order_chained")
    t = ca.SX.sym("t")
    xp, u, tau = ca.SX.sym("xp", 6), ca.SX.sym("u", 2), ca.SX.sym("tau", 2)
    xc = tr.state(xp)
    J = ca.jacobian(xc, xp)
    f_fb = model.f(t, xp, tr.input_inv(xp, u))
    # d/dt of transform.state along f, minus the second-order chained form
    chained_res = ca.mtimes(J, f_fb) - soc.f(t, xc, u)
    th = xp[2]
    lbar = ppr_lbar(**model.params)
    # (30): commanded joint-3 accelerations
    c, s, thd = ca.cos(th), ca.sin(th), xp[5]
    p_ = u[0] / c + lbar * thd**2
    q_ = lbar * (u[1] * c**2 - 2 * thd**2 * ca.tan(th))
    v30 = ca.vertcat(c * p_ + s * q_, s * p_ - c * q_)
    accel_res = f_fb[3:5] - v30
    # (28) along the dynamics, arbitrary torques
    f_tau = model.f(t, xp, tau)
    constraint = lbar * f_tau[5] - f_tau[3] * ca.sin(th) + f_tau[4] * ca.cos(th)
    # (33): any torque gives x3'' = x2 x1''
    acc = ca.mtimes(J, f_tau)
    res33 = acc[5] - xc[2] * acc[1]
    return (ca.Function("r1", [t, xp, u], [chained_res]),
            ca.Function("r2", [t, xp, u], [accel_res]),
            ca.Function("r3", [t, xp, tau], [ca.vertcat(constraint, res33)]))


def test_ppr_feedback_gives_second_order_chained(record_property):
    rng = np.random.default_rng(27)
    worst_chain = worst_acc = worst_con = 0.0
    for _ in range(6):
        model = get_model("ppr", **random_ppr_params(rng))
        r_chain, r_acc, r_con = _ppr_symbolic_checks(model)
        for _ in range(N_POINTS):
            xp = random_ppr_state(rng)
            u = rng.uniform(-3, 3, 2)
            tau = rng.uniform(-5, 5, 2)
            t = rng.uniform(0, 10)
            worst_chain = max(worst_chain, float(np.max(np.abs(dm(r_chain(t, xp, u))))))
            worst_acc = max(worst_acc, float(np.max(np.abs(dm(r_acc(t, xp, u))))))
            worst_con = max(worst_con, float(np.max(np.abs(dm(r_con(t, xp, tau))))))
    record(record_property, "ppr_chained_residual_max", worst_chain)
    record(record_property, "ppr_rdd_equals_v30_residual_max", worst_acc)
    record(record_property, "ppr_constraint28_residual_max", worst_con)
    assert worst_chain <= 1e-9
    assert worst_acc <= 1e-9
    assert worst_con <= 1e-9


def test_ppr_dynamics_solve_mass_matrix(record_property):
    """f solves M(q) q'' = [tau_x + m3 l cos th thd^2, tau_y + m3 l sin th thd^2, 0] (27)."""
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(6):
        prm = random_ppr_params(rng)
        model = get_model("ppr", **prm)
        mx, my = prm["m1"] + prm["m2"] + prm["m3"], prm["m2"] + prm["m3"]
        c3 = prm["m3"] * prm["l"]
        I = prm["I3"] + prm["m3"] * prm["l"] ** 2  # noqa: E741
        for _ in range(20):
            xp, tau = random_ppr_state(rng), rng.uniform(-5, 5, 2)
            th, thd = xp[2], xp[5]
            M = np.array([[mx, 0, -c3 * math.sin(th)], [0, my, c3 * math.cos(th)],
                          [-c3 * math.sin(th), c3 * math.cos(th), I]])
            b = np.array([tau[0] + c3 * math.cos(th) * thd**2,
                          tau[1] + c3 * math.sin(th) * thd**2, 0.0])
            qdd = dm(model.f(0, xp, tau))[3:]
            worst = max(worst, float(np.max(np.abs(M @ qdd - b))))
            np.testing.assert_allclose(dm(model.f(0, xp, tau))[:3], xp[3:])
    record(record_property, "ppr_eq27_residual_max", worst)
    assert worst <= 1e-12


def test_ppr_transform_inverses(record_property):
    rng = np.random.default_rng(29)
    e_state = e_state2 = e_in = e_in2 = 0.0
    for _ in range(5):
        tr = get_model("ppr", **random_ppr_params(rng)).transform
        for _ in range(N_POINTS):
            xp, u, tau = random_ppr_state(rng), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
            xc = dm(tr.state(xp))
            e_state = max(e_state, np.max(np.abs(dm(tr.state_inv(xc)) - xp)))
            e_state2 = max(e_state2, np.max(np.abs(dm(tr.state(tr.state_inv(xc))) - xc)))
            e_in = max(e_in, np.max(np.abs(dm(tr.input(xp, tr.input_inv(xp, u))) - u)))
            e_in2 = max(e_in2, np.max(np.abs(dm(tr.input_inv(xp, tr.input(xp, tau))) - tau)))
    record(record_property, "ppr_state_inv_o_state", e_state)
    record(record_property, "ppr_state_o_state_inv", e_state2)
    record(record_property, "ppr_input_o_input_inv", e_in)
    record(record_property, "ppr_input_inv_o_input", e_in2)
    assert max(e_state, e_state2) <= 1e-11
    assert max(e_in, e_in2) <= 1e-10


def test_ppr_state_map_formula():
    prm = dict(m1=2.0, m2=1.5, m3=0.8, I3=0.05, l=0.3)
    lbar = (0.05 + 0.8 * 0.09) / (0.8 * 0.3)
    assert ppr_lbar(**prm) == pytest.approx(lbar, rel=1e-15)
    tr = get_model("ppr", **prm).transform
    rx, ry, th, vx, vy, w = 0.3, -0.2, 0.6, 1.1, -0.7, 0.9
    expect = [rx + lbar * (math.cos(th) - 1), vx - lbar * math.sin(th) * w,
              math.tan(th), w / math.cos(th) ** 2,
              ry + lbar * math.sin(th), vy + lbar * math.cos(th) * w]
    np.testing.assert_allclose(dm(tr.state([rx, ry, th, vx, vy, w])), expect, rtol=1e-15,
                               atol=1e-15)


# ------------------------------------------------------------------------------ reference
def test_ppr_reference_satisfies_eq2_and_35(record_property):
    rng = np.random.default_rng(34)
    worst = 0.0
    for _ in range(5):
        r1, r2, a = rng.uniform(0.3, 2, 3)
        x1d0, x3d0 = rng.uniform(-1, 1, 2)
        t = np.linspace(0, 12, 241)
        xd, ud = ppr_reference(t, r1=r1, r2=r2, a=a, x1d0=x1d0, x3d0=x3d0)
        assert xd.shape == (241, 6) and ud.shape == (241, 2)
        # analytic second derivatives of (36)
        sa, ca_ = np.sin(a * t), np.cos(a * t)
        x1dd = -r1 * a**2 * sa
        x2dd = -r2 * a**2 * ca_
        x3dd = -r1 * r2 * a**2 / 2 * np.sin(2 * a * t)
        # (2): x1d'' = u1d, x2d'' = u2d, x3d'' = x2d u1d
        worst = max(worst, np.max(np.abs(x1dd - ud[:, 0])), np.max(np.abs(x2dd - ud[:, 1])),
                    np.max(np.abs(x3dd - xd[:, 2] * ud[:, 0])))
        # velocity entries are the derivatives of the positions (central differences)
        h = 1e-5
        xp_, _ = ppr_reference(t + h, r1=r1, r2=r2, a=a, x1d0=x1d0, x3d0=x3d0)
        xm_, _ = ppr_reference(t - h, r1=r1, r2=r2, a=a, x1d0=x1d0, x3d0=x3d0)
        fd = (xp_ - xm_) / (2 * h)
        np.testing.assert_allclose(fd[:, [0, 2, 4]], xd[:, [1, 3, 5]], atol=1e-8)
        np.testing.assert_allclose(fd[:, [1, 3, 5]][:, :2], ud, atol=1e-8)
        np.testing.assert_allclose(fd[:, 5], xd[:, 2] * ud[:, 0], atol=1e-8)
        # (35)
        x0, _ = ppr_reference(0.0, r1=r1, r2=r2, a=a, x1d0=x1d0, x3d0=x3d0)
        np.testing.assert_allclose(x0, [x1d0, r1 * a, r2, 0.0, x3d0, a * r1 * r2 / 4],
                                   atol=1e-15)
    record(record_property, "ppr_reference_eq2_residual", worst)
    assert worst <= 1e-13
    # simulation numbers of spec §9.6
    x, u = ppr_reference(np.array([0.0, 1.0]))
    np.testing.assert_allclose(u[1], [-math.sin(1.0), -math.cos(1.0)], atol=1e-15)
    np.testing.assert_allclose(x[1, 2:4], [math.cos(1.0), -math.sin(1.0)], atol=1e-15)


def test_ppr_reference_integrates_eq2(record_property):
    """Integrating (2) from (35) under (34) reproduces (36)."""
    from scipy.integrate import solve_ivp
    soc = get_model("second_order_chained")
    x0, _ = ppr_reference(0.0)

    def rhs(t, x):
        return dm(soc.f(t, x, ppr_reference(t)[1]))

    ts = np.linspace(0, 10, 101)
    sol = solve_ivp(rhs, (0, 10), x0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=ts)
    err = float(np.max(np.abs(sol.y.T - ppr_reference(ts)[0])))
    record(record_property, "ppr_reference_simulation_error", err)
    assert err <= 1e-8


def test_ppr_mechanical_reference_maps_back(record_property):
    rng = np.random.default_rng(37)
    worst = 0.0
    for _ in range(5):
        prm = random_ppr_params(rng)
        lbar = ppr_lbar(**prm)
        tr = get_model("ppr", **prm).transform
        r1, r2, a = rng.uniform(0.3, 2, 3)
        t = np.linspace(0, 10, 101)
        qd = ppr_mechanical_reference(t, r1=r1, r2=r2, a=a, lbar=lbar)
        xd, _ = ppr_reference(t, r1=r1, r2=r2, a=a, lbar=lbar)
        assert qd.shape == (101, 6)
        np.testing.assert_allclose(qd[:, 2], np.arctan(r2 * np.cos(a * t)), atol=1e-15)
        mapped = np.array([dm(tr.state(q)) for q in qd])
        worst = max(worst, float(np.max(np.abs(mapped - xd))))
    record(record_property, "ppr_mechanical_reference_roundtrip", worst)
    assert worst <= 1e-12
    # q_d(0) of spec §9.6 for r1 = r2 = a = 1
    lb = 2.0 / 3.0
    q0 = ppr_mechanical_reference(0.0, lbar=lb)
    np.testing.assert_allclose(q0[:3], [lb * (1 - math.sqrt(2) / 2), -math.sqrt(2) / 2 * lb,
                                        math.pi / 4], atol=1e-15)


# ------------------------------------------------------------------------ configuration (31)
def test_check_configuration():
    assert check_configuration(0.3) == pytest.approx(0.3)
    np.testing.assert_array_equal(check_configuration([0.1, -1.5]), [0.1, -1.5])
    for bad in (math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-12, 2.0, float("nan")):
        with pytest.raises(ValueError, match=r"leaves the chart θ ∈ \(−π/2, π/2\)"):
            check_configuration(bad)
    with pytest.raises(ValueError, match=r"singular at θ = ±π/2"):
        check_configuration(np.array([0.0, 0.2, math.pi / 2]))


def test_ppr_simulation_matches_second_order_chained(record_property):
    """(27) under tau = input_inv(xp, u(t)), mapped by (29), coincides with (1) under u(t)."""
    from scipy.integrate import solve_ivp
    model = get_model("ppr", m1=2.0, m2=1.5, m3=0.8, I3=0.05, l=0.3)
    tr = model.transform
    soc = get_model("second_order_chained")

    def u_of(t):
        return np.array([-math.sin(t) + 0.2, 0.5 * math.cos(1.3 * t)])

    def rhs_ppr(t, xp):
        check_configuration(xp[2])
        return dm(model.f(t, xp, tr.input_inv(xp, u_of(t))))

    def rhs_soc(t, x):
        return dm(soc.f(t, x, u_of(t)))

    xc0 = np.array([0.1, 0.0, 0.3, -0.2, -0.1, 0.2])
    ts = np.linspace(0, 6, 61)
    opts = dict(method="DOP853", rtol=1e-11, atol=1e-13, t_eval=ts)
    sp = solve_ivp(rhs_ppr, (0, 6), dm(tr.state_inv(xc0)), **opts)
    sc = solve_ivp(rhs_soc, (0, 6), xc0, **opts)
    assert sp.success and sc.success
    mapped = np.column_stack([dm(tr.state(x)) for x in sp.y.T])
    err = float(np.max(np.abs(mapped - sc.y)))
    record(record_property, "ppr_simulation_max_error", err)
    assert err <= 1e-8
