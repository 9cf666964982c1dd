"""The one home of the input checks: probabilities, labels, features, class predictions.

Every module that takes these arrays imports its check from here
(``spbench.scoring.calibration``, ``spbench.scoring.metrics``, ``spbench.tables.predictions``,
``spbench.hgn.inputs``; their old names stay as aliases).  Two styles, as their
callers need them: ``check_*`` raise :class:`~spbench.errors.InvalidInputError`
on the first problem and return the array in canonical dtype;
:func:`probability_problems` lists every problem of a predictions table
(one message per kind, naming the samples) for a report of all of them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from spbench.errors import InvalidInputError, InvalidPredictionsError, describe_ids

__all__ = [
    "ROW_SUM_TOLERANCE",
    "check_features",
    "check_labels",
    "check_metric_inputs",
    "check_probs",
    "class_predictions",
    "probability_problems",
]

#: Tolerance on probability row sums (docs/protocol.md §3): |sum - 1| <= 1e-4.
ROW_SUM_TOLERANCE = 1e-4
#: Rows checked per block (float64 of one block at a time, not of the whole matrix).
CHECK_BLOCK = 65536


def check_probs(
    probs: ArrayLike, *, name: str = "probs", n_classes: int | None = None, keep_dtype: bool = False
) -> np.ndarray:
    """Return ``probs`` as a float64 ``(N, K)`` array after the docs/protocol.md §3 checks.

    Rejects a wrong shape, NaN/Inf, negative values and rows not summing to
    1 ± 1e-4; nothing is renormalised.  ``n_classes`` (if given) is the K the
    calibrator was fitted with.  ``keep_dtype``: return a floating input as it
    is (checked in float64 block by block) instead of a float64 copy; the
    transforms convert block by block (10^6 float32 rows: 104 MB less).
    """
    arr = np.asarray(probs)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InvalidInputError(f"{name}: expected a numeric (N, K) array, found dtype {arr.dtype}")
    if not (keep_dtype and np.issubdtype(arr.dtype, np.floating)):
        arr = arr.astype(np.float64, copy=False)
    if arr.ndim != 2:
        raise InvalidInputError(f"{name}: expected a 2-D (N, K) array of probabilities, found shape {arr.shape}")
    n, k = arr.shape
    if n == 0:
        raise InvalidInputError(f"{name}: expected at least one sample, found 0 rows")
    if k < 2:
        raise InvalidInputError(f"{name}: expected at least 2 classes (columns), found {k}")
    if n_classes is not None and k != n_classes:
        raise InvalidInputError(
            f"{name}: the calibrator was fitted with {n_classes} classes, found {k} columns; "
            "use predictions over the same vocabulary"
        )
    nonfinite, negative, sums = np.empty(n, dtype=bool), np.empty(n, dtype=bool), np.empty(n)
    for s in range(0, n, CHECK_BLOCK):  # row-wise, in float64, without a float64 copy of it all
        block = arr[s : s + CHECK_BLOCK].astype(np.float64, copy=False)
        nonfinite[s : s + CHECK_BLOCK] = ~np.isfinite(block).all(axis=1)
        negative[s : s + CHECK_BLOCK] = (block < 0).any(axis=1)
        sums[s : s + CHECK_BLOCK] = block.sum(axis=1)
    bad = nonfinite
    if bad.any():
        raise InvalidInputError(
            f"{name}: rows {describe_ids(np.flatnonzero(bad))} contain NaN or Inf; expected finite probabilities"
        )
    bad = negative
    if bad.any():
        raise InvalidInputError(
            f"{name}: rows {describe_ids(np.flatnonzero(bad))} contain negative values; expected probabilities >= 0"
        )
    bad = np.abs(sums - 1.0) > ROW_SUM_TOLERANCE
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InvalidInputError(
            f"{name}: rows {describe_ids(np.flatnonzero(bad))} do not sum to 1 ± {ROW_SUM_TOLERANCE:g} "
            f"(row {first} sums to {sums[first]:.6g}); pass probabilities (a softmax), not logits"
        )
    return arr


def check_labels(labels: ArrayLike, n_samples: int, n_classes: int, *, name: str = "labels") -> np.ndarray:
    """Return ``labels`` as an int64 ``(N,)`` array of class indices in ``[0, K)``."""
    arr = np.asarray(labels)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name}: expected a 1-D array of class indices, found shape {arr.shape}")
    if arr.shape[0] != n_samples:
        raise InvalidInputError(f"{name}: expected {n_samples} labels (one per row of probs), found {arr.shape[0]}")
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.number):
        raise InvalidInputError(
            f"{name}: expected integer class indices, found dtype {arr.dtype}; "
            "encode grasp names with Vocabulary.encode first"
        )
    if not np.issubdtype(arr.dtype, np.integer):
        bad = np.flatnonzero(~np.isfinite(arr) | (arr != np.round(np.nan_to_num(arr))))
        if bad.size:
            raise InvalidInputError(f"{name}: rows {describe_ids(bad)} are not whole numbers; expected class indices")
    arr = arr.astype(np.int64)
    out_of_range = (arr < 0) | (arr >= n_classes)
    if out_of_range.any():
        raise InvalidInputError(
            f"{name}: rows {describe_ids(np.flatnonzero(out_of_range))} hold class indices outside "
            f"[0, {n_classes}) (first: {int(arr[out_of_range][0])})"
        )
    return arr


def check_features(
    features: ArrayLike, n_samples: int, *, n_dims: int | None = None, name: str = "features"
) -> np.ndarray:
    """Return ``features`` as a float64 ``(N, D)`` array (one row per sample, finite)."""
    arr = np.asarray(features)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise InvalidInputError(f"{name}: expected a numeric (N, D) array, found dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if arr.ndim != 2:
        raise InvalidInputError(
            f"{name}: expected a 2-D (N, D) array (one feature vector per sample), found shape "
            f"{arr.shape}" + ("; reshape a single feature with features.reshape(-1, 1)" if arr.ndim == 1 else "")
        )
    if arr.shape[0] != n_samples:
        raise InvalidInputError(f"{name}: expected {n_samples} rows (one per row of probs), found {arr.shape[0]}")
    if arr.shape[1] == 0:
        raise InvalidInputError(f"{name}: expected at least one feature dimension, found 0")
    if n_dims is not None and arr.shape[1] != n_dims:
        raise InvalidInputError(
            f"{name}: the calibrator was fitted on {n_dims}-dimensional features, found "
            f"{arr.shape[1]}; use features from the same model"
        )
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InvalidInputError(
            f"{name}: rows {describe_ids(np.flatnonzero(bad))} contain NaN or Inf; expected finite values"
        )
    return arr


def check_metric_inputs(probs: ArrayLike, labels: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """``probs`` (N, K) floating (as given, else float64) and ``labels`` (N,) int64 in [0, K) for the metrics.

    Shape and label-range checks only: the metrics accept any scores, so the
    probability checks (:func:`check_probs`) are left to the boundary.
    """
    probs = np.asarray(probs)
    labels = np.asarray(labels)
    if probs.ndim != 2:
        raise InvalidInputError(f"probs must be a 2-D (N, K) array; got shape {probs.shape}")
    if labels.shape != (probs.shape[0],):
        raise InvalidInputError(f"labels must have shape ({probs.shape[0]},); got {labels.shape}")
    if probs.shape[0] == 0:
        raise InvalidInputError("probs is empty; metrics need at least one sample")
    if not np.issubdtype(probs.dtype, np.floating):
        probs = probs.astype(np.float64)
    if not np.issubdtype(labels.dtype, np.integer):
        if np.issubdtype(labels.dtype, np.floating) and np.all(labels == np.round(labels)):
            labels = labels.astype(np.int64)
        else:
            raise InvalidInputError(f"labels must be integer class indices; got dtype {labels.dtype}")
    if labels.min() < 0 or labels.max() >= probs.shape[1]:
        raise InvalidInputError(
            f"labels must lie in 0..{probs.shape[1] - 1} (K = {probs.shape[1]}); found "
            f"{int(labels.min())}..{int(labels.max())}"
        )
    return probs, labels


def probability_problems(
    probs: np.ndarray,
    sample_ids: ArrayLike,
    *,
    n_classes: int,
    source: str = "predictions",
    tolerance: float = ROW_SUM_TOLERANCE,
) -> list[str]:
    """Return one message per kind of problem in a probability matrix (empty if valid).

    Checks shape (N, K), NaN, Inf, negative values and row sums 1 ± tolerance.
    Each message names the first offending sample ids and how many there are.
    """
    sample_ids = np.asarray(sample_ids).astype(str)
    probs = np.asarray(probs)
    if probs.ndim != 2 or probs.shape[1] != n_classes:
        return [f"{source}: probabilities have shape {probs.shape}; expected (N, {n_classes})"]
    if probs.shape[0] != len(sample_ids):
        return [f"{source}: {probs.shape[0]} probability rows for {len(sample_ids)} sample ids"]
    if not np.issubdtype(probs.dtype, np.number):
        return [f"{source}: probabilities are of type {probs.dtype}; expected numbers"]
    values = probs.astype(np.float64, copy=False)
    problems = []
    nan_rows = np.isnan(values).any(axis=1)
    inf_rows = np.isinf(values).any(axis=1)
    finite = np.asarray(~(nan_rows | inf_rows))
    neg_rows = finite & (values < 0).any(axis=1)
    # all rows finite (the usual case): the same sums without a masked copy of the matrix
    sums = (values if finite.all() else np.where(finite[:, None], values, 0.0)).sum(axis=1)
    bad_sum = finite & ~neg_rows & (np.abs(sums - 1.0) > tolerance)
    checks = [
        (nan_rows, "contain NaN"),
        (inf_rows, "contain Inf"),
        (neg_rows, "contain negative probabilities"),
    ]
    for mask, what in checks:
        if mask.any():
            problems.append(
                f"{source}: rows of samples {describe_ids(sample_ids[mask])} {what}; "
                "expected finite probabilities in [0, 1]"
            )
    if bad_sum.any():
        worst = sums[bad_sum][np.argmax(np.abs(sums[bad_sum] - 1.0))]
        problems.append(
            f"{source}: rows of samples {describe_ids(sample_ids[bad_sum])} do not sum to 1 "
            f"(tolerance {tolerance:g}; worst sum {worst:.6g}); apply a softmax in the model — "
            "spbench does not renormalise"
        )
    return problems


def class_predictions(values: ArrayLike, n_classes: int, name: str, n: int) -> np.ndarray:
    """(N,) int64 class indices from (N, K) probabilities (argmax, lowest index on ties) or (N,) indices."""
    arr = np.asarray(values)
    if arr.ndim == 2:
        if arr.shape != (n, n_classes):
            raise InvalidPredictionsError(
                f"{name}: expected probabilities of shape ({n}, {n_classes}), found {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidPredictionsError(f"{name}: probabilities contain NaN or Inf")
        return np.asarray(np.argmax(arr, axis=1), dtype=np.int64)  # lowest index on ties (docs/protocol.md §3)
    if arr.shape != (n,):
        raise InvalidInputError(
            f"{name}: expected {n} predictions (one per sample, same order as the edge rows), found shape {arr.shape}"
        )
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr.astype(float))) or np.any(arr.astype(float) != np.round(arr.astype(float))):
            raise InvalidInputError(f"{name}: class indices must be integers")
    arr = arr.astype(np.int64)
    bad = np.flatnonzero((arr < 0) | (arr >= n_classes))
    if bad.size:
        raise InvalidInputError(
            f"{name}: class indices outside the vocabulary (0..{n_classes - 1}) at rows "
            f"{bad[:5].tolist()} ({bad.size} in total), values {arr[bad[:5]].tolist()}"
        )
    return arr
