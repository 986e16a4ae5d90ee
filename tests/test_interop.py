"""python-control interoperability (ocp_chained.interop, FeedbackLaw.to_control).

The closed loops built in python-control must reproduce ``oc.simulate``; ``linearize`` must
match a finite-difference Jacobian; python-control's own Riccati and Lyapunov solvers are the
independent cross-checks of ``ocp_chained.riccati`` and ``ocp_chained.gramians``.
"""
import control as ct
import numpy as np
import pytest
import scipy.linalg

import ocp_chained as oc
from ocp_chained.gramians import gramian
from ocp_chained.ltv import LTVSystem
from ocp_chained.interop import closed_loop, linearize, to_control
from ocp_chained.laws import make_law
from ocp_chained.riccati import solve_are, solve_dre

TIGHT = dict(solve_ivp_method="DOP853", solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13))


def _response(problem, law, physical=False, n=201):
    t = np.linspace(problem.t0, problem.tf, n)
    ref = oc.simulate(problem, law, t=t, coordinates="physical" if physical else "model")
    sys, X0 = closed_loop(problem, law, physical=physical)
    y = ct.input_output_response(sys, t, 0, X0, **TIGHT).outputs.T
    return ref, y


@pytest.mark.parametrize("name, law, physical", [("car_tracking", "sfso", False),
                                                 ("ppr_tracking", "backstepping", False),
                                                 ("ppr_tracking", "backstepping", True)])
def test_closed_loop_matches_simulate(name, law, physical):
    p = oc.load_problem(name)
    ref, y = _response(p, make_law(law, p), physical)
    assert ref.status == "ok"
    assert np.abs(y[:, :p.nx] - ref.x).max() < 1e-6
    assert np.abs(y[:, p.nx:] - ref.u).max() < 1e-6


def test_closed_loop_by_hand_with_observer():
    """Output feedback: the controller carries the observer states; an explicit interconnect of
    the two systems (signals matched by name) reproduces simulate, observer state included."""
    p = oc.load_problem("car_tracking", {"horizon.tf": 2.0})
    law = make_law("ofso", p)
    plant, ctrl = to_control(p), law.to_control(p)
    assert plant.state_labels == list(p.state_names) and plant.input_labels == ["v1", "v2"]
    assert ctrl.input_labels == list(p.state_names) and ctrl.output_labels == ["v1", "v2"]
    assert ctrl.nstates == law.nxhat == 3
    sys = ct.interconnect([plant, ctrl], inplist=[], outlist=list(p.state_names))
    t = np.linspace(p.t0, p.tf, 41)
    ref = oc.simulate(p, law, t=t)
    r = ct.input_output_response(sys, t, 0, np.r_[p.x0, law.observer.x0], solve_ivp_method="Radau",
                                 solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13))
    assert np.abs(r.outputs.T - ref.x).max() < 1e-6
    assert np.abs(r.states[p.nx:].T - ref.xhat).max() < 1e-6


def test_law_without_problem_takes_the_reference_as_input():
    p = oc.load_problem("car_tracking")
    law = make_law("sfno", p)
    ctrl = law.to_control()
    assert ctrl.input_labels == [f"x[{i}]" for i in range(4)] + [f"xd[{i}]" for i in range(4)]
    t, x = 1.7, np.array([0.3, -0.2, 0.1, 0.05])
    xd = p.reference_state(t)[0]
    u = ctrl.output(t, [], np.r_[x, xd])
    assert np.allclose(u, law(t, x, xd=xd), rtol=0, atol=1e-15)
    assert np.allclose(law.to_control(p).output(t, [], x), u, rtol=0, atol=1e-15)


def test_parameters_reach_the_plant():
    """``params`` given to python-control rebuild the plant with them (once per set)."""
    p = oc.load_problem("ppr_tracking")
    plant = to_control(p, physical=True)
    assert plant.params == p.physical.params
    other = oc.load_problem("ppr_tracking", {"physical.params.m3": 2.5})
    q, v = np.array([0.1, 0.2, 0.3, 0.4, -0.1, 0.2]), np.array([0.3, -0.4])
    changed = plant.dynamics(1.0, q, v, {"m3": 2.5})
    expect = to_control(other, physical=True).dynamics(1.0, q, v)
    assert np.allclose(changed, expect, rtol=0, atol=1e-14)
    assert not np.allclose(changed, plant.dynamics(1.0, q, v), rtol=0, atol=1e-6)


def test_bad_input():
    p = oc.load_problem("bryson_denham")
    with pytest.raises(ValueError, match="physical"):
        to_control(p, physical=True)
    with pytest.raises(ValueError, match="along"):
        linearize(p, 0.5, along="somewhere")
    car = oc.load_problem("car_tracking")
    with pytest.raises(ValueError, match="built for"):
        make_law("sfso", car).to_control(oc.load_problem("ppr_tracking"))
    uni = oc.load_problem("unicycle_switching")
    with pytest.raises(ValueError, match="hybrid law"):
        make_law("scaling_switching", uni).to_control(uni)


def _fd_jacobians(problem, t, x, u, h=1e-6):
    xd = problem.reference_state(t)[0] if problem.nxd else np.zeros(0)
    f = lambda x, u: np.array(problem.dynamics(t, x, u, xd)).ravel()  # noqa: E731
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(x.size)])
    B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(u.size)])
    return A, B


def test_linearize_along_reference_matches_finite_differences():
    p = oc.load_problem("car_tracking")
    sys = linearize(p, 2.3)
    A, B = _fd_jacobians(p, 2.3, np.zeros(4), np.zeros(2))
    assert np.abs(sys.A - A).max() < 1e-7 and np.abs(sys.B - B).max() < 1e-7
    assert np.array_equal(sys.C, np.eye(4)) and not sys.D.any()
    assert sys.state_labels == list(p.state_names)
    # the nominal (eq. 11) structure: x2e' = u1d(t) x3e + ..., with u1d = 0.3183 + sin(0.1 t)
    assert sys.A[1, 2] == pytest.approx(0.3183 + np.sin(0.23), abs=1e-12)
    many = linearize(p, [0.0, 1.0, 2.3])
    assert len(many) == 3 and np.array_equal(many[2].A, sys.A)


def test_linearize_along_optimum_matches_finite_differences():
    p = oc.load_problem("ppr_tracking", {"horizon.tf": 3.0, "mesh.N": 30, "boundary.model_x0": [0.2, 0, 0.1, 0, 0, 0]})
    opt = oc.solve_optimal(p)
    assert opt.converged
    k = len(opt.t) // 3
    tk = float(opt.t[k])
    sys = linearize(p, tk, along="optimum", solution=opt)
    A, B = _fd_jacobians(p, tk, opt.x[k], opt.u[k])
    assert np.abs(sys.A - A).max() < 1e-7 and np.abs(sys.B - B).max() < 1e-7
    # off the reference: the x2 u1 coupling of the chained form sees the optimal x2 and u1
    assert np.abs(sys.A - linearize(p, tk).A).max() > 1e-3


def _msd():
    """The [MPE 2014] mass-spring-damper (linear, damped): an LTI regulation problem."""
    return oc.load_problem({"model": {"kind": "mass_spring_damper"}, "horizon": {"tf": 40},
                            "boundary": {"x0": [0.1, 0, 0, 0]}, "cost": {"Q": [1, 2, 3, 4], "R": [0.5]}})


def test_riccati_against_python_control():
    p = _msd()
    s = linearize(p, 0.0)
    P_ct, _, K_ct = ct.care(s.A, s.B, p.Q, p.R, method="slycot")  # SLICOT SB02MD: independent of scipy
    K_lqr, P_lqr, _ = ct.lqr(s, p.Q, p.R, method="slycot")
    P = solve_are(s.A, s.B, p.Q, p.R)
    scale = np.abs(P).max()
    assert np.abs(P - P_ct).max() < 1e-10 * scale and np.abs(P - P_lqr).max() < 1e-10 * scale
    assert np.abs(np.linalg.solve(p.R, s.B.T @ P) - K_lqr).max() < 1e-9 * np.abs(K_lqr).max()
    # the differential Riccati equation, integrated backward over a long horizon, reaches it
    dre = solve_dre(s.A, s.B, p.Q, p.R, (0.0, 20.0))
    assert np.abs(np.asarray(dre.P(0.0)) - P_ct).max() < 1e-8 * scale


def test_gramian_against_python_control():
    p = _msd()
    s = linearize(p, 0.0)
    W_inf = ct.lyap(s.A, s.B @ s.B.T)  # A W + W A' + B B' = 0: the infinite-horizon Gramian
    # control.gram (SLICOT) solves the same equation independently of scipy's lyap
    assert np.allclose(ct.gram(s, "c"), W_inf, rtol=1e-10, atol=0)
    # W_c ([NearOpt] eq. 12) over [0, d] is int_0^d Phi(0, s) B B' Phi(0, s)' ds; for (-A, B) that is
    # int_0^d e^{As} B B' e^{A's} ds = W_inf - e^{Ad} W_inf e^{A'd}
    for d in (1.5, 15.0):
        W = gramian(LTVSystem(-s.A, s.B, span=(0.0, d)), 0.0, d, rtol=1e-10)[0]
        E = scipy.linalg.expm(s.A * d)
        assert np.abs(W - (W_inf - E @ W_inf @ E.T)).max() < 1e-11 * np.abs(W_inf).max()
