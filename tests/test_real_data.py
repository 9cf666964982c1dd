"""Your own real photos, end to end (docs/real-data.md, issue 9).

A small folder in the real-data format is made here: photos drawn with PIL
(objects off-centre, on a plain background), a CSV of per-sample grasp
labels with label noise, categories (groups) holding several object types and
several physical objects each, a vocabulary of the dataset's own and no gaze.
It goes through the documented route: manifest-check, a frozen user split,
evaluate, score, submit and the leaderboard.  Each of the six frictions of
issue 9 has a test here or in the module tests named in the docstrings.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image, ImageDraw

from spbench.cli import main
from spbench.io import file_sha256

HERE = Path(__file__).parent
CHATTY = f"{HERE / 'plugins' / 'chatty.py'}:ChattyModel"

#: category → (majority grasp, colour); two object types per category, two physical objects each
CATEGORIES = {
    "mug": ("Power", (200, 40, 40)),
    "bottle": ("Power", (40, 160, 40)),
    "can": ("Power", (200, 200, 40)),
    "pen": ("Palmar Pinch", (40, 40, 200)),
    "coin": ("Palmar Pinch", (200, 120, 40)),
    "key": ("Lateral", (120, 40, 160)),
    "card": ("Lateral", (40, 180, 180)),
    "spoon": ("Lateral", (90, 90, 90)),
}
UNSEEN = ("can", "coin", "card")
OTHER = {"Power": "Lateral", "Palmar Pinch": "Power", "Lateral": "Palmar Pinch"}
VOCABULARY = """name: cncr3
grasp_types:
  - {id: power, display_name: Power, feix: 1}
  - {id: palmar_pinch, display_name: Palmar pinch, feix: 9}
  - {id: lateral, display_name: Lateral, feix: 16}
"""
MAPPING = """vocabulary: cncr3.yaml   # relative to this file
grasp_names:
  Power: 1
  Palmar Pinch: 9
  Lateral: 16
"""


def make_photo_folder(root: Path) -> Path:
    """``root/photos/*.jpg``, ``root/labels.csv`` (no gaze), ``root/grasps.yaml``, ``root/cncr3.yaml``.

    8 categories × 2 object types × 2 physical objects × 3 photos = 96 photos; in
    every object type one photo (the last of object ``t``, so of the first object
    of type ``a`` and the second of type ``b``) carries another grasp than the
    type's majority: 1 in 6 off, in train, val and test alike.  The split column puts three whole
    categories in test, the second object of each seen type in val.
    """
    rng = np.random.default_rng(0)
    (root / "photos").mkdir(parents=True)
    rows = []
    for category, (grasp, colour) in CATEGORIES.items():
        for t in range(2):
            object_type = f"{category}-{'ab'[t]}"
            for o in range(2):
                object_id = f"{object_type}-{o}"
                for k in range(3):
                    name = f"photos/{object_id}-{k}.jpg"
                    image = Image.new("RGB", (64, 48), (235, 230, 220))
                    x, y = int(rng.integers(2, 40)), int(rng.integers(2, 24))  # off-centre
                    ImageDraw.Draw(image).ellipse((x, y, x + 20 + 2 * t, y + 20), fill=colour)
                    image.save(root / name, quality=90)
                    label = OTHER[grasp] if (o == t and k == 2) else grasp
                    side = "test" if category in UNSEEN else ("val" if o == 1 else "train")
                    rows.append(
                        {
                            "file_name": name,
                            "object_type": object_type,
                            "grasp_type": label,
                            "object_id": object_id,
                            "group": category,
                            "split": side,
                        }
                    )
    pd.DataFrame(rows).to_csv(root / "labels.csv", index=False)
    (root / "cncr3.yaml").write_text(VOCABULARY)
    (root / "grasps.yaml").write_text(MAPPING)
    return root / "labels.csv"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    return make_photo_folder(tmp_path_factory.mktemp("my-photos"))


def test_manifest_check_accepts_noisy_labels_without_gaze(photos, capsys):
    # Frictions 1 and 5: several grasps per object type, no gaze columns
    # (unit tests: tests/test_adapters.py::test_manifest_per_sample_labels_and_units and
    # ::test_manifest_without_gaze_is_marked_focus_none).
    root = photos.parent
    assert main(["adapt", "manifest-check", str(photos), "--mapping", str(root / "grasps.yaml")]) == 0
    out = capsys.readouterr().out
    assert "96 samples, 16 object types, 3 grasp types" in out
    assert "label noise: 16 of 96 samples (16.7 %) differ from their object type's majority grasp" in out
    assert "focus: none (no gaze columns); 8 groups, 32 object_ids" in out


@pytest.fixture(scope="module")
def run(photos, tmp_path_factory):
    """The documented route: freeze the user split, evaluate a trainable bundled baseline on it."""
    root = photos.parent
    frozen = root / "mysplits" / "user.json"
    assert (
        main(
            [
                "splits",
                "make",
                str(photos),
                "--mapping",
                str(root / "grasps.yaml"),
                "--split-column",
                "split",
                "--out",
                str(frozen),
            ]
        )
        == 0
    )
    out = tmp_path_factory.mktemp("runs") / "colour-histogram-seed0"  # submit reads the seed from the name
    code = main(
        [
            "evaluate",
            "colour-histogram",
            "--manifest",
            str(photos),
            "--mapping",
            str(root / "grasps.yaml"),
            "--vocabulary",
            str(root / "cncr3.yaml"),
            "--split-column",
            "split",
            "--out",
            str(out),
            "--bootstrap",
            "50",
            "--calibrators",
            "temperature",
            "--latency-samples",
            "3",
            "--no-figures",
            "--quiet",
        ]
    )
    assert code == 0
    return {"frozen": frozen, "out": out, "root": root}


def test_scores_carry_user_split_hash_noise_ceiling_and_both_chance_lines(run, photos):
    scores = json.loads((run["out"] / "scores" / "scores.json").read_text())
    # the split made from the column is the split `splits make --split-column` froze: same hash
    assert scores["split"]["split_hash"] == file_sha256(run["frozen"])
    assert scores["vocabulary"] == {"name": "cncr3", "grasp_types": ["power", "palmar_pinch", "lateral"]}
    assert scores["focus"] == "none"
    labels = pd.read_csv(photos)
    # independent count: per split, rows whose label is not their type's most frequent one
    majority = labels.groupby("object_type")["grasp_type"].agg(lambda g: g.value_counts().index[0])
    off = labels["grasp_type"] != labels["object_type"].map(majority)
    for split in ("train", "val", "test"):
        expected = off[labels["split"] == split].mean()
        assert scores["label_noise"][split]["off_majority"] == pytest.approx(expected)
        assert scores["label_noise"][split]["ceiling"] == pytest.approx(1 - expected)
    # independent: the train split's most frequent label (ties: vocabulary order power, palmar, lateral)
    train = labels[labels["split"] == "train"]
    order = ["Power", "Palmar Pinch", "Lateral"]
    counts = train["grasp_type"].value_counts()
    top = max(order, key=lambda g: (counts.get(g, 0), -order.index(g)))
    assert scores["chance_lines"]["uniform"] == pytest.approx(1 / 3)
    majority_class = scores["chance_lines"]["majority_class"]
    assert majority_class["grasp_type"] == {"Power": "power", "Palmar Pinch": "palmar_pinch", "Lateral": "lateral"}[top]
    assert majority_class["train_share"] == pytest.approx(counts[top] / len(train))
    test = labels[labels["split"] == "test"]
    assert majority_class["accuracy"]["unseen"] == pytest.approx((test["grasp_type"] == top).mean())
    assert scores["label_noise"]["train"]["off_majority"] > 0  # the fixture's noise reaches training
    assert scores["bootstrap"]["clusters"] == "group"
    run_json = json.loads((run["out"] / "run.json").read_text())
    assert run_json["focus"] == "none" and run_json["model"]["vocabulary"] == "learned"


def test_submission_and_leaderboard_say_no_gaze(run, capsys):
    subs = run["root"] / "subs"
    assert (
        main(
            [
                "submit",
                str(run["out"]),
                "--out",
                str(subs),
                "--name",
                "my-colour-histogram",
                "--author",
                "A. Tester",
                "--licence",
                "MIT",
                "--custom-split",
            ]
        )
        == 0
    )
    assert main(["leaderboard", "validate", str(subs)]) == 0
    site = run["root"] / "site"
    assert main(["leaderboard", "build", "--submissions", str(subs), "--out", str(site)]) == 0
    rows = pd.read_csv(site / "leaderboard.csv")
    assert rows["focus"].tolist() == ["no gaze"] * len(rows)
    assert "no gaze" in (site / "index.html").read_text()


def test_vocabularies_that_disagree_stop_the_run_naming_both(photos, tmp_path, capsys):
    # Friction 2: the mapping file's `vocabulary:` was ignored; `evaluate --manifest` ignored
    # --vocabulary and had no --mapping.
    root = photos.parent
    code = main(
        [
            "evaluate",
            "colour-histogram",
            "--manifest",
            str(photos),
            "--mapping",
            str(root / "grasps.yaml"),
            "--vocabulary",
            "v1",
            "--split-column",
            "split",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "grasps.yaml" in err and "'cncr3'" in err and "--vocabulary" in err and "'v1'" in err
    assert not (tmp_path / "r").exists()


def test_fixed_vocabulary_models_are_refused_with_what_to_do(photos, tmp_path, capsys):
    # Friction 4: `--vocabulary cncr5.yaml` alone refused uniform although it was passed, and
    # `-o vocabulary=cncr5.yaml` compared a path with a name.
    root = photos.parent
    common = [
        "--manifest",
        str(photos),
        "--mapping",
        str(root / "grasps.yaml"),
        "--split-column",
        "split",
        "--no-score",
        "--latency-samples",
        "0",
        "--quiet",
    ]
    assert main(["evaluate", "uniform", *common, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "fixed output over vocabulary 'v1' (13 classes" in err and "'cncr3' (3 classes" in err
    assert "-o vocabulary=" in err
    # a path to the same vocabulary is the same vocabulary (compared by content, not path vs name)
    from spbench.plugin import vocabulary_problem
    from spbench.vocabulary import load_vocabulary

    cncr3 = load_vocabulary(root / "cncr3.yaml")
    assert vocabulary_problem(str(root / "cncr3.yaml"), cncr3, model="uniform", fits=False) is None
    assert vocabulary_problem("v1", cncr3, model="uniform", fits=False) is not None
    assert vocabulary_problem("learned", cncr3, model="m", fits=True) is None
    assert "drop --no-fit" in vocabulary_problem("learned", cncr3, model="m", fits=False)


def test_quiet_silences_the_model_process(photos, tmp_path, capfd):
    # Friction 6: `--quiet` did not silence the progress bars of the model process.
    labels = pd.read_csv(photos)
    table = pd.DataFrame(
        {
            "sample_id": labels["file_name"],
            "split": labels["split"],
            "image": [str(photos.parent / f) for f in labels["file_name"]],
            "gaze_x": 0.5,
            "gaze_y": 0.5,
            "object_type": labels["object_type"],
            "grasp_type": "tripod",
        }
    )
    table.to_csv(tmp_path / "samples.csv", index=False)
    common = ["--samples", str(tmp_path / "samples.csv"), "--no-score", "--latency-samples", "0"]
    assert main(["evaluate", CHATTY, *common, "--out", str(tmp_path / "loud")]) == 0
    assert "chatty-fit-bar" in capfd.readouterr().err
    assert main(["evaluate", CHATTY, *common, "--quiet", "--out", str(tmp_path / "quiet")]) == 0
    captured = capfd.readouterr()
    assert "chatty-fit-bar" not in captured.err and "it/s" not in captured.err


def test_bundled_crops_use_the_whole_image_without_gaze():
    # Friction 5: with the image centre as the stand-in focus, the focus crop missed
    # off-centre objects.  Told `focus: none`, the bundled models look at the whole image.
    from spbench.baselines.colour_histogram import RESOLUTION, ColourHistogramModel
    from spbench.plugin import LabelledSamples

    image = np.zeros((*RESOLUTION, 3), dtype=np.uint8)
    image[:8, :8] = 255  # an object in the corner; the centre window (share 0.25) holds none of it
    focus = np.full((1, 2), 0.5, dtype=np.float32)
    model = ColourHistogramModel()
    assert model.features(image[None], focus)[0, 15] == 0.0  # no white in the centre window
    train = LabelledSamples(
        sample_ids=("a",),
        image_paths=("unused",),
        focus=focus,
        labels=np.array([0]),
        grasp_types=("power",),
        object_types=("mug",),
        extra={"focus": "none", "vocabulary": {"grasp_types": [{}, {}, {}]}},
    )
    from spbench.baselines.common import fit_context

    n_classes, whole = fit_context(train, model.vocabulary, model.n_classes)
    assert (n_classes, whole) == (3, True)
    model.whole_image = True
    # white is the top bin of each channel: 64 of 4096 pixels
    assert model.features(image[None], focus)[0, 15] == pytest.approx(64 / 4096)


def test_a_minutes_long_hidden_step_says_so_first(tmp_path, monkeypatch, capsys):
    # Friction 6: the attribute model rendered its corpus (minutes) without a word.
    import spbench.baselines.attribute_bottleneck as ab

    calls = []
    monkeypatch.setattr(ab, "corpus_dir", lambda *params: tmp_path / "not-rendered-yet")
    monkeypatch.setattr(ab, "ensure_corpus", lambda *params, progress=True: calls.append(progress) or tmp_path)

    class Stub:
        NAME, corpus, corpus_params = ab.AttributeBottleneck.NAME, None, (150, 8, 128, 0, True)

    monkeypatch.delenv("SPBENCH_QUIET", raising=False)
    assert ab.AttributeBottleneck.corpus_folder(Stub()) == tmp_path
    err = capsys.readouterr().err
    assert "attribute-bottleneck: rendering its attribute corpus (1200 images, several minutes" in err
    monkeypatch.setenv("SPBENCH_QUIET", "1")
    ab.AttributeBottleneck.corpus_folder(Stub())
    assert capsys.readouterr().err == "" and calls == [True, False]
