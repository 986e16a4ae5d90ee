"""The optimality-comparison report: content, self-containment, determinism, browser rendering (issue 7)."""
import base64
import json
import re
import subprocess
import sys

import pytest

import ocp_chained as oc

import browser
from helpers import HTMLTags

SECTIONS = ["summary", "problem", "optimum", "laws", "analysis", "figures", "notes"]


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=900)


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """`ocp-chained report` for both built-in tracking problems."""
    out = {}
    for name in ("car_tracking", "ppr_tracking"):
        folder = tmp_path_factory.mktemp(name)
        proc = run_cli("report", name, "--out", str(folder / "report"), cwd=folder)
        assert proc.returncode == 0, proc.stderr
        out[name] = (folder / "report", proc)
    return out


def _numbers_in(html_text, name):
    row = re.search(rf"<tr><td class=\"l\"><b>{name}</b></td>(.*?)</tr>", html_text, re.S).group(1)
    return [re.sub("<.*?>", "", c) for c in re.findall(r"<td[^>]*>(.*?)</td>", row)]


@pytest.mark.parametrize("name", ["car_tracking", "ppr_tracking"])
def test_report_files_and_self_containment(reports, name):
    folder, proc = reports[name]
    html_text = (folder / "report.html").read_text()
    parser = HTMLTags(html_text)
    imgs = parser.images()
    assert len(imgs) >= 5
    assert all(src.startswith("data:image/png;base64,") for src in imgs)
    for src in imgs:  # every embedded figure is a real PNG
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    # no external resources: no scripts, links, remote URLs or non-data sources
    assert "script" not in parser.tags and "link" not in parser.tags
    assert not re.search(r"(src|href)=\"(?!data:)", html_text)
    assert "http://" not in html_text and "https://" not in html_text
    for sec in SECTIONS:
        assert f'<section id="{sec}"' in html_text
    pngs = sorted(folder.glob("figure*.png"))
    assert len(pngs) == len(imgs)
    assert (folder / "comparison.json").exists() and (folder / "comparison.npz").exists()


@pytest.mark.parametrize("name", ["car_tracking", "ppr_tracking"])
def test_report_numbers_equal_comparison_json(reports, name):
    folder, proc = reports[name]
    html_text = (folder / "report.html").read_text()
    data = json.loads((folder / "comparison.json").read_text())
    from ocp_chained.report.html import _fmt
    for law, entry in data["laws"].items():
        cells = _numbers_in(html_text, law)
        assert cells[1] == _fmt(entry["cost"], 8)
        assert cells[2] == f"{100 * entry['gap']:+.3f} %"
        assert cells[3] == _fmt(entry["residue_l2"])
        assert cells[4] == _fmt(entry["residue_max"])
        assert cells[6] == _fmt(entry["final_error"])
        # and the JSON value, rounded, is what the cell says
        assert float(cells[1]) == pytest.approx(entry["cost"], rel=1e-7)
    assert _fmt(data["optimal"]["cost"], 10) in html_text


def test_report_says_which_seed_figures_it_reproduces(reports):
    car = (reports["car_tracking"][0] / "report.html").read_text()
    for fig in ("[NearOpt] Fig. 1a/1c", "[NearOpt] Fig. 1e", "[NearOpt] Fig. 1f", "[NearOpt] Fig. 2d"):
        assert fig in car
    ppr = (reports["ppr_tracking"][0] / "report.html").read_text()
    for fig in ("[Aneke 2003] Fig. 2", "[Aneke 2003] Fig. 3", "[Aneke 2003] Fig. 4"):
        assert fig in ppr
    assert "above the optimum" in car and "above the optimum" in ppr


def test_report_stands_alone_and_lists_its_references(reports):
    """No pointer outside the repository; the notes list the papers the page cites (issue 18)."""
    from test_standalone import forbidden_hits
    from ocp_chained.references import REFERENCES, format_reference
    import html as html_lib
    for name, keys in (("car_tracking", ["NearOpt"]), ("ppr_tracking", ["Aneke 2003"])):
        page = (reports[name][0] / "report.html").read_text()
        assert not forbidden_hits(page), name
        notes = page.split('<section id="notes">', 1)[1]
        assert '<ul class="references">' in notes
        for key in keys:
            assert html_lib.escape(format_reference(REFERENCES[key])) in notes
        assert all(html_lib.escape(format_reference(r)) not in notes for k, r in REFERENCES.items()
                   if f"[{k}]" not in page)


def test_report_is_deterministic(reports, tmp_path):
    """The same inputs give a byte-identical report apart from the marked timestamp line."""
    folder, _ = reports["car_tracking"]
    comp = oc.compare(oc.load_problem("car_tracking"))
    path = oc.report(comp, tmp_path)
    strip = lambda text: [line for line in text.splitlines() if "data-timestamp" not in line]  # noqa: E731
    assert strip(path.read_text()) == strip((folder / "report.html").read_text())
    stamped = [line for line in path.read_text().splitlines() if "data-timestamp" in line]
    assert len(stamped) == 1
    for png in folder.glob("figure*.png"):
        assert (tmp_path / png.name).read_bytes() == png.read_bytes()


def test_report_progress_is_shown(reports):
    _, proc = reports["car_tracking"]
    assert "figures" in proc.stderr and "optimum" in proc.stderr
    assert "report.html" in proc.stdout


@pytest.mark.skipif(browser.chromium() is None, reason="chromium is not installed")
@pytest.mark.parametrize("name", ["car_tracking", "ppr_tracking"])
def test_report_renders_in_headless_chromium(reports, name, tmp_path):
    folder, _ = reports[name]
    found = browser.rendered(folder / "report.html")
    ids = [s["id"] for s in found["sections"]]
    assert ids == SECTIONS
    assert all(s["h"] > 20 and s["text"] > 20 for s in found["sections"])
    assert len(found["images"]) >= 5
    for img in found["images"]:
        assert img["ok"] and img["w"] > 300 and img["h"] > 200, img
    shot = browser.screenshot(folder / "report.html", tmp_path / "shot.png")
    assert shot.stat().st_size > 10000
