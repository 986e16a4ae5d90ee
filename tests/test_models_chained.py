"""Chained form: Lie-group axioms, error definitions and the error system ([NearOpt] §1, spec checks 1-3)."""
import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ocp_chained.models import chained as ch
from ocp_chained.models import get_model

RNG = np.random.default_rng(20261213)


def _fun(builder, n, chains=None):
    chains = chains or (n - 1,)
    nx = 1 + sum(chains)
    a, b = ca.SX.sym("a", nx), ca.SX.sym("b", nx)
    f = ca.Function("f", [a, b], [builder(a, b, chains)])
    return lambda p, q: np.array(f(p, q)).ravel()


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_group_axioms(n):
    prod = _fun(ch.group_product, n)
    x = ca.SX.sym("x", n)
    inv_f = ca.Function("inv", [x], [ch.group_inverse(x, (n - 1,))])
    inv = lambda p: np.array(inv_f(p)).ravel()
    zero = np.zeros(n)
    for _ in range(20):
        a, b, c = (RNG.normal(size=n) for _ in range(3))
        assert np.allclose(prod(zero, a), a, atol=1e-14) and np.allclose(prod(a, zero), a, atol=1e-14)
        assert np.abs(prod(inv(a), a)).max() < 1e-12
        assert np.abs(prod(a, inv(a))).max() < 1e-12
        assert np.abs(prod(prod(a, b), c) - prod(a, prod(b, c))).max() < 1e-12


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_error_closed_form_is_group_error(n):
    """x_e = x_d^{-1} * x, and x = x_d * x_e (spec check 2)."""
    prod = _fun(ch.group_product, n)
    err = _fun(ch.group_error, n)
    x = ca.SX.sym("x", n)
    inv = ca.Function("inv", [x], [ch.group_inverse(x, (n - 1,))])
    for _ in range(20):
        xs, xd = RNG.normal(size=n), RNG.normal(size=n)
        xe = err(xs, xd)
        assert np.abs(np.array(prod(inv(xd), xs)).ravel() - xe).max() < 1e-12
        assert np.abs(prod(xd, xe) - xs).max() < 1e-12


def test_explicit_n4_error_of_section_v():
    x, xd = RNG.normal(size=4), RNG.normal(size=4)
    xe = _fun(ch.group_error, 4)(x, xd)
    x2e = x[1] - xd[1] + (x[0] - xd[0]) * (xd[0] * xd[3] - xd[2]) + 0.5 * (xd[0] ** 2 - x[0] ** 2) * xd[3]
    assert abs(xe[1] - x2e) < 1e-13
    assert abs(xe[2] - (x[2] - xd[2] - xd[3] * (x[0] - xd[0]))) < 1e-13


def _inputs(t):
    return np.array([0.7 + 0.5 * np.sin(1.3 * t), 0.4 * np.cos(0.9 * t) - 0.2])


def _ref_inputs(t):
    return np.array([0.5 + np.sin(0.6 * t), 0.3 * np.cos(0.4 * t)])


@pytest.mark.parametrize("n", [3, 4, 5, 6])
@pytest.mark.parametrize("kind", ["group", "conventional"])
def test_error_system_is_derivative_of_error(n, kind):
    """Simulate plant and reference; d/dt of the error equals the error system (spec check 3)."""
    model = get_model("chained", n=n)
    f = model.f
    emap = model.error_map(kind)
    fe = model.error_system(kind)

    def rhs(t, s):
        return np.concatenate([np.array(f(t, s[:n], _inputs(t))).ravel(),
                               np.array(f(t, s[n:], _ref_inputs(t))).ravel()])

    s0 = np.concatenate([RNG.normal(size=n), RNG.normal(size=n)])
    sol = solve_ivp(rhs, (0, 3), s0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    # exact chain rule along the solution: d/dt e(x, xd) = J_x f + J_xd f_d
    xs, xds = ca.SX.sym("x", n), ca.SX.sym("xd", n)
    e = emap(xs, xds)
    jac = ca.Function("J", [xs, xds], [ca.jacobian(e, xs), ca.jacobian(e, xds)])
    worst = 0.0
    for t in np.linspace(0, 3, 31):
        st = sol.sol(t)
        x, xd = st[:n], st[n:]
        Jx, Jd = jac(x, xd)
        dedt = np.array(Jx @ f(t, x, _inputs(t)) + Jd @ f(t, xd, _ref_inputs(t))).ravel()
        xe = np.array(emap(x, xd)).ravel()
        v = _inputs(t) - _ref_inputs(t)
        worst = max(worst, np.abs(dedt - np.array(fe(t, xe, v, xd, _ref_inputs(t))).ravel()).max())
    assert worst < 1e-10
    # and a finite-difference check of the same identity on the simulated trajectory
    t, h = 1.7, 1e-5
    e_of = lambda tt: np.array(emap(sol.sol(tt)[:n], sol.sol(tt)[n:])).ravel()
    fd = (e_of(t + h) - e_of(t - h)) / (2 * h)
    st = sol.sol(t)
    exact = np.array(fe(t, e_of(t), _inputs(t) - _ref_inputs(t), st[n:], _ref_inputs(t))).ravel()
    assert np.abs(fd - exact).max() < 1e-6


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_matrix_form_equals_component_form(n):
    """Eq. (3) with A(u1d), B, G(x_e), F(x1e, u2d) equals the group error system."""
    fe = get_model("chained", n=n).error_system("group")
    xe, v, ud = ca.SX.sym("xe", n), ca.SX.sym("v", 2), ca.SX.sym("ud", 2)
    mat = ca.Function("m", [xe, v, ud], [ch.error_rhs_matrices(xe, v, ud[0], ud[1])])
    for _ in range(10):
        a, b, c = RNG.normal(size=n), RNG.normal(size=2), RNG.normal(size=2)
        diff = mat(a, b, c) - fe(0.0, a, b, np.zeros(n), c)
        assert np.abs(np.array(diff)).max() < 1e-13


@pytest.mark.parametrize("n", [3, 4, 5])
def test_subsystem_split(n):
    """(9)/(10): x1e' = v1; z' = A2 z + B2 v2 + G2(z) v1 + F2 x1e, with G2(z) = A* z."""
    fe = get_model("chained", n=n).error_system("group")
    sub = ch.subsystems(n)
    for _ in range(10):
        xe, v, ud = RNG.normal(size=n), RNG.normal(size=2), RNG.normal(size=2)
        full = np.array(fe(0.0, xe, v, np.zeros(n), ud)).ravel()
        z = ca.DM(xe[1:])
        zdot = (ud[0] * sub["Astar"] @ z + sub["B2"] * v[1] + sub["G2"](z) * v[0]
                + ca.DM(ca.evalf(sub["F2"](ca.SX(xe[0]), ca.SX(ud[1])))) * xe[0])
        assert abs(full[0] - v[0]) < 1e-14
        assert np.abs(np.array(zdot).ravel() - full[1:]).max() < 1e-13


def test_conventional_G_matches_spec():
    """§1.6: the conventional error has F = 0 and G[i,1] = x_{(i+1)e} + x_{(i+1)d}."""
    n = 5
    fe = get_model("chained", n=n).error_system("conventional")
    xe, xd, v, ud = RNG.normal(size=n), RNG.normal(size=n), RNG.normal(size=2), RNG.normal(size=2)
    A = np.array(ca.evalf(ch.A_matrix(ca.SX(ud[0]), n)))
    G = np.zeros((n, 2))
    G[1:n - 1, 0] = xe[2:] + xd[2:]
    expect = A @ xe + (np.array(ch.B_matrix(n)) + G) @ v
    assert np.abs(np.array(fe(0.0, xe, v, xd, ud)).ravel() - expect).max() < 1e-13


def test_nm_chained_form_error_system():
    """(n,m) generalisation: the group error system is the derivative of the group error."""
    model = get_model("chained", chains=[3, 2])
    assert model.nx == 6 and model.nu == 3 and model.ny == 3
    emap, fe, f = model.error_map("group"), model.error_system("group"), model.f
    x, xd = ca.SX.sym("x", 6), ca.SX.sym("xd", 6)
    u, ud = ca.SX.sym("u", 3), ca.SX.sym("ud", 3)
    e = emap(x, xd)
    dedt = ca.jacobian(e, x) @ f(0, x, u) + ca.jacobian(e, xd) @ f(0, xd, ud)
    resid = ca.Function("r", [x, xd, u, ud], [dedt - fe(0, e, u - ud, xd, ud)])
    for _ in range(10):
        vals = [RNG.normal(size=k) for k in (6, 6, 3, 3)]
        assert np.abs(np.array(resid(*vals))).max() < 1e-12


def test_bad_dimension_is_rejected():
    with pytest.raises(ValueError, match="model.n"):
        get_model("chained", n=2)
    with pytest.raises(ValueError, match="model.chains"):
        get_model("chained", chains=[1])


@pytest.mark.parametrize("n", [3, 4, 6])
@pytest.mark.parametrize("kind", ["group", "conventional"])
def test_error_inverse_undoes_error_map(n, kind):
    model = get_model("chained", n=n)
    emap, inv = model.error_map(kind), model.error_inverse(kind)
    for _ in range(10):
        x, xd = RNG.normal(size=n), RNG.normal(size=n)
        assert np.abs(np.array(inv(emap(x, xd), xd)).ravel() - x).max() < 1e-12
