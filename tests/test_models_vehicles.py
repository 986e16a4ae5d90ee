"""Car-like robot ([NearOpt] eq. 83, spec near_optimal.md §10) and unicycle ([Xi 2003] (21),
spec switching_scaling.md §10.1): dynamics and transforms to the chained (-like) forms."""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ocp_chained.models as models
from ocp_chained.models import get_model
from ocp_chained.models.vehicles import unicycle_xi_transform
from helpers import dm, record

N_POINTS = 60




def transform_residual(model, target, tr=None):
    """``(t, xp, u) -> (r, s)`` with ``r = J_T(xp) f(xp, input_inv(xp, u)) - f_target(T(xp), u)``
    and ``s = |J_T| |f| + |f_target|``, the size of the terms that cancel in ``r``."""
    tr = tr or model.transform
    xp = ca.SX.sym("xp", model.nx)
    u = ca.SX.sym("u", target.nu)
    t = ca.SX.sym("t")
    xc = tr.state(xp)
    J = ca.jacobian(xc, xp)
    f = model.f(t, xp, tr.input_inv(xp, u))
    g = target.f(t, xc, u)
    return ca.Function("res", [t, xp, u],
                       [ca.mtimes(J, f) - g, ca.mtimes(ca.fabs(J), ca.fabs(f)) + ca.fabs(g)])


def random_car_state(rng):
    return np.r_[rng.uniform(-5, 5, 2), rng.uniform(-1.4, 1.4, 2)]


# ------------------------------------------------------------------------------- car-like
def test_car_registered_and_shapes():
    assert {"car_like", "unicycle", "unicycle_chained"} <= set(models.model_kinds())
    car = get_model("car_like")
    assert car.states == ("x_c", "y_c", "theta_c", "phi_c")
    assert car.inputs == ("w_c1", "w_c2")
    assert car.params == {"rho_c": 1.0, "l_c": 1.0}
    assert car.ny == 2
    assert car.transform.target == "chained"
    assert car.transform.target in models.model_kinds()
    assert car.f.name_in() == ["t", "x", "u"]
    assert car.transform.input_inv.name_in() == ["xp", "u"]
    y = dm(car.output(0.0, [1.0, 2.0, 0.3, 0.1]))
    np.testing.assert_allclose(y, [1.0, 2.0])


def test_car_dynamics_eq83():
    car = get_model("car_like", rho_c=0.4, l_c=1.7)
    x = np.array([0.3, -1.2, 0.7, -0.5])
    w = np.array([1.3, -0.4])
    expect = [0.4 * math.cos(0.7) * 1.3, 0.4 * math.sin(0.7) * 1.3,
              0.4 / 1.7 * math.tan(-0.5) * 1.3, -0.4]
    np.testing.assert_allclose(dm(car.f(0.0, x, w)), expect, rtol=0, atol=1e-15)


@pytest.mark.parametrize("bad", [{"rho_c": 0.0}, {"rho_c": -1}, {"l_c": float("nan")},
                                 {"l_c": "1"}, {"l_c": True}])
def test_car_param_validation(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=rf"model\.params\.{name}: expected a positive"):
        get_model("car_like", **bad)


def test_car_transform_jacobian_identity(record_property):
    """d/dt of (x1..x4) along (83) with w = input_inv(xp, u) is (u1, x3 u1, x4 u1, u2).

    The x4' row cancels terms of size ~ 3 |sin th| tan^2 phi |u1| / (l^2 cos^5 th) (up to ~1e6
    in this box), so the absolute floating-point residual grows toward the corners
    |theta|, |phi| -> 1.4: it stays <= 1e-10 on this deterministic sample but can reach ~3e-10
    on others. The residual relative to the cancelling terms is the exactness criterion.
    """
    rng = np.random.default_rng(83)
    chained4 = get_model("chained", n=4)
    worst = worst_rel = 0.0
    for _ in range(5):
        car = get_model("car_like", rho_c=rng.uniform(0.2, 2.0), l_c=rng.uniform(0.5, 3.0))
        res = transform_residual(car, chained4)
        for _ in range(N_POINTS):
            r, s = res(rng.uniform(0, 10), random_car_state(rng), rng.uniform(-2, 2, 2))
            r, s = np.abs(dm(r)), dm(s)
            worst = max(worst, float(np.max(r)))
            worst_rel = max(worst_rel, float(np.max(r / (1.0 + s))))
    record(record_property, "car_jacobian_residual_max", worst)
    record(record_property, "car_jacobian_residual_relative_max", worst_rel)
    assert worst <= 1e-10
    assert worst_rel <= 1e-14


def test_car_transform_inverses(record_property):
    rng = np.random.default_rng(1)
    car = get_model("car_like", rho_c=0.7, l_c=1.3)
    tr = car.transform
    e_state = e_input = e_input2 = 0.0
    for _ in range(N_POINTS):
        xp = random_car_state(rng)
        u = rng.uniform(-2, 2, 2)
        w = rng.uniform(-2, 2, 2)
        e_state = max(e_state, np.max(np.abs(dm(tr.state_inv(tr.state(xp))) - xp)))
        e_input = max(e_input, np.max(np.abs(dm(tr.input(xp, tr.input_inv(xp, u))) - u)))
        e_input2 = max(e_input2, np.max(np.abs(dm(tr.input_inv(xp, tr.input(xp, w))) - w)))
    record(record_property, "car_state_inv_o_state", e_state)
    record(record_property, "car_input_o_input_inv", e_input)
    record(record_property, "car_input_inv_o_input", e_input2)
    assert e_state <= 1e-12
    assert e_input <= 1e-9  # u2 cancels terms of size ~1e5 near |theta|, |phi| = 1.4
    assert e_input2 <= 1e-12


def test_car_simulation_matches_chained(record_property):
    """Integrate (83) under w = input_inv(xp, u(t)); mapped to chained coordinates it must
    coincide with the direct integration of the chained form."""
    car = get_model("car_like", rho_c=0.35, l_c=1.6)
    tr = car.transform

    def u_of(t):
        return np.array([1.0 + 0.3 * math.sin(t), 0.2 * math.cos(0.7 * t) - 0.05])

    def rhs_car(t, xp):
        w = dm(tr.input_inv(xp, u_of(t)))
        return dm(car.f(t, xp, w))

    def rhs_chained(t, x):
        u1, u2 = u_of(t)
        return [u1, x[2] * u1, x[3] * u1, u2]

    xc0 = np.array([-2.0, -1.0, 0.5, 0.1])
    xp0 = dm(tr.state_inv(xc0))
    ts = np.linspace(0.0, 6.0, 61)
    opts = dict(method="DOP853", rtol=1e-11, atol=1e-12, t_eval=ts)
    sol_p = solve_ivp(rhs_car, (0, 6.0), xp0, **opts)
    sol_c = solve_ivp(rhs_chained, (0, 6.0), xc0, **opts)
    assert sol_p.success and sol_c.success
    assert np.max(np.abs(sol_p.y[2:])) < 1.4  # stayed well inside the chart
    mapped = np.column_stack([dm(tr.state(x)) for x in sol_p.y.T])
    err = float(np.max(np.abs(mapped - sol_c.y)))
    record(record_property, "car_simulation_max_error", err)
    assert err <= 1e-7


# ------------------------------------------------------------------------------- unicycle
def test_unicycle_shapes_and_dynamics():
    uni = get_model("unicycle", p1=1.3, p2=0.7)
    assert uni.states == ("x", "y", "theta") and uni.inputs == ("v", "omega")
    assert uni.transform.target == "chained"
    x = np.array([0.4, -0.2, 1.1])
    np.testing.assert_allclose(dm(uni.f(0, x, [2.0, -0.5])),
                               [1.3 * 2 * math.cos(1.1), 1.3 * 2 * math.sin(1.1), -0.35],
                               atol=1e-15)
    tgt = get_model("unicycle_chained", p1=1.3, p2=0.7)
    assert tgt.states == ("x0", "x1", "x2") and tgt.inputs == ("u0", "u")
    z = np.array([0.2, 0.5, -0.3])
    np.testing.assert_allclose(dm(tgt.f(0, z, [0.8, 1.5])),
                               [0.7 * 0.8, 0.7 * -0.3 * 0.8, 1.3 * 1.5 - 0.7 * 0.5 * 0.8],
                               atol=1e-15)


@pytest.mark.parametrize("kind", ["unicycle", "unicycle_chained"])
@pytest.mark.parametrize("bad", [{"p1": 0}, {"p2": -0.5}, {"p2": float("inf")}])
def test_unicycle_param_validation(kind, bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=rf"model\.params\.{name}"):
        get_model(kind, **bad)


@pytest.mark.parametrize("target", ["chained", "unicycle_chained"])
def test_unicycle_transforms(record_property, target):
    """Into the 3-state chained form (model's transform) and [Xi 2003]'s chained-like form."""
    rng = np.random.default_rng(21)
    worst = e_state = e_input = 0.0
    for _ in range(8):
        p1, p2 = rng.uniform(0.3, 3.0, 2)
        uni = get_model("unicycle", p1=p1, p2=p2)
        if target == "chained":
            tr, tgt = uni.transform, get_model("chained", n=3)
        else:
            tr, tgt = unicycle_xi_transform(p1, p2), get_model(target, p1=p1, p2=p2)
        res = transform_residual(uni, tgt, tr)
        for _ in range(N_POINTS):
            xp = np.r_[rng.uniform(-5, 5, 2), rng.uniform(-4, 4)]
            u = rng.uniform(-3, 3, 2)
            worst = max(worst, float(np.max(np.abs(dm(res(0.0, xp, u)[0])))))
            e_state = max(e_state, np.max(np.abs(dm(tr.state_inv(tr.state(xp))) - xp)))
            e_input = max(e_input, np.max(np.abs(dm(tr.input(xp, tr.input_inv(xp, u))) - u)))
    record(record_property, "unicycle_transform_residual_max", worst)
    record(record_property, "unicycle_state_inv_o_state", e_state)
    assert worst <= 1e-12
    assert e_state <= 1e-12
    assert e_input <= 1e-12


def test_unicycle_map_formula():
    tr = unicycle_xi_transform()
    x, y, th = 0.7, -1.1, 0.4
    np.testing.assert_allclose(
        dm(tr.state([x, y, th])),
        [th, x * math.sin(th) - y * math.cos(th), x * math.cos(th) + y * math.sin(th)],
        atol=1e-15)
    np.testing.assert_allclose(dm(tr.input([x, y, th], [2.0, 3.0])), [3.0, 2.0])
