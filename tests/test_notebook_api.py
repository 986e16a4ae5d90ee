"""The notebook API: HTML tables, figures one at a time, and saved comparisons read back."""
import html.parser
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

import ocp_chained as oc
from ocp_chained.compare import write_comparison


class _Cells(html.parser.HTMLParser):
    """The text of every table cell, and whether tags are balanced."""

    def __init__(self, text):
        super().__init__()
        self.cells, self.open, self._in = [], [], False
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.open.append(tag)
        if tag in ("td", "th"):
            self._in, self.cells = True, self.cells + [""]

    def handle_endtag(self, tag):
        assert self.open.pop() == tag
        self._in = False

    def handle_data(self, data):
        if self._in:
            self.cells[-1] += data


@pytest.fixture(scope="module")
def comp():
    p = oc.load_problem("car_tracking", {"horizon.tf": 6.0, "mesh.N": 60})
    return oc.compare(p, ["sfso", "ofso"], n_points=301, checks=False)


def test_comparison_html(comp):
    page = _Cells(comp._repr_html_())
    assert page.open == []
    s = comp.summary()
    for name in ("sfso", "ofso"):
        row = page.cells[page.cells.index(name):]
        assert row[2] == "ok"
        assert float(row[3]) == pytest.approx(s["laws"][name]["cost"], rel=1e-5)
        assert float(row[4]) == pytest.approx(s["laws"][name]["gap"], rel=1e-5)
    assert f"{s['optimal']['cost']:.12g}" in comp._repr_html_()


def test_solution_html_and_plot(comp):
    opt = comp.optimal
    page = _Cells(opt._repr_html_())
    assert page.open == []
    assert page.cells[page.cells.index("cost J*") + 1] == f"{opt.cost:.12g}"
    assert page.cells[page.cells.index("status") + 1] == opt.status
    fig = opt.plot("states", comp.problem)
    assert isinstance(fig, Figure)
    axes = [a for a in fig.axes if a.get_visible()]
    assert [a.get_ylabel() for a in axes] == list(comp.problem.state_names)
    line = axes[2].get_lines()[0]  # the optimum alone, as drawn
    assert np.array_equal(line.get_xdata(), opt.t) and np.array_equal(line.get_ydata(), opt.x[:, 2])
    fig = opt.plot("controls")
    assert [a.get_ylabel() for a in fig.axes] == ["u1", "u2"]
    with pytest.raises(ValueError, match="kind"):
        opt.plot("costates")


def test_comparison_plot_one_figure_at_a_time(comp):
    import matplotlib.pyplot as plt
    before = plt.get_fignums()
    fig = comp.plot("cost")
    assert isinstance(fig, Figure)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    assert set(lines) == {"optimum", "sfso", "ofso"}
    tr = comp.laws["sfso"].trajectory
    assert np.array_equal(lines["sfso"].get_ydata(), tr.running_cost)
    assert lines["sfso"].get_ydata()[-1] == pytest.approx(comp.laws["sfso"].metrics.cost, rel=1e-9)
    obs = comp.plot("observer")
    assert [ln.get_label() for ln in obs.axes[0].get_lines()] == ["ofso"]
    assert isinstance(comp.plot("path"), Figure)
    with pytest.raises(ValueError, match="ppr_motion"):
        comp.plot("ppr_motion")  # a PPR figure: not one of a car problem's
    assert plt.get_fignums() == before  # no pyplot figure was opened


def test_report_figures_unchanged_by_the_split(comp):
    """The report's PNGs are ``render(figure)`` of the same drawing."""
    from ocp_chained.report.figures import _png, build_figures, riccati_eigenvalues
    eigen = riccati_eigenvalues(comp)
    figs = {f.key: f.png for f in build_figures(comp, eigen)}
    assert figs["errors"] == _png(comp.plot("errors"))
    assert figs["riccati"] == _png(comp.plot("riccati"))


def test_round_trip_through_the_result_folder(comp, tmp_path):
    write_comparison(comp, tmp_path)
    d = comp.to_dict()
    assert d == json.loads((tmp_path / "comparison.json").read_text())
    saved = oc.Comparison.from_json(tmp_path / "comparison.json")
    assert isinstance(saved, oc.SavedComparison)
    assert saved.to_dict() == d
    assert oc.Comparison.from_json(tmp_path).to_dict() == d  # the folder works too
    assert saved.problem == comp.problem.name
    assert saved.cost() == comp.optimal.cost
    assert saved.cost("sfso") == comp.laws["sfso"].metrics.cost
    assert saved.gap("ofso") == comp.laws["ofso"].metrics.gap
    tr = saved.trajectory("ofso")
    assert np.array_equal(tr["xhat"], comp.laws["ofso"].trajectory.xhat)
    assert np.array_equal(saved.trajectory("optimal")["lam"], comp.optimal.lam)
    assert saved._repr_html_() == comp._repr_html_()
    # read-only: copies out, frozen arrays
    saved.laws["sfso"]["cost"] = 0.0
    assert saved.cost("sfso") == comp.laws["sfso"].metrics.cost
    with pytest.raises(ValueError):
        tr["x"][0, 0] = 1.0
    with pytest.raises(AttributeError):
        saved.path = tmp_path


def test_saved_comparison_bad_input(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        oc.Comparison.from_json(tmp_path / "none.json")
    bad = tmp_path / "comparison.json"
    bad.write_text("{ not json")
    with pytest.raises(ValueError, match="not a JSON file"):
        oc.Comparison.from_json(bad)
    bad.write_text('{"problem": "p", "laws": {}}')
    with pytest.raises(ValueError, match="'optimal'"):
        oc.Comparison.from_json(bad)
    bad.write_text('{"problem": "p", "optimal": {"cost": 1.0}, "laws": {"a": {"cost": 2.0}}}')
    saved = oc.Comparison.from_json(bad)
    with pytest.raises(ValueError, match="'b' is not in this comparison"):
        saved.cost("b")
    with pytest.raises(ValueError, match="absent"):
        saved.trajectory("a")
