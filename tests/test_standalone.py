"""The project stands alone: no pointers outside the repository, papers cited by key (issue 18).

The reports' HTML is scanned in ``test_report.py`` (it has the generated reports); this file
scans the repository's own texts and checks the References section against
:mod:`ocp_chained.references`.
"""
import re
from pathlib import Path

import pytest

from ocp_chained.references import REFERENCES, cited, format_reference

ROOT = Path(__file__).resolve().parent.parent
# Pointers to material that is not part of the repository: the workplace's shared folder,
# its paper files ("seed 001") and its specification files ("spec §4", "spec `x.md`").
FORBIDDEN = re.compile(r"\.\./shared|seed[ _-]?00\d|spec\s*§|spec\s*`", re.IGNORECASE)
SCANNED = ["README.md", "docs", "ocp_chained", "problems", "solvers"]
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".html", ".cfg", ".json"}


def forbidden_hits(text):
    return [m.group(0) for m in FORBIDDEN.finditer(text)]


def scanned_files():
    for name in SCANNED:
        path = ROOT / name
        if path.is_file():
            yield path
        else:
            yield from (p for p in sorted(path.rglob("*")) if p.is_file() and p.suffix in TEXT_SUFFIXES
                        and "__pycache__" not in p.parts)


def test_scanned_folders_exist():
    for name in SCANNED:
        assert (ROOT / name).exists(), name
    assert sum(1 for _ in scanned_files()) > 30


@pytest.mark.parametrize("path", list(scanned_files()), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_pointer_outside_the_repository(path):
    hits = forbidden_hits(path.read_text(encoding="utf-8"))
    assert not hits, f"{path.relative_to(ROOT)}: {hits}"


def test_the_scan_catches_what_it_must():
    for bad in ("see ../shared/spec/x.md", "Seed 001 Fig. 1", "seed-002", "spec §4.4", "spec `near_optimal.md`"):
        assert forbidden_hits(bad), bad
    assert not forbidden_hits("[NearOpt] eq. 39, random seed 7, specification")


def test_readme_references_are_the_five_papers():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## References\n", 1)[1].split("\n## ", 1)[0]
    entries = [line[2:] for line in section.splitlines() if line.startswith("- [")]
    assert len(entries) == 5 == len(REFERENCES)
    assert entries == [format_reference(r) for r in REFERENCES.values()]
    # fields the text does not show are said to be missing, not guessed
    near_opt = REFERENCES["NearOpt"]
    assert near_opt.authors is None and "Not shown in the available text: authors, title" in entries[1]


def test_every_cited_key_exists():
    """A bracketed key that looks like a citation but is not in REFERENCES is a typo."""
    candidate = re.compile(r"\[([A-Z][A-Za-z-]+(?: \d{4})?)\]")
    known = set(REFERENCES)
    for path in scanned_files():
        for key in candidate.findall(path.read_text(encoding="utf-8")):
            if re.fullmatch(r"[A-Z][a-z]+ \d{4}|[A-Z][a-z]+[A-Z][a-z]+", key):
                assert key in known, f"{path.relative_to(ROOT)} cites unknown [{key}]"


def test_cited_finds_keys_in_order():
    refs = cited("see [Xi 2003] eq. 5 and [Aneke 2003] (24), not [Nobody 1999]")
    assert [r.key for r in refs] == ["Aneke 2003", "Xi 2003"]


def test_design_notes_live_in_the_repository():
    design = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    for heading in ("## Data flow", "## Layers", "## Where a new part goes", "## Result folders",
                    "## Statuses and exit codes"):
        assert heading in design
    assert "docs/design.md" in (ROOT / "README.md").read_text(encoding="utf-8")


def test_nothing_reads_outside_the_repository():
    """No code path of the package, tests or benchmarks opens a path outside the clone."""
    for folder in ("ocp_chained", "tests", "benchmarks", ".ci"):
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and path.suffix in {".py", ""} and path.name != Path(__file__).name:
                text = path.read_text(encoding="utf-8", errors="replace")
                assert "../shared" not in text and "/work/shared" not in text, path
