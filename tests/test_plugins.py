"""Plugins: the example package installs with pip, its model and law register through entry
points, `ocp-chained report` on its problem exits 0 with the law's closed-form cost; a
broken plugin only warns; a module named by a problem file needs --allow-module."""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "plugin_example"


def _run(args, *paths, cwd=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*map(str, paths), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory):
    """The example package installed by pip into a --target folder (no network)."""
    tmp = tmp_path_factory.mktemp("plugin")
    src = tmp / "src"
    shutil.copytree(EXAMPLE, src, ignore=shutil.ignore_patterns("report", "build", "*.egg-info"))
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--no-index", "--target", str(target), str(src)], check=True, capture_output=True)
    assert (target / "pendulum_plugin" / "laws.py").is_file()
    return target


def test_plugin_law_is_listed(plugin_dir):
    run = _run(["list"], plugin_dir)
    assert run.returncode == 0, run.stderr
    line = next(x for x in run.stdout.splitlines() if " computed_torque " in x)
    assert line.split()[0] == "law" and "example plugin" in line
    assert " sfno " in run.stdout  # the built-in laws stay
    assert "computed_torque" not in _run(["list"]).stdout  # not installed: not there


def _closed_form_cost(theta0=np.pi / 3, kp=9.0, kd=6.0, m=1.0, l=1.0, g=9.81, c=0.1, tf=5.0):
    """J of computed torque: theta'' = -kp theta - kd theta' is linear, critically damped
    (kd^2 = 4 kp, double root -a): theta = theta0 (1 + a t) e^{-a t}; J by quadrature."""
    a = kd / 2
    assert kd ** 2 == 4 * kp

    def lagrangian(t):
        th = theta0 * (1 + a * t) * np.exp(-a * t)
        om = -theta0 * a * a * t * np.exp(-a * t)
        tau = m * g * l * np.sin(th) + c * om + m * l * l * (-kp * th - kd * om)
        return 0.5 * (10 * th ** 2 + om ** 2 + 0.1 * tau ** 2)
    return quad(lagrangian, 0, tf, epsabs=1e-13, epsrel=1e-13, limit=200)[0]


def test_plugin_report(plugin_dir, tmp_path):
    out = tmp_path / "report"
    run = _run(["report", str(EXAMPLE / "pendulum_swing.toml"), "--out", str(out), "--quiet"], plugin_dir)
    assert run.returncode == 0, run.stderr
    assert (out / "report.html").stat().st_size > 10000
    comp = json.loads((out / "comparison.json").read_text())
    law = comp["laws"]["computed_torque"]
    assert law["status"] == "ok" and law["params"] == {"kp": 9.0, "kd": 6.0}  # [laws.computed_torque]
    assert law["cost"] == pytest.approx(_closed_form_cost(), rel=1e-6)
    J_opt = comp["optimal"]["cost"]
    assert 0 < J_opt < law["cost"]
    # the report kept with the example is this run's
    kept = json.loads((EXAMPLE / "report" / "comparison.json").read_text())
    assert kept["laws"]["computed_torque"]["cost"] == pytest.approx(law["cost"], rel=1e-9)
    assert kept["optimal"]["cost"] == pytest.approx(J_opt, rel=1e-6)


def test_plugin_law_exports_to_c(plugin_dir, tmp_path):
    run = _run(["export", str(EXAMPLE / "pendulum_swing.toml"), "--law", "computed_torque",
                "--out", str(tmp_path / "c")], plugin_dir)
    assert run.returncode == 0, run.stderr
    assert "int computed_torque_law_eval(double t, const double *x" in (tmp_path / "c" / "computed_torque.h").read_text()


def test_module_kind_needs_allow_module(plugin_dir):
    problem = str(EXAMPLE / "pendulum_module.toml")
    run = _run(["show", problem], plugin_dir)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "model.kind" in run.stderr and "--allow-module" in run.stderr
    run = _run(["show", problem, "--allow-module"], plugin_dir)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["model"]["kind"] == "pendulum_plugin.models:damped_pendulum"
    run = _run(["show", problem, "--allow-module", "--set", 'model.kind="no_such_pkg.mod:f"'], plugin_dir)
    assert run.returncode == 2 and "model.kind: cannot import 'no_such_pkg.mod'" in run.stderr


def test_broken_plugins_warn_and_the_rest_works(tmp_path):
    """A plugin that raises at import, one that is not callable and one that takes a built-in
    name each give a warning naming it; the workbench keeps working."""
    site = tmp_path / "site"
    info = site / "broken_plugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent("""\
        [ocp_chained.laws]
        broken = broken_plugin:law
        sfno = json:dumps

        [ocp_chained.models]
        not_callable = json:__name__
        """))
    (site / "broken_plugin.py").write_text("raise RuntimeError('plugin bug')\n")
    run = _run(["list"], site)
    assert run.returncode == 0, run.stderr
    assert "plugin 'broken' (broken_plugin:law" in run.stderr and "RuntimeError: plugin bug" in run.stderr
    assert "plugin 'sfno' (json:dumps" in run.stderr and "already registered" in run.stderr
    assert " sfno " in run.stdout and " backstepping " in run.stdout
    run = _run(["show", "car_tracking"], site)  # the model registry loads its plugins here
    assert run.returncode == 0 and "plugin 'not_callable'" in run.stderr and "not callable" in run.stderr
    assert json.loads(run.stdout)["model"]["kind"] == "chained"


def test_sweep_of_a_module_model_reaches_the_workers(plugin_dir, tmp_path):
    """--allow-module holds in the sweep's worker processes too (they build the problem again)."""
    problem = str(EXAMPLE / "pendulum_module.toml")
    args = ["sweep", problem, "--over", "boundary.x0[0]=linspace(0.8,1.0,2)", "--laws", "computed_torque",
            "--workers", "1", "--quiet"]
    assert _run([*args, "--out", str(tmp_path / "refused")], plugin_dir).returncode == 2
    run = _run([*args, "--allow-module", "--out", str(tmp_path / "s")], plugin_dir)
    assert run.returncode == 0, run.stderr
    rows = (tmp_path / "s" / "sweep.csv").read_text().splitlines()
    header, values = rows[0].split(","), [r.split(",") for r in rows[1:]]
    assert len(values) == 2
    assert [v[header.index("optimal.status")] for v in values] == ["optimal"] * 2
    assert [v[header.index("computed_torque.status")] for v in values] == ["ok"] * 2
