"""Real-data adapters: generic manifest, MeganePro MDS-1 converter, §4.1 mix."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from spbench import cli
from spbench.data.adapters.combine import mix_manifests, mix_samples
from spbench.data.adapters.manifest import (
    InvalidManifestError,
    describe_rows,
    load_grasp_mapping,
    load_manifest,
    load_manifest_table,
)
from spbench.data.adapters.mds1 import (
    candidate_frames,
    convert_mds1,
    load_mds1_labels,
    read_subject,
    sample_uniform,
)
from spbench.data.adapters.mds1_frames import InvalidMds1Error
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.splits import make_split


@pytest.fixture
def adapt_cli(monkeypatch):
    """`spbench adapt …` through spbench.cli.main (the lead wires it; here we add it)."""
    monkeypatch.setitem(cli.COMMANDS, "adapt", "spbench.cli.adapters:datasets_cli")
    return cli.main


def write_images(folder, names, size=(8, 6)):
    for i, name in enumerate(names):
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.new("RGB", size, (i % 256, 0, 0)).save(path)


MAPPING_YAML = """
vocabulary: v1
grasp_names:
  Power Sphere: 11
  cylindrical: large_diameter
  pen grip: 20
  Lateral: 16
drop: [rest]
"""


def toy_manifest(tmp_path, n=12):
    objects = ["ball", "bottle", "pen", "card"]
    grasps = {"ball": "Power Sphere", "bottle": "cylindrical", "pen": "pen grip", "card": "Lateral"}
    rows = []
    for i in range(n):
        obj = objects[i % 4]
        rows.append(
            {
                "image_path": f"img/{obj}/{i:03d}.png",
                "object_type": obj,
                "grasp_type": grasps[obj],
                "gaze_x": (i + 0.5) / n,
                "gaze_y": 1 - (i + 0.5) / n,
                "subject": f"p{i % 3}",
            }
        )
    frame = pd.DataFrame(rows)
    write_images(tmp_path, frame["image_path"])
    (tmp_path / "map.yaml").write_text(MAPPING_YAML)
    return frame


# ------------------------------------------------------------------------ manifest adapter


@pytest.mark.parametrize("fmt", ["csv", "parquet", "folder"])
def test_manifest_round_trip(tmp_path, fmt):
    frame = toy_manifest(tmp_path)
    frame.loc[len(frame)] = {
        "image_path": "img/x.png",
        "object_type": "hand",
        "grasp_type": "rest",
        "gaze_x": 0.5,
        "gaze_y": 0.5,
        "subject": "p0",
    }  # dropped; image need not exist
    if fmt == "csv":
        target = tmp_path / "m.csv"
        frame.to_csv(target, index=False)
    elif fmt == "parquet":
        target = tmp_path / "m.parquet"
        frame.to_parquet(target, index=False)
    else:
        target = tmp_path
        frame.rename(columns={"image_path": "file_name"}).to_csv(tmp_path / "metadata.csv", index=False)
    checked = load_manifest_table(target, mapping=tmp_path / "map.yaml")
    out = checked.samples
    assert checked.n_dropped == 1 and len(out) == 12
    pd.testing.assert_frame_equal(out, load_manifest(target, mapping=tmp_path / "map.yaml"))
    expected = {"ball": "power_sphere", "bottle": "large_diameter", "pen": "writing_tripod", "card": "lateral_pinch"}
    assert (out["grasp_type"] == out["object_type"].map(expected)).all()
    assert list(out.columns[:8]) == [
        "sample_id",
        "image",
        "image_path",
        "object_type",
        "grasp_type",
        "source_grasp",
        "gaze_x",
        "gaze_y",
    ]
    assert out["sample_id"].tolist() == [p[:-4] for p in frame["image_path"][:12]]
    np.testing.assert_allclose(out["gaze_x"], frame["gaze_x"][:12])
    assert out["subject"].tolist() == frame["subject"][:12].tolist()  # pass-through column
    for image, rel in zip(out["image"], out["image_path"]):
        assert image.endswith(rel) and Image.open(image).size == (8, 6)
    # the normalised table splits like any other
    split = make_split(out, seed=0, unseen_share=0.5)
    assert len(split.seen_object_types) == 4  # every grasp type has one object type: all stay seen


def test_manifest_bad_input_one_error_listing_rows(tmp_path, adapt_cli, capsys):
    frame = toy_manifest(tmp_path, n=20)
    (tmp_path / frame.loc[3, "image_path"]).unlink()
    (tmp_path / frame.loc[7, "image_path"]).unlink()
    frame.loc[[1, 5, 9, 13, 17, 2], "grasp_type"] = ["fist", "fist", "hook", "fist", "fist", "fist"]
    frame.loc[[0, 4, 8, 12, 16, 19, 11], "gaze_x"] = [1.2, -0.1, np.nan, 1.01, 2, 3, 4]
    frame.loc[10, "grasp_type"] = "Power Sphere"  # 'pen' (row 10) now has two grasp types: allowed (v1.1)
    frame["group"] = frame["object_type"]
    frame.loc[14, "group"] = "other"  # 'pen' (rows 3, 7, 11, 15, 19) now lies in two groups
    frame.to_csv(tmp_path / "m.csv", index=False)
    with pytest.raises(InvalidManifestError) as err:
        load_manifest(tmp_path / "m.csv", mapping=tmp_path / "map.yaml")
    problems = err.value.problems
    assert len(problems) == 4
    text = "\n".join(problems)
    assert "image files missing for rows 4, 8 (2 in total)" in text
    assert "unknown grasp names 'fist', 'hook' in rows 2, 3, 6, 10, 14 (and 1 more; 6 in total)" in text
    assert "gaze_x missing or outside [0, 1] in rows 1, 5, 9, 12, 13 (and 2 more; 7 in total)" in text
    assert "('pen': other, pen) in rows 3, 7, 11, 15, 19 (5 in total)" in text
    assert "more than one grasp" not in text
    out = tmp_path / "normalised.parquet"
    assert (
        adapt_cli(
            [
                "adapt",
                "manifest-check",
                str(tmp_path / "m.csv"),
                "--mapping",
                str(tmp_path / "map.yaml"),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert capsys.readouterr().err.count("error:") == 4
    assert not out.exists() and not list(tmp_path.glob(".normalised*"))


def test_manifest_messages_show_plain_values(tmp_path):
    """Values in messages are plain Python (1.5, 'x'), never numpy reprs (np.float64(1.5))."""
    frame = toy_manifest(tmp_path, n=8)
    frame.loc[2, "gaze_x"] = 1.5
    frame.loc[[4, 5], "gaze_y"] = [np.nan, -2.0]
    frame.loc[6, "image_path"] = "img/none.png"
    frame.loc[1, "grasp_type"] = "fist"
    frame.loc[7, "grasp_type"] = "Power Sphere"  # 'card' now has two grasp types (allowed)
    frame.to_csv(tmp_path / "m.csv", index=False)
    frame.to_parquet(tmp_path / "m.parquet", index=False)
    for name in ("m.csv", "m.parquet"):
        with pytest.raises(InvalidManifestError) as err:
            load_manifest(tmp_path / name, mapping=tmp_path / "map.yaml")
        text = str(err.value)
        assert "np." not in text and "numpy" not in text
        assert "gaze_x missing or outside [0, 1] in row 3 (1 in total) (first value: 1.5)" in text
        assert "gaze_y missing or outside [0, 1] in rows 5, 6 (2 in total) (first value: missing)" in text
        assert "(first: 'img/none.png' under" in text and "unknown grasp names 'fist'" in text
        assert "'card'" not in text
    # mapping targets given as numpy values (a dict built in code) are shown plainly too
    from spbench.data.adapters.manifest import grasp_mapping_from_dict, plain, show

    with pytest.raises(InvalidManifestError) as err:
        grasp_mapping_from_dict({"grasp_names": {"a": np.int64(9), "b": np.float64(2.5)}})
    text = str(err.value)
    assert "np." not in text and "Feix number 9" in text and "maps to 2.5" in text
    assert plain(np.int64(3)) == 3 and type(plain(np.int64(3))) is int
    assert type(plain(np.float32(0.5))) is float and plain(np.str_("x")) == "x" and plain(np.nan) is None
    assert show(np.float64(1.5)) == "1.5" and show("a") == "'a'" and show(None) == "missing"


def test_manifest_check_cli_writes_table(tmp_path, adapt_cli, capsys):
    toy_manifest(tmp_path).to_csv(tmp_path / "m.csv", index=False)
    out = tmp_path / "n.parquet"
    assert (
        adapt_cli(
            [
                "adapt",
                "manifest-check",
                str(tmp_path / "m.csv"),
                "--mapping",
                str(tmp_path / "map.yaml"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "12 samples, 4 object types" in capsys.readouterr().out
    assert pd.read_parquet(out)["grasp_type"].nunique() == 4
    assert (
        adapt_cli(
            [
                "adapt",
                "manifest-check",
                str(tmp_path / "m.csv"),
                "--mapping",
                str(tmp_path / "map.yaml"),
                "--out",
                str(out),
            ]
        )
        == 2
    )


def test_identity_mapping_and_other_problems(tmp_path):
    frame = toy_manifest(tmp_path, n=4)
    frame["grasp_type"] = ["power_sphere", "large_diameter", "writing_tripod", "lateral_pinch"]
    frame["sample_id"] = ["a", "b", "b", ""]
    frame["box_x0"], frame["box_y0"], frame["box_x1"], frame["box_y1"] = 0.1, 0.1, [0.5, 0.5, 0.05, 0.5], 0.9
    frame.to_csv(tmp_path / "m.csv", index=False)
    with pytest.raises(InvalidManifestError) as err:
        load_manifest(tmp_path / "m.csv")
    text = str(err.value)
    assert "empty sample_id in row 4 (1 in total)" in text
    assert "duplicate sample ids in rows 2, 3" in text
    assert "boxes outside [0, 1] or with x0 > x1 / y0 > y1 in row 3 (1 in total)" in text
    with pytest.raises(InvalidManifestError, match="gaze columns come together"):
        load_manifest(_write(tmp_path / "n.csv", frame.drop(columns=["gaze_y"])))
    with pytest.raises(InvalidManifestError, match="missing column"):
        load_manifest(_write(tmp_path / "n.csv", frame.drop(columns=["object_type"])))


def test_manifest_per_sample_labels_and_units(tmp_path, adapt_cli, capsys):
    # Friction 1 (issue 9): 'object type(s) carry more than one grasp type' stopped manifest-check.
    frame = toy_manifest(tmp_path, n=12)
    frame.loc[[0, 4], "grasp_type"] = "Lateral"  # two of the three balls grasped laterally
    frame["object_id"] = [f"{o}-{i % 2}" for i, o in enumerate(frame["object_type"])]
    frame["group"] = frame["object_type"].map({"ball": "round", "bottle": "round", "pen": "flat", "card": "flat"})
    frame.to_csv(tmp_path / "m.csv", index=False)
    checked = load_manifest_table(tmp_path / "m.csv", mapping=tmp_path / "map.yaml")
    out = checked.samples
    assert out.loc[out["object_type"] == "ball", "grasp_type"].tolist() == [
        "lateral_pinch",
        "lateral_pinch",
        "power_sphere",
    ]
    assert out["group"].tolist() == frame["group"].tolist() and out["object_id"].tolist() == frame["object_id"].tolist()
    assert checked.focus == "gaze" and "focus" not in out.columns
    assert adapt_cli(["adapt", "manifest-check", str(tmp_path / "m.csv"), "--mapping", str(tmp_path / "map.yaml")]) == 0
    text = capsys.readouterr().out
    # ball: lateral_pinch ×2, power_sphere ×1 → its one power_sphere photo is off the majority: 1 of 12
    assert "label noise: 1 of 12 samples (8.3 %) differ from their object type's majority grasp" in text


def test_manifest_without_gaze_is_marked_focus_none(tmp_path):
    # Friction 5 (issue 9): gaze was mandatory.
    frame = toy_manifest(tmp_path, n=8).drop(columns=["gaze_x", "gaze_y"])
    frame.to_csv(tmp_path / "m.csv", index=False)
    checked = load_manifest_table(tmp_path / "m.csv", mapping=tmp_path / "map.yaml")
    out = checked.samples
    assert checked.focus == "none" and (out["focus"] == "none").all()
    assert (out["gaze_x"] == 0.5).all() and (out["gaze_y"] == 0.5).all()


def test_mapping_vocabulary_is_the_run_vocabulary(tmp_path):
    # Friction 2 (issue 9): the mapping file's `vocabulary:` was ignored (the CLI default v1 won).
    from spbench.errors import InvalidVocabularyError

    frame = toy_manifest(tmp_path, n=8)
    frame["grasp_type"] = np.where(frame["object_type"].isin(["ball", "bottle"]), "Palmar Pinch", "Side")
    frame.to_csv(tmp_path / "m.csv", index=False)
    (tmp_path / "vocab").mkdir()
    (tmp_path / "vocab" / "two.yaml").write_text(
        "name: two\ngrasp_types:\n  - {id: palmar_pinch, feix: 9}\n  - {id: lateral, feix: 16}\n"
    )
    (tmp_path / "g.yaml").write_text("vocabulary: vocab/two.yaml\ngrasp_names:\n  Palmar Pinch: 9\n  Side: 16\n")
    checked = load_manifest_table(tmp_path / "m.csv", mapping=tmp_path / "g.yaml")  # relative to the mapping file
    out = checked.samples
    assert checked.vocabulary == "two" and set(out["grasp_type"]) == {"palmar_pinch", "lateral"}
    # the same vocabulary by path: agrees (content, not name vs path)
    load_manifest(tmp_path / "m.csv", mapping=tmp_path / "g.yaml", vocabulary=str(tmp_path / "vocab" / "two.yaml"))
    with pytest.raises(InvalidVocabularyError) as err:
        load_manifest(tmp_path / "m.csv", mapping=tmp_path / "g.yaml", vocabulary="v1")
    text = str(err.value)
    assert "mapping file" in text and "'two'" in text and "--vocabulary" in text and "'v1'" in text


def _write(path, frame):
    frame.to_csv(path, index=False)
    return path


def test_mapping_file_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grasp_names:\n  prismatic pinch: 9\n  hook: fist\n  ok: 11\ndrop: [ok]\n")
    with pytest.raises(InvalidManifestError) as err:
        load_grasp_mapping(bad)
    text = str(err.value)
    assert "Feix number 9" in text and "'fist'" in text and "both mapped and dropped" in text
    assert describe_rows([0]) == "row 1 (1 in total)"


# ------------------------------------------------------------------------------ MDS-1

FPS = 25.0
DURATION = 4.0  # seconds of video per subject
RATE = 100.0  # Hz of the MATLAB streams


def grasp_at(t, subject_index):
    """The fixture's label stream: rest, then grasp codes in 0.5 s blocks."""
    codes = np.array([0, 1, 1, 0, 5, 5, 0, 2]) if subject_index == 0 else np.array([0, 4, 4, 0, 8, 8, 0, 6])
    return codes[np.minimum((np.asarray(t) / 0.5).astype(int), len(codes) - 1)]


def object_for(code):
    return {0: 0, 1: 3, 2: 4, 5: 1, 4: 2, 8: 5, 6: 6, 7: 7}[int(code)]


def write_mds1(root, *, with_unmapped=False, video=False):
    """Two subjects: .mat streams at 100 Hz and 25 fps frames whose red channel is the frame number."""
    from scipy.io import savemat

    root.mkdir(parents=True, exist_ok=True)
    for s, subject in enumerate(("S010", "S011")):
        ts = np.arange(0, DURATION, 1 / RATE)
        grasp = grasp_at(ts, s)
        if with_unmapped and s == 1:
            grasp = np.where(grasp == 6, 7, grasp)  # code 7 = prismatic pinch (Feix 9): not in v1
        gaze = np.column_stack([0.1 + 0.8 * ts / DURATION, 0.9 - 0.8 * ts / DURATION])
        invalid = ((ts > 1.0) & (ts < 1.25)).astype(np.uint8)  # a blink inside grasp block 2
        savemat(
            root / f"{subject}.mat",
            {
                "ts": ts.reshape(-1, 1),
                "grasp": grasp.reshape(-1, 1).astype(np.int16),
                "object": np.array([object_for(c) for c in grasp]).reshape(-1, 1).astype(np.int16),
                "gazepoint": gaze,
                "gazepoint_invalid": invalid.reshape(-1, 1),
                "emg": np.zeros((len(ts), 2)),
            },
        )
        n = int(DURATION * FPS)
        if video:
            import imageio.v3 as iio

            frames = np.zeros((n, 16, 16, 3), dtype=np.uint8)
            frames[:, :, :, 0] = (np.arange(n) * 2)[:, None, None]
            iio.imwrite(root / f"{subject}.mp4", frames, fps=FPS, codec="libx264", quality=10)
        else:
            folder = root / subject
            folder.mkdir()
            for f in range(n):
                Image.new("RGB", (16, 12), (f, 7, 9)).save(folder / f"{f:06d}.png")


LABELS_YAML = """
confirmed: true
grasp_codes:
  1: {name: medium wrap, feix: 3}
  2: {name: lateral, feix: 16}
  4: {name: tripod, feix: 14}
  5: {name: power sphere, feix: 11}
  6: {name: precision disk, feix: 12}
  7: {name: prismatic pinch, feix: 9}
  8: {name: index finger extension, feix: 17}
object_codes: {1: ball, 2: cube, 3: bottle, 4: key, 5: knife, 6: lid}
"""


def test_mds1_convert_round_trip(tmp_path):
    root = tmp_path / "mds1"
    write_mds1(root)
    (tmp_path / "labels.yaml").write_text(LABELS_YAML)
    manifest = convert_mds1(
        root,
        tmp_path / "out",
        n_frames=60,
        seed=3,
        labels=tmp_path / "labels.yaml",
        fps=FPS,
        progress=False,
        image_format="png",
    )  # lossless: pixels identify frames
    table = load_manifest(manifest)
    report = json.loads((tmp_path / "out" / "conversion.json").read_text())
    assert report["labels_confirmed"] is True and report["n_samples"] == len(table) == 60
    # independent recomputation of every candidate: non-rest, gaze valid, per subject
    n = int(DURATION * FPS)
    t = np.arange(n) / FPS
    expected_candidates = sum(int(((grasp_at(t, s) != 0) & ~((t > 1.0) & (t < 1.25))).sum()) for s in (0, 1))
    assert report["candidates"] == expected_candidates
    codes_to_grasp = {
        1: "medium_wrap",
        2: "lateral_pinch",
        4: "tripod",
        5: "power_sphere",
        6: "precision_disk",
        8: "index_finger_extension",
    }
    names = {1: "ball", 2: "cube", 3: "bottle", 4: "key", 5: "knife", 6: "lid"}
    for row in table.itertuples():
        s = 0 if row.subject == "S010" else 1
        time = row.frame / FPS
        code = int(grasp_at(time, s))
        assert code != 0 and not (1.0 < time < 1.25)
        assert row.grasp_type == codes_to_grasp[code]
        assert row.object_type == names[object_for(code)]
        assert row.gaze_x == pytest.approx(0.1 + 0.8 * time / DURATION, abs=1e-9)
        assert row.gaze_y == pytest.approx(0.9 - 0.8 * time / DURATION, abs=1e-9)
        pixel = np.asarray(Image.open(row.image))[0, 0]
        assert tuple(pixel) == (row.frame, 7, 9)  # the right frame was extracted
    assert table["sample_id"].is_unique
    # determinism: same seed, same frames; different seed, different frames
    again = convert_mds1(
        root, tmp_path / "out2", n_frames=60, seed=3, labels=tmp_path / "labels.yaml", fps=FPS, progress=False
    )
    assert pd.read_csv(again).drop(columns="image_path").equals(pd.read_csv(manifest).drop(columns="image_path"))
    other = convert_mds1(
        root, tmp_path / "out3", n_frames=60, seed=4, labels=tmp_path / "labels.yaml", fps=FPS, progress=False
    )
    assert set(pd.read_csv(other)["sample_id"]) != set(pd.read_csv(manifest)["sample_id"])
    with pytest.raises(OutputExistsError):
        convert_mds1(root, tmp_path / "out", n_frames=5, labels=tmp_path / "labels.yaml", progress=False)


def test_mds1_unmapped_codes_and_nothing_half_written(tmp_path, adapt_cli, capsys):
    root = tmp_path / "mds1"
    write_mds1(root, with_unmapped=True)
    (tmp_path / "labels.yaml").write_text(LABELS_YAML)
    out = tmp_path / "out"
    args = [
        "adapt",
        "mds1-convert",
        str(root),
        "--out",
        str(out),
        "--labels",
        str(tmp_path / "labels.yaml"),
        "--n-frames",
        "500",
        "--fps",
        "25",
    ]
    assert adapt_cli(args) == 2
    assert "7 (prismatic pinch)" in capsys.readouterr().err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    assert adapt_cli([*args, "--drop-unmapped"]) == 0
    table = load_manifest(out / "manifest.csv")
    report = json.loads((out / "conversion.json").read_text())
    n_unmapped = int((np.arange(int(DURATION * FPS)) / FPS >= 3.5).sum())  # subject 1's last block
    assert report["dropped_unmapped"] == n_unmapped
    assert "prismatic" not in " ".join(table["source_grasp_name"])
    assert len(table) == report["candidates"] - n_unmapped  # n_frames exceeded the pool: all kept


def test_mds1_pure_parts_and_bad_files(tmp_path):
    from scipy.io import savemat

    labels = load_mds1_labels()  # the shipped file
    assert labels.confirmed is False and len(labels.grasps) == 10
    assert labels.grasps[5] == ("power sphere", "power_sphere") and labels.grasps[9][1] is None
    write_mds1(tmp_path / "d")
    record = read_subject(tmp_path / "d" / "S010.mat")
    cand = candidate_frames(record, fps=FPS, n_video_frames=100, offset_s=0.0)
    # the stream ends at 3.99 s: frame 100 (4.00 s) is within half a frame (0.02 s), 101 is not
    cand_late = candidate_frames(record, fps=FPS, n_video_frames=200, offset_s=0.0)
    assert cand["frame"].max() == 99 and cand_late["frame"].max() == 100
    shifted = candidate_frames(record, fps=FPS, n_video_frames=100, offset_s=0.5)
    assert shifted["t"].min() >= 0.5 and len(shifted) != len(cand)
    pick = sample_uniform(cand, 10, seed=0)
    assert len(pick) == 10 and pick["frame"].is_monotonic_increasing
    savemat(tmp_path / "bad.mat", {"ts": np.arange(5.0).reshape(-1, 1), "grasp": np.zeros((4, 1))})
    with pytest.raises(InvalidMds1Error, match="missing field"):
        read_subject(tmp_path / "bad.mat")
    savemat(
        tmp_path / "bad2.mat",
        {
            "ts": np.arange(5.0),
            "grasp": np.zeros(4),
            "object": np.zeros(5),
            "gazepoint": np.zeros((5, 3)),
            "gazepoint_invalid": np.zeros(5),
        },
    )
    with pytest.raises(InvalidMds1Error) as err:
        read_subject(tmp_path / "bad2.mat")
    assert "grasp has 4 rows" in str(err.value) and "shape (5, 3)" in str(err.value)
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "S1.mat").write_bytes((tmp_path / "d" / "S010.mat").read_bytes())
    with pytest.raises(InvalidMds1Error, match="no scene video"):
        convert_mds1(tmp_path / "e", tmp_path / "o", progress=False)


def test_mds1_video_route(tmp_path):
    pytest.importorskip("imageio")
    pytest.importorskip("imageio_ffmpeg")
    root = tmp_path / "v"
    write_mds1(root, video=True)
    (tmp_path / "labels.yaml").write_text(LABELS_YAML)
    manifest = convert_mds1(
        root, tmp_path / "out", n_frames=20, labels=tmp_path / "labels.yaml", progress=False, drop_unmapped=True
    )
    table = load_manifest(manifest)
    for row in table.itertuples():  # lossy codec: red channel ≈ 2 × frame number
        assert abs(int(np.asarray(Image.open(row.image))[8, 8, 0]) - 2 * row.frame) <= 6


# -------------------------------------------------------------------------------- mix


def test_mix_primary_rule_round_trip(tmp_path, adapt_cli, capsys):
    a_dir, b_dir = tmp_path / "hands", tmp_path / "mds"
    rows_a = [("mug", "medium_wrap"), ("ball", "power_sphere"), ("pen", "writing_tripod")]
    rows_b = [("cup", "lateral_tripod"), ("ball", "precision_sphere"), ("key", "lateral_pinch")]
    for folder, rows in ((a_dir, rows_a), (b_dir, rows_b)):
        folder.mkdir()
        frame = pd.DataFrame(
            [
                {"image_path": f"i/{o}{k}.png", "object_type": o, "grasp_type": g, "gaze_x": 0.5, "gaze_y": 0.5}
                for o, g in rows
                for k in range(3)
            ]
        )
        write_images(folder, frame["image_path"])
        frame.to_csv(folder / "manifest.csv", index=False)
    (tmp_path / "aliases.yaml").write_text("cup: mug\n")
    a = load_manifest(a_dir / "manifest.csv")
    b = load_manifest(b_dir / "manifest.csv")
    mixed, report = mix_samples(a, b, aliases={"cup": "mug"}, names=("handsv2", "mds1"))
    assert {r["object_type"]: (r["from"], r["to"]) for r in report["relabelled"]} == {
        "ball": ("precision_sphere", "power_sphere"),
        "mug": ("lateral_tripod", "medium_wrap"),
    }
    assert report["common"] == ["ball", "mug"] and report["object_types"]["total"] == 4
    b_rows = mixed[mixed["source"] == "mds1"]
    assert (b_rows.loc[b_rows["object_type"] == "key", "grasp_type"] == "lateral_pinch").all()
    assert (b_rows.loc[b_rows["object_type"] == "ball", "source_grasp_type"] == "precision_sphere").all()
    with pytest.raises(InvalidManifestError, match="2 common object type"):
        mix_samples(a, b, rule="strict", aliases={"cup": "mug"})
    out = tmp_path / "mixed" / "mix.csv"
    assert (
        adapt_cli(
            [
                "adapt",
                "mix",
                str(a_dir / "manifest.csv"),
                str(b_dir / "manifest.csv"),
                "--out",
                str(out),
                "--aliases",
                str(tmp_path / "aliases.yaml"),
            ]
        )
        == 0
    )
    assert "2 relabelled" in capsys.readouterr().out
    loaded = load_manifest(out)
    assert len(loaded) == 18 and loaded["sample_id"].str.startswith(("handsv2:", "mds1:")).all()
    assert loaded.groupby("object_type")["grasp_type"].nunique().max() == 1
    assert json.loads((tmp_path / "mixed" / "mix.csv.mix.json").read_text())["rule"] == "primary"
    # strict refuses and writes nothing
    out2 = tmp_path / "mixed" / "strict.csv"
    with pytest.raises(InvalidInputError):
        mix_manifests(a_dir / "manifest.csv", b_dir / "manifest.csv", out2, rule="strict")
    assert not out2.exists()
