"""Sphinx extension: the generated pages of the ocp_chained documentation.

At ``builder-inited`` it writes, under ``docs/_generated/`` (not kept in git):

- ``readme/``: the README's sections, one page each (headings raised one level, links into
  ``docs/`` made relative to the page);
- ``problem_file.rst``: the problem-file reference, every table and key of the validator's
  schema (``ocp_chained.problem._SCHEMA``, the ``[output_reference]`` keys of
  ``ocp_chained.signals``) with its type, default and meaning
  (``ocp_chained.problem.SCHEMA_DESCRIPTIONS``); a key without a description is an error;
- ``models/``: one page per model family (a module of ``ocp_chained.models``), each kind with
  its parameters (the factory's signature and numpydoc) and the papers it cites;
- ``laws/``: one page per registered law (``ocp_chained.laws.law_names()``) with its
  parameters (``law_parameters``) and its papers (``ocp_chained.references``);
- ``api/``: the API reference, one page per public module (autodoc), and the package's own
  names (``ocp_chained.__all__``).

It also adds the object type ``problemkey`` (``.. problemkey:: model.kind``, referenced as
``:problemkey:`model.kind```) that the problem-file reference uses for its keys.
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = "_generated"


# ---------------------------------------------------------------------------------------
# small RST helpers
# ---------------------------------------------------------------------------------------
def title(text, char="="):
    return f"{text}\n{char * len(text)}\n"


def literal(value):
    """``value`` as an inline literal (a TOML-like rendering of defaults)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = f'"{value}"'
    else:
        text = repr(value)
    return f"``{text}``"


def escape(text):
    """Plain text made safe for RST: ``*``, backquotes, ``|`` and trailing ``_`` escaped."""
    return re.sub(r"([*`|\\]|_(?=\W|$))", r"\\\1", " ".join(str(text).split()))


def rst_text(text):
    """Text taken from a docstring (already RST: ``literals`` kept), on one line."""
    return " ".join(str(text).split())


def table(header, rows):
    """A ``list-table`` of plain-text cells (cells already in RST)."""
    out = [".. list-table::", "   :header-rows: 1", "   :widths: auto", ""]
    for row in [header, *rows]:
        out.append(f"   * - {row[0]}")
        out.extend(f"     - {cell}" for cell in row[1:])
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------
# README sections
# ---------------------------------------------------------------------------------------
def slug(text):
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def readme_sections(text):
    """``[(title, markdown)]``: the README's introduction (titled "Getting started") and
    each ``## `` section, its headings raised one level (``##`` -> ``#``); code blocks kept."""
    sections, fence = [["Getting started", []]], None
    for line in text.splitlines():
        stripped = line.lstrip()
        if fence is None and stripped.startswith(("```", "~~~")):
            fence = stripped[:3]
        elif fence is not None and stripped.startswith(fence):
            fence = None
        elif fence is None and line.startswith("# "):
            continue  # the README's own title
        elif fence is None and line.startswith("## "):
            sections.append([line[3:].strip(), []])
            continue
        elif fence is None and line.startswith("###"):
            line = line[1:]
        sections[-1][1].append(line)
    out = []
    for name, lines in sections:
        body = "\n".join(lines).strip("\n")
        # links to files of docs/ from the README are relative to the repository root
        body = re.sub(r"\]\(docs/([^)]+)\)", r"](../../\1)", body)
        out.append((name, f"# {name}\n\n{body}\n"))
    return out


def readme_pages():
    pages, names = {}, []
    for name, text in readme_sections((ROOT / "README.md").read_text(encoding="utf-8")):
        page = "intro" if name == "Getting started" else slug(name)
        pages[f"readme/{page}.md"] = text
        names.append(page)
    pages["readme/index.rst"] = title("User guide") + "\nThe README, one section a page.\n\n" + \
        ".. toctree::\n   :maxdepth: 2\n\n" + "".join(f"   {n}\n" for n in names)
    return pages


# ---------------------------------------------------------------------------------------
# The problem-file reference
# ---------------------------------------------------------------------------------------
def schema_tables():
    """``[(table, {key: (type, default, meaning, required)})]`` of every key the validator
    accepts, in the schema's order; KeyError naming a key without a description."""
    from ocp_chained import problem, signals

    desc = problem.SCHEMA_DESCRIPTIONS
    tables = [(name, {key: required for key, required in keys.items()})
              for name, keys in problem._SCHEMA.items()]
    # [output_reference]: checked by signals.validate (state, rate, type and the type's keys)
    keys = ["state", "rate", "type"] + [k for kind in signals.TYPES for k in signals._KEYS[kind]]
    tables.append(("output_reference", {k: k in ("state", "rate", "type") for k in keys}))
    out = []
    for name, keys in tables:
        if set(desc.get(name, {})) != set(keys):
            extra = sorted(set(desc.get(name, {})) ^ set(keys))
            raise KeyError(f"SCHEMA_DESCRIPTIONS[{name!r}] and the schema differ in {extra}")
        rows = {}
        for key, required in keys.items():
            kind, default, meaning = desc[name][key]
            if name == "simulation" and problem.SIMULATION_DEFAULTS.get(key) is not None:
                default = literal(problem.SIMULATION_DEFAULTS[key])
            elif default is not None:  # a TOML value ("none", 0, []) or words ("the file stem")
                default = f"``{default}``" if default[:1] in '"[' or default[:1].isdigit() else escape(default)
            rows[key] = (kind, default, meaning, required)
        out.append((name, rows))
    return out


def documented_keys():
    """The dotted keys the problem-file reference lists (top-level tables by their name)."""
    return {(f"{t}.{k}" if t else k) for t, rows in schema_tables() for k in rows}


TABLE_NOTES = {
    "model": "The parameters of each model kind are on the :doc:`model pages <models/index>`.",
    "mesh": "Defaults are the solver preset's (``--solver``; the ``default`` preset: Radau IIA, "
            "degree 3, N = 200, tolerance 1e-6, no refinement).",
    "simulation": "Every key but ``integrator`` is for ``integrator = \"fixed\"`` only.",
    "output_reference": "Checked by :func:`ocp_chained.signals.validate`; ``type = \"levels\"`` "
                        "takes ``levels``, ``times``, ``transition``, ``type = \"sine\"`` ``amplitude``, "
                        "``omega``, ``start``, ``fade``, ``offset``.",
}


def problem_file_page():
    from ocp_chained.presets import load_preset

    preset = load_preset("default")
    lines = [title("Problem-file reference"), "",
             "Every table and key a problem file (TOML, or the same dictionary in Python) may hold, "
             "generated from the validator's schema. Unknown keys are errors naming the key; numbers "
             "may be constant expressions such as ``\"20*pi\"``. Tables whose keys depend on the "
             "problem: ``[model] params`` (the model's factory, see :doc:`models/index`), "
             "``[uncertainty]`` (the model's scalar parameters), ``[ipopt]`` (any Ipopt option) and "
             "``[laws.NAME]`` (the law's parameters, see :doc:`laws/index`).", ""]
    for name, rows in schema_tables():
        lines += [title("Top level" if name == "" else f"[{name}]", "-"), ""]
        if name in TABLE_NOTES:
            lines += [TABLE_NOTES[name], ""]
        for key, (kind, default, meaning, required) in rows.items():
            dotted = f"{name}.{key}" if name else key
            if name == "mesh" and default == "the preset's":
                default = f"the solver preset's (preset ``default``: {literal(getattr(preset, key))})"
            lines += [f".. problemkey:: {dotted}", ""]
            field = [f"*{escape(kind)}*", "**required**" if required else
                     (f"default: {default}" if default is not None else "optional")]
            lines += ["   " + "; ".join(field), "", textwrap.indent(escape(meaning), "   "), ""]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# Models and laws
# ---------------------------------------------------------------------------------------
def references_block(text):
    from ocp_chained.references import cited, format_reference

    refs = cited(text)
    if not refs:
        return ["Papers: none cited (the model or law is the workbench's own).", ""]
    out = ["Papers:", ""]
    out += [f"- {escape(format_reference(r))}" for r in refs]
    return out + [""]


def parameter_docs(factory):
    from numpydoc.docscrape import FunctionDoc

    doc = FunctionDoc(factory)
    return {n.strip(): (p.type, " ".join(p.desc)) for p in doc["Parameters"] for n in p.name.split(",")}


def first_paragraph(doc):
    return " ".join((inspect.cleandoc(doc or "").split("\n\n") or [""])[0].split())


def model_pages():
    from ocp_chained import models

    families = {}
    for kind in models.model_kinds():
        factory = models.model_factory(kind)
        families.setdefault(factory.__module__, []).append((kind, factory))
    pages, names = {}, []
    for module, kinds in sorted(families.items()):
        mod = importlib.import_module(module)
        family = module.rpartition(".")[2]
        names.append(family)
        lines = [title(f"Models: {family}"), "", rst_text(first_paragraph(mod.__doc__)), "",
                 f"Module :mod:`{module}`; kinds: {', '.join(f'``{k}``' for k, _ in kinds)}.", ""]
        lines += references_block((mod.__doc__ or "") + "".join(f.__doc__ or "" for _, f in kinds))
        for kind, factory in kinds:
            lines += [title(kind, "-"), "", rst_text(first_paragraph(factory.__doc__)), "",
                      f"Factory :func:`{factory.__module__}.{factory.__name__}`; in a problem file "
                      f"``[model] kind = \"{kind}\"``.", ""]
            docs = parameter_docs(factory)
            params = list(inspect.signature(factory).parameters.values())
            if params:
                rows = [[f"``{p.name}``",
                         literal(p.default) if p.default is not inspect.Parameter.empty else "required",
                         rst_text(": ".join(x for x in docs.get(p.name, ("", "")) if x)) or "\\-"]
                        for p in params]
                lines += [table(["parameter", "default", "type and meaning"], rows), ""]
            lines += references_block(factory.__doc__ or "")
        pages[f"models/{family}.rst"] = "\n".join(lines) + "\n"
    pages["models/index.rst"] = title("Models") + "\nOne page per model family " \
        "(``ocp-chained list``; ``ocp_chained.models.get_model(kind, **params)``).\n\n" + \
        ".. toctree::\n   :maxdepth: 2\n\n" + "".join(f"   {n}\n" for n in names)
    return pages


def law_pages():
    from ocp_chained.laws import law_factory, law_names, law_parameters

    pages = {}
    for name, summary in law_names().items():
        factory = law_factory(name)
        lines = [title(f"Law: {name}"), "", escape(summary), "",
                 f"Factory :func:`{factory.__module__}.{factory.__name__}`; "
                 f"``ocp-chained compare PROBLEM --laws {name}``, "
                 f"``ocp_chained.laws.make_law(\"{name}\", problem, **params)``.", ""]
        details = first_paragraph(factory.__doc__)
        if details and details != summary:
            lines += [rst_text(details), ""]
        params = law_parameters(name)
        if params:
            rows = [[f"``{p.name}``", literal(p.default), rst_text(p.doc) or "\\-"] for p in params]
            lines += ["Parameters (a problem file's ``[laws." + name + "]`` table, or ``--law-set "
                      + name + ".KEY=VALUE``):", "", table(["parameter", "default", "type and meaning"], rows), ""]
        else:
            lines += ["No settable parameters.", ""]
        lines += references_block(summary + (factory.__doc__ or ""))
        pages[f"laws/{name}.rst"] = "\n".join(lines) + "\n"
    pages["laws/index.rst"] = title("Feedback laws") + "\nOne page per registered law " \
        "(``ocp-chained list --laws``).\n\n.. toctree::\n   :maxdepth: 1\n\n" + \
        "".join(f"   {n}\n" for n in law_names())
    return pages


# ---------------------------------------------------------------------------------------
# API reference
# ---------------------------------------------------------------------------------------
def public_modules():
    """The public modules of the package (no name part starting with ``_``), sorted."""
    import ocp_chained

    return sorted(m.name for m in pkgutil.walk_packages(ocp_chained.__path__, "ocp_chained.")
                  if not any(p.startswith("_") for p in m.name.split(".")))


def module_page(module):
    """The API page of one module: autodoc of its members, and its constants.

    Autodoc leaves out the constants of a module's ``__all__`` (or shows their type's
    docstring): each is written here with its value (its type where the value is long) and
    its doc comment or following string, where the source has one.
    """
    from sphinx.pycode import ModuleAnalyzer

    mod = importlib.import_module(module)
    data = [n for n in getattr(mod, "__all__", ()) if not (inspect.isclass(getattr(mod, n)) or
            callable(getattr(mod, n)) or inspect.ismodule(getattr(mod, n)))]
    text = title(module) + f"\n.. automodule:: {module}\n"
    if not data:
        return text
    text += f"   :exclude-members: {', '.join(data)}\n\n"
    attr_docs = ModuleAnalyzer.for_module(module).find_attr_docs()
    for name in data:
        value = getattr(mod, name)
        shown = repr(value)
        option = f":value: {shown}" if len(shown) <= 80 and "\n" not in shown else f":type: {type(value).__name__}"
        doc = "\n".join(attr_docs.get(("", name), [])).strip()
        text += f".. py:data:: {name}\n   {option}\n\n" + (textwrap.indent(doc, "   ") + "\n\n" if doc else "")
    return text


def api_pages():
    import ocp_chained

    pages = {}
    lines = [title("ocp_chained"), "", ".. automodule:: ocp_chained", "   :no-members:", "",
             "The package's names (imported on first use):", ""]
    for name in ocp_chained.__all__:
        value = getattr(ocp_chained, name)
        if inspect.ismodule(value):
            lines += [f".. py:data:: {name}", "", f"   The module :mod:`{value.__name__}`.", ""]
        elif inspect.isclass(value):
            lines += [f".. autoclass:: ocp_chained.{name}", ""]
        elif callable(value):
            lines += [f".. autofunction:: ocp_chained.{name}", ""]
        else:
            lines += [f".. py:data:: {name}", f"   :value: {value!r}", "",
                      "   The installed distribution's version.", ""]
    pages["api/ocp_chained.rst"] = "\n".join(lines) + "\n"
    modules = public_modules()
    for module in modules:
        pages[f"api/{module}.rst"] = module_page(module)
    pages["api/index.rst"] = title("API reference") + "\nThe package and every public module.\n\n" + \
        ".. toctree::\n   :maxdepth: 1\n\n   ocp_chained\n" + "".join(f"   {m}\n" for m in modules)
    return pages


# ---------------------------------------------------------------------------------------
# Sphinx hooks
# ---------------------------------------------------------------------------------------
def write_pages(srcdir):
    """Write every generated page under ``srcdir/_generated`` (files whose text did not
    change are left alone, so an incremental build rereads only what changed)."""
    base = Path(srcdir) / OUT
    pages = {**readme_pages(), "problem_file.rst": problem_file_page(), **model_pages(), **law_pages(),
             **api_pages()}
    for rel, text in pages.items():
        path = base / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
    for path in sorted(base.rglob("*")):
        if path.is_file() and path.relative_to(base).as_posix() not in pages:
            path.unlink()  # a page of a law or module that is gone
    return pages


def _generate(app):
    write_pages(app.srcdir)


def _python_domain():
    """The Python domain, tolerant of the two repetitions the API pages make on purpose.

    - A class re-exported by several modules (``ocp_chained.OptimalSolution``,
      ``ocp_chained.optimal.OptimalSolution``) is noted under its defining name
      (``:canonical:``) by each; the second such alias is the same object, not a duplicate.
    - The package's functions named like their modules (``ocp_chained.compare`` is the
      function, and the module ``ocp_chained.compare`` defines it; see
      ``ocp_chained._Package``): the module keeps the name for cross-references, the
      function's entry keeps its anchor on the package's page.
    """
    from sphinx.domains.python import PythonDomain

    class Domain(PythonDomain):
        def note_object(self, name, objtype, node_id, aliased=False, location=None):
            other = self.objects.get(name)
            if other is not None and other.aliased and aliased:
                return  # the same re-exported object, noted again under its defining name
            if other is not None and (other.objtype == "module") != (objtype == "module"):
                if objtype == "module":  # the module replaces the package's function
                    del self.objects[name]
                else:
                    return  # the module already holds the name
            super().note_object(name, objtype, node_id, aliased=aliased, location=location)

    return Domain


def setup(app):
    app.add_domain(_python_domain(), override=True)
    app.add_object_type("problemkey", "problemkey", objname="problem-file key",
                        indextemplate="pair: %s; problem-file key")
    app.connect("builder-inited", _generate)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
