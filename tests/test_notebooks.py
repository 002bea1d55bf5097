"""Every notebook runs headless, top to bottom, with short simulations."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKE_METALOCO_SHORT_RUN", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    ).execute()
    if "StaticHtml" in path.read_text():
        assert list(tmp_path.glob("outputs/*.html")), "the notebook should have saved its replay"
    # Its outputs go to outputs/, never among the notebooks.
    assert not [p for p in tmp_path.iterdir() if p.is_file()], "outputs outside outputs/"


def test_there_are_notebooks():
    assert NOTEBOOKS
