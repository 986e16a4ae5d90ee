"""The layers of docs/design.md, checked on the source: imports go down (or stay in a layer),
and no chain of module-level imports comes back to where it started."""
import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ocp_chained"

# Presentation hooks of result objects: called by a user, they import the page code.
HOOKS = {
    ("ocp_chained.compare", "ocp_chained.report"),          # Comparison.plot
    ("ocp_chained.compare", "ocp_chained.report.figures"),  # Comparison.plot
    ("ocp_chained.optimal.solution", "ocp_chained.notebook"),        # OptimalSolution._repr_html_
    ("ocp_chained.optimal.solution", "ocp_chained.report.figures"),  # OptimalSolution.plot
    ("ocp_chained.notebook", "ocp_chained.report.figure_data"),  # SavedComparison.plot
    ("ocp_chained.notebook", "ocp_chained.report.figures"),      # SavedComparison.plot
    ("ocp_chained.sweep", "ocp_chained.report.sweep"),           # Sweep.plot
}


def layers():
    """Module (or package) prefix -> layer index, 0 = top, from the table in docs/design.md."""
    text = (ROOT / "docs" / "design.md").read_text()
    table = text[text.index("| layer | modules | job |"):]
    rows = []
    for row in table.splitlines()[2:]:
        if not row.startswith("| "):
            break
        rows.append(row)
    out = {}
    for i, line in enumerate(rows):
        cells = line.split("|")
        for entry in re.findall(r"`([\w/.]+)`", cells[2]):
            name = "ocp_chained." + entry.rstrip("/").removesuffix(".py").replace("/", ".")
            out[name] = i
    return out


def module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules():
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name, path, known):
    """``(target module, module_level)`` of every ``ocp_chained`` import in the file."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    in_function = {id(inner) for node in ast.walk(tree)  # run when called, not at import
                   if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                   for body in ([node.body] if isinstance(node, ast.Lambda) else node.body)
                   for inner in ast.walk(body)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")
                parent = parent[:len(parent) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        level = id(node) not in in_function  # module level: top, if/try/with/class bodies
        found += [(t, level) for t in targets if t.startswith("ocp_chained") and t != "ocp_chained"]
    return found


def layer_of(name, table):
    best = None
    for prefix, layer in table.items():
        if name == prefix or name.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, layer)
    return None if best is None else best[1]


def test_every_module_has_a_layer():
    table = layers()
    missing = [m for m in modules() if m != "ocp_chained" and layer_of(m, table) is None]
    assert not missing, f"modules without a layer in docs/design.md: {missing}"


def test_imports_go_down():
    table, known = layers(), modules()
    bad = []
    for name, path in known.items():
        mine = layer_of(name, table)
        if mine is None:
            continue
        for target, _ in imports(name, path, known):
            theirs = layer_of(target, table)
            if theirs is not None and theirs < mine and (name, target) not in HOOKS:
                bad.append(f"{name} imports {target}")
    assert not bad, "imports from a higher layer: " + "; ".join(sorted(set(bad)))


def test_no_import_circle():
    known = modules()
    graph = {name: {t for t, level in imports(name, path, known) if level and t in known and t != name}
             for name, path in known.items()}
    # a package's __init__ importing its own submodules is no circle unless one imports it back
    circles = []
    state = {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                circles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not circles, "import circles: " + "; ".join(circles)


@pytest.mark.parametrize("module", ["ocp_chained.cli", "ocp_chained"])
def test_fast_start_imports_neither_matplotlib_nor_scipy(module):
    import subprocess
    import sys
    code = (f"import sys, {module}; print(sorted(m for m in ('matplotlib', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("argv", [["list"], ["list", "--laws"], ["show", "car_tracking"], ["--help"],
                                  ["solve", "no_such_problem"], ["report", "car_tracking", "--set", "horizon.tf=-1"]])
def test_commands_that_compute_nothing_load_neither(argv):
    import subprocess
    import sys
    code = ("import sys; from ocp_chained.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('matplotlib', 'scipy') if m in sys.modules), file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, cwd=ROOT)
    assert out.stderr.strip().splitlines()[-1] == "[]", out.stderr
