"""Sphinx configuration of the ocp_chained documentation.

Build (offline: nothing is fetched): ``python3 -m sphinx -W -b html docs docs/_build``.
The API reference, the problem-file reference and the model and law pages are generated
from the package itself by ``docs/_ext/ocp_docs.py`` (into ``docs/_generated/``).
"""
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # the package of this checkout, installed or not

import ocp_chained  # noqa: E402

project = "ocp_chained"
author = "ocp_chained contributors"
release = version = ocp_chained.__version__

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_parser",
    "ocp_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path = []

# autodoc: every public member (a module's __all__ where it has one), in source order
autodoc_default_options = {"members": True, "undoc-members": True, "member-order": "bysource"}
autodoc_typehints = "none"
autodoc_preserve_defaults = True
# numpydoc: sections rendered, no autosummary tables of class members (autodoc lists them)
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

myst_heading_anchors = 3

html_theme = "alabaster"
html_static_path = []
html_theme_options = {"nosidebar": False}
