"""Sliding-mode laws with super-twisting observers ([MPE 2014]): closed-loop algebra, observer
fixed points, the ill-posedness test and the regressions of the ball and beam and the MSD."""
import casadi as ca
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.compare_sampled import sampled_metrics
from ocp_chained.laws import make_law
from ocp_chained.laws.sliding import observer_errors
from ocp_chained.sampled import simulate_sampled

RNG = np.random.default_rng(5)


def _run(problem_name, law="st_observer", overrides=None, **law_params):
    p = oc.load_problem(problem_name, overrides or {})
    tr = simulate_sampled(p, make_law(law, p, **law_params))
    return p, tr, sampled_metrics(p, tr)


# -- closed-loop algebra (check 4) -------------------------------------------------------
def _exact_xhat(problem, law, t, x):
    """Observer state with exact estimates: e1^ = e1, z1 = e2^ = e2, z2 = z2* (what it converges to)."""
    plant = problem.model.plant
    y = problem.output_reference.sx(t)
    q = x + ca.vertcat(0, 0, y[0], y[1])
    z2 = plant.f2(q) - (plant.known(q[2], q[3]) if law.params["reading"] == "R2" else 0)
    return ca.vertcat(x[2], x[3], x[3], z2, 0, 0, 0, 0), q, y


@pytest.mark.parametrize("name", ["ballbeam_regulation", "msd_regulation"])
def test_outer_loop_algebra_with_exact_estimates(name):
    p = oc.load_problem(name)
    law = make_law("st_observer", p)
    (k1, k2), plant = law.params["k"], p.model.plant
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 4)
    xh, q, y = _exact_xhat(p, law, t, x)
    x_re = observer_errors(law)(t, x, xh)[3]
    e2dot = p.dynamics(t, x, 0, ca.SX(0, 1))[3]
    # (13): e2' = -k1 e1 - k2 e2 + g2 (h(x1) - h(x_re))
    gap = ca.Function("gap", [t, x], [e2dot - (-k1 * x[2] - k2 * x[3] + plant.g2 * (plant.h(x[0]) - plant.h(x_re)))])
    for _ in range(20):
        pt = RNG.uniform(-1, 1, 4) * [0.3, 0.5, 0.005, 0.02]
        assert abs(float(gap(RNG.uniform(0, 41), pt))) < 1e-10


def test_msd_r2_error_dynamics_63():
    # (63) with c1 = c2 = 10: e1'' + 11.97 e1' + 322.72 e1 = 312.72 eps1 (any t, x2)
    p = oc.load_problem("msd_regulation")
    law = make_law("st_observer_r2", p)
    assert law.params["k"] == [10.0, 10.0]
    t, x, eps1 = ca.SX.sym("t"), ca.SX.sym("x", 4), ca.SX.sym("eps1")
    xh, _, _ = _exact_xhat(p, law, t, x)
    x_re = observer_errors(law)(t, x, xh)[3]
    xx = ca.vertcat(x_re + eps1, x[1], x[2], x[3])
    e2dot = p.dynamics(t, xx, 0, ca.SX(0, 1))[3]
    coef = ca.Function("c", [t, x, eps1], [ca.jacobian(e2dot, ca.vertcat(x[2], x[3], eps1)), e2dot])
    for _ in range(5):
        J, val = coef(RNG.uniform(0, 41), RNG.uniform(-1, 1, 4), RNG.uniform(-1, 1))
        np.testing.assert_allclose(np.array(J).ravel(), [-322.72, -11.97, 312.72], rtol=1e-12)


@pytest.mark.parametrize("name", ["ballbeam_regulation", "msd_regulation"])
def test_inner_loop_algebra_and_lyapunov(name):
    # (16) with exact w2 = f1 - x_re'' and eps2^ = eps2: eps1'' = -a1 eps1 - a2 eps2 - a3 sign eps1
    p = oc.load_problem(name)
    law = make_law("st_observer", p)
    a1, a2, a3 = law.params["alpha"]
    plant = p.model.plant
    errs = observer_errors(law)
    for _ in range(20):
        t = RNG.uniform(0, 41)
        x = RNG.uniform(-1, 1, 4) * [0.3, 0.5, 0.005, 0.02]
        q = x + np.r_[0, 0, np.array(p.output_reference.y(t)).ravel()[:2]]
        xre_dd, eps2 = RNG.uniform(-2, 2, 2)
        xh = np.r_[x[2], x[3], x[3], 0.0, 0.0, 0.0, eps2, float(plant.f1(q)) - xre_dd]
        xh[3] = float(plant.f2(q))
        u = float(law.fn(t, x, xh, np.zeros(0)))
        eps1 = x[0] - float(errs(t, x, xh)[3])
        eps1_dd = float(plant.f1(q)) + float(plant.g1(q)) * u - xre_dd
        assert eps1_dd == pytest.approx(-a1 * eps1 - a2 * eps2 - a3 * np.sign(eps1), rel=1e-9, abs=1e-9)
    # V = 1/2 eps1'^2 + 1/2 a1 eps1^2 + a3 |eps1| decreases as -a2 eps1'^2
    e, d = ca.SX.sym("e"), ca.SX.sym("d")
    V = 0.5 * d ** 2 + 0.5 * a1 * e ** 2 + a3 * ca.fabs(e)
    Vdot = ca.jacobian(V, e) * d + ca.jacobian(V, d) * (-a1 * e - a2 * d - a3 * ca.sign(e))
    fn = ca.Function("v", [e, d], [Vdot + a2 * d ** 2])
    assert max(abs(float(fn(*RNG.uniform(-1, 1, 2)))) for _ in range(20)) < 1e-13


def test_characteristic_roots_table():
    roots = {(10, 30): (-5, 2.236), (10, 40): (-5, 3.873), (1, 10): (-0.5, 3.12), (11.97, 322.72): (-5.99, 16.94),
             (5, 20): (-2.5, 3.71)}
    for (b, c), (re, im) in roots.items():
        r = np.roots([1, b, c])
        assert r.real.max() == pytest.approx(re, abs=5e-3) and abs(r.imag).max() == pytest.approx(im, abs=5e-3)
    np.testing.assert_allclose(sorted(np.roots([1, 20, 20]).real), [-18.94, -1.06], atol=5e-3)


# -- observer fixed points (check 6) ----------------------------------------------------
def test_observer_fixed_points_and_offset_identity():
    p = oc.load_problem("msd_regulation", {"horizon.tf": 13.0})
    plant = p.model.plant
    for reading in ("R1", "R2"):
        law = make_law("st_observer", p, reading=reading)
        tr = simulate_sampled(p, law)   # window means over the 1 ms output samples
        for a, b in ((1.0, 3.0), (9.0, 11.0), (11.0, 13.0)):
            sel = (tr.t >= a) & (tr.t <= b)
            q, xh, x = tr.q[sel], tr.xhat[sel], tr.x[sel]
            f2 = np.array(plant.f2.map(q.shape[0])(q.T)).ravel()
            assert abs(np.mean(xh[:, 1] - x[:, 3])) < 1e-5            # z1 ~ e2 (window mean)
            assert np.sqrt(np.mean((xh[:, 2] - x[:, 3]) ** 2)) < 1e-3   # e2^ ~ e2
            target = f2 if reading == "R1" else 1.97 * q[:, 1]        # z2 -> f2 (R1), 1.97 x2 (R2)
            assert abs(np.mean(xh[:, 3] - target)) < 0.05 * np.sqrt(np.mean(target ** 2))
            if reading == "R1" and a == 9.0:
                k1, k2 = law.params["k"]
                lhs = np.mean(x[:, 2])
                rhs = (np.mean(f2 - xh[:, 3]) - k2 * np.mean(xh[:, 2])) / k1   # steady-state offset law
                assert lhs == pytest.approx(rhs, rel=0.01)
                assert lhs == pytest.approx(1.078e-4, rel=0.02)


# -- ill-posedness (check 7) ------------------------------------------------------------
def _ill_posed_problem():
    return oc.load_problem({
        "model": {"kind": "ball_beam"}, "horizon": {"tf": 11.0}, "boundary": {"x0": [0, 0, 0, 0]},
        "cost": {"Q": [0, 0, 1, 0], "R": [1]},
        "output_reference": {"state": "x3", "rate": "x4", "type": "levels", "levels": [0, 0.1, 0.2],
                             "times": [1, 6], "transition": 1},
        "simulation": {"integrator": "fixed", "h": 1e-4}})


def test_exact_derivative_test_diverges_with_x3_x2_squared():
    p = _ill_posed_problem()
    full = simulate_sampled(p, make_law("st_state_feedback", p, compensation="full", derivatives="filter"))
    assert full.status == "diverged" and 1.0 < full.diverged_at < 2.0
    assert np.all(np.isfinite(full.x)) and full.t[-1] <= full.diverged_at
    ok = simulate_sampled(p, make_law("st_state_feedback", p, compensation="no_x2", derivatives="filter"))
    assert ok.status == "ok"
    i = np.searchsorted(ok.t, 5.9)
    assert abs(ok.x[i, 2]) < 1e-8                      # before the next reference change
    assert np.abs(ok.q[:, 0]).max() < 0.17
    exact = simulate_sampled(p, make_law("st_state_feedback", p))  # exact derivatives, affine loop solved
    assert exact.status == "ok" and abs(exact.x[i, 2]) < 1e-7 and exact.peak_u[0] < 0.62


def test_exact_derivatives_refused_with_full_compensation():
    p = _ill_posed_problem()
    with pytest.raises(ValueError, match="derivatives"):
        make_law("st_state_feedback", p, compensation="full")


# -- regressions (checks 8 and 9, tables of the ball and beam and MSD studies) -----------
def test_msd_regression_check_8():
    _, _, m = _run("msd_regulation")
    settle = [s["settling"] for s in m["segments"]]
    resid = [s["residual"] for s in m["segments"]]
    assert all(s is not None and s < 3.5 for s in settle) and max(resid) < 5e-4 and max(m["peak_u"]) <= 3.0
    # the table row: settling within 10 %, residuals within a factor 2
    np.testing.assert_allclose(settle, [1.35, 1.61, 1.72, 1.68], rtol=0.10)
    for got, want in zip(resid, [1.1e-4, 6.5e-5, 1.0e-4, 1.8e-4]):
        assert want / 2 <= got <= 2 * want
    assert max(m["peak_u"]) <= 1.4
    _, _, coarse = _run("msd_regulation", overrides={"simulation.h": 1e-3})
    coarse_resid = [s["residual"] for s in coarse["segments"]]
    assert min(coarse_resid) > 5 * max(resid) and all(s["settling"] is None for s in coarse["segments"])
    for got in coarse_resid:                         # the h = 1 ms row: 1.0-1.6e-3, never within 2 %
        assert 0.5e-3 <= got <= 3.2e-3


def test_ballbeam_regression_check_9():
    _, tr, m = _run("ballbeam_regulation")
    resid = [s["residual"] for s in m["segments"]]
    assert max(resid) < 2e-4 and m["peak_x1"] < 0.05
    for got, want in zip(resid, [1.5e-5, 2.6e-5, 5.1e-5, 6.6e-5]):
        assert want / 2 <= got <= 2 * want
    steps = [0.1, 0.2, 0.15, 0.05]                   # error never exceeds 2 % of the step
    assert all(s["max_error"] < 0.02 * d for s, d in zip(m["segments"], steps))
    assert max(m["peak_u"]) <= 0.18 * 1.1 and m["peak_x1"] <= 0.011 * 1.1
    _, _, trk = _run("ballbeam_tracking")
    assert trk["tracking_window"] == [21.0, 41.0] and trk["tracking_max"] < 5e-4
    assert 1.5e-4 / 2 <= trk["tracking_max"] <= 2 * 1.5e-4 and 9.8e-5 / 2 <= trk["tracking_rms"] <= 2 * 9.8e-5


@pytest.mark.parametrize("overrides,gains,t_max", [({"output_reference.transition": 1.0}, "A", 12.0),
                                                   ({"output_reference.transition": 1.0}, "B", 21.0),
                                                   ({"simulation.h": 1e-3}, "A", 8.0)])
def test_documented_divergences_are_reported_with_their_time(overrides, gains, t_max):
    p, tr, m = _run("ballbeam_regulation", overrides=overrides, gains=gains)
    assert m["status"] == "diverged" and 1.0 < m["diverged_at"] < t_max
    assert np.all(np.isfinite(tr.x)) and np.all(np.isfinite(tr.u)) and tr.t[-1] <= m["diverged_at"]
    assert m["cost"] is None   # no cost over the horizon, never inf or NaN in the results
    if m["diverged_at"] < p.simulation["optimum_until"]:
        assert m["segment_cost"] is None and m["gap"] is None
    else:  # diverged after the optimum's segment: its cost there is still defined
        assert np.isfinite(m["segment_cost"]) and m["gap"] is None


def test_variant_without_z2_survives_fast_transitions():
    _, _, m = _run("ballbeam_regulation", "st_observer_no_z2", {"output_reference.transition": 1.0}, gains="B")
    assert m["status"] == "ok"
    # the first three segments settle as in the table (0.8-2.3 s); in the last one (step 0.05 m,
    # band 1 mm) the chattering residual, 1.5 mm here, leaves the band again
    settle = [s["settling"] for s in m["segments"]]
    assert all(0.8 * 0.9 <= s <= 2.3 * 1.1 for s in settle[:3])
    resid = [s["residual"] for s in m["segments"]]
    assert 3.3e-5 / 2 <= min(resid) and max(resid) <= 2 * 7.9e-4
    assert max(m["peak_u"]) <= 1.4 * 1.1 and m["peak_x1"] <= 0.33 * 1.1


def test_rough_reference_rejected_by_laws_that_need_its_second_derivative():
    p = oc.load_problem("msd_regulation", {"output_reference.transition": 0})
    for law in ("st_observer", "st_state_feedback"):
        with pytest.raises(ValueError, match=r"output_reference\.transition"):
            make_law(law, p)
    p = oc.load_problem("msd_tracking", {"output_reference.fade": 0})
    with pytest.raises(ValueError, match=r"output_reference\.fade"):
        make_law("st_observer", p)
