"""Dataset + split → samples and ground truth (spbench.data.datasets)."""

from __future__ import annotations

import hashlib

import pandas as pd
import pytest
from PIL import Image

from spbench.data import datasets
from spbench.errors import InvalidInputError, SplitMismatchError
from spbench.splits import default_splits_dir, load_split, make_split, read_manifest, save_split
from spbench.tables.truth import truth_from_frame
from spbench.vocabulary import load_vocabulary


def test_sample_table_matches_catalogue_and_sizes():
    from spbench.data import graspsynth
    from spbench.data.catalogue import load_catalogue

    cat = load_catalogue()
    for size in ("tiny", "small"):
        table = datasets.dataset_sample_table("graspsynth-v1", size=size)
        n = graspsynth.SIZES[size].per_type
        assert len(table) == n * len(cat) and table["sample_id"].is_unique
        assert set(table["sample_id"]) == {graspsynth.sample_id(o.name, i) for o in cat.object_types for i in range(n)}
        grasp = {o.name: o.grasp_type for o in cat.object_types}
        assert (table["grasp_type"] == table["object_type"].map(grasp)).all()


def test_truth_table_from_frozen_split():
    loaded = datasets.load_split_truth("graspsynth-v1", "seed1", size="tiny")
    truth = loaded.samples
    pd.testing.assert_frame_equal(truth, datasets.truth_table("graspsynth-v1", "seed1", size="tiny"))
    split = load_split("graspsynth-v1/tiny/seed1")
    assert list(truth.columns) == ["sample_id", "split", "object_type", "grasp_type"]
    digest = read_manifest(default_splits_dir() / "MANIFEST.json")["graspsynth-v1/tiny/seed1.json"]
    assert (
        loaded.provenance.hash
        == digest
        == hashlib.sha256((default_splits_dir() / "graspsynth-v1/tiny/seed1.json").read_bytes()).hexdigest()
    )
    assert set(truth.loc[truth["split"] == "test", "object_type"]) == set(split.unseen_object_types)
    assert set(truth.loc[truth["split"] != "test", "object_type"]) == set(split.seen_object_types)
    # it is a valid ground-truth table for the scoring core
    gt = truth_from_frame(truth, load_vocabulary("v1"))
    assert len(gt) == len(datasets.dataset_sample_table(size="tiny"))


def test_wrong_size_or_dataset_is_an_error():
    with pytest.raises(SplitMismatchError, match="size 'small'"):
        datasets.truth_table("graspsynth-v1", default_splits_dir() / "graspsynth-v1/small/seed0.json", size="tiny")
    with pytest.raises(InvalidInputError, match="unknown dataset"):
        datasets.truth_table("handsv2", "seed0")
    with pytest.raises(InvalidInputError, match="unknown GraspSynth size"):
        datasets.truth_table("graspsynth-v1", "seed0", size="huge")
    with pytest.raises(SplitMismatchError, match="no such file"):
        datasets.truth_table("graspsynth-v1", "seed9", size="tiny")


def test_split_of_another_generator_version_is_an_error(tmp_path, monkeypatch):
    """A frozen split records the generator version; after a bump it must not load silently."""
    from spbench.data import graspsynth

    table = datasets.dataset_sample_table(size="tiny")
    old = make_split(
        table,
        seed=0,
        dataset="graspsynth-v1",
        dataset_version="graspsynth-0.9",
        name="graspsynth-v1/tiny/seed0",
        extra_params={"size": "tiny"},
    )
    path, _ = save_split(old, tmp_path / "splits" / "seed0.json")
    with pytest.raises(SplitMismatchError) as err:
        datasets.truth_table("graspsynth-v1", path, size="tiny")
    text = str(err.value)
    current = graspsynth.GENERATOR_VERSION
    assert str(path) in text and "'graspsynth-0.9'" in text and repr(current) in text
    assert "spbench splits make --dataset graspsynth-v1 --size tiny" in text
    # the same split under the current version loads
    same = make_split(
        table,
        seed=0,
        dataset="graspsynth-v1",
        dataset_version=current,
        name="graspsynth-v1/tiny/seed0",
        extra_params={"size": "tiny"},
    )
    path2, _ = save_split(same, tmp_path / "splits" / "seed0b.json")
    assert len(datasets.truth_table("graspsynth-v1", path2, size="tiny")) == len(table)
    # a frozen split by name, after a (simulated) generator bump: the error names the repository file
    monkeypatch.setattr(graspsynth, "GENERATOR_VERSION", "graspsynth-99.0")
    with pytest.raises(SplitMismatchError, match=r"tiny/seed1\.json: .*'graspsynth-99\.0'"):
        datasets.truth_table("graspsynth-v1", "seed1", size="tiny")
    with pytest.raises(SplitMismatchError, match="graspsynth-99.0"):
        datasets.resolve_split("graspsynth-v1", load_split("graspsynth-v1/tiny/seed1"), size="tiny")


def test_assign_split_partial_and_version(tmp_path):
    split = load_split("graspsynth-v1/tiny/seed0")
    truth = datasets.truth_table("graspsynth-v1", split, size="tiny")
    part = truth.iloc[::5].drop(columns="split").sample(frac=1.0, random_state=0)
    part["generator_version"] = split.dataset_version
    out = datasets.assign_split(part, split, source="part", complete=False)
    assert list(out["sample_id"]) == list(part["sample_id"])  # row order kept
    expected = dict(zip(truth["sample_id"], truth["split"]))
    assert list(out["split"]) == [expected[s] for s in part["sample_id"]]
    with pytest.raises(SplitMismatchError, match="that the dataset lacks"):
        datasets.assign_split(part, split, source="part", complete=True)
    stale = part.assign(generator_version="graspsynth-0.1")
    with pytest.raises(SplitMismatchError, match="generated with GraspSynth graspsynth-0.1"):
        datasets.assign_split(stale, split, source="part", complete=False, check_version=True)
    assert len(datasets.assign_split(stale, split, source="part", complete=False)) == len(part)
    wrong = part.copy()
    wrong.iloc[0, wrong.columns.get_loc("grasp_type")] = "hook"
    with pytest.raises(SplitMismatchError, match="other object or grasp types"):
        datasets.assign_split(wrong, split, source="part", complete=False)
    extra = pd.concat([part, part.iloc[:1].assign(sample_id="gs1-nope-0000")])
    with pytest.raises(SplitMismatchError, match="gs1-nope-0000"):
        datasets.assign_split(extra, split, source="part", complete=False)


def fake_generated(tmp_path, size="tiny", drop=0):
    """A generated-looking folder (metadata + images) for the ids of a size, without rendering."""
    table = datasets.dataset_sample_table(size=size).iloc[drop:].copy()
    table["image"] = [f"images/{o}/{s}.png" for o, s in zip(table["object_type"], table["sample_id"])]
    for rel in table["image"][:3]:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        Image.new("RGB", (4, 4)).save(tmp_path / rel)
    table["gaze_x"], table["gaze_y"], table["depth"] = 0.5, 0.4, "d.png"
    table.to_parquet(tmp_path / "metadata.parquet", index=False)
    return tmp_path


def test_load_samples_joins_split(tmp_path, monkeypatch):
    from spbench.data import graspsynth

    folder = fake_generated(tmp_path)
    monkeypatch.setattr(graspsynth, "ensure_generated", lambda size, seed=0, appearance="fixed": folder)
    loaded = datasets.load_split_samples("graspsynth-v1", "seed0", size="tiny")
    samples = loaded.samples
    pd.testing.assert_frame_equal(samples, datasets.load_samples("graspsynth-v1", "seed0", size="tiny"))
    assert list(samples.columns[:7]) == ["sample_id", "split", "image", "gaze_x", "gaze_y", "object_type", "grasp_type"]
    assert "depth" in samples.columns
    truth = datasets.truth_table("graspsynth-v1", "seed0", size="tiny")
    merged = samples.merge(truth, on="sample_id", suffixes=("", "_t"))
    assert len(merged) == len(truth) == len(samples)
    assert (merged["split"] == merged["split_t"]).all()
    assert samples["image"].map(lambda p: p.startswith(str(folder.resolve()))).all()
    assert loaded.provenance == datasets.load_split_truth("graspsynth-v1", "seed0", size="tiny").provenance
    assert samples["split"].iloc[0] == "train" and samples["split"].iloc[-1] == "test"


def test_load_samples_missing_samples_is_a_mismatch(tmp_path, monkeypatch):
    from spbench.data import graspsynth

    folder = fake_generated(tmp_path, drop=2)
    monkeypatch.setattr(graspsynth, "ensure_generated", lambda size, seed=0, appearance="fixed": folder)
    with pytest.raises(SplitMismatchError, match="lists samples .* that the dataset lacks"):
        datasets.load_samples("graspsynth-v1", "seed0", size="tiny")
    monkeypatch.setattr(graspsynth, "cache_dir", lambda size, seed=0, appearance="fixed": tmp_path / "none")
    with pytest.raises(InvalidInputError, match="not generated"):
        datasets.load_samples("graspsynth-v1", "seed0", size="tiny", generate=False)


def test_graspsynth_promises_one_grasp_per_type_as_a_dataset_property(monkeypatch):
    # docs/protocol.md v1.1: labels belong to samples; GraspSynth's one grasp per type is checked here.
    for size in datasets.GRASPSYNTH_SIZES:
        table = datasets.dataset_sample_table(size=size)
        assert (table.groupby("object_type")["grasp_type"].nunique() == 1).all()
    broken = pd.DataFrame({"object_type": ["mug", "mug", "pen"], "grasp_type": ["medium_wrap", "tripod", "tripod"]})
    with pytest.raises(InvalidInputError, match=r"'mug' \(1 in total\) carry more than one grasp type"):
        datasets.check_one_grasp_per_type(broken, source="graspsynth-v1/tiny")
    datasets.check_one_grasp_per_type(broken.iloc[1:], source="ok")


def test_load_samples_from_manifest(tmp_path):
    rows = []
    for j, g in enumerate(["tripod", "tripod", "tip_pinch", "tip_pinch", "power_sphere"]):
        for k in range(4):
            rel = f"img/o{j}_{k}.png"
            (tmp_path / rel).parent.mkdir(exist_ok=True)
            Image.new("RGB", (4, 4)).save(tmp_path / rel)
            rows.append({"image_path": rel, "object_type": f"o{j}", "grasp_type": g, "gaze_x": 0.2, "gaze_y": 0.3})
    pd.DataFrame(rows).to_csv(tmp_path / "m.csv", index=False)
    loaded = datasets.load_manifest_split(tmp_path / "m.csv", 0)
    samples = loaded.samples
    assert set(samples.loc[samples["split"] == "test", "object_type"]) <= {"o0", "o1", "o2", "o3"}
    assert samples.loc[samples["object_type"] == "o4", "split"].isin(["train", "val"]).all()
    # a frozen split of the same manifest gives the same table and hash
    from spbench.data.adapters.manifest import load_manifest

    split = make_split(
        load_manifest(tmp_path / "m.csv"), seed=0, dataset="m", dataset_version="manifest", name="m/seed0"
    )
    path, digest = save_split(split, tmp_path / "splits" / "seed0.json")
    frozen, frozen_split = datasets.load_samples_from_manifest(tmp_path / "m.csv", path, return_split=True)
    assert datasets.split_hash(frozen_split) == digest == loaded.provenance.hash
    assert loaded.provenance.name == "m/seed0" and loaded.provenance.dataset_version == "manifest"
    pd.testing.assert_frame_equal(frozen, samples)


@pytest.mark.slow
def test_load_samples_renders_tiny(tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path))
    samples = datasets.load_samples("graspsynth-v1", "seed0", size="tiny")
    assert len(samples) == len(datasets.dataset_sample_table(size="tiny"))
    assert all(Image.open(p).size == (64, 64) for p in samples["image"][:5])
