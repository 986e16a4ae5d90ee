"""``ocp-chained solve``: result files (the contract of docs/design.md), exit codes, progress output."""
import json
import math
import os

import numpy as np
import pytest

from ocp_chained import cli
from ocp_chained.io import atomic_write_json, atomic_write_npz, verify_result

STEER = ["chained_steering", "--set", "boundary.xf=[0,1,0]", "--set", "mesh.N=50"]


def run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_writes_the_contract_files(tmp_path, capsys):
    code, out, err = run(["solve", *STEER, "--out", str(tmp_path), "--quiet"], capsys)
    assert code == 0, err
    data = json.loads((tmp_path / "solution.json").read_text())
    for key in ("problem", "status", "cost", "iterations", "build_time_s", "solve_time_s", "mesh", "pmp"):
        assert key in data
    assert data["problem"] == "chained_steering" and data["status"] == "optimal"
    assert data["mesh"] == {"N": 50, "degree": 3, "scheme": "radau"}
    assert set(data["pmp"]) >= {"hamiltonian_spread", "stationarity_max", "costate_residual_max"}
    assert abs(data["cost"] - 2 * math.pi) / (2 * math.pi) < 1e-8
    assert data["iterations"] > 0 and data["build_time_s"] > 0 and data["solve_time_s"] > 0
    assert data["convergence"]["N"] == [13, 25, 50] and data["convergence"]["levels"] == "coarser"
    assert data["indirect"]["status"] == "converged"
    arrays = np.load(tmp_path / "solution.npz")
    m = 50 * 3 + 1
    assert arrays["t"].shape == (m,) and arrays["x"].shape == (m, 3)
    assert arrays["u"].shape == (m, 2) and arrays["lam"].shape == (m, 3)
    np.testing.assert_allclose(arrays["x"][-1], [0, 1, 0], atol=1e-9)
    assert "inf_pr" not in out and "EXIT:" not in out  # --quiet: no iteration lines
    assert "optimal" in out and "solution.json" in out
    # the run's files, its manifest and the folder's lock; no temporary files left
    assert sorted(os.listdir(tmp_path)) == [".ocp-chained.lock", "manifest.json", "solution.json", "solution.npz"]
    assert set(verify_result(tmp_path)["files"]) == {"solution.json", "solution.npz"}


def test_progress_lines_unless_quiet(tmp_path, capsys):
    code, out, _ = run(["solve", "double_integrator_lqr", "--set", "mesh.N=40", "--no-checks",
                        "--out", str(tmp_path)], capsys)
    assert code == 0
    assert "iter" in out and "inf_pr" in out
    data = json.loads((tmp_path / "solution.json").read_text())
    assert data["convergence"] is None and data["indirect"] is None


def test_solver_preset_by_name_and_path(tmp_path, capsys):
    code, _, _ = run(["solve", *STEER, "--solver", "fast", "--no-checks", "--quiet",
                      "--out", str(tmp_path)], capsys)
    assert code == 0
    data = json.loads((tmp_path / "solution.json").read_text())
    assert data["mesh"] == {"N": 50, "degree": 2, "scheme": "radau"}  # problem's N over preset's
    assert data["solver"]["name"] == "fast" and data["solver"]["tol"] == 1e-7
    preset = tmp_path / "mine.toml"
    preset.write_text('[mesh]\nscheme = "legendre"\ndegree = 2\nN = 10\nrefine = true\ntolerance = 1e-7\n'
                      '[ipopt]\ntol = 1e-10\nmax_iter = 100\nprint_level = 0\nlinear_solver = "mumps"\n'
                      'mu_strategy = "adaptive"\n')
    code, _, _ = run(["solve", "double_integrator_lqr", "--solver", str(preset), "--no-checks",
                      "--quiet", "--out", str(tmp_path / "b")], capsys)
    assert code == 0
    data = json.loads((tmp_path / "b" / "solution.json").read_text())
    assert data["mesh"]["scheme"] == "legendre" and data["solver"]["ipopt"] == {"mu_strategy": "adaptive"}
    # N = 10 is too coarse for 1e-7: the preset's refinement took over
    rounds = data["refinement"]
    assert rounds[0]["N"] == 10 and rounds[0]["status"] == "mesh_unresolved"
    assert rounds[-1]["status"] == "optimal" and data["mesh_error"]["estimate"] <= 1e-7


def test_not_converged_exits_3_and_still_writes(tmp_path, capsys):
    code, out, _ = run(["solve", "chained_steering", "--set", "boundary.xf=[0,1,0]",
                        "--set", "bounds.u_max=[0.01,0.01]", "--set", "bounds.u_min=[-0.01,-0.01]",
                        "--set", "mesh.N=50", "--quiet", "--out", str(tmp_path)], capsys)
    assert code == 3
    data = json.loads((tmp_path / "solution.json").read_text())
    assert data["status"] != "optimal" and data["status"] in out
    assert data["convergence"] is None and data["indirect"] is None
    assert np.load(tmp_path / "solution.npz")["x"].shape[1] == 3


@pytest.mark.parametrize("argv,needle", [
    (["solve", "chained_steering", "--solver", "nosuch"], "solver"),
    (["solve", "chained_steering", "--set", "mesh.degree=12"], "mesh.degree"),
    (["solve", "chained_steering", "--set", "horizon.tff=3"], "horizon.tff"),
    (["solve", "nosuchproblem"], "PROBLEM"),
    (["solve", "chained_steering", "--bogus"], "--bogus"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, argv, needle):
    code, out, err = run([*argv, "--out", str(tmp_path)], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert not (tmp_path / "solution.json").exists()


def test_atomic_writes_replace_and_leave_no_temporaries(tmp_path):
    target = tmp_path / "r.json"
    atomic_write_json(target, {"a": 1, "nan": float("nan"), "arr": np.arange(3)})
    assert json.loads(target.read_text()) == {"a": 1, "nan": None, "arr": [0, 1, 2]}
    atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 2}
    atomic_write_npz(tmp_path / "r.npz", t=np.linspace(0, 1, 5))
    assert np.load(tmp_path / "r.npz")["t"].shape == (5,)
    with pytest.raises(TypeError):
        atomic_write_json(target, {"bad": object()})
    assert json.loads(target.read_text()) == {"a": 2}  # the old file survives a failed write
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "r.npz"]
