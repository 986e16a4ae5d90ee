"""The source papers the workbench reproduces, under the short keys used everywhere.

Every user-facing text (docstrings, problem descriptions, law titles, report captions)
cites a paper by its key in brackets, e.g. ``[Aneke 2003] eq. 24``, with the paper's own
equation, section, figure and table numbers. Where the text of a paper available to us does
not show a field (authors, title, venue or year), the entry says so instead of guessing.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Reference", "REFERENCES", "cited", "format_reference"]


@dataclass(frozen=True)
class Reference:
    """One source paper.

    Attributes
    ----------
    key : str
        The short key, cited as ``[key]``.
    authors, title, venue, year : str or None
        ``None`` where the paper's text does not show the field.
    doi : str or None
    subject : str
        What the workbench takes from it.
    """

    key: str
    authors: str | None
    title: str | None
    venue: str | None
    year: str | None
    doi: str | None
    subject: str


REFERENCES = {r.key: r for r in (
    Reference("Aneke 2003", "N. P. I. Aneke, H. Nijmeijer, A. G. de Jager",
              "Tracking control of second-order chained form systems by cascaded backstepping",
              "Int. J. Robust Nonlinear Control 13, pp. 95-115", "2003", "10.1002/rnc.709",
              "second-order chained form, PPR manipulator, cascaded backstepping tracker"),
    Reference("NearOpt", None, None, None, None, None,
              "near-optimal and sub-optimal tracking of (n,2) chained systems (state and output "
              "feedback, LTV observer, time folding), car-like robot; the available text begins with "
              "the abstract \"It is well known that a nonlinear optimal control requires the solution "
              "to a two-point boundary value problem ...\""),
    Reference("Xi 2003", "Z. Xi, G. Feng, Z. P. Jiang, D. Cheng",
              "A switching algorithm for global exponential stabilization of uncertain chained systems",
              "IEEE Trans. Automatic Control 48(10), pp. 1793-1798", "2003", "10.1109/TAC.2003.817937",
              "uncertain chained systems, input-state scaling with switching, unicycle with unknown "
              "parameters"),
    Reference("Watanabe 2009", "K. Watanabe, K. Izumi",
              "Unmanned vehicles control systems: the development of underactuated control systems "
              "for vehicles with six states and four inputs",
              "Proc. Int. Conf. on Instrumentation, Control & Automation (ICA 2009), Bandung", "2009", None,
              "X4-flyer and lateral X4-AUV: discontinuous and invariant-manifold kinematic laws, "
              "dynamic backstepping"),
    Reference("MPE 2014", None, None,
              "Mathematical Problems in Engineering (Hindawi)",
              "2014 (from the publisher's pages; the article text shows no date)", None,
              "robust control of 2-DOF underactuated mechanical systems (ball and beam, "
              "mass-spring-damper) with super-twisting finite-time observers; the available text "
              "begins with the abstract \"A strategy to design and implement a robust controller for a "
              "class of underactuated mechanical systems ...\""),
)}


def format_reference(ref):
    """One line: ``[key] authors, "title", venue, year, doi`` with the missing fields named."""
    missing = [name for name in ("authors", "title", "venue", "year") if getattr(ref, name) is None]
    parts = [ref.authors, f"“{ref.title}”" if ref.title else None, ref.venue, ref.year,
             f"doi:{ref.doi}" if ref.doi else None]
    text = ", ".join(p for p in parts if p)
    if missing:
        text = (text + ". " if text else "") + f"Not shown in the available text: {', '.join(missing)}"
    return f"[{ref.key}] {text}. Subject: {ref.subject}."


_KEY = re.compile(r"\[(" + "|".join(re.escape(k) for k in REFERENCES) + r")\]")


def cited(text):
    """The references cited in ``text`` (by ``[key]``), in the order of :data:`REFERENCES`."""
    keys = set(_KEY.findall(text))
    return [ref for key, ref in REFERENCES.items() if key in keys]
