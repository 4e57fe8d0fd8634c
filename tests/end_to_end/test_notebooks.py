"""Every notebook listed here runs top to bottom (quick budget: TINYORAAC_NB_QUICK=1). Add yours by one line."""
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = [
    "01_car.ipynb",
    "02_mujoco_medium.ipynb",
    "03_mujoco_expert.ipynb",
    "04_assignment_distortion.ipynb",
]
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.long(60)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_top_to_bottom(name, tmp_path, monkeypatch):
    monkeypatch.setenv("TINYORAAC_NB_QUICK", "1")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("TINYORAAC_QUIET", "1")
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()                                      # raises CellExecutionError naming the failing cell
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert any(c.get("outputs") for c in nb.cells if c.cell_type == "code")
