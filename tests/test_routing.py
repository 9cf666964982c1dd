"""Tests for spbench.hgn.routing (docs/protocol.md §5, paper Tables 2–4)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spbench.errors import InvalidInputError, InvalidPredictionsError, SplitMismatchError
from spbench.hgn.inputs import DEFAULT_THRESHOLDS, align_by_sample_id
from spbench.hgn.latency import LatencyModel
from spbench.hgn.pareto import best_under_budget, pareto_front, summarize_sweeps
from spbench.hgn.routing import SWEEP_COLUMNS, route, sweep, sweep_loop


def probs_with(conf, pred, k=10):
    """(N, k) probabilities whose argmax is ``pred`` with max probability ``conf``."""
    conf = np.asarray(conf, dtype=float)
    p = np.empty((conf.size, k))
    p[:] = ((1 - conf) / (k - 1))[:, None]
    p[np.arange(conf.size), pred] = conf
    return p


# Hand-worked case at θ = 0.5 (K = 10, label 0 everywhere):
#   row conf  ŷ_E ŷ_C  decision   ideal  cell  scenario
#   0   0.9   0   0    kept       E      TP    S1
#   1   0.8   1   0    kept       C      FP    S3
#   2   0.3   0   0    offloaded  E      FN    S1
#   3   0.4   1   0    offloaded  C      TN    S2
#   4   0.2   1   2    offloaded  E      FN    S4  (both wrong → ideal E)
#   5   0.5   0   1    offloaded  E      FN    S5  (conf = θ → offloaded)
CONF = np.array([0.9, 0.8, 0.3, 0.4, 0.2, 0.5])
EDGE = np.array([0, 1, 0, 1, 1, 0])
CLOUD = np.array([0, 0, 0, 0, 2, 1])
LABELS = np.zeros(6, dtype=int)
EDGE_PROBS = probs_with(CONF, EDGE)


def test_hand_worked_six_samples_every_cell_and_scenario():
    df = sweep(EDGE_PROBS, CLOUD, LABELS, [0.5], edge_latency_ms=10, network_ms=50, cloud_latency_ms=100)
    r = df.iloc[0]
    assert (r.tp, r.fp, r.fn, r.tn) == (1, 1, 3, 1)
    assert r.precision == pytest.approx(1 / 2)
    assert r.recall == pytest.approx(1 / 4)
    assert r.f1 == pytest.approx(1 / 3)
    assert r.specificity == pytest.approx(1 / 2)
    assert r.routing_accuracy == pytest.approx(2 / 6)
    assert r.accuracy == pytest.approx(3 / 6)
    assert r.offload_rate == pytest.approx(4 / 6)
    assert r.mean_latency_ms == pytest.approx((2 * 10 + 4 * 160) / 6)
    assert r.p95_latency_ms == pytest.approx(160)
    assert r.deadline_miss_rate == 0
    assert [r.s1, r.s2, r.s3, r.s4, r.s5] == pytest.approx([2 / 6, 1 / 6, 1 / 6, 1 / 6, 1 / 6])
    assert r.uui == pytest.approx((0 * 2 + 1 + 5 + 6 + 7) / 6)
    assert list(df.columns[: len(SWEEP_COLUMNS)]) == list(SWEEP_COLUMNS)


def test_hand_worked_second_case_s3_by_offload_and_kept_both_wrong():
    # row 0: kept, both wrong → ideal E, TP, S3;  row 1: offloaded, cloud repeats the edge's
    # mistake → ideal E, FN, S3;  rows 2-5: kept correct (TP, S1) / offloaded correct (FN, S1).
    conf = np.array([0.9, 0.15, 0.7, 0.6, 0.2, 0.3])
    edge = np.array([2, 1, 0, 0, 0, 0])
    cloud = np.array([1, 1, 2, 0, 0, 0])
    r = sweep(probs_with(conf, edge), cloud, np.zeros(6, int), [0.5]).iloc[0]
    assert (r.tp, r.fp, r.fn, r.tn) == (3, 0, 3, 0)
    assert r.s3 == pytest.approx(2 / 6) and r.s1 == pytest.approx(4 / 6)
    assert r.precision == 1.0 and r.recall == 0.5
    assert np.isnan(r.specificity)  # no ideal-C sample: TN + FP = 0
    assert r.accuracy == pytest.approx(4 / 6)


def test_threshold_below_every_confidence_is_edge_only_and_one_is_cloud_only():
    df = sweep(EDGE_PROBS, CLOUD, LABELS, [0.0, 0.1, 1.0], edge_latency_ms=10, network_ms=50, cloud_latency_ms=100)
    for i in (0, 1):
        r = df.iloc[i]
        assert r.accuracy == pytest.approx(np.mean(EDGE == LABELS))
        assert r.offload_rate == 0
        assert r.mean_latency_ms == pytest.approx(10)
        assert r.uui == pytest.approx((3 * 0 + 3 * 5) / 6)  # S1 or S3 only
        assert r.recall == 1.0 and r.specificity == 0.0
    c = df.iloc[2]
    assert c.accuracy == pytest.approx(np.mean(CLOUD == LABELS))
    assert c.offload_rate == 1
    assert c.mean_latency_ms == pytest.approx(160)
    assert np.isnan(c.precision) and c.recall == 0.0 and np.isnan(c.f1)
    assert c.specificity == 1.0


def test_precision_and_recall_nan_exactly_when_denominators_are_zero():
    # Every edge prediction wrong and every cloud right: no ideal-E sample, so recall = TP/(TP+FN) is NaN.
    conf = np.array([0.9, 0.6, 0.4])
    r = sweep(probs_with(conf, [1, 1, 1]), [0, 0, 0], [0, 0, 0], [0.0, 0.5, 1.0])
    assert r.recall.isna().all()
    assert r.precision.tolist()[:2] == [0.0, 0.0] and np.isnan(r.precision.iloc[2])
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = 12
        p = rng.dirichlet(np.ones(3), size=n)
        y = rng.integers(0, 3, n)
        c = rng.integers(0, 3, n)
        df = sweep(p, c, y)
        assert np.array_equal(df.precision.isna(), (df.tp + df.fp) == 0)
        assert np.array_equal(df.recall.isna(), (df.tp + df.fn) == 0)
        assert np.array_equal(df.specificity.isna(), (df.tn + df.fp) == 0)


def test_deadline_rule():
    # Row 3's cloud answer (10 + 50 + 120 = 180 ms) misses a 150 ms deadline: its
    # edge prediction (wrong) stands, so S2 becomes S3; it costs 150 ms.
    cloud_ms = np.array([80, 80, 80, 120, 80, 80], dtype=float)
    r = sweep(
        EDGE_PROBS, CLOUD, LABELS, [0.5], edge_latency_ms=10, network_ms=50, cloud_latency_ms=cloud_ms, deadline_ms=150
    ).iloc[0]
    assert (r.tp, r.fp, r.fn, r.tn) == (1, 1, 3, 1)  # the decision is unchanged
    assert r.deadline_miss_rate == pytest.approx(1 / 6)
    assert r.accuracy == pytest.approx(2 / 6)
    assert r.s2 == 0 and r.s3 == pytest.approx(2 / 6)
    assert r.mean_latency_ms == pytest.approx((10 + 10 + 140 + 150 + 140 + 140) / 6)
    o = route(
        EDGE_PROBS, CLOUD, LABELS, 0.5, edge_latency_ms=10, network_ms=50, cloud_latency_ms=cloud_ms, deadline_ms=150
    )
    assert o.late.tolist() == [False, False, False, True, False, False]
    assert o.final_pred.tolist() == [0, 1, 0, 1, 2, 1]
    # Every cloud answer late: HGN equals edge-only in accuracy and UUI.
    late_all = sweep(
        EDGE_PROBS, CLOUD, LABELS, [1.0], edge_latency_ms=10, network_ms=50, cloud_latency_ms=200, deadline_ms=150
    ).iloc[0]
    assert late_all.accuracy == pytest.approx(np.mean(EDGE == LABELS))
    assert late_all.uui == pytest.approx(2.5)
    assert late_all.deadline_miss_rate == 1.0
    assert late_all.mean_latency_ms == pytest.approx(150)


def _random_case(rng, n, k, ties=True):
    p = rng.dirichlet(np.ones(k) * 0.6, size=n)
    if ties:
        # Round so that many confidences tie and many equal a grid threshold exactly.
        p = np.round(p, 2)
        p[:, 0] += 1 - p.sum(axis=1)
        p = np.clip(p, 0, 1)
        p /= p.sum(axis=1, keepdims=True)
    y = rng.integers(0, k, n)
    c = np.where(rng.random(n) < 0.6, y, rng.integers(0, k, n))
    return p, c, y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_sweep_equals_plain_loop(seed):
    rng = np.random.default_rng(seed)
    p, c, y = _random_case(rng, 500, 4)
    conf = p.max(axis=1)
    # grid plus thresholds equal to observed confidences, unsorted, with duplicates
    thr = np.concatenate([DEFAULT_THRESHOLDS, rng.choice(conf, 15), [0.5, 0.5]])
    rng.shuffle(thr)
    kw = dict(
        edge_latency_ms=rng.gamma(2, 10, 500),
        network_ms=rng.uniform(30, 70, 500),
        cloud_latency_ms=rng.gamma(4, 30, 500),
        deadline_ms=[None, 180.0, 120.0][seed],
    )
    fast = sweep(p, c, y, thr, **kw)
    slow = sweep_loop(p, c, y, thr, **kw)
    pd.testing.assert_frame_equal(fast, slow, check_dtype=False, rtol=1e-9, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(2, 5), st.integers(0, 10_000))
def test_property_shares_sum_to_one_and_limits(n, k, seed):
    rng = np.random.default_rng(seed)
    p, c, y = _random_case(rng, n, k, ties=bool(seed % 2))
    le = rng.uniform(0, 30, n)
    df = sweep(p, c, y, edge_latency_ms=le, network_ms=50, cloud_latency_ms=100)
    shares = df[["s1", "s2", "s3", "s4", "s5"]].sum(axis=1)
    assert np.allclose(shares, 1.0)
    assert np.all(df.tp + df.fp + df.fn + df.tn == n)
    below = sweep(
        p, c, y, [max(0.0, p.max(axis=1).min() - 1e-9)], edge_latency_ms=le, network_ms=50, cloud_latency_ms=100
    ).iloc[0]
    e_pred = p.argmax(axis=1)
    assert below.accuracy == pytest.approx(np.mean(e_pred == y))
    assert below.mean_latency_ms == pytest.approx(le.mean())
    assert below.uui == pytest.approx(5 * np.mean(e_pred != y))
    top = df.iloc[-1]
    assert top.threshold == 1.0
    assert top.accuracy == pytest.approx(np.mean(c == y))
    assert top.mean_latency_ms == pytest.approx(le.mean() + 150)
    # p95 matches numpy at every threshold
    slow = sweep_loop(p, c, y, edge_latency_ms=le, network_ms=50, cloud_latency_ms=100)
    assert np.allclose(df.p95_latency_ms, slow.p95_latency_ms)


def test_cloud_probabilities_accepted_and_latency_model():
    cloud_probs = probs_with(np.full(6, 0.7), CLOUD)
    a = sweep(EDGE_PROBS, cloud_probs, LABELS, [0.5])
    b = sweep(EDGE_PROBS, CLOUD, LABELS, [0.5])
    pd.testing.assert_frame_equal(a, b)
    model = LatencyModel.constant(10, 50, 100)
    m = sweep(EDGE_PROBS, CLOUD, LABELS, [0.5], latency=model).iloc[0]
    assert m.mean_latency_ms == pytest.approx(110)


def test_bad_inputs():
    with pytest.raises(InvalidInputError, match="labels"):
        sweep(EDGE_PROBS, CLOUD, LABELS[:5])
    with pytest.raises(InvalidInputError, match="cloud predictions"):
        sweep(EDGE_PROBS, CLOUD[:4], LABELS)
    with pytest.raises(InvalidInputError, match="outside the vocabulary"):
        sweep(EDGE_PROBS, CLOUD, np.array([0, 0, 0, 10, 0, 0]))
    with pytest.raises(InvalidInputError, match="outside the vocabulary"):
        sweep(EDGE_PROBS, np.array([0, 0, 0, -1, 0, 0]), LABELS)
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        sweep(EDGE_PROBS, CLOUD, LABELS, [0.2, 1.5])
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        sweep(EDGE_PROBS, CLOUD, LABELS, [-0.1])
    with pytest.raises(InvalidInputError, match="non-negative"):
        sweep(EDGE_PROBS, CLOUD, LABELS, edge_latency_ms=-1)
    with pytest.raises(InvalidInputError, match="non-negative"):
        sweep(EDGE_PROBS, CLOUD, LABELS, cloud_latency_ms=np.array([1, 2, 3, -4, 5, 6.0]))
    with pytest.raises(InvalidInputError, match="deadline"):
        sweep(EDGE_PROBS, CLOUD, LABELS, deadline_ms=-5)
    bad = EDGE_PROBS.copy()
    bad[2, 1] = np.nan
    with pytest.raises(InvalidPredictionsError, match="rows \\[2\\]"):
        sweep(bad, CLOUD, LABELS)
    with pytest.raises(InvalidPredictionsError, match="shape"):
        sweep(EDGE_PROBS, np.ones((6, 4)) / 4, LABELS)


def test_align_by_sample_id():
    ids = np.array(["a", "b", "c"])
    vals = align_by_sample_id(ids, ["c", "a", "b"], np.array([3, 1, 2]))
    assert vals.tolist() == [1, 2, 3]
    with pytest.raises(SplitMismatchError, match="no rows for sample ids 'c'") as err:
        align_by_sample_id(ids, ["a", "b", "x"], np.array([1, 2, 3]))
    assert "'x'" in str(err.value) and "not in the edge predictions" in str(err.value)
    with pytest.raises(InvalidPredictionsError, match="duplicate"):
        align_by_sample_id(ids, ["a", "a", "b"], np.array([1, 2, 3]))


def _toy_sweep(lat, acc, thr=None):
    thr = np.linspace(0, 1, len(lat)) if thr is None else thr
    off = np.linspace(0, 1, len(lat))
    return pd.DataFrame(
        {"threshold": thr, "mean_latency_ms": lat, "accuracy": acc, "uui": np.zeros(len(lat)), "offload_rate": off}
    )


def test_pareto_front_matches_brute_force():
    rng = np.random.default_rng(3)
    sweeps = {
        name: _toy_sweep(np.sort(rng.integers(10, 200, 20)).astype(float), np.round(rng.random(20), 1))
        for name in ("raw", "temperature")
    }
    pts = pareto_front(sweeps)
    lat, acc = pts.mean_latency_ms.to_numpy(), pts.accuracy.to_numpy()
    brute = []
    for i in range(lat.size):
        dominated = np.any((lat <= lat[i]) & (acc >= acc[i]) & ((lat < lat[i]) | (acc > acc[i])))
        brute.append(not dominated)
    assert pts.on_front.tolist() == brute
    raw = sweeps["raw"]
    assert pts.speedup_vs_cloud.iloc[0] == pytest.approx(raw.mean_latency_ms.iloc[-1] / lat[0])
    assert pts.accuracy_gain_vs_edge.iloc[3] == pytest.approx(acc[3] - raw.accuracy.iloc[0])
    assert pts.is_cloud_only.sum() == 2


def test_best_under_budget():
    pts = pareto_front({"raw": _toy_sweep([10.0, 100.0, 140.0, 200.0], [0.3, 0.4, 0.45, 0.5])})
    best = best_under_budget(pts, 150)
    assert best["accuracy"] == 0.45 and best["mean_latency_ms"] == 140
    assert best_under_budget(pts, 5) is None


def test_table4_summary_is_nan_skipping_grid_mean():
    sweeps = {"raw": sweep(EDGE_PROBS, CLOUD, LABELS), "other": sweep(probs_with(CONF[::-1], EDGE), CLOUD, LABELS)}
    t4 = summarize_sweeps(sweeps)
    for name, df in sweeps.items():
        row = t4.set_index("calibrator").loc[name]
        for col in ("precision", "recall", "f1", "specificity", "routing_accuracy", "accuracy"):
            vals = df[col].to_numpy()
            assert row[col] == pytest.approx(vals[~np.isnan(vals)].mean())
        assert row.n_thresholds == 101
