"""The report's fixed figure margins: no text leaves a figure, no two axes overlap (issue 16).

The comparison page lays its figures out with fixed margins instead of ``tight_layout``
(``report/figures.py``); this checks every figure that uses them, on the built-in problems
whose figures differ in shape: the car (2 x 2 errors, a plane path), the PPR (six states,
the mechanical figures), the switching unicycle (its family's log figures) and the
sampled-data mass-spring-damper (its output figure).
"""
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import ocp_chained as oc
from ocp_chained.report import figures
from ocp_chained.gramians import ucc_for_report
from ocp_chained.report.switching import switching_figures

PIXEL = 1.0  # tolerance of the comparisons, in pixels


def _laid_out(monkeypatch, make):
    """The matplotlib figures that ``make()`` lays out with the fixed margins."""
    laid = []
    real = figures._layout
    monkeypatch.setattr(figures, "_layout", lambda fig: (real(fig), laid.append(fig)))
    make()
    return laid


def _problems(fig):
    """What is wrong with the layout of ``fig``: texts outside it, overlapping axes."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    box = fig.bbox

    def outside(ext):
        return (ext.x0 < box.x0 - PIXEL or ext.y0 < box.y0 - PIXEL or ext.x1 > box.x1 + PIXEL
                or ext.y1 > box.y1 + PIXEL)

    wrong = []
    for text in fig.texts:  # the figure's own texts (suptitle)
        if text.get_visible() and text.get_text().strip() and outside(text.get_window_extent(renderer)):
            wrong.append(f"text {text.get_text()!r} leaves the figure")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    boxes = [ax.get_tightbbox(renderer) for ax in axes]  # what each axes draws: ticks, labels, title
    for i, ext in enumerate(boxes):
        if outside(ext):
            wrong.append(f"axes {i} ({axes[i].get_ylabel()!r}, {axes[i].get_title()!r}) at {ext.bounds} "
                         f"leaves the figure {box.bounds}")
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            dx = min(a.x1, b.x1) - max(a.x0, b.x0)
            dy = min(a.y1, b.y1) - max(a.y0, b.y0)
            if dx > PIXEL and dy > PIXEL:
                wrong.append(f"axes {i} and {j} overlap by {dx:.0f} x {dy:.0f} px")
    return wrong


@pytest.mark.parametrize("name", ["car_tracking", "ppr_tracking"])
def test_page_figures_keep_their_texts_inside(monkeypatch, name):
    p = oc.load_problem(name)
    comp = oc.compare(p, checks=False, n_points=801, workers=1)
    eigen = figures.riccati_eigenvalues(comp)
    ucc = ucc_for_report(p)
    specs = figures.figure_specs(comp, eigen, ucc)
    laid = _laid_out(monkeypatch, lambda: [draw(lambda fig: fig) for *_, draw in specs])
    assert len(laid) == len(specs) >= 8
    for (key, *_), fig in zip(specs, laid):
        assert _problems(fig) == [], key


def test_switching_figures_keep_their_texts_inside(monkeypatch):
    comp = oc.compare(oc.load_problem("unicycle_switching"), checks=False, n_points=801, workers=1)
    laid = _laid_out(monkeypatch, lambda: switching_figures(comp))
    assert len(laid) >= 3
    for fig in laid:
        assert _problems(fig) == []


def test_sampled_data_figures_keep_their_texts_inside(monkeypatch):
    from ocp_chained.compare_sampled import compare_sampled
    from ocp_chained.report.sampled import sampled_figures
    comp = compare_sampled(oc.load_problem("msd_regulation"), sample_times=(), checks=False)
    laid = _laid_out(monkeypatch, lambda: sampled_figures(comp))
    assert len(laid) == 1  # its output figure (the page's multi-panel figures use tight_layout)
    for fig in laid:
        assert _problems(fig) == []


def test_the_check_sees_a_clipped_label():
    """The check itself: a y label pushed off the figure and two overlapping axes are found."""
    fig, (a1, a2) = figures._subplots(2, 1, figsize=(9, 3.6))
    a1.plot(np.arange(3.0))
    a1.set_ylabel("a long label that is pushed out")
    fig.subplots_adjust(left=0.0, hspace=-0.5)
    wrong = _problems(fig)
    assert any("leaves the figure" in w for w in wrong) and any("overlap" in w for w in wrong)
