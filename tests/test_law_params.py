"""Law parameters from problem files and the CLI: [laws.NAME], --law-set, list --laws (issue 17 item 2)."""
import json

import pytest

import ocp_chained as oc
from ocp_chained import cli
from ocp_chained.laws import law_parameters, make_law
from ocp_chained.simulate import simulate

PPR = ["ppr_tracking", "--laws", "backstepping", "--no-checks", "--quiet", "--set", "horizon.tf=6",
       "--set", "mesh.N=200"]


def test_a_problem_file_table_changes_the_law_exactly_as_make_law_does(tmp_path, capsys):
    text = oc.resources.builtin_path("problems", "ppr_tracking").read_text()
    (tmp_path / "tuned.toml").write_text(text + "\n[laws.backstepping]\nk1 = 9.0\nc3 = 6.0\n")
    code = cli.main(["compare", str(tmp_path / "tuned.toml"), *PPR[1:], "--out", str(tmp_path / "a")])
    assert code in (0, 3), capsys.readouterr().err
    entry = json.loads((tmp_path / "a" / "comparison.json").read_text())["laws"]["backstepping"]
    assert entry["params"]["k1"] == 9.0 and entry["params"]["c3"] == 6.0 and entry["params"]["c1"] == 2.0
    p = oc.load_problem("ppr_tracking", {"horizon.tf": 6})
    direct = simulate(p, make_law("backstepping", p, k1=9.0, c3=6.0))
    assert entry["cost"] == pytest.approx(direct.cost, rel=1e-12)
    default = simulate(p, make_law("backstepping", p))
    assert abs(entry["cost"] - default.cost) > 1e-6 * default.cost  # the table did change the law
    # --law-set is the same table from the command line
    code = cli.main(["compare", *PPR, "--law-set", "backstepping.k1=9", "--law-set", "backstepping.c3=6",
                     "--out", str(tmp_path / "b")])
    assert code in (0, 3)
    again = json.loads((tmp_path / "b" / "comparison.json").read_text())["laws"]["backstepping"]
    assert again["cost"] == entry["cost"]


@pytest.mark.parametrize("sets,field", [
    (["--law-set", "backstepping.k9=1"], "laws.backstepping.k9: unknown parameter of law 'backstepping'; "
                                         "expected one of ['c1', 'c2', 'c3', 'c4', 'd1', 'd2', 'k1', 'k2']"),
    (["--law-set", "backstepping.k1=\"stiff\""], "laws.backstepping.k1: expected a value like the default"),
    (["--law-set", "backstepping.k1=-1"], "laws.backstepping.k1: expected a positive"),
    (["--law-set", "k1=3"], "--law-set k1: expected LAW.PARAMETER=VALUE"),
    (["--set", "laws.magic.k=1"], "laws.magic: unknown law"),
    (["--set", "laws.backstepping=3"], "laws: expected tables [laws.NAME]"),
])
def test_bad_law_parameters_exit_2_naming_the_key(sets, field, tmp_path, capsys):
    code = cli.main(["compare", *PPR, *sets, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"ocp-chained: error: {field}"), err
    assert not (tmp_path / "comparison.json").exists()


def test_a_pole_request_that_is_not_real_negative_exits_2(tmp_path, capsys):
    code = cli.main(["compare", "x4_flyer_sigma", "--laws", "sigma_chained", "--no-checks", "--quiet",
                     "--law-set", "sigma_chained.poles=[-1, -2, 3, -4, -5]", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("ocp-chained: error: laws.sigma_chained.poles:")


def test_list_laws_prints_every_parameter(capsys):
    assert cli.main(["list", "--laws"]) == 0
    out = capsys.readouterr().out
    for name in ("backstepping", "sfso", "sigma_chained", "st_observer"):
        assert f"{name}: " in out
    assert "    k1 = 4.0    float, default 4 and 2 sqrt(2): Gains of (24), positive" in out
    assert [p.name for p in law_parameters("backstepping")] == ["k1", "k2", "c1", "c2", "c3", "c4", "d1", "d2"]
    assert "riccati" not in {p.name for p in law_parameters("sfno")}  # handed over by the comparison
