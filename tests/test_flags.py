"""Per-sample model flags (ModelOutput.flags): validation, the predictions table, the runner, scores."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spbench.errors import InvalidPredictionsError
from spbench.run import evaluate, merge_shards
from spbench.tables.predictions import Predictions, read_predictions, validate_output, write_predictions
from spbench.vocabulary import default_vocabulary

PLUGINS = Path(__file__).parent / "plugins"
FLAGGING = f"{PLUGINS / 'valid.py'}:FlaggingModel"
K = 13


def _probs(n):
    return np.full((n, K), 1.0 / K)


def test_flags_are_checked_and_kept_as_booleans():
    ids = ["a", "b", "c"]
    preds = validate_output(_probs(3), ids, n_classes=K, flags={"no_box": [1, 0, 1], "odd": np.array([0, 0, 1])})
    assert preds.flags["no_box"].dtype == np.bool_
    assert preds.flag_counts() == {"no_box": 2, "odd": 1}
    assert preds.take(np.array([2, 0])).flags["no_box"].tolist() == [True, True]
    assert validate_output(_probs(3), ids, n_classes=K).flags is None
    with pytest.raises(InvalidPredictionsError) as err:
        validate_output(
            _probs(3),
            ids,
            n_classes=K,
            flags={"Bad-Name": [0, 0, 0], "short": [0, 1], "two": [0, 2, 1], "text": ["x", "y", "z"]},
        )
    text = str(err.value)
    assert "flag name 'Bad-Name' is not allowed" in text
    assert "flag 'short' has shape (2,); expected (3,)" in text
    assert "flag 'two' of samples 'b' (1 in total) is not true/false" in text
    assert "flag 'text' holds values of type <U1" in text
    with pytest.raises(InvalidPredictionsError, match="expected a dict"):
        validate_output(_probs(3), ids, n_classes=K, flags=[0, 1, 0])


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_flag_columns_round_trip_through_the_table(tmp_path, suffix):
    vocab = default_vocabulary()
    preds = Predictions(
        sample_ids=np.array(["a", "b", "c"]),
        probs=_probs(3).astype(np.float32),
        flags={"no_box": np.array([True, False, True])},
    )
    path = write_predictions(tmp_path / f"p{suffix}", preds, vocab)
    frame = pd.read_parquet(path) if suffix == ".parquet" else pd.read_csv(path)
    assert frame["flag_no_box"].tolist() == [True, False, True]
    back = read_predictions(path, vocab)
    assert back.flags["no_box"].tolist() == [True, False, True]


def test_flag_columns_with_gaps_or_typos_are_errors(tmp_path):
    vocab = default_vocabulary()
    frame = pd.DataFrame({"sample_id": ["a", "b"], **{g: [1.0 / K] * 2 for g in vocab.ids}})
    frame["flag_no_box"] = [True, None]
    frame.to_csv(tmp_path / "gap.csv", index=False)
    with pytest.raises(InvalidPredictionsError, match="'flag_no_box' has empty cells at samples 'b'"):
        read_predictions(tmp_path / "gap.csv", vocab)
    frame["flag_no_box"] = ["yes", "no"]
    frame.to_csv(tmp_path / "words.csv", index=False)
    with pytest.raises(InvalidPredictionsError, match=r"flag 'no_box' of samples 'a', 'b' \(2 in total\) is not"):
        read_predictions(tmp_path / "words.csv", vocab)
    frame = frame.drop(columns="flag_no_box").assign(flags_x=[0, 1])
    frame.to_csv(tmp_path / "typo.csv", index=False)
    with pytest.raises(InvalidPredictionsError, match="unknown columns 'flags_x'"):
        read_predictions(tmp_path / "typo.csv", vocab)


@pytest.fixture(scope="module")
def samples(tmp_path_factory) -> pd.DataFrame:
    from PIL import Image

    root = tmp_path_factory.mktemp("flag-samples")
    rng = np.random.default_rng(11)
    vocab = default_vocabulary()
    rows = []
    for i in range(12):
        path = root / f"img{i:02d}.png"
        Image.fromarray(rng.integers(0, 256, size=(10, 12, 3), dtype=np.uint8)).save(path)
        rows.append(
            {
                "sample_id": f"s{i:02d}",
                "split": "val" if i < 5 else "test",
                "image": str(path),
                "gaze_x": float(rng.uniform()),
                "gaze_y": float(rng.uniform()),
                "object_type": f"obj{i % 4}",
                "grasp_type": vocab.ids[i % 3],
            }
        )
    return pd.DataFrame(rows)


def test_runner_writes_flag_columns_counts_them_and_scoring_reports_them(samples, tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    result = evaluate(
        FLAGGING, samples, tmp_path / "run", batch_size=5, latency_samples=0, split_hash="abc", progress=False
    )
    table = pd.read_parquet(result.predictions).set_index("sample_id")
    expected = samples.set_index("sample_id")["gaze_x"] < 0.5  # computed here, not by the runner
    assert table["flag_left"].dtype == bool
    assert table["flag_left"].sort_index().tolist() == expected.sort_index().tolist()
    run = json.loads((result.out / "run.json").read_text())
    assert run["flags"] == {"left": int(expected.sum())}

    from spbench.scoring.score import score
    from spbench.tables.truth import read_truth

    vocab = default_vocabulary()
    scored = score(read_predictions(result.predictions, vocab), read_truth(result.truth, vocab), vocab).summary
    val = samples["split"] == "val"
    assert scored["model_flags"]["left"]["seen"]["count"] == int((samples.gaze_x[val] < 0.5).sum())
    assert scored["model_flags"]["left"]["unseen"]["share"] == pytest.approx(float((samples.gaze_x[~val] < 0.5).mean()))

    shards = [
        evaluate(
            FLAGGING,
            samples,
            tmp_path / f"shard{i}",
            batch_size=5,
            shard=(i, 2),
            latency_samples=0,
            split_hash="abc",
            progress=False,
        ).out
        for i in range(2)
    ]
    merged = pd.read_parquet(merge_shards(shards, tmp_path / "merged"))
    pd.testing.assert_frame_equal(merged, pd.read_parquet(result.predictions))


def test_a_model_that_changes_its_flag_names_is_stopped(samples, tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    with pytest.raises(InvalidPredictionsError, match="flags other.*first batch returned.*flags left"):
        evaluate(
            f"{FLAGGING}",
            samples,
            tmp_path / "run",
            batch_size=5,
            latency_samples=0,
            model_kwargs={"unstable": True},
            split_hash="abc",
            progress=False,
        )
