"""``spbench data export`` keeps unseen-type grasp labels out of training exports."""

from __future__ import annotations

import csv
import json

import pandas as pd
import pytest
import yaml
from PIL import Image

from spbench.cli import main
from spbench.data import datasets, graspsynth
from spbench.splits import load_split, split_hash
from spbench.vocabulary import load_vocabulary

SPLIT = "graspsynth-v1/tiny/seed0"


def _box(k):
    x = 0.05 + 0.01 * (k % 10)
    return [round(x, 6), 0.1, round(x + 0.3, 6), 0.5]


@pytest.fixture(scope="module")
def split():
    return load_split(SPLIT)


@pytest.fixture(scope="module")
def src(tmp_path_factory, split):
    """A generated-looking tiny directory (every id of the tiny split, 8 px images, no rendering).

    Every image holds its target and one distractor of the *other* side: seen
    targets get an unseen distractor and vice versa, so a leak shows in the labels.
    """
    root = tmp_path_factory.mktemp("fake-gs") / "d"
    table = datasets.dataset_sample_table(size="tiny")
    seen = sorted(split.seen_object_types)
    unseen = sorted(split.unseen_object_types)
    rows = []
    for k, r in enumerate(table.itertuples(index=False)):
        other = unseen[k % len(unseen)] if r.object_type in split.seen_object_types else seen[k % len(seen)]
        objects = [
            {"object_type": r.object_type, "role": "target", "grasp_type": r.grasp_type, "box": _box(k)},
            {
                "object_type": other,
                "role": "distractor",
                "grasp_type": split.object_grasp[other],
                "box": [0.6, 0.6, 0.9, 0.9],
            },
        ]
        rel = f"images/{r.object_type}/{r.sample_id}.png"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        Image.new("RGB", (8, 8), (k % 256, 40, 90)).save(root / rel)
        rows.append(
            {
                "sample_id": r.sample_id,
                "object_type": r.object_type,
                "grasp_type": r.grasp_type,
                "image": rel,
                "gaze_x": 0.5,
                "gaze_y": 0.4,
                "objects": json.dumps(objects),
                "shape_family": "cylinder",
                "size_max_cm": 10.0,
                "size_min_cm": 3.0,
                "generator_version": graspsynth.GENERATOR_VERSION,
            }
        )
    pd.DataFrame(rows).to_parquet(root / "metadata.parquet", index=False)
    (root / "dataset.json").write_text(json.dumps({"size": "tiny"}))
    return root


def _yolo_label_classes(out, side):
    found = {}
    for path in sorted((out / "labels" / side).glob("*.txt")):
        found[path.stem] = [int(line.split()[0]) for line in path.read_text().splitlines() if line]
    return found


def test_yolo_default_is_train_of_seed0_with_seen_boxes_only(src, split, tmp_path, capsys):
    out = tmp_path / "y"
    assert main(["data", "export", "yolo", "--dir", str(src), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert f"split {SPLIT} (sha256 {split_hash(split)[:12]})" in captured.out
    assert f"sides train {len(split.train_ids)} = {len(split.train_ids)} samples" in captured.out
    assert "boxes restricted to the" in captured.out and "warning" not in captured.err
    assert sorted(p.name for p in (out / "images").iterdir()) == ["train"]
    labels = _yolo_label_classes(out, "train")
    assert set(labels) == set(split.train_ids)
    # every label file holds exactly the target box: the unseen distractor is gone
    vocab = load_vocabulary("v1")
    for sid, classes in labels.items():
        assert [vocab.ids[c] for c in classes] == [split.object_grasp[split.sample_object[sid]]]
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["train"] == "images/train" and "val" not in data and "test" not in data


def test_yolo_train_val_and_object_classes(src, split, tmp_path, capsys):
    from spbench.data.catalogue import load_catalogue

    out = tmp_path / "yv"
    assert (
        main(
            [
                "data",
                "export",
                "yolo",
                "--dir",
                str(src),
                "--out",
                str(out),
                "--splits",
                "val,train",
                "--classes",
                "object_type",
                "--split",
                "seed0",
            ]
        )
        == 0
    )
    assert f"sides train {len(split.train_ids)}, val {len(split.val_ids)}" in capsys.readouterr().out
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["val"] == "images/val" and data["train"] == "images/train"
    names = list(load_catalogue().names)
    seen = set(split.seen_object_types)
    for side, ids in (("train", split.train_ids), ("val", split.val_ids)):
        labels = _yolo_label_classes(out, side)
        assert set(labels) == set(ids)
        assert all(names[c] in seen for classes in labels.values() for c in classes)


def test_yolo_test_is_explicit_warned_and_alone(src, split, tmp_path, capsys):
    out = tmp_path / "yt"
    assert main(["data", "export", "yolo", "--dir", str(src), "--out", str(out), "--splits", "test"]) == 0
    captured = capsys.readouterr()
    assert f"sides test {len(split.test_ids)}" in captured.out
    assert "warning:" in captured.err and "must never be used for" in captured.err
    assert f"{len(split.unseen_object_types)} unseen object types" in captured.err
    labels = _yolo_label_classes(out, "test")
    assert set(labels) == set(split.test_ids)
    assert all(len(c) == 2 for c in labels.values())  # evaluation labels keep every box
    assert (
        main(["data", "export", "yolo", "--dir", str(src), "--out", str(tmp_path / "yt2"), "--splits", "train,test"])
        == 2
    )
    assert "its own --out" in capsys.readouterr().err and not (tmp_path / "yt2").exists()


def test_llava_default_train_only_and_per_side_folders(src, split, tmp_path, capsys):
    out = tmp_path / "l"
    assert main(["data", "export", "llava", "--dir", str(src), "--out", str(out), "--no-focus"]) == 0
    assert f"sides train {len(split.train_ids)} = {len(split.train_ids)} samples" in capsys.readouterr().out
    conv = json.loads((out / "conversations.json").read_text())
    assert sorted(c["id"] for c in conv) == sorted(split.train_ids)
    for c in conv:  # each answer names its own (seen) object type
        obj = split.sample_object[c["id"]]
        assert obj in split.seen_object_types
        assert f"a {obj.replace('_', ' ')}," in c["conversations"][1]["value"]

    out2 = tmp_path / "l2"
    assert (
        main(
            [
                "data",
                "export",
                "llava",
                "--dir",
                str(src),
                "--out",
                str(out2),
                "--no-focus",
                "--splits",
                "train,val,test",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "warning:" in captured.err
    for side in ("train", "val", "test"):
        conv = json.loads((out2 / side / "conversations.json").read_text())
        assert sorted(c["id"] for c in conv) == sorted(split.ids(side))
    assert not (out2 / "conversations.json").exists()


def test_imagefolder_whole_with_split_column(src, split, tmp_path, capsys):
    out = tmp_path / "if"
    assert main(["data", "export", "imagefolder", "--dir", str(src), "--out", str(out)]) == 0
    out_text = capsys.readouterr().out
    assert f"all {split.n_samples} samples" in out_text and "no split" in out_text
    with open(out / "metadata.csv", newline="") as fh:
        head = next(csv.reader(fh))
    assert "split" not in head

    out2 = tmp_path / "if2"
    assert main(["data", "export", "imagefolder", "--dir", str(src), "--out", str(out2), "--split", "seed0"]) == 0
    captured = capsys.readouterr()
    assert "warning:" in captured.err  # the whole export holds the test side
    meta = pd.read_csv(out2 / "metadata.csv")
    assert len(meta) == split.n_samples
    side_of = split.side_of()
    assert list(meta["split"]) == [side_of[s] for s in meta["sample_id"]]
    # the other columns are what the exporter wrote
    plain = pd.read_csv(out / "metadata.csv")
    pd.testing.assert_frame_equal(meta.drop(columns="split"), plain)


def test_hf_with_split_is_one_datasetdict_of_the_sides(src, split, tmp_path, capsys):
    """`--split seed0 --splits train,val`: OUT/seed0 is a DatasetDict of those two sides (the
    split's own ids, Image features), the card records the split's hash, no temporary folder stays."""
    hf = pytest.importorskip("datasets")
    from spbench.data.hf_dataset import read_export_record

    out = tmp_path / "hf"
    assert (
        main(
            ["data", "export", "hf", "--dir", str(src), "--out", str(out), "--split", "seed0", "--splits", "train,val"]
        )
        == 0
    )
    assert "warning" not in capsys.readouterr().err
    loaded = hf.load_from_disk(str(out / "seed0"))
    assert list(loaded) == ["train", "val"]
    for side in ("train", "val"):
        assert list(loaded[side]["sample_id"]) == sorted(split.ids(side))
        assert isinstance(loaded[side].features["image"], hf.Image)
    record = read_export_record(out)
    assert list(record["configs"]) == ["seed0"]
    assert record["configs"]["seed0"]["split_sha256"] == split_hash(split)
    assert record["configs"]["seed0"]["num_examples"] == {"train": len(split.train_ids), "val": len(split.val_ids)}
    assert not list(out.glob(".*")) and sorted(p.name for p in tmp_path.iterdir()) == ["hf"]


def test_bad_split_options(src, tmp_path, capsys):
    assert (
        main(["data", "export", "yolo", "--dir", str(src), "--out", str(tmp_path / "a"), "--splits", "train,holdout"])
        == 2
    )
    assert "--splits 'train,holdout'" in capsys.readouterr().err
    assert main(["data", "export", "hf", "--dir", str(src), "--out", str(tmp_path / "b"), "--splits", "train"]) == 2
    assert "--splits needs --split" in capsys.readouterr().err
    # the directory is tiny: an explicit other --size is refused, not silently mixed
    assert main(["data", "export", "yolo", "--dir", str(src), "--out", str(tmp_path / "c"), "--size", "small"]) == 2
    assert "holds GraspSynth size 'tiny'" in capsys.readouterr().err
    # a split file of another size does not fit the directory's samples
    assert (
        main(
            [
                "data",
                "export",
                "yolo",
                "--dir",
                str(src),
                "--out",
                str(tmp_path / "d"),
                "--split",
                "graspsynth-v1/small/seed0",
            ]
        )
        == 2
    )
    assert "size 'small'" in capsys.readouterr().err
    assert not any((tmp_path / n).exists() for n in "abcd")


def test_stale_generator_version_is_refused(src, tmp_path, capsys, monkeypatch):
    stale = tmp_path / "stale"
    stale.mkdir()
    meta = pd.read_parquet(src / "metadata.parquet").assign(generator_version="graspsynth-0.1")
    meta["image"] = [str((src / p).resolve()) for p in meta["image"]]
    meta.to_parquet(stale / "metadata.parquet", index=False)
    (stale / "dataset.json").write_text(json.dumps({"size": "tiny"}))
    assert main(["data", "export", "yolo", "--dir", str(stale), "--out", str(tmp_path / "o")]) == 2
    assert "generated with GraspSynth graspsynth-0.1" in capsys.readouterr().err
    monkeypatch.setattr(graspsynth, "GENERATOR_VERSION", "graspsynth-99.0")
    assert main(["data", "export", "llava", "--dir", str(src), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "seed0.json" in err and "spbench splits make" in err and "'graspsynth-99.0'" in err
    assert not (tmp_path / "o").exists()
