"""Exports round trip: image folder, YOLO, LLaVA, (HF datasets if installed)."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml

pytest.importorskip("pybullet")
from PIL import Image

from spbench.cli import main
from spbench.data.export import (
    INFERENCE_QUESTION,
    TRAIN_QUESTION,
    export_hf,
    export_imagefolder,
    export_llava,
    export_yolo,
    yolo_lines,
)
from spbench.data.graspsynth import GenerationConfig, generate, load_metadata
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    out = tmp_path_factory.mktemp("gsx") / "d"
    generate(out, GenerationConfig(size="tiny", per_type=1), workers=1, progress=False)
    return out


def test_imagefolder_round_trip(src, tmp_path):
    frame = load_metadata(src)
    out = export_imagefolder(src, tmp_path / "if")
    meta = pd.read_csv(out / "metadata.csv")
    assert list(meta["sample_id"]) == list(frame["sample_id"])
    for row in meta.itertuples():
        assert row.file_name == f"images/{row.grasp_type}/{row.sample_id}.png"
        a = np.asarray(Image.open(out / row.file_name))
        b = np.asarray(Image.open(src / frame.set_index("sample_id").loc[row.sample_id, "image"]))
        assert (a == b).all()
    with pytest.raises(OutputExistsError):
        export_imagefolder(src, tmp_path / "if")


def test_imagefolder_with_focus_draws_star(src, tmp_path):
    frame = load_metadata(src)
    out = export_imagefolder(src, tmp_path / "iff", focus=True, sample_ids=frame["sample_id"][:3])
    meta = pd.read_csv(out / "metadata.csv")
    assert len(meta) == 3
    row = meta.iloc[0]
    img = np.asarray(Image.open(out / row.file_name))
    h, w = img.shape[:2]
    assert (img[int(row.gaze_y * h), int(row.gaze_x * w)] == (0, 255, 0)).all()


def test_yolo_round_trip(src, tmp_path):
    frame = load_metadata(src)
    vocab = load_vocabulary("v1")
    splits = {sid: ("train" if k % 2 else "validation") for k, sid in enumerate(frame["sample_id"])}
    out = export_yolo(src, tmp_path / "yolo", splits=splits)
    data = yaml.safe_load((out / "data.yaml").read_text())
    assert data["nc"] == 13 and data["names"][0] == vocab.ids[0] and data["val"] == "images/validation"
    for row in frame.itertuples():
        split = splits[row.sample_id]
        lines = (out / "labels" / split / f"{row.sample_id}.txt").read_text().split("\n")
        first = lines[0].split()
        cls, cx, cy, bw, bh = int(first[0]), *map(float, first[1:])
        assert vocab.ids[cls] == row.grasp_type
        # back to corners: the exported target box equals the metadata box
        assert cx - bw / 2 == pytest.approx(row.box_x0, abs=1e-5)
        assert cy + bh / 2 == pytest.approx(row.box_y1, abs=1e-5)
        assert (out / "images" / split / f"{row.sample_id}.png").is_file()


def test_yolo_drops_boxes_of_types_not_allowed():
    objs = json.dumps(
        [
            {"object_type": "mug", "grasp_type": "lateral_tripod", "box": [0.1, 0.2, 0.3, 0.6]},
            {"object_type": "coin", "grasp_type": "tip_pinch", "box": [0.5, 0.5, 0.6, 0.7]},
            {"object_type": "pen", "grasp_type": "writing_tripod", "box": None},
        ]
    )
    classes = {"lateral_tripod": 0, "tip_pinch": 1, "writing_tripod": 2}
    assert yolo_lines(objs, classes) == [
        "0 0.200000 0.400000 0.200000 0.400000",
        "1 0.550000 0.600000 0.100000 0.200000",
    ]
    assert yolo_lines(objs, classes, allowed_types={"mug"}) == ["0 0.200000 0.400000 0.200000 0.400000"]


def test_llava_conversations(src, tmp_path):
    frame = load_metadata(src).set_index("sample_id")
    out = export_llava(src, tmp_path / "llava")
    conv = json.loads((out / "conversations.json").read_text())
    assert len(conv) == len(frame)
    rec = conv[0]
    row = frame.loc[rec["id"]]
    human, gpt = rec["conversations"]
    assert human["from"] == "human" and human["value"] == f"<image>\n{TRAIN_QUESTION}"
    display = {g.id: g.display_name for g in load_vocabulary("v1").grasp_types}
    answer = gpt["value"]
    assert row["object_type"].replace("_", " ") in answer
    assert display[row["grasp_type"]] in answer and "cm" in answer and row["shape_family"] in answer
    assert (out / rec["image"]).is_file()
    assert INFERENCE_QUESTION in (out / "inference_prompt.txt").read_text()
    assert json.loads((out / "export.json").read_text()) == {"format": "llava", "focus": True, "n_samples": len(frame)}


def test_unknown_sample_ids(src, tmp_path):
    with pytest.raises(InvalidInputError, match="not in the dataset"):
        export_llava(src, tmp_path / "l2", sample_ids=["gs1-nope-0000"])


def test_hf_export_without_datasets_is_one_clear_error(src, tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_datasets(name, *args, **kwargs):
        if name == "datasets" or name.startswith("datasets."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_datasets)
    with pytest.raises(InvalidInputError, match="pip install datasets"):
        export_hf(src, tmp_path / "hf")
    assert not (tmp_path / "hf").exists()


def test_hf_export_round_trip(src, tmp_path):
    """save_to_disk and Parquet copies hold every row, the same metadata and the same pixels,
    and stand alone (image bytes embedded, no path into the source directory)."""
    datasets = pytest.importorskip("datasets")
    import io
    import shutil

    frame = load_metadata(src)
    ids = list(frame["sample_id"][::4])
    out = export_hf(src, tmp_path / "hf", sample_ids=ids)
    moved = tmp_path / "moved-src"
    shutil.copytree(src, moved)
    shutil.rmtree(src)  # the exports must not need the source any more
    try:
        from_disk = datasets.load_from_disk(str(out / "dataset"))
        from_parquet = datasets.Dataset.from_parquet(str(out / "data.parquet"))
        truth = frame.set_index("sample_id").loc[ids]
        for ds in (from_disk, from_parquet):
            assert isinstance(ds.features["image"], datasets.Image)
            assert ds["sample_id"] == ids
            assert ds["grasp_type"] == list(truth["grasp_type"])
            assert np.allclose(ds["gaze_x"], truth["gaze_x"]) and ds["depth"] == list(truth["depth"])
            for k in (0, len(ids) - 1):
                decoded = np.asarray(ds[k]["image"].convert("RGB"))
                original = np.asarray(Image.open(moved / truth["image"].iloc[k]).convert("RGB"))
                assert np.array_equal(decoded, original)
            raw = ds.with_format("arrow")[:]["image"].to_pylist()
            assert all(r["bytes"] and r["path"] == f"{sid}.png" for r, sid in zip(raw, ids))
            assert Image.open(io.BytesIO(raw[0]["bytes"])).format == "PNG"
        meta = json.loads((out / "export.json").read_text())
        assert meta["n_samples"] == len(ids) and meta["datasets_version"] == datasets.__version__
    finally:
        shutil.rmtree(src, ignore_errors=True)
        shutil.copytree(moved, src)
    with pytest.raises(OutputExistsError):
        export_hf(src, tmp_path / "hf")


def test_cli_export(src, tmp_path, capsys):
    assert main(["data", "export", "yolo", "--dir", str(src), "--out", str(tmp_path / "y")]) == 0
    assert (tmp_path / "y" / "data.yaml").is_file()
    assert main(["data", "export", "llava", "--dir", str(src), "--out", str(tmp_path / "y")]) == 2
    assert "not empty" in capsys.readouterr().err
