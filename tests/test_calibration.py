"""Tests for spbench.scoring.calibration: TS, DC, DAC, validation and JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import check_grad

from spbench.errors import InvalidInputError, SpbenchError
from spbench.scoring import calibration as cal
from spbench.scoring.calibration import (
    CALIBRATORS,
    CalibrationNeedsFeaturesError,
    DensityAwareCalibration,
    DirichletCalibration,
    NotFittedError,
    TemperatureScaling,
    base,
    calibrator_from_dict,
    density_aware,
    dirichlet,
    load_calibrator,
    numerics,
    selection,
    temperature,
)
from spbench.scoring.metrics import expected_calibration_error, negative_log_likelihood

# --------------------------------------------------------------------------- helpers


def softmax(z):
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def draw_labels(rng, p):
    """One label per row drawn from the row's distribution (inverse CDF)."""
    return (p.cumsum(axis=1) > rng.random((p.shape[0], 1))).argmax(axis=1)


def make_tempered(rng, n, k, t0, scale=1.5):
    """Labels drawn from softmax(logits); the model reports softmax(logits * t0),
    so the temperature that undoes it is exactly t0."""
    logits = rng.normal(0.0, scale, (n, k))
    labels = draw_labels(rng, softmax(logits))
    return softmax(logits * t0), labels


def plain_nll(q, labels):
    return float(-np.mean(np.log(q[np.arange(len(labels)), labels])))


def make_density_set(rng, n, k=5, d=8, frac_sparse=0.3):
    """Dense cluster: calibrated; sparse outliers (random directions): the
    model's logits are 4x too large there, i.e. overconfident."""
    sparse = rng.random(n) < frac_sparse
    centre = np.zeros(d)
    centre[0] = 1.0
    feats = np.where(sparse[:, None], rng.normal(size=(n, d)), centre + 0.05 * rng.normal(size=(n, d)))
    logits = rng.normal(0.0, 1.5, (n, k))
    labels = draw_labels(rng, softmax(logits))
    probs = softmax(logits * np.where(sparse, 4.0, 1.0)[:, None])
    return probs, labels, feats, sparse


# --------------------------------------------------------------------------- registry


def test_registry_and_feature_flags():
    assert CALIBRATORS == {
        "temperature": TemperatureScaling,
        "dirichlet": DirichletCalibration,
        "density_aware": DensityAwareCalibration,
    }
    assert [c.needs_features for c in CALIBRATORS.values()] == [False, False, True]
    for name, cls in CALIBRATORS.items():
        assert cls.name == name


# --------------------------------------------------------------------------- temperature scaling


@pytest.mark.parametrize("t0", [0.5, 2.5])
def test_ts_recovers_known_temperature(t0):
    rng = np.random.default_rng(7)
    probs, labels = make_tempered(rng, 20000, 5, t0)
    ts = TemperatureScaling().fit(probs, labels)
    assert ts.temperature_ == pytest.approx(t0, rel=0.04)
    assert not ts.at_bound_


def test_ts_optimum_matches_fine_grid():
    rng = np.random.default_rng(3)
    probs, labels = make_tempered(rng, 3000, 7, 1.8, scale=2.0)
    ts = TemperatureScaling().fit(probs, labels)
    logp = np.log(probs)

    def nll(t):
        return plain_nll(softmax(logp / t), labels)

    coarse = np.geomspace(0.05, 20.0, 601)  # neighbours 1% apart
    t_coarse = coarse[np.argmin([nll(t) for t in coarse])]
    fine = np.linspace(t_coarse * 0.99, t_coarse * 1.01, 4001)  # step 5e-6 T
    t_fine = fine[np.argmin([nll(t) for t in fine])]
    assert abs(ts.temperature_ - t_fine) < 1e-4
    assert nll(ts.temperature_) <= nll(t_fine) + 1e-12
    assert ts.nll_ == pytest.approx(nll(ts.temperature_), abs=1e-12)


def test_ts_handles_zero_probabilities_and_hits_lower_bound():
    # Confident and always right: NLL keeps falling as T -> 0, so T stops at t_min.
    probs = np.array([[1.0, 0.0, 0.0], [0.0, 0.9, 0.1], [0.2, 0.0, 0.8]])
    labels = np.array([0, 1, 2])
    ts = TemperatureScaling().fit(probs, labels)
    assert ts.at_bound_ and ts.temperature_ == pytest.approx(ts.t_min, rel=1e-6)
    out = ts.transform(probs)
    assert np.isfinite(out).all() and np.allclose(out.sum(axis=1), 1.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 6), st.integers(1, 40), st.integers(0, 2**31 - 1), st.floats(0.3, 3.0))
def test_ts_preserves_argmax_and_simplex(k, n, seed, t0):
    rng = np.random.default_rng(seed)
    probs, labels = make_tempered(rng, n, k, t0)
    ts = TemperatureScaling().fit(probs, labels)
    out = ts.transform(probs)
    assert out.dtype == np.float64 and out.shape == probs.shape
    assert np.allclose(out.sum(axis=1), 1.0, atol=1e-12)
    assert ts.t_min <= ts.temperature_ <= ts.t_max
    # Ties aside, scaling log p by a positive factor keeps the ranking.
    clear = np.sort(probs, axis=1)[:, -1] - np.sort(probs, axis=1)[:, -2] > 1e-9
    assert (out.argmax(axis=1) == probs.argmax(axis=1))[clear].all()


# --------------------------------------------------------------------------- Dirichlet calibration


def make_class_biased(rng, n, k=6):
    """A model over-confident (x2.5) and biased towards class 0: a miscalibration
    one temperature cannot fix but a linear map on log-probs can."""
    logits = rng.normal(0.0, 1.5, (n, k))
    labels = draw_labels(rng, softmax(logits))
    shift = np.linspace(1.5, -1.0, k)
    return softmax(2.5 * logits + shift), labels


def test_dc_reduces_held_out_nll_below_raw_and_ts():
    rng = np.random.default_rng(11)
    probs, labels = make_class_biased(rng, 3000)
    fit, test = slice(0, 1500), slice(1500, None)
    dc = DirichletCalibration().fit(probs[fit], labels[fit])
    ts = TemperatureScaling().fit(probs[fit], labels[fit])
    raw_nll = negative_log_likelihood(probs[test], labels[test])
    ts_nll = negative_log_likelihood(ts.transform(probs[test]), labels[test])
    dc_nll = negative_log_likelihood(dc.transform(probs[test]), labels[test])
    assert dc_nll < ts_nll < raw_nll
    assert dc_nll < raw_nll - 0.2
    assert dc.lambda_ in dc.lambdas and dc.mu_ in dc.mus
    assert len(dc.cv_results_) == len(dc.lambdas) * len(dc.mus)
    best = min(dc.cv_results_, key=lambda r: r["nll"])
    assert (best["lambda"], best["mu"]) == (dc.lambda_, dc.mu_)


def test_dc_unregularised_matches_sklearn_multinomial_logistic_regression():
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(5)
    probs, labels = make_class_biased(rng, 1500, k=4)
    dc = DirichletCalibration(reg_lambda=0.0, reg_mu=0.0).fit(probs, labels)
    assert dc.cv_results_ == [] and dc.converged_
    x = np.log(probs)
    # C = inf is "no penalty" (penalty=None is deprecated since scikit-learn 1.8).
    lr = LogisticRegression(C=np.inf, tol=1e-12, max_iter=20000).fit(x, labels)
    rng_test = np.random.default_rng(6)
    probs_test, _ = make_class_biased(rng_test, 500, k=4)
    assert np.abs(dc.transform(probs_test) - lr.predict_proba(np.log(probs_test))).max() < 1e-3
    assert np.abs(dc.transform(probs) - lr.predict_proba(x)).max() < 1e-3


def test_dc_strong_regularisation_keeps_accuracy():
    rng = np.random.default_rng(8)
    probs, labels = make_tempered(rng, 2000, 8, 2.5)
    dc = DirichletCalibration(reg_lambda=1e9, reg_mu=1e9).fit(probs, labels)
    w = dc.weights_
    assert np.abs(w - np.diag(np.diag(w))).max() < 1e-4  # off-diagonal shrunk away
    assert np.abs(dc.bias_).max() < 1e-4
    out = dc.transform(probs)
    raw_acc = (probs.argmax(1) == labels).mean()
    assert (out.argmax(1) == labels).mean() >= raw_acc - 0.01
    assert (out.argmax(1) == probs.argmax(1)).mean() > 0.97


def test_dc_gradient_matches_finite_differences():
    rng = np.random.default_rng(2)
    probs, labels = make_class_biased(rng, 200, k=4)
    problem = dirichlet._DirichletProblem(np.log(probs), labels, 4)
    penalty = problem._penalty(0.3, 0.2)
    theta = problem.theta_identity + 0.1 * rng.normal(size=problem.theta_identity.size)
    err = check_grad(
        lambda t: problem.objective(t, penalty)[0], lambda t: problem.objective(t, penalty)[1], theta, epsilon=1e-6
    )
    assert err < 1e-5


def test_dc_odir_penalty_by_hand():
    # K = 3: λ/(K(K−1)) Σ_{i≠j} w_ij² + μ/K Σ b_j², diagonal free.
    problem = dirichlet._DirichletProblem(np.zeros((1, 3)), np.array([0]), 3)
    w = np.array([[5.0, 1.0, 2.0], [0.0, 7.0, 3.0], [1.0, 1.0, 9.0]])
    b = np.array([1.0, 2.0, 2.0])
    theta = np.hstack([w, b[:, None]]).ravel()
    penalty = problem._penalty(2.0, 3.0)
    data, _ = problem.objective(theta, np.zeros_like(penalty))
    total, _ = problem.objective(theta, penalty)
    assert total - data == pytest.approx(2.0 / 6 * (1 + 4 + 0 + 9 + 1 + 1) + 3.0 / 3 * (1 + 4 + 4))


def test_dc_absent_class_keeps_model_probability():
    rng = np.random.default_rng(4)
    probs, labels = make_tempered(rng, 1200, 5, 2.0)
    keep = labels != 3
    for dc in (DirichletCalibration(), DirichletCalibration(reg_lambda=0.0, reg_mu=0.0)):
        dc.fit(probs[keep], labels[keep])
        assert dc.absent_classes_ == [3]
        out = dc.transform(probs)
        assert np.isfinite(out).all() and np.allclose(out.sum(axis=1), 1.0)
        np.testing.assert_allclose(out[:, 3], probs[:, 3])  # uncalibratable: kept as given
        picked = probs.argmax(1) == 3
        assert picked.sum() > 50
        assert (out[picked].argmax(1) == 3).mean() > 0.9
    # Only one class seen: nothing to calibrate, identity map.
    dc = DirichletCalibration().fit(probs[labels == 0], labels[labels == 0])
    np.testing.assert_allclose(dc.transform(probs), probs, atol=1e-12)


def test_dc_tiny_fitting_sets_fall_back():
    probs = np.array([[0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.3, 0.3, 0.4]])
    dc = DirichletCalibration().fit(probs, [0, 1, 2])
    assert dc.cv_results_ == []  # 3 samples: no CV, strongest grid values
    assert (dc.lambda_, dc.mu_) == (max(dc.lambdas), max(dc.mus))
    assert np.isfinite(dc.transform(probs)).all()
    rng = np.random.default_rng(0)
    probs7, labels7 = make_tempered(rng, 7, 3, 2.0)
    dc = DirichletCalibration(lambdas=(1.0, 100.0), mus=(1.0,)).fit(probs7, labels7)
    assert len(dc.cv_results_) == 2 and np.isfinite([r["nll"] for r in dc.cv_results_]).all()


def test_stratified_folds_balance_classes():
    labels = np.repeat(np.arange(3), [10, 7, 3])
    folds = selection._stratified_folds(labels, 5, np.random.default_rng(0))
    for c in range(3):
        counts = np.bincount(folds[labels == c], minlength=5)
        assert counts.max() - counts.min() <= 1


# --------------------------------------------------------------------------- density-aware calibration


def test_dac_improves_ece_over_ts_when_error_depends_on_density():
    rng = np.random.default_rng(0)
    pf, yf, ff, _ = make_density_set(rng, 1000)
    pt, yt, ft, sparse = make_density_set(rng, 2000)
    ts = TemperatureScaling().fit(pf, yf)
    dac = DensityAwareCalibration(n_neighbors=20).fit(pf, yf, ff)
    ece_ts = expected_calibration_error(ts.transform(pt), yt)
    ece_dac = expected_calibration_error(dac.transform(pt, ft), yt)
    assert ece_dac < 0.5 * ece_ts
    assert negative_log_likelihood(dac.transform(pt, ft), yt) < negative_log_likelihood(ts.transform(pt), yt)
    temps = dac.temperatures(pt, ft)
    assert np.median(temps[sparse]) > 2.0 * np.median(temps[~sparse])  # far from data: softened
    assert (dac.transform(pt, ft).argmax(1) == pt.argmax(1)).all()  # TS base: argmax kept


def test_dac_needs_features():
    probs, labels = make_tempered(np.random.default_rng(1), 30, 3, 2.0)
    with pytest.raises(CalibrationNeedsFeaturesError, match="needs features") as info:
        DensityAwareCalibration().fit(probs, labels)
    assert isinstance(info.value, SpbenchError) and "must return `features`" in str(info.value)
    dac = DensityAwareCalibration().fit(probs, labels, np.random.default_rng(2).normal(size=(30, 4)))
    with pytest.raises(CalibrationNeedsFeaturesError, match="needs features"):
        dac.transform(probs)


def test_knn_scores_leave_one_out_against_brute_force():
    rng = np.random.default_rng(9)
    ref = numerics._l2_normalise(rng.normal(size=(40, 5)))
    queries = numerics._l2_normalise(rng.normal(size=(7, 5)))
    k = 4
    dist = np.sqrt(((ref[:, None, :] - ref[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(dist, np.inf)  # a point is not its own neighbour
    np.testing.assert_allclose(density_aware._knn_scores(ref, None, k), np.sort(dist, axis=1)[:, k - 1], atol=1e-12)
    dq = np.sqrt(((queries[:, None, :] - ref[None, :, :]) ** 2).sum(-1))
    np.testing.assert_allclose(density_aware._knn_scores(ref, queries, k), np.sort(dq, axis=1)[:, k - 1], atol=1e-12)


def test_dac_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    probs, labels = make_tempered(rng, 100, 4, 2.0)
    logp = np.log(probs)
    scores = rng.random((100, 2))
    theta = np.array([1.3, 0.4, 0.7])
    err = check_grad(
        lambda t: density_aware._dac_objective(t, logp, labels, scores, 1e-2)[0],
        lambda t: density_aware._dac_objective(t, logp, labels, scores, 1e-2)[1],
        theta,
        epsilon=1e-7,
    )
    assert err < 1e-5


def test_dac_small_sets_clip_k_and_never_worse_than_ts_on_fit():
    rng = np.random.default_rng(12)
    probs, labels = make_tempered(rng, 6, 3, 2.0)
    feats = rng.normal(size=(6, 3))
    dac = DensityAwareCalibration(base=None).fit(probs, labels, feats)
    assert dac.n_neighbors_ == 5
    ts = TemperatureScaling().fit(probs, labels)
    assert dac.nll_ <= ts.nll_ + 1e-9
    assert np.isfinite(dac.transform(probs[:2], feats[:2])).all()
    with pytest.raises(InvalidInputError, match="at least 2"):
        DensityAwareCalibration().fit(probs[:1], labels[:1], feats[:1])


def test_dac_base_options():
    with pytest.raises(InvalidInputError, match="unknown base"):
        DensityAwareCalibration(base="density_aware")
    with pytest.raises(InvalidInputError, match="base must be"):
        DensityAwareCalibration(base=DensityAwareCalibration())
    rng = np.random.default_rng(13)
    probs, labels, feats, _ = make_density_set(rng, 300)
    dac = DensityAwareCalibration(base=DirichletCalibration(lambdas=(1e3,), mus=(1.0,)), n_neighbors=10).fit(
        probs, labels, feats
    )
    assert isinstance(dac.base_, DirichletCalibration) and dac.base_ is not dac.base
    assert not dac.base.is_fitted  # the prototype stays unfitted
    assert np.allclose(dac.transform(probs, feats).sum(axis=1), 1.0)


# --------------------------------------------------------------------------- serialisation


def _fitted_all():
    rng = np.random.default_rng(21)
    probs, labels, feats, _ = make_density_set(rng, 300)
    labels = np.where(labels == 4, 0, labels)  # class 4 absent: exercise that state too
    cals = [
        TemperatureScaling(),
        DirichletCalibration(lambdas=(1.0, 1e3), mus=(1.0,), n_folds=3),
        DensityAwareCalibration(n_neighbors=10),
        DensityAwareCalibration(base="dirichlet", n_neighbors=10, use_logits=False),
        DensityAwareCalibration(base=None, n_neighbors=10),
    ]
    return [c.fit(probs, labels, feats if c.needs_features else None) for c in cals]


def test_json_round_trip_gives_identical_transforms(tmp_path):
    fitted = _fitted_all()
    rng = np.random.default_rng(22)
    probs_new, _, feats_new, _ = make_density_set(rng, 50)
    for i, c in enumerate(fitted):
        path = c.save(tmp_path / f"cal{i}.json")
        loaded = load_calibrator(path)
        assert type(loaded) is type(c) and loaded.get_params() == c.get_params()
        f = feats_new if c.needs_features else None
        np.testing.assert_array_equal(loaded.transform(probs_new, f), c.transform(probs_new, f))
        data = json.loads(path.read_text())
        assert data["format"] == cal.CALIBRATOR_FORMAT == "spbench-calibrator/1" and "schema" not in data
        assert data["calibrator"] == c.name
        assert type(c).from_dict(data).to_dict() == c.to_dict()
    assert fitted[1].absent_classes_ == [4] and load_calibrator(tmp_path / "cal1.json").absent_classes_ == [4]


def _as_written_before_the_rename(data):
    """A calibrator dict as files written before spbench-calibrator/1 held it: the id
    under "schema", "spbench.calibrator/1" (a DAC's base calibrator too)."""
    old = {("schema" if key == "format" else key): value for key, value in data.items()}
    old["schema"] = "spbench.calibrator/1"
    if isinstance(old.get("state"), dict) and isinstance(old["state"].get("base"), dict):
        old["state"] = old["state"] | {"base": _as_written_before_the_rename(old["state"]["base"])}
    return old


def test_files_written_before_the_format_rename_still_load(tmp_path):
    fitted = _fitted_all()
    rng = np.random.default_rng(23)
    probs_new, _, feats_new, _ = make_density_set(rng, 30)
    for i, c in enumerate(fitted):
        old = _as_written_before_the_rename(c.to_dict())
        assert "format" not in old and old["schema"] == cal.CALIBRATOR_SCHEMA == "spbench.calibrator/1"
        path = tmp_path / f"old{i}.json"
        path.write_text(json.dumps(old))
        loaded = load_calibrator(path)
        f = feats_new if c.needs_features else None
        np.testing.assert_array_equal(loaded.transform(probs_new, f), c.transform(probs_new, f))
        # saved again, it is written in the new format
        assert loaded.to_dict() == c.to_dict() and loaded.to_dict()["format"] == "spbench-calibrator/1"


@pytest.mark.parametrize(
    ("key", "value"),
    [("format", "spbench-calibrator/2"), ("format", "spbench.calibrator/0"), ("schema", "spbench.calibrator/2")],
)
def test_an_unknown_calibrator_format_is_refused_with_the_expected_ids(tmp_path, key, value):
    path = tmp_path / "future.json"
    path.write_text(json.dumps({key: value, "calibrator": "temperature", "params": {}}))
    with pytest.raises(InvalidInputError) as info:
        load_calibrator(path)
    message = str(info.value)
    assert message.startswith(f"{path}: unknown calibrator {key} {value!r}")
    assert "\"format\": 'spbench-calibrator/1'" in message and "\"schema\": 'spbench.calibrator/1'" in message


def test_a_calibrator_name_registered_twice_is_refused():
    class Twin(TemperatureScaling):
        name = "temperature"

    with pytest.raises(ValueError, match="'temperature' is empty or taken by"):
        base.register_calibrator(Twin)
    assert CALIBRATORS["temperature"] is TemperatureScaling
    base.register_calibrator(TemperatureScaling)  # the same class again: a no-op
    assert list(CALIBRATORS) == ["temperature", "dirichlet", "density_aware"]


def test_unfitted_calibrators_refuse_transform_and_save(tmp_path):
    probs = np.full((2, 3), 1 / 3)
    for cls in CALIBRATORS.values():
        c = cls()
        with pytest.raises(NotFittedError, match="before fit"):
            c.transform(probs, np.zeros((2, 2)))
        with pytest.raises(NotFittedError):
            c.save(tmp_path / "x.json")
        # Unfitted dicts still round-trip (params only).
        assert calibrator_from_dict(c.to_dict()).get_params() == c.get_params()


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(InvalidInputError, match="not found"):
        load_calibrator(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InvalidInputError, match="bad.json"):
        load_calibrator(bad)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": cal.CALIBRATOR_FORMAT, "calibrator": "isotonic", "params": {}}))
    with pytest.raises(InvalidInputError, match="unknown calibrator 'isotonic'"):
        load_calibrator(other)
    broken = tmp_path / "broken.json"
    broken.write_text(
        json.dumps({"calibrator": "temperature", "params": {}, "state": {"temperature": -1, "n_classes": 3}})
    )
    with pytest.raises(InvalidInputError, match="broken.json: malformed temperature"):
        load_calibrator(broken)
    with pytest.raises(InvalidInputError, match="expected DirichletCalibration"):
        DirichletCalibration.from_dict(TemperatureScaling().to_dict())
    dac = _fitted_all()[2].to_dict()
    dac["state"]["reference_features"]["shape"][0] += 1
    with pytest.raises(InvalidInputError, match="malformed density_aware.*base64 data holds"):
        calibrator_from_dict(dac)


# --------------------------------------------------------------------------- input validation


GOOD = np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5]])


@pytest.mark.parametrize(
    "probs, match",
    [
        (np.array([[0.5, np.nan, 0.5], [0.2, 0.3, 0.5]]), "NaN or Inf"),
        (np.array([[0.5, np.inf, 0.5], [0.2, 0.3, 0.5]]), "NaN or Inf"),
        (np.array([[1.2, -0.2, 0.0], [0.2, 0.3, 0.5]]), "negative"),
        (np.array([[0.5, 0.5, 0.1], [0.2, 0.3, 0.5]]), r"do not sum to 1.*row 0 sums to 1\.1"),
        (np.array([0.2, 0.3, 0.5]), "2-D"),
        (np.ones((2, 1)), "at least 2 classes"),
        (np.zeros((0, 3)), "at least one sample"),
        (np.array([["a", "b"]]), "numeric"),
    ],
)
def test_invalid_probs_rejected(probs, match):
    with pytest.raises(InvalidInputError, match=match):
        TemperatureScaling().fit(probs, np.zeros(len(probs), dtype=int))


def test_row_sum_tolerance_is_1e4():
    ok = GOOD + np.array([[5e-5, 0, 0], [0, 0, -5e-5]])
    TemperatureScaling().fit(ok, [0, 2])
    with pytest.raises(InvalidInputError, match="rows '1'"):
        TemperatureScaling().fit(GOOD + np.array([[0, 0, 0], [0, 0, 3e-4]]), [0, 2])


@pytest.mark.parametrize(
    "labels, match",
    [
        ([0, 3], r"outside \[0, 3\)"),
        ([0, -1], "outside"),
        ([0], "expected 2 labels"),
        ([[0, 1]], "1-D"),
        ([0.0, 1.5], "not whole numbers"),
        (["a", "b"], "integer class indices"),
    ],
)
def test_invalid_labels_rejected(labels, match):
    with pytest.raises(InvalidInputError, match=match):
        DirichletCalibration().fit(GOOD, labels)


def test_float_whole_labels_accepted():
    TemperatureScaling().fit(GOOD, np.array([0.0, 2.0]))


def test_invalid_features_and_shape_mismatch_rejected():
    rng = np.random.default_rng(0)
    probs, labels = make_tempered(rng, 20, 3, 2.0)
    feats = rng.normal(size=(20, 4))
    with pytest.raises(InvalidInputError, match="expected 20 rows"):
        DensityAwareCalibration().fit(probs, labels, feats[:19])
    with pytest.raises(InvalidInputError, match="reshape"):
        DensityAwareCalibration().fit(probs, labels, feats[:, 0])
    bad = feats.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InvalidInputError, match="rows '3'.*NaN"):
        DensityAwareCalibration().fit(probs, labels, bad)
    dac = DensityAwareCalibration().fit(probs, labels, feats)
    with pytest.raises(InvalidInputError, match="4-dimensional features, found 5"):
        dac.transform(probs, rng.normal(size=(20, 5)))
    ts = TemperatureScaling().fit(probs, labels)
    with pytest.raises(InvalidInputError, match="fitted with 3 classes, found 4"):
        ts.transform(np.full((2, 4), 0.25))


def test_constructor_arguments_validated():
    with pytest.raises(InvalidInputError):
        TemperatureScaling(t_min=2.0, t_max=1.0)
    with pytest.raises(InvalidInputError):
        DirichletCalibration(reg_lambda=-1.0)
    with pytest.raises(InvalidInputError):
        DirichletCalibration(lambdas=())
    with pytest.raises(InvalidInputError):
        DirichletCalibration(n_folds=1)
    with pytest.raises(InvalidInputError):
        DensityAwareCalibration(n_neighbors=0)


@settings(max_examples=12, deadline=None)
@given(st.integers(2, 5), st.integers(2, 30), st.integers(0, 2**31 - 1), st.sampled_from(sorted(CALIBRATORS)))
def test_any_calibrator_returns_finite_simplex_rows(k, n, seed, name):
    """Robustness: sparse probabilities (exact zeros), arbitrary labels, tiny sets."""
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.full(k, 0.3), size=n)
    probs[probs < 0.05] = 0.0
    probs[probs.sum(axis=1) == 0, 0] = 1.0
    probs /= probs.sum(axis=1, keepdims=True)
    labels = rng.integers(0, k, n)
    feats = rng.normal(size=(n, 3))
    c = CALIBRATORS[name]().fit(probs, labels, feats)
    out = c.transform(probs, feats)
    assert out.shape == probs.shape and np.isfinite(out).all() and (out >= 0).all()
    np.testing.assert_allclose(out.sum(axis=1), 1.0, atol=1e-9)


def test_dac_fit_transform_scores_fitting_rows_leave_one_out():
    from spbench.scoring.calibration import DensityAwareCalibration

    rng = np.random.default_rng(7)
    n, k = 300, 5
    feats = rng.normal(size=(n, 8))
    logits = rng.normal(size=(n, k)) * 3
    probs = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    labels = rng.integers(0, k, n)
    dac = DensityAwareCalibration(n_neighbors=10, base=None)
    loo = dac.fit_transform(probs, labels, features=feats)
    # the fitted temperatures on leave-one-out scores reproduce the fit's own objective
    nll = -np.mean(np.log(np.clip(loo[np.arange(n), labels], 1e-12, None)))
    assert nll == pytest.approx(dac.nll_, abs=1e-6)
    # and differ from transform(), where each row is its own nearest neighbour
    assert np.abs(loo - dac.transform(probs, features=feats)).max() > 1e-3
    np.testing.assert_allclose(loo.sum(axis=1), 1.0, atol=1e-9)


# --------------------------------------------------------------------------- large fitting sets (issue 14)
# Above a size threshold the searches take cheaper routes; below it nothing
# changes.  The thresholds are lowered here so the large-N paths run on small data.


def test_nll_rows_flat_indexing_matches_two_array_indexing():
    rng = np.random.default_rng(0)
    z = rng.normal(size=(500, 7)) * 5
    z[::4, 3] = z[::4, 1]  # ties at the maximum
    y = rng.integers(0, 7, 500)
    nll, q = numerics._nll_rows(z, y)
    rows = np.arange(500)
    top = z.argmax(axis=1)
    m = z[rows, top]
    e = np.exp(z - m[:, None])
    e[rows, top] = 0.0
    rest = e.sum(axis=1)
    e[rows, top] = 1.0
    assert np.array_equal(nll, (m - z[rows, y]) + np.log1p(rest))
    assert np.array_equal(q, e / (1.0 + rest)[:, None])
    assert np.array_equal(numerics._nll_rows(np.asfortranarray(z), y, with_probs=False)[0], nll)


@pytest.mark.parametrize("t0, scale", [(2.5, 1.5), (0.3, 2.0), (6.0, 0.5)])
def test_ts_newton_search_finds_the_grid_and_brent_optimum(monkeypatch, t0, scale):
    rng = np.random.default_rng(int(t0 * 10))
    probs, labels = make_tempered(rng, 4000, 6, t0, scale)
    exact = TemperatureScaling().fit(probs, labels)
    monkeypatch.setattr(temperature, "TS_NEWTON_MIN_ROWS", 1000)
    newton = TemperatureScaling().fit(probs, labels)
    # Brent stops at ~1e-8 relative in log T; Newton at 1e-11 in 1/T
    assert abs(newton.temperature_ - exact.temperature_) < 1e-6 * exact.temperature_
    assert newton.nll_ <= exact.nll_ + 1e-12
    # and it is the minimum: a fine grid around it finds nothing lower
    logp = np.log(probs)
    grid = newton.temperature_ * (1 + np.linspace(-1e-3, 1e-3, 41))
    values = [np.mean(numerics._nll_rows(logp / t, labels)[0]) for t in grid]
    assert min(values) >= newton.nll_ - 1e-12


def test_ts_newton_search_stops_at_the_bounds(monkeypatch):
    monkeypatch.setattr(temperature, "TS_NEWTON_MIN_ROWS", 10)
    rng = np.random.default_rng(3)
    probs = softmax(rng.normal(size=(200, 4)) * 3)
    labels = probs.argmax(axis=1)  # always right: the NLL falls as T -> 0
    assert TemperatureScaling().fit(probs, labels).temperature_ == 1e-2
    uniform = np.full((300, 3), 1 / 3)
    uniform[:, 0] += 1e-3
    uniform /= uniform.sum(axis=1, keepdims=True)
    labels = rng.integers(1, 3, 300)  # the top class is never right: NLL falls as T grows
    assert TemperatureScaling(t_max=50.0).fit(uniform, labels).temperature_ == 50.0


def test_stratified_subsample_keeps_every_class_in_proportion():
    rng = np.random.default_rng(4)
    labels = np.concatenate([np.zeros(9000, int), np.ones(990, int), np.full(10, 2)])
    sub = selection._stratified_subsample(labels, 1000, np.random.default_rng(0))
    counts = np.bincount(labels[sub], minlength=3)
    assert counts.tolist() == [900, 99, 1]
    assert np.all(np.diff(sub) > 0)
    again = selection._stratified_subsample(labels, 1000, np.random.default_rng(0))
    assert np.array_equal(sub, again)
    del rng


def test_blocked_dirichlet_objective_equals_the_plain_one(monkeypatch):
    monkeypatch.setattr(dirichlet, "_ROW_BLOCK", 128)
    rng = np.random.default_rng(9)
    probs, labels = make_class_biased(rng, 1000, k=5)
    plain = dirichlet._DirichletProblem(np.log(probs), labels, 5)
    blocked = dirichlet._DirichletProblem(np.log(probs), labels, 5, blocked=True)
    penalty = plain._penalty(10.0, 1.0)
    theta = plain.theta_identity + 0.05 * rng.normal(size=plain.theta_identity.size)
    (la, ga), (lb, gb) = plain.objective(theta, penalty), blocked.objective(theta, penalty)
    assert abs(la - lb) < 1e-13 and np.abs(ga - gb).max() < 1e-13


def test_dc_large_fitting_set_searches_a_subsample_and_refits_on_all_rows(monkeypatch):
    rng = np.random.default_rng(12)
    probs, labels = make_class_biased(rng, 6000)
    fit, test = slice(0, 4000), slice(4000, None)
    full = DirichletCalibration().fit(probs[fit], labels[fit])  # CV on all 4000 rows (unchanged path)
    monkeypatch.setattr(dirichlet, "CV_MAX_SAMPLES", 1000)
    monkeypatch.setattr(dirichlet, "_ROW_BLOCK", 512)
    large = DirichletCalibration().fit(probs[fit], labels[fit])
    assert 1000 <= large.cv_samples_ <= 1000 + large.n_classes_ and full.cv_samples_ == 4000
    assert large.lambda_ in large.lambdas and large.mu_ in large.mus and large.converged_
    # the refit is the full-data optimum at the selected (λ, μ): same as the plain fit from the identity
    x = np.log(probs[fit])
    w, b, _, _ = dirichlet._fit_dirichlet_present(
        x, labels[fit], large.n_classes_, large.lambda_, large.mu_, tight=True, max_iter=2000
    )
    reference = dirichlet._dirichlet_apply(probs[test], w, b, np.array([], dtype=np.int64))
    assert np.abs(large.transform(probs[test]) - reference).max() < 1e-6
    # and the subsample's choice costs (almost) nothing on held-out data
    nll = {
        name: negative_log_likelihood(c.transform(probs[test]), labels[test])
        for name, c in (("full", full), ("large", large))
    }
    assert nll["large"] < nll["full"] + 0.01
    assert nll["large"] < negative_log_likelihood(probs[test], labels[test]) - 0.2


def test_dc_large_path_with_an_absent_class(monkeypatch):
    monkeypatch.setattr(dirichlet, "CV_MAX_SAMPLES", 500)
    rng = np.random.default_rng(13)
    probs, labels = make_class_biased(rng, 3000, k=6)
    keep = labels != 2
    dc = DirichletCalibration().fit(probs[keep], labels[keep])
    assert dc.absent_classes_ == [2]
    out = dc.transform(probs)
    assert np.allclose(out.sum(axis=1), 1.0) and np.array_equal(out[:, 2], probs[:, 2])


def test_transforms_by_row_blocks_equal_one_piece(monkeypatch):
    rng = np.random.default_rng(14)
    probs, labels = make_class_biased(rng, 1500, k=5)
    ts = TemperatureScaling().fit(probs, labels)
    dc = DirichletCalibration(reg_lambda=1.0, reg_mu=1.0).fit(probs, labels)
    whole = ts.transform(probs), dc.transform(probs)
    monkeypatch.setattr(numerics, "TRANSFORM_BLOCK", 100)
    assert np.array_equal(ts.transform(probs), whole[0])  # element-wise and row-wise: bit for bit
    assert np.abs(dc.transform(probs) - whole[1]).max() < 1e-14  # a matrix product per block
