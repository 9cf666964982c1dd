"""Reading a predictions file is bounded (issue 20): the Parquet footer, the file's size and the
CSV rows read are checked against the caller's ``max_rows`` (the frozen split's rows) or the
module's absolute caps before any data is decoded."""

import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from spbench.errors import InvalidPredictionsError
from spbench.tables import predictions as P
from spbench.tables.predictions import MAX_FEATURES, predictions_from_frame, read_predictions
from spbench.vocabulary import load_vocabulary

V1 = load_vocabulary("v1")
HONEST = Path(__file__).resolve().parents[1] / "submissions" / "grasp-yolo" / "seed0" / "predictions.parquet"
SPLIT_ROWS = 1256


def bomb_table(n: int, *, k: int = 13) -> pa.Table:
    """n rows that compress to almost nothing: one dictionary entry for every sample id, constant probabilities."""
    ids = pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)), pa.array(["x"]))
    probs = {grasp: pa.array(np.full(n, 1 / k, dtype=np.float32)) for grasp in V1.ids[:k]}
    return pa.table({"sample_id": ids, **probs})


def honest_table(n: int) -> pa.Table:
    ids = pa.array([f"s{i}" for i in range(n)])
    return pa.table({"sample_id": ids, **{g: pa.array(np.full(n, 1 / 13, dtype=np.float32)) for g in V1.ids}})


def write_parquet(table: pa.Table, path: Path, **kwargs) -> Path:
    pq.write_table(table, path, row_group_size=max(table.num_rows, 1), **kwargs)
    return path


@pytest.fixture
def no_data_read(monkeypatch):
    """Fail the test if any reader decodes the table's data (the footer may be read)."""

    def refuse(*args, **kwargs):
        raise AssertionError("the table's data was read")

    monkeypatch.setattr(pq, "read_table", refuse)
    monkeypatch.setattr(pd, "read_parquet", refuse)
    for method in ("read", "read_row_group", "read_row_groups", "iter_batches"):
        monkeypatch.setattr(pq.ParquetFile, method, refuse)


def refusal(path, **kwargs) -> str:
    with pytest.raises(InvalidPredictionsError) as info:
        read_predictions(path, V1, **kwargs)
    text = str(info.value)
    assert str(path) in text
    return text


def test_many_rows_refused_from_the_footer_alone(tmp_path, no_data_read):
    path = write_parquet(bomb_table(200_000), tmp_path / "bomb.parquet")
    assert path.stat().st_size < 100_000  # 200 000 rows in a few kB
    start = time.perf_counter()
    text = refusal(path, max_rows=SPLIT_ROWS)
    assert time.perf_counter() - start < 5
    assert "200000 rows" in text and f"at most {SPLIT_ROWS}" in text
    assert "one row per sample" in text  # how to fix it


def test_the_default_row_cap_bounds_a_call_without_max_rows(tmp_path, monkeypatch, no_data_read):
    monkeypatch.setattr(P, "MAX_ROWS", 100_000)
    path = write_parquet(bomb_table(200_000), tmp_path / "bomb.parquet")
    text = refusal(path)
    assert "200000 rows" in text and "at most 100000" in text and "MAX_ROWS" in text


def test_too_many_columns_refused_before_reading(tmp_path, no_data_read):
    table = honest_table(3)
    for i in range(P.MAX_EXTRA_COLUMNS + 1):
        table = table.append_column(f"flag_c{i}", pa.array([False, True, False]))
    text = refusal(write_parquet(table, tmp_path / "wide.parquet"), max_rows=SPLIT_ROWS)
    n_columns = 1 + 13 + P.MAX_EXTRA_COLUMNS + 1
    assert f"{n_columns} columns" in text and f"at most {1 + 13 + P.MAX_EXTRA_COLUMNS}" in text


def test_unknown_and_missing_columns_refused_before_reading(tmp_path, no_data_read):
    table = honest_table(3).rename_columns(["sample_id", *V1.ids[:-1], "tripd"])
    text = refusal(write_parquet(table, tmp_path / "typo.parquet"))
    assert "unknown columns 'tripd'" in text and f"missing probability columns {V1.ids[-1]}" in text


def test_large_declared_size_refused_before_reading(tmp_path, no_data_read):
    # 3 rows whose ids are 10 MB each: a tiny zstd file that would decode to 30 MB
    big = "a" * 10_000_000
    table = honest_table(3).set_column(0, "sample_id", pa.array([big + "0", big + "1", big + "2"]))
    path = write_parquet(table, tmp_path / "big.parquet", use_dictionary=False, compression="zstd")
    assert path.stat().st_size < 100_000
    text = refusal(path, max_rows=SPLIT_ROWS)
    assert "uncompressed" in text and "bytes" in text and str(P.BYTES_PER_ROW) in text


def test_repeated_long_text_refused_before_it_is_decoded(tmp_path):
    # one 100 kB dictionary entry shared by 1 000 rows: 100 MB once decoded, a small footer
    n = 1000
    ids = pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, dtype=np.int32)), pa.array(["y" * 100_000]))
    table = honest_table(n).set_column(0, "sample_id", ids)
    text = refusal(write_parquet(table, tmp_path / "text.parquet"), max_rows=SPLIT_ROWS)
    assert "sample_id" in text and "once decoded" in text


def feature_table(lengths: list[int]) -> pa.Table:
    table = honest_table(len(lengths))
    features = pa.array([np.zeros(n, dtype=np.float32) for n in lengths], pa.list_(pa.float32()))
    return table.append_column("features", features)


def test_too_many_feature_values_refused_before_reading(tmp_path, no_data_read):
    path = write_parquet(feature_table([MAX_FEATURES + 100] * 4), tmp_path / "wide-features.parquet")
    text = refusal(path, max_rows=SPLIT_ROWS)
    assert "features" in text and str(MAX_FEATURES) in text


def test_too_long_feature_vectors_refused_after_reading(tmp_path):
    path = write_parquet(feature_table([10, 10, MAX_FEATURES + 1, 10]), tmp_path / "long-features.parquet")
    text = refusal(path, max_rows=SPLIT_ROWS)
    assert "'s2'" in text and f"{MAX_FEATURES + 1} values" in text and f"at most {MAX_FEATURES}" in text


def test_too_wide_features_sidecar_refused(tmp_path):
    frame = pd.DataFrame({"sample_id": ["a", "b"], **{g: [1 / 13, 1 / 13] for g in V1.ids}})
    frame.to_csv(tmp_path / "p.csv", index=False)
    np.save(tmp_path / "p.features.npy", np.zeros((2, MAX_FEATURES + 1), dtype=np.float32))
    text = refusal(tmp_path / "p.csv")
    assert "p.features.npy" in text and f"at most {MAX_FEATURES}" in text


def test_file_size_cap(tmp_path, monkeypatch, no_data_read):
    path = write_parquet(honest_table(50), tmp_path / "p.parquet")
    monkeypatch.setattr(P, "MAX_FILE_BYTES", 1000)
    text = refusal(path)
    assert f"{path.stat().st_size} bytes" in text and "at most 1000" in text


def test_csv_rows_are_bounded(tmp_path, monkeypatch):
    frame = honest_table(3000).to_pandas()
    path = tmp_path / "p.csv"
    frame.to_csv(path, index=False)
    seen = []
    read_csv = pd.read_csv

    def spy(*args, **kwargs):
        seen.append(kwargs.get("nrows"))
        return read_csv(*args, **kwargs)

    monkeypatch.setattr(pd, "read_csv", spy)
    text = refusal(path, max_rows=SPLIT_ROWS)
    assert f"more than {SPLIT_ROWS} rows" in text
    assert seen and all(n is not None and n <= SPLIT_ROWS + 1 for n in seen)
    assert len(read_predictions(path, V1, max_rows=3000)) == 3000


def test_csv_size_cap(tmp_path, monkeypatch):
    path = tmp_path / "p.csv"
    honest_table(50).to_pandas().to_csv(path, index=False)
    monkeypatch.setattr(P, "MAX_FILE_BYTES", 1000)
    assert "at most 1000" in refusal(path)


def expected_honest():
    return predictions_from_frame(pd.read_parquet(HONEST), V1, source=str(HONEST))


@pytest.mark.parametrize("max_rows", [SPLIT_ROWS, None])
def test_an_honest_file_reads_identically(max_rows):
    want = expected_honest()
    got = read_predictions(HONEST, V1, max_rows=max_rows)
    assert len(got) == SPLIT_ROWS
    np.testing.assert_array_equal(got.sample_ids, want.sample_ids)
    np.testing.assert_array_equal(got.probs, want.probs)
    np.testing.assert_array_equal(got.features, want.features)
    assert got.latency_ms is None and want.latency_ms is None
    assert got.flags.keys() == want.flags.keys()
    for name in want.flags:
        np.testing.assert_array_equal(got.flags[name], want.flags[name])


def test_one_row_more_than_the_split_is_refused():
    text = refusal(HONEST, max_rows=SPLIT_ROWS - 1)
    assert f"{SPLIT_ROWS} rows" in text and f"at most {SPLIT_ROWS - 1}" in text


def test_a_pandas_index_column_is_still_accepted(tmp_path):
    frame = honest_table(4).to_pandas()
    frame.index = [10, 11, 12, 13]
    frame.to_parquet(tmp_path / "p.parquet")  # writes __index_level_0__
    assert read_predictions(tmp_path / "p.parquet", V1, max_rows=4).sample_ids.tolist() == ["s0", "s1", "s2", "s3"]
