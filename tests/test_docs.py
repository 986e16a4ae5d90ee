"""The Sphinx documentation builds with warnings as errors, and covers what it says it does.

One build (``sphinx-build -W -b html docs OUT``, with this interpreter) serves every test:
the API reference has an anchor for every name of ``ocp_chained.__all__`` and of each
public submodule's ``__all__``; the problem-file reference lists exactly the keys the
validator accepts (derived here from ``ocp_chained.problem._SCHEMA`` and
``ocp_chained.signals``, and checked against the validator itself); every law and model
kind has its page with its paper; every README section has its page.
"""
import html
import importlib
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ocp_chained as oc
from ocp_chained import problem as problem_module
from ocp_chained import signals
from ocp_chained.laws import law_names, law_parameters
from ocp_chained.models import model_factory, model_kinds
from ocp_chained.references import cited

ROOT = Path(__file__).resolve().parents[1]
# (sphinx, numpydoc and myst-parser are in the test extra: no skip when they are missing)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("docs_html")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                          str(ROOT / "docs"), str(out)], capture_output=True, text=True, timeout=600,
                         cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    return out


def ids(page):
    return set(re.findall(r'\bid="([^"]+)"', page.read_text(encoding="utf-8")))


def text(page):
    return html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))


def test_the_build_has_no_warnings_and_an_index(built):
    # (-W: any warning fails the build, asserted by the fixture)
    assert (built / "index.html").is_file()
    assert "Problem-file reference" in text(built / "index.html")


def test_every_public_name_of_the_package_has_an_anchor(built):
    page = built / "_generated" / "api" / "ocp_chained.html"
    found = ids(page)
    assert "module-ocp_chained" in found
    missing = []
    for name in oc.__all__:
        value = getattr(oc, name)
        # a module is its own page; the package's names hold anchors on the package's page
        where = ids(built / "_generated" / "api" / f"{value.__name__}.html") if \
            isinstance(value, type(oc)) else found
        anchor = f"module-{value.__name__}" if isinstance(value, type(oc)) else f"ocp_chained.{name}"
        if anchor not in where:
            missing.append(anchor)
    assert not missing, missing


def public_modules():
    return sorted(m.name for m in pkgutil.walk_packages(oc.__path__, "ocp_chained.")
                  if not any(part.startswith("_") for part in m.name.split(".")))


def test_every_public_submodule_and_its_all_have_anchors(built):
    modules = public_modules()
    assert {"ocp_chained.problem", "ocp_chained.laws.base", "ocp_chained.optimal.mesh"} <= set(modules)
    missing, names = [], 0
    for module in modules:
        page = built / "_generated" / "api" / f"{module}.html"
        if not page.is_file():
            missing.append(f"{module}: no page")
            continue
        found = ids(page)
        if f"module-{module}" not in found:
            missing.append(f"module-{module}")
        for name in getattr(importlib.import_module(module), "__all__", ()):
            names += 1
            if f"{module}.{name}" not in found and f"module-{module}.{name}" not in found:
                missing.append(f"{module}.{name}")
    assert not missing, missing
    assert names > 200  # the walk saw the package's __all__ lists


def validator_keys():
    """The dotted keys the validator accepts, from its schema and signals.validate's keys."""
    keys = set()
    for table, entries in problem_module._SCHEMA.items():
        keys |= {f"{table}.{k}" if table else k for k in entries}
        # the validator itself accepts exactly these (an empty table is one without its required keys)
        problem_module._check_keys({k: None for k in entries}, table)
        with pytest.raises(problem_module.ProblemError, match="unknown key"):
            problem_module._check_keys({**{k: None for k in entries}, "no_such_key": 1}, table)
    for kind in signals.TYPES:
        keys |= {f"output_reference.{k}" for k in ("state", "rate", "type", *signals._KEYS[kind])}
    return keys


def test_problem_file_reference_lists_exactly_the_validators_keys(built):
    page = (built / "_generated" / "problem_file.html").read_text(encoding="utf-8")
    listed = re.findall(r'<dt class="sig sig-object std" id="problemkey-([^"]+)">\s*'
                        r'<span class="sig-name descname"><span class="pre">([^<]+)</span>', page)
    assert listed and all(anchor == name for anchor, name in listed)
    names = [name for _, name in listed]
    assert len(names) == len(set(names))
    expected = validator_keys()
    assert set(names) == expected, (sorted(set(names) - expected), sorted(expected - set(names)))
    # every key says whether it is required, its type and its meaning
    body = text(built / "_generated" / "problem_file.html")
    assert "model.kind" in body and "required" in body and 'default: "none"' in body.replace("“", '"').replace("”", '"')
    # the [simulation] defaults are the validator's own
    assert f"default: {problem_module.SIMULATION_DEFAULTS['h']!r}" in body


def test_each_law_and_model_family_has_a_page_with_its_paper(built):
    for name, summary in law_names().items():
        page = built / "_generated" / "laws" / f"{name}.html"
        assert page.is_file(), name
        body = text(page)
        refs = cited(summary)
        assert refs, f"{name}: its summary cites no paper"
        for ref in refs:
            assert f"[{ref.key}]" in body and (ref.title is None or ref.title in body), (name, ref.key)
        for p in law_parameters(name):
            assert p.name in body, (name, p.name)
    families = {}
    for kind in model_kinds():
        families.setdefault(model_factory(kind).__module__.rpartition(".")[2], []).append(kind)
    for family, kinds in families.items():
        page = built / "_generated" / "models" / f"{family}.html"
        assert page.is_file(), family
        found = ids(page)
        for kind in kinds:
            assert kind.replace("_", "-") in found, (family, kind)


def test_each_readme_section_has_a_page(built):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    sections = re.findall(r"^## (.+)$", readme, re.M)
    assert "Layout and design notes" in sections
    for section in sections:
        page = built / "_generated" / "readme" / (re.sub(r"[^a-z0-9]+", "-", section.lower()).strip("-") + ".html")
        assert page.is_file(), section
        assert section in text(page)
    assert "python3 -m pip install ." in text(built / "_generated" / "readme" / "intro.html")
