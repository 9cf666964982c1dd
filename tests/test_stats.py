"""Tests for spbench.scoring.stats (bootstrap intervals, docs/protocol.md §8)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spbench.errors import InvalidInputError
from spbench.scoring.stats import (
    Interval,
    aggregate_seeds,
    bootstrap_ece,
    bootstrap_indices,
    bootstrap_interval,
    bootstrap_mean,
    bootstrap_ratio,
    make_plan,
    paired_bootstrap_difference,
)


def _plain_percentiles(reps, confidence=0.95):
    reps = np.asarray(reps, dtype=float)
    reps = reps[np.isfinite(reps)]
    a = (1 - confidence) / 2
    return np.quantile(reps, a), np.quantile(reps, 1 - a)


def test_sample_level_mean_matches_plain_loop(rng):
    x = (rng.random(300) < 0.4).astype(float)
    plan = make_plan(300, n_resamples=200, seed=7)
    idx = plan.indices()
    assert idx.shape == (200, 300)
    reps = [x[row].mean() for row in idx]  # plain loop over the same indices
    lo, hi = _plain_percentiles(reps)
    iv = bootstrap_mean(x, plan=plan)
    assert iv.method == "sample"
    assert iv.estimate == pytest.approx(x.mean())
    assert iv.low == pytest.approx(lo, abs=1e-12)
    assert iv.high == pytest.approx(hi, abs=1e-12)


def test_cluster_mean_matches_plain_loop_over_indices(rng):
    clusters = rng.choice(np.array(["mug", "pen", "can", "box", "cup", "key"]), size=120)
    x = rng.normal(size=120)
    plan = make_plan(120, clusters=clusters, n_resamples=150, seed=3)
    reps = [x[idx].mean() for idx in plan.indices()]
    lo, hi = _plain_percentiles(reps)
    iv = bootstrap_interval("mean", x, plan=plan)
    assert iv.method == "cluster"
    assert (iv.low, iv.high) == pytest.approx((lo, hi), abs=1e-12)
    # the generic (looping) path gives the same numbers
    iv2 = bootstrap_interval(lambda v: float(np.mean(v)) + 0.0, x, plan=plan)
    assert (iv2.low, iv2.high) == pytest.approx((lo, hi), abs=1e-12)


def test_cluster_bootstrap_keeps_every_sample_of_a_drawn_cluster():
    clusters = np.array(["a", "a", "a", "b", "c", "c", "d", "d", "d", "d"])
    idx_list = bootstrap_indices(10, clusters=clusters, n_resamples=50, seed=1)
    assert len(idx_list) == 50
    members = {c: set(np.flatnonzero(clusters == c)) for c in np.unique(clusters)}
    sizes = {c: len(m) for c, m in members.items()}
    for idx in idx_list:
        drawn = clusters[idx]
        counts = {c: int((drawn == c).sum()) for c in members}
        for c, n in counts.items():
            # a cluster appears a whole number of times, with all its samples each time
            assert n % sizes[c] == 0
            if n:
                picked = idx[drawn == c]
                for s in members[c]:
                    assert (picked == s).sum() == n // sizes[c]
        # as many clusters drawn as there are clusters
        assert sum(n // sizes[c] for c, n in counts.items()) == 4


def test_same_seed_same_resamples_and_different_seed_differs():
    a = bootstrap_indices(50, n_resamples=10, seed=5)
    b = bootstrap_indices(50, n_resamples=10, seed=5)
    c = bootstrap_indices(50, n_resamples=10, seed=6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_ratio_matches_loop_and_nan_for_empty_denominator(rng):
    num = (rng.random(80) < 0.5).astype(float)
    den = np.zeros(80)
    den[[3, 40]] = 1.0  # a subset of two samples: ~13 % of resamples miss it
    num = num * den
    plan = make_plan(80, n_resamples=300, seed=0)
    reps = []
    for row in plan.indices():
        d = den[row].sum()
        reps.append(num[row].sum() / d if d > 0 else np.nan)
    iv = bootstrap_ratio(num, den, plan=plan)
    assert iv.n_valid == int(np.isfinite(reps).sum())
    assert iv.n_valid < 300  # some resamples had no sample in the subset
    lo, hi = _plain_percentiles(reps)
    assert (iv.low, iv.high) == pytest.approx((lo, hi))
    empty = bootstrap_ratio(np.zeros(5), np.zeros(5), n_resamples=20)
    assert np.isnan(empty.estimate) and np.isnan(empty.low) and np.isnan(empty.high)


def test_mean_ignores_nan_values():
    x = np.array([1.0, np.nan, 0.0, 1.0])
    iv = bootstrap_mean(x, n_resamples=100, seed=0)
    assert iv.estimate == pytest.approx(2 / 3)


def _ece_plain(conf, correct, n_bins=10):
    edges = np.linspace(0, 1, n_bins + 1)
    total = 0.0
    for b in range(n_bins):
        lo, hi = edges[b], edges[b + 1]
        mask = (conf > lo) & (conf <= hi) if b > 0 else (conf >= lo) & (conf <= hi)
        if mask.any():
            total += mask.sum() / conf.size * abs(correct[mask].mean() - conf[mask].mean())
    return total


def test_ece_interval_matches_plain_loop(rng):
    conf = rng.random(200)
    conf[:8] = [0.0, 0.1, 0.2, 1.0, 0.5, 0.3, 0.7, 0.6]  # exact bin edges (0.3 · 10 > 3 in floats)
    correct = (rng.random(200) < conf).astype(float)
    clusters = rng.integers(0, 12, size=200)
    plan = make_plan(200, clusters=clusters, n_resamples=100, seed=2)
    reps = [_ece_plain(conf[i], correct[i]) for i in plan.indices()]
    iv = bootstrap_ece(conf, correct, plan=plan)
    assert iv.estimate == pytest.approx(_ece_plain(conf, correct))
    lo, hi = _plain_percentiles(reps)
    assert (iv.low, iv.high) == pytest.approx((lo, hi))
    # sample-level path (a separate implementation) against the same plain loop
    splan = make_plan(200, n_resamples=100, seed=2)
    sreps = [_ece_plain(conf[i], correct[i]) for i in splan.indices()]
    siv = bootstrap_ece(conf, correct, plan=splan)
    assert siv.estimate == pytest.approx(iv.estimate)
    assert (siv.low, siv.high) == pytest.approx(_plain_percentiles(sreps))


def test_paired_difference_matches_loop_and_is_tighter_than_unpaired(rng):
    n = 400
    clusters = rng.integers(0, 40, size=n)
    base = (rng.random(n) < 0.6).astype(float)
    flip = rng.random(n) < 0.05
    other = np.where(flip, 1 - base, base)
    plan = make_plan(n, clusters=clusters, n_resamples=300, seed=4)
    reps = [base[i].mean() - other[i].mean() for i in plan.indices()]
    iv = paired_bootstrap_difference("mean", base, other, plan=plan)
    assert iv.estimate == pytest.approx(base.mean() - other.mean())
    assert (iv.low, iv.high) == pytest.approx(_plain_percentiles(reps))
    generic = paired_bootstrap_difference(lambda v: v.mean(), [base], [other], plan=plan)
    assert (generic.low, generic.high) == pytest.approx((iv.low, iv.high))
    single = bootstrap_mean(base, plan=plan)
    assert iv.width < single.width


@pytest.mark.parametrize("method", ["sample", "cluster"])
def test_coverage_sanity(method):
    # True mean 0.5; 95 % intervals should cover it in roughly 95 % of repeats.
    rng = np.random.default_rng(0)
    covered = 0
    repeats = 120
    for rep in range(repeats):
        if method == "sample":
            x = (rng.random(200) < 0.5).astype(float)
            clusters = None
        else:
            # 40 clusters with a cluster-level random effect: samples are not independent
            eff = rng.normal(0, 0.15, size=40)
            clusters = np.repeat(np.arange(40), 5)
            p = np.clip(0.5 + eff[clusters], 0, 1)
            x = (rng.random(200) < p).astype(float)
        iv = bootstrap_mean(x, clusters=clusters, n_resamples=300, seed=rep)
        covered += iv.low <= 0.5 <= iv.high
    assert 0.85 <= covered / repeats <= 1.0


def test_cluster_interval_wider_than_sample_interval_with_correlated_clusters():
    rng = np.random.default_rng(1)
    clusters = np.repeat(np.arange(30), 20)
    p = np.clip(0.5 + rng.normal(0, 0.25, size=30)[clusters], 0, 1)
    x = (rng.random(600) < p).astype(float)
    wide = bootstrap_mean(x, clusters=clusters, n_resamples=400)
    narrow = bootstrap_mean(x, n_resamples=400)
    assert wide.width > 1.5 * narrow.width


def test_interval_to_dict_and_format():
    iv = Interval(0.5, 0.4, 0.6, 0.95, "cluster", 1000, 1000)
    d = iv.to_dict()
    assert d == {
        "estimate": 0.5,
        "low": 0.4,
        "high": 0.6,
        "confidence": 0.95,
        "method": "cluster",
        "n_resamples": 1000,
        "n_valid": 1000,
    }
    assert iv.format(2) == "0.50 [0.40, 0.60]"
    assert Interval(float("nan"), float("nan"), float("nan"), 0.95, "sample", 10).format() == "n/a [n/a, n/a]"


def test_aggregate_seeds():
    mean, std = aggregate_seeds([0.4, 0.5, np.nan, 0.6])
    assert mean == pytest.approx(0.5)
    assert std == pytest.approx(np.std([0.4, 0.5, 0.6], ddof=1))
    m1, s1 = aggregate_seeds([0.3])
    assert m1 == 0.3 and np.isnan(s1)
    m0, s0 = aggregate_seeds([])
    assert np.isnan(m0) and np.isnan(s0)


def test_bad_inputs():
    with pytest.raises(InvalidInputError, match="n_resamples"):
        make_plan(10, n_resamples=0)
    with pytest.raises(InvalidInputError, match="clusters"):
        make_plan(10, clusters=np.zeros(9))
    plan = make_plan(10, n_resamples=5)
    with pytest.raises(InvalidInputError, match="drawn for 10"):
        bootstrap_mean(np.zeros(11), plan=plan)
    with pytest.raises(InvalidInputError, match="different lengths"):
        bootstrap_interval(lambda a, b: 0.0, np.zeros(3), np.zeros(4))
    with pytest.raises(InvalidInputError, match="confidence"):
        bootstrap_mean(np.zeros(5), confidence=1.5, n_resamples=5)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=1, max_size=30), st.integers(0, 1000))
def test_interval_contains_only_achievable_values(cluster_list, seed):
    clusters = np.array(cluster_list)
    x = (np.arange(clusters.size) % 2).astype(float)
    iv = bootstrap_mean(x, clusters=clusters, n_resamples=50, seed=seed)
    assert 0.0 <= iv.low <= iv.high <= 1.0
    assert iv.n_valid == 50


# --------------------------------------------------------------------------- the pre-issue-14 implementation
# Kept verbatim as a reference: the per-cluster sums are now built with bincount
# instead of np.add.at / a one-hot (N, n_bins) matrix, which must not change a bit.


def _reference_plan(n_samples, clusters, n_resamples, seed):
    rng = np.random.default_rng(seed)
    _, cluster_of = np.unique(np.asarray(clusters), return_inverse=True)
    cluster_of = cluster_of.astype(np.int64).ravel()
    n_c = int(cluster_of.max()) + 1
    draws = rng.integers(0, n_c, size=(int(n_resamples), n_c), dtype=np.int32)
    return cluster_of, draws


def _reference_resample_sums(cluster_of, draws, values):
    n_c = draws.shape[1]
    out_c = np.zeros((n_c, values.shape[1]), dtype=np.float64)
    np.add.at(out_c, cluster_of, values)
    out = np.empty((draws.shape[0], values.shape[1]))
    step = max(1, 4_000_000 // n_c)
    for start in range(0, draws.shape[0], step):
        block = draws[start : start + step]
        rows = block.shape[0]
        flat = (np.arange(rows, dtype=np.int64)[:, None] * n_c + block).ravel()
        w = np.bincount(flat, minlength=rows * n_c).reshape(rows, n_c).astype(np.float64)
        out[start : start + rows] = w @ out_c
    return out


def _reference_ece_replicates(conf, correct, clusters, n_bins, n_resamples, seed):
    from spbench.scoring.metrics import bin_index

    cluster_of, draws = _reference_plan(len(conf), clusters, n_resamples, seed)
    bins = bin_index(conf, n_bins)
    conf64, corr = conf.astype(np.float64), correct.astype(np.float64)
    onehot = np.zeros((conf.size, n_bins))
    onehot[np.arange(conf.size), bins] = 1.0
    gap = onehot * (corr - conf64)[:, None]
    sums = _reference_resample_sums(cluster_of, draws, np.concatenate([gap, np.ones((conf.size, 1))], axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        reps = np.abs(sums[:, :n_bins]).sum(axis=1) / sums[:, n_bins]
    return float(np.abs(gap.sum(axis=0)).sum() / conf.size), reps


@pytest.mark.parametrize(
    "n, n_clusters, dtype, seed",
    [(50, 3, np.float64, 0), (2000, 62, np.float32, 1), (30000, 400, np.float32, 2), (777, 5, np.float64, 3)],
)
def test_cluster_intervals_equal_the_previous_implementation_bit_for_bit(n, n_clusters, dtype, seed):
    rng = np.random.default_rng(seed)
    names = np.array([f"type-{i:03d}" for i in range(n_clusters)], dtype=object)
    clusters = names[rng.integers(0, n_clusters, n)]
    conf = rng.random(n).astype(dtype)
    conf[::11] = (rng.integers(0, 11, conf[::11].size) / 10).astype(dtype)  # exact bin edges
    correct = (rng.random(n) < conf).astype(np.float64)
    plan = make_plan(n, clusters=clusters, n_resamples=300, seed=seed)
    ref_cluster_of, ref_draws = _reference_plan(n, clusters, 300, seed)
    assert np.array_equal(plan.cluster_of, ref_cluster_of) and np.array_equal(plan.draws, ref_draws)

    est, reps = _reference_ece_replicates(conf, correct, clusters, 10, 300, seed)
    got = bootstrap_ece(conf, correct, plan=plan)
    alpha = (1 - 0.95) / 2  # as percentile_interval computes it (not quite 0.025)
    low, high = np.quantile(reps[np.isfinite(reps)], [alpha, 1 - alpha])
    assert (got.estimate, got.low, got.high) == (est, low, high)

    sums = _reference_resample_sums(ref_cluster_of, ref_draws, np.stack([correct, np.ones(n)], axis=1))
    low, high = np.quantile(sums[:, 0] / sums[:, 1], [alpha, 1 - alpha])
    acc = bootstrap_mean(correct, plan=plan)
    assert (acc.estimate, acc.low, acc.high) == (float(correct.mean()), low, high)
