"""oc.compare and `ocp-chained compare`: the optimum and each law on the same problem (issues 5, 6)."""
import json
import subprocess
import sys

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.analysis import gap_time, running_cost_history
from ocp_chained.compare import write_comparison


@pytest.fixture(scope="module")
def car_comparison():
    return oc.compare(oc.load_problem("car_tracking"))


@pytest.fixture(scope="module")
def ppr_comparison():
    return oc.compare(oc.load_problem("ppr_tracking"), ["backstepping"])


def test_car_comparison_numbers(car_comparison):
    comp = car_comparison
    assert comp.optimal.status == "optimal"
    assert list(comp.laws) == ["sfso", "sfno", "ofso", "ofno"]
    J = comp.optimal.cost
    # J* from the refined-mesh and indirect certificates
    assert comp.optimal.convergence["relative_error_estimate"] < 1e-7
    assert comp.optimal.indirect["cost_rel_diff"] < 1e-6
    ref = {"sfso": 59.700, "sfno": 62.069, "ofso": 157.1, "ofno": 555.5}
    for name, res in comp.laws.items():
        m = res.metrics
        assert m.cost == pytest.approx(ref[name], rel=1e-2 if name.startswith("of") else 1e-3)
        assert m.gap == pytest.approx(m.cost / J - 1, rel=1e-14)
        assert m.cost > J  # the optimum is a lower bound for every law (same x0, horizon, cost)
        assert m.final_error < 1e-4
    assert comp.laws["sfno"].metrics.residue_l2 < comp.laws["sfso"].metrics.residue_l2 / 50


def test_optimum_bounds_law_costs_from_other_initial_state():
    p = oc.load_problem("car_tracking", {"boundary.x0": [1.0, 0.5, -0.5, 0.2], "horizon.tf": 30})
    comp = oc.compare(p, ["sfso", "sfno"], checks=False)
    for res in comp.laws.values():
        assert res.metrics.cost > comp.optimal.cost


def test_ppr_backstepping_comparison(ppr_comparison):
    comp = ppr_comparison
    m = comp.laws["backstepping"].metrics
    assert comp.optimal.status == "optimal"
    assert m.final_error < 1e-8
    assert m.cost == pytest.approx(8.50657, rel=1e-5)  # Simpson check of the closed loop: 8.50657
    assert m.cost > comp.optimal.cost and m.gap == pytest.approx(m.cost / comp.optimal.cost - 1)
    # the residue uses P of the DRE of the error system (4) linearised along the reference:
    # A has the chain's ones and A[5, 2] = u1d = -sin t, B[5, 0] = x2d = cos t (by hand here)
    for t in (0.3, 7.1, 22.4):
        A = np.zeros((6, 6))
        A[0, 1] = A[2, 3] = A[4, 5] = 1.0
        A[5, 2] = -np.sin(t)
        B = np.zeros((6, 2))
        B[1, 0] = B[3, 1] = 1.0
        B[5, 0] = np.cos(t)
        P, Pd = comp.riccati.P(t), comp.riccati.Pdot(t)
        dre = Pd + P @ A + A.T @ P - P @ B @ B.T @ P + np.eye(6)
        assert np.abs(dre).max() < 1e-7 * np.abs(P).max()
    assert m.residue_l2 > 0


def test_written_files_follow_the_contract(car_comparison, tmp_path):
    jpath, npath, tpath = write_comparison(car_comparison, tmp_path)
    assert tpath.read_text().startswith("% car\\_tracking")
    data = json.loads(jpath.read_text())
    assert data["problem"] == "car_tracking"
    assert set(data["optimal"]) >= {"cost", "status"}
    for name, entry in data["laws"].items():
        assert set(entry) >= {"cost", "gap", "residue_l2", "residue_max", "final_error"}
        m = car_comparison.laws[name].metrics
        assert entry["cost"] == m.cost and entry["gap"] == m.gap
    arrays = np.load(npath)
    assert arrays["sfso_x"].shape == car_comparison.laws["sfso"].trajectory.x.shape
    assert arrays["optimal_lam"].shape == car_comparison.optimal.lam.shape
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary files left behind


def test_gap_time_locates_the_excess_cost():
    t = np.linspace(0, 10, 1001)
    opt = np.minimum(t, 1.0)
    law = opt + np.where(t < 2, t / 2, 1.0)   # all of the excess by t = 2
    assert gap_time(t, law, t, opt, 0.9) == pytest.approx(1.8, abs=0.011)
    assert gap_time(t, opt, t, opt) is None
    p = oc.load_problem("double_integrator_lqr")
    tt = np.linspace(0, 1, 201)
    J = running_cost_history(p, tt, np.ones((201, 2)), np.ones((201, 1)))
    assert J[-1] == pytest.approx(0.5 * (1.1 + 0.5))


def test_warm_start_from_law_trajectory_cuts_iterations():
    p = oc.load_problem("car_tracking")
    base = oc.compare(p, ["sfso"], checks=False)
    warm = oc.compare(p, ["sfso"], checks=False, guess_law="sfso")
    assert warm.optimal.status == "optimal"
    assert warm.optimal.cost == pytest.approx(base.optimal.cost, rel=1e-9)
    assert warm.optimal.iterations < base.optimal.iterations
    assert warm.summary()["optimal"]["guess"] == "sfso"
    with pytest.raises(ValueError, match="--guess-law"):
        oc.compare(p, ["sfso"], checks=False, guess_law="ofno")


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_cli_compare_car(tmp_path):
    proc = run_cli("compare", "car_tracking", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert "J* = " in proc.stdout and all(name in proc.stdout for name in data["laws"])
    assert "optimum" in proc.stderr  # progress lines
    for entry in data["laws"].values():
        assert f"{100 * entry['gap']:+9.3f}%".strip() in proc.stdout


def test_cli_compare_ppr_backstepping(tmp_path):
    proc = run_cli("compare", "ppr_tracking", "--laws", "backstepping", "--quiet", "--no-checks",
                   "--out", str(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "comparison.json").read_text())
    law = data["laws"]["backstepping"]
    assert law["final_error"] < 1e-8
    assert law["gap"] == pytest.approx(law["cost"] / data["optimal"]["cost"] - 1, rel=1e-12)
    assert proc.stderr == ""


@pytest.mark.parametrize("args, text", [
    (["compare", "car_tracking", "--laws", "nope"], "unknown law"),
    (["compare", "car_tracking", "--laws", "backstepping"], "backstepping"),
    (["compare", "car_tracking", "--laws", ","], "--laws"),
])
def test_cli_compare_user_errors(tmp_path, args, text):
    proc = run_cli(*args, "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and text in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
