"""`spbench evaluate --appearance random`: the GraspSynth control variant on the same frozen split."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from spbench.api import load_dataset_samples
from spbench.cli import main
from spbench.config import DataConfig
from spbench.errors import InvalidInputError
from spbench.tables.samples import load_samples


def test_the_random_variant_has_the_same_split_and_other_images():
    fixed, fixed_info = load_dataset_samples("graspsynth-v1", "seed0", "tiny")
    random, info = load_dataset_samples("graspsynth-v1", "seed0", "tiny", appearance="random")
    assert "appearance" not in fixed_info  # fixed runs keep their provenance (and fingerprints)
    assert info["appearance"] == "random" and info["split_hash"] == fixed_info["split_hash"]
    assert random["sample_id"].tolist() == fixed["sample_id"].tolist()
    assert random["split"].tolist() == fixed["split"].tolist()
    assert random["grasp_type"].tolist() == fixed["grasp_type"].tolist()
    assert all("-random" in p for p in random["image"]) and not any("-random" in p for p in fixed["image"])
    a = np.asarray(Image.open(fixed["image"].iloc[0]))
    b = np.asarray(Image.open(random["image"].iloc[0]))
    assert a.shape == b.shape and not np.array_equal(a, b)  # the colours were redrawn


def test_the_cli_records_it_and_refuses_it_beside_a_samples_table(tmp_path):
    loaded = load_samples(DataConfig(dataset="graspsynth-v1", split="seed0", size="tiny", appearance="random"))
    frame, info = loaded.samples, loaded.source
    assert info["appearance"] == "random" and len(frame)
    table = tmp_path / "samples.csv"
    frame.head(3).to_csv(table, index=False)
    with pytest.raises(InvalidInputError, match="--appearance goes with a built-in dataset"):
        load_samples(DataConfig(samples=table, appearance="random"))
    assert (
        main(["evaluate", "uniform", "--samples", str(table), "--appearance", "random", "--out", str(tmp_path / "r")])
        == 2
    )
