"""The ocp-chained CLI: list, show, --version, --help, and one-line errors with exit 2."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ocp_chained import cli

ROOT = Path(__file__).resolve().parents[1]


def run(*args, cwd=None):
    """Run the CLI in a subprocess (the way users do), returning (code, stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def test_list_shows_every_built_in_problem_and_preset():
    code, out, _ = run("list")
    assert code == 0
    rows = [line.split()[:2] for line in out.splitlines()]
    problems = sorted(name for kind, name in rows if kind == "problem")
    shipped = sorted(p.stem for p in (Path(__file__).parent.parent / "problems").glob("*.toml"))
    assert problems == shipped
    assert {"car_tracking", "chained_steering", "double_integrator_lqr", "ppr_tracking",
            "hypersensitive", "brachistochrone"} <= set(problems)
    assert {"default", "accurate", "fast"} <= {name for kind, name in rows if kind == "preset"}


def test_show_car_tracking():
    code, out, err = run("show", "car_tracking", "--set", "horizon.tf=10")
    assert code == 0, err
    data = json.loads(out)
    assert data["horizon"]["tf"] == 10 and data["cost"]["R"] == [[20.0, 0.0], [0.0, 20.0]]


def test_version_and_help_on_every_verb(capsys):
    code, out, _ = run("--version")
    assert code == 0 and out.startswith("ocp-chained ")
    parser = cli.build_parser()
    verbs = parser._subparsers._group_actions[0].choices
    for verb in verbs:
        code, out, _ = run(verb, "--help")
        assert code == 0 and "usage:" in out, verb


@pytest.mark.parametrize("args, field", [
    (["show", "no_such_problem"], "PROBLEM"),
    (["show", "car_tracking", "--set", "cost.R=[-1,20]"], "cost.R"),
    (["show", "car_tracking", "--set", "model.kind=\"bicycle\""], "model.kind"),
    (["show", "car_tracking", "--set", "nonsense"], "--set"),
    (["show", "car_tracking", "--set", "horizon.tf.x=1"], "horizon.tf"),
    (["frobnicate"], "invalid choice"),
    (["show", "missing.toml"], "PROBLEM"),
])
def test_user_errors_exit_2_with_one_line(args, field):
    code, out, err = run(*args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and field in lines[0], err


def test_hostile_dynamics_string_creates_nothing(tmp_path):
    target = tmp_path / "X"
    text = (ROOT / "problems" / "double_integrator_lqr.toml").read_text()
    text = text.replace('dynamics = ["w", "a"]',
                        f'dynamics = ["__import__(\'os\').system(\'touch {target}\')", "a"]')
    path = tmp_path / "hostile.toml"
    path.write_text(text)
    code, _, err = run("show", str(path), cwd=tmp_path)
    assert code == 2 and "model.dynamics[0]" in err and len(err.strip().splitlines()) == 1
    assert not target.exists() and not (tmp_path / "X").exists()


def test_invalid_toml_is_a_user_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[model\nkind = 1")
    code, _, err = run("show", str(path))
    assert code == 2 and "not valid TOML" in err


def test_console_script_is_installed():
    exe = Path(sys.executable).with_name("ocp-chained")
    if not exe.exists():
        pytest.skip("console script not on this interpreter's bin path")
    proc = subprocess.run([str(exe), "list"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "car_tracking" in proc.stdout


def test_every_subcommand_help_ends_with_an_example(capsys):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"list", "show", "solve", "compare", "report"} <= set(sub.choices)
    for name in sub.choices:
        with pytest.raises(SystemExit):
            cli.main([name, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        assert name in cli.EXAMPLES and out.endswith(f"example: {cli.EXAMPLES[name]}")
        assert cli.EXAMPLES[name].startswith(f"ocp-chained {name} ")


def test_the_table_shows_no_residue_where_it_means_nothing(tmp_path, capsys):
    """unicycle_direct's nominal linearisation is not controllable: the residue columns say n/a
    and one line says why (they showed 1e11 before); car_tracking's keep their numbers."""
    assert cli.main(["compare", "unicycle_direct", "--laws", "scaling_unicycle", "--quiet", "--no-checks",
                     "--out", str(tmp_path / "u")]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.strip().startswith("scaling_unicycle"))
    assert row.split()[3:5] == ["n/a", "n/a"]
    assert "residue n/a: the nominal linearisation is not controllable" in out
    assert cli.main(["compare", "car_tracking", "--laws", "sfso", "--quiet", "--no-checks",
                     "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.strip().startswith("sfso"))
    assert "n/a" not in row and float(row.split()[3]) > 0 and "residue n/a" not in out
