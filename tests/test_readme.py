"""The README's examples must stay true."""

import json
import os
import re
import subprocess
import sys
import zipfile
from io import StringIO
from pathlib import Path

import pandas as pd
import pytest

import spbench
from spbench.tables.predictions import predictions_from_frame
from spbench.vocabulary import load_vocabulary

README = Path(__file__).resolve().parents[1] / "README.md"


def test_predictions_example_is_valid():
    text = README.read_text()
    block = re.search(r"```csv\n(.*?)```", text, re.S).group(1)
    frame = pd.read_csv(StringIO(block), dtype={"sample_id": str})
    preds = predictions_from_frame(frame, load_vocabulary("v1"), source="README example")
    assert len(preds) >= 4 and preds.latency_ms is not None


def test_ci_runs_the_readme_test_command():
    ci = (README.parent / ".ci" / "run").read_text()
    readme_cmd = "python -m pip install -e '.[dev,data,models,ray,hf,docs,notebook]' && python -m pytest"
    assert readme_cmd in README.read_text()
    assert "-e '.[dev,data,models,ray,hf,docs,notebook]'" in ci and "python -m pytest" in ci
    # lint and type check come first (a failure stops the script: set -e)
    assert (
        ci.index("\npython -m ruff check .")
        < ci.index("\npython tools/package_view.py --mypy")
        < ci.index("\npython -m pytest\n")
    )


def test_split_files_ship_with_the_wheel(tmp_path):
    """Build the wheel, unpack it outside the checkout: the frozen splits are inside the package, found
    by the installed code and verified against their manifest; the version is spbench.__version__."""
    pytest.importorskip("hatchling", reason="building the wheel needs hatchling (the dev extra installs it)")
    root = README.parent
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            str(root),
            "-w",
            str(tmp_path / "dist"),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = (tmp_path / "dist").glob("spbench-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        archive.extractall(tmp_path / "site")
    splits = [p.relative_to(root / "splits").as_posix() for p in (root / "splits").rglob("*") if p.is_file()]
    assert splits and {f"spbench/_frozen_splits/{p}" for p in splits} <= names
    metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
    assert f"Version: {spbench.__version__}\n" in (tmp_path / "site" / metadata).read_text()
    assert "spbench/__init__.py" in names  # the distinctive import name ships beside the source packages
    code = (
        "import spbench, spbench.splits as s; d = s.default_splits_dir(); "
        "print(d); print(s.verify_split_file(s.resolve_split_path('graspsynth-v1/tiny/seed0'))); "
        "print(spbench.__file__)"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SPBENCH_SPLITS_DIR")}
    env["PYTHONPATH"] = str(tmp_path / "site")
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out[0] == str((tmp_path / "site" / "spbench" / "_frozen_splits").resolve())
    assert len(out[1]) == 64  # the SHA-256 the manifest holds for it
    assert out[2] == str(tmp_path / "site" / "spbench" / "__init__.py")


def test_python_api_example_runs(tmp_path, monkeypatch, capsys):
    """The first python block of the README's "Python API" section, run as written (in a fresh folder)."""
    section = README.read_text().split("## Python API", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(block, "README.md (Python API)", "exec"), names)
    printed = capsys.readouterr().out.splitlines()
    sp_accuracy = names["result"].summary["semantic_projection_accuracy"]["estimate"]
    threshold = names["hgn"].summary["calibrators"]["temperature"]["test"]["no_deadline"]["selected"]["threshold"]
    assert printed[0] == str(sp_accuracy) and str(threshold) in printed
    assert 0.0 <= float(sp_accuracy) <= 1.0 and 0.0 <= float(threshold) <= 1.0
    assert list(names["result"].to_frame()["calibrator"].unique()) == ["raw", "temperature"]
    assert (tmp_path / "runs" / "uniform-tiny" / "predictions.parquet").is_file()
    written = json.loads((tmp_path / "spbench-demo" / "scores" / "scores.json").read_text())
    assert written["semantic_projection_accuracy"]["estimate"] == float(sp_accuracy)
    assert "hgn" in written and (tmp_path / "spbench-demo" / "scores" / "routing.csv").is_file()
