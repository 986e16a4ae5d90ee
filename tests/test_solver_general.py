"""The collocation solver as a general optimal-control tool (issue 13).

Textbook problems with known optima (free final time, state bounds, partly free final
states, boundary layers), the general problem format (targets, Lagrange and Mayer terms,
terminal and path constraints, given meshes, Ipopt options), the honest status and the
certificate's numbers. Every optimum is checked against a closed form derived here.
"""
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

import ocp_chained as oc
from ocp_chained.optimal.mesh import refine_mesh
from ocp_chained.problem import ProblemError

import helpers


def run_cli(*args, cwd):
    proc = subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


# -- closed forms -----------------------------------------------------------------------
def hypersensitive_limit(x0=1.5, xf=1.0):
    """J* as tf -> inf: the value of leaving x0 (V) plus the cost of arriving at xf (W).

    HJB of x' = -x^3 + u, L = (x^2 + u^2)/2 on the stable manifold: V' = -x^3 + x sqrt(x^4 + 1),
    V = (x^2 sqrt(x^4 + 1) + asinh(x^2) - x^4)/4; time reversal gives W' = x^3 + x sqrt(x^4 + 1).
    """
    def part(x, sign):
        return (x * x * math.sqrt(x ** 4 + 1) + math.asinh(x * x) + sign * x ** 4) / 4
    return part(x0, -1) + part(xf, +1)


def cycloid_time(xf=2.0, yf=1.0, g=9.81):
    """Least time along the cycloid x = a (phi - sin phi), y = a (1 - cos phi) through (xf, yf)."""
    phi = brentq(lambda f: (f - math.sin(f)) / (1 - math.cos(f)) - xf / yf, 0.1, 2 * math.pi - 0.1)
    a = yf / (1 - math.cos(phi))
    return phi * math.sqrt(a / g)


def test_the_hypersensitive_file_states_its_formulas_value():
    """problems/hypersensitive.toml quotes J* with the digits its own formula gives."""
    from ocp_chained.resources import builtin_path

    text = builtin_path("problems", "hypersensitive").read_text()
    stated = re.search(r"J\* = ([0-9.]+?)\.\.\.", text).group(1)
    assert len(stated) >= 12 and abs(float(stated) - hypersensitive_limit()) < 10.0 ** -(len(stated) - 2)


def test_closed_forms_are_what_the_literature_says():
    assert hypersensitive_limit() == pytest.approx(1.3308, abs=5e-5)
    # the cycloid through (2, 1) dips below y = 1 (phi > pi) and its time beats the straight line
    straight = math.sqrt(2 * math.hypot(2, 1) ** 2 / (9.81 * 1 / math.hypot(2, 1)))
    assert cycloid_time() < straight


# -- the five textbook problems, accurate preset ----------------------------------------
@pytest.fixture(scope="module")
def accurate():
    out = {}
    for name in ("bryson_denham", "bryson_denham_bounded", "min_time_double_integrator",
                 "brachistochrone", "hypersensitive", "double_integrator_partial"):
        out[name] = oc.solve_optimal(oc.load_problem(name), solver="accurate")
    return out


@pytest.mark.parametrize("name,exact", [
    ("bryson_denham", 2.0), ("bryson_denham_bounded", 4.0), ("min_time_double_integrator", 2.0),
    ("brachistochrone", cycloid_time()), ("hypersensitive", hypersensitive_limit()),
    ("double_integrator_partial", 1.5)])
def test_known_optimum_to_1e8(accurate, name, exact, record_property):
    sol = accurate[name]
    rel = abs(sol.cost - exact) / exact
    helpers.record(record_property, f"{name}_relative_error", rel)
    assert sol.status == "optimal" and sol.converged
    assert rel <= 1e-8
    assert sol.mesh_error["estimate"] <= sol.mesh_error["tolerance"] == 1e-9


def test_minimum_time_switch(accurate):
    """T* = 2, switching at t = 1 where the switching function lam_v (u = -sign lam_v) vanishes."""
    sol = accurate["min_time_double_integrator"]
    assert sol.tf == pytest.approx(2.0, rel=1e-8, abs=0)
    lam_v = sol.lam[:, 1]
    k = int(np.flatnonzero(np.diff(np.sign(lam_v)) != 0)[0])
    t_switch = sol.t[k] - lam_v[k] * (sol.t[k + 1] - sol.t[k]) / (lam_v[k + 1] - lam_v[k])
    assert t_switch == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.abs(sol.u) <= 1.0)  # every reported control, t0 included, within |u| <= 1
    assert sol.pmp["free_time_transversality"] <= 1e-6  # H(T) = -1


def test_bounded_bryson_denham_certificate(accurate):
    sol = accurate["bryson_denham_bounded"]
    assert np.max(sol.x[:, 0]) <= 1 / 9  # never above the bound at any reported point
    assert sol.mesh_error["bound_violation"] <= 1e-11  # Ipopt's raw point, before the projection
    # the constrained arc [1/3, 2/3] is found and excluded; off it the costate equation holds
    (a, b), = sol.pmp["constrained_arcs"]
    assert a <= 1 / 3 <= 1 / 3 + 0.02 and 2 / 3 - 0.02 <= 2 / 3 <= b
    assert sol.pmp["costate_residual_max"] <= 1e-6


def test_brachistochrone_free_time_certificate(accurate):
    sol = accurate["brachistochrone"]
    assert sol.pmp["free_time_transversality"] <= 1e-6  # H(T) = -1 for J = T
    assert sol.pmp["hamiltonian_relative_spread"] <= 1e-6  # autonomous: H constant
    assert sol.pmp["transversality"] <= 1e-8  # lam_v(T) = 0 (final speed free)
    np.testing.assert_allclose(sol.x[-1, :2], [2.0, 1.0], atol=1e-12)


def test_partly_free_final_state(accurate):
    sol = accurate["double_integrator_partial"]
    t = sol.t
    np.testing.assert_allclose(sol.u[:, 0], 3 * (1 - t), atol=1e-7)  # u* = 3 (1 - t)
    assert sol.lam_mesh[-1, 1] == pytest.approx(0.0, abs=1e-9)  # lam_v(1) = 0


def test_hypersensitive_refinement_within_2000_intervals(accurate):
    sol = accurate["hypersensitive"]
    assert sol.mesh["N"] <= 2000 and len(sol.refinement) >= 2
    assert sol.refinement[0]["status"] == "mesh_unresolved" and sol.refinement[-1]["status"] == "optimal"
    assert [r["N"] for r in sol.refinement][-1] == sol.mesh["N"]


# -- honest status ------------------------------------------------------------------------
def test_hypersensitive_default_preset_is_mesh_unresolved(tmp_path):
    code, out, err = run_cli("solve", "hypersensitive", "--quiet", "--out", str(tmp_path), cwd=tmp_path)
    assert code == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ocp-chained: mesh_unresolved: the mesh error estimate")
    assert "Warning" not in err and "x 3.36" not in out
    data = json.loads((tmp_path / "solution.json").read_text())
    assert data["status"] == "mesh_unresolved" and data["ipopt_status"] == "Solve_Succeeded"
    assert data["mesh_error"]["estimate"] > data["mesh_error"]["tolerance"] == 1e-6
    # the indirect check fails honestly: a status and a reason, no numbers
    assert data["indirect"]["status"] == "failed" and "cost_rel_diff" not in data["indirect"]
    assert data["convergence"]["observed_order"] is None or 0.5 <= data["convergence"]["observed_order"] <= 6


def test_refine_flag_resolves_it(tmp_path):
    code, out, err = run_cli("solve", "hypersensitive", "--refine", "--no-checks", "--out",
                             str(tmp_path), cwd=tmp_path)
    assert code == 0, err
    data = json.loads((tmp_path / "solution.json").read_text())
    assert data["status"] == "optimal" and len(data["refinement"]) >= 2
    assert "mesh round 1" in err  # progress lines on stderr
    # the default preset's tolerance 1e-6 bounds the states between collocation points; the
    # cost comes out to the same order (1.4e-6 relative measured), not better
    assert abs(data["cost"] - hypersensitive_limit()) / hypersensitive_limit() <= 1e-5


def test_observed_order_only_when_asymptotic():
    sol = oc.solve_optimal(oc.load_problem("bryson_denham"), convergence=True)
    conv = sol.convergence  # u = -2 is exact on any mesh: the differences are round-off
    assert conv["observed_order"] is None and conv["order_verdict"] == "round-off"


def test_bound_relaxation_enters_the_estimate():
    p = oc.load_problem("bryson_denham_bounded")
    sol = oc.solve_optimal(p, ipopt={"bound_relax_factor": 1e-4, "constr_viol_tol": 1e-4,
                                     "honor_original_bounds": "no"})
    assert sol.settings["ipopt"]["bound_relax_factor"] == 1e-4
    v = sol.mesh_error["bound_violation"]
    assert v > 0 and sol.mesh_error["estimate"] >= v / (1 + np.max(np.abs(sol.x)))
    exact = oc.solve_optimal(p)  # default: no relaxation, bounds hold at every reported point
    assert exact.mesh_error["bound_violation"] <= 1e-11 and np.max(exact.x[:, 0]) <= 1 / 9


# -- the general problem format -----------------------------------------------------------
LQR = "double_integrator_lqr"


def test_target_about_x_ref_is_a_shift():
    """With a constant target on the position, J(x0; x_ref) = J(x0 - x_ref; 0) (the shift commutes)."""
    base = {"cost.terminal": "none"}
    shifted = oc.solve_optimal(oc.load_problem(LQR, {**base, "boundary.x0": [1.0 - 0.7, 0.0]}))
    target = oc.solve_optimal(oc.load_problem(LQR, {**base, "cost.x_ref": [0.7, 0]}))
    assert target.status == shifted.status == "optimal"
    assert target.cost == pytest.approx(shifted.cost, rel=1e-10)
    np.testing.assert_allclose(target.x[:, 0] - 0.7, shifted.x[:, 0], atol=1e-9)


def test_time_varying_u_ref_and_lagrange_and_mayer_match_the_quadratic_form():
    p0 = oc.load_problem(LQR)
    ref = oc.solve_optimal(p0)
    # the same cost written as Lagrange and Mayer expressions
    same = oc.load_problem(LQR, {"cost.Q": [0, 0], "cost.R": [0.25], "cost.terminal": "none",
                                 "cost.lagrange": "0.5*(p^2 + 0.1*w^2) + 0.125*a^2",
                                 "cost.mayer": "p^2 + 0.5*p*w + 0.5*w^2"})
    sol = oc.solve_optimal(same)
    assert not same.is_classic and sol.indirect is None
    assert sol.cost == pytest.approx(ref.cost, rel=1e-10)
    np.testing.assert_allclose(sol.lam_mesh, ref.lam_mesh, atol=1e-8)  # terminal costate from the Mayer term
    # u_ref(t) as an expression: with u = u_ref(t) + v the problem is the LQR in v of the
    # dynamics w' = v + 0.3 sin(t), posed independently here; the two NLPs map point by point
    tracked = oc.solve_optimal(oc.load_problem(LQR, {"cost.u_ref": ["0.3*sin(t)"]}))
    shifted = oc.solve_optimal(oc.load_problem(LQR, {"model.dynamics": ["w", "a + 0.3*sin(t)"]}))
    assert tracked.status == shifted.status == "optimal" and not tracked.pmp["autonomous"]
    assert tracked.cost == pytest.approx(shifted.cost, rel=1e-9)
    np.testing.assert_allclose(tracked.u[1:, 0] - 0.3 * np.sin(tracked.t[1:]), shifted.u[1:, 0], atol=1e-7)


def test_terminal_constraint_equals_fixed_component():
    a = oc.solve_optimal(oc.load_problem("double_integrator_partial"))
    b = oc.solve_optimal(oc.load_problem("double_integrator_partial",
                                         {"boundary.xf": ["free", "free"], "boundary.terminal": ["x - 1"]}))
    assert b.status == "optimal" and b.cost == pytest.approx(1.5, rel=1e-9)
    assert b.cost == pytest.approx(a.cost, rel=1e-10)
    assert b.pmp["transversality"] <= 1e-8  # lam(T) = nu dh/dx on both (free) components


def test_path_constraint_equals_state_bound():
    p = oc.load_problem("bryson_denham", {"constraints.path": ["x - 1/9"], "constraints.names": ["ceiling"]})
    assert p.path_names == ("ceiling",)
    sol = oc.solve_optimal(p)
    bound = oc.solve_optimal(oc.load_problem("bryson_denham_bounded"))
    assert sol.status == "optimal"
    assert sol.cost == pytest.approx(bound.cost, rel=1e-9) and sol.cost == pytest.approx(4.0, rel=1e-7)
    assert np.max(sol.x[:, 0]) <= 1 / 9 + 1e-12 and sol.pmp["constrained_arcs"]


def test_given_grid_and_grid_file(tmp_path):
    grid = (np.linspace(0, 1, 81) ** 1.5).tolist()
    sol = oc.solve_optimal(oc.load_problem(LQR, {"mesh.grid": grid}))
    ref = oc.solve_optimal(oc.load_problem(LQR))
    assert sol.mesh["N"] == 80 and sol.cost == pytest.approx(ref.cost, rel=1e-8)
    np.testing.assert_allclose(sol.mesh_points, 5.0 * np.array(grid), rtol=1e-14)
    (tmp_path / "grid.txt").write_text("\n".join(f"{s:.17g}" for s in grid))
    text = oc.resources.builtin_path("problems", LQR).read_text() + '\n[mesh]\ngrid_file = "grid.txt"\n'
    (tmp_path / "p.toml").write_text(text)
    from_file = oc.solve_optimal(oc.load_problem(tmp_path / "p.toml"))
    assert from_file.cost == sol.cost


def test_problem_ipopt_table_and_cli_option(tmp_path):
    p = oc.load_problem(LQR, {"ipopt": {"mu_strategy": "adaptive"}})
    assert p.ipopt == {"mu_strategy": "adaptive"}
    assert oc.solve_optimal(p).settings["ipopt"] == {"mu_strategy": "adaptive"}
    code, out, err = run_cli("solve", LQR, "--ipopt", "max_cpu_time=100", "--quiet", "--no-checks",
                             "--out", str(tmp_path), cwd=tmp_path)
    assert code == 0, err
    assert json.loads((tmp_path / "solution.json").read_text())["solver"]["ipopt"] == {"max_cpu_time": 100}


def test_refine_mesh_splits_and_merges():
    mesh = np.linspace(0, 1, 5)
    new = refine_mesh(mesh, np.array([1e-2, 1e-12, 1e-12, 5e-7]), tol=1e-6, degree=3, max_intervals=100)
    # (1e-2/1e-6)^(1/4) = 10 parts for the first, the two quiet ones merged, the last kept
    assert new.size - 1 == 10 + 1 + 1
    np.testing.assert_allclose(new[:11], np.linspace(0, 0.25, 11))
    assert refine_mesh(mesh, np.full(4, 1.0), tol=1e-6, degree=3, max_intervals=20) is None


# -- bad input: exit 2, one line naming the field ----------------------------------------
BAD = [
    ("min_time_double_integrator", ["horizon.tf_bounds=null"], "horizon.tf_bounds"),
    ("bryson_denham", ["horizon.tf=\"free\""], "horizon.tf_bounds"),
    ("min_time_double_integrator", ["horizon.tf_bounds=[3, 2]"], "horizon.tf_bounds"),
    ("min_time_double_integrator", ["horizon.tf_guess=20"], "horizon.tf_guess"),
    ("bryson_denham", ["cost.time=1"], "cost.time"),
    ("bryson_denham", ["constraints.path=[\"x - ceiling\"]"], "constraints.path[0]"),
    ("bryson_denham", ["cost.R=[0]"], "cost.R"),
    ("bryson_denham", ["boundary.xf=[0, \"open\"]"], "boundary.xf[1]"),
    ("bryson_denham", ["cost.lagrange=\"u^2 + speed\""], "cost.lagrange"),
    ("bryson_denham", ["cost.mayer=\"u\""], "cost.mayer"),
    ("bryson_denham", ["boundary.terminal=[\"x + z\"]"], "boundary.terminal[0]"),
    ("bryson_denham", ["cost.x_ref=[0]"], "cost.x_ref"),
    ("bryson_denham", ["mesh.grid=[0, 0.6, 0.5, 1]"], "mesh.grid"),
    ("bryson_denham", ["mesh.grid_file=\"nowhere.txt\""], "mesh.grid_file"),
    ("bryson_denham", ["mesh.tolerance=-1"], "mesh.tolerance"),
    ("bryson_denham", ["ipopt.no_such_option=1"], "ipopt.no_such_option"),
    ("bryson_denham", ["ipopt.mu_strategy=\"sometimes\""], "ipopt.mu_strategy"),
    ("bryson_denham", ["ipopt.linear_solver=\"ma57\""], "ipopt.linear_solver"),
    ("car_tracking", ["horizon.tf=\"free\"", "horizon.tf_bounds=[1, 2]"], "horizon.tf"),
    ("car_tracking", ["cost.lagrange=\"x1e^2\""], "cost.lagrange"),
]


@pytest.mark.parametrize("name,sets,field", BAD, ids=[b[2] + "/" + b[1][0][:18] for b in BAD])
def test_bad_input_exits_2_naming_the_field(tmp_path, name, sets, field):
    args = ["solve", name, "--quiet", "--no-checks", "--out", str(tmp_path)]
    for item in sets:
        args += ["--set", item]
    code, out, err = run_cli(*args, cwd=tmp_path)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ocp-chained: error: {field}:"), err
    assert not (tmp_path / "solution.json").exists()


def test_bad_cli_ipopt_option(tmp_path):
    code, _, err = run_cli("solve", "bryson_denham", "--ipopt", "tol=abc", "--out", str(tmp_path), cwd=tmp_path)
    assert code == 2 and err.strip().startswith("ocp-chained: error: ipopt.tol:")
    assert len(err.strip().splitlines()) == 1


def test_problem_errors_in_the_api():
    with pytest.raises(ProblemError, match=r"^horizon.tf_bounds: expected \[lo, hi\]"):
        oc.load_problem("min_time_double_integrator", {"horizon.tf_bounds": [0.0, 1.0]})
    with pytest.raises(ProblemError, match="^cost.R: must be positive definite unless every input is bounded"):
        oc.load_problem("bryson_denham", {"cost.R": [0.0]})
    ok = oc.load_problem("bryson_denham", {"cost.R": [0.0], "bounds.u_min": [-10], "bounds.u_max": [10]})
    assert ok.R[0, 0] == 0.0


@pytest.mark.parametrize("name", ["brachistochrone", "min_time_double_integrator", "bryson_denham_bounded",
                                  "double_integrator_partial"])
def test_resolved_problem_round_trips(name):
    """What `show` prints (free time, free components, inf bounds, guess) loads back to the same problem."""
    p = oc.load_problem(name)
    again = oc.load_problem(json.loads(p.to_json()))
    assert again.to_json() == p.to_json()
    assert again.free_time == p.free_time and np.array_equal(np.isnan(again.xf), np.isnan(p.xf))


def test_infinite_bounds_only_mean_no_bound():
    p = oc.load_problem("bryson_denham", {"bounds.x_max": ["1/9", "inf"], "bounds.u_min": ["-inf"]})
    assert p.x_max[1] == math.inf and p.u_min[0] == -math.inf
    with pytest.raises(ProblemError, match=r"^bounds.u_min: an infinite bound means"):
        oc.load_problem("bryson_denham", {"bounds.u_min": ["inf"]})
    with pytest.raises(ProblemError, match=r"^bounds.x_max: an infinite bound means"):
        oc.load_problem("bryson_denham", {"bounds.x_max": ["-inf", 1]})


def test_terminal_weight_with_partly_fixed_final_state():
    """x(1) = 1 fixed, v(1) free with 1/2 s v(1)^2: PMP makes u linear, u = a + b t; the best
    (a, b) on a/2 + b/6 = 1 (x(1) = 1) is a 1-D quadratic minimisation done here by hand."""
    s = 2.0
    # J(b) with a = 2 - b/3: 1/2 (a^2 + a b + b^2/3) + s/2 (a + b/2)^2, quadratic in b
    def J(b):
        a = 2 - b / 3
        return 0.5 * (a * a + a * b + b * b / 3) + 0.5 * s * (a + b / 2) ** 2
    c1, c2 = (J(1.0) - J(-1.0)) / 2, (J(1.0) + J(-1.0)) / 2 - J(0.0)  # J = J(0) + c1 b + c2 b^2
    b_star = -c1 / (2 * c2)
    exact = J(b_star)
    p = oc.load_problem("double_integrator_partial", {"cost.terminal": [0.0, s]})
    sol = oc.solve_optimal(p)
    assert sol.status == "optimal" and sol.cost == pytest.approx(exact, rel=1e-9)
    assert sol.pmp["transversality"] <= 1e-8  # lam_v(1) = s v(1)
