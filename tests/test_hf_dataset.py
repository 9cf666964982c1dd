"""GraspSynth as a Hugging Face dataset (issue 23): `spbench data export hf` writes one DatasetDict
per frozen split with Image and ClassLabel features and a dataset card; `spbench evaluate
--hf-dataset DIR` reads it back and scores byte-identically to the embedded route.

Offline throughout (HF_HUB_OFFLINE / HF_DATASETS_OFFLINE, save_to_disk / load_from_disk, and
load_dataset of a local folder through the card's configs); nothing is pushed to a hub.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # before datasets is imported: it reads them once
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

hf = pytest.importorskip("datasets", reason="the hf extra (pip install 'spbench[hf]') is not installed")
pytest.importorskip("pybullet", reason="rendering GraspSynth tiny needs the data extra")
from PIL import Image  # noqa: E402

from spbench.cli import main  # noqa: E402
from spbench.data import (  # noqa: E402
    datasets,  # noqa: E402
    graspsynth,
    hf_dataset,
)
from spbench.errors import InvalidInputError, MissingExtraError, SplitMismatchError  # noqa: E402
from spbench.splits import default_splits_dir, load_split, split_hash  # noqa: E402
from spbench.vocabulary import load_vocabulary  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEPTH_MODEL = str(ROOT / "tests" / "plugins" / "depth.py") + ":DepthModel"
SEEDS = ("seed0", "seed1", "seed2")
FAST = ["--quiet", "--no-figures", "--latency-samples", "0", "--bootstrap", "200"]


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    for name in ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE"):
        if hasattr(hf.config, name):
            monkeypatch.setattr(hf.config, name, True)


@pytest.fixture(scope="module")
def tiny():
    """GraspSynth tiny in the tests' private $SPBENCH_CACHE (what --dataset graspsynth-v1 reads)."""
    return Path(graspsynth.ensure_generated("tiny", seed=0, progress=False))


@pytest.fixture(scope="module")
def export(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("hf") / "graspsynth-tiny"
    assert main(["data", "export", "hf", "--size", "tiny", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def splits():
    return {name: load_split(f"graspsynth-v1/tiny/{name}") for name in SEEDS}


def test_one_datasetdict_per_frozen_split_with_its_exact_ids(export, splits):
    assert sorted(p.name for p in export.iterdir()) == ["README.md", *SEEDS]
    for name, split in splits.items():
        loaded = hf.load_from_disk(str(export / name))
        assert isinstance(loaded, hf.DatasetDict) and list(loaded) == ["train", "val", "test"]
        for side in ("train", "val", "test"):
            assert list(loaded[side]["sample_id"]) == sorted(split.ids(side))


def test_features_are_images_and_the_vocabulary_class_label(export, splits, tiny):
    loaded = hf.load_from_disk(str(export / "seed0"))
    features = loaded["train"].features
    for col in ("image", "depth", "mask", "seg"):
        assert isinstance(features[col], hf.Image), col
    label = features["grasp_type"]
    assert isinstance(label, hf.ClassLabel) and label.names == list(load_vocabulary("v1").ids)
    assert features["sample_id"] == hf.Value("string") and features["object_type"] == hf.Value("string")
    assert features["gaze_x"] == hf.Value("float32") and features["gaze_y"] == hf.Value("float32")
    split = splits["seed0"]
    test = loaded["test"]
    assert [label.int2str(k) for k in test["grasp_type"]] == [split.grasp_of(s) for s in test["sample_id"]]
    assert set(test["object_type"]) == set(split.unseen_object_types)
    # lossless: the generator's PNG bytes as they are; depth stays 16-bit millimetres
    meta = graspsynth.load_metadata(tiny).set_index("sample_id")
    raw = test.cast_column("image", hf.Image(decode=False)).cast_column("depth", hf.Image(decode=False))[0]
    row = meta.loc[test[0]["sample_id"]]
    assert raw["image"]["bytes"] == (tiny / row["image"]).read_bytes()
    assert raw["depth"]["bytes"] == (tiny / row["depth"]).read_bytes()
    depth = test[0]["depth"]
    assert depth.mode == "I;16"
    assert np.array_equal(np.asarray(depth), np.asarray(Image.open(tiny / row["depth"])))
    assert np.float32(row["gaze_x"]) == np.float32(test[0]["gaze_x"])


def test_the_card_parses_and_its_hashes_are_the_manifests(export, splits):
    text = (export / "README.md").read_text(encoding="utf-8")
    assert text.startswith("---\n")
    meta = yaml.safe_load(text.split("---\n")[1])
    assert meta == hf_dataset.read_card(export)
    assert meta["license"] == "mit" and meta["size_categories"] == ["n<1K"]
    assert meta["task_categories"] == ["image-classification"]
    assert [c["config_name"] for c in meta["configs"]] == list(SEEDS)
    record = meta["spbench"]
    assert record["format"] == "spbench-hf-dataset/1" and record["generator_version"] == graspsynth.GENERATOR_VERSION
    assert record["size"] == "tiny" and record["dataset"] == "graspsynth-v1"
    manifest_path = default_splits_dir() / "MANIFEST.json"
    manifest = json.loads(manifest_path.read_text())["files"]
    manifest_sha = hashlib.sha256(manifest_path.read_bytes()).hexdigest()
    assert record["manifest_sha256"] == manifest_sha
    infos = {i["config_name"]: i for i in meta["dataset_info"]}
    for name, split in splits.items():
        config = record["configs"][name]
        assert config["split_file"] == f"graspsynth-v1/tiny/{name}.json"
        assert config["split_sha256"] == manifest[config["split_file"]] == split_hash(split)
        assert config["manifest_sha256"] == manifest_sha
        counts = {s: len(split.ids(s)) for s in ("train", "val", "test")}
        assert config["num_examples"] == counts
        assert {s["name"]: s["num_examples"] for s in infos[name]["splits"]} == counts
    assert "@software{spbench" in text and "Grasp-HGN" in text and "## Licence" in text


def test_load_dataset_reads_the_cards_configs(export, tmp_path):
    """What a Hub user gets after uploading the folder: load_dataset(DIR, "seed1") through the card."""
    through_card = hf.load_dataset(str(export), "seed1", cache_dir=str(tmp_path / "hf-cache"))
    on_disk = hf.load_from_disk(str(export / "seed1"))
    assert list(through_card) == ["train", "val", "test"]
    for side in through_card:
        assert list(through_card[side]["sample_id"]) == list(on_disk[side]["sample_id"])
        assert through_card[side].features == on_disk[side].features


def test_a_parquet_copy_as_push_to_hub_leaves_it_reads_back_the_same(export, tmp_path):
    """push_to_hub (never run here) stores a config as Parquet (`seed0/{split}-*.parquet`) and points
    the card's configs there; --hf-dataset reads such a downloaded copy through load_dataset."""
    pushed = tmp_path / "pushed"
    pushed.mkdir()
    on_disk = hf.load_from_disk(str(export / "seed0"))
    for side, part in on_disk.items():
        part.to_parquet(str(pushed / "seed0" / f"{side}-00000-of-00001.parquet"))
    card = (export / "README.md").read_text(encoding="utf-8")
    for side in on_disk:
        card = card.replace(f"path: seed0/{side}/*.arrow", f"path: seed0/{side}-*")
    (pushed / "README.md").write_text(card, encoding="utf-8")
    back = datasets.load_hf_split_samples(pushed, "seed0", files_root=tmp_path / "files")
    direct = datasets.load_hf_split_samples(export, "seed0", files_root=tmp_path / "files")
    pd.testing.assert_frame_equal(back.samples, direct.samples)
    assert back.provenance == direct.provenance


def test_samples_read_back_are_the_embedded_samples(export, splits, tmp_path):
    """Same rows, order, labels and pixels as load_split_samples; gaze rounded to float32 (as every
    model receives it); the files live under files_root."""
    embedded = datasets.load_split_samples(split="seed0", size="tiny")
    back = datasets.load_hf_split_samples(export, "seed0", files_root=tmp_path / "files")
    again = datasets.load_hf_split_samples(hf.load_from_disk(str(export / "seed0")), "seed0", size="tiny")
    assert back.provenance == embedded.provenance == again.provenance
    a, b = embedded.samples, back.samples
    assert list(a.columns) == list(b.columns)
    paths = ["image", "depth", "mask", "seg"]
    gaze = ["gaze_x", "gaze_y"]
    pd.testing.assert_frame_equal(a.drop(columns=paths + gaze), b.drop(columns=paths + gaze))
    assert np.array_equal(a[gaze].to_numpy(np.float32), b[gaze].to_numpy(np.float32))
    assert all(p.startswith(str(tmp_path / "files")) for p in b["image"])
    for col in paths:
        assert [Path(p).read_bytes() for p in a[col][:3]] == [Path(p).read_bytes() for p in b[col][:3]]
    assert all(Path(p).is_file() for p in a["depth"])  # the embedded table's depth paths are absolute too


@pytest.mark.parametrize("model", ["uniform", DEPTH_MODEL], ids=["uniform", "depth-plugin"])
def test_round_trip_scores_are_byte_identical(export, tmp_path, model):
    """export → load_from_disk → evaluate → score: the same scores.json bytes as the embedded route.

    Both routes run into the same --out (the second with --force), so no field is dropped: the
    predictions path recorded in scores.json is the same. run.json's dataset record gains
    `hf_dataset`; nothing else of it reaches the scores."""
    out = tmp_path / "run"
    common = [model, "--split", "seed1", "--out", str(out), *FAST]
    assert main(["evaluate", *common, "--size", "tiny"]) == 0
    embedded = {p: (out / p).read_bytes() for p in ("scores/scores.json", "truth.csv")}
    embedded_predictions = pd.read_parquet(out / "predictions.parquet")
    embedded_run = json.loads((out / "run.json").read_text())
    assert main(["evaluate", *common, "--hf-dataset", str(export), "--force"]) == 0
    assert (out / "scores/scores.json").read_bytes() == embedded["scores/scores.json"]
    assert (out / "truth.csv").read_bytes() == embedded["truth.csv"]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "predictions.parquet"), embedded_predictions)
    run = json.loads((out / "run.json").read_text())
    assert run["chunks_resumed"] == 0 and run["chunks_computed"] == run["chunks"]  # predicted afresh
    assert run["dataset"] == {**embedded_run["dataset"], "hf_dataset": str(export)}
    assert run["split_hash"] == embedded_run["split_hash"]
    # `spbench score` of the run, as a user would call it, agrees with the run's own scores
    assert (
        main(
            ["score", str(out / "predictions.parquet"), "--dataset", "graspsynth-v1", "--split", "seed1"]
            + ["--size", "tiny", "--bootstrap", "200", "--no-figures", "--out", str(tmp_path / "s")]
        )
        == 0
    )
    assert (tmp_path / "s" / "scores.json").read_bytes() == embedded["scores/scores.json"]


def test_a_tampered_export_is_refused(export, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(export, copy)
    card = (copy / "README.md").read_text()
    good = hf_dataset.read_export_record(copy)["configs"]["seed0"]["split_sha256"]
    (copy / "README.md").write_text(card.replace(f"split_sha256: {good}", "split_sha256: " + "0" * 64))
    with pytest.raises(SplitMismatchError, match="re-export it"):
        datasets.load_hf_split_samples(copy, "seed0")
    # a sample moved from test into train is caught, though every id and label is present
    loaded = hf.load_from_disk(str(export / "seed0"))
    moved = hf.DatasetDict(
        {
            "train": hf.concatenate_datasets([loaded["train"], loaded["test"].select([0])]),
            "val": loaded["val"],
            "test": loaded["test"].select(range(1, len(loaded["test"]))),
        }
    )
    with pytest.raises(SplitMismatchError, match="sit in another split"):
        datasets.load_hf_split_samples(moved, "seed0", size="tiny")
    # an image that is not the generator's (its SHA-256 is not the row's image_sha256) is caught
    raw = loaded["train"].cast_column("image", hf.Image(decode=False))
    images = list(raw["image"])
    images[0] = images[1]
    swapped = raw.remove_columns("image").add_column("image", images).cast_column("image", hf.Image())
    with pytest.raises(InvalidInputError, match="not the generator's"):
        datasets.load_hf_split_samples(
            hf.DatasetDict({"train": swapped, "val": loaded["val"], "test": loaded["test"]}), "seed0", size="tiny"
        )
    partial = hf.DatasetDict({"train": loaded["train"], "val": loaded["val"]})  # an export with --splits train,val
    with pytest.raises(InvalidInputError, match="holds no test split"):
        datasets.load_hf_split_samples(partial, "seed0", size="tiny")
    out = tmp_path / "r"
    assert main(["evaluate", "uniform", "--hf-dataset", str(export), "--size", "small", "--out", str(out)]) == 2
    assert "holds GraspSynth size 'tiny'" in capsys.readouterr().err
    assert main(["evaluate", "uniform", "--hf-dataset", str(export), "--split", "seed7", "--out", str(out)]) == 2
    assert "it holds seed0, seed1, seed2" in capsys.readouterr().err
    assert main(["evaluate", "uniform", "--hf-dataset", str(export), "--size", "tiny", "--dataset", "graspsynth-v1",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "one of --dataset, --manifest, --samples or --hf-dataset" in capsys.readouterr().err


def test_export_is_atomic_and_never_overwrites_without_force(export, tiny, tmp_path, capsys, monkeypatch):
    out = tmp_path / "again"
    base = ["data", "export", "hf", "--size", "tiny", "--split", "seed2", "--out", str(out)]
    assert main(base) == 0
    card = (out / "README.md").read_bytes()
    assert main(base) == 2 and "pass --force" in capsys.readouterr().err
    assert main([*base, "--force"]) == 0
    assert (out / "README.md").read_bytes() == card  # deterministic: the same export, the same card

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(hf_dataset, "dataset_card", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        main([*base, "--split", "seed0", "--force"])
    assert (out / "README.md").read_bytes() == card and sorted(p.name for p in out.iterdir()) == ["README.md", "seed2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again"]  # no temporary folder left beside it
    monkeypatch.undo()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    assert main(["data", "export", "hf", "--size", "tiny", "--out", str(mine), "--force"]) == 2
    assert "not an spbench Hugging Face export" in capsys.readouterr().err
    assert (mine / "notes.txt").read_text() == "keep me"


def test_without_datasets_one_clear_error(tiny, tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_datasets(name, *args, **kwargs):
        if name == "datasets" or name.startswith("datasets."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_datasets)
    from spbench.data.export import export_hf_dataset

    with pytest.raises(MissingExtraError, match=r"spbench\[hf\]"):
        export_hf_dataset(tiny, tmp_path / "x", [load_split("graspsynth-v1/tiny/seed0")])
    assert not (tmp_path / "x").exists()
