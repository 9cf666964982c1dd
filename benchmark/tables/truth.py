"""The ground-truth table and its join with predictions.

A ground-truth table has one row per sample: ``sample_id``, ``split``
(``train`` / ``val`` / ``test``), ``object_type`` and ``grasp_type`` (a grasp
id of the vocabulary; labels belong to samples, so an object type may carry
several, docs/protocol.md v1.1 §1).  ``val`` holds seen object types, ``test`` unseen
ones.  Optional columns: ``group`` (the bootstrap's unit where given,
docs/protocol.md §8) and ``focus`` (``none`` for a dataset without gaze).  The runner
and the scorer are the only places that join predictions with it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from spbench.data import datasets
from spbench.errors import (
    InvalidInputError,
    InvalidPredictionsError,
    InvalidTruthError,
    SplitMismatchError,
    describe_ids,
)
from spbench.splits import SCORED_SPLITS, SPLIT_NAMES, load_split, resolve_split_path, split_hash, split_table
from spbench.tables.predictions import Predictions, duplicate_values, read_table, release_table_memory
from spbench.vocabulary import Vocabulary
from spbench.wording import option

TRUTH_COLUMNS = ("sample_id", "split", "object_type", "grasp_type")

#: Where the ground truth came from, as scores.json's ``split`` field records it: ``dataset``,
#: ``split``, ``split_name``, ``split_hash``, ``dataset_version`` (and ``size`` for a dataset).
SplitInfo = dict[str, Any]


@dataclass(frozen=True)
class GroundTruth:
    """Validated ground truth: aligned (N,) arrays, ``labels`` as int64 class indices."""

    sample_ids: NDArray[np.str_]
    split: NDArray[np.object_]
    object_type: NDArray[np.object_]
    labels: NDArray[np.int64]
    hash: str
    #: (N,) group of each sample, or None without a ``group`` column
    groups: NDArray[np.object_] | None = None
    #: "gaze", or "none" for a dataset without gaze (the focus was the image centre)
    focus: str = "gaze"

    def __len__(self) -> int:
        return len(self.sample_ids)

    def mask(self, split: str) -> NDArray[np.bool_]:
        """Boolean mask of rows in ``split``."""
        mask: NDArray[np.bool_] = self.split == split
        return mask


def truth_hash(frame: pd.DataFrame, *, unique_ids: bool | None = None) -> str:
    """SHA-256 of the truth table's content, independent of row order and file format.

    The digest covers the rows as ``"\t"``-joined strings, one ``"\n"``-ended
    line each, in sorted order (sample_id, split, object_type, grasp_type).
    With unique sample ids (``unique_ids``; checked when None) the order is
    that of the ids alone, and the text is hashed in chunks of rows rather than
    built for all rows at once (10^6 rows: ~0.4 GB less at peak).
    """
    columns = [frame[c].astype(str) for c in TRUTH_COLUMNS]
    if unique_ids is None:
        unique_ids = bool(columns[0].is_unique)
    if not unique_ids:
        rows = sorted(zip(*(col.tolist() for col in columns)))
        return hashlib.sha256(("\n".join(map("\t".join, rows)) + "\n").encode()).hexdigest()
    # Sorting strings by code point (Python's order) = by UTF-8 bytes (pyarrow's).
    order = np.asarray(columns[0].argsort(), dtype=np.int64)
    digest = hashlib.sha256()
    for start in range(0, len(order), 65536):
        take = order[start : start + 65536]
        parts = [col.iloc[take].tolist() for col in columns]
        digest.update(("\n".join(map("\t".join, zip(*parts))) + "\n").encode())
    return digest.hexdigest()


def _shared_strings(values: NDArray[Any]) -> NDArray[Any]:
    """The same object array of strings, each distinct value one shared ``str`` object: a column of
    a few distinct values (split, object type) then costs a pointer a row, not a string a row
    (10⁶ rows: about 8 MB instead of 60-70 MB per column, the peak of `spbench score` at 10⁶)."""

    codes, uniques = pd.factorize(values)
    if (codes < 0).any():  # a missing value (NaN): leave the column as it is
        return values
    shared: NDArray[np.object_] = np.asarray(uniques, dtype=object)[codes]
    return shared


def unknown_grasp_message(source: str, grasp: NDArray[Any], unknown: list[str], vocabulary: Vocabulary) -> str:
    """The unknown grasp names of a truth table, with the rows they take, and where a vocabulary may be."""
    rows = int(np.isin(grasp, unknown).sum())
    hint = "pass --vocabulary FILE (the vocabulary the labels were written in)"
    for folder in (Path(source).parent, Path(source).parent.parent):
        if (folder / "vocabulary.json").is_file():  # a run folder's vocabulary, beside its truth
            hint = f"pass --vocabulary {folder / 'vocabulary.json'} (the run's vocabulary)"
            break
    names = ", ".join(repr(str(u)) for u in unknown[:5]) + (
        f" (and {len(unknown) - 5} more)" if len(unknown) > 5 else ""
    )
    return (
        f"{source}: unknown grasp types {names} in {rows} {'row' if rows == 1 else 'rows'} of {len(grasp)}; "
        f"vocabulary {vocabulary.name!r} expects {', '.join(vocabulary.ids)}; {hint}"
    )


def truth_caveats(truth: GroundTruth, split_info: SplitInfo | None) -> list[str]:
    """What scoring a truth table cannot know, where it was given without its frozen split
    (``split_info`` None): each missing piece, and what the scores do instead."""
    if split_info:
        return []
    caveats = ["no split file: the scores carry no split hash (pass --split FILE, or score the run folder)"]
    if not (truth.split == "train").any():
        caveats.append("no train rows: no train-majority chance line, and no train label noise")
    if truth.groups is None:
        caveats.append("no group column: the bootstrap resamples object types, not groups")
    return caveats


def truth_from_frame(frame: pd.DataFrame, vocabulary: Vocabulary, *, source: str = "truth") -> GroundTruth:
    """Validate a ground-truth DataFrame and encode its grasp labels."""
    missing = [c for c in TRUTH_COLUMNS if c not in frame.columns]
    if missing:
        raise InvalidTruthError(f"{source}: missing columns {', '.join(missing)}; expected {', '.join(TRUTH_COLUMNS)}")
    if len(frame) == 0:
        raise InvalidTruthError(f"{source}: the table has a header but no rows; expected one row per sample")
    problems: list[str] = []
    for column in ("sample_id", "object_type"):
        blank = frame[column].isna().to_numpy() | (frame[column].astype(str).str.strip() == "").to_numpy()
        if blank.any():
            rows = np.flatnonzero(blank)
            problems.append(
                f"{source}: column {column!r} is empty or NA in {len(rows)} row(s) (first: data row "
                f"{rows[0] + 1}); every sample needs a {column.replace('_', ' ')}"
            )
    if problems:
        raise InvalidTruthError(problems)
    ids = frame["sample_id"].astype(str).to_numpy()
    duplicates = duplicate_values(ids)
    if len(duplicates):
        problems.append(f"{source}: duplicate sample ids {describe_ids(duplicates)}")
    split = _shared_strings(frame["split"].astype(str).str.strip().str.lower().to_numpy())
    bad_split = ~np.isin(split, SPLIT_NAMES)
    if bad_split.any():
        problems.append(
            f"{source}: samples {describe_ids(ids[bad_split])} have split values "
            f"{sorted(set(split[bad_split]))[:5]}; expected one of {', '.join(SPLIT_NAMES)}"
        )
    grasp = frame["grasp_type"].astype(str).to_numpy()
    unknown = sorted(set(grasp) - set(vocabulary.ids))
    if unknown:
        problems.append(unknown_grasp_message(source, grasp, unknown, vocabulary))
    objects = _shared_strings(frame["object_type"].astype(str).to_numpy())
    groups = None
    if "group" in frame.columns:
        groups = _shared_strings(frame["group"].astype(str).to_numpy())
        empty = frame["group"].isna().to_numpy() | (np.char.strip(groups.astype(str)) == "")
        if empty.any():
            problems.append(f"{source}: samples {describe_ids(ids[empty])} have an empty group")
    focus = "gaze"
    if "focus" in frame.columns:
        values = sorted(set(frame["focus"].astype(str).str.strip().str.lower()))
        if values not in (["gaze"], ["none"]):
            problems.append(f"{source}: column focus holds {values[:5]}; expected all 'gaze' or all 'none'")
        else:
            focus = values[0]
    if problems:
        raise InvalidTruthError(problems)
    return GroundTruth(
        sample_ids=ids,
        split=split,
        object_type=objects,
        labels=vocabulary.encode(grasp, source=source),
        hash=truth_hash(frame.assign(split=split), unique_ids=True),  # duplicates were rejected above
        groups=groups,
        focus=focus,
    )


def read_truth(path: str | Path, vocabulary: Vocabulary) -> GroundTruth:
    """Read and validate a ground-truth file (CSV or Parquet)."""
    frame = read_table(path, kind="ground-truth", error=InvalidTruthError)
    try:
        return truth_from_frame(frame, vocabulary, source=str(path))
    finally:
        del frame
        release_table_memory()  # the table's Arrow buffers, kept by pyarrow's pool otherwise


def align(
    predictions: Predictions,
    truth: GroundTruth,
    *,
    required_splits: Sequence[str] = SCORED_SPLITS,
    source: str = "predictions",
) -> tuple[Predictions, GroundTruth]:
    """Join predictions to truth by sample id.

    Every truth sample of ``required_splits`` must have exactly one prediction,
    and every prediction must name a sample of the truth table (extra ids are
    an error, so a file scored against the wrong split is caught).  Returns
    both restricted to the rows of ``required_splits``, in truth order.
    """

    pred_ids = predictions.sample_ids
    # Index lookups (hash tables) instead of Python dicts: ids are unique on both sides.
    truth_index = pd.Index(truth.sample_ids)
    pred_index = pd.Index(pred_ids)
    extra = pred_ids[truth_index.get_indexer(pred_ids) < 0].tolist()
    needed = np.isin(truth.split, required_splits)
    rows = np.flatnonzero(needed)
    order = pred_index.get_indexer(truth.sample_ids[rows])
    missing = truth.sample_ids[rows][order < 0].tolist()
    problems: list[str] = []
    if missing:
        problems.append(
            f"{source}: missing predictions for samples {describe_ids(missing)} of splits "
            f"{', '.join(required_splits)}; expected one row per sample"
        )
    if extra:
        problems.append(
            f"{source}: samples {describe_ids(extra)} are not in the ground truth (wrong split or dataset?)"
        )
    if problems:
        raise InvalidPredictionsError(problems)
    order = order.astype(np.int64)
    if rows.size == len(truth):
        sub_truth = truth  # every row is needed, in truth order: no copies
    else:
        sub_truth = GroundTruth(
            sample_ids=truth.sample_ids[rows],
            split=truth.split[rows],
            object_type=truth.object_type[rows],
            labels=truth.labels[rows],
            hash=truth.hash,
            groups=None if truth.groups is None else truth.groups[rows],
            focus=truth.focus,
        )
    if (
        order.size == len(predictions)
        and predictions.probs.flags.c_contiguous
        and np.array_equal(order, np.arange(order.size))
    ):
        # already in truth order and row-major (what take() returns): share, do not copy
        return predictions, sub_truth
    return predictions.take(order), sub_truth


def load_truth(
    truth_path: str | Path | None,
    dataset: str | None,
    split: str | Path,
    size: str,
    vocabulary: Vocabulary,
    *,
    truth_split: bool = False,
) -> tuple[GroundTruth, SplitInfo | None]:
    """Ground truth from a file, or from a dataset plus a frozen split; returns (truth, split_info).

    ``truth_split``: with a truth file, ``split`` is the frozen split file it was cut
    from; it is verified, compared with the truth row by row, and its hash recorded.
    """
    if truth_path and dataset:
        raise InvalidInputError(f"pass either {option('truth')} or {option('dataset')}, not both")
    if truth_path and truth_split:
        return _truth_with_split(truth_path, split, vocabulary)
    if truth_path:
        return read_truth(truth_path, vocabulary), None
    if not dataset:
        raise InvalidInputError(
            f"no ground truth: pass {option('truth')} (columns sample_id, split, object_type, grasp_type) "
            f"or {option('dataset_example')}"
        )
    loaded = datasets.load_split_truth(dataset, split, size=size)
    info = {
        "dataset": dataset,
        "split": split,
        "size": size,
        "split_name": loaded.provenance.name,
        "split_hash": loaded.provenance.hash,
        "dataset_version": loaded.provenance.dataset_version,
    }
    return truth_from_frame(loaded.samples, vocabulary, source=f"{dataset}/{size}/{split}"), info


def _truth_with_split(
    truth_path: str | Path, split: str | Path, vocabulary: Vocabulary
) -> tuple[GroundTruth, SplitInfo]:
    path = resolve_split_path(split)
    loaded = load_split(path)
    frame = read_table(truth_path, kind="ground-truth", error=InvalidInputError)
    truth = truth_from_frame(frame, vocabulary, source=str(truth_path))
    expected = split_table(loaded).set_index("sample_id")
    got = frame.assign(sample_id=frame["sample_id"].astype(str)).set_index("sample_id")
    cols = ["split", "object_type", "grasp_type"]
    if (
        set(got.index) != set(expected.index)
        or not (got.loc[expected.index, cols].astype(str).to_numpy() == expected[cols].astype(str).to_numpy()).all()
    ):
        raise SplitMismatchError(
            f"{truth_path}: the ground truth is not the one of split {path} (other samples, "
            "sides or labels); score it without --split or against the right split"
        )
    info = {
        "split": str(path),
        "split_name": loaded.name,
        "split_hash": split_hash(loaded),
        "dataset": loaded.dataset,
        "dataset_version": loaded.dataset_version,
    }
    return truth, info
