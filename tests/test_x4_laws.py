"""Kinematic and dynamic laws of the X4-flyer and lateral X4-AUV ([Watanabe 2009]) against the
paper's reconstructed numbers, the located events of the simulator (switch, singular
surface), and the true optimum of the four built-in problems."""
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

import ocp_chained as oc
from helpers import dm, record
from ocp_chained.analysis import settling_times
from ocp_chained.laws import HybridLaw, make_law
from ocp_chained.laws.x4 import chained_trajectory, manifolds, quasi_continuous_rates, sigma_gain
from ocp_chained.models import get_model
from ocp_chained.simulate import Simulator

RNG = np.random.default_rng(2009)
POLES = [-1.0, -2.0, -3.0, -4.0, -5.0]
F2_PRINTED = np.array([[4, -6, 0, 0, 0], [0, 0, 8, -20, 0], [0, 0, 0, 0, 5]])
F1_PRINTED = np.array([[6, 0, 4, 0, 0], [0, -20, 0, 8, 0], [0, 0, 0, 0, 5]])


def run(problem, name, n_points=2001, overrides=None, **params):
    p = oc.load_problem(problem, overrides)
    law = make_law(name, p, **params)
    return p, law, Simulator(p, law).run(n_points=n_points)


def settling(t, e, band=0.02):
    return settling_times(t, e, band)


# ---------------------------------------------------------------------------------------
# Check 3: the sigma-process linearisations, derived from the models (not typed)
# ---------------------------------------------------------------------------------------
def test_approach_1_linearisation_and_gain():
    """A1 = dY2'/dY2 at 0 with v1 = -k Y1 from the flyer kinematics: entries (1,1) = (1,3) = k,
    (2,2) = k, (2,4) = -k, zero elsewhere; B = g22 = [0; I3]; eig(A1 - g22 F1) = {-1..-5}."""
    k = 1.0
    model = get_model("x4_flyer")
    Y2, z, rates = ca.SX.sym("Y2", 5), ca.SX.sym("z"), ca.SX.sym("v", 3)
    q = ca.vertcat(Y2[1] * z, Y2[0] * z, z, Y2[2], Y2[3], Y2[4])  # Y2 = (y/z, x/z, phi, theta, psi)
    w_b = -k * z / (ca.cos(q[3]) * ca.cos(q[4]))
    qdot = model.f(0, q, ca.vertcat(w_b, rates))
    Y2dot = ca.vertcat((qdot[1] * z - q[1] * qdot[2]) / z**2, (qdot[0] * z - q[0] * qdot[2]) / z**2, qdot[3:])
    fn = ca.Function("lin", [Y2, z, rates], [ca.jacobian(Y2dot, Y2), ca.jacobian(Y2dot, rates)])
    field = ca.Function("f", [Y2, z, rates], [Y2dot])
    for _ in range(10):  # the closed loop lives on Y2 alone: z cancels
        Yv, vv = RNG.normal(scale=0.5, size=5), RNG.normal(size=3)
        assert np.abs(dm(field(Yv, -2.0, vv)) - dm(field(Yv, 0.3, vv))).max() < 1e-12
    A1, B = (np.array(m) for m in fn(np.zeros(5), 1.0, np.zeros(3)))
    expected = np.zeros((5, 5))
    expected[0, 0], expected[0, 2], expected[1, 1], expected[1, 3] = k, k, k, -k
    assert np.abs(A1 - expected).max() < 1e-14
    assert np.array_equal(B, np.vstack([np.zeros((2, 3)), np.eye(3)]))
    F1 = sigma_gain(1, k, POLES)
    assert np.array_equal(F1, F1_PRINTED)
    assert np.sort(np.linalg.eigvals(A1 - B @ F1).real) == pytest.approx(POLES[::-1], abs=1e-12)


def test_approach_2_is_exactly_linear_with_the_printed_gain():
    """Y2 = (z2, z3/z1, z4, z5/z1, z6) under v1 = -k z1 obeys Y2' = A2 Y2 + B2 v exactly (the
    Jacobians are the same at random points): A2 entries (2,1) = -k, (2,2) = k, (4,3) = -k,
    (4,4) = k; B2 = [e1, e3, e5]; F2 = the decoupled gain; eig = {-1..-5}."""
    chained = get_model("chained", chains=[2, 2, 1])
    for k in (1.0, 0.7):
        Y, z1, v = ca.SX.sym("Y", 5), ca.SX.sym("z1"), ca.SX.sym("v", 3)
        zs = ca.vertcat(z1, Y[0], Y[1] * z1, Y[2], Y[3] * z1, Y[4])        # paper order
        xc = zs[[0, 2, 1, 4, 3, 5]]                                         # model order
        xdot = chained.f(0, xc, ca.vertcat(-k * z1, v))
        zdot = xdot[[0, 2, 1, 4, 3, 5]]
        Ydot = ca.vertcat(zdot[1], (zdot[2] * z1 - zs[2] * zdot[0]) / z1**2, zdot[3],
                          (zdot[4] * z1 - zs[4] * zdot[0]) / z1**2, zdot[5])
        fn = ca.Function("J", [Y, z1, v], [ca.jacobian(Ydot, Y), ca.jacobian(Ydot, v), Ydot])
        A2, B2, _ = (np.array(m) for m in fn(np.zeros(5), 1.0, np.zeros(3)))
        for _ in range(10):
            Yv, z1v, vv = RNG.normal(size=5), RNG.uniform(0.2, 3) * RNG.choice([-1, 1]), RNG.normal(size=3)
            Av, Bv, Yd = (np.array(m) for m in fn(Yv, z1v, vv))
            assert np.abs(Av - A2).max() < 1e-12 and np.abs(Bv - B2).max() < 1e-12
            assert np.abs(Yd.ravel() - (A2 @ Yv + B2 @ vv)).max() < 1e-12
        expected = np.zeros((5, 5))
        expected[1, 0], expected[1, 1], expected[3, 2], expected[3, 3] = -k, k, -k, k
        assert np.abs(A2 - expected).max() < 1e-14
        assert np.array_equal(B2, np.eye(5)[:, [0, 2, 4]])
        F2 = sigma_gain(2, k, POLES)
        assert np.sort(np.linalg.eigvals(A2 - B2 @ F2).real) == pytest.approx(POLES[::-1], abs=1e-10)
    assert np.array_equal(sigma_gain(2, 1.0, POLES), F2_PRINTED)


# ---------------------------------------------------------------------------------------
# Check 4 and Sec. 2.2.3: approach 2 on the flyer
# ---------------------------------------------------------------------------------------
def test_approach_2_closed_loop_is_the_linear_flow(record_property):
    """Check 4: z1(t) = -2 e^-t and Y2(t) = expm((A2 - B2 F2) t) Y2(0) to 1e-8 on [0, 6];
    q(6) = [0, 2e-5, -4.96e-3, 1.00e-2, 0, 0] (|q(6)|_inf <= 1.1e-2, largest phi); peak
    |theta'| = 16.5 rad/s at t = 0."""
    p, law, tr = run("x4_flyer_sigma", "sigma_chained", n_points=601)
    assert tr.status == "ok" and law.singular is not None
    z, _, _ = chained_trajectory("x4_flyer", tr.x, np.zeros(6))
    assert np.abs(z[:, 0] + 2 * np.exp(-tr.t)).max() < 1e-8
    Y = np.column_stack([z[:, 1], z[:, 2] / z[:, 0], z[:, 3], z[:, 4] / z[:, 0], z[:, 5]])
    A2 = np.zeros((5, 5))
    A2[1, 0], A2[1, 1], A2[3, 2], A2[3, 3] = -1, 1, -1, 1
    Acl = A2 - np.eye(5)[:, [0, 2, 4]] @ F2_PRINTED
    lin = np.array([expm(Acl * t) @ Y[0] for t in tr.t])
    err = np.abs(Y - lin).max()
    record(record_property, "approach2_linearity_error", float(err))
    assert err < 1e-8
    q6 = tr.x[-1]
    assert np.abs(q6).max() <= 1.1e-2 and np.argmax(np.abs(q6)) == 3
    # to the printed digits: y 2e-5, z -4.96e-3, phi 1.00e-2
    assert np.abs(q6 - [0, 2e-5, -4.96e-3, 1.00e-2, 0, 0]).max() <= 5e-5
    assert q6[1] == pytest.approx(2e-5, abs=5e-6) and q6[2] == pytest.approx(-4.96e-3, abs=5e-6)
    # the peak |theta'| = 16.56 rad/s comes at t = 0.008 s (16.28 at t = 0)
    assert np.abs(tr.u[:, 2]).max() == pytest.approx(16.5, abs=0.1) and tr.t[np.argmax(np.abs(tr.u[:, 2]))] < 0.02


def test_approach_2_settling_times_from_a_10_s_run():
    """Sec. 2.2.3 reproduction: 2 % settling of (x, y, z, phi, theta, psi) = (1.34, 2.42, 3.91,
    6.46, 2.60, 0.78) s (within 5 %)."""
    _, _, tr = run("x4_flyer_sigma", "sigma_chained", n_points=10001, overrides={"horizon.tf": 10})
    assert settling(tr.t, tr.x) == pytest.approx([1.34, 2.42, 3.91, 6.46, 2.60, 0.78], rel=0.05)


def test_approach_1_converges_with_large_w_b():
    """Approach 1 with F1 from the same q0: |z(6)| = 4.96e-3, |phi(6)| = 2.8e-3, peak |w_b| = 12.6 m/s."""
    _, law, tr = run("x4_flyer_sigma", "sigma_direct", n_points=601)
    assert tr.status == "ok" and np.array_equal(np.array(law.params["F1"]), F1_PRINTED)
    assert abs(tr.x[-1, 2]) == pytest.approx(4.96e-3, rel=0.01)
    assert abs(tr.x[-1, 3]) == pytest.approx(2.8e-3, rel=0.05)
    assert np.abs(tr.u[:, 0]).max() == pytest.approx(12.6, rel=0.01)


# ---------------------------------------------------------------------------------------
# Check 5: manifold identities (at random points of the chained form, exact up to round-off)
# ---------------------------------------------------------------------------------------
def test_manifold_identities():
    chained = get_model("chained", chains=[2, 2, 1])
    zs, u = ca.SX.sym("z", 6), ca.SX.sym("u", 4)
    zdot = chained.f(0, zs[[0, 2, 1, 4, 3, 5]], u)[[0, 2, 1, 4, 3, 5]]
    s, w = manifolds(zs)
    sdot = ca.jacobian(s, zs) @ zdot
    wdot = ca.jacobian(w, zs) @ zdot
    k, gamma = 0.6, 2.0
    z1, z2, z4, z6 = zs[0], zs[1], zs[3], zs[5]
    exp_law = ca.vertcat(-k * z1, -k * z2, -k * z4, -k * z6)                     # (27)-(28)
    attract = ca.vertcat(-gamma * (s[0] * z2 + s[1] * z4), gamma * s[0] * z1, gamma * s[1] * z1, -k * z6)  # (35)
    W = ca.vertcat(ca.horzcat(z1**2 + z2**2, z2 * z4), ca.horzcat(z2 * z4, z1**2 + z4**2))
    law38 = quasi_continuous_rates(zs, 0.0, gamma, normalised=False)           # (38) alone (k = 0)
    law42 = quasi_continuous_rates(zs, k, gamma)                                # (42)
    checks = ca.Function("checks", [zs, u], [
        sdot - 0.5 * ca.vertcat(z2 * u[0] - z1 * u[1], z4 * u[0] - z1 * u[2]),
        ca.substitute(sdot, u, exp_law),
        ca.substitute(ca.dot(s, sdot), u, attract) + gamma / 2 * ca.bilin(W, s, s),
        ca.substitute(sdot, u, law38) + gamma / 2 * w * s, ca.substitute(wdot, u, law38),
        ca.substitute(sdot, u, law42) + gamma * s, ca.substitute(wdot, u, law42) + 2 * k * w])
    for _ in range(100):
        zv, uv = RNG.normal(size=6), RNG.normal(size=4)
        for value in checks(zv, uv):
            assert np.abs(dm(value)).max() < 1e-12


# ---------------------------------------------------------------------------------------
# Checks 6 and 7: the AUV kinematic example (Sec. 3.2)
# ---------------------------------------------------------------------------------------
def test_quasi_continuous_law_exponential_invariants(record_property):
    """Check 6: w / (w0 e^{-1.2 t}) and s_i / (s_i(0) e^{-2 t}) within 1e-5 of 1 on [0, 12];
    z1 > 0 (min 1.9e-4); max |q(12)| < 5e-3 (3.1e-3); z0, s0, w0 as in the reconstruction; the
    2 % settling times (3.5, 2.6, 2.8, 6.5, 10.8, 10.3) s within 5 %."""
    p = oc.load_problem("x4_auv_manifold")
    law = make_law("quasi_continuous", p)
    tr = Simulator(p, law, rtol=1e-12, atol=1e-16).run()  # s(12) ~ 1e-10: tight tolerances
    assert tr.status == "ok"
    z, s, w = chained_trajectory("x4_auv", tr.x, np.zeros(6))
    assert z[0] == pytest.approx([3, 0.32492, 3, -0.34164, 3, 0.31416], abs=1e-5)
    assert s[0] == pytest.approx([2.51262, 3.51246], abs=1e-5) and w[0] == pytest.approx(9.10557, abs=1e-5)
    ratio_w = np.abs(w / (w[0] * np.exp(-1.2 * tr.t)) - 1).max()
    ratio_s = np.abs(s / (s[0] * np.exp(-2.0 * tr.t)[:, None]) - 1).max()
    record(record_property, "quasi_continuous_ratio_error", float(max(ratio_w, ratio_s)))
    assert ratio_w < 1e-5 and ratio_s < 1e-5
    assert z[:, 0].min() > 0 and z[:, 0].min() == pytest.approx(1.9e-4, rel=0.05)
    assert np.abs(tr.x[-1]).max() < 5e-3 and np.abs(tr.x[-1]).max() == pytest.approx(3.1e-3, rel=0.02)
    assert settling(tr.t, tr.x) == pytest.approx([3.5, 2.6, 2.8, 6.5, 10.8, 10.3], rel=0.05)


def test_unnormalised_sum_stalls_where_the_reconstruction_says():
    """Check 6 (cont.): the plain sum (27)+(28)+(38) stalls at s0 exp(-gamma w0 / (4k)) =
    [1.27, 1.78]e-3: y and z stop there."""
    _, _, tr = run("x4_auv_manifold", "quasi_continuous", n_points=601, normalised=False)
    _, s, w = chained_trajectory("x4_auv", tr.x, np.zeros(6))
    stall = s[0] * math.exp(-2.0 * w[0] / (4 * 0.6))
    assert stall == pytest.approx([1.27e-3, 1.78e-3], abs=5e-6)
    # at 12 s, s is still exp(gamma/2 int_12^inf w) = 1 + 4.7e-6 above its limit (s to ~1e-9 absolute)
    assert s[-1] == pytest.approx(stall * math.exp(w[0] * math.exp(-24 * 0.6) / (2 * 0.6)), rel=1e-6)
    assert abs(tr.x[-1, 1]) == pytest.approx(1.27e-3, rel=0.01) and abs(tr.x[-1, 2]) == pytest.approx(1.78e-3, rel=0.01)


def test_two_stage_switch_is_located_and_s_frozen_after_it():
    """Check 7: epsilon = 1e-3, the switch at T = 1.774 s (a located event: ||s(T)|| = eps to
    1e-9), and s(t) = s(T) afterwards."""
    p, law, tr = run("x4_auv_manifold", "manifold_two_stage")
    assert isinstance(law, HybridLaw) and tr.status == "ok" and tr.modes == ("attract", "exponential")
    (T,) = tr.switch_times
    assert T == pytest.approx(1.774, abs=5e-4)
    _, s, _ = chained_trajectory("x4_auv", tr.x, np.zeros(6))
    at = int(np.flatnonzero(tr.t == T)[0])
    assert np.linalg.norm(s[at]) == pytest.approx(1e-3, abs=1e-9)
    assert np.abs(s[at:] - s[at]).max() < 1e-8  # s = z3 - z1 z2 / 2: a difference of O(1) states


# ---------------------------------------------------------------------------------------
# The singular surface: stop with status "singular" and the time, never NaN
# ---------------------------------------------------------------------------------------
def test_quasi_continuous_on_the_flyer_stops_at_the_singular_surface():
    """From the flyer's q0 the quasi-continuous law drives z1 = z through 0 (gamma > 3k does not
    keep z1 from crossing there): the simulator stops at the crossing, inputs stay finite."""
    p, law, tr = run("x4_flyer_sigma", "quasi_continuous")
    assert tr.status == "singular" and tr.stop_time == pytest.approx(3.2654, abs=1e-3)
    assert tr.t[-1] == tr.stop_time and np.all(np.isfinite(tr.u)) and np.all(np.isfinite(tr.x))
    z, _, _ = chained_trajectory("x4_flyer", tr.x, np.zeros(6))
    assert abs(z[-1, 0]) < 1e-10 and np.all(z[:, 0] < 0) and math.isnan(tr.cost)


def test_bad_law_parameters_name_the_parameter():
    p = oc.load_problem("x4_flyer_sigma")
    with pytest.raises(ValueError, match=r"law sigma_chained: poles: expected real negative"):
        make_law("sigma_chained", p, poles=[-1, -2, -3, -4, 0.5])
    with pytest.raises(ValueError, match=r"law sigma_direct: poles: expected a list of 5"):
        make_law("sigma_direct", p, poles=[-1, -2])
    with pytest.raises(ValueError, match="law sigma_direct: approach 1"):
        make_law("sigma_direct", oc.load_problem("x4_auv_manifold"))
    with pytest.raises(ValueError, match="law x4_backstepping: C"):
        make_law("x4_backstepping", oc.load_problem("x4_flyer_dynamic"), C=[1, 2])
    with pytest.raises(ValueError, match="q_d: the target attitude must be 0"):
        make_law("sigma_chained", p, q_d=[0, 0, 0, 0.1, 0, 0])


def test_initial_state_on_the_singular_set_is_exit_2_naming_the_field_and_chart():
    cmd = [sys.executable, "-m", "ocp_chained.cli", "compare", "x4_flyer_sigma", "--out", "/nonexistent/x",
           "--set", f"boundary.x0=[1.5,1.5,-2,{math.pi / 2},0.3,0.3]"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    last = out.stderr.strip().splitlines()[-1]  # (after the progress lines)
    assert last.startswith("ocp-chained: error: boundary.x0: phi = 1.5708") and "Traceback" not in out.stderr
    assert "singular set of the x4_flyer chained-form chart |phi|, |theta| < pi/2" in out.stderr


# ---------------------------------------------------------------------------------------
# Checks 9 and 11, Sec. 4.2-4.3: the dynamic backstepping
# ---------------------------------------------------------------------------------------
def nu_error(p, law, tr, kinematic_problem):
    """||nu - nu_des(q)|| along a dynamic trajectory, nu_des from the kinematic law alone."""
    kp = oc.load_problem(kinematic_problem, {"boundary.x0": tr.x[0, :6].tolist()})
    own = {k: v for k, v in law.params["kinematic_params"].items() if k in ("k", "poles", "gamma", "normalised")}
    kin = make_law(law.params["kinematic"], kp, q_d=law.params["q_d"], **own)
    nu_des = np.array(kin.fn.map(tr.t.size)(tr.t.reshape(1, -1), tr.x[:, :6].T, np.zeros((0, tr.t.size)),
                                            np.zeros((0, tr.t.size)))).T
    return np.linalg.norm(tr.x[:, 6:] - nu_des, axis=1)


@pytest.mark.parametrize("problem, kinematic_problem, c, horizon", [
    ("x4_flyer_dynamic", "x4_flyer_sigma", 20.0, 0.5), ("x4_auv_dynamic", "x4_auv_manifold", 5.0, 2.0)])
def test_backstepping_error_decays_exactly(problem, kinematic_problem, c, horizon, record_property):
    """Check 9: with C = c I, ||nu_e(t)|| = e^{-c t} ||nu_e(0)|| to integration accuracy (1e-8
    relative, tight tolerances, until ||nu_e|| has dropped by e^-10); e^-2 at 0.1 s for c = 20."""
    p = oc.load_problem(problem, {"horizon.tf": horizon})
    law = make_law("x4_backstepping", p)
    tr = Simulator(p, law, rtol=1e-12, atol=1e-16).run(n_points=501)
    ne = nu_error(p, law, tr, kinematic_problem)
    rel = np.abs(ne / (ne[0] * np.exp(-c * tr.t)) - 1).max()
    record(record_property, f"{problem}_nu_e_relative_error", float(rel))
    assert tr.status == "ok" and rel < 1e-8
    if c == 20.0:
        i = int(np.flatnonzero(np.isclose(tr.t, 0.1))[0])
        assert ne[i] / ne[0] == pytest.approx(math.exp(-2), rel=1e-8)


def test_flyer_backstepping_reproduction():
    """Check 11, Sec. 4.2: max |q - q_d| = 4e-5 at 12 s (< 1e-4); final T = m g = 4.5895 N; thrust range
    [-26.9, 4.9] N; 2 % settling (1.40, 2.58, 3.96, 7.0, 2.76, 0.84) s within 5 %."""
    p, law, tr = run("x4_flyer_dynamic", "x4_backstepping")
    assert tr.status == "ok" and law.params["kinematic"] == "sigma_chained" and law.params["C"] == [20.0] * 4
    q_d = np.array([-3, 3, 3, 0, 0, 0])
    assert np.array_equal(law.params["q_d"], q_d)
    err = np.abs(tr.x[-1, :6] - q_d).max()
    assert err < 1e-4 and err == pytest.approx(4e-5, rel=0.15)
    mg = p.model.params["m"] * p.model.params["g"]
    assert tr.u[-1, 0] == pytest.approx(mg, rel=1e-4) and mg == pytest.approx(4.58951, abs=5e-6)
    assert tr.u[:, 0].min() == pytest.approx(-26.9, abs=0.05) and tr.u[:, 0].max() == pytest.approx(4.9, abs=0.05)
    assert settling(tr.t, tr.x[:, :6] - q_d) == pytest.approx([1.40, 2.58, 3.96, 7.0, 2.76, 0.84], rel=0.05)


def test_flyer_backstepping_on_approach_1_peaks_near_900_newtons():
    """Sec. 4.2 variant (the registered x4_backstepping_direct): the approach-1 kinematic law
    converges too (settling <= 4.9 s) but |T| peaks near 870 N (the reconstruction's figure, read
    off a coarse output grid; resolved, the peak is 891.8 N at t = 0.188 s)."""
    p = oc.load_problem("x4_flyer_dynamic")
    law = make_law("x4_backstepping_direct", p)
    assert law.params["kinematic"] == "sigma_direct"
    grid = np.union1d(np.linspace(0, 12, 1201), np.linspace(0.15, 0.25, 2001))
    tr = Simulator(p, law).run(t=grid)
    q_d = np.array([-3, 3, 3, 0, 0, 0])
    peak = np.abs(tr.u[:, 0]).max()
    assert tr.status == "ok" and peak == pytest.approx(891.8, abs=0.5) and peak == pytest.approx(870, rel=0.03)
    assert tr.t[np.argmax(np.abs(tr.u[:, 0]))] == pytest.approx(0.188, abs=1e-3)
    assert max(settling(tr.t, tr.x[:, :6] - q_d)) <= 4.9


def test_auv_backstepping_reproduction():
    """Check 11, Sec. 4.3: max |q - q_d| = 5.8e-3 at 12 s (< 1e-2) and 2.4e-6 at 25 s (< 1e-5);
    thrust peak 217.6 N near t = 0; settling (6.3, 3.7, 4.3, 6.7, 10.3, 9.1) s within 5 %."""
    p, law, tr = run("x4_auv_dynamic", "x4_backstepping", n_points=2501)
    q_d = np.array([5, 5, 5, 0, 0, 0])
    assert tr.status == "ok" and law.params["kinematic"] == "quasi_continuous"
    at12 = np.abs(tr.x[np.flatnonzero(np.isclose(tr.t, 12.0))[0], :6] - q_d).max()
    at25 = np.abs(tr.x[-1, :6] - q_d).max()
    assert at12 < 1e-2 and at12 == pytest.approx(5.8e-3, rel=0.02)
    assert at25 < 1e-5 and at25 == pytest.approx(2.4e-6, rel=0.05)
    assert np.abs(tr.u[:, 0]).max() == pytest.approx(217.6, abs=0.1) and tr.t[np.argmax(np.abs(tr.u[:, 0]))] < 0.1
    assert settling(tr.t, tr.x[:, :6] - q_d) == pytest.approx([6.3, 3.7, 4.3, 6.7, 10.3, 9.1], rel=0.05)


# ---------------------------------------------------------------------------------------
# The optimum of each built-in problem, and every law above it
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["x4_flyer_sigma", "x4_auv_manifold", "x4_flyer_dynamic", "x4_auv_dynamic"])
def test_optimum_is_certified_and_below_every_law(name, record_property):
    p = oc.load_problem(name)
    comp = oc.compare(p, n_points=1201)
    opt = comp.optimal
    conv = opt.convergence
    record(record_property, f"{name}_J_star", float(opt.cost))
    assert opt.status == "optimal"
    assert conv["cost_diff"][-1] / abs(opt.cost) < 1e-6         # N/2 and N agree
    assert opt.pmp["hamiltonian_relative_spread"] < 1e-6          # autonomous: H constant
    for law, res in comp.laws.items():
        m = res.metrics
        record(record_property, f"{name}_{law}_J", float(m.cost))
        if res.trajectory.status == "ok":
            assert m.cost >= opt.cost and m.gap >= 0, law
        else:  # the one singular run: stopped on the surface, reported with its time
            assert res.trajectory.status == "singular" and m.stop_time is not None
