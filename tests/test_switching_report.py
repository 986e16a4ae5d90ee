"""Comparison and report of the [Xi 2003] problems: the optimum with the true plant (the
clairvoyant benchmark), the robust laws' price, the out-of-box warning, the robustness grid."""
import json
import re

import pytest

import ocp_chained as oc
from ocp_chained import cli


@pytest.fixture(scope="module")
def direct():
    return oc.compare(oc.load_problem("unicycle_direct"))


def test_direct_comparison_optimum_is_certified(direct):
    o = direct.optimal
    assert o.status == "optimal"
    conv = o.convergence
    assert conv["relative_error_estimate"] < 1e-6          # the estimated error of J*, relative
    assert abs(conv["cost"][-1] - conv["cost"][-2]) / conv["cost"][-1] < 1e-6  # N/2 and N agree
    assert o.indirect["status"] == "converged" and o.indirect["cost_rel_diff"] < 1e-6
    assert o.pmp["stationarity_max"] < 1e-8 and o.pmp["hamiltonian_relative_spread"] < 1e-5
    assert o.cost == pytest.approx(1.6527347, rel=1e-6)


def test_direct_comparison_laws(direct):
    s = direct.summary()
    assert s["warnings"] == [] and "not controllable" in s["residue_note"]
    law = s["laws"]["scaling_unicycle"]
    assert law["switch_times"] == []
    assert law["final_error"] == pytest.approx(4.2e-7, rel=0.05)
    assert law["peak_input"] == pytest.approx(1.23e3, rel=0.01)
    assert law["cost"] > direct.optimal.cost and law["gap"] == pytest.approx(law["cost"] / direct.optimal.cost - 1)
    assert law["cost"] / direct.optimal.cost > 100         # the price of not knowing p*
    assert s["laws"]["scaling_switching"]["cost"] > law["cost"]


def test_out_of_box_plant_warns_in_the_comparison(tmp_path):
    code = cli.main(["compare", "unicycle_switching", "--set", "model.params.p1=2.5", "--laws",
                     "scaling_unicycle", "--no-checks", "--quiet", "--out", str(tmp_path)])
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert code == 0
    assert data["warnings"] == ["the law's guarantee does not cover p* = (p1* = 2.5, p2* = 0.7): "
                                "p1* = 2.5 lies outside uncertainty.p1 = [0.5, 2]"]
    assert data["laws"]["scaling_unicycle"]["switch_times"] == [0.125]


def test_switching_report_cli(tmp_path, record_property):
    code = cli.main(["report", "unicycle_switching", "--quiet", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert data["optimal"]["status"] == "optimal"
    assert data["optimal"]["convergence"]["relative_error_estimate"] < 1e-6
    assert data["optimal"]["cost"] == pytest.approx(2.5697497, rel=1e-6)
    law = data["laws"]["scaling_unicycle"]
    assert law["switch_times"] == [0.125] and law["peak_input"] == pytest.approx(9.74e3, rel=0.01)
    page = (tmp_path / "report.html").read_text()
    text = re.sub(r"<[^>]+>", "", page)
    ratio = law["cost"] / data["optimal"]["cost"]
    assert f"spends {ratio:.3g} × the optimal cost" in text
    assert "every point converges" in text and "the worst point is p1* = 1.85, p2* = 0.5" in text
    assert "The residue columns are not shown" in text and "n/a" in text
    for key in ("plants", "lyapunov", "plane", "inputs_log", "robustness"):
        assert f'id="fig-{key}"' in page
    assert sorted(p.name for p in tmp_path.glob("figure*_robustness.png"))
