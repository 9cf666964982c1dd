"""Trust (issue 11, item 6): a submission is data, never files to follow or numbers to believe.

Each hostile submission below passed `leaderboard validate` before (and was
published by `build`); each is now refused, or cleaned where cleaning is the
rule (CSV cells).  Submitted figures are never published (tests/test_verification.py).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from spbench.cli import main
from spbench.data.datasets import truth_table
from spbench.errors import InvalidSubmissionError
from spbench.io import file_sha256
from spbench.leaderboard.build import build_site
from spbench.submission.checks import load_submission
from spbench.submission.make import make_submission
from spbench.submission.verify import csv_safe, score_differences
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


def _run(base: Path, seed: int = 0) -> Path:
    truth = truth_table("graspsynth-v1", f"seed{seed}", size="tiny")
    rng = np.random.default_rng(seed)
    labels = V1.encode(truth["grasp_type"])
    probs = rng.dirichlet(np.ones(13), size=len(truth))
    probs[np.arange(len(truth)), labels] += rng.random(len(truth)) * 1.5
    probs /= probs.sum(axis=1, keepdims=True)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", truth["sample_id"].to_numpy())
    run = base / f"toy-seed{seed}"
    run.mkdir(parents=True)
    frame.to_parquet(run / "predictions.parquet", index=False)
    meta = {
        "name": "toy",
        "version": "1",
        "parameters": 10,
        "roles": ["edge"],
        "uses_focus_point": True,
        "uses_depth": False,
        "latency_source": "measured",
        "vocabulary": "v1",
        "description": '=HYPERLINK("https://evil.example","click")',
    }
    (run / "run.json").write_text(json.dumps({"model": meta}))
    assert (
        main(
            [
                "score",
                str(run / "predictions.parquet"),
                "--dataset",
                "graspsynth-v1",
                "--split",
                f"seed{seed}",
                "--size",
                "tiny",
                "--out",
                str(run / "scores"),
                "--bootstrap",
                "20",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    return run


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """A valid one-seed submission (predictions included), made by `spbench submit`'s library call."""
    base = tmp_path_factory.mktemp("trust-subs")
    sub = make_submission([_run(base / "runs")], base / "subs", authors=["A"], licence="MIT")
    return sub.path


@pytest.fixture()
def entry(clean, tmp_path) -> Path:
    """A fresh copy of the clean submission to tamper with."""
    target = tmp_path / "subs" / clean.name
    shutil.copytree(clean, target)
    return target


def _problems(folder: Path) -> str:
    with pytest.raises(InvalidSubmissionError) as err:
        load_submission(folder)
    return str(err.value)


def _edit_scores(folder: Path, change) -> None:
    path = folder / "seed0" / "scores.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def test_the_clean_submission_is_valid_and_rescored(clean):
    sub = load_submission(clean)
    assert [s.rescored for s in sub.seeds] == [True]


def test_symlinked_figure_and_record_are_refused(entry, tmp_path):
    secret = tmp_path / "private.json"
    secret.write_text('{"password": "hunter2"}')
    (entry / "seed0" / "figures").mkdir(exist_ok=True)
    (entry / "seed0" / "figures" / "x.png").symlink_to("/etc/passwd")
    (entry / "seed0" / "run.json").unlink(missing_ok=True)
    (entry / "seed0" / "run.json").symlink_to(secret)
    text = _problems(entry)
    assert "x.png: is a symlink" in text and "run.json: is a symlink" in text
    with pytest.raises(InvalidSubmissionError):
        build_site(entry.parent, tmp_path / "site")
    assert not (tmp_path / "site").exists()


def test_symlinked_submission_yaml_is_not_read(entry, capsys):
    (entry / "submission.yaml").unlink()
    (entry / "submission.yaml").symlink_to("/etc/shadow" if Path("/etc/shadow").exists() else "/etc/passwd")
    assert main(["leaderboard", "validate", str(entry)]) == 2
    err = capsys.readouterr().err
    assert "is a symlink" in err
    assert "root:" not in err and "unknown field" not in err  # not a line of the file it points to


def test_a_fifo_in_a_submission_is_refused(entry):
    import os

    os.mkfifo(entry / "seed0" / "pipe")
    assert "not a regular file" in _problems(entry)


def test_edited_scores_are_refused_by_validate_and_build(entry, tmp_path, capsys):
    def edit(data):
        data["semantic_projection_accuracy"]["estimate"] = 0.99

    _edit_scores(entry, edit)
    text = _problems(entry)
    assert "semantic_projection_accuracy.estimate: submitted 0.99, re-scoring gives" in text
    assert main(["leaderboard", "validate", str(entry)]) == 2
    assert main(["leaderboard", "build", "--submissions", str(entry.parent), "--out", str(tmp_path / "s")]) == 2
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("field, value", [("truth_hash", "0" * 64), ("n", {"val": 1, "test": 5})])
def test_forged_truth_hash_and_counts_are_refused(entry, field, value):
    def edit(data):
        data[field] = value if field != "n" else {**data["n"], **value}

    _edit_scores(entry, edit)
    assert f"{field}" in _problems(entry)


def test_estimate_as_a_string_is_refused_not_dropped(entry):
    def edit(data):
        data["semantic_projection_accuracy"]["estimate"] = "0.5"

    _edit_scores(entry, edit)
    assert "'semantic_projection_accuracy.estimate' is '0.5'; expected a number" in _problems(entry)


def test_edited_predictions_are_refused(entry):
    path = entry / "seed0" / "predictions.parquet"
    frame = pd.read_parquet(path)
    frame.iloc[0, 1:] = frame.iloc[0, 1:].to_numpy()[::-1]
    frame.to_parquet(path, index=False)
    assert "does not match 'seeds.seed0.predictions_sha256'" in _problems(entry)


def test_predictions_and_hash_edited_together_are_refused_by_rescoring(entry):
    """Consistent lies: new predictions with their hash recorded, old scores kept."""
    path = entry / "seed0" / "predictions.parquet"
    frame = pd.read_parquet(path)
    probs = frame[list(V1.ids)].to_numpy()
    frame[list(V1.ids)] = np.roll(probs, 1, axis=1)
    frame.to_parquet(path, index=False)
    meta = yaml.safe_load((entry / "submission.yaml").read_text())
    meta["seeds"]["seed0"]["predictions_sha256"] = file_sha256(path)
    (entry / "submission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    assert "differs from re-scoring" in _problems(entry)


def test_frozen_split_entry_without_predictions_is_refused(entry):
    (entry / "seed0" / "predictions.parquet").unlink()
    assert "includes its predictions so that the leaderboard can re-score it" in _problems(entry)


def test_formula_cells_are_text_in_the_csv(entry, tmp_path):
    meta = yaml.safe_load((entry / "submission.yaml").read_text())
    meta["version"] = "=cmd|' /C calc'!A0"
    (entry / "submission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    build_site(entry.parent, tmp_path / "site")
    frame = pd.read_csv(tmp_path / "site" / "leaderboard.csv", dtype=str)
    assert frame["version"].tolist() == ["'=cmd|' /C calc'!A0"]
    assert csv_safe("-1") == "'-1" and csv_safe(-1.0) == -1.0 and csv_safe("fine") == "fine"


def test_score_differences_by_hand():
    a = {"x": {"estimate": 0.5, "low": 0.4}, "n": {"test": 10}, "toolkit_version": "0.0.1"}
    assert (
        score_differences(a, {"x": {"estimate": 0.5 + 1e-12, "low": 0.4}, "n": {"test": 10}, "toolkit_version": "9"})
        == []
    )
    lines = score_differences(a, {"x": {"estimate": 0.6, "low": 0.4}, "n": {"test": 11}})
    assert lines == [
        "n.test: submitted 10, re-scoring gives 11: differs by 1 (exact: must be equal): the file was edited, "
        "or made from other predictions",
        "x.estimate: submitted 0.5, re-scoring gives 0.6: differs by 0.1 (reduction: |a - b| <= 1e-12 + 1e-09·|b|)"
        ": the file was edited, or made from other predictions",
    ]
    assert score_differences({"a": 1}, {"b": 1}) == [
        "a: submitted 1, not produced by scoring",
        "b: missing (re-scoring gives 1)",
    ]


# ------------------------------------------------------------------------------------------ reproduction


@pytest.fixture()
def fake_tiny(tmp_path, monkeypatch):
    """GraspSynth tiny's sample ids with small random images (no rendering), as `ensure_generated` returns."""
    from PIL import Image

    from spbench.data import datasets, graspsynth

    folder = tmp_path / "gs-tiny"
    table = datasets.dataset_sample_table(size="tiny").copy()
    table["image"] = [f"images/{o}/{s}.png" for o, s in zip(table["object_type"], table["sample_id"])]
    rng = np.random.default_rng(0)
    for rel in table["image"]:
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(rng.integers(0, 256, size=(6, 6, 3), dtype=np.uint8)).save(folder / rel)
    table["gaze_x"], table["gaze_y"] = 0.5, 0.5
    table.to_parquet(folder / "metadata.parquet", index=False)
    monkeypatch.setattr(graspsynth, "ensure_generated", lambda size, seed=0, appearance="fixed": folder)
    return folder


def test_reproduce_marks_an_entry_reproduced_until_its_predictions_change(fake_tiny, tmp_path, capsys):
    from spbench.data import datasets
    from spbench.run import evaluate
    from spbench.submission.ledger import read_ledger
    from spbench.submission.verify import reproduction_status

    plugin = Path(__file__).parent / "plugins" / "valid.py"
    loaded = datasets.load_split_samples("graspsynth-v1", "seed0", size="tiny")
    samples = loaded.samples
    run = tmp_path / "runs" / "valid-seed0"
    evaluate(f"{plugin}:ValidModel", samples, run, latency_samples=0, progress=False, split_hash=loaded.provenance.hash)
    assert (
        main(
            [
                "score",
                str(run / "predictions.parquet"),
                "--dataset",
                "graspsynth-v1",
                "--split",
                "seed0",
                "--size",
                "tiny",
                "--out",
                str(run / "scores"),
                "--bootstrap",
                "10",
                "--no-figures",
                "--calibrators",
                "temperature",
            ]
        )
        == 0
    )
    sub = make_submission([run], tmp_path / "subs", authors=["A"], licence="MIT")
    ledger = tmp_path / "leaderboard" / "reproductions.json"
    assert reproduction_status(sub.path, sub.seeds, ledger) == "self-reported"
    with pytest.raises(InvalidSubmissionError, match="plugin/"):  # a plugin file must come with the entry
        main_reproduce(sub.path, ledger)
    (sub.path / "plugin").mkdir()
    shutil.copy(plugin, sub.path / "plugin" / "valid.py")
    record = main_reproduce(sub.path, ledger)
    assert record["reproduced"] and record["seeds"]["seed0"]["max_abs_difference"] == 0.0
    loaded = load_submission(sub.path)
    assert reproduction_status(sub.path, loaded.seeds, ledger) == "reproduced"
    assert reproduction_status(sub.path, loaded.seeds) == "self-reported"  # not in the toolkit's own ledger
    build_site(sub.path.parent, tmp_path / "site", ledger=ledger)
    assert "✓ reproduced</span>" in (tmp_path / "site" / "index.html").read_text()
    # other predictions than the ones that were checked are self-reported again
    assert (
        reproduction_status(sub.path, [type("S", (), {"name": "seed0", "predictions_sha256": "0" * 64})()])
        == "self-reported"
    )
    (entry,) = read_ledger(ledger).values()
    assert entry["format"] == "spbench-reproduction/1" and not (sub.path / "reproduced.json").exists()


def main_reproduce(folder: Path, ledger: Path) -> dict:
    from spbench.submission.reproduce import reproduce_submission

    return reproduce_submission(folder, progress=False, echo=lambda *_: None, ledger=ledger)
