"""Ball and beam and mass-spring-damper models of [MPE 2014]: Lagrangian derivation, the
class split, constants and open-loop eigenvalues."""
import casadi as ca
import numpy as np
import pytest

from ocp_chained.models import get_model
from ocp_chained.models.mechanical import MSD_PRINTED, lagrange_dynamics

RNG = np.random.default_rng(12)


def _jacobian_at_zero(model):
    x = ca.SX.sym("x", 4)
    return np.array(ca.Function("A", [x], [ca.jacobian(model.f(0, x, 0), x)])(np.zeros(4)))


def test_ball_beam_from_lagrange_reproduces_51_with_coriolis_factor_2():
    # check 1: T = 1/2 (J + m x^2) a'^2 + 1/2 (7/5) m x'^2, V = -m g x sin a give (51)
    J, m, g = 0.032, 0.06, 9.8
    model = get_model("ball_beam")
    for _ in range(40):
        a, ad, x, xd, u = RNG.uniform(-1, 1, 5)
        add = (u - 2 * m * x * xd * ad + m * g * x * np.cos(a)) / (J + m * x * x)   # (51), delta = 0
        xdd = (x * ad ** 2 + g * np.sin(a)) / 1.4
        np.testing.assert_allclose(np.array(model.f(0, [a, ad, x, xd], [u])).ravel(),
                                   [ad, add, xd, xdd], rtol=1e-13, atol=1e-13)
    # the Coriolis coefficient symbolically: d^2 alpha'' / d x' d alpha' = -2 m x / (J + m x^2)
    s = ca.SX.sym("s", 4)
    coriolis = ca.jacobian(ca.jacobian(model.f(0, s, 0)[1], s[3]), s[1])
    fn = ca.Function("c", [s], [coriolis - (-2 * m * s[2] / (J + m * s[2] ** 2))])
    assert max(abs(float(fn(RNG.uniform(-1, 1, 4)))) for _ in range(10)) < 1e-14


def test_ball_beam_friction_and_class_split():
    d1, d2 = 0.3, 0.2
    model = get_model("ball_beam", delta1=d1, delta2=d2)
    P = model.plant
    assert P.g2 == pytest.approx(5 * 9.8 / 7) and P.g2 == pytest.approx(7.0)   # check 2
    J, m, g = 0.032, 0.06, 9.8
    for _ in range(10):
        x = RNG.uniform(-1, 1, 4)
        assert float(P.f1(x)) == pytest.approx((-2 * m * x[2] * x[1] * x[3] + m * g * x[2] * np.cos(x[0])
                                                 - d1 * x[1]) / (J + m * x[2] ** 2), rel=1e-12)
        assert float(P.g1(x)) == pytest.approx(1 / (J + m * x[2] ** 2), rel=1e-12)
        assert float(P.f2(x)) == pytest.approx(5 / 7 * (x[2] * x[1] ** 2 - d2 * x[3]), rel=1e-12, abs=1e-14)
        assert float(P.known(x[2], x[3])) == pytest.approx(-5 / 7 * d2 * x[3], abs=1e-14)
    assert float(P.h_inv(1.7)) == pytest.approx(np.pi / 2)   # u_e clipped to [-1, 1] (54)
    assert float(P.h_inv(0.5)) == pytest.approx(np.arcsin(0.5))


def test_lagrange_dynamics_pendulum():
    th, w, tau = ca.SX.sym("th"), ca.SX.sym("w"), ca.SX.sym("tau")
    acc = lagrange_dynamics(0.5 * 2.0 * w ** 2, -2.0 * 9.81 * ca.cos(th), th, w, tau)
    val = float(ca.Function("a", [th, w, tau], [acc])(0.3, 0.1, 0.4))
    assert val == pytest.approx((0.4 - 2.0 * 9.81 * np.sin(0.3)) / 2.0, rel=1e-14)


def test_constants_and_derived_msd_coefficients():
    # check 2
    # the printed constants as the models hold them (1/g2 of the ball and beam; 1/g2, 1/g1 of (60))
    printed = get_model("mass_spring_damper", printed=1).plant
    assert 1 / get_model("ball_beam").plant.g2 == pytest.approx(0.142857, abs=5e-7)
    assert 1 / printed.g2 == pytest.approx(3.1978e-3, abs=1e-7)
    assert 1 / float(printed.g1(np.zeros(4))) == pytest.approx(0.2710, abs=5e-5)
    A = _jacobian_at_zero(get_model("mass_spring_damper", printed=0))
    # printed digits: each within half a unit of its last digit
    for got, want, tol in zip(np.r_[A[1], A[3, :2]], [-492.60, -15.234, 246.30, 1.5455, 316.08, 1.9833],
                              [5e-3, 5e-4, 5e-3, 5e-5, 5e-3, 5e-5]):
        assert got == pytest.approx(want, abs=tol)
    m = get_model("mass_spring_damper", printed=0)
    b = float(m.f(0, np.zeros(4), 1.0)[1] - m.f(0, np.zeros(4), 0.0)[1])
    assert b == pytest.approx(3.7013, abs=5e-5)


def test_msd_open_loop_eigenvalues():
    # check 3: 245.87 -> stable; printed 10245.87 -> +36.10
    ev = np.linalg.eigvals(_jacobian_at_zero(get_model("mass_spring_damper")))
    ev = ev[np.argsort(-ev.imag)]
    assert np.all(ev.real < 0)
    np.testing.assert_allclose(sorted(ev.real), [-6.04, -6.04, -2.56, -2.56], atol=5e-3)
    np.testing.assert_allclose(sorted(np.abs(ev.imag)), [10.56, 10.56, 24.80, 24.80], atol=5e-3)
    bad = np.linalg.eigvals(_jacobian_at_zero(get_model("mass_spring_damper", a23=10245.87)))
    assert bad.real.max() == pytest.approx(36.10, abs=5e-3)
    phys = np.linalg.eigvals(_jacobian_at_zero(get_model("mass_spring_damper", printed=0)))
    np.testing.assert_allclose(sorted(phys.real), [-6.03, -6.03, -2.58, -2.58], atol=5e-3)


def test_msd_printed_split():
    P = get_model("mass_spring_damper").plant
    assert P.g2 == MSD_PRINTED["a41"] and float(P.g1(np.zeros(4))) == MSD_PRINTED["b"]
    assert float(P.f2([0.3, 0.2, 0.1, -0.4])) == pytest.approx(1.97 * 0.2 - 312.72 * 0.1 + 1.97 * 0.4)
    assert float(P.known(0.1, -0.4)) == pytest.approx(-312.72 * 0.1 + 1.97 * 0.4)


@pytest.mark.parametrize("kind,params,field", [
    ("mass_spring_damper", {"printed": 2}, "model.params.printed"),
    ("ball_beam", {"J": -1.0}, "model.params.J"),
    ("ball_beam", {"delta1": -0.1}, "model.params.delta1"),
])
def test_bad_parameters_name_the_field(kind, params, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        get_model(kind, **params)
