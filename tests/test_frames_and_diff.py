"""Issue 29: DataFrames of results, saved results that plot like live ones, paper-ready
figures (SVG / PDF) and tables (comparison.tex), and ``ocp-chained diff`` of two runs."""
import base64
import json
import re
import shutil
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

import ocp_chained as oc
from ocp_chained.cli import main
from ocp_chained.compare import write_comparison
from ocp_chained.gramians import ucc_for_report
from ocp_chained.notebook import comparison_latex, latex_escape
from ocp_chained.report import figures as report_figures
from ocp_chained.report.figures import _png

from helpers import HTMLTags

pd = pytest.importorskip("pandas")

CAR = {"horizon.tf": 6.0, "mesh.N": 60}


@pytest.fixture(scope="module")
def car():
    return oc.load_problem("car_tracking", CAR)


@pytest.fixture(scope="module")
def comp(car):
    return oc.compare(car, ["sfso", "ofso"], n_points=301, checks=False)


@pytest.fixture(scope="module")
def saved_folder(comp, car, tmp_path_factory):
    """The comparison written as a report writes it (with the controllability report)."""
    folder = tmp_path_factory.mktemp("saved")
    write_comparison(comp, folder, ucc=ucc_for_report(car))
    return folder


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """Two small real sweeps of car_tracking (3 points), the second with other cost weights."""
    out = []
    for k, sets in enumerate(({}, {"cost.R": [10, 10]})):
        p = oc.load_problem("car_tracking", {**CAR, **sets})
        out.append(oc.sweep(p, {"boundary.x0[0]": "linspace(-3,-1,3)"}, laws=["sfso"], workers=1,
                            out=tmp_path_factory.mktemp(f"sweep{k}")))
    return out


# -- DataFrames -----------------------------------------------------------------------------------
def _same(frame_value, json_value):
    if json_value is None:
        return frame_value is None or (isinstance(frame_value, float) and np.isnan(frame_value))
    return frame_value == json_value


def test_comparison_frame_equals_comparison_json(comp, saved_folder):
    data = json.loads((saved_folder / "comparison.json").read_text())
    df = comp.to_frame()
    assert list(df.index) == list(data["laws"]) and df.index.name == "law"
    for col in ("status", "cost", "gap", "residue_l2", "final_error", "peak_input"):
        assert col in df.columns
    for name, entry in data["laws"].items():
        for col in df.columns:
            assert _same(df.loc[name, col], entry.get(col)), (name, col)
    assert df["cost"].dtype == float and df.loc["sfso", "cost"] == data["laws"]["sfso"]["cost"]
    assert set(df.attrs["units"]) == set(df.columns) == set(df.attrs["descriptions"])
    assert df.attrs["units"]["gap"] == "1" and df.attrs["units"]["status_time"] == "time"
    assert df.attrs["optimal"]["cost"] == data["optimal"]["cost"]
    saved = oc.Comparison.from_json(saved_folder)
    pd.testing.assert_frame_equal(saved.to_frame(), df)


def test_solution_frame(comp, car):
    opt = comp.optimal
    df = opt.to_frame(car)
    states, inputs = list(car.state_names), list(car.input_names)
    assert list(df.columns) == ["t", *states, *inputs, *(f"lam_{n}" for n in states)]
    assert np.array_equal(df["t"].to_numpy(), opt.t)
    assert np.array_equal(df[states[2]].to_numpy(), opt.x[:, 2])
    assert np.array_equal(df[inputs[1]].to_numpy(), opt.u[:, 1])
    assert np.array_equal(df[f"lam_{states[0]}"].to_numpy(), opt.lam[:, 0])
    assert df.attrs["units"]["t"] == "time" and df.attrs["units"][inputs[0]] == "input"
    assert list(opt.to_frame().columns)[:3] == ["t", "x1", "x2"]
    with pytest.raises(ValueError, match="problem"):
        opt.to_frame(oc.load_problem("ppr_tracking"))
    with pytest.raises(TypeError, match="problem"):
        opt.to_frame("car_tracking")


def test_missing_pandas_names_the_extra(comp, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` raises ImportError
    with pytest.raises(ImportError) as info:
        comp.to_frame()
    text = str(info.value)
    assert "\n" not in text and 'pip install "ocp_chained[pandas]"' in text
    with pytest.raises(ImportError, match=r"ocp_chained\[pandas\]"):
        comp.optimal.to_frame()


def test_pandas_is_imported_inside_the_methods_only():
    code = "import sys, ocp_chained, ocp_chained.notebook, ocp_chained.sweep; print('pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_sweep_frame_html_and_plot(sweeps):
    sweep = oc.Sweep.read(sweeps[0].path)  # read back from its folder
    df = sweep.to_frame()
    rows = list(sweep.rows())
    assert list(df.columns) == list(rows[0]) == list(sweep.meta["columns"])
    assert len(df) == sweep.n_points == 3
    for row, (_, frame_row) in zip(rows, df.iterrows()):
        assert float(row["sfso.cost"]) == frame_row["sfso.cost"]
        assert row["sfso.status"] == frame_row["sfso.status"]
        assert float(row["boundary.x0[0]"]) == frame_row["boundary.x0[0]"]
    assert df.attrs["descriptions"] == sweep.meta["columns"]
    assert df.attrs["units"]["sfso.gap"] == "1" and df.attrs["units"]["boundary.x0[0]"] == "problem units"
    page = sweep._repr_html_()
    assert "car_tracking" in page and "3 ok" in page and HTMLTags(page).tags.count("tr") == 3
    fig = sweep.plot("sweep_line")
    assert isinstance(fig, Figure)
    line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "sfso")
    assert np.allclose(line.get_ydata(), df["sfso.gap"].to_numpy())
    assert isinstance(sweep.plot("sweep_histogram"), Figure)
    with pytest.raises(ValueError, match="sweep_optimum"):
        sweep.plot("errors")
    unfinished = oc.Sweep(sweep.path, {**sweep.meta, "complete": False, "points_done": 1}, 0, 0.0)
    with pytest.raises(ValueError, match="not finished"):
        unfinished.to_frame()
    assert "1 done, not finished" in unfinished._repr_html_()


def test_sweep_frame_of_a_3x3_grid(tmp_path):
    """A 3 x 3 product grid: 9 rows, in point order, the swept values and the law's numbers of
    sweep.npz exactly."""
    p = oc.load_problem("car_tracking", CAR)
    sweep = oc.sweep(p, {"boundary.x0[0]": "linspace(-3,-1,3)", "boundary.x0[1]": "[-1.5,-1,-0.5]"},
                     laws=["sfso"], optimum=False, workers=1, out=tmp_path / "grid")
    df = sweep.to_frame()
    arrays = sweep.arrays()
    assert len(df) == 9 and list(df["point"]) == list(range(9))
    for column in ("boundary.x0[0]", "boundary.x0[1]", "sfso.cost", "sfso.final_error"):
        assert np.array_equal(df[column].to_numpy(dtype=float), arrays[column])
    assert sorted(set(zip(df["boundary.x0[0]"], df["boundary.x0[1]"]))) == \
        sorted((a, b) for a in (-3.0, -2.0, -1.0) for b in (-1.5, -1.0, -0.5))


# -- saved comparisons plot like live ones ---------------------------------------------------------
def test_saved_comparison_plots_every_figure_of_the_live_one(comp, car, saved_folder, monkeypatch):
    compare_module = sys.modules["ocp_chained.compare"]  # (ocp_chained.compare is also the function)
    saved = oc.Comparison.from_json(saved_folder)
    keys = ["errors", "controls", "residue", "cost", "path", "observer", "riccati", "ucc"]
    live = {key: _png(comp.plot(key)) for key in keys}
    # the saved comparison recomputes nothing: no solver, no Riccati, no physical map, no Gramian
    for name in ("figure_arrays", "riccati_eigenvalues"):
        monkeypatch.setattr(compare_module, name, lambda *a, **k: pytest.fail("recomputed"))
    monkeypatch.setattr("ocp_chained.gramians.ucc_for_report", lambda *a, **k: pytest.fail("recomputed"))
    monkeypatch.setattr("ocp_chained.analysis.physical_path", lambda *a, **k: pytest.fail("recomputed"))
    monkeypatch.setattr("ocp_chained.analysis.running_cost_history", lambda *a, **k: pytest.fail("recomputed"))
    for key in keys:
        assert _png(saved.plot(key)) == live[key], key
    with pytest.raises(ValueError, match="ppr_motion"):
        saved.plot("ppr_motion")
    assert "<table>" in saved._repr_html_()


def test_saved_ppr_comparison_plots_its_mechanical_figures(tmp_path):
    p = oc.load_problem("ppr_tracking", {"mesh.N": 40})
    comp = oc.compare(p, ["backstepping"], n_points=401, checks=False)
    write_comparison(comp, tmp_path)
    saved = oc.Comparison.from_json(tmp_path)
    for key in ("ppr_motion", "ppr_mechanical", "ppr_chained", "errors"):
        assert _png(saved.plot(key)) == _png(comp.plot(key)), key


def test_saved_comparison_without_figure_data(comp, tmp_path):
    write_comparison(comp, tmp_path / "new")
    older = tmp_path / "old"  # the files as written before the figures' data was saved (no manifest
    older.mkdir()            # here: one that does not match its files is refused as damaged)
    with np.load(tmp_path / "new" / "comparison.npz") as f:
        old = {k: f[k] for k in f.files if not k.startswith("plot.")}
    np.savez(older / "comparison.npz", **old)
    shutil.copy(tmp_path / "new" / "comparison.json", older / "comparison.json")
    with pytest.raises(ValueError, match="no figure data"):
        oc.Comparison.from_json(older).plot("errors")


# -- SVG and PDF figures ----------------------------------------------------------------------------
def _count_lines(monkeypatch):
    """Count every Line2D drawn, by (renderer kind, figure number, axes number)."""
    counts = Counter()
    real = Line2D.draw
    order = {}

    def draw(self, renderer):  # every line: data, ticks, grid, legend handles
        kind = type(getattr(renderer, "_renderer", renderer)).__name__
        fig = self.get_figure(root=True) if hasattr(self, "get_figure") else self.figure
        axes = fig.axes.index(self.axes) if self.axes in fig.axes else -1
        if self.get_visible():
            counts[(kind, order.setdefault(id(fig), (len(order), fig))[0], axes)] += 1
        return real(self, renderer)

    monkeypatch.setattr(Line2D, "draw", draw)
    monkeypatch.setattr(report_figures, "forked", lambda calls, workers=None: [c() for c in calls])
    return counts


def _per_figure(counts, kind):
    out = {}
    for (k, fig, ax), n in counts.items():
        if k == kind:
            out.setdefault(fig, {})[ax] = n
    return out


@pytest.mark.parametrize("fmt, vector_renderer", [("svg", "RendererSVG"), ("pdf", "RendererPdf")])
def test_vector_figures_show_the_same_lines_as_the_png(comp, tmp_path, monkeypatch, fmt, vector_renderer):
    counts = _count_lines(monkeypatch)
    page = oc.report(comp, tmp_path, figure_format=fmt).read_text()
    png, vector = _per_figure(counts, "RendererAgg"), _per_figure(counts, vector_renderer)
    assert len(png) >= 8 and png == vector  # every figure, every axes: the same number of lines
    files = sorted(tmp_path.glob(f"figure*.{fmt}"))
    assert len(files) == len(png) and not list(tmp_path.glob("figure*.png"))
    images = HTMLTags(page).images()
    assert len(images) == len(files)
    if fmt == "svg":  # the page embeds the SVGs; each has one <g id="line2d_..."> per line drawn
        assert all(src.startswith("data:image/svg+xml;base64,") for src in images)
        for k, (src, path) in enumerate(zip(images, files)):
            text = path.read_text()
            assert base64.b64decode(src.split(",", 1)[1]).decode() == text
            assert len(re.findall(r'<g id="line2d_\d+"', text)) == sum(png[k].values()), path.name
    else:  # PDFs beside the page, which shows PNGs
        assert all(src.startswith("data:image/png;base64,") for src in images)
        assert all(path.read_bytes().startswith(b"%PDF") for path in files)


def test_cli_report_figure_format(tmp_path, capsys):
    code = main(["report", "car_tracking", "--laws", "sfso", "--set", "mesh.N=60", "--set", "horizon.tf=6",
                 "--no-checks", "--quiet",
                 "--figure-format", "svg", "--out", str(tmp_path / "r")])
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "r").iterdir())
    assert "comparison.tex" in names and any(n.endswith("_errors.svg") for n in names)
    assert not any(n.endswith(".png") for n in names)
    capsys.readouterr()
    assert main(["report", "car_tracking", "--figure-format", "eps"]) == 2
    assert "--figure-format" in capsys.readouterr().err
    with pytest.raises(ValueError, match="figure_format"):
        with report_figures.figure_format("jpg"):
            pass


# -- comparison.tex ---------------------------------------------------------------------------------
def _rows(tex):
    lines = tex.strip().splitlines()
    return lines, [ln for ln in lines if ln.endswith(r"\\")]


def test_comparison_tex_structure_and_numbers(saved_folder):
    data = json.loads((saved_folder / "comparison.json").read_text())
    tex = (saved_folder / "comparison.tex").read_text()
    assert tex == comparison_latex(data)
    lines, rows = _rows(tex)
    spec = re.fullmatch(r"\\begin\{tabular\}\{(l+r+)\}", lines[1]).group(1)
    assert lines[2:5:2] == [r"\toprule", r"\midrule"] and lines[-2:] == [r"\bottomrule", r"\end{tabular}"]
    assert lines.index(r"\toprule") < lines.index(r"\midrule") < lines.index(r"\bottomrule")
    header = rows[0][:-2].split(" & ")
    assert header[:2] == ["law", "status"] and len(header) == len(spec)
    assert all(len(r[:-2].split(" & ")) == len(spec) for r in rows)
    by_name = {r.split(" & ")[0]: r[:-2].split(" & ") for r in rows[1:]}
    assert set(by_name) == {"optimum", "sfso", "ofso"}
    keys = {"$J$": "cost", "$J/J^{*}-1$": "gap", r"$\|x(t_f)\|$": "final_error", r"$\max\|u\|$": "peak_input"}
    for name, entry in data["laws"].items():
        assert by_name[name][1] == entry["status"]
        for col, key in keys.items():
            cell = by_name[name][header.index(col)]
            m = re.fullmatch(r"\$(.+)\\times10\^\{(-?\d+)\}\$", cell)
            value = float(m.group(1)) * 10 ** int(m.group(2)) if m else float(cell)
            assert value == pytest.approx(entry[key], rel=5e-6)  # six significant digits
            assert len(re.sub(r"[^0-9]", "", (m.group(1) if m else cell)).lstrip("0")) <= 6
    assert float(by_name["optimum"][2]) == pytest.approx(data["optimal"]["cost"], rel=5e-6)


def test_comparison_tex_escapes_and_compiles(tmp_path):
    nasty = "a_b&c%d$e#f{g}h~i^j\\k"
    summary = {"problem": "p_1", "optimal": {"cost": 2.0, "status": "optimal"},
               "laws": {nasty: {"status": "diverged", "status_time": 1.5, "cost": 1.2345678e-7, "gap": None},
                        "plain": {"status": "ok", "cost": 3.0, "gap": 0.5}}}
    tex = comparison_latex(summary)
    escaped = latex_escape(nasty)
    assert escaped == r"a\_b\&c\%d\$e\#f\{g\}h\textasciitilde{}i\textasciicircum{}j\textbackslash{}k"
    row = next(r for r in _rows(tex)[1] if r.startswith(escaped))
    assert row == escaped + r" & diverged at t = 1.5 & $1.23457\times10^{-7}$ & --- \\"
    with pytest.raises(TypeError, match="summary"):
        comparison_latex([1])
    with pytest.raises(ValueError, match="digits"):
        comparison_latex(summary, digits=0)
    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex is not installed: the structure is checked, the compilation is not")
    (tmp_path / "t.tex").write_text("\\documentclass{article}\\usepackage{booktabs}\\begin{document}\n"
                                    f"\\input{{table.tex}}\n\\end{{document}}\n")
    (tmp_path / "table.tex").write_text(tex)
    run = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "t.tex"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout[-2000:]


# -- ocp-chained diff -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_cars(tmp_path_factory, comp):
    """Two car_tracking comparisons that differ in the weights sfso uses (sfso has no parameters
    of its own: it is built from the problem's cost.Q and cost.R)."""
    a, b = tmp_path_factory.mktemp("car_a"), tmp_path_factory.mktemp("car_b")
    write_comparison(comp, a)
    other = oc.compare(oc.load_problem("car_tracking", {**CAR, "cost.R": [10, 10]}), ["sfso", "ofso"],
                       n_points=301, checks=False)
    write_comparison(other, b)
    return a, b


def test_diff_of_two_comparisons(two_cars, tmp_path, capsys):
    a, b = two_cars
    code = main(["diff", str(a), str(b), "--out", str(tmp_path / "d")])
    out = capsys.readouterr().out
    assert code == 0
    ja, jb = (json.loads((f / "comparison.json").read_text()) for f in (a, b))
    written = json.loads((tmp_path / "d" / "diff.json").read_text())
    rows = {r["name"]: r for r in written["laws"]}
    for name in ("sfso", "ofso"):
        assert rows[name]["cost_delta"] == jb["laws"][name]["cost"] - ja["laws"][name]["cost"]
        assert rows[name]["gap_delta"] == jb["laws"][name]["gap"] - ja["laws"][name]["gap"]
        assert rows[name]["cost_delta"] != 0
        line = next(ln for ln in out.splitlines() if ln.split()[:1] == [name])
        assert f"{rows[name]['cost_delta']:+.6g}" in line and f"{rows[name]['gap_delta']:+.6g}" in line
        assert line.split()[-1] == "ok"
    assert written["optimum"]["cost_delta"] == jb["optimal"]["cost"] - ja["optimal"]["cost"]
    page = (tmp_path / "d" / "diff.html").read_text()
    tags = HTMLTags(page)
    assert "script" not in tags.tags and "http" not in page.split("<body>", 1)[1]
    assert len(tags.images()) == 3 and all(s.startswith("data:image/png;base64,") for s in tags.images())
    assert oc.io.verify_result(tmp_path / "d")["files"].keys() == {"diff.html", "diff.json"}


def test_diff_overlays_both_runs(two_cars):
    from ocp_chained.diff import diff_runs
    from ocp_chained.report.diff import _series_figure, _trajectory_laws
    d = diff_runs(*two_cars)
    fig = _series_figure(d.runs, "x", ["a", "b", "c", "d"], "t", {"sfso": "C0", "ofso": "C1"},
                         render=lambda f: f)
    lines = {ln.get_label(): ln for ln in fig.axes[1].get_lines()}
    assert set(lines) == {f"{n} ({r})" for n in ("optimum", "sfso", "ofso") for r in "AB"}
    assert lines["sfso (A)"].get_linestyle() == "-" and lines["sfso (B)"].get_linestyle() == "--"
    assert _trajectory_laws(d.runs[1]) == ["sfso", "ofso"]
    assert d.law("sfso").cost_delta == d.runs[1].cost("sfso") - d.runs[0].cost("sfso")
    with pytest.raises(ValueError, match="name"):
        d.law("nope")


def test_diff_refuses_two_problems(two_cars, tmp_path, capsys):
    p = oc.load_problem("ppr_tracking", {"mesh.N": 40})
    write_comparison(oc.compare(p, ["backstepping"], n_points=201, checks=False), tmp_path / "ppr")
    a = two_cars[0]
    assert main(["diff", str(a), str(tmp_path / "ppr"), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "problem" in err[0] and "ppr_tracking" in err[0]
    assert not (tmp_path / "d").exists()  # refused before the folder is made
    assert main(["diff", str(a), str(tmp_path / "ppr"), "--force", "--out", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "diff.html").exists()
    capsys.readouterr()
    assert main(["diff", str(a), str(tmp_path / "ppr"), "--out", str(a)]) == 2  # never into a run
    assert "--out" in capsys.readouterr().err and not (a / "diff.html").exists()
    assert main(["diff", str(a), str(tmp_path), "--out", str(tmp_path / "d")]) == 2  # neither kind of folder
    assert "RUN_B" in capsys.readouterr().err


def test_diff_of_two_sweeps(sweeps, tmp_path, capsys):
    a, b = sweeps
    assert main(["diff", str(a.path), str(b.path), "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    ga, gb = a.to_frame()["sfso.gap"], b.to_frame()["sfso.gap"]
    written = json.loads((tmp_path / "d" / "diff.json").read_text())
    row = written["laws"][0]
    assert row["name"] == "sfso" and row["gap_delta"] == pytest.approx(gb.median() - ga.median(), abs=0)
    assert row["status_a"] == "3 ok" and "sfso" in out
    page = (tmp_path / "d" / "diff.html").read_text()
    assert len(HTMLTags(page).images()) == 1
    with pytest.raises(ValueError, match="RUN_B"):
        from ocp_chained.diff import diff_runs
        diff_runs(a.path, tmp_path / "nothing")
    with pytest.raises(TypeError, match="force"):
        diff_runs(a.path, b.path, force="yes")


def test_sweep_page_in_svg(sweeps, tmp_path, capsys):
    out = tmp_path / "page"
    assert main(["report", str(sweeps[0].path), "--figure-format", "svg", "--out", str(out), "--quiet"]) == 0
    svgs = sorted(out.glob("figure*.svg"))
    assert [p.stem.split("_", 1)[1] for p in svgs] == ["sweep_line", "sweep_optimum", "sweep_histogram"]
    assert not list(out.glob("*.png"))
    images = HTMLTags((out / "sweep.html").read_text()).images()
    assert len(images) == 3 and all(src.startswith("data:image/svg+xml;base64,") for src in images)
