"""How the Dirichlet (λ, μ) search picks its rows and its winner: stratified
folds, the stratified subsample of a large fitting set, and the tie rule
:func:`first_near_minimum` (:data:`CV_TIE_RTOL`)."""

from __future__ import annotations

import numpy as np

from spbench.scoring.calibration.numerics import FloatArray, IntArray

#: Held-out NLLs of the (λ, μ) search closer than this (relative) to the lowest are ties, broken
#: towards the stronger regularisation; far below any difference that matters (nats per sample),
#: far above the search fits' tolerance-level noise from machine to machine.
CV_TIE_RTOL = 1e-6


def first_near_minimum(values: FloatArray, rtol: float = CV_TIE_RTOL) -> int:
    """Index of the first value within ``rtol`` (relative, at least absolute) of the minimum."""
    lowest = float(np.min(values))
    return int(np.flatnonzero(values <= lowest + rtol * max(abs(lowest), 1.0))[0])


def _stratified_subsample(labels: IntArray, size: int, rng: np.random.Generator) -> IntArray:
    """Sorted row indices of a random subsample of about ``size`` rows with every
    class represented in proportion (``ceil``, so each present class keeps at
    least one row)."""
    n = labels.shape[0]
    order = np.lexsort((rng.permutation(n), labels))  # random order within each class
    counts = np.bincount(labels)
    take = np.ceil(counts * (size / n)).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    picked = np.concatenate([order[s : s + t] for s, t in zip(starts, take) if t > 0])
    return np.sort(picked)


def _stratified_folds(labels: IntArray, n_folds: int, rng: np.random.Generator) -> IntArray:
    """Fold index per sample: each class dealt round-robin over the folds, in a
    random order (a class with fewer members than folds misses some folds)."""
    order = np.lexsort((rng.permutation(labels.shape[0]), labels))
    folds = np.empty(labels.shape[0], dtype=np.int64)
    folds[order] = np.arange(labels.shape[0]) % n_folds
    return folds
