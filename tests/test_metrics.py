"""Metrics against hand-worked cases and independent computations."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import confusion_matrix as sk_confusion
from sklearn.metrics import log_loss, recall_score

from spbench.errors import InvalidInputError
from spbench.scoring import metrics


def reference_bin(c, n_bins, dtype):
    """1-based bin by exact rational comparison against the edges b/B in ``dtype``."""
    value = Fraction(float(c))
    for b in range(1, n_bins + 1):
        lo = Fraction(float(np.asarray((b - 1) / n_bins, dtype=dtype)))
        hi = Fraction(float(np.asarray(b / n_bins, dtype=dtype)))
        if (lo < value <= hi) or (b == 1 and value == 0):
            return b
    raise AssertionError(f"confidence {c} fell in no bin")


def reference_ece(probs, labels, n_bins):
    """Plain-loop ECE straight from Eq. 2–4."""
    conf = probs.max(axis=1)
    pred = probs.argmax(axis=1)
    bins: dict[int, list[int]] = {}
    for i, c in enumerate(conf):
        bins.setdefault(reference_bin(c, n_bins, probs.dtype.type), []).append(i)
    total = 0.0
    for members in bins.values():
        acc = sum(pred[i] == labels[i] for i in members) / len(members)
        mean_conf = sum(float(conf[i]) for i in members) / len(members)
        total += len(members) / len(labels) * abs(acc - mean_conf)
    return total


def random_case(rng, n, k, concentration=0.5):
    probs = rng.dirichlet(np.full(k, concentration), size=n)
    labels = rng.integers(0, k, size=n)
    return probs, labels


def one_hot_rows(conf, k=4):
    """Rows whose max is exactly ``conf`` (class 0), rest spread evenly."""
    conf = np.asarray(conf, dtype=np.float64)
    rest = (1 - conf) / (k - 1)
    probs = np.repeat(rest[:, None], k, axis=1)
    probs[:, 0] = conf
    return probs


class TestBins:
    def test_exact_edges_land_in_lower_bin(self):
        # 0.3, 0.6 and 0.7 are the classic linspace failures
        conf = np.array([0.0, 0.1, 0.3, 0.6, 0.7, 1.0, 0.30000000000000004])
        assert metrics.bin_index(conf, 10).tolist() == [0, 0, 2, 5, 6, 9, 3]

    def test_float32_edges_compare_in_float32(self):
        conf = np.array([0.3, 0.6, 0.7, 0.2], dtype=np.float32)
        assert metrics.bin_index(conf, 10).tolist() == [2, 5, 6, 1]

    @pytest.mark.parametrize("n_bins", [1, 3, 7, 10, 15])
    def test_matches_rational_reference(self, rng, n_bins):
        conf = np.concatenate([rng.random(200), np.arange(n_bins + 1) / n_bins])
        ours = metrics.bin_index(conf, n_bins) + 1
        ref = [reference_bin(c, n_bins, np.float64) for c in conf]
        assert ours.tolist() == ref

    def test_hand_worked_at_100_bins(self):
        # bins ((b-1)/100, b/100]: an edge belongs to the bin below it, its next float above to the next bin.
        # 0.07 * 100 = 7.000000000000001 and nextafter(0.57, 1) * 100 = 57.0 in float64: c * B, rounded either
        # way, misplaces them
        up = np.nextafter
        conf = np.array([0.07, up(0.07, 1), up(0.07, 0), 0.57, up(0.57, 1), 0.0, 1.0, 0.005, 0.5, up(0.5, 1)])
        assert metrics.bin_index(conf, 100).tolist() == [6, 7, 6, 56, 57, 0, 99, 0, 49, 50]
        assert metrics.bin_index(conf.astype(np.float32), 100).tolist()[:1] == [6]

    @pytest.mark.parametrize("dtype", [np.float64, np.float32])
    @pytest.mark.parametrize("n_bins", [30, 100])
    def test_every_edge_and_its_neighbours_match_the_rational_reference(self, dtype, n_bins):
        edges = (np.arange(n_bins + 1) / n_bins).astype(dtype)
        conf = np.concatenate([edges, np.nextafter(edges, dtype(2)), np.nextafter(edges, dtype(-1))])
        conf = conf[(conf >= 0) & (conf <= 1)]
        ours = metrics.bin_index(conf, n_bins) + 1
        assert ours.tolist() == [reference_bin(c, n_bins, dtype) for c in conf]
        # and every edge k/B itself (k >= 1) lies in bin k, 1-based
        assert (metrics.bin_index(edges[1:], n_bins) + 1).tolist() == list(range(1, n_bins + 1))

    def test_rejects_bad_bin_count(self):
        with pytest.raises(InvalidInputError):
            metrics.bin_index(np.array([0.5]), 0)


class TestECE:
    def test_hand_worked(self):
        # bin (0.5,0.6]: conf 0.6 correct, 0.6 wrong -> acc .5, conf .6, gap .1
        # bin (0.9,1.0]: conf 1.0 correct -> gap 0
        probs = one_hot_rows([0.6, 0.6, 1.0])
        labels = np.array([0, 1, 0])
        assert metrics.expected_calibration_error(probs, labels, 10) == pytest.approx(2 / 3 * 0.1)
        assert metrics.maximum_calibration_error(probs, labels, 10) == pytest.approx(0.1)

    @pytest.mark.parametrize("n,k,n_bins", [(1, 13, 10), (50, 2, 10), (500, 13, 15), (300, 5, 7)])
    def test_matches_plain_loop(self, rng, n, k, n_bins):
        probs, labels = random_case(rng, n, k)
        assert metrics.expected_calibration_error(probs, labels, n_bins) == pytest.approx(
            reference_ece(probs, labels, n_bins), abs=1e-12
        )

    def test_edge_cases_match_plain_loop(self):
        # confidence exactly on edges, exactly 1, and ties between classes
        conf = np.array([0.3, 0.6, 0.7, 1.0, 0.5, 0.25])
        probs = one_hot_rows(conf, k=4)
        probs[4] = [0.5, 0.5, 0.0, 0.0]  # tie: argmax must pick class 0
        labels = np.array([0, 1, 0, 0, 0, 2])
        assert metrics.predict(probs)[4] == 0
        assert metrics.expected_calibration_error(probs, labels) == pytest.approx(
            reference_ece(probs, labels, 10), abs=1e-12
        )

    def test_single_class(self):
        probs = np.ones((5, 1))
        labels = np.zeros(5, dtype=int)
        assert metrics.expected_calibration_error(probs, labels) == 0.0
        assert metrics.accuracy(probs, labels) == 1.0

    def test_float32_input(self, rng):
        probs, labels = random_case(rng, 400, 13)
        p32 = probs.astype(np.float32)
        assert metrics.expected_calibration_error(p32, labels) == pytest.approx(
            reference_ece(p32, labels, 10), abs=1e-7
        )

    @settings(max_examples=25, deadline=None)
    @given(st.integers(min_value=0, max_value=2**31))
    def test_perfectly_calibrated_set_tends_to_zero(self, seed):
        # draw labels from the model's own probabilities: calibrated by construction
        rng = np.random.default_rng(seed)
        probs = rng.dirichlet(np.full(5, 0.7), size=20000)
        cum = probs.cumsum(axis=1)
        labels = np.minimum((rng.random((20000, 1)) > cum).sum(axis=1), 4)
        assert metrics.expected_calibration_error(probs, labels, 10) < 0.03

    def test_overconfident_model_has_large_ece(self, rng):
        probs = one_hot_rows(np.full(1000, 0.95), k=5)
        labels = np.where(rng.random(1000) < 0.5, 0, 1)
        assert metrics.expected_calibration_error(probs, labels) == pytest.approx(
            0.95 - np.mean(labels == 0), abs=1e-12
        )


class TestOtherMetrics:
    def test_accuracy_and_confusion_match_sklearn(self, rng):
        probs, labels = random_case(rng, 300, 6)
        pred = probs.argmax(axis=1)
        assert metrics.accuracy(probs, labels) == pytest.approx(np.mean(pred == labels))
        np.testing.assert_array_equal(
            metrics.confusion_matrix(labels, pred, 6), sk_confusion(labels, pred, labels=range(6))
        )

    def test_per_class_recall_nan_for_absent_class(self):
        labels = np.array([0, 0, 1, 1])
        pred = np.array([0, 1, 1, 1])
        recall = metrics.per_class_recall(labels, pred, 3)
        np.testing.assert_allclose(recall[:2], recall_score(labels, pred, labels=[0, 1], average=None))
        assert np.isnan(recall[2])

    def test_nll_matches_sklearn(self, rng):
        probs, labels = random_case(rng, 200, 4, concentration=2.0)
        assert metrics.negative_log_likelihood(probs, labels) == pytest.approx(
            log_loss(labels, probs, labels=range(4)), rel=1e-9
        )

    def test_brier_hand_worked_and_loop(self, rng):
        probs = np.array([[1.0, 0.0], [0.5, 0.5]])
        assert metrics.brier_score(probs, np.array([0, 0])) == pytest.approx((0 + 0.5) / 2)
        probs, labels = random_case(rng, 100, 7)
        onehot = np.eye(7)[labels]
        assert metrics.brier_score(probs, labels) == pytest.approx(np.mean(((probs - onehot) ** 2).sum(1)))

    def test_reliability_table(self):
        probs = one_hot_rows([0.6, 0.6, 1.0])
        table = metrics.reliability(probs, np.array([0, 1, 0]), n_bins=10)
        assert table.count.tolist() == [0, 0, 0, 0, 0, 2, 0, 0, 0, 1]
        assert table.accuracy[5] == 0.5 and table.mean_confidence[5] == pytest.approx(0.6)
        assert np.isnan(table.accuracy[0])
        frame = table.to_frame()
        assert list(frame.columns) == ["bin", "lower", "upper", "count", "mean_confidence", "accuracy", "gap"]
        assert frame["upper"].iloc[2] == 0.3

    def test_chance(self):
        assert metrics.chance_level(13) == pytest.approx(0.0769, abs=1e-4)

    @pytest.mark.parametrize("labels", [np.array([0, 5]), np.array([-1, 0]), np.array([0.5, 1.0])])
    def test_bad_labels(self, labels):
        with pytest.raises(InvalidInputError):
            metrics.accuracy(np.full((2, 3), 1 / 3), labels)


class TestLargeN:
    """The blocked, threaded per-row loops (issue 14) give the one-pass values exactly."""

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_confidence_and_correct_equals_argmax(self, rng, dtype):
        probs, labels = random_case(rng, 3000, 6)
        probs = probs.astype(dtype)
        probs[::50] = 1 / 6  # ties everywhere in the row
        probs[7, [1, 4]] = probs[7].max() + 0.1  # a tie at the maximum between two classes
        conf, correct = metrics.confidence_and_correct(probs, labels)
        pred = probs.argmax(axis=1)
        assert np.array_equal(conf, probs[np.arange(3000), pred]) and conf.dtype == dtype
        assert np.array_equal(correct, pred == labels)
        clean = probs[60:100]  # no ties: the fast path
        c2, ok2 = metrics.confidence_and_correct(clean, labels[60:100])
        assert np.array_equal(ok2, clean.argmax(axis=1) == labels[60:100])
        nan = probs[:30].copy()
        nan[3, 2] = np.nan
        _, ok3 = metrics.confidence_and_correct(nan, labels[:30])
        assert np.array_equal(ok3, nan.argmax(axis=1) == labels[:30])

    def test_ece_and_reliability_do_not_depend_on_blocks_or_threads(self, rng, monkeypatch):
        from spbench.system import parallel

        probs, labels = random_case(rng, 5000, 13)
        probs = probs.astype(np.float32)
        probs[::9] = np.float32(1 / 13)
        one = (metrics.expected_calibration_error(probs, labels), metrics.reliability(probs, labels))
        monkeypatch.setattr(metrics, "ROW_BLOCK", 333)
        for threads in (1, 3):
            monkeypatch.setattr(parallel, "n_threads", lambda threads=threads: threads)
            ece, table = metrics.expected_calibration_error(probs, labels), metrics.reliability(probs, labels)
            assert ece == one[0]
            assert np.array_equal(table.mean_confidence, one[1].mean_confidence, equal_nan=True)
            assert np.array_equal(table.accuracy, one[1].accuracy, equal_nan=True)
        # and against the plain per-bin loop of the definition
        conf = probs.max(axis=1).astype(np.float64)
        ok = probs.argmax(axis=1) == labels
        bins = [reference_bin(c, 10, np.float32) - 1 for c in probs.max(axis=1)]
        bins = np.array(bins)
        ref = sum(abs(ok[bins == b].sum() - conf[bins == b].sum()) for b in range(10)) / len(labels)
        assert one[0] == pytest.approx(ref, abs=1e-12)
