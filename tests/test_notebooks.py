"""The notebooks of examples/notebooks/ run without error (nbclient, the ipykernel kernel of
this interpreter), and are committed with their outputs stripped."""
import json
import time
from pathlib import Path

import pytest

from helpers import record

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

FOLDER = Path(__file__).resolve().parents[1] / "examples" / "notebooks"
NOTEBOOKS = ["car_tutorial.ipynb", "custom_problem.ipynb", "sweep_analysis.ipynb"]


def test_the_notebooks_are_there():
    assert sorted(p.name for p in FOLDER.glob("*.ipynb")) == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_committed_without_outputs(name):
    data = json.loads((FOLDER / name).read_text(encoding="utf-8"))
    nbformat.validate(nbformat.from_dict(data))
    code = [cell for cell in data["cells"] if cell["cell_type"] == "code"]
    assert code, name
    for cell in code:
        assert cell["outputs"] == [] and cell["execution_count"] is None, cell["source"][:1]
        assert not set(cell["metadata"]) & {"execution", "scrolled", "collapsed"}
    assert "widgets" not in data["metadata"]


def test_notebooks_run(tmp_path, record_property):
    """All three, each in a fresh kernel, in the temporary folder; any error fails."""
    start = time.perf_counter()
    for name in NOTEBOOKS:
        book = nbformat.read(FOLDER / name, as_version=4)
        client = nbclient.NotebookClient(book, timeout=300, kernel_name="python3",
                                         resources={"metadata": {"path": str(tmp_path)}})
        client.execute()  # raises CellExecutionError on the first failing cell
        errors = [out for cell in book.cells if cell.cell_type == "code" for out in cell.outputs
                  if out.output_type == "error"]
        assert errors == [], name
        assert any(out.get("data", {}).get("image/png") for cell in book.cells if cell.cell_type == "code"
                   for out in cell.outputs), f"{name}: no figure shown"
    record(record_property, "notebooks_seconds", time.perf_counter() - start)
