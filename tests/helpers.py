"""Small helpers shared by the tests (pytest puts this folder on sys.path)."""
from html.parser import HTMLParser

import casadi as ca
import numpy as np


def record(record_property, name, value):
    """Report a measured figure (shown with ``pytest -s`` / ``-rP``, kept in junit XML)."""
    print(f"[measured] {name} = {value:.6g}" if isinstance(value, float) else f"[measured] {name} = {value!r}")
    record_property(name, value)


def benchmark(name):
    """The module ``benchmarks/NAME.py`` (the benchmarks are scripts, not a package)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parent.parent / "benchmarks"
                                                  / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def dm(x):
    """A CasADi value as a flat float array."""
    return np.asarray(ca.DM(x).full(), dtype=float).ravel()


def chunk_or_die(task):
    """A sweep task function for the executor tests: the chunk number, except that the
    worker process ends abruptly on chunk ``task["die_on"]`` (once if ``task["marker"]``
    names a file that does not exist yet, which it then creates; else every time)."""
    import os
    if task["chunk"] == task.get("die_on"):
        marker = task.get("marker")
        if marker is None or not os.path.exists(marker):
            if marker is not None:
                open(marker, "w").close()
            os._exit(1)
    return task["chunk"]


class HTMLTags(HTMLParser):
    """The start tags of a page, in order, with their attributes as ``(tag, name, value)``;
    ``images()``: the ``src`` of every ``<img>``."""

    def __init__(self, page):
        super().__init__()
        self.tags, self.attrs = [], []
        self.feed(page)

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs.extend((tag, k, v or "") for k, v in attrs)

    def images(self):
        return [v for tag, k, v in self.attrs if tag == "img" and k == "src"]
