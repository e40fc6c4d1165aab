"""The notebooks in `notebooks/`: stored executed (fast checks of the files), and executed again
with small settings (slow); fail on any error.

Each notebook reads `JAXFINGER_QUICK=1` in its first cell (short horizon, few seeds). The
kernel is `python3` and runs with the repository root as working directory.
`python notebooks/execute.py` stores them executed, with a `run-info` cell stating the run time.
"""

import importlib.util
import json
import os
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no notebook"
    assert (ROOT / "notebooks" / "00_quickstart.ipynb") in NOTEBOOKS


@pytest.mark.slow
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


# --- stored executed (plain JSON reads: no kernel, no nbformat import) ------------------------

_RUN_INFO = re.compile(
    r"run time (\d+) s\* wall \((\d+) s of CPU in the kernel\) at (full|quick) size .*"
    r"`python notebooks/execute\.py(?: --quick)?`"
)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_stored_executed_with_its_run_time(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in code]
    # run top to bottom in one kernel: every code cell executed, in order
    assert counts == list(range(1, len(code) + 1)), f"{path.name}: execution counts {counts}"
    outputs = [o for c in code for o in c.get("outputs", [])]
    errors = [o.get("ename") for o in outputs if o.get("output_type") == "error"]
    assert not errors, f"{path.name}: stored with errors {errors}"
    assert outputs, f"{path.name}: stored without outputs"
    info = [c for c in nb["cells"] if "run-info" in c.get("metadata", {}).get("tags", [])]
    assert len(info) == 1, f"{path.name}: one run-info cell expected, {len(info)} found"
    text = "".join(info[0]["source"])
    assert _RUN_INFO.search(text), f"{path.name}: run-info states no run time: {text!r}"
    # no volatile metadata (reruns diff cleanly), no bulky data beside the figures
    assert not [c for c in nb["cells"] if "execution" in c.get("metadata", {})]
    assert path.stat().st_size < 2_000_000, f"{path.name}: {path.stat().st_size} bytes"


def _execute_module():
    spec = importlib.util.spec_from_file_location("execute", ROOT / "notebooks" / "execute.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_execute_script_keeps_one_run_info_cell_and_clean_streams():
    ex = _execute_module()
    code = {"cell_type": "code", "metadata": {}, "source": "x", "execution_count": 1}
    code["metadata"]["execution"] = {"iopub.status.busy": "2026-01-01T00:00:00"}
    code["outputs"] = [
        {"output_type": "stream", "name": "stderr", "text": "PSO 1/3\rPSO 2/3"},
        {"output_type": "stream", "name": "stderr", "text": "\rPSO 3/3\nphase\n"},
        {"output_type": "stream", "name": "stdout", "text": "a\n"},
    ]
    title = {"cell_type": "markdown", "metadata": {}, "source": "# title"}
    nb = {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": [title, code]}
    ex.set_run_info(nb, "first")
    ex.set_run_info(nb, "second")
    ex.clean_outputs(nb)
    tagged = [c for c in nb["cells"] if "run-info" in c["metadata"].get("tags", [])]
    assert [c["source"] for c in tagged] == ["second"] and nb["cells"][1] is tagged[0]
    assert tagged[0]["id"] == "run-info"
    assert [o["text"] for o in nb["cells"][2]["outputs"]] == ["PSO 3/3\nphase\n", "a\n"]
    assert "execution" not in nb["cells"][2]["metadata"]
