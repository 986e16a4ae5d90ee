"""Switching input-state scaling for uncertain chained systems ([Xi 2003]): the model, the
laws, the hybrid simulation, and the checks of the reconstruction (switching_scaling.md,
"Checks an implementation must pass" 1-9 and its table of §10.4)."""
import math
import re

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import ocp_chained as oc
from ocp_chained.analysis import convergence_rate
from ocp_chained.laws import HybridLaw, applicable_laws, make_law
from ocp_chained.laws.scaling_switching import ideal_gains, switching_time
from ocp_chained.models import get_model
from ocp_chained.models.uncertain import chained_bounds, chained_instance
from ocp_chained.problem import ProblemError
from ocp_chained.simulate import Simulator
from helpers import dm, record

RNG = np.random.default_rng(20031001)


def unicycle(name, p1=1.3, p2=0.7, **over):
    return oc.load_problem(name, {"model.params": {"p1": p1, "p2": p2}, **over})


def norms(tr):
    return np.linalg.norm(tr.x, axis=1)


def at(t, tr, values):
    return float(np.interp(t, tr.t, values))


def to_sympy(expr):
    """A small CasADi SX expression as sympy (through its printed form; names x_i, u_i, t)."""
    text = str(expr)
    defs = {}
    while text.startswith("@"):
        head, _, text = text.partition(", ")
        key, _, val = head.partition("=")
        defs[key] = val
    for key in sorted(defs, key=len, reverse=True):
        text = text.replace(key, f"({defs[key]})")
    return sp.sympify(text)


def chained_states(problem, tr):
    st = chained_instance(problem.model).state
    return np.array(st.map(tr.t.size)(tr.x.T)).T


# ------------------------------------------------------------------------------ the model
def test_check1_scaled_dynamics_n5_symbolic():
    """(6) differentiated along (1) gives (7) exactly, for symbolic d_i(t), phi_i, u0(t)."""
    n = 5
    t = sp.Symbol("t")
    u0 = sp.Function("u0")(t)
    x = [sp.Function(f"x{i}")(t) for i in range(n)]
    d = [sp.Function(f"d{i}")(t) for i in range(n)]
    phi = [sp.Function(f"phi{i}")(t) for i in range(n)]
    u = sp.Function("u")(t)
    xdot = {x[i]: d[i] * x[i + 1] * u0 + phi[i] for i in range(1, n - 1)}
    xdot[x[n - 1]] = d[n - 1] * u + phi[n - 1]
    xi = [None] + [x[i] / u0 ** (n - (i + 1)) for i in range(1, n)]
    for i in range(1, n):
        lhs = sp.diff(xi[i], t).subs({sp.Derivative(k, t): v for k, v in xdot.items()})
        nxt = d[i] * xi[i + 1] if i < n - 1 else d[n - 1] * u
        rhs = nxt - (n - (i + 1)) * xi[i] * sp.diff(u0, t) / u0 + phi[i] / u0 ** (n - (i + 1))
        assert sp.simplify(lhs - rhs) == 0, i


def test_check2_unicycle_transform_symbolic():
    p1, p2, v, w, th, X, Y = sp.symbols("p1 p2 v omega theta x y", real=True)
    f = {X: p1 * v * sp.cos(th), Y: p1 * v * sp.sin(th), th: p2 * w}
    x0, x1, x2 = th, X * sp.sin(th) - Y * sp.cos(th), X * sp.cos(th) + Y * sp.sin(th)
    dot = lambda e: sum(sp.diff(e, s) * f[s] for s in (X, Y, th))  # noqa: E731
    assert sp.simplify(dot(x0) - p2 * w) == 0
    assert sp.simplify(dot(x1) - p2 * x2 * w) == 0
    assert sp.simplify(dot(x2) - (p1 * v - p2 * x1 * w)) == 0


def test_unicycle_is_an_instance_of_the_uncertain_chained_system():
    """unicycle_chained(p1, p2) = uncertain_chained(n=3, d=(p2, p2, p1), phi_2 = -p2 x1 u0):
    the two CasADi right-hand sides are the same expression (difference simplifies to 0)."""
    a, b = 1.3, 0.7
    uc = get_model("unicycle_chained", p1=a, p2=b)
    gen = get_model("uncertain_chained", n=3, d=[str(b), str(b), str(a)], phi=["0", "0", f"-{b}*x1*u0"])
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    for i in range(3):
        assert sp.simplify(to_sympy(uc.f(t, x, u)[i]) - to_sympy(gen.f(t, x, u)[i])) == 0, i
    # and the unicycle maps into it through the instance (coordinates independent of p)
    inst = chained_instance(get_model("unicycle", p1=a, p2=b))
    uni = get_model("unicycle", p1=a, p2=b)
    xp, w = ca.SX.sym("xp", 3), ca.SX.sym("w", 2)
    xc = inst.state(xp)
    lhs = ca.mtimes(ca.jacobian(xc, xp), uni.f(t, xp, inst.input_inv(xp, w)))
    res = ca.Function("r", [xp, w], [lhs - gen.f(t, xc, w)])
    for _ in range(20):
        assert np.abs(dm(res(RNG.uniform(-3, 3, 3), RNG.uniform(-3, 3, 2)))).max() < 1e-12
    assert chained_bounds(uni, {"p1": [0.5, 2.0], "p2": [0.5, 2.0]}).c1 == (0.5, 0.5, 0.5)


def test_uncertain_chained_model_values_and_structure_errors():
    m = get_model("uncertain_chained", n=4, d=["1 + 0.3*sin(t)", "2", "1", "1"],
                  phi=["0.1*cos(t)", "0.2*x1*sin(t)", "0", "0.1*x1*u0"])
    xdot = dm(m.f(0.3, [1, 2, 3, 4], [0.5, 0.7]))
    expect = [(1 + 0.3 * math.sin(0.3)) * 0.5 + 1 * 0.1 * math.cos(0.3),
              2 * 3 * 0.5 + 0.2 * 2 * math.sin(0.3), 1 * 4 * 0.5, 0.7 + 0.1 * 2 * 0.5]
    np.testing.assert_allclose(xdot, expect, rtol=1e-14)
    for phi, field in ((["0", "x2", "0", "0"], "phi[1]"), (["0", "1 + x1", "0", "0"], "phi[1]"),
                       (["x1", "0", "0", "0"], "phi[0]")):
        with pytest.raises(ValueError, match=rf"model.params.{re.escape(field)}"):
            get_model("uncertain_chained", n=4, phi=phi)
    with pytest.raises(ValueError, match="model.params.n"):
        get_model("uncertain_chained", n=2)
    with pytest.raises(ValueError, match=r"model.params.d\[0\]"):
        get_model("uncertain_chained", n=3, d=["x0", "1", "1"])


# ------------------------------------------------------------------ [uncertainty] input
@pytest.mark.parametrize("value,field", [([2.0, 0.5], "uncertainty.p1"),
                                         ([0.0, 2.0], r"uncertainty.p1\[0\]"),
                                         ([-1.0, 2.0], r"uncertainty.p1\[0\]"),
                                         ([1.0], "uncertainty.p1")])
def test_bad_uncertainty_box_names_the_field(value, field):
    with pytest.raises(ProblemError, match=field):
        oc.load_problem("unicycle_switching", {"uncertainty.p1": value})


def test_bad_uncertainty_box_cli_exit_2(tmp_path):
    from ocp_chained import cli
    code = cli.main(["compare", "unicycle_switching", "--set", "uncertainty.p2=[2, 1]",
                     "--out", str(tmp_path)])
    assert code == 2
    with pytest.raises(ProblemError, match="uncertainty.q"):
        oc.load_problem("unicycle_switching", {"uncertainty.q": [1, 2]})
    with pytest.raises(ProblemError, match=r"uncertainty.d\[2\]\[0\]"):
        oc.load_problem("chained_uncertain_n4", {"uncertainty.d": [[0.9, 1.1], [0.9, 1.1], [0, 1], [0.9, 1.1]]})


def test_true_parameter_outside_the_box_is_warned():
    from ocp_chained.compare import uncertainty_warnings
    assert uncertainty_warnings(unicycle("unicycle_switching")) == []
    msg = uncertainty_warnings(unicycle("unicycle_switching", p1=2.5))
    assert len(msg) == 1 and msg[0].startswith("the law's guarantee does not cover p* = (p1* = 2.5, p2* = 0.7)")
    assert "uncertainty.d[0]" in uncertainty_warnings(
        oc.load_problem("chained_uncertain_n4", {"uncertainty.d": [[0.96, 1.05]] + [[0.95, 1.05]] * 3}))[0]


def test_law_never_reads_the_true_parameters():
    """The law's Function is the same whatever the true p*: it is built from the box only."""
    for law in ("scaling_unicycle", "scaling_switching"):
        a = make_law(law, unicycle("unicycle_switching", 1.3, 0.7))
        b = make_law(law, unicycle("unicycle_switching", 0.6, 1.9))
        for mode in a.modes:
            assert a.modes[mode].serialize() == b.modes[mode].serialize(), (law, mode)
    n4 = oc.load_problem("chained_uncertain_n4")
    other = oc.load_problem("chained_uncertain_n4", {"model.params.d": ["1", "1.04", "0.96", "1"],
                                                     "model.params.phi": ["0", "0", "0", "0"]})
    a, b = make_law("scaling_switching", n4), make_law("scaling_switching", other)
    assert a.fn.serialize() == b.fn.serialize()


def test_registration_and_parameters():
    p = unicycle("unicycle_switching")
    assert applicable_laws(p) == ["scaling_switching", "scaling_unicycle"]
    assert applicable_laws(oc.load_problem("chained_uncertain_n4")) == ["scaling_switching"]
    law = make_law("scaling_unicycle", p, lambda3=5.0, ts_rule="printed")
    assert isinstance(law, HybridLaw) and law.params["lambda3"] == 5.0
    with pytest.raises(ValueError, match="lambda3: must exceed"):
        make_law("scaling_unicycle", p, lambda3=2.5)
    with pytest.raises(ValueError, match=r"lambda1: must exceed max\(1/p1min, 1/p2min\) = 2"):
        make_law("scaling_unicycle", p, lambda1=1.5)
    with pytest.raises(ValueError, match="ts_rule"):
        make_law("scaling_switching", p, ts_rule="other")
    with pytest.raises(ValueError, match="uncertainty.p1: missing"):
        make_law("scaling_unicycle", oc.load_problem("unicycle_switching", {"uncertainty": {}}))


# ------------------------------------------------------------------------ Lemmas 1 and 3
def lemma_problem(x0):
    """n = 3 with d0 = 1 + 0.5 sin 3t, phi0 = 0.3 cos t + 0.5 x0^2 sin 2t (switching_scaling.md §4)."""
    return oc.load_problem("chained_uncertain_n4", {
        "model.params": {"n": 3, "d": ["1 + 0.5*sin(3*t)", "1", "1"],
                         "phi": ["0.3*cos(t) + 0.5*x0^2*sin(2*t)", "0", "0"]},
        "uncertainty": {"d": [[0.5, 1.5], [1, 1], [1, 1]], "gamma0": [0.3, 0.5],
                        "gamma": [[0, 0], [0, 0]]},
        "boundary.x0": x0, "horizon.tf": 6.0, "cost.Q": [1, 1, 1]})


@pytest.mark.parametrize("x00", [2.0, -1.0, 0.3, 1e-3])
def test_check3_lemma1(x00):
    p = lemma_problem([x00, 0.0, 0.0])   # x = 0: u = 0, only the x0 loop under (5)
    tr = Simulator(p, make_law("scaling_switching", p)).run(n_points=601)
    assert tr.status == "ok" and tr.switch_times == ()
    bound = abs(x00) * np.exp(-0.5 * 1.0 * tr.t)
    assert np.all(np.abs(tr.x[:, 0]) <= bound * (1 + 1e-8))
    assert np.all(np.sign(tr.x[:, 0]) == np.sign(x00))


@pytest.mark.parametrize("xn", [1.0, 0.2, 0.01])
def test_check4_lemma3(xn):
    p = lemma_problem([0.0, 0.0, xn])
    law = make_law("scaling_switching", p)
    tr = Simulator(p, law).run(t=np.linspace(0, 6, 3001))
    ts = tr.switch_times[0]
    assert ts == pytest.approx(min(1.0, 0.5 / (2 * 1.5 * (1 + 0.3 + 0.5 * (1.5 * xn) ** 2)), xn))
    ph1 = (tr.t > 0) & (tr.t < ts)
    x0 = tr.x[ph1, 0]
    assert np.all(x0 > 0) and np.all(x0 <= 1.5 * 1.0 * tr.t[ph1])
    assert (x0 / (1.5 * tr.t[ph1])).max() == pytest.approx(0.7, abs=0.04)   # the reconstruction: ~0.7
    u0 = 1.0 - (0.3 + 0.5 * x0 ** 2) * x0 / 0.5
    assert u0.min() >= 0.5 and u0.min() > 0.915                          # ... and >= 0.92


# ---------------------------------------------------------------- the unicycle controller
def test_check5_unicycle_lyapunov_inequality():
    l0, l1, l2, l3, l4, mu = 1.0, 3.0, 1.0, 4.0, 1.0, 1.0
    for _ in range(200):
        a, b = RNG.uniform(0.5, 2.0, 2)
        p = oc.load_problem("unicycle_switching", {"model.kind": "unicycle_chained",
                                                   "model.params": {"p1": a, "p2": b},
                                                   "boundary.x0": [0.3, 1.0, 1.0]})
        law = make_law("scaling_unicycle", p)
        x = ca.SX.sym("x", 3)
        for mode, lam, margin in (("phase2", None, (0.5 * (l3 - l0) - 1, 0.5 * l4)),
                                  ("phase1", None, (0.5 * l1 - 1, 0.5 * l2))):
            V = law.lyapunov[mode](0, x)
            Vdot = ca.Function("Vdot", [x], [ca.mtimes(ca.jacobian(V, x),
                                                       p.dynamics(0, x, law.modes[mode](0, x, [], []), []))])
            x0 = RNG.uniform(-2, 2) if mode == "phase2" else RNG.uniform(-2, 2)
            z1, z2 = RNG.uniform(-3, 3, 2)
            u0 = -l0 * x0 if mode == "phase2" else mu
            k = l3 if mode == "phase2" else l1
            xs = [x0, z1 * u0, z2 - k * z1]          # z1 = x1/u0, z2 = x2 + k z1
            lhs = float(Vdot(xs)) + margin[0] * z1 ** 2 + margin[1] * z2 ** 2
            assert lhs <= 1e-9 * (1 + abs(float(Vdot(xs)))), (mode, a, b, x0, z1, z2)


TABLE_DIRECT = {(1.3, 0.7): (3.18, 4.6e-4, 4.2e-7, 0.70), (0.5, 2.0): (2.99, 1.0e-9, None, 2.0),
                (2.0, 0.5): (3.21, 3.4e-3, 2.3e-5, 0.50), (1.0, 1.0): (3.14, 2.3e-5, 1.0e-9, 1.00)}
TABLE_SWITCHING = {(1.3, 0.7): (34.4, 7.9e-8, 0.70, 9.7e3), (0.5, 2.0): (6.9, None, 2.0, 2.4e3),
                   (2.0, 0.5): (52.4, 3.0e-6, 0.50, 1.4e4), (1.0, 1.0): (21.3, 2.9e-10, 1.00, 6.3e3)}


@pytest.mark.parametrize("pstar", list(TABLE_DIRECT))
def test_table_direct_case(pstar, record_property):
    """Table §10.4, direct case, X(0) = (1, 1, 0.5). For p* = (0.5, 2.0) the table's
    |X(20)| = 3.4e-15 and rate 1.94 are integration noise (below the absolute tolerance);
    the true decay is p2* lambda0 = 2, so |X(20)| ~ 2e-18: asserted as such."""
    sup, x10, x20, rate = TABLE_DIRECT[pstar]
    p = unicycle("unicycle_direct", *pstar)
    tr = Simulator(p, make_law("scaling_unicycle", p)).run()
    nx = norms(tr)
    record(record_property, f"direct{pstar}", [nx.max(), at(10, tr, nx), nx[-1]])
    assert tr.switch_times == ()
    assert nx.max() == pytest.approx(sup, rel=0.05)
    assert at(10, tr, nx) == pytest.approx(x10, rel=0.05)
    if x20 is None:
        assert nx[-1] < 1e-12
    else:
        assert nx[-1] == pytest.approx(x20, rel=0.05)
    assert convergence_rate(tr.t, tr.x, window=(0.4, 0.8)) == pytest.approx(rate, abs=0.05)
    assert np.abs(tr.u[:, 1]).max() == pytest.approx(0.5, rel=1e-12)      # max |omega|
    assert np.abs(tr.u[:, 0]).max() == pytest.approx(1.2e3, rel=0.05)     # max |v|


@pytest.mark.parametrize("pstar", list(TABLE_SWITCHING))
def test_table_switching_case(pstar):
    sup, x20, rate, vmax = TABLE_SWITCHING[pstar]
    p = unicycle("unicycle_switching", *pstar)
    tr = Simulator(p, make_law("scaling_unicycle", p)).run()
    nx = norms(tr)
    assert tr.switch_times == (0.125,) and 0.125 in tr.t and tr.modes == ("phase1", "phase2")
    assert nx.max() == pytest.approx(sup, rel=0.05)
    if x20 is None:
        assert nx[-1] < 1e-12
    else:
        assert nx[-1] == pytest.approx(x20, rel=0.05)
    assert convergence_rate(tr.t, tr.x, window=(0.4, 0.8)) == pytest.approx(rate, abs=0.05)
    assert np.abs(tr.u[:, 0]).max() == pytest.approx(vmax, rel=0.05)


def test_printed_switching_time():
    p = unicycle("unicycle_switching")
    tr = Simulator(p, make_law("scaling_unicycle", p, ts_rule="printed")).run()
    nx = norms(tr)
    assert tr.switch_times == (1.0,)
    assert nx.max() == pytest.approx(3.08, rel=0.05)
    assert nx[-1] == pytest.approx(1.2e-6, rel=0.05)


def test_check6_convergence_random_plants():
    """|X(20)| < 1e-4 and log-slope -p2* lambda0 on 8-16 s (the reconstruction's examples
    (0.63, 0.86) -> -0.855 and (1.09, 1.28) -> -1.275, then random plants of the box)."""
    for pstar, slope in (((0.63, 0.86), -0.855), ((1.09, 1.28), -1.275)):
        p = unicycle("unicycle_direct", *pstar)
        tr = Simulator(p, make_law("scaling_unicycle", p)).run()
        assert -convergence_rate(tr.t, tr.x, window=(0.4, 0.8)) == pytest.approx(slope, abs=0.01)
    for _ in range(4):
        pstar = tuple(RNG.uniform(0.5, 2.0, 2))
        for name in ("unicycle_direct", "unicycle_switching"):
            p = unicycle(name, *pstar)
            tr = Simulator(p, make_law("scaling_unicycle", p)).run()
            assert norms(tr)[-1] < 1e-4
            if pstar[1] <= 1.5:
                slope = -convergence_rate(tr.t, tr.x, window=(0.4, 0.8))
                assert slope == pytest.approx(-pstar[1], abs=0.05)


def test_check7_switching_bookkeeping():
    p = unicycle("unicycle_switching")
    law = make_law("scaling_unicycle", p)
    assert law.segments(0.0, np.array([1.0, 1.0, 0.0])) == [("phase1", 0.0), ("phase2", 0.125)]
    assert law.segments(0.0, np.array([1.0, 1.0, 0.5])) == [("phase2", 0.0)]        # (iii)
    assert law.segments(0.0, np.zeros(3)) == [("rest", 0.0)]                         # (ii)
    rest = Simulator(p, law).run(x0=np.zeros(3), n_points=11)
    assert np.all(rest.x == 0) and np.all(rest.u == 0)
    # x(0) = (x1, x2) = (-1, 1) for X(0) = (1, 1, 0): |x(0)| = sqrt 2
    b = chained_bounds(p.model, p.uncertainty)
    assert switching_time(b, 1.0, 1.0, 1.0, math.sqrt(2)) == 0.125
    assert switching_time(b, 1.0, 1.0, 1.0, math.sqrt(2), "printed") == 1.0
    tr = Simulator(p, law).run()
    k = int(np.flatnonzero(tr.t == 0.125)[0])
    assert tr.x[k, 2] == pytest.approx(0.7 * 1.0 * 0.125, rel=1e-9)   # x0(t_s) = p2* mu t_s
    assert tr.u[k - 1, 1] == pytest.approx(1.0)                         # omega = mu before
    assert tr.u[k, 1] == pytest.approx(-1.0 * tr.x[k, 2], rel=1e-12)    # jumps to -lambda0 x0(t_s)


def test_lyapunov_non_increasing_in_phase2():
    """V = (z1^2 + z2^2)/2 decreases throughout phase 2 (to V ~ 1e-35 at t = 20). z1 = x1/u0
    is a ratio of two vanishing numbers, so the integration runs with atol 1e-22 here (with
    the default 1e-12, V wiggles once x1 reaches that level, after t ~ 12)."""
    for name in ("unicycle_direct", "unicycle_switching"):
        p = unicycle(name)
        law = make_law("scaling_unicycle", p)
        tr = Simulator(p, law, rtol=1e-12, atol=1e-22).run()
        sel = tr.t >= (tr.switch_times[0] if tr.switch_times else 0.0)
        V = np.array(law.lyapunov["phase2"].map(int(sel.sum()))(tr.t[sel].reshape(1, -1), tr.x[sel].T)).ravel()
        assert V[-1] < 1e-30 * V[0]
        assert np.all(np.diff(V) <= 1e-9 * V[:-1])


# ------------------------------------------------------------------------ the ideal case
def test_check8_ideal_gains_and_convergence():
    K3, _, _ = ideal_gains(3, 1.0, [1.0, 1.0])
    K4, T4, A4 = ideal_gains(4, 1.0, [1.0] * 3)
    np.testing.assert_allclose(K3, [-5, -3], atol=1e-12)
    np.testing.assert_allclose(K4, [-33, -21, -6], atol=1e-12)
    np.testing.assert_allclose(ideal_gains(5, 1.0, [1.0] * 4)[0], [-305, -196, -58, -10], atol=1e-9)
    np.testing.assert_allclose(ideal_gains(4, 0.0, [1.0] * 3)[0], [-3, -5, -3], atol=1e-12)
    Acl = A4 + np.outer(np.eye(3)[-1], K4)
    S = np.eye(3, k=1)
    np.testing.assert_allclose(T4 @ Acl @ np.linalg.inv(T4), -np.eye(3) + S - S.T, atol=1e-12)
    # switching_scaling.md §9 table: sup |X| and |X(25)| (n = 3). For n = 4 the horizon is 20:
    # beyond t ~ 22 the integration fails, since xi_1 = x1 / u0^2 divides integration noise in
    # x1 by u0^2 ~ 1e-19 (the table's |X(25)| = 5e-9 for n = 4 is not reproduced).
    for n, x0, sup, tf, final in ((3, [0.5, 1, -1], 3.6, 25.0, 4e-11), (3, [0, 1, -1], 2.0, 25.0, 1e-10),
                                  (4, [0.5, 1, -1, 0.5], 38, 20.0, 6.7e-7),
                                  (4, [0, 1, -1, 0.5], 23, 20.0, 4.2e-7)):
        p = oc.load_problem({"model": {"kind": "chained", "params": {"n": n}},
                             "horizon": {"tf": tf}, "boundary": {"x0": x0},
                             "cost": {"Q": [1.0] * n, "R": [1.0, 1.0]}})
        law = make_law("scaling_ideal", p)
        tr = Simulator(p, law, atol=1e-24).run(n_points=2501)
        assert tr.status == "ok"
        nx = norms(tr)
        assert nx.max() == pytest.approx(sup, rel=0.06)
        assert tr.switch_times == (() if x0[0] else (0.5,))    # t_s = min{1, 1/2, |x(0)|}
        assert convergence_rate(tr.t, tr.x, window=(0.4, 0.8)) == pytest.approx(1.0, abs=0.11)
        assert nx[-1] == pytest.approx(final, rel=0.15)


# ------------------------------------------------------------------------ check 9
@pytest.mark.parametrize("X0,peak,bound", [((1, 1, 0.5), 3.12, 0.80), ((0.5, 0.5, 0.5), 1.56, 0.40),
                                           ((0.01, 0.01, 0.01), 3.87, 0.99), ((2, -1, 1), 8.71, 2.22)])
def test_check9_lower_bound_not_lyapunov_stable(X0, peak, bound):
    """sup |x2| >= |x1(0)| / |x0(0)| for any law with u0 = -lambda0 x0: not K-exponential."""
    p = unicycle("unicycle_direct")
    tr = Simulator(p, make_law("scaling_unicycle", p)).run(x0=np.array(X0, float), n_points=4001)
    xc = chained_states(p, tr)
    sup, lower = np.abs(xc[:, 2]).max(), abs(xc[0, 1]) / abs(xc[0, 0])
    assert sup >= lower
    assert sup == pytest.approx(peak, rel=0.01) and lower == pytest.approx(bound, abs=0.01)


def test_check9_peak_stays_order_one_as_the_start_shrinks():
    p = unicycle("unicycle_switching")
    law = make_law("scaling_unicycle", p)
    S = Simulator(p, law)
    peaks = [norms(S.run(x0=s * np.array([1.0, 1.0, 0.0]), n_points=4001)).max()
             for s in (1, 0.1, 0.01, 0.001)]
    np.testing.assert_allclose(peaks, [34.4, 3.44, 3.85, 3.94], rtol=0.01)
    pd = unicycle("unicycle_direct")
    Sd = Simulator(pd, make_law("scaling_unicycle", pd))
    assert norms(Sd.run(x0=1e-3 * np.ones(3), n_points=4001)).max() == pytest.approx(3.9, rel=0.01)


# ----------------------------------------------------------------------- general n
def test_general_law_n4_converges_from_both_cases():
    p = oc.load_problem("chained_uncertain_n4")
    law = make_law("scaling_switching", p)
    S = Simulator(p, law)
    direct = S.run()
    assert direct.status == "ok" and direct.switch_times == ()
    assert norms(direct)[-1] < 1e-6
    assert convergence_rate(direct.t, direct.x) == pytest.approx(1.02, abs=0.05)
    sw = S.run(x0=np.r_[0.0, p.x0[1:]])
    assert sw.status == "ok" and len(sw.switch_times) == 1
    assert norms(sw)[-1] < 1e-5
    assert sw.x[sw.t == sw.switch_times[0], 0][0] > 0


def test_general_law_unicycle_every_corner_converges():
    for pstar in ((0.5, 0.5), (0.5, 2.0), (2.0, 0.5), (2.0, 2.0)):
        p = unicycle("unicycle_switching", *pstar)
        tr = Simulator(p, make_law("scaling_switching", p)).run()
        assert tr.status == "ok" and norms(tr)[-1] < 1e-4


def test_robustness_grid_unicycle_without_optimum():
    from ocp_chained.robustness import box_grid, robustness
    p = unicycle("unicycle_switching")
    grid = robustness(p, "scaling_unicycle", box_grid(p, 11), optimum=False)
    assert grid.converged.shape == (11, 11) and grid.converged.all()
    point, err = grid.worst()
    assert err < 1e-3 and err == pytest.approx(3.0e-6, rel=0.05)
    assert point == pytest.approx({"p1": 1.85, "p2": 0.5})  # the slowest p2* = 0.5 (rate 0.5)
    with pytest.raises(ValueError, match="grid.p3"):
        robustness(p, "scaling_unicycle", {"p3": [1.0]}, optimum=False)


def random_plant_problem(base, rng):
    """``base`` with a random true plant inside its box: constant gains d_i and drifts
    phi_i = s_i gamma_i(u0) v_i . (x1..x_i), |v_i| = 1, |s_i| <= 1 (phi0 = s0 gamma0)."""
    unc = base.uncertainty
    n = base.model.params["n"]
    d = [f"{rng.uniform(lo, hi):.6f}" for lo, hi in unc["d"]]
    phi = [f"{rng.uniform(-1, 1) * unc['gamma0'][0]:.6f}"]     # gamma0 = a0 here (b0 = 0)
    for i in range(1, n):
        a, b = unc["gamma"][i - 1]
        v = rng.normal(size=i)
        v /= np.linalg.norm(v)
        dot = " + ".join(f"({c:.6f})*x{j + 1}" for j, c in enumerate(v))
        phi.append(f"{rng.uniform(-1, 1) * 0.999999:.6f}*({a} + {b}*abs(u0))*({dot})")
    return oc.load_problem(base.source_data | {"model": {"kind": "uncertain_chained",
                                                        "params": {"n": n, "d": d, "phi": phi}}})


def test_general_law_lyapunov_decrease_for_any_plant_in_the_box():
    """The robust design's claim, checked on the true closed loop: V = |z|^2/2 obeys
    V' <= -sum lambda_i z_i^2 = -2V (unit lambdas) for random plants of the box (constant
    gains, linear drifts at the growth bound) and random states, in both phases."""
    base = oc.load_problem("chained_uncertain_n4")
    law = make_law("scaling_switching", base)       # built once: it never reads the truth
    x = ca.SX.sym("x", 4)
    worst = -np.inf
    for _ in range(12):
        p = random_plant_problem(base, RNG)
        for mode in ("phase2", "phase1"):
            V = law.lyapunov[mode](0, x)
            f = p.dynamics(0, x, law.modes[mode](0, x, [], []), [])
            check = ca.Function("c", [x], [ca.mtimes(ca.jacobian(V, x), f) + 2 * V, V])
            for _ in range(10):
                x0 = RNG.uniform(0.05, 1.5) * RNG.choice([-1, 1]) if mode == "phase2" else RNG.uniform(0, 1.5)
                xs = np.r_[x0, RNG.normal(size=3)]
                lhs, v = (float(c) for c in check(xs))
                worst = max(worst, lhs / v)
                assert lhs <= 1e-9 * v, (mode, xs)
    assert worst < 0


def test_general_law_lyapunov_decrease_unicycle_instance():
    """The same claim for the unicycle through its instance map (physical state, true p*)."""
    law = make_law("scaling_switching", unicycle("unicycle_switching"))
    x = ca.SX.sym("x", 3)
    for _ in range(20):
        p = unicycle("unicycle_switching", *RNG.uniform(0.5, 2.0, 2))
        for mode in ("phase2", "phase1"):
            V = law.lyapunov[mode](0, x)
            f = p.dynamics(0, x, law.modes[mode](0, x, [], []), [])
            check = ca.Function("c", [x], [ca.mtimes(ca.jacobian(V, x), f) + 2 * V, V])
            for _ in range(10):
                th = RNG.uniform(0.05, 1.5) * RNG.choice([-1, 1]) if mode == "phase2" else RNG.uniform(0, 1.5)
                lhs, v = (float(c) for c in check(np.r_[RNG.normal(size=2), th]))
                assert lhs <= 1e-9 * v, (mode, p.model.params)


def test_divergence_is_reported_with_its_time():
    """A drift outside every bound the law knows (phi_2 = x1^2 x2^2, superlinear) makes the
    closed loop escape in finite time; the trajectory says so, with where it happened."""
    p = oc.load_problem({"model": {"kind": "uncertain_chained",
                                   "params": {"n": 3, "phi": ["0", "0", "x2^2*x1^2"]}},
                         "horizon": {"tf": 5.0}, "boundary": {"x0": [1, 2, 2]},
                         "cost": {"Q": [1.0] * 3, "R": [1.0, 1.0]}})
    tr = Simulator(p, make_law("scaling_ideal", p)).run(n_points=501)
    assert tr.status.startswith("integration failed: in mode phase2 between t = 0.25 and t = 0.26")


def test_residue_of_a_hybrid_law_uses_the_active_mode():
    from dataclasses import replace

    from ocp_chained.analysis import residue
    p = unicycle("unicycle_switching")
    law = make_law("scaling_unicycle", p)
    tr = Simulator(p, law).run(n_points=401)
    ric = oc.solve_riccati(p)
    E = residue(p, law, tr, ric)
    assert np.all(np.isfinite(E))
    k = int(np.flatnonzero(tr.t == tr.switch_times[0])[0])
    E1 = residue(p, replace(law, fn=law.modes["phase1"], modes={}), tr, ric)
    E2 = residue(p, replace(law, fn=law.modes["phase2"], modes={}), tr, ric)
    np.testing.assert_array_equal(E[:k], E1[:k])
    np.testing.assert_array_equal(E[k:], E2[k:])
