"""The ranking rules of a leaderboard table (docs/protocol.md §8): paired ranks from bootstrap replicates, the
disjoint-interval fallback, each entry's paired difference to the leader.  Pure: no I/O.
:mod:`spbench.leaderboard.tables` applies them to its tables.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from spbench.leaderboard.values import Value

#: The metric the ranking uses.
RANK_METRIC = "semantic_projection_accuracy"

#: One sentence describing the ranking rule (shown on the site and in leaderboard.json).
RANKING_RULE = (
    "Rank = 1 + the number of entries that are better with confidence: A is above B only when the paired "
    "bootstrap 95 % interval of A − B in semantic-projection accuracy (the same resampled object types for "
    "both, per split seed, then averaged over the seeds) lies above 0; entries not separated so share a rank. "
    "A table whose entries lack published predictions falls back to disjoint unpaired intervals (labelled)."
)
#: How a table was ranked (shown with the table).
RANK_PAIRED = "paired bootstrap"
RANK_INTERVALS = "disjoint intervals (no published predictions)"
#: A table of entries on a custom split: its truth is not published, so no paired bootstrap is possible.
RANK_CUSTOM = (
    "disjoint intervals (custom split: its truth is not published, so the entries cannot be paired; "
    "`spbench submit --custom-split --publish-truth` publishes it)"
)
#: A table its caller chose not to rank by the paired bootstrap (``build_tables(..., paired=None)``).
RANK_UNPAIRED = "disjoint intervals (paired ranking not requested)"


def rank_with_ties(lows: Sequence[float], highs: Sequence[float], *, higher_is_better: bool = True) -> list[int | None]:
    """Rank = 1 + the number of entries whose interval lies entirely on the better side.

    For higher-is-better metrics entry j beats entry i iff ``low_j > high_i``
    (disjoint intervals); overlapping intervals, touching ones included, tie.
    An entry without a finite interval gets ``None`` and beats no one.
    """
    lo = np.asarray(lows, dtype=np.float64)
    hi = np.asarray(highs, dtype=np.float64)
    if lo.shape != hi.shape or lo.ndim != 1:
        raise ValueError(f"lows and highs must be two 1-D arrays of one length; got {lo.shape} and {hi.shape}")
    ok = np.isfinite(lo) & np.isfinite(hi)
    if higher_is_better:
        beats = lo[:, None] > hi[None, :]  # beats[j, i]: j entirely above i
    else:
        beats = hi[:, None] < lo[None, :]
    beats &= ok[:, None] & ok[None, :]
    counts = beats.sum(axis=0)
    return [int(1 + c) if good else None for c, good in zip(counts, ok)]


def paired_ranks(replicates: ArrayLike, *, confidence: float = 0.95) -> tuple[list[int], np.ndarray]:
    """Ranks from paired replicates ``(R, E)``: entry a beats b iff the interval of a − b lies above 0.

    Returns the ranks (1 + number of entries that beat it) and the boolean
    ``beats[a, b]`` matrix.  The interval is the percentile interval of the
    replicate differences (the method of :func:`spbench.scoring.stats.percentile_interval`).
    """
    reps = np.asarray(replicates, dtype=np.float64)
    if reps.ndim != 2:
        raise ValueError(f"replicates must be (resamples, entries); got shape {reps.shape}")
    n = reps.shape[1]
    alpha = (1.0 - confidence) / 2.0
    beats = np.zeros((n, n), dtype=bool)
    # np.quantile equals np.nanquantile (both 'linear') when nothing is NaN, and is ~20x faster
    quantile = np.quantile if np.isfinite(reps).all() else np.nanquantile
    for a in range(n):  # one row at a time: (R, E) memory whatever the number of entries
        diff = reps[:, [a]] - reps
        low = quantile(diff, alpha, axis=0)
        beats[a] = low > 0
    beats[np.arange(n), np.arange(n)] = False
    return [int(1 + c) for c in beats.sum(axis=0)], beats


def leader_differences(replicates: ArrayLike, estimates: ArrayLike, *, confidence: float = 0.95) -> list[Value]:
    """Per entry, the paired interval of (entry − leader); the leader has the highest estimate."""
    reps = np.asarray(replicates, dtype=np.float64)
    est = np.asarray(estimates, dtype=np.float64)
    leader = int(np.nanargmax(est))
    alpha = (1.0 - confidence) / 2.0
    diff = reps - reps[:, [leader]]
    lows, highs = np.nanquantile(diff, alpha, axis=0), np.nanquantile(diff, 1 - alpha, axis=0)
    return [
        Value(estimate=float(est[e] - est[leader]), low=float(lows[e]), high=float(highs[e])) for e in range(len(est))
    ]
