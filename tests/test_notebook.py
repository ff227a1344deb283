"""docs/notebooks/quickstart.ipynb runs as shipped: every cell executes without an error in a
fresh kernel (nbclient), and its run and study leave the files the notebook says they do."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "notebooks" / "quickstart.ipynb"


def test_the_quickstart_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": tmp_path}})
    client.execute()
    outputs = {
        i: "".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in c.get("outputs", []))
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code"
    }
    text = "\n".join(outputs.values())
    assert "report.html" in text and "results.csv" in text  # the run's folder
    assert "study_report.html" in text and "cases.csv" in text  # the study's folder
    assert not any(o.get("output_type") == "error" for c in nb.cells for o in c.get("outputs", []))
