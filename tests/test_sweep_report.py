"""The sweep page (issue 14, item 6): sweep folders written by hand to the sweep format, so
these tests do not depend on the engine's speed; one end-to-end test on a small real sweep."""
import base64
import csv
import hashlib
import json
import re
import shlex

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.cli import build_parser, main, parse_sets
from ocp_chained.report.sweep import read_sweep, reproduce_command, sweep_report
from ocp_chained.sweep.runner import LAW_FIELDS, OPTIMAL_FIELDS as OPT_FIELDS  # the engine's columns

import browser
from helpers import HTMLTags

SECTIONS = ["summary", "laws", "figures", "worst", "notes"]
CAR = json.loads(oc.load_problem("car_tracking").to_json())


def write_sweep(folder, over, laws, row, combine="product", optimum=True, complete=True, npz=False,
                problem="car_tracking", problem_data=CAR, torn=False):
    """A sweep folder as the engine writes it (sweep_format): ``row(point, values) -> dict``
    of the optimum's and laws' fields (``optimal.cost``, ``LAW.status``, ...)."""
    folder.mkdir(parents=True, exist_ok=True)
    grids = [e["values"] for e in over]
    if combine == "product":
        points = [tuple(g[k] for g, k in zip(grids, idx)) for idx in np.ndindex(*map(len, grids))]
    else:
        points = list(zip(*grids))
    columns = ["point", *(e["key"] for e in over)]
    if optimum:
        columns += [f"optimal.{f}" for f in OPT_FIELDS]
    columns += [f"{law}.{f}" for law in laws for f in LAW_FIELDS] + ["error"]
    rows = []
    for p, values in enumerate(points):
        cells = {"point": p, **dict(zip((e["key"] for e in over), values)), **row(p, values)}
        rows.append({c: cells.get(c, "") for c in columns})
    info = {"kind": "ocp-chained sweep", "format": 1, "problem": problem, "problem_data": problem_data,
            "over": over, "combine": combine, "laws": laws, "optimum": optimum, "solver": "default",
            "checks": False, "n_points": len(points), "points_done": len(points) if complete else len(points) // 2,
            "complete": complete, "columns": {c: "test column" for c in columns},
            "versions": {"ocp_chained": "test", "numpy": np.__version__}, "run_id": "test-run",
            "started": "2026-01-01T00:00:00+00:00", "elapsed_s": 1.5, "executor": "local", "workers": 2}
    (folder / "sweep.json").write_text(json.dumps(info))
    with open(folder / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, columns)
        writer.writeheader()
        for r in rows if complete else rows[: len(rows) // 2]:
            writer.writerow({k: repr(float(v)) if isinstance(v, float) else v for k, v in r.items()})
        if torn:
            fh.write("999,1.0,")
    if npz:
        arrays = {}
        for c in columns:
            cells = [r[c] for r in rows]
            if c == "point":
                arrays[c] = np.array(cells, dtype=int)
            elif c.endswith((".status", ".method")) or c == "error":
                arrays[c] = np.array([str(v) for v in cells])
            else:
                arrays[c] = np.array([np.nan if v == "" else float(v) for v in cells])
        np.savez(folder / "sweep.npz", **arrays)
    if complete:  # committed as the engine commits a finished sweep: a manifest of its files
        files = {name: hashlib.sha256((folder / name).read_bytes()).hexdigest()
                 for name in ("sweep.json", "sweep.csv", "sweep.npz") if (folder / name).is_file()}
        (folder / "manifest.json").write_text(json.dumps({"run": "test-run", "files": files}))
    return folder


def law_row(laws, gap, status=lambda p, v, law: "ok", optimum=True):
    """A row function: J* = 10 + point, each law's gap ``gap(values, law)`` and its status."""
    def row(p, values):
        j = 10.0 + p
        out = {"optimal.status": "optimal" if p % 7 else "mesh_unresolved", "optimal.cost": j,
               "optimal.iterations": 12, "optimal.method": "newton" if p else "ipopt",
               "optimal.warm_start": p - 1} if optimum else {}
        for law in laws:
            s = status(p, values, law)
            g = gap(values, law)
            out.update({f"{law}.status": s, f"{law}.cost": j * (1 + g), f"{law}.gap": g if optimum else "",
                        f"{law}.status_time": 2.5 if s in ("diverged", "singular") else "",
                        f"{law}.final_error": 1e-3, f"{law}.peak_input": 3.0})
            if s in ("not applicable", "error"):
                out.update({f"{law}.cost": "", f"{law}.gap": ""})
            if s == "error":
                out["error"] = f"{law}: RuntimeError: no such luck"
        return out
    return row


def mixed_status(p, values, law):
    return {3: "diverged", 5: "singular", 8: "not applicable", 9: "error"}.get(p % 11, "ok") if law == "sfso" else "ok"


def check_self_contained(page):
    """No scripts, links or remote URLs; every image an embedded PNG; returns the image count."""
    parser = HTMLTags(page)
    assert "script" not in parser.tags and "link" not in parser.tags
    assert not re.search(r"(src|href)=\"(?!data:)", page)
    assert "http://" not in page and "https://" not in page
    for src in parser.images():
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for sec in SECTIONS:
        assert f'<section id="{sec}"' in page
    return len(parser.images())


X0 = {"key": "boundary.x0[0]", "spec": "linspace(-3,-1,9)", "values": list(np.linspace(-3, -1, 9))}
X2 = {"key": "boundary.x0[2]", "spec": "linspace(2,4,7)", "values": list(np.linspace(2, 4, 7))}
LAWS = ["sfso", "sfno"]


def bowl(values, law):
    """A gap from 0.2 % at the centre of the grid to about 10 % (sfso) or 6 % (sfno) at its corners."""
    return 0.002 + 0.05 * sum(v ** 2 for v in values) * (1 if law == "sfso" else 0.6)


def centred_bowl(values, law):
    """:func:`bowl` centred on the grid of (X0, X2)."""
    return bowl([values[0] + 2, values[1] - 3], law)


@pytest.fixture(scope="module")
def grid_sweep(tmp_path_factory):
    folder = write_sweep(tmp_path_factory.mktemp("grid") / "sweep", [X0, X2], LAWS,
                         law_row(LAWS, centred_bowl, mixed_status))
    return folder, sweep_report(folder)


def test_two_key_grid_page(grid_sweep):
    folder, path = grid_sweep
    assert path == folder / "report" / "sweep.html"
    page = path.read_text()
    assert check_self_contained(page) == 3  # a heat map per law and the histograms
    assert "Heat map of the gap of sfso" in page and "gap = 5 %" in page
    assert sorted(p.name for p in path.parent.glob("*.png")) == [
        "figure01_sweep_map_sfso.png", "figure02_sweep_map_sfno.png", "figure03_sweep_histogram.png"]
    laws = page.split('<section id="laws">', 1)[1].split("</section>", 1)[0]
    for status in ("diverged", "singular", "not applicable", "error"):
        assert status in laws
    assert "error (sfso: RuntimeError: no such luck)" in page
    assert "[NearOpt] eq. 39" in page and '<ul class="references">' in page  # the laws' sources
    worst = page.split('<section id="worst">', 1)[1]
    assert worst.count("ocp-chained compare car_tracking") == 2 * 10 + 20  # the worst 10 of each law, 20 non-ok of sfso
    assert "… and 2 more points whose status is not ok" in worst


def test_reproduce_commands_parse_and_give_whole_vectors(grid_sweep):
    folder, _ = grid_sweep
    data = read_sweep(folder)
    i = 17
    cmd = shlex.split(reproduce_command(data, i, "sfso"))
    args = build_parser().parse_args(cmd[1:])
    assert args.command == "compare" and args.laws == "sfso" and args.no_checks
    (value,) = [s.split("=", 1)[1] for s in args.set]
    x0 = json.loads(value)
    assert args.set[0].startswith("boundary.x0=")
    assert x0 == [data.values["boundary.x0[0]"][i], -1.0, data.values["boundary.x0[2]"][i], 0.0]
    assert oc.load_problem("car_tracking", {"boundary.x0": x0}).x0[2] == data.values["boundary.x0[2]"][i]


def test_reproduce_commands_carry_the_sweeps_own_overrides(tmp_path):
    """A sweep of ppr_tracking (its file gives model_x0) with a shorter horizon, over one
    component of model_x0: the command sets the horizon and the whole model_x0."""
    data = json.loads(oc.load_problem("ppr_tracking", {"horizon.tf": 4}).to_json())
    over = [{"key": "boundary.model_x0[1]", "spec": "[0.5, 1]", "values": [0.5, 1.0]}]
    folder = write_sweep(tmp_path / "s", over, ["backstepping"], law_row(["backstepping"], lambda v, law: 0.1),
                         problem="ppr_tracking", problem_data=data)
    cmd = shlex.split(reproduce_command(read_sweep(folder), 1, "backstepping"))
    sets = parse_sets(build_parser().parse_args(cmd[1:]).set)
    assert sets == {"horizon.tf": 4.0, "boundary.model_x0": [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]}
    assert oc.load_problem("ppr_tracking", sets).tf == 4.0


def test_page_is_deterministic(grid_sweep, tmp_path):
    folder, path = grid_sweep
    again = sweep_report(folder, tmp_path / "again")
    assert again.read_bytes() == path.read_bytes()
    for png in path.parent.glob("*.png"):
        assert (tmp_path / "again" / png.name).read_bytes() == png.read_bytes()


def test_npz_and_csv_give_the_same_page(tmp_path):
    row = law_row(LAWS, centred_bowl, mixed_status)
    a = sweep_report(write_sweep(tmp_path / "a", [X0, X2], LAWS, row), tmp_path / "ra")
    b = sweep_report(write_sweep(tmp_path / "b", [X0, X2], LAWS, row, npz=True), tmp_path / "rb")
    assert a.read_text() == b.read_text()


def test_one_key_page(tmp_path):
    over = [{"key": "horizon.tf", "spec": "logspace(0,1,12)", "values": list(np.logspace(0, 1, 12))}]
    folder = write_sweep(tmp_path / "s", over, LAWS, law_row(LAWS, lambda v, law: 0.2 / v[0], mixed_status))
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert check_self_contained(page) == 3  # gap against the key, J* against the key, histograms
    assert "Gap to the optimum against horizon.tf" in page and "Optimal cost J* against horizon.tf" in page
    cmd = reproduce_command(read_sweep(folder), 3, "sfno")
    assert f"--set horizon.tf={json.dumps(float(np.logspace(0, 1, 12)[3]))}" in cmd


def test_zip_grid_gives_scatter_and_law_only_gives_costs(tmp_path):
    over = [dict(X0, spec="[...]"), {"key": "model.params.n", "spec": "[4,4,...]", "values": [4] * 9}]
    folder = write_sweep(tmp_path / "s", over, ["sfso"], law_row(["sfso"], lambda v, law: 0.1, optimum=False),
                         combine="zip", optimum=False)
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert check_self_contained(page) == 2  # the scatter and the histograms
    assert "scattered grid" in page and "Law-only sweep" in page
    assert "gap" not in page.split('<section id="laws">', 1)[1].split("</section>", 1)[0].split("</p>", 1)[1]
    assert "--set model.params.n=4 " in reproduce_command(read_sweep(folder), 0, "sfso")


def test_three_keys_pair_projections(tmp_path, monkeypatch):
    from ocp_chained.report import sweep_figures
    drawn = []  # every figure of the page, as drawn
    real_png = sweep_figures._png
    monkeypatch.setattr(sweep_figures, "_png", lambda fig: drawn.append(fig) or real_png(fig))
    over = [dict(X0, values=X0["values"][:3]), dict(X2, values=X2["values"][:3]),
            {"key": "horizon.tf", "spec": "[5, 6]", "values": [5.0, 6.0]}]
    folder = write_sweep(tmp_path / "s", over, LAWS, law_row(LAWS, lambda v, law: 0.03 * v[2], mixed_status))
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert check_self_contained(page) == len(LAWS) + 1  # a projection figure per law, the histogram
    assert all(f"{law}: gap to the optimum over pairs of the 3 keys" in page for law in LAWS)
    assert "(3 pairs)" in page
    data = read_sweep(folder)
    pairs = [fig for fig in drawn if "worst over the other keys" in fig._suptitle.get_text()]
    assert [fig._suptitle.get_text().split(":")[0] for fig in pairs] == LAWS
    labels = [axis.label for axis in data.axes]
    for law, fig in zip(LAWS, pairs):
        panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_xlabel()]
        assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in panels] == \
            [(labels[0], labels[1]), (labels[0], labels[2]), (labels[1], labels[2])]
        ok = np.isfinite(data.measure(law))
        assert ok.sum() > 0
        for ax in panels:  # every ok point once, coloured by its gap, the worst drawn last
            points = ax.collections[0]
            assert len(points.get_offsets()) == ok.sum()
            np.testing.assert_array_equal(np.sort(points.get_array()), np.sort(data.measure(law)[ok]))
            assert np.all(np.diff(points.get_array()) >= 0)
    assert any(np.isfinite(data.measure(law)).sum() < data.n for law in LAWS)  # some points not coloured


def test_many_keys_show_the_first_pairs(tmp_path):
    keys = ["boundary.x0[0]", "boundary.x0[1]", "boundary.x0[2]", "boundary.x0[3]", "horizon.tf"]
    over = [{"key": k, "spec": "[1, 2]", "values": [1.0, 2.0]} for k in keys]
    folder = write_sweep(tmp_path / "s", over, ["sfso"], law_row(["sfso"], lambda v, law: 0.01 * sum(v)))
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert check_self_contained(page) == 2 and "(6 pairs, the first 6 of 10)" in page


def test_unfinished_sweep_and_bad_folders(tmp_path):
    row = law_row(LAWS, lambda v, law: 0.1)
    folder = write_sweep(tmp_path / "s", [X0, X2], LAWS, row, complete=False, torn=True)
    data = read_sweep(folder)
    assert data.n == 31 and data.is_grid  # half the rows written; the grid is still the full grid
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert "incomplete" in page and check_self_contained(page) == 3
    with pytest.raises(ValueError, match="is the sweep folder"):
        sweep_report(folder, folder)
    with pytest.raises(ValueError, match="not a sweep folder"):
        sweep_report(tmp_path / "r")
    (folder / "sweep.csv").unlink()  # the engine's table is written when the sweep finishes
    with pytest.raises(ValueError, match=r"not finished \(31 of 63 points\).*--resume"):
        sweep_report(folder, tmp_path / "r")


def test_large_sweep_is_capped(tmp_path):
    n = 150
    over = [dict(X0, values=list(np.linspace(-3, -1, n))), dict(X2, values=list(np.linspace(2, 4, n)))]
    folder = write_sweep(tmp_path / "s", over, ["sfso"],
                         law_row(["sfso"], centred_bowl, mixed_status))
    page = sweep_report(folder, tmp_path / "r").read_text()
    assert "at most 10000 points" in page and check_self_contained(page) == 2


@pytest.mark.skipif(browser.chromium() is None, reason="chromium is not installed")
def test_page_renders_in_headless_chromium(grid_sweep):
    _, path = grid_sweep
    found = browser.rendered(path)
    assert [s["id"] for s in found["sections"]] == SECTIONS
    assert all(s["h"] > 20 and s["text"] > 20 for s in found["sections"])
    maps = [img for img in found["images"] if img["id"].startswith("fig-sweep_map")]
    assert len(maps) == 2 and len(found["images"]) == 3
    for img in found["images"]:
        assert img["ok"] and img["w"] > 300 and img["h"] > 200, img


def test_cli_report_of_a_sweep_folder(grid_sweep, tmp_path, capsys):
    folder, _ = grid_sweep
    assert main(["report", str(folder), "--out", str(tmp_path / "page"), "--quiet"]) == 0
    assert (tmp_path / "page" / "sweep.html").is_file()
    assert "sweep.html" in capsys.readouterr().out
    assert main(["report", str(folder), "--out", str(folder)]) == 2
    assert main(["report", str(folder), "--laws", "sfso"]) == 2  # the sweep fixed its laws


def test_end_to_end_on_a_real_sweep(tmp_path):
    """`sweep --report` on a 3 x 3 car_tracking sweep (short horizon); the worst point's command,
    run through the CLI, gives the row's cost and J* to 1e-9."""
    out = tmp_path / "sweep"
    assert main(["sweep", "car_tracking", "--set", "horizon.tf=3", "--over", "boundary.x0[0]=linspace(-3,-1,3)",
                 "--over", "boundary.x0[2]=linspace(2,4,3)", "--laws", "sfso,sfno", "--workers", "2",
                 "--out", str(out), "--quiet", "--report"]) == 0
    page = (out / "report" / "sweep.html").read_text()
    assert check_self_contained(page) == 3
    if browser.chromium() is not None:
        found = browser.rendered(out / "report" / "sweep.html")
        assert [s["id"] for s in found["sections"]] == SECTIONS
        assert all(img["ok"] and img["w"] > 300 and img["h"] > 200 for img in found["images"])
    data = read_sweep(out)
    i = int(np.nanargmax(data.measure("sfso")))
    cmd = shlex.split(reproduce_command(data, i, "sfso"))
    assert "horizon.tf=3.0" in cmd  # the sweep's own --set is part of every command
    assert main([*cmd[1:], "--out", str(tmp_path / "compare"), "--quiet"]) == 0
    comp = json.loads((tmp_path / "compare" / "comparison.json").read_text())
    assert comp["laws"]["sfso"]["cost"] == pytest.approx(data.laws["sfso"].numbers["cost"][i], rel=1e-9, abs=0)
    assert comp["optimal"]["cost"] == pytest.approx(data.opt_cost[i], rel=1e-9, abs=0)


def test_log_tick_labels_name_only_their_own_values():
    """Minor ticks of a log axis are labelled at 2 and 5 times a power of ten, and only there
    (0.16 is not "2×10⁻¹")."""
    from ocp_chained.report.sweep_figures import _minor_label
    assert [_minor_label(v, 0) for v in (0.16, 0.2, 0.5, 2e-3, 3e-3, 5e4, 0.15, 0.0)] == \
        ["", "2×10⁻¹", "5×10⁻¹", "2×10⁻³", "", "5×10⁴", "", ""]
