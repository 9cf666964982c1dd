"""docs/notebooks/quickstart.ipynb runs top to bottom in a Jupyter kernel (issue 23).

Executed with nbclient in a fresh kernel, in a temporary folder, on a cold cache (``SPBENCH_CACHE``
is new: GraspSynth tiny is rendered from the kernel, whose ``__main__`` is not a file).  It scores a
committed predictions file, evaluates the ``uniform`` baseline on tiny, compares two models and draws
a reliability diagram inline.  The committed notebook carries no outputs.
"""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip(
    "nbformat", reason="the notebook tools are not installed (pip install nbclient nbformat ipykernel)"
)
nbclient = pytest.importorskip(
    "nbclient", reason="the notebook tools are not installed (pip install nbclient nbformat ipykernel)"
)
pytest.importorskip("ipykernel", reason="no Jupyter kernel installed (pip install ipykernel)")

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "notebooks" / "quickstart.ipynb"

#: Seconds a cell may take (the slowest, the tiny evaluation on a cold cache, takes about ten on 2 cores).
CELL_TIMEOUT = 600


def test_the_committed_notebook_has_no_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def test_the_quickstart_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))  # the kernel inherits the environment
    monkeypatch.setenv("TQDM_DISABLE", "1")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the notebook's %matplotlib inline decides
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    stderr = "".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.get("name") == "stderr"
    )
    assert "freeze_support" not in stderr
    images = [c for c in nb.cells if c.cell_type == "code" and any("image/png" in o.get("data", {}) for o in c.outputs)]
    assert len(images) == 1 and "result.reliability" in images[0].source  # inline, after the run wrote its figures
    assert (tmp_path / "spbench-quickstart" / "uniform-tiny" / "scores" / "scores.json").is_file()
    assert (tmp_path / "cache" / "graspsynth-v1" / "tiny-seed0" / "metadata.parquet").is_file()
