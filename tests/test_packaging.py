"""Built-in problems and presets are found from a wheel install too, and CI runs the README's test command."""
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_problems_and_presets(tmp_path):
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                            "-q", "-w", str(tmp_path / "dist"), str(ROOT)],
                           capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert build.returncode == 0, build.stderr
    wheel = next((tmp_path / "dist").glob("ocp_chained-*.whl"))
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path / "site")
    for stem in ("car_tracking", "chained_steering", "double_integrator_lqr", "ppr_tracking"):
        assert f"ocp_chained/problems/{stem}.toml" in names
    for stem in ("default", "accurate", "fast"):
        assert f"ocp_chained/solvers/{stem}.toml" in names
    # Import the package from the unpacked wheel only (not the source tree) and resolve built-ins.
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"))
    code = ("import ocp_chained, ocp_chained.resources as r; "
            "assert ocp_chained.__file__.startswith(%r), ocp_chained.__file__; "
            "print(r.builtin_names('problems'), r.builtin_names('solvers')); "
            "print(ocp_chained.load_problem('car_tracking').nx)") % str(tmp_path / "site")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "car_tracking" in run.stdout and "default" in run.stdout and run.stdout.strip().endswith("4")


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```(?:bash|sh)?\n(.*?)```", text, re.S).group(1)
    return [line.strip() for line in block.splitlines() if line.strip() and not line.startswith("#")]


def test_readme_starts_with_two_setup_commands_and_ci_runs_the_second():
    commands = _readme_commands()
    assert len(commands) == 2
    assert "ocp-chained" in commands[0] and "pytest" in commands[1]
    # .ci/run runs both lines verbatim, in a fresh clone with nothing beside it
    ci = (ROOT / ".ci" / "run").read_text()
    lines = [line.strip() for line in ci.splitlines()]
    assert commands[0] in lines and commands[1] in lines
    assert lines.index(commands[1]) > lines.index(commands[0]) > lines.index(next(x for x in lines if "git clone" in x))
