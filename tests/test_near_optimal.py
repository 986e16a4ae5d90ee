"""[NearOpt] laws, observer and optimality residue on car_tracking (spec §7-§10, checks 12-16).

The Riccati solution used here is an independent one written in this file (a plain scipy
backward integration of eq. 28 over five periods), so the laws and residues are checked
against data that does not come from ``ocp_chained.riccati``.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import ocp_chained as oc
from ocp_chained.analysis import law_metrics, residue, residue_function
from ocp_chained.laws import make_law
from ocp_chained.observers.ltv import observer_gramian
from ocp_chained.simulate import simulate

RNG = np.random.default_rng(7)
T_PER = 20 * math.pi


class IndependentRiccati:
    """P = diag(sqrt(q1 r1), P2(t)), P2 periodic, for the car_tracking data (n = 4)."""

    def __init__(self, q2=1.0, r2=20.0, q1=1.0, r1=20.0):
        Ast = np.diag([1.0, 1.0], 1)
        b, c = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])

        def rhs(t, p):
            P = p.reshape(3, 3)
            A2 = (0.3183 + math.sin(0.1 * t)) * Ast
            return -(P @ A2 + A2.T @ P - np.outer(P @ b, b @ P) / r2 + q2 * np.outer(c, c)).ravel()

        self.rhs, self.p1 = rhs, math.sqrt(q1 * r1)
        self.sol = solve_ivp(rhs, (5 * T_PER, 0.0), np.zeros(9), method="DOP853", rtol=1e-12,
                             atol=1e-12, dense_output=True).sol

    def P(self, t):
        t = np.atleast_1d(t)
        out = np.zeros((t.size, 4, 4))
        out[:, 0, 0] = self.p1
        out[:, 1:, 1:] = self.sol(t).T.reshape(-1, 3, 3)
        return out

    def Pdot(self, t):
        t = np.atleast_1d(t)
        out = np.zeros((t.size, 4, 4))
        out[:, 1:, 1:] = np.array([self.rhs(tk, self.sol(tk)) for tk in t]).reshape(-1, 3, 3)
        return out


@pytest.fixture(scope="module")
def car():
    return oc.load_problem("car_tracking")


@pytest.fixture(scope="module")
def ric():
    return IndependentRiccati()


@pytest.fixture(scope="module")
def runs(car, ric):
    out = {}
    for name in ("sfso", "sfno", "ofso", "ofno"):
        law = make_law(name, car, riccati=ric)
        traj = simulate(car, law, n_points=6284)
        out[name] = (law, traj, law_metrics(traj, residue(car, law, traj, ric)))
    return out


# spec §11 reference table (our own reproduction, DOP853 rtol 1e-11)
TABLE = {
    "sfso": {"v0": (0.44721, -1.26399), "E0": 561.82, "intE": 426.5, "J": 59.700,
             "x10": [-0.21376, -0.68625, 0.18813, 0.12040]},
    "sfno": {"v0": (0.44721, -2.75977), "E0": 4.2883, "intE": 3.422, "J": 62.069,
             "x10": [-0.21376, -0.37681, 0.12318, 0.05541]},
}


@pytest.mark.parametrize("name", ["sfso", "sfno"])
def test_state_feedback_reference_table(runs, name):
    law, traj, m = runs[name]
    ref = TABLE[name]
    assert traj.status == "ok"
    assert np.allclose(traj.u[0], ref["v0"], rtol=1e-3, atol=0)
    assert m.residue0 == pytest.approx(ref["E0"], rel=1e-3)
    assert m.residue_l2 == pytest.approx(ref["intE"], rel=1e-3)
    assert m.cost == pytest.approx(ref["J"], rel=1e-3)
    x10 = np.array([np.interp(10.0, traj.t, traj.x[:, i]) for i in range(4)])
    assert np.allclose(x10, ref["x10"], rtol=2e-3, atol=2e-4)


def test_near_optimal_lowers_residue_but_not_cost(runs):
    """The spec measured ~100x lower residue and ~4% higher J for sfno: report, don't assume."""
    so, no = runs["sfso"][2], runs["sfno"][2]
    assert no.residue_l2 < so.residue_l2 / 50
    assert no.cost / so.cost - 1 == pytest.approx(0.0397, abs=0.005)


@pytest.mark.parametrize("name, intE, J", [("ofso", 2.22e4, 157.1), ("ofno", 459.0, 555.5)])
def test_output_feedback_reference_values(runs, name, intE, J):
    _, traj, m = runs[name]
    assert traj.status == "ok"
    assert m.residue_l2 == pytest.approx(intE, rel=1e-2)
    assert m.cost == pytest.approx(J, rel=1e-2)


def test_observer_error_decay_check_16(car, runs):
    _, traj, _ = runs["ofso"]
    ztil = traj.x[:, 1:] - traj.xhat
    zt = np.linalg.norm(ztil, axis=1)
    at = lambda s: zt[np.argmin(abs(traj.t - s))]
    assert at(0) == pytest.approx(math.pi, rel=1e-12)
    for s, ref in [(5, 3.3e-3), (10, 1.15e-5), (20, 1e-11)]:
        assert 0.3 < at(s) / ref < 3, (s, at(s))
    # Lemma 5: V_mu = z~' S_o(t - delta, t) z~ is nonincreasing
    S = np.array(observer_gramian(car, 2.0).map(traj.t.size)(traj.t.reshape(1, -1)))
    V = np.einsum("ki,ikj,kj->k", ztil, S.reshape(3, -1, 3), ztil)
    live = V[:-1] > 1e-18
    assert np.all(np.diff(V)[live] <= 1e-7 * V[:-1][live])


def test_x1e_decays_exactly_check_10(runs):
    for name in ("sfso", "sfno", "ofso", "ofno"):
        traj = runs[name][1]
        exact = -2 * np.exp(-math.sqrt(1 / 20) * traj.t)
        assert np.abs(traj.x[:, 0] - exact).max() < 1e-9


def test_observer_gramian_closed_form_against_quadrature(car):
    """[S_o]_ij (eq. 60, Gauss-Legendre in the code) equals adaptive quadrature of its definition."""
    delta, c = 2.0, math.sqrt(1 / 20)
    mu = lambda s: 0.3183 + math.sin(0.1 * s) + c * 2 * math.exp(-c * s)  # x1e(0) = -2
    beta = lambda s, t: quad(mu, t, s, epsabs=1e-13, epsrel=1e-13)[0]
    # §10.5 closed form of beta_mu agrees with the quadrature
    closed = lambda s, t: (0.3183 * (s - t) + 10 * (math.cos(0.1 * t) - math.cos(0.1 * s))
                           - 2 * (math.exp(-c * s) - math.exp(-c * t)))
    S_fun = observer_gramian(car, delta)
    for t in (0.5, 7.3, 36.0, 60.1):
        assert beta(t - 1.3, t) == pytest.approx(closed(t - 1.3, t), abs=1e-12)
        S = np.array(S_fun(t))
        for i in range(3):
            for j in range(3):
                ref = quad(lambda s: beta(s, t) ** (i + j) / (math.factorial(i) * math.factorial(j)),
                           t - delta, t, epsabs=1e-14, epsrel=1e-12)[0]
                assert S[i, j] == pytest.approx(ref, rel=1e-9, abs=1e-14)


def test_observer_gain_peaks_where_u1d_is_small(car):
    law = make_law("ofso", car, riccati=IndependentRiccati())
    t = np.linspace(0, T_PER, 4001)
    L = np.array(law.observer.gain.map(t.size)(t.reshape(1, -1)))
    nrm = np.linalg.norm(L, axis=0)
    assert 5 < nrm.min() < 15 and 1e4 < nrm.max() < 4e4
    assert 35 < t[np.argmax(nrm)] < 61


# ---------------------------------------------------------------------------------------
# Residue identities at random points (checks 12-15)
# ---------------------------------------------------------------------------------------
def test_linear_case_residue_vanishes_check_12():
    """G = F = 0 (an LTI problem): E(x, -R^{-1}B'Px) = 0 when P' solves the DRE."""
    p = oc.load_problem("double_integrator_lqr")
    A = np.array([[0, 1.0], [0, 0]])
    B = np.array([[0], [1.0]])
    E_fun = residue_function(p)
    for _ in range(20):
        M = RNG.normal(size=(2, 2))
        P = M @ M.T + np.eye(2)
        Pdot = -(P @ A + A.T @ P - P @ B @ np.linalg.solve(p.R, B.T) @ P + p.Q)
        x = RNG.normal(size=2)
        u = -np.linalg.solve(p.R, B.T @ P @ x)
        E = np.array(E_fun(RNG.uniform(0, 5), x, u, [], P, Pdot)).ravel()
        assert np.abs(E).max() < 1e-12 * (1 + np.abs(P).max() * np.abs(x).max())


def _closed_forms(car, ric, t, xe):
    """(40), (53) and the split of E for the state-feedback laws at (t, x_e)."""
    P = ric.P(t)[0]
    P2, p1 = P[1:, 1:], P[0, 0]
    x1e, z = xe[0], xe[1:]
    u2d = 0.0106 * math.cos(0.2 * t)
    Ast = np.diag([1.0, 1.0], 1)
    F2x = np.array([-u2d * x1e / 2, -u2d, 0.0]) * x1e
    dF2 = np.array([-u2d * x1e, -u2d, 0.0])
    Es1 = dF2 @ P2 @ z                                           # (40), n = 4
    Ys = -p1 / 20 * x1e * (Ast.T @ P2 @ z + P2 @ Ast @ z) + P2 @ F2x  # (53) = E_s2(v_sfso)
    return Es1, Ys, P2


def _residue_at(car, law, ric, t, xe):
    E = residue_function(car, law)(t, xe, [], car.reference_state([t])[0], ric.P(t)[0], ric.Pdot(t)[0])
    return np.array(E).ravel()


def test_generic_residue_equals_closed_forms_check_13_14(car, ric, runs):
    so, no = runs["sfso"][0], runs["sfno"][0]
    for _ in range(25):
        t = RNG.uniform(0, T_PER)
        xe = RNG.normal(size=4) * [1.5, 1, 1, 1]
        Es1, Ys, P2 = _closed_forms(car, ric, t, xe)
        Eso, Eno = _residue_at(car, so, ric, t, xe), _residue_at(car, no, ric, t, xe)
        scale = 1 + np.abs(Eso).max()
        assert abs(Eso[0] - Es1) < 1e-7 * scale and np.abs(Eso[1:] - Ys).max() < 1e-7 * scale
        b = P2[:, -1]
        assert abs(Eno[0] - Eso[0]) < 1e-9 * scale                      # E_s1 unchanged by v_sfna2
        assert abs(b @ Eno[1:]) < 1e-7 * scale * np.linalg.norm(b)       # (P2 B2)' E_s2(v_sfno) = 0
        proj = Ys - b * (b @ Ys) / (b @ b)                               # (54)
        assert np.abs(Eno[1:] - proj).max() < 1e-7 * scale
        assert np.linalg.norm(Eno) <= np.linalg.norm(Eso) + 1e-9 * scale
        # (55): any other scalar term w gives a larger ||E_s2||
        w_opt = -(b @ Ys) / (b @ b)
        for dw in (-1e-2, 1e-2, 0.3, -2.0):
            assert np.linalg.norm(Ys + b * (w_opt + dw)) > np.linalg.norm(Eno[1:])


def test_Ys_vanishes_with_x1e_check_15(car, ric, runs):
    so, no = runs["sfso"][0], runs["sfno"][0]
    for _ in range(5):
        t = RNG.uniform(0, T_PER)
        xe = np.concatenate([[0.0], RNG.normal(size=3)])
        assert np.allclose(so(t, xe), no(t, xe), atol=1e-13)
        assert np.abs(_residue_at(car, so, ric, t, xe)[1:]).max() < 1e-7  # E_s2 = Y_s = 0


def test_output_feedback_residue_closed_forms_eq_74_75(car, ric, runs):
    law_so, law_no = runs["ofso"][0], runs["ofno"][0]
    Ast = np.diag([1.0, 1.0], 1)
    for _ in range(15):
        t = RNG.uniform(0, T_PER)
        xe, zh = RNG.normal(size=4), RNG.normal(size=3)
        P = ric.P(t)[0]
        P2, p1 = P[1:, 1:], P[0, 0]
        x1e, z1 = xe[0], xe[1]
        u2d = 0.0106 * math.cos(0.2 * t)
        L = np.array(law_so.observer.gain(t)).ravel()
        F2x = np.array([-u2d * x1e / 2, -u2d, 0.0]) * x1e
        dF2 = np.array([-u2d * x1e, -u2d, 0.0])
        Yo = (-p1 / 20 * x1e * (Ast.T @ P2 @ zh + P2 @ Ast @ zh) + np.array([1.0, 0, 0]) * (z1 - zh[0])
              + P2 @ L * (z1 - zh[0]) + P2 @ F2x)                          # (72)
        args = (t, xe, zh, car.reference_state([t])[0], P, ric.Pdot(t)[0])
        Eo = np.array(residue_function(car, law_so)(*args)).ravel()
        scale = 1 + np.abs(Eo).max()
        assert abs(Eo[0] - dF2 @ P2 @ zh) < 1e-7 * scale                  # (74), first entry
        assert np.abs(Eo[1:] - Yo).max() < 1e-7 * scale                   # (74), Y_o
        Eno = np.array(residue_function(car, law_no)(*args)).ravel()
        b = P2[:, -1]
        assert np.abs(Eno[1:] - (Yo - b * (b @ Yo) / (b @ b))).max() < 1e-7 * scale   # (75)
        assert np.linalg.norm(Eno[1:]) <= np.linalg.norm(Eo[1:]) + 1e-9 * scale       # (76)


def test_car_in_physical_coordinates_matches_error_system(car, ric):
    law = make_law("sfno", car, riccati=ric)
    a = simulate(car, law, n_points=1001, rtol=1e-12, atol=1e-13)
    b = simulate(car, law, coordinates="physical", n_points=1001, rtol=1e-12, atol=1e-13)
    assert a.status == b.status == "ok"
    assert np.abs(a.x - b.x).max() < 1e-6
    assert abs(a.cost - b.cost) < 1e-6 * a.cost
    theta, phi = b.xp[:, 2], b.xp[:, 3]
    assert np.all(np.abs(theta) < math.pi / 2) and np.all(np.abs(phi) < math.pi / 2)


def test_law_registry_and_errors(car):
    with pytest.raises(ValueError, match="unknown law"):
        make_law("nope", car)
    with pytest.raises(ValueError, match="unknown parameter"):
        make_law("sfso", car, gain=3)
    with pytest.raises(ValueError, match="chained form"):
        make_law("sfso", oc.load_problem("ppr_tracking"))
    assert {"sfso", "sfno", "ofso", "ofno"} <= set(oc.laws.law_names())
