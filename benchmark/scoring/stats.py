"""Bootstrap confidence intervals (docs/protocol.md §8).

Why one module of ~535 lines: it holds one concept, resampling with a shared
:class:`BootstrapPlan`.  The plan (``make_plan``, ``cluster_codes``, the draw
counts ``W``) and every statistic computed over it (``bootstrap_ratio``,
``bootstrap_mean``, ``bootstrap_ece``, ``bootstrap_interval``,
``paired_bootstrap_difference``) work on the same private layout of per-cluster
sums and block sizes; split apart, those internals would become an interface
between modules that nobody else needs.  Split it when a second family of
resampling (e.g. a permutation test) arrives.

Images of one object type are not independent (same object, near-duplicate
views), so the default resampling unit is the **object type**: a cluster
bootstrap draws object types with replacement and keeps all of their samples.
Sample-level resampling is available and every result says which was used
(``Interval.method``).

Resample once, reuse everywhere: a :class:`BootstrapPlan` holds the drawn
clusters of every resample (``draws``, shape ``(n_resamples, n_clusters)``)
and is shared by every metric of a report, so intervals of different metrics
come from the same resamples and paired differences are exact.

Vectorised paths:

* means and ratios of sums (accuracy, SP accuracy, HGN accuracy, UUI = mean
  penalty) are ``W @ cluster_sums`` where ``W`` holds how often each cluster
  was drawn in each resample (no Python loop over resamples);
* expected calibration error uses per-cluster, per-bin sums the same way;
* any other statistic falls back to a loop over resamples with explicit
  indices (:meth:`BootstrapPlan.indices`).

Intervals are percentile intervals; resamples whose statistic is undefined
(NaN, e.g. an empty denominator) are left out of the percentiles, and the
number kept is recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from spbench.errors import InvalidInputError
from spbench.scoring.metrics import bin_index

__all__ = [
    "DEFAULT_N_RESAMPLES",
    "Interval",
    "BootstrapPlan",
    "make_plan",
    "cluster_codes",
    "bootstrap_indices",
    "bootstrap_interval",
    "bootstrap_mean",
    "bootstrap_ratio",
    "bootstrap_ece",
    "paired_bootstrap_difference",
    "percentile_interval",
    "aggregate_seeds",
]

#: Bootstrap resamples unless a caller asks for others (docs/protocol.md §8): the one place the number
#: is written; scores.json records the number each run used.
DEFAULT_N_RESAMPLES = 1000

# Block size for the resample × cluster weight matrix: keeps memory to a few
# tens of MB even for sample-level resampling of 10^5 samples.
_MAX_BLOCK_CELLS = 4_000_000


@dataclass(frozen=True)
class Interval:
    """A point estimate with a percentile bootstrap interval.

    ``method`` is ``"cluster"`` (object types resampled) or ``"sample"``;
    ``n_valid`` counts the resamples whose statistic was defined.
    """

    estimate: float
    low: float
    high: float
    confidence: float
    method: str
    n_resamples: int
    n_valid: int | None = None

    @property
    def width(self) -> float:
        """``high - low`` (NaN when undefined)."""
        return float(self.high - self.low)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN stays NaN here; spbench.io turns it into null)."""
        return {
            "estimate": float(self.estimate),
            "low": float(self.low),
            "high": float(self.high),
            "confidence": float(self.confidence),
            "method": self.method,
            "n_resamples": int(self.n_resamples),
            "n_valid": None if self.n_valid is None else int(self.n_valid),
        }

    def format(self, digits: int = 3, scale: float = 1.0) -> str:
        """``"0.423 [0.401, 0.447]"``; ``"n/a"`` where undefined."""

        def f(x: float) -> str:
            return "n/a" if not np.isfinite(x) else f"{x * scale:.{digits}f}"

        return f"{f(self.estimate)} [{f(self.low)}, {f(self.high)}]"


@dataclass(frozen=True)
class BootstrapPlan:
    """The resamples of one bootstrap, drawn once and reused for every metric.

    ``cluster_of[i]`` is the cluster code (0..n_clusters-1) of sample ``i``;
    for sample-level resampling every sample is its own cluster.  ``draws[r]``
    lists the clusters drawn (with replacement) in resample ``r``.
    """

    method: str
    n_samples: int
    cluster_of: np.ndarray
    draws: np.ndarray
    seed: int

    @property
    def n_resamples(self) -> int:
        return int(self.draws.shape[0])

    @property
    def n_clusters(self) -> int:
        return int(self.draws.shape[1])

    def cluster_sums(self, values: np.ndarray) -> np.ndarray:
        """Per-cluster sums of ``values`` ((N,) or (N, M)), float64 ``(C,)`` or ``(C, M)``."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape[0] != self.n_samples:
            raise InvalidInputError(
                f"bootstrap: values have {values.shape[0]} rows, the plan was drawn for {self.n_samples}"
            )
        if values.ndim == 1:
            return np.bincount(self.cluster_of, weights=values, minlength=self.n_clusters)
        # One bincount per column: each cell adds its rows in row order, as
        # np.add.at does (same sums bit for bit), at a fraction of the cost.
        out = np.empty((self.n_clusters, values.shape[1]), dtype=np.float64)
        for j in range(values.shape[1]):
            out[:, j] = np.bincount(self.cluster_of, weights=values[:, j], minlength=self.n_clusters)
        return out

    def weight_blocks(self) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(start, W)`` with ``W[r, c]`` = times cluster ``c`` was drawn in
        resample ``start + r`` (float64), in memory-bounded blocks."""
        n_c = self.n_clusters
        step = max(1, _MAX_BLOCK_CELLS // max(n_c, 1))
        for start in range(0, self.n_resamples, step):
            block = self.draws[start : start + step]
            rows = block.shape[0]
            flat = (np.arange(rows, dtype=np.int64)[:, None] * n_c + block).ravel()
            w = np.bincount(flat, minlength=rows * n_c).reshape(rows, n_c).astype(np.float64)
            yield start, w

    def resample_sums(self, values: np.ndarray) -> np.ndarray:
        """Sum of ``values`` in every resample: ``(R,)`` for (N,) values, ``(R, M)`` for (N, M)."""
        return self.resample_cluster_sums(self.cluster_sums(values))

    def resample_cluster_sums(self, sums: np.ndarray) -> np.ndarray:
        """Resample totals from per-cluster sums ``(C,)`` or ``(C, M)`` (from :meth:`cluster_sums`)."""
        out = np.empty((self.n_resamples,) + sums.shape[1:], dtype=np.float64)
        if self.method == "sample":
            # Every sample is its own cluster: gathering by the drawn indices is cheaper
            # than building an R × N multiplicity matrix.
            cols = sums.reshape(self.n_samples, -1)
            step = max(1, _MAX_BLOCK_CELLS // max(self.n_samples, 1))
            flat = out.reshape(self.n_resamples, -1)
            for start in range(0, self.n_resamples, step):
                block = self.draws[start : start + step]
                for j in range(cols.shape[1]):
                    flat[start : start + block.shape[0], j] = cols[:, j][block].sum(axis=1)
            return out
        for start, w in self.weight_blocks():
            out[start : start + w.shape[0]] = w @ sums
        return out

    def indices(self) -> list[np.ndarray] | np.ndarray:
        """Explicit sample indices per resample.

        Sample-level: an ``(R, N)`` array.  Cluster-level: a list of R arrays
        (their lengths vary with the sizes of the drawn clusters), each holding
        every sample of every drawn cluster, in draw order.
        """
        if self.method == "sample":
            return self.draws.copy()
        order = np.argsort(self.cluster_of, kind="stable")
        sizes = np.bincount(self.cluster_of, minlength=self.n_clusters)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        out = []
        for row in self.draws:
            s = sizes[row]
            total = int(s.sum())
            # position inside the concatenation → position inside `order`
            offsets = np.repeat(starts[row] - (np.cumsum(s) - s), s)
            out.append(order[np.arange(total) + offsets])
        return out


def _check_n_resamples(n_resamples: int) -> None:
    if int(n_resamples) < 1:
        raise InvalidInputError(f"bootstrap: n_resamples must be at least 1, got {n_resamples}")


def cluster_codes(labels: ArrayLike) -> np.ndarray:
    """int64 code per sample: the rank of its label among the sorted distinct
    labels (``np.unique(labels, return_inverse=True)[1]``).  String labels are
    hashed (``pandas.factorize``) rather than sorted, N log N string
    comparisons being the slow part at 10^6 samples; the codes are the same."""
    labels = np.asarray(labels)
    if labels.dtype.kind in "UO" and labels.size:
        import pandas as pd  # lazy: pandas takes about a second to import; only string labels need it

        codes, uniques = pd.factorize(labels)
        if (codes >= 0).all() and all(type(u) is str for u in uniques):
            rank = np.empty(len(uniques), dtype=np.int64)
            rank[np.argsort(np.asarray(uniques, dtype=str), kind="stable")] = np.arange(len(uniques))
            return np.asarray(rank[codes])
    _, inverse = np.unique(labels, return_inverse=True)
    return inverse.astype(np.int64).ravel()


def make_plan(
    n_samples: int,
    *,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
) -> BootstrapPlan:
    """Draw the resamples once.

    ``clusters``: one cluster label per sample (object types) for the cluster
    bootstrap, or ``None`` for sample-level resampling.
    """
    _check_n_resamples(n_resamples)
    n_samples = int(n_samples)
    if n_samples < 1:
        raise InvalidInputError("bootstrap: needs at least one sample")
    rng = np.random.default_rng(seed)
    if clusters is None:
        cluster_of = np.arange(n_samples, dtype=np.int64)
        method = "sample"
    else:
        labels = np.asarray(clusters)
        if labels.shape != (n_samples,):
            raise InvalidInputError(
                f"bootstrap: clusters has shape {labels.shape}; expected one object type per sample ({n_samples},)"
            )
        cluster_of = cluster_codes(labels)
        method = "cluster"
    n_c = int(cluster_of.max()) + 1
    dtype = np.int32 if n_c < 2**31 else np.int64
    draws = rng.integers(0, n_c, size=(int(n_resamples), n_c), dtype=dtype)
    return BootstrapPlan(method=method, n_samples=n_samples, cluster_of=cluster_of, draws=draws, seed=seed)


def bootstrap_indices(
    n_samples: int,
    *,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
) -> list[np.ndarray] | np.ndarray:
    """Sample indices of every resample: ``(R, N)`` array (sample-level) or a
    list of R index arrays (cluster bootstrap; all samples of a drawn cluster)."""
    return make_plan(n_samples, clusters=clusters, n_resamples=n_resamples, seed=seed).indices()


def percentile_interval(estimate: float, replicates: np.ndarray, *, confidence: float, method: str) -> Interval:
    """Percentile interval of bootstrap ``replicates`` (NaN replicates ignored)."""
    if not 0.0 < confidence < 1.0:
        raise InvalidInputError(f"bootstrap: confidence must lie in (0, 1), got {confidence}")
    reps = np.asarray(replicates, dtype=np.float64)
    valid = reps[np.isfinite(reps)]
    alpha = (1.0 - confidence) / 2.0
    if valid.size == 0:
        low = high = float("nan")
    else:
        low, high = np.quantile(valid, [alpha, 1.0 - alpha])
    return Interval(
        estimate=float(estimate),
        low=float(low),
        high=float(high),
        confidence=float(confidence),
        method=method,
        n_resamples=int(reps.size),
        n_valid=int(valid.size),
    )


def _resolve_plan(
    n: int, clusters: ArrayLike | None, n_resamples: int, seed: int, plan: BootstrapPlan | None
) -> BootstrapPlan:
    if plan is not None:
        if plan.n_samples != n:
            raise InvalidInputError(f"bootstrap: the plan was drawn for {plan.n_samples} samples, the data has {n}")
        return plan
    return make_plan(n, clusters=clusters, n_resamples=n_resamples, seed=seed)


def _safe_div(num: ArrayLike, den: ArrayLike) -> np.ndarray:
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def bootstrap_ratio(
    numerator: ArrayLike,
    denominator: ArrayLike,
    *,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
    plan: BootstrapPlan | None = None,
) -> Interval:
    """Interval of ``sum(numerator) / sum(denominator)`` (vectorised).

    With ``denominator`` a 0/1 mask this is the mean of ``numerator`` over a
    subset (e.g. accuracy on the kept samples); NaN where a resample's
    denominator is 0.
    """
    num = np.asarray(numerator, dtype=np.float64)
    den = np.asarray(denominator, dtype=np.float64)
    if num.shape != den.shape or num.ndim != 1:
        raise InvalidInputError(
            f"bootstrap: numerator {num.shape} and denominator {den.shape} must be equal-length 1-D arrays"
        )
    plan = _resolve_plan(num.size, clusters, n_resamples, seed, plan)
    both = np.stack([num, den], axis=1)
    sums = plan.resample_sums(both)
    reps = _safe_div(sums[:, 0], sums[:, 1])
    est = float(_safe_div(num.sum(), den.sum()))
    return percentile_interval(est, reps, confidence=confidence, method=plan.method)


def bootstrap_mean(
    values: ArrayLike,
    *,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
    plan: BootstrapPlan | None = None,
) -> Interval:
    """Interval of the mean of ``values`` (accuracy from 0/1 correctness, UUI
    from per-sample penalties).  NaN values are left out of every mean."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    return bootstrap_ratio(
        np.where(ok, v, 0.0),
        ok.astype(np.float64),
        clusters=clusters,
        n_resamples=n_resamples,
        seed=seed,
        confidence=confidence,
        plan=plan,
    )


def _ece_bins(confidence: np.ndarray, n_bins: int) -> np.ndarray:
    # Bin b (1-based) is ((b-1)/K_b, b/K_b]; confidence 0 falls in bin 1 (docs/protocol.md §4).
    # spbench.scoring.metrics.bin_index corrects ceil() at exact edges (0.3 · 10 > 3 in floats).
    return bin_index(confidence, n_bins)


def bootstrap_ece(
    scores: ArrayLike,
    correct: ArrayLike,
    *,
    n_bins: int = 10,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
    plan: BootstrapPlan | None = None,
) -> Interval:
    """Interval of the expected calibration error (equal-width bins, docs/protocol.md §4).

    ECE = Σ_b |Σ_{i∈b} correct_i − Σ_{i∈b} conf_i| / n, so every resample's ECE
    follows from per-cluster, per-bin sums (vectorised).  ``scores`` are the
    per-sample confidence scores S(x) (Eq. 1); ``confidence`` is the interval's
    level, as everywhere in this module.
    """
    raw_conf = np.asarray(scores)
    if not np.issubdtype(raw_conf.dtype, np.floating):
        raw_conf = raw_conf.astype(np.float64)
    conf = raw_conf.astype(np.float64)
    corr = np.asarray(correct, dtype=np.float64)
    if conf.shape != corr.shape or conf.ndim != 1:
        raise InvalidInputError("bootstrap_ece: scores and correct must be equal-length 1-D arrays")
    if conf.size and (np.nanmin(conf) < 0 or np.nanmax(conf) > 1):
        raise InvalidInputError("bootstrap_ece: confidence scores must lie in [0, 1]")
    plan = _resolve_plan(conf.size, clusters, n_resamples, seed, plan)
    bins = _ece_bins(raw_conf, n_bins)  # edges compared in the confidences' own float type
    if plan.method == "sample":
        # One bincount over (resample, bin) per block: cheaper than n_bins gathers.
        diff = corr - conf
        reps = np.empty(plan.n_resamples, dtype=np.float64)
        step = max(1, _MAX_BLOCK_CELLS // max(conf.size, 1))
        for start in range(0, plan.n_resamples, step):
            block = plan.draws[start : start + step]
            rows = block.shape[0]
            key = (np.arange(rows, dtype=np.int64)[:, None] * n_bins + bins[block]).ravel()
            sums = np.bincount(key, weights=diff[block].ravel(), minlength=rows * n_bins).reshape(rows, n_bins)
            reps[start : start + rows] = np.abs(sums).sum(axis=1) / conf.size
        est = float(np.abs(np.bincount(bins, weights=diff, minlength=n_bins)).sum() / conf.size)
        return percentile_interval(est, reps, confidence=confidence, method=plan.method)
    # Per-cluster, per-bin sums of the signed gaps (correct − confidence), and
    # per-cluster counts, in one (C, n_bins + 1) matrix.  Each cell adds its
    # samples in sample order, so the sums equal those of the (N, n_bins)
    # one-hot formulation bit for bit without building it.
    diff = corr - conf
    n_c = plan.n_clusters
    cluster_bin = plan.cluster_of * n_bins + bins
    sums = np.empty((n_c, n_bins + 1), dtype=np.float64)
    sums[:, :n_bins] = np.bincount(cluster_bin, weights=diff, minlength=n_c * n_bins).reshape(n_c, n_bins)
    sums[:, n_bins] = np.bincount(plan.cluster_of, minlength=n_c)
    sums = plan.resample_cluster_sums(sums)
    reps = _safe_div(np.abs(sums[:, :n_bins]).sum(axis=1), sums[:, n_bins])
    est = (
        float(np.abs(np.bincount(bins, weights=diff, minlength=n_bins)).sum() / conf.size)
        if conf.size
        else float("nan")
    )
    return percentile_interval(est, reps, confidence=confidence, method=plan.method)


def _loop_replicates(statistic: Callable[..., Any], arrays: Sequence[np.ndarray], plan: BootstrapPlan) -> np.ndarray:
    reps = np.empty(plan.n_resamples, dtype=np.float64)
    for r, idx in enumerate(plan.indices()):
        reps[r] = float(statistic(*(a[idx] for a in arrays)))
    return reps


def bootstrap_interval(
    statistic: Callable[..., Any] | str,
    *arrays: ArrayLike,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
    plan: BootstrapPlan | None = None,
) -> Interval:
    """Percentile bootstrap interval of ``statistic(*arrays)``.

    ``statistic`` is a callable taking the resampled arrays and returning a
    float, or ``"mean"`` (one array; vectorised).  ``np.mean`` on one array is
    also taken on the vectorised path.  Pass ``plan`` to reuse resamples.
    """
    if not arrays:
        raise InvalidInputError("bootstrap_interval: pass at least one array")
    data = [np.asarray(a) for a in arrays]
    n = data[0].shape[0]
    bad = [a.shape[0] for a in data if a.shape[0] != n]
    if bad:
        raise InvalidInputError(f"bootstrap_interval: arrays have different lengths ({n} and {bad[0]})")
    if statistic == "mean" or (statistic is np.mean and len(data) == 1):
        if len(data) != 1:
            raise InvalidInputError("bootstrap_interval: 'mean' takes exactly one array")
        return bootstrap_mean(
            data[0], clusters=clusters, n_resamples=n_resamples, seed=seed, confidence=confidence, plan=plan
        )
    if not callable(statistic):
        raise InvalidInputError(f"bootstrap_interval: unknown statistic {statistic!r}; pass a callable or 'mean'")
    plan = _resolve_plan(n, clusters, n_resamples, seed, plan)
    est = float(statistic(*data))
    reps = _loop_replicates(statistic, data, plan)
    return percentile_interval(est, reps, confidence=confidence, method=plan.method)


def paired_bootstrap_difference(
    statistic: Callable[..., Any] | str,
    arrays_a: Sequence[Any] | np.ndarray,
    arrays_b: Sequence[Any] | np.ndarray,
    *,
    clusters: ArrayLike | None = None,
    n_resamples: int = DEFAULT_N_RESAMPLES,
    seed: int = 0,
    confidence: float = 0.95,
    plan: BootstrapPlan | None = None,
) -> Interval:
    """Interval of ``statistic(A) − statistic(B)`` for two models scored on the
    same samples: both statistics are computed on the same resamples.

    ``arrays_a`` / ``arrays_b``: one array or a sequence of arrays each (same
    rows in the same order).  ``"mean"`` (one array each) is vectorised.
    """
    if isinstance(arrays_a, np.ndarray):
        arrays_a = [arrays_a]
    if isinstance(arrays_b, np.ndarray):
        arrays_b = [arrays_b]
    arrays_a = [np.asarray(a) for a in arrays_a]
    arrays_b = [np.asarray(b) for b in arrays_b]
    n = arrays_a[0].shape[0]
    if any(a.shape[0] != n for a in arrays_a + arrays_b):
        raise InvalidInputError(
            "paired_bootstrap_difference: both models must be scored on the same samples (equal lengths)"
        )
    plan = _resolve_plan(n, clusters, n_resamples, seed, plan)
    if statistic == "mean" or (statistic is np.mean and len(arrays_a) == len(arrays_b) == 1):
        a = np.asarray(arrays_a[0], dtype=np.float64)
        b = np.asarray(arrays_b[0], dtype=np.float64)
        ok_a, ok_b = np.isfinite(a), np.isfinite(b)
        cols = np.stack([np.where(ok_a, a, 0), ok_a, np.where(ok_b, b, 0), ok_b], axis=1).astype(np.float64)
        sums = plan.resample_sums(cols)
        reps = _safe_div(sums[:, 0], sums[:, 1]) - _safe_div(sums[:, 2], sums[:, 3])
        est = float(_safe_div(cols[:, 0].sum(), cols[:, 1].sum()) - _safe_div(cols[:, 2].sum(), cols[:, 3].sum()))
        return percentile_interval(est, reps, confidence=confidence, method=plan.method)
    if not callable(statistic):
        raise InvalidInputError(f"paired_bootstrap_difference: unknown statistic {statistic!r}")
    est = float(statistic(*arrays_a)) - float(statistic(*arrays_b))
    reps = _loop_replicates(statistic, arrays_a, plan) - _loop_replicates(statistic, arrays_b, plan)
    return percentile_interval(est, reps, confidence=confidence, method=plan.method)


def aggregate_seeds(values: ArrayLike) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1) over frozen split seeds.

    NaN values (a seed where the metric is undefined) are left out; the std of
    fewer than two defined values is NaN.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    std = float(np.std(v, ddof=1)) if v.size > 1 else float("nan")
    return float(np.mean(v)), std
