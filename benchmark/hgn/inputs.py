"""The HGN routing inputs, checked at the boundary (docs/protocol.md §3, §5).

Edge probabilities, cloud predictions, labels, the θ grid, and the alignment of two
prediction tables by sample id.

The label / class-prediction check itself is :func:`spbench.validation.class_predictions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError, InvalidPredictionsError, SplitMismatchError, describe_ids
from spbench.validation import class_predictions as _as_predictions

__all__ = ["DEFAULT_THRESHOLDS", "RoutingInputs", "align_by_sample_id", "check_routing_inputs", "check_thresholds"]

DEFAULT_THRESHOLDS = np.round(np.linspace(0.0, 1.0, 101), 2)


# ---------------------------------------------------------------------------------------------
# Validation at the boundary
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RoutingInputs:
    """Validated routing inputs: edge prediction and confidence, cloud
    prediction and labels, each (N,)."""

    edge_pred: NDArray[np.int64]
    confidence: NDArray[np.float64]
    cloud_pred: NDArray[np.int64]
    labels: NDArray[np.int64]
    n_classes: int
    #: float type of the edge probabilities; thresholds are compared in it
    dtype: np.dtype = np.dtype(np.float64)

    def comparable(self, thresholds: ArrayLike) -> NDArray[np.float64]:
        """θ rounded to the probabilities' float type (as float64), so that a
        confidence stored as float32 0.8 equals θ = 0.8 and is offloaded."""
        return np.asarray(thresholds, dtype=np.float64).astype(self.dtype).astype(np.float64)

    @property
    def n(self) -> int:
        return int(self.labels.size)


def check_routing_inputs(edge_probs: ArrayLike, cloud_pred: ArrayLike, labels: ArrayLike) -> RoutingInputs:
    """Check shapes and ranges; ``cloud_pred`` may be (N,) class indices or (N, K) probabilities."""
    probs = np.asarray(edge_probs)
    if not np.issubdtype(probs.dtype, np.floating):
        probs = probs.astype(np.float64)
    if probs.ndim != 2 or probs.shape[1] < 1:
        raise InvalidPredictionsError(f"edge_probs: expected an (N, K) array, found shape {probs.shape}")
    n, k = probs.shape
    # Two reductions catch NaN (propagates through min/max), Inf and out-of-range values;
    # the per-row search for the message runs only on failure.
    lo, hi = (float(probs.min()), float(probs.max())) if probs.size else (0.0, 0.0)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        rows = np.flatnonzero(~np.all(np.isfinite(probs), axis=1))
        raise InvalidPredictionsError(f"edge_probs: NaN or Inf at rows {rows[:5].tolist()} ({rows.size} in total)")
    if lo < 0 or hi > 1 + 1e-6:
        rows = np.flatnonzero(np.any((probs < 0) | (probs > 1 + 1e-6), axis=1))
        raise InvalidPredictionsError(
            f"edge_probs: probabilities outside [0, 1] at rows {rows[:5].tolist()} ({rows.size} in total)"
        )
    y = np.asarray(labels)
    if y.shape != (n,):
        raise InvalidInputError(f"labels: expected {n} labels (one per edge row), found shape {y.shape}")
    y = _as_predictions(y, k, "labels", n)
    c = _as_predictions(cloud_pred, k, "cloud predictions", n)
    edge_pred = np.argmax(probs, axis=1)  # lowest index on ties (docs/protocol.md §3)
    confidence = probs[np.arange(n), edge_pred].astype(np.float64)
    return RoutingInputs(
        edge_pred=edge_pred.astype(np.int64),
        confidence=np.minimum(confidence, 1.0),
        cloud_pred=c,
        labels=y,
        n_classes=k,
        dtype=probs.dtype,
    )


def check_thresholds(thresholds: ArrayLike | None) -> NDArray[np.float64]:
    """Thresholds as float64 (G,), each in [0, 1]; the default grid 0.00…1.00 when None."""
    if thresholds is None:
        return DEFAULT_THRESHOLDS.copy()
    t = np.atleast_1d(np.asarray(thresholds, dtype=np.float64))
    if t.ndim != 1 or t.size == 0:
        raise InvalidInputError(f"thresholds: expected a non-empty 1-D list of numbers, found shape {t.shape}")
    bad = t[~np.isfinite(t) | (t < 0) | (t > 1)]
    if bad.size:
        raise InvalidInputError(
            f"thresholds: every θ must lie in [0, 1] (keep on edge iff conf > θ); found {bad[:5].tolist()}"
        )
    return t


def align_by_sample_id(
    reference_ids: ArrayLike, other_ids: ArrayLike, values: ArrayLike, *, name: str = "cloud predictions"
) -> NDArray[Any]:
    """Reorder ``values`` (rows keyed by ``other_ids``) into the order of
    ``reference_ids``; every reference id must be present exactly once and no
    other id may appear."""
    ref = np.asarray(reference_ids).astype(str)
    oth = np.asarray(other_ids).astype(str)
    vals = np.asarray(values)
    if vals.shape[0] != oth.size:
        raise InvalidInputError(f"{name}: {oth.size} sample ids but {vals.shape[0]} rows")
    uniq, counts = np.unique(oth, return_counts=True)
    dup = uniq[counts > 1]
    if dup.size:
        raise InvalidPredictionsError(f"{name}: duplicate sample ids {describe_ids(dup.tolist())}")
    missing = np.setdiff1d(ref, oth)
    extra = np.setdiff1d(oth, ref)
    problems: list[str] = []
    if missing.size:
        problems.append(f"{name}: no rows for sample ids {describe_ids(missing.tolist())} of the edge predictions")
    if extra.size:
        problems.append(
            f"{name}: rows for sample ids {describe_ids(extra.tolist())} that are not in the edge predictions; "
            "score both models on the same split"
        )
    if problems:
        raise SplitMismatchError(problems)
    pos = {s: i for i, s in enumerate(oth)}
    order = np.fromiter((pos[s] for s in ref), dtype=np.int64, count=ref.size)
    return vals[order]
