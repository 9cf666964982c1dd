"""What the leaderboard checks instead of trusting: re-scoring, clean figures, safe cells, reproduction.

A submission is data, never files to follow or numbers to believe:

- :func:`tree_problems`: a submission folder holds plain files and folders
  only (no symlink, device, FIFO or socket anywhere in it);
- :func:`rescore` / :func:`score_differences`: the scores of a frozen-split
  entry are recomputed from its ``predictions.parquet`` and the frozen split
  (the truth hash and ``n`` too) with the options its ``scores.json``
  records, and any difference refuses the entry; the site shows the
  recomputed numbers;
- :func:`png_problem`, :func:`sanitize_svg`: figures are PNG files (checked by
  signature) or SVG passed through a sanitiser that drops scripts, event
  attributes, foreign objects and external references;
- :func:`csv_safe`: text cells that a spreadsheet would run as a formula
  (``= + - @``, tab, carriage return) are written as text;
- :func:`reproduce_submission`: the maintainer's check of an entry whose
  plugin is available: the plugin is run again on the frozen splits and its
  predictions are compared with the submitted ones; the result is recorded in
  ``reproduced.json`` and the site marks the entry "reproduced" (else
  "self-reported").

Why one module of ~600 lines: it is the leaderboard's one list of "checked, not trusted"
rules, read as a whole by a maintainer reviewing what an entry can and cannot smuggle in;
the re-scoring part (``rescore`` … ``score_differences``, with its per-process and on-disk
caches) is the largest and the natural first split (``benchmark/verify/rescore.py``), left
for a change that can also move the tests that monkeypatch ``verify._RESCORED`` and
``verify.rescore_result``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import pickle
import platform
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pandas as pd

import benchmark
from benchmark.errors import InvalidSubmissionError, SpbenchError
from benchmark.io import file_sha256, to_jsonable, write_bytes_atomic
from benchmark.parallel import process_map
from benchmark.predictions import read_predictions
from benchmark.scoring import ScoreConfig, ScoreResult, score
from benchmark.truth import load_truth
from benchmark.vocabulary import load_vocabulary

#: scores.json fields that describe where and with what a file was made, not what it measures.
RESCORE_IGNORED = ("toolkit_version", "predictions", "files")
#: Two numbers agree when |a - b| <= ATOL + RTOL * |b| (re-scoring on another machine may differ in the
#: last bits of an iterative fit; an edited number differs by far more).
ATOL, RTOL = 1e-9, 1e-7
#: Largest difference between submitted and reproduced probabilities that still counts as reproduced
#: (predictions are stored as float32).
REPRODUCE_ATOL = 1e-5
REPRODUCED_FILE = "reproduced.json"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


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


# ----------------------------------------------------------------------------- figures


def png_problem(path: Path) -> str | None:
    """None if ``path`` starts with the PNG signature, else the problem."""
    with open(path, "rb") as fh:
        head = fh.read(len(PNG_SIGNATURE))
    if head != PNG_SIGNATURE:
        return f"{path}: not a PNG file (its first bytes are not the PNG signature)"
    return None


_SVG_NS = "http://www.w3.org/2000/svg"
_XLINK = "{http://www.w3.org/1999/xlink}href"
#: Elements dropped with everything inside them.
_DROPPED = {
    "script",
    "foreignobject",
    "iframe",
    "object",
    "embed",
    "audio",
    "video",
    "handler",
    "listener",
    "set",
    "animate",
    "animatemotion",
    "animatetransform",
    "discard",
}
_SAFE_DATA = re.compile(r"^data:image/(png|jpeg|gif);base64,[A-Za-z0-9+/=\s]*$")
_URL = re.compile(r"url\(\s*(['\"]?)(?!#)[^)]*\1\s*\)", re.IGNORECASE)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1].lower()


def _clean_style(text: str) -> str:
    text = re.sub(r"@import[^;]*;?", "", text, flags=re.IGNORECASE)
    text = re.sub(r"expression\s*\(", "(", text, flags=re.IGNORECASE)
    return _URL.sub("none", text)


def _safe_link(value: str) -> bool:
    value = value.strip()
    return value.startswith("#") or bool(_SAFE_DATA.match(value))


def sanitize_svg(data: bytes, *, source: str = "figure") -> bytes:
    """An SVG with scripts, event attributes (``on*``), foreign objects, animations and every external
    reference (links, ``url(...)`` to other documents, ``@import``) removed; what matplotlib draws stays.

    Raises :class:`InvalidSubmissionError` for a file that is not an SVG document.  Entity declarations
    are refused outright (no entity expansion).
    """
    if b"<!ENTITY" in data or b"<!entity" in data:
        raise InvalidSubmissionError(f"{source}: SVG declares XML entities; export the figure again without them")
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        raise InvalidSubmissionError(f"{source}: not a well-formed SVG ({exc})") from None
    if _local(root.tag) != "svg":
        raise InvalidSubmissionError(f"{source}: the root element is <{_local(root.tag)}>, not <svg>")

    def clean(element) -> None:
        for child in list(element):
            if not isinstance(child.tag, str) or _local(child.tag) in _DROPPED:
                element.remove(child)
                continue
            clean(child)
        for key in list(element.attrib):
            name = _local(key)
            value = element.attrib[key]
            if name.startswith("on") or (name == "href" and not _safe_link(value)):
                del element.attrib[key]
            elif name == "style" or "url(" in value.lower():
                element.attrib[key] = _clean_style(value)
        if _local(element.tag) == "style" and element.text:
            element.text = _clean_style(element.text)
        if _local(element.tag) == "a":  # a link is a way out of the page: keep its content, drop the link
            for key in list(element.attrib):
                if _local(key) in ("href", "target"):
                    del element.attrib[key]

    clean(root)
    ElementTree.register_namespace("", _SVG_NS)
    ElementTree.register_namespace("xlink", "http://www.w3.org/1999/xlink")
    return ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)


# ----------------------------------------------------------------------------- CSV cells


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_safe(value):
    """A text cell that a spreadsheet would take for a formula, prefixed with ``'``; anything else unchanged."""
    if isinstance(value, str) and value.startswith(_FORMULA_START):
        return "'" + value
    return value


def csv_safe_frame(frame):
    """A copy of ``frame`` with :func:`csv_safe` applied to its text (object) columns."""
    frame = frame.copy()
    for column in frame.columns:
        if frame[column].dtype == object or pd.api.types.is_string_dtype(frame[column].dtype):
            frame[column] = frame[column].map(csv_safe)
    return frame


# ----------------------------------------------------------------------------- re-scoring


def config_of(scores: dict):
    """The :class:`~benchmark.scoring.ScoreConfig` a scores.json was computed with (from what it records)."""
    boot = scores.get("bootstrap") or {}
    calibrators = tuple(k for k in (scores.get("calibration") or {}) if k != "raw")
    try:
        return ScoreConfig(
            n_bins=int(scores.get("n_bins", 10)),
            calibrators=calibrators,
            n_resamples=int(boot.get("n_resamples", 1000)),
            seed=int(boot.get("seed", 0)),
            bootstrap_unit=str(boot.get("unit", "object")),
            confidence=float(boot.get("confidence", 0.95)),
        )
    except (TypeError, ValueError, SpbenchError) as exc:
        raise InvalidSubmissionError(f"scores.json: its 'bootstrap' or 'n_bins' fields are not valid ({exc})") from None


def rescore(predictions_path: Path, scores: dict, vocabulary) -> dict:
    """See :func:`rescore_result`; the summary only."""
    return rescore_result(predictions_path, scores, vocabulary).summary


#: Frozen-split truths read by this process: (dataset, split, size, vocabulary) -> (GroundTruth, split info).
_TRUTHS: dict[tuple, tuple] = {}


def _frozen_truth(scores: dict, vocabulary) -> tuple:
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


def rescore_result(predictions_path: Path, scores: dict, vocabulary):
    """Recompute a frozen-split entry's scores.json from its predictions and the frozen split.

    The truth comes from the split file (checked against the manifest), never
    from the submission; the scoring options are those the scores.json records.
    """
    truth, info = _frozen_truth(scores, vocabulary)
    info = dict(info) if info is not None else info
    preds = read_predictions(predictions_path, vocabulary)
    result = score(preds, truth, vocabulary, config_of(scores), source=str(predictions_path))
    result.summary["split"] = info
    return result


#: Re-scored results of this process: (predictions SHA-256, scores options and split) -> ScoreResult.
_RESCORED: dict[tuple, Any] = {}

#: Format of the files of the persistent re-score cache (bump when ScoreResult's layout changes).
RESCORE_CACHE_FORMAT = "spbench-rescore-cache/1"
_CODE_DIGEST: list[str] = []


def rescore_cache_dir() -> Path | None:
    """``$SPBENCH_CACHE/rescore`` (default ``~/.cache/spbench/rescore``), or None when
    ``SPBENCH_RESCORE_CACHE`` is ``0`` / ``false`` / ``off`` (every entry re-scored from scratch)."""
    if os.environ.get("SPBENCH_RESCORE_CACHE", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    env = os.environ.get("SPBENCH_CACHE")
    return (Path(env).expanduser() if env else Path.home() / ".cache" / "spbench") / "rescore"


def code_digest() -> str:
    """SHA-256 of every ``.py`` file of the installed ``benchmark`` package (path and bytes) and of the
    versions of Python and the numeric libraries: a cached re-score is used only by the same code."""
    if not _CODE_DIGEST:
        import scipy  # lazy: only the on-disk re-score cache names these versions
        import sklearn  # lazy: (as scipy)

        root = Path(benchmark.__file__).resolve().parent
        h = hashlib.sha256()
        for lib in (platform.python_version(), np.__version__, scipy.__version__, sklearn.__version__):
            h.update(lib.encode() + b"\0")
        h.update(pd.__version__.encode() + b"\0")
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
        _CODE_DIGEST.append(h.hexdigest())
    return _CODE_DIGEST[0]


def _rescore_key(digest: str, scores: dict, vocabulary: str) -> tuple:
    options = {k: scores.get(k) for k in ("bootstrap", "n_bins", "split", "vocabulary")}
    options["calibrators"] = list(scores.get("calibration") or {})
    return (digest, json.dumps(options, sort_keys=True, default=str), vocabulary)


def _truth_hash(scores: dict, vocabulary) -> str:
    return str(_frozen_truth(scores, vocabulary)[0].hash)


def _cache_file(key: tuple, scores: dict, vocabulary) -> Path | None:
    """The persistent cache's file of one re-score: named by a SHA-256 over the cache format, the
    code digest, the predictions' SHA-256, the scoring options and the truth's content hash."""
    folder = rescore_cache_dir()
    if folder is None:
        return None
    record = [RESCORE_CACHE_FORMAT, code_digest(), *key, _truth_hash(scores, vocabulary)]
    name = hashlib.sha256(json.dumps(record).encode()).hexdigest()
    return folder / name[:2] / f"{name}.pkl"


def _read_cached(path: Path | None):
    """A ScoreResult from the persistent cache, or None (missing, unreadable or not a ScoreResult:
    then it is computed again and the file replaced)."""
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as fh:
            # The cache is this user's own folder (made 0700), written only by this function's
            # counterpart below from results computed here; submissions never write to it.
            value = pickle.load(fh)
    except Exception:  # noqa: BLE001 - any damage means "not cached"
        return None
    return value if isinstance(value, ScoreResult) else None


def _write_cached(path: Path | None, result) -> None:
    if path is None:
        return
    try:
        path.parent.parent.mkdir(parents=True, exist_ok=True, mode=0o700)  # this user's only
        path.parent.mkdir(exist_ok=True, mode=0o700)
        write_bytes_atomic(path, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:  # a read-only or full cache only costs time
        pass


def rescored_result(predictions_sha256: str):
    """A :class:`~benchmark.scoring.ScoreResult` this process re-scored from predictions with that SHA-256,
    whatever its scoring options, or None: for what depends on the predictions only (their table). What
    depends on the scores too takes :func:`rescored_for`."""
    for key, result in _RESCORED.items():
        if key[0] == predictions_sha256:
            return result
    return None


def rescored_for(predictions_sha256: str, scores: dict):
    """The :class:`~benchmark.scoring.ScoreResult` this process re-scored from exactly these predictions with
    the scoring options and vocabulary ``scores`` records (the site's figures are drawn from it), or None."""
    return _RESCORED.get(_rescore_key(predictions_sha256, scores, scores["vocabulary"]["name"]))


def cached_rescore(predictions_path: Path, predictions_sha256: str | None, scores: dict, vocabulary: str) -> dict:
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
        path = _cache_file(key, scores, vocab)
        result = _read_cached(path)
        if result is None:
            result = rescore_result(predictions_path, scores, vocab)
            _write_cached(path, result)
        _RESCORED[key] = result
    return copy.deepcopy(_RESCORED[key].summary)


def _rescore_task(predictions_path: str, scores: dict, vocabulary: str):
    """One re-score in a worker process of :func:`prefetch_rescores` (None where it fails: the
    caller's own validation then reports why)."""
    try:
        return rescore_result(Path(predictions_path), scores, load_vocabulary(vocabulary))
    except Exception:  # noqa: BLE001 - reported by the sequential pass that follows
        return None


def prefetch_rescores(tasks: list[tuple[Path, dict, str]], jobs: int) -> int:
    """Re-score ``(predictions path, scores.json dict, vocabulary name)`` tasks on ``jobs`` processes
    ahead of the (sequential) validation, which then finds them in this process's cache.  Tasks
    already re-scored here or in the persistent cache are skipped.  Returns the number computed."""
    todo = []
    for pred_path, scores, vocabulary in tasks:
        try:
            key = _rescore_key(file_sha256(pred_path), scores, vocabulary)
            if key in _RESCORED:
                continue
            path = _cache_file(key, scores, load_vocabulary(vocabulary))
        except (OSError, SpbenchError):
            continue  # the validation pass reports it
        cached = _read_cached(path)
        if cached is not None:
            _RESCORED[key] = cached
        else:
            todo.append((key, path, pred_path, scores, vocabulary))
    if jobs <= 1 or len(todo) < 2:
        return 0  # nothing to gain from workers: the validation pass computes them
    results = process_map(_rescore_task, [(str(t[2]), t[3], t[4]) for t in todo], jobs)
    computed = 0
    for (key, path, *_), result in zip(todo, results):
        if result is not None:
            _RESCORED[key] = result
            _write_cached(path, result)
            computed += 1
    return computed


def _leaves(value, path: str = "") -> Iterator[tuple[str, object]]:
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, f"{path}.{key}" if path else str(key))
    elif isinstance(value, list):
        for k, item in enumerate(value):
            yield from _leaves(item, f"{path}[{k}]")
    else:
        yield path, value


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        if not (math.isfinite(a) and math.isfinite(b)):
            return (math.isnan(a) and math.isnan(b)) or a == b
        return abs(a - b) <= ATOL + RTOL * abs(b)
    return a == b


def score_differences(submitted: dict, recomputed: dict, *, limit: int = 8) -> list[str]:
    """Fields where a submitted scores.json differs from the recomputed one (missing and extra ones too)."""
    mine = {k: v for k, v in _leaves(to_jsonable(submitted)) if k.split(".")[0].split("[")[0] not in RESCORE_IGNORED}
    truth = {k: v for k, v in _leaves(to_jsonable(recomputed)) if k.split(".")[0].split("[")[0] not in RESCORE_IGNORED}
    lines = []
    for key in sorted(set(mine) | set(truth)):
        if key not in truth:
            lines.append(f"{key}: submitted {mine[key]!r}, not produced by scoring")
        elif key not in mine:
            lines.append(f"{key}: missing (re-scoring gives {truth[key]!r})")
        elif not _same(mine[key], truth[key]):
            lines.append(f"{key}: submitted {mine[key]!r}, re-scoring gives {truth[key]!r}")
    if len(lines) > limit:
        lines = [*lines[:limit], f"... and {len(lines) - limit} more fields"]
    return lines


# ----------------------------------------------------------------------------- reproduction


def reproduction_status(folder: Path, seeds) -> str:
    """ "reproduced" when ``reproduced.json`` says so for exactly these seeds' current predictions, else
    "self-reported"."""
    path = Path(folder) / REPRODUCED_FILE
    if not path.is_file() or path.is_symlink():
        return "self-reported"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return "self-reported"
    checked = record.get("seeds") or {}
    for seed in seeds:
        entry = checked.get(seed.name) or {}
        if not entry.get("reproduced") or entry.get("predictions_sha256") != seed.predictions_sha256:
            return "self-reported"
    return "reproduced" if seeds and record.get("reproduced") is True else "self-reported"


def __getattr__(name: str):
    # PEP 562: `reproduce_submission` moved to benchmark.reproduce (it loads submissions, which import this
    # module); the old name still works for user code without an import cycle at load time.
    if name == "reproduce_submission":
        from benchmark.reproduce import reproduce_submission  # lazy: the cycle above

        return reproduce_submission
    raise AttributeError(f"module 'benchmark.verify' has no attribute {name!r}")
