"""The ground-truth table and its join with predictions.

A ground-truth table has one row per sample: ``sample_id``, ``split``
(``train`` / ``val`` / ``test``), ``object_type`` and ``grasp_type`` (a grasp
id of the vocabulary; labels belong to samples, so an object type may carry
several, PROTOCOL v1.1 §1).  ``val`` holds seen object types, ``test`` unseen
ones.  Optional columns: ``group`` (the bootstrap's unit where given,
PROTOCOL §8) and ``focus`` (``none`` for a dataset without gaze).  The runner
and the scorer are the only places that join predictions with it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.errors import InvalidPredictionsError, InvalidTruthError, describe_ids
from benchmark.predictions import Predictions, read_table
from benchmark.vocabulary import Vocabulary

TRUTH_COLUMNS = ("sample_id", "split", "object_type", "grasp_type")
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class GroundTruth:
    """Validated ground truth: aligned (N,) arrays, ``labels`` as int64 class indices."""

    sample_ids: np.ndarray
    split: np.ndarray
    object_type: np.ndarray
    labels: np.ndarray
    hash: str
    #: (N,) group of each sample, or None without a ``group`` column
    groups: np.ndarray | None = None
    #: "gaze", or "none" for a dataset without gaze (the focus was the image centre)
    focus: str = "gaze"

    def __len__(self) -> int:
        return len(self.sample_ids)

    def mask(self, split: str) -> np.ndarray:
        """Boolean mask of rows in ``split``."""
        return self.split == split


def truth_hash(frame) -> str:
    """SHA-256 of the truth table's content, independent of row order and file format."""
    rows = sorted(zip(*(frame[c].astype(str).tolist() for c in TRUTH_COLUMNS)))
    digest = hashlib.sha256()
    for row in rows:
        digest.update(("\t".join(row) + "\n").encode())
    return digest.hexdigest()


def truth_from_frame(frame, vocabulary: Vocabulary, *, source: str = "truth") -> GroundTruth:
    """Validate a ground-truth DataFrame and encode its grasp labels."""
    missing = [c for c in TRUTH_COLUMNS if c not in frame.columns]
    if missing:
        raise InvalidTruthError(
            f"{source}: missing columns {', '.join(missing)}; expected {', '.join(TRUTH_COLUMNS)}")
    if len(frame) == 0:
        raise InvalidTruthError(f"{source}: the table has a header but no rows; expected one row per sample")
    problems = []
    for column in ("sample_id", "object_type"):
        blank = frame[column].isna().to_numpy() | (frame[column].astype(str).str.strip() == "").to_numpy()
        if blank.any():
            rows = np.flatnonzero(blank)
            problems.append(f"{source}: column {column!r} is empty or NA in {len(rows)} row(s) (first: data row "
                            f"{rows[0] + 1}); every sample needs a {column.replace('_', ' ')}")
    if problems:
        raise InvalidTruthError(problems)
    ids = frame["sample_id"].astype(str).to_numpy()
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        problems.append(f"{source}: duplicate sample ids {describe_ids(uniq[counts > 1])}")
    split = frame["split"].astype(str).str.strip().str.lower().to_numpy()
    bad_split = ~np.isin(split, SPLITS)
    if bad_split.any():
        problems.append(f"{source}: samples {describe_ids(ids[bad_split])} have split values "
                        f"{sorted(set(split[bad_split]))[:5]}; expected one of {', '.join(SPLITS)}")
    grasp = frame["grasp_type"].astype(str).to_numpy()
    unknown = sorted(set(grasp) - set(vocabulary.ids))
    if unknown:
        problems.append(f"{source}: unknown grasp types {describe_ids(unknown)}; vocabulary "
                        f"{vocabulary.name!r} expects {', '.join(vocabulary.ids)}")
    objects = frame["object_type"].astype(str).to_numpy()
    groups = None
    if "group" in frame.columns:
        groups = frame["group"].astype(str).to_numpy()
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
        hash=truth_hash(frame.assign(split=split)),
        groups=groups,
        focus=focus,
    )


def read_truth(path: str | Path, vocabulary: Vocabulary) -> GroundTruth:
    """Read and validate a ground-truth file (CSV or Parquet)."""
    frame = read_table(path, kind="ground-truth", error=InvalidTruthError)
    return truth_from_frame(frame, vocabulary, source=str(path))


def align(predictions: Predictions, truth: GroundTruth, *, required_splits=("val", "test"),
          source: str = "predictions") -> tuple[Predictions, GroundTruth]:
    """Join predictions to truth by sample id.

    Every truth sample of ``required_splits`` must have exactly one prediction,
    and every prediction must name a sample of the truth table (extra ids are
    an error, so a file scored against the wrong split is caught).  Returns
    both restricted to the rows of ``required_splits``, in truth order.
    """
    pred_ids = predictions.sample_ids
    truth_pos = {sid: i for i, sid in enumerate(truth.sample_ids)}
    extra = [sid for sid in pred_ids if sid not in truth_pos]
    needed = np.isin(truth.split, required_splits)
    pred_pos = {sid: i for i, sid in enumerate(pred_ids)}
    missing = [sid for sid in truth.sample_ids[needed] if sid not in pred_pos]
    problems = []
    if missing:
        problems.append(f"{source}: missing predictions for samples {describe_ids(missing)} of splits "
                        f"{', '.join(required_splits)}; expected one row per sample")
    if extra:
        problems.append(f"{source}: samples {describe_ids(extra)} are not in the ground truth "
                        "(wrong split or dataset?)")
    if problems:
        raise InvalidPredictionsError(problems)
    rows = np.flatnonzero(needed)
    order = np.fromiter((pred_pos[s] for s in truth.sample_ids[rows]), dtype=np.int64, count=len(rows))
    sub_truth = GroundTruth(
        sample_ids=truth.sample_ids[rows],
        split=truth.split[rows],
        object_type=truth.object_type[rows],
        labels=truth.labels[rows],
        hash=truth.hash,
        groups=None if truth.groups is None else truth.groups[rows],
        focus=truth.focus,
    )
    return predictions.take(order), sub_truth
