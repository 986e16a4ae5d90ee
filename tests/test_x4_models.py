"""X4-flyer and lateral X4-AUV models ([Watanabe 2009]): rotation, kinematics, the chained-form
transform into the registry's (6, 4) chained model, its chart, and the degenerate dynamics
derived from the full model (54)."""
import math

import casadi as ca
import numpy as np
import pytest

from helpers import dm
from ocp_chained.models import get_model
from ocp_chained.models.aerial import (CHAINED_ORDER, auv_constants, chained_coordinates, chained_input_matrix,
                                       check_chart, degenerate_model, full_model, kinematic_matrix,
                                       rotation, rotor_map)

RNG = np.random.default_rng(20090811)
KINDS = ("x4_flyer", "x4_auv")


def random_q(n):
    return np.column_stack([RNG.normal(scale=3.0, size=(n, 3)), RNG.uniform(-1.2, 1.2, size=(n, 3))])


def test_rotation_is_zyx_and_orthonormal():
    """Check 1: R = Rz(psi) Ry(theta) Rx(phi), R'R = I, det R = 1 (1e-12); S'S = I4 for both vehicles."""
    def Rx(a):
        return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])

    def Ry(a):
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])

    def Rz(a):
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])

    q = ca.SX.sym("q", 6)
    R = ca.Function("R", [q], [rotation(q[3], q[4], q[5])])
    S = {k: ca.Function("S", [q], [kinematic_matrix(k, q)]) for k in KINDS}
    for qv in random_q(50):
        Rv = np.array(R(qv))
        assert np.abs(Rv - Rz(qv[5]) @ Ry(qv[4]) @ Rx(qv[3])).max() < 1e-12
        assert np.abs(Rv.T @ Rv - np.eye(3)).max() < 1e-12 and abs(np.linalg.det(Rv) - 1) < 1e-12
        for k in KINDS:
            Sv = np.array(S[k](qv))
            assert np.abs(Sv.T @ Sv - np.eye(4)).max() < 1e-12


@pytest.mark.parametrize("kind", KINDS)
def test_chained_form_identity_and_inverses(kind):
    """Check 2: dPhi/dq S nu equals the (6, 4) chained field at z = Phi(q), v = E nu for 100 random
    (q, nu) with |angles| < 1.2 (error < 1e-10), through the model's Transform into the registry's
    ``chained`` model (chains [2, 2, 1]); the inverse maps recover q and nu."""
    model = get_model(kind)
    tr = model.transform
    chained = get_model("chained", chains=[2, 2, 1])
    assert tr.target == "chained" and chained.nx == 6 and chained.nu == 4
    q = ca.SX.sym("q", 6)
    nu = ca.SX.sym("nu", 4)
    lhs = ca.Function("lhs", [q, nu], [ca.jacobian(tr.state(q), q) @ model.f(0, q, nu)])
    worst = worst_inv = 0.0
    for qv in random_q(100):
        nv = RNG.normal(size=4)
        xc = dm(tr.state(qv))
        v = dm(tr.input(qv, nv))
        worst = max(worst, np.abs(dm(lhs(qv, nv)) - dm(chained.f(0, xc, v))).max())
        worst_inv = max(worst_inv, np.abs(dm(tr.state_inv(xc)) - qv).max(),
                        np.abs(dm(tr.input_inv(qv, v)) - nv).max())
    assert worst < 1e-10 and worst_inv < 1e-10


def test_input_matrices_match_the_printed_closed_forms():
    """Check 2 (cont.): E_F and E_A of eqs. (17), (53) with det E_F = -1/(c_phi c_theta^2) and
    det E_A = 1/(c_psi^2 c_theta)."""
    q = ca.SX.sym("q", 6)
    EF = ca.Function("EF", [q], [chained_input_matrix("x4_flyer", q)])
    EA = ca.Function("EA", [q], [chained_input_matrix("x4_auv", q)])
    for qv in random_q(30):
        f, th, p = qv[3:]
        cf, ct, st, cp, sp = math.cos(f), math.cos(th), math.sin(th), math.cos(p), math.sin(p)
        tf, tt = math.tan(f), math.tan(th)
        printed_F = np.array([
            [cf * ct, 0, 0, 0],
            [0, -cp / (cf**2 * ct), (sp - tf * st * cp) / ct**2, tt * cp + tf * sp / ct],
            [0, sp / (cf**2 * ct), (cp + tf * st * sp) / ct**2, -tt * sp + tf * cp / ct],
            [0, 0, 0, 1]])
        printed_A = np.array([
            [ct * cp, 0, 0, 0], [0, 0, 0, 1 / cp**2],
            [0, 0, -1 / (cp * ct**2), -tt * sp / cp**2], [0, 1, 0, 0]])
        Fv, Av = np.array(EF(qv)), np.array(EA(qv))
        assert np.abs(Fv - printed_F).max() < 1e-10 * max(1, np.abs(printed_F).max())
        assert np.abs(Av - printed_A).max() < 1e-10 * max(1, np.abs(printed_A).max())
        assert np.linalg.det(Fv) == pytest.approx(-1 / (cf * ct**2), rel=1e-10)
        assert np.linalg.det(Av) == pytest.approx(1 / (cp**2 * ct), rel=1e-10)


@pytest.mark.parametrize("kind, chain_angles", [("x4_flyer", (3, 4)), ("x4_auv", (4, 5))])
def test_distribution_rank_and_involutivity(kind, chain_angles):
    """Check 2 (cont.): with g1 = f1 / (dh1 . f1) and the angle fields, G1 = span{g2, g3, g4,
    ad_g1 g_a, ad_g1 g_b} has rank 5 at generic points and its brackets stay in it; h1..h3
    annihilate G0 (L_gj h_i = 0, j >= 2)."""
    q = ca.SX.sym("q", 6)
    S = kinematic_matrix(kind, q)
    h = ca.vertcat(q[2], q[1], q[0]) if kind == "x4_flyer" else ca.vertcat(q[0], q[1], q[2])
    g1 = S[:, 0] / ca.dot(ca.jacobian(h[0], q).T, S[:, 0])
    angles = [S[:, j] for j in (1, 2, 3)]

    def bracket(a, b):
        return ca.jacobian(b, q) @ a - ca.jacobian(a, q) @ b

    ga, gb = (ca.DM.eye(6)[:, i] for i in chain_angles)
    gens = angles + [bracket(g1, ga), bracket(g1, gb)]
    G1 = ca.horzcat(*gens)
    pairs = ca.horzcat(*[bracket(a, b) for i, a in enumerate(gens) for b in gens[i + 1:]])
    fn = ca.Function("G", [q], [G1, pairs, ca.jacobian(h, q) @ ca.horzcat(*angles)])
    for qv in random_q(20):
        G, P, L = (np.array(v) for v in fn(qv))
        assert np.linalg.matrix_rank(G, tol=1e-9) == 5
        assert np.linalg.matrix_rank(np.hstack([G, P]), tol=1e-9) == 5
        assert np.abs(L).max() == 0.0


def test_initial_chained_states_of_the_papers_examples():
    """Check 4 (first part) and Sec. 3.2: Phi_F(q0) = [-2, -0.22451, 1.5, 0.41459, 1.5, 0.31416]
    and Phi_A(q0) = [3, 0.32492, 3, -0.34164, 3, 0.31416] (to 1e-5); the Transform's state is
    the same vector in the chained model's order."""
    a = math.pi / 10
    zf = dm(chained_coordinates("x4_flyer", ca.DM([1.5, 1.5, -2.0, a, a, a])))
    za = dm(chained_coordinates("x4_auv", ca.DM([3.0, 3.0, 3.0, a, a, a])))
    assert np.abs(zf - [-2, -0.22451, 1.5, 0.41459, 1.5, 0.31416]).max() < 1e-5
    assert np.abs(za - [3, 0.32492, 3, -0.34164, 3, 0.31416]).max() < 1e-5
    xc = dm(get_model("x4_flyer").transform.state([1.5, 1.5, -2.0, a, a, a]))
    assert np.array_equal(xc, zf[list(CHAINED_ORDER)])


@pytest.mark.parametrize("kind, q, names", [
    ("x4_flyer", [0, 0, 0, math.pi / 2, 0.1, 0.1], "phi = 1.5708"),
    ("x4_flyer", [0, 0, 0, 0.1, -math.pi / 2, 0.1], "theta = -1.5708"),
    ("x4_auv", [0, 0, 0, 0.1, 0.1, math.pi / 2], "psi = 1.5708"),
    ("x4_auv", [0, 0, 0, 3.0, 2.0, 0.1], "theta = 2"),
])
def test_singular_set_raises_naming_the_chart(kind, q, names):
    with pytest.raises(ValueError, match=rf"^boundary\.x0: {names}.*singular set of the {kind} chained-form chart"):
        check_chart(kind, q, "boundary.x0")
    check_chart(kind, [0, 0, 0, 0.1, 0.1, 0.1], "boundary.x0")  # on the chart: no error


def flyer_params():
    return get_model("x4_flyer_dynamic").params


def test_flyer_degenerate_model_from_the_full_model():
    """Check 8: Mb = diag(m, Ix, Iy, Iz), Gb1 = -m g c_phi c_theta, Bb = diag(-1, l, l, 1) and
    Vb = blockdiag(0, V_omega(nu)) with V_omega eta' = eta' x (I eta') (J_r omega_r = 0), all
    derived from (54) as S'MS, S'(M S' + V_m S), S'G, S'B and checked at random (q, nu)."""
    p = flyer_params()
    d = degenerate_model("x4_flyer", p)
    I = np.diag([p["Ix"], p["Iy"], p["Iz"]])
    for qv in random_q(30):
        nv = RNG.normal(size=4)
        assert np.abs(np.array(d["Mb"](qv)) - np.diag([p["m"], p["Ix"], p["Iy"], p["Iz"]])).max() < 1e-15
        assert np.abs(dm(d["Gb"](qv)) - [-p["m"] * p["g"] * math.cos(qv[3]) * math.cos(qv[4]), 0, 0, 0]).max() < 1e-14
        assert np.abs(np.array(d["Bb"](qv)) - np.diag([-1, p["l"], p["l"], 1])).max() < 1e-15
        Vb = np.array(d["Vb"](qv, nv))
        assert np.abs(Vb[0]).max() < 1e-15 and np.abs(Vb[:, 0]).max() < 1e-15
        rates = nv[1:]
        assert np.abs(Vb[1:, 1:] @ rates - np.cross(rates, I @ rates)).max() < 1e-15
    # the hover thrust: tau = Bb^-1 Gb at rest (the partial linearisation (62) with a = 0)
    tau = np.linalg.solve(np.array(d["Bb"](np.zeros(6))), dm(d["Gb"](np.zeros(6))))
    assert tau[0] == pytest.approx(4.58951, abs=5e-6) and np.abs(tau[1:]).max() == 0


def test_rotor_gyroscopic_term_is_settable_and_skew():
    p = dict(flyer_params(), omega_r=100.0)
    full = full_model("x4_flyer", p)
    qv, qd = random_q(1)[0], RNG.normal(size=6)
    Vm = np.array(full["Vm"](qv, qd))
    assert np.abs(Vm + Vm.T).max() == 0 and Vm[3, 4] == pytest.approx(p["Iz"] * qd[5] + p["Jr"] * 100.0)
    model = get_model("x4_flyer_dynamic", omega_r=100.0)
    assert model.params["omega_r"] == 100.0


def test_auv_constants_and_degenerate_model():
    """Check 10: m0 = 4.2851 kg, added mass 2.1426 kg, m = 6.4277 kg, I = 1.7140e-2 kg m^2 for
    rho = 1023, r = 0.1; Mb = diag(m, I, I, I), Gb = 0, Bb = diag(1, 1, l, l)."""
    c = auv_constants(1023.0, 0.1)
    assert c["m0"] == pytest.approx(4.2851, abs=5e-5) and c["added_mass"] == pytest.approx(2.1426, abs=5e-5)
    assert c["m"] == pytest.approx(6.4277, abs=5e-5)
    # 2/5 m0 r^2 = 1.714053e-2: "1.7140e-2" is its value truncated, not rounded (1.7141e-2)
    assert c["inertia"] == pytest.approx(1.7140e-2, abs=1e-6)
    model = get_model("x4_auv_dynamic")
    p = model.params
    assert (p["rho"], p["radius"], p["inertia"]) == (1023.0, 0.1, 1.714e-2)
    d = degenerate_model("x4_auv", p)
    for qv in random_q(20):
        assert np.abs(np.array(d["Mb"](qv)) - np.diag([c["m"], *[p["inertia"]] * 3])).max() < 1e-14
        assert np.abs(dm(d["Gb"](qv))).max() == 0
        assert np.abs(np.array(d["Bb"](qv)) - np.diag([1, 1, p["l"], p["l"]])).max() < 1e-15


def test_dynamic_models_and_rotor_map():
    """The (q, nu) models: q' = S nu and nu' from the degenerate model; the standard rotor map."""
    model = get_model("x4_flyer_dynamic")
    assert model.nx == 10 and model.nu == 4 and model.inputs == ("T", "f_phi", "f_theta", "tau_psi")
    x = np.r_[0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    hover = [model.params["m"] * model.params["g"], 0, 0, 0]
    assert np.abs(dm(model.f(0, x, hover))).max() < 1e-15  # hover is an equilibrium
    # T = b sum Omega^2; equal rotor speeds give no moments
    tau = dm(rotor_map(2.9e-5, 1.1e-6)([400.0**2] * 4))
    assert tau[0] == pytest.approx(4 * 2.9e-5 * 400.0**2) and np.abs(tau[1:]).max() == 0
    with pytest.raises(ValueError, match="model.params.m"):
        get_model("x4_flyer_dynamic", m=-1.0)


def test_chained_model_accepts_a_chain_of_length_one():
    """The (6, 4) chained form of [Watanabe 2009] eq. (26) has a free z6' = v4: a chain of length 1."""
    m = get_model("chained", chains=[2, 2, 1])
    assert m.states == ("x1", "x2_1", "x2_2", "x3_1", "x3_2", "x4_1")
    v = dm(m.f(0, [1, 2, 3, 4, 5, 6], [1, 2, 3, 4]))
    assert v.tolist() == [1, 3, 2, 5, 3, 4]
    with pytest.raises(ValueError, match="model.chains"):
        get_model("chained", chains=[2, 0])
    with pytest.raises(ValueError, match="at least one >= 2"):
        get_model("chained", chains=[1, 1])


def test_physical_plant_state_on_the_singular_set_is_exit_2(tmp_path):
    """A problem posed on the (6, 4) chained form with the flyer as its [physical] plant: an
    initial plant state on the singular set is bad input naming the field and the chart."""
    import subprocess
    import sys
    f = tmp_path / "x4_chained.toml"
    f.write_text('[model]\nkind = "chained"\nparams = { chains = [2, 2, 1] }\n[physical]\nkind = "x4_flyer"\n'
                 '[horizon]\ntf = 6.0\n[boundary]\nphysical_x0 = [1.5, 1.5, -2.0, "pi/2", 0.3, 0.3]\n'
                 '[cost]\nQ = [1, 1, 1, 1, 1, 1]\nR = [1, 1, 1, 1]\n', encoding="utf-8")
    out = subprocess.run([sys.executable, "-m", "ocp_chained.cli", "show", str(f)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "boundary.physical_x0" in out.stderr and "chart |phi|, |theta| < pi/2" in out.stderr
    ok = f.read_text().replace('"pi/2"', '"pi/10"')
    f.write_text(ok)
    good = subprocess.run([sys.executable, "-m", "ocp_chained.cli", "show", str(f)], capture_output=True,
                          text=True, timeout=120)
    assert good.returncode == 0, good.stderr
