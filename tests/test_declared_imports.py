"""Every third-party module the repository imports is declared in pyproject.toml.

The sources are read with :mod:`ast` (imports at module level, inside functions and inside
``try`` blocks; those under ``if TYPE_CHECKING:`` are ignored), each import's top-level
module classified as the standard library (``sys.stdlib_module_names``), first party (the
package, and the scripts' own modules beside them, such as the tests' ``helpers`` and
``browser``) or third party, and each third-party module mapped to its distribution
(``importlib.metadata.packages_distributions()``, else :data:`FALLBACK_DISTRIBUTIONS`, else
the module's own name). Where it must be declared:

- ``ocp_chained/``: an import at module level in ``[project] dependencies``; one made on use
  (inside a function) or guarded (``try`` ... ``except ImportError``) in the dependencies or
  in a user-facing extra (not ``test``, ``bench`` or ``docs``), e.g. ``distributed`` in
  ``dask``;
- ``tests/`` (also ``pytest.importorskip("name")``): the ``test`` extra or the dependencies;
- ``benchmarks/``: the dependencies, or a ``bench`` extra where there is one;
- ``docs/`` (``conf.py``, its extensions in ``docs/_ext/``, and the Sphinx extensions that
  ``conf.py`` names in ``extensions``): the ``docs`` extra or the dependencies;
- ``examples/``: the dependencies (the example plugin depends on ocp_chained alone).
"""
import ast
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_PARTY = {"ocp_chained"}

FALLBACK_DISTRIBUTIONS = {
    # Modules whose distribution has another name, for when they are not installed here
    # (packages_distributions() knows only installed ones): the optional peers. Any other
    # module not installed is taken to be its distribution's name.
    "myst_parser": "myst-parser",
    "yaml": "PyYAML",  # (the checker's own test)
}

ALLOWED_UNDECLARED = {
    # (directory, module): why it need not be declared. Only imports guarded so that the
    # script works (or skips) without them belong here. None at present.
}

USER_EXTRAS_EXCLUDED = {"test", "bench", "docs"}
"""Extras that are for developing the project, not for users of the package."""


def normalise(name):
    """A distribution name in PEP 503 normal form."""
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement_name(spec):
    """The distribution name of a requirement string such as ``"casadi>=3.6"``."""
    return normalise(re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", spec).group(1))


def declared(pyproject_text):
    """``{"dependencies": set, extra: set, ...}`` of normalised names from pyproject.toml."""
    project = tomllib.loads(pyproject_text)["project"]
    out = {"dependencies": {requirement_name(s) for s in project.get("dependencies", [])}}
    for extra, specs in project.get("optional-dependencies", {}).items():
        out[normalise(extra)] = {requirement_name(s) for s in specs}
    return out


def _catches_import_error(handler):
    if handler.type is None:
        return True
    types = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    names = {t.id if isinstance(t, ast.Name) else getattr(t, "attr", None) for t in types}
    return bool(names & {"ImportError", "ModuleNotFoundError", "Exception", "BaseException"})


def _is_type_checking(test):
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports(source, filename="<source>"):
    """The absolute imports of ``source``: a list of ``(top_module, line, where)``.

    ``where`` is ``"module"`` (at module level, not guarded), ``"function"`` (inside a
    function or method, not guarded) or ``"guarded"`` (in the body of a ``try`` with an
    ``except`` that catches ImportError, or a ``pytest.importorskip("name")``). Relative
    imports and those under ``if TYPE_CHECKING:`` are left out.
    """
    found = []

    def visit(node, in_function, guarded):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child, in_function, guarded)
            return
        where = "guarded" if guarded else ("function" if in_function else "module")
        if isinstance(node, ast.Import):
            found.extend((a.name.split(".")[0], node.lineno, where) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module.split(".")[0], node.lineno, where))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                node.func.attr == "importorskip" and node.args and isinstance(node.args[0], ast.Constant):
            found.append((str(node.args[0].value).split(".")[0], node.lineno, "guarded"))
        if isinstance(node, ast.Try) or (sys.version_info >= (3, 11) and isinstance(node, ast.TryStar)):
            shield = any(_catches_import_error(h) for h in node.handlers)
            for child in node.body:
                visit(child, in_function, guarded or shield)
            for child in node.handlers + node.orelse + node.finalbody:
                visit(child, in_function, guarded)
            return
        inner = in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for child in ast.iter_child_nodes(node):
            visit(child, inner, guarded)

    visit(ast.parse(source, filename), False, False)
    return found


def sphinx_extensions(source):
    """The top-level modules of the Sphinx ``extensions = [...]`` list of a ``conf.py``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "extensions"
                                                for t in node.targets):
            out.extend((e.value.split(".")[0], node.lineno, "module") for e in node.value.elts
                       if isinstance(e, ast.Constant) and isinstance(e.value, str))
    return out


def local_modules(directory):
    """Names importable from beside the scripts of ``directory`` (their own helper modules
    and packages, e.g. the tests' ``helpers``, the example's ``pendulum_plugin``)."""
    names = set()
    for path in directory.rglob("*.py"):
        names.add(path.stem)
        names.update(p.name for p in path.relative_to(directory).parents if p.name)
    return names


def distributions(module, installed):
    """The normalised distribution names that may provide ``module``."""
    if module in installed:
        return {normalise(d) for d in installed[module]}
    return {normalise(FALLBACK_DISTRIBUTIONS.get(module, module))}


def allowed_sets(area, where, decl):
    """The declared sets (names of pyproject tables) that may provide an import, and the sets."""
    if area == "ocp_chained":
        names = ["dependencies"] if where == "module" else \
            ["dependencies"] + sorted(k for k in decl if k != "dependencies" and k not in USER_EXTRAS_EXCLUDED)
    elif area == "tests":
        names = ["dependencies", "test"]
    elif area == "benchmarks":
        names = ["dependencies", "bench"]
    elif area == "docs":
        names = ["dependencies", "docs"]
    else:
        names = ["dependencies"]
    return names, set().union(*(decl.get(n, set()) for n in names))


def undeclared(area, found, decl, local=frozenset(), installed=None, filename="<source>"):
    """Messages for the imports ``found`` (from :func:`imports`) of ``area`` not declared."""
    installed = importlib.metadata.packages_distributions() if installed is None else installed
    problems = []
    for module, line, where in found:
        if module in sys.stdlib_module_names or module in FIRST_PARTY or module in local \
                or (area, module) in ALLOWED_UNDECLARED:
            continue
        names, allowed = allowed_sets(area, where, decl)
        dists = distributions(module, installed)
        if not dists & allowed:
            problems.append(f"{filename}:{line}: import {module} ({where}; distribution "
                            f"{'/'.join(sorted(dists))}) is declared in none of {names}")
    return problems


def _sources():
    for area in ("ocp_chained", "tests", "benchmarks", "docs", "examples"):
        base = ROOT / area
        local = local_modules(base) if area != "ocp_chained" else frozenset()
        paths = sorted(base.rglob("*.py")) if area != "docs" else \
            sorted([base / "conf.py", *(base / "_ext").glob("*.py")])
        for path in paths:
            if "_build" in path.parts or not path.is_file():
                continue
            yield area, path, local


def test_every_import_of_the_repository_is_declared():
    decl = declared((ROOT / "pyproject.toml").read_text())
    installed = importlib.metadata.packages_distributions()
    problems, seen = [], set()
    for area, path, local in _sources():
        source = path.read_text(encoding="utf-8")
        found = imports(source, str(path))
        if area == "docs" and path.name == "conf.py":
            found += sphinx_extensions(source)
        seen.update(m for m, _, _ in found)
        problems += undeclared(area, found, decl, local, installed, str(path.relative_to(ROOT)))
    assert not problems, "\n".join(problems)
    # the walk reached the sources it is meant to read
    assert {"casadi", "numpy", "pytest", "sympy", "sphinx", "distributed"} <= seen
    assert (ROOT / "docs" / "conf.py").is_file()


SYNTHETIC = '''
import os
import numpy as np
import yaml_not_declared_pkg
from casadi import SX
from typing import TYPE_CHECKING
if TYPE_CHECKING:
    import only_for_type_checkers
from . import sibling

def later():
    import lazy_not_declared_pkg
    from distributed import Client

try:
    import guarded_not_declared_pkg
except ImportError:
    guarded_not_declared_pkg = None
'''

PYPROJECT = '''
[project]
name = "demo"
dependencies = ["casadi>=3.6", "NumPy"]
[project.optional-dependencies]
dask = ["distributed>=2024"]
test = ["pytest", "yaml-not-declared-pkg"]
'''


def test_checker_reports_an_undeclared_import():
    found = imports(SYNTHETIC)
    modules = {m: where for m, _, where in found}
    assert modules == {"os": "module", "numpy": "module", "yaml_not_declared_pkg": "module",
                       "casadi": "module", "typing": "module", "lazy_not_declared_pkg": "function",
                       "distributed": "function", "guarded_not_declared_pkg": "guarded"}
    decl = declared(PYPROJECT)
    assert decl == {"dependencies": {"casadi", "numpy"}, "dask": {"distributed"},
                    "test": {"pytest", "yaml-not-declared-pkg"}}
    installed = {"numpy": ["numpy"], "casadi": ["casadi"], "distributed": ["distributed"]}
    problems = undeclared("ocp_chained", found, decl, installed=installed)
    # the module-level import declared only in the test extra, the lazy and the guarded ones
    # declared nowhere; distributed, used on demand, is in the user-facing dask extra
    assert [p.split(" (")[0] for p in problems] == [
        "<source>:4: import yaml_not_declared_pkg", "<source>:12: import lazy_not_declared_pkg",
        "<source>:16: import guarded_not_declared_pkg"]
    # in a test, the test extra covers yaml_not_declared_pkg, but not distributed (a user extra)
    problems = undeclared("tests", found, decl, installed=installed)
    assert [p.split(" (")[0] for p in problems] == [
        "<source>:12: import lazy_not_declared_pkg", "<source>:13: import distributed",
        "<source>:16: import guarded_not_declared_pkg"]
    # a module of a distribution with another name is found under that name
    assert undeclared("tests", [("yaml", 1, "module")], decl, installed={}) == [
        "<source>:1: import yaml (module; distribution pyyaml) is declared in none of ['dependencies', 'test']"]
    assert undeclared("tests", [("pytest", 1, "module"), ("helpers", 2, "module")], decl,
                      local={"helpers"}, installed={}) == []


def test_pep503_normalisation_and_sphinx_extensions():
    assert normalise("Myst_Parser") == normalise("myst.parser") == "myst-parser"
    assert requirement_name("distributed[complete]>=2024; python_version>'3'") == "distributed"
    conf = 'extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser", "schema_pages"]\n'
    assert [m for m, _, _ in sphinx_extensions(conf)] == ["sphinx", "numpydoc", "myst_parser", "schema_pages"]
