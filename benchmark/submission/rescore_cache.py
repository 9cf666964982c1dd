"""The persistent re-score cache: data that cannot run code, tied to the code and checked on read.

A leaderboard build re-scores every entry (calibrators, bootstrap: seconds each); the cache keeps
each :class:`~spbench.scoring.score.ScoreResult` so that a rebuild re-scores only new or changed
entries.  It may only ever save time, never decide a number:

- one ``.npz`` file per re-score, read with ``allow_pickle=False``: arrays of numbers and one
  JSON header (no pickle, nothing that a parser could run);
- the header records the key it was written for (cache format, code digest, predictions
  SHA-256, scoring options, truth hash) and a SHA-256 over its own content; a file for another
  key, or whose content does not match its digest, is a miss;
- on read, the parts that are pure counting (sample counts, conventional and SP accuracy, the
  raw confusion matrices) are recomputed from the predictions and the frozen split (a
  millisecond) and must equal the cached ones;
- a file that fails any check is computed again, with a warning naming the file.

The truth and the predictions are never cached: the caller reads them from the frozen split and
the submission, and the cached arrays are attached to them.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spbench.io import to_jsonable, write_bytes_atomic
from spbench.scoring import metrics
from spbench.scoring.score import SIDE_OF_SPLIT, ScoreResult
from spbench.splits import SCORED_SPLITS
from spbench.tables.predictions import Predictions
from spbench.tables.truth import GroundTruth, align
from spbench.vocabulary import Vocabulary

#: Format of the cache's files (bump when ScoreResult's layout changes).
CACHE_FORMAT = "spbench-rescore-cache/2"
#: A cache file larger than this is not read (a re-score of the largest frozen split is a few MB).
MAX_CACHE_BYTES = 512 * 1024 * 1024
_HEADER = "header"


def cache_dir() -> Path | None:
    """``$SPBENCH_CACHE/rescore`` (default ``~/.cache/spbench/rescore``), or None when
    ``SPBENCH_RESCORE_CACHE`` is ``0`` / ``false`` / ``off`` (every entry re-scored from scratch)."""
    if os.environ.get("SPBENCH_RESCORE_CACHE", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    env = os.environ.get("SPBENCH_CACHE")
    return (Path(env).expanduser() if env else Path.home() / ".cache" / "spbench") / "rescore"


def cache_file(record: list[str]) -> Path | None:
    """The file of the re-score whose key is ``record`` (strings), or None with the cache off."""
    folder = cache_dir()
    if folder is None:
        return None
    name = hashlib.sha256(json.dumps([CACHE_FORMAT, *record]).encode()).hexdigest()
    return folder / name[:2] / f"{name}.npz"


def _arrays(result: ScoreResult) -> dict[str, NDArray[Any]]:
    arrays: dict[str, NDArray[Any]] = {}
    for name, probs in result.probs.items():
        if name != "raw":  # the raw probabilities are the predictions file's own
            arrays[f"probs/{name}"] = np.asarray(probs)
    for split, matrix in result.confusion.items():
        arrays[f"confusion/{split}"] = np.asarray(matrix)
    for (name, split), table in result.reliability.items():
        for part in ("lower", "upper", "count", "mean_confidence", "accuracy"):
            arrays[f"reliability/{name}/{split}/{part}"] = np.asarray(getattr(table, part))
    return arrays


def _digest(header: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> str:
    h = hashlib.sha256(json.dumps(header, sort_keys=True).encode())
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        h.update(f"\0{key}\0{value.dtype.str}\0{value.shape}\0".encode())
        h.update(value.tobytes())
    return h.hexdigest()


def write(path: Path | None, record: list[str], result: ScoreResult) -> None:
    """Store ``result`` under ``path`` (atomically; a read-only or full cache only costs time)."""
    if path is None:
        return
    arrays = _arrays(result)
    header = {
        "format": CACHE_FORMAT,
        "record": record,
        "summary": to_jsonable(result.summary),
        "fitted": {name: to_jsonable(cal.to_dict()) for name, cal in result.fitted.items()},
        "probs": list(result.probs),
    }
    header["sha256"] = _digest(header, arrays)
    buffer = io.BytesIO()
    header_bytes = np.frombuffer(json.dumps(header, allow_nan=True).encode(), dtype=np.uint8)
    np.savez(buffer, allow_pickle=False, **{_HEADER: header_bytes, **arrays})
    try:
        path.parent.parent.mkdir(parents=True, exist_ok=True, mode=0o700)  # this user's only
        path.parent.mkdir(exist_ok=True, mode=0o700)
        write_bytes_atomic(path, buffer.getvalue())
    except OSError:
        pass


def _miss(path: Path, why: str) -> None:
    warnings.warn(f"{path}: re-score cache entry ignored ({why}); computing it again", RuntimeWarning, stacklevel=3)


def read(
    path: Path | None, record: list[str], predictions: Predictions, truth: GroundTruth, vocabulary: Vocabulary
) -> ScoreResult | None:
    """The cached :class:`ScoreResult` of ``record`` rebuilt on ``predictions`` and ``truth`` (as read
    from their sources), or None: no file, or a file that fails a check (then with a warning)."""
    if path is None or not path.is_file():
        return None
    try:
        if path.stat().st_size > MAX_CACHE_BYTES:
            _miss(path, "larger than any re-score")
            return None
        with path.open("rb") as fh:
            if fh.read(4) != b"PK\x03\x04":
                _miss(path, "not an .npz archive")
                return None
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        header = json.loads(arrays.pop(_HEADER).tobytes().decode("utf-8"))
    except (OSError, ValueError, KeyError, UnicodeDecodeError, zipfile.BadZipFile, EOFError) as exc:
        _miss(path, f"unreadable: {exc}")
        return None
    if not isinstance(header, dict) or header.get("format") != CACHE_FORMAT:
        _miss(path, "not a file of this cache format")
        return None
    if header.get("record") != record:
        _miss(path, "written for other predictions, options, truth or code")
        return None
    claimed = header.pop("sha256", None)
    if claimed != _digest(header, arrays):
        _miss(path, "its content does not match its digest")
        return None
    try:
        return _rebuild(header, arrays, predictions, truth, vocabulary)
    except (ValueError, KeyError, TypeError, AssertionError) as exc:
        _miss(path, f"does not match the predictions and the frozen split ({exc})")
        return None


def _rebuild(
    header: dict[str, Any],
    arrays: dict[str, NDArray[Any]],
    predictions: Predictions,
    truth: GroundTruth,
    vocabulary: Vocabulary,
) -> ScoreResult:
    truth_ids = truth.sample_ids
    preds, aligned = align(predictions, truth, required_splits=SCORED_SPLITS)
    summary = header["summary"]
    result = ScoreResult(summary=summary, truth=aligned, predictions=preds, vocabulary=vocabulary, truth_ids=truth_ids)
    result.probs["raw"] = preds.probs
    for name in header["probs"]:
        if name != "raw":
            probs = arrays[f"probs/{name}"]
            if probs.shape != preds.probs.shape or probs.dtype.kind != "f":
                raise ValueError(f"calibrated probabilities {name!r} have shape {probs.shape}")
            result.probs[name] = probs
    from spbench.scoring.calibration import calibrator_from_dict  # lazy: scipy.optimize (as spbench.scoring.score)

    for name, data in header["fitted"].items():
        result.fitted[name] = calibrator_from_dict(data, source=f"cached calibrator {name!r}")
    for key, value in arrays.items():
        kind, *rest = key.split("/")
        if kind == "confusion":
            result.confusion[rest[0]] = value.astype(np.int64)
        elif kind == "reliability" and rest[2] == "lower":
            name, split = rest[0], rest[1]
            parts = {p: arrays[f"reliability/{name}/{split}/{p}"] for p in metrics.Reliability.__dataclass_fields__}
            result.reliability[(name, split)] = metrics.Reliability(**parts)
    # the counting parts, recomputed now (a millisecond): a cached number may only save time
    predicted = metrics.predict(preds.probs)
    for split, side_key in (("val", "conventional_accuracy"), ("test", "semantic_projection_accuracy")):
        mask = aligned.mask(split)
        if summary["n"][split] != int(mask.sum()):
            raise ValueError(f"n.{split} is not the frozen split's")
        if not mask.any():
            continue
        matrix = metrics.confusion_matrix(aligned.labels[mask], predicted[mask], vocabulary.n_classes)
        cached = result.confusion.get(split)
        if cached is None or not np.array_equal(matrix, cached):
            raise ValueError(f"the confusion matrix of {split} is not that of the predictions")
        accuracy = float(np.mean(predicted[mask] == aligned.labels[mask]))
        if summary[side_key]["estimate"] != accuracy:
            raise ValueError(f"{side_key} is not that of the predictions")
        assert SIDE_OF_SPLIT[split] in summary["per_class_recall"]
    return result
