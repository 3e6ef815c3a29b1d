"""Execute every notebook in notebooks/ and fail on any cell error.

Each notebook runs in a fresh ``python3`` kernel (ipykernel's spec in the virtualenv;
nothing is registered globally) with the notebook's own folder as working directory,
as Jupyter would run it. Outputs are not written back: the notebooks stay stripped.
"""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT = 300  # [s] per cell; a whole notebook is meant to take < 90 s


def test_notebooks_found():
    assert len(NOTEBOOKS) >= 5, f"expected the worked notebooks in notebooks/, found {NOTEBOOKS}"


@pytest.mark.slow
# jupyter_client / zmq / tornado / traitlets may warn while starting or stopping a kernel;
# those are about the kernel machinery, not fdident.
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore::RuntimeWarning:zmq.*")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: Path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in notebook.cells if cell.cell_type == "code"), (
        f"{path.name} is committed with outputs; strip them"
    )
    client = nbclient.NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        allow_errors=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()  # raises CellExecutionError naming the cell and the traceback
