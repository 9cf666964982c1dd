"""Classification and calibration metrics (docs/protocol.md §1, §4; paper §5.2, Eq. 1–4).

Pure functions over numpy arrays.  ``probs`` is (N, K) with rows summing to 1,
``labels`` is (N,) int in ``0..K-1``.  Predictions are the argmax of ``probs``
(lowest index on ties) and the confidence S(x) is the row maximum (Eq. 1).
Accumulation is float64.  A ratio with an empty denominator is NaN.

Calibration bins follow docs/protocol.md §4: bin b (1-based) is the half-open interval
((b−1)/B, b/B]; confidence 0 falls in bin 1.  Edges are the exact fractions
b/B compared in the confidence's own floating-point type, never a
``linspace`` grid, so a confidence of exactly 0.3 lies in (0.2, 0.3].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from spbench.errors import InvalidInputError
from spbench.system.parallel import map_blocks
from spbench.validation import check_metric_inputs as _check

if TYPE_CHECKING:  # annotation only: pandas is imported by to_frame when used
    import pandas as pd

#: Rows per task of the blocked per-row loops: large enough to amortise a task,
#: small enough that a block's temporaries stay in cache.
ROW_BLOCK = 16384

#: Probabilities are clipped to this before taking logs in the NLL.
NLL_EPSILON = 1e-12


def chance_level(n_classes: int) -> float:
    """Accuracy of a uniform random guess: 1/K."""
    if n_classes < 1:
        raise InvalidInputError(f"n_classes must be >= 1; got {n_classes}")
    return 1.0 / n_classes


def predict(probs: ArrayLike) -> np.ndarray:
    """Argmax per row, lowest index on ties."""
    return np.asarray(np.argmax(np.asarray(probs), axis=1))


def confidence(probs: ArrayLike) -> np.ndarray:
    """S(x) = max_c p(c | x) per row (Eq. 1), in the input's float type."""
    return np.asarray(np.max(np.asarray(probs), axis=1))


def predict_with_confidence(probs: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(argmax, max) per row in one pass over the matrix plus a gather of N values.

    ``np.max`` along a short last axis is slower than gathering the argmax
    entries, so the confidence is read at the predicted index.
    """
    probs = np.asarray(probs)
    pred = np.argmax(probs, axis=1)
    if probs.flags.c_contiguous:
        flat = np.arange(probs.shape[0], dtype=np.intp) * probs.shape[1] + pred
        conf = np.take(probs.reshape(-1), flat)
    else:
        conf = np.take_along_axis(probs, pred[:, None], axis=1)[:, 0]
    return pred, conf


def confidence_and_correct(probs: ArrayLike, labels: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(S(x), argmax == label) per row, without an argmax where the row maximum is unique.

    ``np.argmax`` along a short last axis pays a per-row call; here a float32
    block is transposed once so that the maximum over K columns is K−1 contiguous
    ``np.maximum`` passes.  Where every row's maximum is unique, the argmax is
    the label exactly when the label's probability equals the maximum; a
    block with any tie at the maximum (or a NaN) takes ``np.argmax`` instead,
    so the result is always that of :func:`predict_with_confidence`.
    """
    probs = np.asarray(probs)
    labels = np.asarray(labels)
    n, k = probs.shape
    if probs.dtype.itemsize > 4:
        # float64: the transposed copy costs as much as the argmax it saves (measured)
        pred, conf = predict_with_confidence(probs)
        return conf, pred == labels
    columns = np.ascontiguousarray(probs.T)  # (K, n)
    conf = columns[0].copy()
    for j in range(1, k):
        np.maximum(conf, columns[j], out=conf)
    if np.count_nonzero(columns == conf) != n:  # a tie at some row's maximum, or a NaN
        pred, conf = predict_with_confidence(probs)
        return conf, pred == labels
    at_label = np.take(columns.reshape(-1), labels * n + np.arange(n, dtype=labels.dtype))
    return conf, at_label == conf


def accuracy(probs: ArrayLike, labels: ArrayLike) -> float:
    """Share of rows whose argmax equals the label."""
    probs, labels = _check(probs, labels)
    return float(np.mean(predict(probs) == labels))


def confusion_matrix(labels: ArrayLike, predicted: ArrayLike, n_classes: int) -> np.ndarray:
    """(K, K) int64 counts; rows are true classes, columns predicted classes."""
    labels = np.asarray(labels, dtype=np.int64)
    predicted = np.asarray(predicted, dtype=np.int64)
    if labels.shape != predicted.shape:
        raise InvalidInputError(f"labels {labels.shape} and predictions {predicted.shape} differ in shape")
    flat = labels * n_classes + predicted
    return np.bincount(flat, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def per_class_recall(labels: ArrayLike, predicted: ArrayLike, n_classes: int) -> np.ndarray:
    """(K,) recall per true class; NaN for a class absent from ``labels``."""
    cm = confusion_matrix(labels, predicted, n_classes).astype(np.float64)
    support = cm.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(support > 0, np.diag(cm) / support, np.nan)


def bin_index(conf: ArrayLike, n_bins: int) -> np.ndarray:
    """0-based bin of each confidence for bins ((b−1)/B, b/B]; 0 goes to the first bin.

    The bin is the number of interior edges b/B (exactly rounded in float64,
    then cast to the confidence's own dtype) that lie strictly below the
    confidence: one ``searchsorted`` against the exact edges, so 0.3 lies in
    (0.2, 0.3] although 0.3·10 rounds to 3.0000000000000004.  Values above 1
    go to the last bin; NaN to the first.
    """
    if not (isinstance(n_bins, (int, np.integer)) and n_bins >= 1):
        raise InvalidInputError(f"n_bins must be a positive integer; got {n_bins!r}")
    conf = np.asarray(conf)
    if not np.issubdtype(conf.dtype, np.floating):
        conf = conf.astype(np.float64)
    # edges[b] = b / B, exactly rounded in float64, then cast to the input dtype
    interior = (np.arange(1, n_bins, dtype=np.float64) / n_bins).astype(conf.dtype)
    bins = np.searchsorted(interior, conf, side="left")
    if n_bins > 1:
        nan = np.isnan(conf)
        if nan.any():
            bins[nan] = 0
    return bins


@dataclass(frozen=True)
class Reliability:
    """Per-bin reliability statistics; arrays of length B.

    ``mean_confidence`` and ``accuracy`` are NaN for empty bins.
    """

    lower: np.ndarray
    upper: np.ndarray
    count: np.ndarray
    mean_confidence: np.ndarray
    accuracy: np.ndarray

    @property
    def n_bins(self) -> int:
        return len(self.count)

    @property
    def gap(self) -> np.ndarray:
        """|acc(B_b) − conf(B_b)| per bin (NaN when empty)."""
        return np.asarray(np.abs(self.accuracy - self.mean_confidence))

    def to_frame(self) -> pd.DataFrame:
        """A pandas DataFrame with one row per bin (1-based ``bin``)."""
        import pandas as pd  # lazy: pandas takes about a second to import; scoring arrays does not need it

        return pd.DataFrame(
            {
                "bin": np.arange(1, self.n_bins + 1),
                "lower": self.lower,
                "upper": self.upper,
                "count": self.count,
                "mean_confidence": self.mean_confidence,
                "accuracy": self.accuracy,
                "gap": self.gap,
            }
        )


def _binned(probs: np.ndarray, labels: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: confidence (input dtype), correct (bool) and 0-based bin,
    computed over blocks of rows on a few threads (each row's values are the
    same as from one pass over the whole matrix)."""
    n = probs.shape[0]
    conf = np.empty(n, dtype=probs.dtype)
    correct = np.empty(n, dtype=bool)
    bins = np.empty(n, dtype=np.intp)

    def work(start: int, stop: int) -> None:
        c, ok = confidence_and_correct(probs[start:stop], labels[start:stop])
        conf[start:stop] = c
        correct[start:stop] = ok
        bins[start:stop] = bin_index(c, n_bins)

    map_blocks(work, n, ROW_BLOCK)
    return conf, correct, bins


def reliability(probs: ArrayLike, labels: ArrayLike, n_bins: int = 10) -> Reliability:
    """Bin rows by confidence and return per-bin count, mean confidence and accuracy."""
    probs, labels = _check(probs, labels)
    conf, correct, bins = _binned(probs, labels, n_bins)
    count = np.bincount(bins, minlength=n_bins)
    conf_sum = np.bincount(bins, weights=conf.astype(np.float64), minlength=n_bins)
    correct_sum = np.bincount(bins, weights=correct, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_conf = np.where(count > 0, conf_sum / count, np.nan)
        acc = np.where(count > 0, correct_sum / count, np.nan)
    edges = np.arange(n_bins + 1, dtype=np.float64) / n_bins
    return Reliability(edges[:-1], edges[1:], count, mean_conf, acc)


def expected_calibration_error(probs: ArrayLike, labels: ArrayLike, n_bins: int = 10) -> float:
    """ECE = Σ_b |B_b|/n · |acc(B_b) − conf(B_b)| (Eq. 2–4), bins ((b−1)/B, b/B].

    The per-row work (confidence, correct, bin, correct − confidence; see
    :func:`confidence_and_correct`) runs over blocks of rows on a few threads;
    the per-bin sums are one ``bincount`` over all rows in row order, so the
    value does not depend on the blocking.
    """
    probs, labels = _check(probs, labels)
    n = probs.shape[0]
    bins = np.empty(n, dtype=np.intp)
    diff = np.empty(n, dtype=np.float64)

    def work(start: int, stop: int) -> None:
        conf, correct = confidence_and_correct(probs[start:stop], labels[start:stop])
        bins[start:stop] = bin_index(conf, n_bins)
        # correct − conf in float64 in one pass (both operands cast exactly)
        np.subtract(correct, conf, dtype=np.float64, out=diff[start:stop])

    map_blocks(work, n, ROW_BLOCK)
    # Σ_b |Σ_{i∈b} (correct_i − conf_i)| / n  ==  Σ_b |B_b|/n · |acc − conf|
    sums = np.bincount(bins, weights=diff, minlength=n_bins)
    return float(np.abs(sums).sum() / n)


def maximum_calibration_error(probs: ArrayLike, labels: ArrayLike, n_bins: int = 10) -> float:
    """MCE = max over non-empty bins of |acc(B_b) − conf(B_b)|."""
    table = reliability(probs, labels, n_bins)
    return float(np.nanmax(table.gap))


def brier_score(probs: ArrayLike, labels: ArrayLike) -> float:
    """Multi-class Brier score: mean over rows of Σ_k (p_k − 1[y = k])², in [0, 2]."""
    probs, labels = _check(probs, labels)
    p = probs.astype(np.float64, copy=False)
    sq = np.einsum("ij,ij->i", p, p)
    p_true = p[np.arange(len(labels)), labels]
    return float(np.mean(sq - 2.0 * p_true + 1.0))


def negative_log_likelihood(probs: ArrayLike, labels: ArrayLike) -> float:
    """Mean −log p(y | x) in nats, probabilities clipped below at ``NLL_EPSILON``."""
    probs, labels = _check(probs, labels)
    p_true = probs[np.arange(len(labels)), labels].astype(np.float64)
    return float(-np.mean(np.log(np.clip(p_true, NLL_EPSILON, None))))


def calibration_summary(probs: ArrayLike, labels: ArrayLike, n_bins: int = 10) -> dict[str, float]:
    """ECE, MCE, Brier and NLL of one set of probabilities, as a dict."""
    return {
        "expected_calibration_error": expected_calibration_error(probs, labels, n_bins),
        "maximum_calibration_error": maximum_calibration_error(probs, labels, n_bins),
        "brier_score": brier_score(probs, labels),
        "negative_log_likelihood": negative_log_likelihood(probs, labels),
    }
