"""The evaluation runner: child-process isolation, validation, chunks, resume, shards, latency."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from spbench.data.image_cache import load_images
from spbench.errors import (
    InvalidInputError,
    InvalidPredictionsError,
    OutputExistsError,
    PluginCrashError,
    PluginTimeoutError,
)
from spbench.plugin import Batch
from spbench.run import (
    chunk_bounds,
    chunk_files,
    evaluate,
    ids_hash,
    merge_shards,
    parse_shard,
    samples_problems,
    shard_bounds,
    validate_block,
    work_order,
)
from spbench.run.validate import _validate_batch
from spbench.system.timing import LatencyResult, measure_latency, pick_latency_samples, pinned_threads
from spbench.tables.predictions import read_predictions
from spbench.vocabulary import default_vocabulary

PLUGINS = Path(__file__).parent / "plugins"
VALID = f"{PLUGINS / 'valid.py'}:ValidModel"
BROKEN = f"{PLUGINS / 'broken.py'}"
K = 13


@pytest.fixture(autouse=True)
def reports_allowed(tmp_path, monkeypatch):
    """The test plugins here write what they saw into the test's folder: the sandbox shares it (recorded in
    run.json).  The hostile tests (tests/test_hostile_plugins.py) share nothing."""
    monkeypatch.setenv("SPBENCH_SANDBOX_SHARE", str(tmp_path))


@pytest.fixture(scope="module", autouse=True)
def private_image_cache(tmp_path_factory):
    """Image caches of these runs (and of the CLI subprocesses) go to a temporary folder, not ~/.cache."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SPBENCH_CACHE", str(tmp_path_factory.mktemp("spbench-cache")))
        yield


@pytest.fixture(scope="module")
def samples(tmp_path_factory) -> pd.DataFrame:
    """13 tiny PNGs: 3 train, 4 val, 6 test; rows deliberately not in sample-id order."""
    from PIL import Image

    root = tmp_path_factory.mktemp("samples")
    rng = np.random.default_rng(3)
    vocab = default_vocabulary()
    rows = []
    for i in rng.permutation(13):
        path = root / f"img{i:02d}.png"
        Image.fromarray(rng.integers(0, 256, size=(10, 12, 3), dtype=np.uint8)).save(path)
        split = "train" if i < 3 else "val" if i < 7 else "test"
        rows.append(
            {
                "sample_id": f"s{i:02d}",
                "split": split,
                "image": str(path),
                "gaze_x": float(rng.uniform()),
                "gaze_y": float(rng.uniform()),
                "object_type": f"obj{i % 5}",
                "grasp_type": vocab.ids[i % 4],
            }
        )
    frame = pd.DataFrame(rows)
    frame.to_csv(root / "samples.csv", index=False)
    return frame


@pytest.fixture(scope="module")
def reference(samples, tmp_path_factory):
    """One uninterrupted, unsharded run of the valid plugin (batch 3), shared by several tests."""
    out = tmp_path_factory.mktemp("ref") / "run"
    result = evaluate(
        VALID, samples, out, batch_size=3, latency_samples=4, latency_warmup=2, split_hash="abc123", progress=False
    )
    return result


def expected_valid_probs(samples: pd.DataFrame) -> tuple[list[str], np.ndarray]:
    """The valid plugin's output computed in this process, sample by sample (independent of the runner)."""
    sys.path.insert(0, str(PLUGINS))
    try:
        import valid  # tests/plugins/valid.py
    finally:
        sys.path.pop(0)
    model = valid.ValidModel()
    order = work_order(samples, ("val", "test"))
    probs = [
        model.predict(
            Batch(
                images=load_images([row.image], (8, 8)),
                focus=np.array([[row.gaze_x, row.gaze_y]], np.float32),
                sample_ids=(row.sample_id,),
            )
        ).probs[0]
        for row in order.itertuples()
    ]
    return order["sample_id"].tolist(), np.asarray(probs)


def batches_written(out: Path) -> list[int]:
    """Batch indices held by the chunk files of a run (a file may hold several consecutive batches)."""
    return sorted(k for first, last, _ in chunk_files(out) for k in range(first, last + 1))


# ----------------------------------------------------------------------------- pure helpers


@given(st.integers(0, 200), st.integers(1, 12))
def test_shards_partition_the_work_list(n_samples, n_shards):
    bounds = [shard_bounds(n_samples, (i, n_shards)) for i in range(n_shards)]
    covered = [k for a, b in bounds for k in range(a, b)]
    assert covered == list(range(n_samples))  # contiguous, disjoint, complete, in order
    sizes = [b - a for a, b in bounds]
    assert max(sizes) - min(sizes) <= 1


def test_chunk_bounds_and_shard_parsing():
    assert chunk_bounds(7, 3) == [(0, 3), (3, 6), (6, 7)]
    assert chunk_bounds(0, 3) == []
    assert parse_shard("2/4") == (2, 4)
    assert parse_shard(None) is None
    for bad in ("4/4", "-1/3", "a/b", "3"):
        with pytest.raises(InvalidInputError):
            parse_shard(bad)


def test_work_order_ignores_row_order(samples):
    shuffled = samples.sample(frac=1.0, random_state=1)
    a = work_order(samples, ("test", "val"))
    b = work_order(shuffled, ("val", "test"))
    assert a["sample_id"].tolist() == b["sample_id"].tolist()
    assert a["split"].tolist() == ["val"] * 4 + ["test"] * 6
    assert a["sample_id"].tolist()[:4] == sorted(samples.loc[samples.split == "val", "sample_id"])
    assert ids_hash(a["sample_id"]) != ids_hash(a["sample_id"][::-1])


def test_samples_problems_name_the_samples(samples):
    bad = samples.copy()
    bad.loc[bad.sample_id == "s05", "gaze_x"] = 1.5
    bad.loc[bad.sample_id == "s08", "image"] = "/nonexistent.png"
    problems = samples_problems(bad, ("val", "test"))
    assert any("s05" in p and "gaze" in p for p in problems)
    assert any("s08" in p and "not found" in p for p in problems)
    assert any("split" in p for p in samples_problems(samples, ("val", "nope")))
    assert "missing columns image" in samples_problems(samples.drop(columns="image"), ("val",))[0]
    with pytest.raises(InvalidInputError, match="s05"):
        evaluate(VALID, bad, "/tmp/never-created-spbench", progress=False)


def test_validate_batch_contract():
    ids = ("a", "b", "c")
    good = np.full((3, K), 1.0 / K)

    def check(**payload):
        full = {"probs": good, "features": None, "latency_ms": None, "sample_ids": None, **payload}
        return _validate_batch(full, ids, n_classes=K, source="model m, batch 0")

    assert check().probs.shape == (3, K)
    nan = good.copy()
    nan[1, 0] = np.nan
    with pytest.raises(InvalidPredictionsError, match="'b'.*NaN"):
        check(probs=nan)
    with pytest.raises(InvalidPredictionsError, match=r"expected \(N, 13\)"):
        check(probs=good[:, :12])
    with pytest.raises(InvalidPredictionsError, match="'a', 'b', 'c'.*do not sum to 1"):
        check(probs=good * 0.9)
    with pytest.raises(InvalidPredictionsError, match="2 probability rows for the 3 samples 'a', 'b', 'c'"):
        check(probs=good[:2])
    with pytest.raises(InvalidPredictionsError, match="no output for samples 'c'"):
        check(probs=good[:2], sample_ids=np.array(["a", "b"]))
    with pytest.raises(InvalidPredictionsError, match="duplicate sample ids 'a'"):
        check(sample_ids=np.array(["a", "a", "c"]))
    # Rows named in another order are put back in batch order.
    ranked = np.eye(K)[[0, 1, 2]]
    out = check(probs=ranked[::-1], sample_ids=np.array(["c", "b", "a"]))
    assert out.predicted.tolist() == [0, 1, 2]
    with pytest.raises(InvalidPredictionsError, match="latency_ms"):
        check(latency_ms=np.array([1.0, -1.0, 2.0]))


def test_latency_summary_and_sample_choice():
    raw = np.array([5.0, 1.0, 3.0, 2.0, 4.0, 100.0])
    result = LatencyResult(raw_ms=raw, sample_ids=tuple("abcdef"), warmup=2, threads=1)
    assert result.median_ms == 3.5
    # sorted 1 2 3 4 5 100: position 0.95 * 5 = 4.75, three quarters of the way from 5 to 100
    assert result.p95_ms == pytest.approx(5.0 + 0.75 * 95.0)
    data = result.to_dict()
    assert data["raw_ms"] == raw.tolist() and data["batch_size"] == 1
    assert pick_latency_samples(10, 4).tolist() == [0, 3, 6, 9]
    assert pick_latency_samples(3, 50).tolist() == [0, 1, 2]
    assert len(pick_latency_samples(0, 5)) == 0


def test_measure_latency_times_each_call():
    class Sleepy:
        calls = 0

        def predict(self, batch):
            Sleepy.calls += 1
            time.sleep(0.002 * int(batch.sample_ids[0]))

    batches = [
        Batch(images=np.zeros((1, 2, 2, 3), np.uint8), focus=np.zeros((1, 2), np.float32), sample_ids=(str(k),))
        for k in (1, 5, 10)
    ]
    result, applied = measure_latency(Sleepy(), batches, warmup=3, threads=1)
    assert Sleepy.calls == 6
    assert result.sample_ids == ("1", "5", "10")
    assert np.all(result.raw_ms >= [2.0, 10.0, 20.0])
    assert np.all(np.diff(result.raw_ms) > 0)
    assert applied["env"]["OMP_NUM_THREADS"] == "1"
    with pytest.raises(ValueError, match="batch size 1"):
        measure_latency(
            Sleepy(),
            [Batch(images=np.zeros((2, 2, 2, 3), np.uint8), focus=np.zeros((2, 2), np.float32), sample_ids=("a", "b"))],
        )


def test_pinned_threads_restores_settings(monkeypatch):
    from threadpoolctl import threadpool_info

    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    before = [p["num_threads"] for p in threadpool_info()]
    with pinned_threads(1):
        assert os.environ["OMP_NUM_THREADS"] == "1" and os.environ["MKL_NUM_THREADS"] == "1"
        assert all(p["num_threads"] == 1 for p in threadpool_info())
    assert os.environ["OMP_NUM_THREADS"] == "7" and "MKL_NUM_THREADS" not in os.environ
    assert [p["num_threads"] for p in threadpool_info()] == before


# ----------------------------------------------------------------------------- runs in a child process


def test_valid_run_matches_in_process_predictions(samples, reference):
    preds = read_predictions(reference.predictions, default_vocabulary())
    ids, probs = expected_valid_probs(samples)
    assert preds.sample_ids.tolist() == ids
    np.testing.assert_allclose(preds.probs, probs, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(preds.features, probs[:, :6] * 2.0, rtol=1e-6, atol=1e-7)
    assert batches_written(reference.out) == [0, 1, 2, 3]  # 10 samples in batches of 3

    run = json.loads(reference.run_json.read_text())
    assert run["model"]["name"] == "test-valid" and run["model"]["parameters"] == 78
    assert run["split_hash"] == "abc123"
    assert run["n_samples_per_split"] == {"val": 4, "test": 6}
    assert run["seeds"]["seed"] == 0
    assert run["environment"]["packages"]["numpy"] == np.__version__
    assert run["environment"]["cpu"]["logical_cores"] == os.cpu_count()
    assert run["wall_time_s"] > 0 and run["chunks_computed"] == 4
    truth = pd.read_csv(reference.truth, dtype={"sample_id": str})
    assert truth["sample_id"].tolist() == ids

    latency = json.loads(reference.latency.read_text())
    assert latency["n_samples"] == 4 and len(latency["raw_ms"]) == 4
    assert latency["median_ms"] == pytest.approx(float(np.median(latency["raw_ms"])))
    assert latency["threads"] == 1 and latency["warmup"] == 2
    assert not multiprocessing.active_children()


def test_rerun_resumes_and_other_settings_need_force(samples, reference, tmp_path):
    (reference.out / "run.json").unlink()  # as if killed after the last chunk
    again = evaluate(
        VALID,
        samples,
        reference.out,
        batch_size=3,
        latency_samples=4,
        latency_warmup=2,
        split_hash="abc123",
        progress=False,
    )
    assert again.chunks_resumed == 4 and again.chunks_computed == 0
    rerun = json.loads(again.run_json.read_text())
    assert rerun["model"]["name"] == "test-valid" and rerun["resumed"]
    with pytest.raises(OutputExistsError, match="batch_size: was 3, now 5"):
        evaluate(
            VALID,
            samples,
            reference.out,
            batch_size=5,
            latency_samples=4,
            latency_warmup=2,
            split_hash="abc123",
            progress=False,
        )
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="not empty"):
        evaluate(VALID, samples, tmp_path / "other", progress=False)


@pytest.mark.parametrize(
    "cls, pattern",
    [
        ("NaNModel", r"'s0[3-9]'.*contain NaN"),
        ("WrongShapeModel", r"shape \(3, 12\); expected \(N, 13\)"),
        ("BadSumModel", r"samples 's\d\d', 's\d\d', 's\d\d'.*do not sum to 1"),  # in the run's secret order
        ("MissingSamplesModel", r"no output for samples 's\d\d'"),
        ("DroppedRowModel", r"2 probability rows for the 3 samples 's\d\d', 's\d\d', 's\d\d'"),
    ],
)
def test_contract_violations_name_the_samples(samples, tmp_path, cls, pattern):
    with pytest.raises(InvalidPredictionsError, match=pattern) as info:
        evaluate(f"{BROKEN}:{cls}", samples, tmp_path / "run", batch_size=3, latency_samples=0, progress=False)
    assert "batch 0 of 4" in str(info.value)
    assert not list((tmp_path / "run" / "chunks").glob("chunk-*"))


def test_exception_on_third_batch_keeps_two_chunks(samples, tmp_path):
    with pytest.raises(PluginCrashError) as info:
        evaluate(
            f"{BROKEN}:RaisesOnThirdBatch", samples, tmp_path / "run", batch_size=3, latency_samples=0, progress=False
        )
    text = str(info.value)
    assert "raised ValueError: exploded on purpose in the third batch on batch 2 of 4" in text
    assert re.search(r"batch 2 of 4 \(samples 's\d\d', 's\d\d', 's\d\d'", text)  # the failing batch's samples
    assert "in _forward" in text and "broken.py" in text  # the model's own traceback
    assert batches_written(tmp_path / "run") == [0, 1]
    assert not multiprocessing.active_children()


def test_hanging_model_times_out_and_keeps_chunks(samples, tmp_path):
    start = time.perf_counter()
    with pytest.raises(PluginTimeoutError, match=r"did not finish batch 2 of 4 .*within 1.5 s"):
        evaluate(
            f"{BROKEN}:HangsOnThirdBatch",
            samples,
            tmp_path / "run",
            batch_size=3,
            timeout=1.5,
            latency_samples=0,
            progress=False,
        )
    assert time.perf_counter() - start < 30
    assert batches_written(tmp_path / "run") == [0, 1]
    assert not multiprocessing.active_children()


def test_dying_model_process_is_reported(samples, tmp_path):
    with pytest.raises(PluginCrashError, match=r"died \(exit code 3\) while batch 1 of 4"):
        evaluate(f"{BROKEN}:ExitsHard", samples, tmp_path / "run", batch_size=3, latency_samples=0, progress=False)
    assert batches_written(tmp_path / "run") == [0]


def test_fit_is_called_with_the_train_split(samples, tmp_path):
    result = evaluate(
        f"{PLUGINS / 'valid.py'}:TrainableModel",
        samples,
        tmp_path / "run",
        batch_size=4,
        latency_samples=0,
        progress=False,
    )
    preds = read_predictions(result.predictions, default_vocabulary())
    train = default_vocabulary().encode(samples.loc[samples.split == "train", "grasp_type"])
    prior = (np.bincount(train, minlength=K) + 1.0) / (len(train) + K)
    np.testing.assert_allclose(preds.probs, np.tile(prior, (10, 1)), rtol=1e-6)
    assert json.loads(result.run_json.read_text())["fit_time_s"] > 0


def test_sigkill_then_resume_gives_the_same_table(samples, tmp_path):
    csv = tmp_path / "samples.csv"
    samples.to_csv(csv, index=False)
    out, log = tmp_path / "run", tmp_path / "calls.log"
    command = [
        sys.executable,
        "-m",
        "benchmark",
        "evaluate",
        f"{BROKEN}:CountsCalls",
        "--samples",
        str(csv),
        "--out",
        str(out),
        "--batch-size",
        "1",
        "--no-score",
        "--latency-samples",
        "0",
        "--quiet",
        "-o",
        "delay=0.15",
        "-o",
        f"log={log}",
    ]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while len(batches_written(out)) < 3 and time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = len(batches_written(out))
    assert 3 <= finished < 10 and not (out / "predictions.parquet").exists()
    time.sleep(0.5)  # the orphaned model process dies with its parent
    calls_after_kill = log.read_text().split()
    time.sleep(0.4)
    assert log.read_text().split() == calls_after_kill

    done = subprocess.run(command, check=False, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "batches resumed" in done.stdout
    calls = log.read_text().split()
    assert len(calls) - 10 <= 2  # only batches in flight at the kill are computed twice

    uninterrupted = evaluate(
        f"{BROKEN}:CountsCalls", samples, tmp_path / "plain", batch_size=1, latency_samples=0, progress=False
    )
    pd.testing.assert_frame_equal(
        pd.read_parquet(out / "predictions.parquet"), pd.read_parquet(uninterrupted.predictions)
    )


def test_sharded_runs_merge_to_the_unsharded_table(samples, reference, tmp_path):
    dirs = []
    for i in range(3):
        result = evaluate(
            VALID,
            samples,
            tmp_path / f"shard{i}",
            batch_size=3,
            shard=(i, 3),
            latency_samples=0,
            split_hash="abc123",
            progress=False,
        )
        assert result.n_samples in (3, 4)
        dirs.append(result.out)
    merged = merge_shards(dirs[::-1], tmp_path / "merged")
    pd.testing.assert_frame_equal(pd.read_parquet(merged), pd.read_parquet(reference.predictions))
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "merged" / "truth.csv"), pd.read_csv(reference.truth))
    run = json.loads((tmp_path / "merged" / "run.json").read_text())
    assert [m["shard"] for m in run["merged_from"]] == [[0, 3], [1, 3], [2, 3]]

    with pytest.raises(InvalidInputError, match=r"shard\(s\) \[1\] of 3 missing"):
        merge_shards([dirs[0], dirs[2]], tmp_path / "m2")
    with pytest.raises(InvalidInputError, match="given more than once"):
        merge_shards([dirs[0], dirs[0], dirs[1], dirs[2]], tmp_path / "m3")
    with pytest.raises(InvalidInputError, match="not a shard run"):
        merge_shards([reference.out], tmp_path / "m4")
    # A shard whose table holds another shard's sample as well.
    first = pd.read_parquet(dirs[0] / "predictions.parquet")
    second = pd.read_parquet(dirs[1] / "predictions.parquet")
    pd.concat([first, second.iloc[:1]]).to_parquet(dirs[0] / "predictions.parquet", index=False)
    with pytest.raises(InvalidInputError, match=f"samples '{second.sample_id.iloc[0]}'.*more than one shard"):
        merge_shards(dirs, tmp_path / "m5")


def test_damaged_chunks_are_recomputed(tmp_path):
    from spbench.run import finished_chunks, read_chunks, write_chunk
    from spbench.run.chunks import _chunk_path
    from spbench.tables.predictions import validate_output

    vocab = default_vocabulary()
    chunks = chunk_bounds(5, 2)
    rng = np.random.default_rng(0)
    probs = rng.dirichlet(np.ones(K), size=5)
    for k, (a, b) in enumerate(chunks):
        preds = validate_output(
            probs[a:b],
            [f"x{i}" for i in range(a, b)],
            n_classes=K,
            features=probs[a:b, :3],
            latency_ms=np.arange(a, b, dtype=float),
        )
        write_chunk(_chunk_path(tmp_path, k), preds, vocab)
    table = read_chunks(tmp_path, 3, vocab)
    assert table.sample_ids.tolist() == [f"x{i}" for i in range(5)]
    np.testing.assert_allclose(table.probs, probs.astype(np.float32))
    np.testing.assert_allclose(table.features, probs[:, :3].astype(np.float32))
    assert table.latency_ms.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert finished_chunks(tmp_path, chunks) == {0, 1, 2}
    path = _chunk_path(tmp_path, 1)
    path.write_bytes(path.read_bytes()[:40])  # truncated, as after a power loss
    assert finished_chunks(tmp_path, chunks) == {0, 2} and not path.exists()
    assert finished_chunks(tmp_path, chunk_bounds(5, 3)) == set()  # other row counts: not this plan's


# ----------------------------------------------------------------------------- blocks of batches


def _payload(probs, **extra):
    return {"probs": probs, "features": None, "latency_ms": None, "sample_ids": None, **extra}


def _describe(k):
    return f"model m, batch {k} of 4"


def test_validate_block_equals_batch_by_batch_validation():
    rng = np.random.default_rng(5)
    chunks = chunk_bounds(10, 3)
    ids = np.array([f"x{i}" for i in range(10)])
    probs = rng.dirichlet(np.ones(K), size=10)
    feats = rng.normal(size=(10, 4))
    lat = rng.uniform(1, 5, size=10)
    block = [(k, _payload(probs[a:b], features=feats[a:b], latency_ms=lat[a:b])) for k, (a, b) in enumerate(chunks)]
    sig = ((4,), True, ())
    preds, n_valid, error = validate_block(block, chunks, ids, n_classes=K, signature=sig, describe=_describe)
    assert error is None and n_valid == 4
    one_by_one = [
        _validate_batch(p, tuple(ids[a:b]), n_classes=K, source="x")
        for (_, p), (a, b) in zip(block, chunks, strict=True)
    ]
    assert preds.sample_ids.tolist() == ids.tolist()
    np.testing.assert_array_equal(preds.probs, np.concatenate([p.probs for p in one_by_one]))
    np.testing.assert_array_equal(preds.features, np.concatenate([p.features for p in one_by_one]))
    np.testing.assert_array_equal(preds.latency_ms, np.concatenate([p.latency_ms for p in one_by_one]))
    # A batch naming its rows in another order goes the batch-by-batch way and is put back in order.
    block[1] = (
        1,
        _payload(probs[3:6][::-1], features=feats[3:6][::-1], latency_ms=lat[3:6][::-1], sample_ids=ids[3:6][::-1]),
    )
    again, n_valid, error = validate_block(block, chunks, ids, n_classes=K, signature=sig, describe=_describe)
    assert error is None and n_valid == 4
    np.testing.assert_array_equal(again.probs, preds.probs)


@pytest.mark.parametrize(
    "bad, pattern",
    [
        (lambda p: np.where(np.arange(len(p))[:, None] == 1, np.nan, p), r"batch 2 of 4 .*'x7'.*NaN"),
        (lambda p: p * 0.9, r"batch 2 of 4 .*'x6', 'x7', 'x8'.*do not sum to 1"),
        (lambda p: p[:, :-1], r"batch 2 of 4 .*shape \(3, 12\)"),
    ],
)
def test_validate_block_names_the_first_bad_batch_and_keeps_those_before(bad, pattern):
    chunks = chunk_bounds(10, 3)
    ids = np.array([f"x{i}" for i in range(10)])
    probs = np.random.default_rng(6).dirichlet(np.ones(K), size=10)
    block = [(k, _payload(probs[a:b])) for k, (a, b) in enumerate(chunks)]
    block[2] = (2, _payload(bad(probs[6:9])))
    block[3] = (3, _payload(probs[9:10] * 2.0))  # also bad, but later: the first one is reported
    preds, n_valid, error = validate_block(
        block,
        chunks,
        ids,
        n_classes=K,
        signature=(None, False, ()),
        describe=lambda k: (
            f"model m, batch {k} of 4 (samples " + ", ".join(repr(s) for s in ids[chunks[k][0] : chunks[k][1]]) + ")"
        ),
    )
    assert n_valid == 2 and preds.sample_ids.tolist() == ids[:6].tolist()
    assert isinstance(error, InvalidPredictionsError)
    import re

    assert re.search(pattern, str(error)), str(error)


def test_validate_block_requires_the_same_outputs_in_every_batch():
    chunks = chunk_bounds(6, 3)
    ids = np.array([f"x{i}" for i in range(6)])
    probs = np.full((6, K), 1.0 / K)
    block = [(0, _payload(probs[:3], features=np.ones((3, 4)))), (1, _payload(probs[3:], features=np.ones((3, 5))))]
    preds, n_valid, error = validate_block(
        block, chunks, ids, n_classes=K, signature=((4,), False, ()), describe=_describe
    )
    assert n_valid == 1 and "batch 1 of 4: returns features of shape (N, 5)" in str(error)
    assert "first batch returned features of shape (N, 4)" in str(error)
    block[1] = (1, _payload(probs[3:], features=np.ones((3, 4)), latency_ms=np.ones(3)))
    _, n_valid, error = validate_block(block, chunks, ids, n_classes=K, signature=((4,), False, ()), describe=_describe)
    assert n_valid == 1 and ", latency_ms and no flags" in str(error)


def test_chunk_files_of_several_batches_resume_and_read_back(tmp_path):
    from spbench.run import finished_chunks, read_chunks, write_chunk
    from spbench.run.chunks import _chunk_path
    from spbench.tables.predictions import validate_output

    vocab = default_vocabulary()
    chunks = chunk_bounds(11, 2)  # 6 batches
    probs = np.random.default_rng(1).dirichlet(np.ones(K), size=11)

    def write(first, last):
        a, b = chunks[first][0], chunks[last][1]
        preds = validate_output(probs[a:b], [f"x{i:02d}" for i in range(a, b)], n_classes=K)
        write_chunk(_chunk_path(tmp_path, first, last), preds, vocab)

    (tmp_path / "chunks").mkdir()
    write(0, 2)
    write(3, 3)  # one batch: the old single-index name
    names = sorted(p.name for p in (tmp_path / "chunks").iterdir())
    assert names == ["chunk-00000-00002.arrow", "chunk-00003.arrow"]
    assert finished_chunks(tmp_path, chunks) == {0, 1, 2, 3}
    write(2, 4)  # overlaps an earlier file: not trusted, removed
    assert finished_chunks(tmp_path, chunks) == {0, 1, 2, 3}
    assert not _chunk_path(tmp_path, 2, 4).exists()
    with pytest.raises(InvalidPredictionsError, match="do not hold batches 0..5"):
        read_chunks(tmp_path, len(chunks), vocab)
    write(4, 5)
    assert finished_chunks(tmp_path, chunks) == set(range(6))
    table = read_chunks(tmp_path, len(chunks), vocab)
    assert table.sample_ids.tolist() == [f"x{i:02d}" for i in range(11)]
    np.testing.assert_allclose(table.probs, probs.astype(np.float32))
    assert finished_chunks(tmp_path, chunks, [f"x{i:02d}" for i in range(11)]) == set(range(6))
    # Another batch size: neither the row counts nor (for batch 3, 2 rows either way) the samples match.
    assert finished_chunks(tmp_path, chunk_bounds(11, 3), [f"x{i:02d}" for i in range(11)]) == set()
    assert not list((tmp_path / "chunks").iterdir())


BAD_LATER = '''
import numpy as np
from spbench.plugin import GraspModel, ModelMetadata, ModelOutput


class NaNOnFourthBatch(GraspModel):
    """Valid for three batches, then NaN in the second row of every batch."""

    metadata = ModelMetadata(name="test-nan-later", parameters=0, roles=("edge",))

    def __init__(self):
        self.calls = 0

    def predict(self, batch):
        self.calls += 1
        probs = np.full((len(batch), 13), 1.0 / 13)
        if self.calls >= 4:
            probs[1, 0] = np.nan
        return ModelOutput(probs=probs)
'''


def test_invalid_batch_after_valid_ones_keeps_those_before(samples, tmp_path):
    plugin = tmp_path / "nan_later.py"
    plugin.write_text(BAD_LATER)
    with pytest.raises(InvalidPredictionsError, match=r"batch 3 of 5 \(samples 's\d\d', 's\d\d'.*NaN"):
        evaluate(
            f"{plugin}:NaNOnFourthBatch", samples, tmp_path / "run", batch_size=2, latency_samples=0, progress=False
        )
    assert batches_written(tmp_path / "run") == [0, 1, 2]
    assert not multiprocessing.active_children()


DEPTH_MODEL = '''
import numpy as np
from spbench.plugin import GraspModel, ModelMetadata, ModelOutput


class DepthMean(GraspModel):
    """Puts the batch's mean depth (metres) in the first column: shows the depth maps arrive."""

    metadata = ModelMetadata(name="test-depth", parameters=0, roles=("edge",), uses_depth=True,
                             input_resolution=(8, 8))

    def predict(self, batch):
        depth = np.asarray(batch.depth, dtype=np.float64).mean(axis=(1, 2))
        probs = np.tile(np.full(13, 1.0 / 13), (len(batch), 1))
        probs[:, 0] += depth
        return ModelOutput(probs=probs / probs.sum(axis=1, keepdims=True))
'''


@pytest.mark.parametrize("image_cache", [True, False])
def test_depth_maps_reach_a_depth_model(samples, tmp_path, image_cache):
    plugin = tmp_path / "depth_model.py"
    plugin.write_text(DEPTH_MODEL)
    frame = samples.copy()
    depth_of = {}
    for row in frame.itertuples():
        value = 0.1 * int(row.sample_id[1:])
        np.save(tmp_path / f"{row.sample_id}.npy", np.full((6, 7), value, np.float32))
        depth_of[row.sample_id] = value
    frame["depth"] = [str(tmp_path / f"{s}.npy") for s in frame.sample_id]
    result = evaluate(
        f"{plugin}:DepthMean",
        frame,
        tmp_path / "run",
        batch_size=3,
        latency_samples=0,
        progress=False,
        image_cache=image_cache,
    )
    preds = read_predictions(result.predictions, default_vocabulary())
    first = np.array([(1.0 / K + depth_of[s]) / (1.0 + depth_of[s]) for s in preds.sample_ids])
    np.testing.assert_allclose(preds.probs[:, 0], first, rtol=1e-6)


def test_chunk_writer_appends_blocks_and_commits_atomically(tmp_path):
    from spbench.run import ChunkWriter
    from spbench.run.chunks import _read_chunk
    from spbench.tables.predictions import validate_output

    vocab = default_vocabulary()
    (tmp_path / "chunks").mkdir()
    probs = np.random.default_rng(2).dirichlet(np.ones(K), size=9)

    def preds(a, b, **extra):
        return validate_output(probs[a:b], [f"x{i}" for i in range(a, b)], n_classes=K, **extra)

    writer = ChunkWriter(tmp_path, vocab)
    writer.append(0, 1, preds(0, 4))  # batches 0-1 (2 samples each), then batch 2
    writer.append(2, 2, preds(4, 6))
    assert chunk_files(tmp_path) == []  # nothing under a final name before the commit
    path = writer.commit()
    assert path.name == "chunk-00000-00002.arrow"
    table = _read_chunk(path)
    assert table["sample_id"].to_pylist() == [f"x{i}" for i in range(6)]
    np.testing.assert_allclose(np.column_stack([table[g].to_numpy() for g in vocab.ids]), probs[:6].astype(np.float32))
    # A gap or other columns start a new file; abort leaves nothing behind.
    writer.append(4, 4, preds(6, 7))
    writer.append(5, 5, preds(7, 8, latency_ms=np.array([1.0])))
    assert [(f, last) for f, last, _ in chunk_files(tmp_path)] == [(0, 2), (4, 4)]
    writer.abort()
    assert writer.commit() is None
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == ["chunk-00000-00002.arrow", "chunk-00004.arrow"]


# ----------------------------------------------------------------------------- what the model sees

SPY = '''
import json

import numpy as np
from spbench.plugin import GraspModel, ModelMetadata, ModelOutput


def describe(value):
    """Every string a value can carry: numeric arrays are only described by shape."""
    if isinstance(value, np.ndarray) and value.dtype != object:
        return f"array{value.shape}"
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, np.ndarray) for v in value):
        return [describe(v) for v in value]
    return repr(value)


class Spy(GraspModel):
    """Logs every field of what fit() and predict() receive; names its rows (reversed)."""

    metadata = ModelMetadata(name="test-spy", parameters=0, roles=("edge",))

    def __init__(self, log: str):
        self.log = log

    def _write(self, record):
        with open(self.log, "a") as fh:
            fh.write(json.dumps(record) + "\\n")

    def fit(self, train, val):
        for name, data in (("train", train), ("val", val)):
            fields = {k: describe(v) for k, v in vars(data).items()}
            fields["batches"] = [describe(vars(b)) for b, _ in data.batches(2)]
            self._write({"phase": "fit-" + name, "fields": fields})

    def predict(self, batch):
        fields = {k: describe(v) for k, v in vars(batch).items()}
        self._write({"phase": "predict", "n": len(batch), "fields": fields,
                     "ids": list(batch.sample_ids)})
        probs = np.zeros((len(batch), 13))
        probs[:, 0] = 1.0
        return ModelOutput(probs=probs[::-1], sample_ids=list(batch.sample_ids)[::-1])
'''


@pytest.fixture(scope="module")
def named_samples(samples) -> pd.DataFrame:
    """The samples with GraspSynth-style ids that name their object type (gs1-teapot-0004)."""
    names = ["teapot", "scissors", "pineapple", "hairdryer", "stapler"]
    frame = samples.copy()
    frame["object_type"] = [names[int(o[3:])] for o in frame.object_type]
    frame["sample_id"] = [f"gs1-{o}-{int(s[1:]):04d}" for o, s in zip(frame.object_type, frame.sample_id)]
    return frame


def test_model_sees_no_object_names_or_real_ids(named_samples, tmp_path):
    plugin, log = tmp_path / "spy.py", tmp_path / "spy.log"
    plugin.write_text(SPY)
    result = evaluate(
        f"{plugin}:Spy",
        named_samples,
        tmp_path / "run",
        batch_size=3,
        latency_samples=4,
        latency_warmup=2,
        model_kwargs={"log": str(log)},
        progress=False,
    )
    records = [json.loads(line) for line in log.read_text().splitlines()]
    by_phase = {}
    for record in records:
        by_phase.setdefault(record["phase"], []).append(record)
    # 10 val/test samples in 4 batches of 3, then 2 warm-up and 4 timed batch-1 calls.
    assert [r["n"] for r in by_phase["predict"]] == [3, 3, 3, 1] + [1] * 6
    objects = sorted(set(named_samples.object_type))
    real_ids = set(named_samples.sample_id)
    seen_by_model = json.dumps(by_phase["predict"]) + json.dumps(by_phase["fit-val"])
    leaked = [o for o in objects if o in seen_by_model]
    assert not leaked, f"object names reach the model at predict time / in fit's val: {leaked}"
    assert not [s for s in real_ids if s in seen_by_model]
    # Ids are opaque, unique per sample, and the same sample has the same id in the latency phase.
    batch_ids = [i for r in by_phase["predict"][:4] for i in r["ids"]]
    assert len(set(batch_ids)) == 10 and all(re.fullmatch(r"q[0-9a-f]{16}", i) for i in batch_ids)  # drawn per run
    assert {i for r in by_phase["predict"][4:] for i in r["ids"]} <= set(batch_ids)
    # Training data may name its objects (seen training data): the spy does see strings.
    assert all(
        o in json.dumps(by_phase["fit-train"])
        for o in set(named_samples.loc[named_samples.split == "train", "object_type"])
    )
    # The reversed rows, named with the opaque ids, are mapped back to the real ids in batch order.
    preds = read_predictions(result.predictions, default_vocabulary())
    assert preds.sample_ids.tolist() == work_order(named_samples, ("val", "test"))["sample_id"].tolist()
    latency = json.loads(result.latency.read_text())
    assert set(latency["sample_ids"]) <= set(preds.sample_ids.tolist())


def test_rows_named_by_the_model_are_mapped_back_in_every_shard(samples, reference, tmp_path):
    shuffled = f"{PLUGINS / 'valid.py'}:ShuffledIdsModel"
    dirs = [
        evaluate(
            shuffled,
            samples,
            tmp_path / f"shard{i}",
            batch_size=3,
            shard=(i, 2),
            latency_samples=0,
            split_hash="abc123",
            progress=False,
        ).out
        for i in range(2)
    ]
    merged = merge_shards(dirs, tmp_path / "merged")
    pd.testing.assert_frame_equal(pd.read_parquet(merged), pd.read_parquet(reference.predictions))


def test_model_ids_and_mapping_back():
    from spbench.run import model_ids, to_real_ids

    assert model_ids(3, offset=998) == ["q000998", "q000999", "q001000"]
    real_of = dict(zip(model_ids(3), ["gs1-apple-0001", "gs1-mug-0002", "x"]))
    assert to_real_ids(["q000002", "q000000", "nope"], real_of).tolist() == ["x", "gs1-apple-0001", "nope"]
    assert to_real_ids(np.array([], dtype=str), real_of).tolist() == []


# ----------------------------------------------------------------------------- a wrong spec writes nothing


@pytest.mark.parametrize(
    "spec",
    ["nonexist.py:Foo", f"{PLUGINS / 'valid.py'}:Nope", "no_such_module_spbench:Foo", "no-such-registered-model"],
)
def test_wrong_spec_writes_nothing_and_the_right_one_then_runs(samples, tmp_path, spec):
    from spbench.errors import PluginError

    out = tmp_path / "run"
    with pytest.raises(PluginError):
        evaluate(spec, samples, out, batch_size=3, latency_samples=0, progress=False)
    assert not out.exists() or not any(out.iterdir())
    result = evaluate(VALID, samples, out, batch_size=3, latency_samples=0, progress=False)
    assert result.chunks_computed == 4


def test_plan_of_a_run_that_never_finished_a_batch_is_replaced(samples, tmp_path):
    from spbench.errors import PluginError

    out = tmp_path / "run"
    with pytest.raises(PluginError, match="weights file missing"):
        evaluate(f"{BROKEN}:FailsToConstruct", samples, out, batch_size=3, latency_samples=0, progress=False)
    assert (out / "plan.json").is_file() and not chunk_files(out)
    result = evaluate(VALID, samples, out, batch_size=3, latency_samples=0, progress=False)
    assert result.chunks_computed == 4 and not result.chunks_resumed
    assert json.loads((out / "plan.json").read_text())["spec"].endswith("valid.py:ValidModel")
    # Once a batch is finished, other settings are refused again.
    (out / "run.json").unlink()
    (out / "predictions.parquet").unlink()
    with pytest.raises(OutputExistsError, match="different settings"):
        evaluate(f"{BROKEN}:CountsCalls", samples, out, batch_size=3, latency_samples=0, progress=False)


def test_cli_wrong_spec_leaves_the_out_folder_free(samples, tmp_path, capsys):
    from spbench.cli import main

    csv = tmp_path / "samples.csv"
    samples.to_csv(csv, index=False)
    out = tmp_path / "run"
    common = ["--samples", str(csv), "--out", str(out), "--no-score", "--latency-samples", "0", "--quiet"]
    assert main(["evaluate", str(tmp_path / "nonexist.py") + ":Foo", *common]) == 2
    assert "not found" in capsys.readouterr().err
    assert not (out / "plan.json").exists() and not (out / "truth.csv").exists()
    assert main(["evaluate", VALID, *common]) == 0


# ----------------------------------------------------------------------------- scoring options


def test_run_score_config_passes_bootstrap_and_calibrators():
    from spbench.cli.evaluate import score_config as run_score_config  # --bootstrap / --calibrators parsed
    from spbench.config import DEFAULT_CALIBRATORS

    config = run_score_config(7, "temperature")
    assert config.n_resamples == 7 and config.calibrators == ("temperature",)
    default = run_score_config(1000, None)
    assert default.calibrators == DEFAULT_CALIBRATORS == ("temperature", "dirichlet", "density_aware")
    assert run_score_config(5, "none").calibrators == ()


def test_evaluate_cli_scores_with_the_given_bootstrap_and_calibrators(samples, tmp_path):
    from spbench.cli import main

    frame = samples.copy()  # one grasp type per object type, unseen ones only in test (PROTOCOL §2)
    frame["object_type"] = [("unseen-" if s == "test" else "seen-") + g for s, g in zip(frame.split, frame.grasp_type)]
    csv = tmp_path / "samples.csv"
    frame.to_csv(csv, index=False)
    out = tmp_path / "run"
    code = main(
        [
            "evaluate",
            VALID,
            "--samples",
            str(csv),
            "--out",
            str(out),
            "--latency-samples",
            "0",
            "--quiet",
            "--bootstrap",
            "7",
            "--calibrators",
            "temperature",
        ]
    )
    assert code == 0
    scores = json.loads((out / "scores" / "scores.json").read_text())
    assert scores["bootstrap"]["n_resamples"] == 7
    assert sorted(scores["calibration"]) == ["raw", "temperature"]
