"""The README's examples must stay true."""

import re
from io import StringIO
from pathlib import Path

import pandas as pd

from benchmark.predictions import predictions_from_frame
from benchmark.vocabulary import load_vocabulary

README = Path(__file__).resolve().parents[1] / "README.md"


def test_predictions_example_is_valid():
    text = README.read_text()
    block = re.search(r"```csv\n(.*?)```", text, re.S).group(1)
    frame = pd.read_csv(StringIO(block), dtype={"sample_id": str})
    preds = predictions_from_frame(frame, load_vocabulary("v1"), source="README example")
    assert len(preds) >= 4 and preds.latency_ms is not None


def test_ci_runs_the_readme_test_command():
    ci = (README.parent / ".ci" / "run").read_text()
    readme_cmd = "python -m pip install -e '.[dev,data,models,ray]' && python -m pytest"
    assert readme_cmd in README.read_text()
    assert "-e '.[dev,data,models,ray]'" in ci and "python -m pytest" in ci


def test_split_files_ship_with_the_wheel():
    text = (README.parent / "pyproject.toml").read_text()
    assert '"splits" = "benchmark/_frozen_splits"' in text
