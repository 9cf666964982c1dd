"""Split provenance travels beside the table (spbench.data.datasets.LoadedSplit), not in
``DataFrame.attrs``, which pandas drops without a word on a concat, a merge or some indexing."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pandas as pd

from spbench import api
from spbench.config import DataConfig
from spbench.data import datasets
from spbench.splits import default_splits_dir, load_split
from spbench.tables.samples import load_samples
from spbench.tables.truth import load_truth
from tests.test_datasets import fake_generated

ROOT = Path(__file__).resolve().parents[1]


def _digest(name: str) -> str:
    return hashlib.sha256((default_splits_dir() / f"{name}.json").read_bytes()).hexdigest()


def test_provenance_is_the_frozen_split_and_survives_table_operations():
    loaded = datasets.load_split_truth("graspsynth-v1", "seed1", size="tiny")
    split = load_split("graspsynth-v1/tiny/seed1")
    expected = datasets.SplitProvenance(
        name=split.name,
        hash=_digest("graspsynth-v1/tiny/seed1"),
        dataset="graspsynth-v1",
        dataset_version=split.dataset_version,
    )
    assert loaded.provenance == expected == datasets.SplitProvenance.of(split)
    # the operations that lose a frame's attrs leave the provenance alone: it is not in the frame
    frame = loaded.samples
    reshaped = pd.concat([frame.iloc[:5], frame.iloc[5:]]).merge(frame[["sample_id"]], on="sample_id")
    reshaped = reshaped[reshaped["split"] == "test"].reset_index(drop=True)
    again = datasets.LoadedSplit(samples=reshaped, split=loaded.split, provenance=loaded.provenance)
    assert again.provenance.hash == expected.hash and not frame.attrs and not reshaped.attrs


def test_scoring_and_run_routes_record_the_split_hash(tmp_path, monkeypatch):
    from spbench.data import graspsynth
    from spbench.vocabulary import load_vocabulary

    digest = _digest("graspsynth-v1/tiny/seed0")
    _, info = load_truth(None, "graspsynth-v1", "seed0", "tiny", load_vocabulary("v1"))
    assert info["split_hash"] == digest and info["split_name"] == load_split("graspsynth-v1/tiny/seed0").name
    folder = fake_generated(tmp_path)
    monkeypatch.setattr(graspsynth, "ensure_generated", lambda size, seed=0, appearance="fixed": folder)
    _, record = api.load_dataset_samples("graspsynth-v1", "seed0", "tiny")
    assert record == {"dataset": "graspsynth-v1", "split": "seed0", "size": "tiny", "split_hash": digest}
    record = load_samples(DataConfig(dataset="graspsynth-v1", split="seed0", size="tiny")).source
    assert list(record) == ["dataset", "split", "size", "split_hash"] and record["split_hash"] == digest


def test_no_dataframe_attrs_left_in_the_package():
    pattern = re.compile(r"\.attrs\b")
    hits = [
        f"{path.relative_to(ROOT)}:{n}"
        for folder in ("benchmark", "baselines")
        for path in sorted((ROOT / folder).rglob("*.py"))
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []
