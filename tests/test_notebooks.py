"""Execute every notebook in `notebooks/` with small settings; fail on any error.

Each notebook reads `JAXFINGER_QUICK=1` in its first cell (short horizon, few seeds). The
kernel is `python3` and runs with the repository root as working directory.
"""

import os
import pathlib

import pytest

pytestmark = pytest.mark.slow


ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no notebook"
    assert (ROOT / "notebooks" / "00_quickstart.ipynb") in NOTEBOOKS


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    # Imported here, not at module level: nbformat's import (jsonschema, its format grammars)
    # costs seconds, which collecting the fast subset (where these tests are deselected) paid.
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("JAXFINGER_QUICK", "1")
    # The kernel inherits this process's environment; keep it on the CPU, quiet and float32
    # unless the notebook asks otherwise.
    monkeypatch.setenv("JAX_PLATFORMS", os.environ.get("JAX_PLATFORMS", "cpu"))
    monkeypatch.delenv("JAX_ENABLE_X64", raising=False)
    nb = nbformat.read(path, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert "JAXFINGER_QUICK" in first.source, f"{path.name}: first code cell must read it"
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
    )
    client.execute()  # raises CellExecutionError on the first failing cell
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors
    if path.name == "00_quickstart.ipynb":
        images = [o for o in outputs if "image/png" in o.get("data", {})]
        assert len(images) >= 3, "the quickstart's figures did not render"
