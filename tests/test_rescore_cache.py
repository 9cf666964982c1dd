"""Re-scoring for validate / build: parallel prefetch and the persistent cache (issue 10's build time).

The cache may only save time: the same predictions, options, truth and code give the cached
result; anything else is computed again, and a tampered scores.json is refused with a warm cache.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from spbench.errors import InvalidSubmissionError
from spbench.io import to_jsonable
from spbench.submission import verify
from spbench.submission.checks import load_submissions

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ("uniform", "colour-histogram")


@pytest.fixture()
def subs(tmp_path, monkeypatch):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SPBENCH_RESCORE_CACHE", raising=False)
    monkeypatch.setattr(verify, "_RESCORED", {})
    root = tmp_path / "subs"
    root.mkdir()
    for name in ENTRIES:
        shutil.copytree(ROOT / "submissions" / name, root / name)
    return root


def _summaries(submissions) -> dict:
    return {
        (s.name, seed.name): json.dumps(to_jsonable(seed.scores), sort_keys=True)
        for s in submissions
        for seed in s.seeds
    }


def test_a_second_process_reuses_the_cache_and_gets_the_same_scores(subs, monkeypatch):
    first = _summaries(load_submissions(subs, jobs=1))
    files = sorted((subs.parent / "cache" / "rescore").rglob("*.npz"))
    assert len(files) == 6  # 2 entries x 3 seeds
    assert oct((subs.parent / "cache" / "rescore").stat().st_mode & 0o777) == "0o700"
    monkeypatch.setattr(verify, "_RESCORED", {})  # as a fresh process

    def refuse(*args, **kwargs):
        raise AssertionError("re-scored although the cache holds the result")

    monkeypatch.setattr(verify, "rescore_result", refuse)
    assert _summaries(load_submissions(subs, jobs=1)) == first


def test_other_code_is_a_cache_miss(subs, monkeypatch):
    load_submissions(subs, jobs=1)
    monkeypatch.setattr(verify, "_RESCORED", {})
    monkeypatch.setattr(verify, "_CODE_DIGEST", ["another version of the scoring code"])
    calls = []
    real = verify.rescore_result
    monkeypatch.setattr(verify, "rescore_result", lambda *a, **k: calls.append(1) or real(*a, **k))
    load_submissions(subs, jobs=1)
    assert len(calls) == 6


def test_a_tampered_scores_file_is_refused_with_a_warm_cache(subs, monkeypatch):
    load_submissions(subs, jobs=1)
    monkeypatch.setattr(verify, "_RESCORED", {})
    path = subs / "colour-histogram" / "seed1" / "scores.json"
    scores = json.loads(path.read_text())
    scores["semantic_projection_accuracy"]["estimate"] += 0.05
    path.write_text(json.dumps(scores))
    with pytest.raises(InvalidSubmissionError, match="differs from re-scoring"):
        load_submissions(subs, jobs=1)


def test_a_damaged_cache_file_is_computed_again(subs, monkeypatch):
    first = _summaries(load_submissions(subs, jobs=1))
    for f in (subs.parent / "cache" / "rescore").rglob("*.npz"):
        f.write_bytes(b"not a pickle")
    monkeypatch.setattr(verify, "_RESCORED", {})
    assert _summaries(load_submissions(subs, jobs=1)) == first


def test_parallel_prefetch_gives_the_sequential_result(subs, monkeypatch):
    import spbench.submission.checks as checks

    computed = []
    prefetch = checks.prefetch_rescores

    def counted(tasks, jobs, progress=None):
        computed.append(prefetch(tasks, jobs, progress=progress))
        return computed[-1]

    monkeypatch.setattr(checks, "prefetch_rescores", counted)
    monkeypatch.setenv("SPBENCH_RESCORE_CACHE", "0")
    sequential = _summaries(load_submissions(subs, jobs=1))
    monkeypatch.setattr(verify, "_RESCORED", {})
    assert _summaries(load_submissions(subs, jobs=2)) == sequential
    # one process: the validation pass scores them; two: every seed of both entries on the workers
    assert computed == [0, 3 * len(ENTRIES)]
    assert not (subs.parent / "cache" / "rescore").exists()  # the cache was off
