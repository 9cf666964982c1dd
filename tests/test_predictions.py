"""Predictions and ground-truth tables: formats, validation and joins."""

import numpy as np
import pandas as pd
import pytest

from spbench.errors import InvalidPredictionsError, InvalidTruthError, InvalidVocabularyError
from spbench.tables.predictions import read_predictions, validate_output, write_predictions
from spbench.tables.truth import align, read_truth, truth_from_frame
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")


def make_frame(n=4, k=13, seed=0):
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.ones(k), size=n)
    frame = pd.DataFrame(probs, columns=list(V1.ids))
    frame.insert(0, "sample_id", [f"s{i}" for i in range(n)])
    return frame


def write(frame, path):
    if path.suffix == ".parquet":
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip(tmp_path, suffix):
    frame = make_frame()
    frame["latency_ms"] = [1.0, 2.0, 3.0, 4.0]
    preds = read_predictions(write(frame, tmp_path / f"p{suffix}"), V1)
    assert preds.probs.dtype == np.float32 and preds.probs.shape == (4, 13)
    np.testing.assert_allclose(preds.probs, frame[list(V1.ids)].to_numpy(), atol=1e-7)
    assert preds.latency_ms.tolist() == [1.0, 2.0, 3.0, 4.0]
    preds2 = validate_output(
        preds.probs, preds.sample_ids, n_classes=13, features=np.ones((4, 3)), latency_ms=preds.latency_ms
    )
    out = write_predictions(tmp_path / f"q{suffix}", preds2, V1)
    again = read_predictions(out, V1)
    np.testing.assert_array_equal(again.features, np.ones((4, 3), dtype=np.float32))
    np.testing.assert_array_equal(again.probs, preds2.probs)


def test_columns_matched_by_name(tmp_path):
    frame = make_frame()
    shuffled = frame[["sample_id", *reversed(V1.ids)]]
    preds = read_predictions(write(shuffled, tmp_path / "p.csv"), V1)
    np.testing.assert_allclose(preds.probs[:, 0], frame["large_diameter"], atol=1e-7)


def test_truth_labels_belong_to_samples():
    # Friction 1 (issue 9): `spbench score` refused an object type with two grasp labels.
    frame = truth_frame().assign(grasp_type=["medium_wrap", "tripod", "large_diameter", "tripod", "tripod"])
    truth = truth_from_frame(frame.assign(group="g", focus="none"), V1)
    assert truth.labels.tolist() == V1.encode(frame["grasp_type"]).tolist()
    assert truth.focus == "none" and truth.groups.tolist() == ["g"] * 5
    assert truth.hash == truth_from_frame(frame, V1).hash  # the optional columns do not enter the hash


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda f: f.assign(large_diameter=np.nan), "contain NaN"),
        (lambda f: f.assign(large_diameter=np.inf), "contain Inf"),
        (lambda f: f.assign(large_diameter=-0.5), "negative"),
        (lambda f: f.assign(large_diameter=f["large_diameter"] + 0.01), "do not sum to 1"),
        (lambda f: f.drop(columns=["tripod"]), "missing probability columns tripod"),
        (lambda f: f.rename(columns={"tripod": "tripd"}), "unknown columns 'tripd'"),
        (lambda f: f.drop(columns=["sample_id"]), "missing column 'sample_id'"),
        (lambda f: f.assign(sample_id=["a", "a", "b", "c"]), "duplicate sample ids 'a'"),
    ],
)
def test_invalid_files_name_the_problem(tmp_path, mutate, needle):
    path = write(mutate(make_frame()), tmp_path / "bad.csv")
    with pytest.raises(InvalidPredictionsError) as info:
        read_predictions(path, V1)
    assert needle in str(info.value)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("column", ["tripod", "latency_ms"])
def test_non_numeric_values_are_named(tmp_path, column):
    frame = make_frame()
    frame["latency_ms"] = 1.0
    frame[column] = frame[column].astype(object)
    frame.loc[2, column] = "abc"
    path = write(frame, tmp_path / "p.csv")
    with pytest.raises(InvalidPredictionsError, match=f"column '{column}' holds non-numeric values at samples 's2'"):
        read_predictions(path, V1)


def test_error_names_first_samples_and_count():
    probs = np.full((20, 13), 1 / 13)
    probs[3:20, 0] = np.nan
    with pytest.raises(InvalidPredictionsError) as info:
        validate_output(probs, [f"x{i}" for i in range(20)], n_classes=13, source="model m batch 2")
    text = str(info.value)
    assert "'x3', 'x4'" in text and "17 in total" in text and "model m batch 2" in text


def test_tolerance_is_1e4():
    probs = np.full((2, 13), 1 / 13)
    probs[0, 0] += 0.5e-4
    validate_output(probs, ["a", "b"], n_classes=13)  # inside tolerance
    probs[1, 0] += 2e-4
    with pytest.raises(InvalidPredictionsError, match="'b'"):
        validate_output(probs, ["a", "b"], n_classes=13)


def test_wrong_shape():
    with pytest.raises(InvalidPredictionsError, match=r"expected \(N, 13\)"):
        validate_output(np.full((2, 12), 1 / 12), ["a", "b"], n_classes=13)


def truth_frame():
    return pd.DataFrame(
        {
            "sample_id": ["s0", "s1", "s2", "s3", "t0"],
            "split": ["val", "val", "test", "test", "train"],
            "object_type": ["mug", "mug", "can", "pen", "mug"],
            "grasp_type": ["medium_wrap", "medium_wrap", "large_diameter", "writing_tripod", "medium_wrap"],
        }
    )


def test_truth_and_align():
    truth = truth_from_frame(truth_frame(), V1)
    preds = validate_output(np.full((4, 13), 1 / 13), ["s3", "s2", "s1", "s0"], n_classes=13)
    p, t = align(preds, truth)
    assert t.sample_ids.tolist() == ["s0", "s1", "s2", "s3"]
    assert p.sample_ids.tolist() == t.sample_ids.tolist()
    assert t.labels.tolist() == [V1.index("medium_wrap")] * 2 + [V1.index("large_diameter"), V1.index("writing_tripod")]


def test_align_missing_and_extra():
    truth = truth_from_frame(truth_frame(), V1)
    preds = validate_output(np.full((3, 13), 1 / 13), ["s0", "s1", "zz"], n_classes=13)
    with pytest.raises(InvalidPredictionsError) as info:
        align(preds, truth)
    assert "missing predictions for samples 's2', 's3'" in str(info.value)
    assert "'zz'" in str(info.value)


def test_truth_hash_ignores_row_order_and_format(tmp_path):
    frame = truth_frame()
    a = read_truth(write(frame, tmp_path / "a.csv"), V1)
    b = read_truth(write(frame.iloc[::-1], tmp_path / "b.parquet"), V1)
    assert a.hash == b.hash
    changed = frame.copy()
    changed.loc[0, "split"] = "test"
    assert truth_from_frame(changed, V1).hash != a.hash


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda f: f.assign(split=["val", "val", "test", "oops", "train"]), "split values"),
        (lambda f: f.assign(grasp_type=["medium_wrap"] * 4 + ["grab"]), "unknown grasp types 'grab'"),
        (lambda f: f.assign(focus=["none", "gaze", "none", "none", "none"]), "all 'gaze' or all 'none'"),
        (lambda f: f.drop(columns=["split"]), "missing columns split"),
    ],
)
def test_bad_truth(mutate, needle):
    with pytest.raises(InvalidTruthError, match=needle):
        truth_from_frame(mutate(truth_frame()), V1)


def test_vocabulary_file(tmp_path):
    path = tmp_path / "v5.yaml"
    path.write_text(
        "name: five\ngrasp_types:\n"
        + "".join(f"  - {{id: g{i}, display_name: G{i}, feix: {i + 1}}}\n" for i in range(5))
    )
    vocab = load_vocabulary(path)
    assert vocab.n_classes == 5 and vocab.chance == 0.2
    assert vocab.encode(["g0", "g4"]).tolist() == [0, 4]
    with pytest.raises(InvalidVocabularyError, match="unknown grasp types 'g9'"):
        vocab.encode(["g9"])
    path.write_text("name: dup\ngrasp_types:\n  - {id: a, feix: 1}\n  - {id: a, feix: 1}\n")
    with pytest.raises(InvalidVocabularyError, match="duplicate"):
        load_vocabulary(path)


def test_v1_vocabulary():
    assert V1.n_classes == 13
    assert [g.feix for g in V1.grasp_types] == [1, 2, 3, 11, 12, 13, 14, 16, 17, 20, 22, 24, 25]


def test_truth_hash_equals_the_plain_definition_with_awkward_strings():
    """Sorted "\\t"-joined rows, one "\\n"-ended line each: the hash of the
    definition, also when ids are unique (sorted by id alone, hashed in chunks)."""
    import hashlib

    from spbench.tables.truth import TRUTH_COLUMNS, truth_hash

    rng = np.random.default_rng(0)
    words = ["a", "ab", "B", "é", "ä", "10", "9", "a b", "Ω", "😀", "", "\uffff", "\U0001f600x"]
    for trial in range(60):
        n = int(rng.integers(1, 120))
        ids = [f"{w}{i}" for i, w in enumerate(rng.choice(words, n))]
        rng.shuffle(ids)
        frame = pd.DataFrame(
            {
                "sample_id": ids,
                "split": rng.choice(["val", "test"], n),
                "object_type": rng.choice(words, n) if trial % 3 else rng.integers(0, 9, n),
                "grasp_type": rng.choice(words, n),
            }
        )
        rows = sorted(zip(*(frame[c].astype(str).tolist() for c in TRUTH_COLUMNS)))
        digest = hashlib.sha256()
        for row in rows:
            digest.update(("\t".join(row) + "\n").encode())
        assert truth_hash(frame) == digest.hexdigest()
        if len(set(ids)) == n:
            assert truth_hash(frame, unique_ids=True) == digest.hexdigest()


def test_align_shares_arrays_when_already_in_truth_order():
    vocab = load_vocabulary("v1")
    frame = pd.DataFrame(
        {
            "sample_id": ["a", "b", "c"],
            "split": ["val", "test", "val"],
            "object_type": ["x", "y", "x"],
            "grasp_type": [vocab.ids[0], vocab.ids[1], vocab.ids[0]],
        }
    )
    truth = truth_from_frame(frame, vocab)
    probs = np.full((3, vocab.n_classes), 1 / vocab.n_classes)
    preds = validate_output(probs, ["a", "b", "c"], n_classes=vocab.n_classes)
    same_preds, same_truth = align(preds, truth)
    assert same_preds is preds and same_truth is truth
    shuffled = validate_output(probs, ["c", "a", "b"], n_classes=vocab.n_classes)
    moved, _ = align(shuffled, truth)
    assert moved.sample_ids.tolist() == ["a", "b", "c"]
