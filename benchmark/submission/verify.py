"""What the leaderboard checks instead of trusting: the folder, safe cells, re-scoring, reproduction.

A submission is data, never files to follow or numbers to believe:

- :func:`tree_problems`: a submission folder holds plain files and folders
  only (no symlink, device, FIFO or socket anywhere in it);
- :func:`rescore` / :func:`score_differences`: the scores of a frozen-split
  entry are recomputed from its ``predictions.parquet`` and the frozen split
  (the truth hash and ``n`` too) with the options its ``scores.json``
  records; each field is compared with the tolerance of its kind
  (:mod:`spbench.scoring.tolerance`), a difference beyond it refuses the entry, and
  the site shows the recomputed numbers;
- :func:`csv_safe`: text cells that a spreadsheet would run as a formula
  (``= + - @``, tab, carriage return) are written as text;
- :func:`reproduction_status`: the "reproduced" tier, read from the maintainer's
  ledger (:mod:`spbench.submission.ledger`), never from a submission folder.

Submitted figures are not read at all: the site draws every figure itself from
the re-scored results.  The re-scores are cached per process and on disk
(:mod:`spbench.submission.rescore_cache`: data only, checked on read).
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import platform
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spbench.config import ScoreConfig
from spbench.errors import InvalidSubmissionError, SpbenchError
from spbench.io import file_sha256
from spbench.scoring import stats
from spbench.scoring.score import ScoreResult, score
from spbench.scoring.tolerance import IGNORED_FIELDS, FieldDifference, compare_scores, problems
from spbench.submission import ledger as ledgers
from spbench.submission import rescore_cache
from spbench.system.parallel import WorkerCrashed, process_map
from spbench.tables.predictions import Predictions, read_predictions
from spbench.tables.truth import GroundTruth, SplitInfo, load_truth
from spbench.vocabulary import Vocabulary, load_vocabulary

#: scores.json fields that describe where and with what a file was made, not what it measures.
RESCORE_IGNORED = IGNORED_FIELDS
#: Largest difference between submitted and reproduced probabilities that still counts as reproduced
#: (predictions are stored as float32).
REPRODUCE_ATOL = 1e-5
#: The interval level of every headline number (docs/protocol.md §8): a scores.json with another is refused.
PROTOCOL_CONFIDENCE = 0.95


# ----------------------------------------------------------------------------- the folder itself


def tree_problems(folder: Path) -> list[str]:
    """Symlinks and special files in (or as) a submission folder: each is a problem, nothing is followed."""
    folder = Path(folder)
    if folder.is_symlink():
        return [f"{folder}: is a symlink; a submission is a plain folder"]
    problems = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        for name in sorted(dirs + files):
            path = Path(root) / name
            if path.is_symlink():
                problems.append(
                    f"{path}: is a symlink (to {os.readlink(path)!r}); a submission holds plain "
                    "files only: copy the file in"
                )
            elif not (path.is_dir() or path.is_file()):
                problems.append(f"{path}: is not a regular file (a device, FIFO or socket)")
    return problems


# ----------------------------------------------------------------------------- CSV cells


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_safe(value: object) -> object:
    """A text cell that a spreadsheet would take for a formula, prefixed with ``'``; anything else unchanged."""
    if isinstance(value, str) and value.startswith(_FORMULA_START):
        return "'" + value
    return value


def csv_safe_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``frame`` with :func:`csv_safe` applied to its text (object) columns."""
    frame = frame.copy()
    for column in frame.columns:
        if frame[column].dtype == object or pd.api.types.is_string_dtype(frame[column].dtype):
            frame[column] = frame[column].map(csv_safe)
    return frame


# ----------------------------------------------------------------------------- re-scoring


def config_of(scores: dict[str, Any]) -> ScoreConfig:
    """The :class:`~spbench.config.ScoreConfig` a scores.json was computed with (from what it records)."""
    boot = scores.get("bootstrap") or {}
    calibrators = tuple(k for k in (scores.get("calibration") or {}) if k != "raw")
    try:
        return ScoreConfig(
            n_bins=int(scores.get("n_bins", 10)),
            calibrators=calibrators,
            n_resamples=int(boot.get("n_resamples", stats.DEFAULT_N_RESAMPLES)),
            seed=int(boot.get("seed", 0)),
            bootstrap_unit=str(boot.get("unit", "object")),
            confidence=float(boot.get("confidence", PROTOCOL_CONFIDENCE)),
        )
    except (TypeError, ValueError, SpbenchError) as exc:
        raise InvalidSubmissionError(f"scores.json: its 'bootstrap' or 'n_bins' fields are not valid ({exc})") from None


def rescore(predictions_path: Path, scores: dict[str, Any], vocabulary: Vocabulary) -> dict[str, Any]:
    """See :func:`rescore_result`; the summary only."""
    return rescore_result(predictions_path, scores, vocabulary).summary


#: Frozen-split truths read by this process: (dataset, split, size, vocabulary) -> (GroundTruth, split info).
_TRUTHS: dict[tuple[Any, ...], tuple[GroundTruth, SplitInfo | None]] = {}


def _frozen_truth(scores: dict[str, Any], vocabulary: Vocabulary) -> tuple[GroundTruth, SplitInfo | None]:
    """(GroundTruth, split info) of the frozen split a scores.json names, read from ``splits/`` and
    verified once per process (a build re-scores many entries on one split)."""
    split = scores.get("split") or {}
    key = (split.get("dataset"), split.get("split"), split.get("size"), vocabulary.name, tuple(vocabulary.ids))
    if key not in _TRUTHS:
        # a scores.json that names a dataset names its split and size too (load_truth writes all three)
        _TRUTHS[key] = load_truth(
            None,
            split.get("dataset"),
            split.get("split"),  # type: ignore[arg-type]
            split.get("size"),  # type: ignore[arg-type]
            vocabulary,
        )
    return _TRUTHS[key]


def _read_bounded(predictions_path: Path, truth: GroundTruth, vocabulary: Vocabulary) -> Predictions:
    """The predictions file, read only after its footer shows at most the frozen split's rows."""
    return read_predictions(predictions_path, vocabulary, max_rows=len(truth.sample_ids))


def rescore_result(predictions_path: Path, scores: dict[str, Any], vocabulary: Vocabulary) -> ScoreResult:
    """Recompute a frozen-split entry's scores.json from its predictions and the frozen split.

    The truth comes from the split file (checked against the manifest), never
    from the submission; the scoring options are those the scores.json records.
    """
    truth, info = _frozen_truth(scores, vocabulary)
    info = dict(info) if info is not None else info
    preds = _read_bounded(predictions_path, truth, vocabulary)
    result = score(preds, truth, vocabulary, config_of(scores), source=str(predictions_path))
    result.summary["split"] = info
    return result


#: Re-scored results of this process: (predictions SHA-256, scores options and split) -> ScoreResult.
_RESCORED: dict[tuple[Any, ...], ScoreResult] = {}
_CODE_DIGEST: list[str] = []


def rescore_cache_dir() -> Path | None:
    """Where re-scores persist across runs (:func:`spbench.submission.rescore_cache.cache_dir`)."""
    return rescore_cache.cache_dir()


def code_digest() -> str:
    """SHA-256 of every ``.py`` file of the installed ``spbench`` package (path and bytes) and of the
    versions of Python and the numeric libraries: a cached re-score is used only by the same code."""
    if not _CODE_DIGEST:
        import scipy  # lazy: only the on-disk re-score cache names these versions
        import sklearn  # lazy: (as scipy)

        root = Path(__file__).resolve().parents[1]  # the package: spbench/ (benchmark/ in a checkout)
        h = hashlib.sha256()
        for lib in (platform.python_version(), np.__version__, scipy.__version__, sklearn.__version__):
            h.update(lib.encode() + b"\0")
        h.update(pd.__version__.encode() + b"\0")
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
        _CODE_DIGEST.append(h.hexdigest())
    return _CODE_DIGEST[0]


def _rescore_key(digest: str, scores: dict[str, Any], vocabulary: str) -> tuple[Any, ...]:
    options = {k: scores.get(k) for k in ("bootstrap", "n_bins", "split", "vocabulary")}
    options["calibrators"] = list(scores.get("calibration") or {})
    return (digest, json.dumps(options, sort_keys=True, default=str), vocabulary)


def _cache_record(key: tuple[Any, ...], scores: dict[str, Any], vocabulary: Vocabulary) -> list[str]:
    """What a persistent cache entry is for: the code digest, the key and the truth's content hash."""
    return [code_digest(), *key, str(_frozen_truth(scores, vocabulary)[0].hash)]


def _from_cache(
    key: tuple[Any, ...], predictions_path: Path, scores: dict[str, Any], vocabulary: Vocabulary
) -> tuple[ScoreResult | None, Path | None, list[str]]:
    """(cached ScoreResult or None, its file, its record): the persistent cache's entry, checked against
    the predictions and the frozen split (:func:`spbench.submission.rescore_cache.read`)."""
    record = _cache_record(key, scores, vocabulary)
    path = rescore_cache.cache_file(record)
    if path is None or not path.is_file():
        return None, path, record
    truth, _ = _frozen_truth(scores, vocabulary)
    preds = _read_bounded(predictions_path, truth, vocabulary)
    return rescore_cache.read(path, record, preds, truth, vocabulary), path, record


def rescored_result(predictions_sha256: str) -> ScoreResult | None:
    """A :class:`~spbench.scoring.score.ScoreResult` this process re-scored from predictions with that SHA-256,
    whatever its scoring options, or None: for what depends on the predictions only (their table). What
    depends on the scores too takes :func:`rescored_for`."""
    for key, result in _RESCORED.items():
        if key[0] == predictions_sha256:
            return result
    return None


def rescored_for(predictions_sha256: str, scores: dict[str, Any]) -> ScoreResult | None:
    """The :class:`~spbench.scoring.score.ScoreResult` this process re-scored from exactly these predictions with
    the scoring options and vocabulary ``scores`` records (the site's figures are drawn from it), or None."""
    return _RESCORED.get(_rescore_key(predictions_sha256, scores, scores["vocabulary"]["name"]))


def cached_rescore(
    predictions_path: Path, predictions_sha256: str | None, scores: dict[str, Any], vocabulary: str
) -> dict[str, Any]:
    """:func:`rescore`, computed once for the same predictions bytes, scoring options, truth and code:
    once per process, and across processes through the persistent cache (:func:`rescore_cache_dir`;
    a rebuild re-scores only new or changed entries)."""
    digest = file_sha256(predictions_path)
    if predictions_sha256 is not None and digest != predictions_sha256:
        raise InvalidSubmissionError(
            f"{predictions_path}: SHA-256 {digest[:12]}… is not the recorded {predictions_sha256[:12]}…"
        )
    key = _rescore_key(digest, scores, vocabulary)
    if key not in _RESCORED:
        vocab = load_vocabulary(vocabulary)
        result, path, record = _from_cache(key, predictions_path, scores, vocab)
        if result is None:
            result = rescore_result(predictions_path, scores, vocab)
            rescore_cache.write(path, record, result)
        _RESCORED[key] = result
    return copy.deepcopy(_RESCORED[key].summary)


def _rescore_task(predictions_path: str, scores: dict[str, Any], vocabulary: str) -> ScoreResult | None:
    """One re-score in a worker process of :func:`prefetch_rescores` (None where it fails: the
    caller's own validation then reports why)."""
    try:
        return rescore_result(Path(predictions_path), scores, load_vocabulary(vocabulary))
    except Exception:  # noqa: BLE001 - reported by the sequential pass that follows
        return None


def prefetch_rescores(
    tasks: list[tuple[Path, dict[str, Any], str]], jobs: int, *, progress: Callable[[int, int], None] | None = None
) -> int:
    """Re-score ``(predictions path, scores.json dict, vocabulary name)`` tasks on ``jobs`` processes
    ahead of the (sequential) validation, which then finds them in this process's cache.  Tasks
    already re-scored here or in the persistent cache are skipped.  ``progress(done, total)`` after
    each computed task.  Returns the number computed."""
    todo = []
    for pred_path, scores, vocabulary in tasks:
        try:
            key = _rescore_key(file_sha256(pred_path), scores, vocabulary)
            if key in _RESCORED:
                continue
            cached, path, record = _from_cache(key, pred_path, scores, load_vocabulary(vocabulary))
        except (OSError, SpbenchError):
            continue  # the validation pass reports it
        if cached is not None:
            _RESCORED[key] = cached
        else:
            todo.append((key, path, record, pred_path, scores, vocabulary))
    if jobs <= 1 or len(todo) < 2:
        return 0  # nothing to gain from workers: the validation pass computes them
    try:
        results = process_map(_rescore_task, [(str(t[3]), t[4], t[5]) for t in todo], jobs, progress=progress)
    except WorkerCrashed as crash:
        # the sequential validation pass computes them in this process instead, where an error is reported
        import warnings  # lazy: only this fallback warns

        warnings.warn(f"{crash}; re-scoring in this process instead", RuntimeWarning, stacklevel=2)
        return 0
    computed = 0
    for (key, path, record, *_), result in zip(todo, results):
        if result is not None:
            _RESCORED[key] = result
            rescore_cache.write(path, record, result)
            computed += 1
    return computed


def score_comparison(submitted: dict[str, Any], recomputed: dict[str, Any]) -> list[FieldDifference]:
    """Every field where a submitted scores.json differs from the re-scored one, each judged by the
    tolerance of its kind (:func:`spbench.scoring.tolerance.compare_scores`)."""
    return compare_scores(submitted, recomputed)


def score_differences(submitted: dict[str, Any], recomputed: dict[str, Any], *, limit: int = 8) -> list[str]:
    """The fields where a submitted scores.json differs from the recomputed one beyond tolerance
    (missing and extra ones too), one line each."""
    return problems(compare_scores(submitted, recomputed), limit=limit)


# ----------------------------------------------------------------------------- reproduction


def reproduction_status(folder: Path, seeds: Iterable[Any], ledger: Path | dict[str, Any] | None = None) -> str:
    """ "reproduced" when the maintainer's ledger (:mod:`spbench.submission.ledger`) holds a passing record for
    exactly this submission's content, else "self-reported".  Nothing in the folder can grant it."""
    return ledgers.status(Path(folder), seeds, ledger)
