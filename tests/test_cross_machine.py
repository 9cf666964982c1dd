"""Scores do not depend on the CPU: the fitted calibrators reach their minimum to rounding level
and exact ties stay ties, so a submission scored on one machine re-scores on another.

Found on an AMD EPYC (OpenBLAS picks its Zen kernels) re-scoring the committed submissions made
on another CPU: Dirichlet's selected μ flipped on a constant model (held-out NLLs equal to the
last bit, broken by rounding), and DC / DAC numbers differed in the 7th digit (L-BFGS stops at
its tolerance, and where depends on the BLAS).  ``OPENBLAS_CORETYPE`` forces another kernel
family on the same machine, which reproduces the failure without a second machine.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spbench.scoring import calibration as cal
from spbench.scoring.calibration import density_aware, dirichlet, numerics, selection
from spbench.scoring.score import snap_top_ties

ROOT = Path(__file__).resolve().parents[1]


def _problem(seed: int = 0, n: int = 300, k: int = 6):
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, k, n)
    logits = rng.normal(size=(n, k)) + 2.0 * np.eye(k)[labels]
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    return dirichlet._DirichletProblem(np.log(probs), labels, k)


@pytest.mark.parametrize("lam,mu", [(1e-2, 1e-2), (1.0, 1.0), (1e3, 1e2)])
def test_dirichlet_fit_reaches_the_same_minimum_from_different_starts(lam, mu):
    """L-BFGS alone stops where its tolerances say, which depends on the path (start point,
    rounding); with the Newton polish two different starts give the same parameters to ~1e-12."""
    problem = _problem()
    a, _ = problem.fit(lam, mu, tight=True)
    start = problem.theta_identity + np.random.default_rng(1).normal(scale=0.3, size=problem.theta_identity.shape)
    b, _ = problem.fit(lam, mu, start, tight=True)
    assert np.max(np.abs(a - b)) < 1e-10
    penalty = problem._penalty(lam, mu)
    _, grad = problem.objective(a, penalty)
    assert np.max(np.abs(grad)) < 1e-12  # a stationary point to rounding level, not to gtol


def test_polish_improves_on_a_loose_lbfgs_solution():
    problem = _problem(seed=3)
    penalty = problem._penalty(1.0, 1.0)
    loose, _ = problem.fit(1.0, 1.0, tight=False)  # no polish on search fits
    polished = problem._polish(loose, penalty)
    assert np.max(np.abs(problem.objective(polished, penalty)[1])) < 1e-3 * np.max(
        np.abs(problem.objective(loose, penalty)[1])
    )


def test_exact_ties_in_the_search_go_to_the_strongest_regularisation():
    """A constant model: every (λ, μ) gives the same held-out NLL; the first grid point (the
    strongest regularisation) must win whatever the rounding, as the docstring says."""
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(5), 20)
    rng.shuffle(labels)
    probs = np.full((100, 5), 0.2)
    fitted = cal.DirichletCalibration().fit(probs, labels)
    grid = fitted._grid()
    assert (fitted.lambda_, fitted.mu_) == grid[0]
    nlls = [r["nll"] for r in fitted.cv_results_]
    assert max(nlls) - min(nlls) < 1e-9  # the case is a real tie
    # the rule itself: a rounding-level "minimum" later in the grid does not win; a real one does
    assert selection.first_near_minimum(np.array([2.5 + 1e-15, 2.5, 3.0])) == 0
    assert selection.first_near_minimum(np.array([2.5 + 1e-3, 2.5, 3.0])) == 1


def test_dac_fit_is_a_stationary_point_to_rounding_level():
    rng = np.random.default_rng(2)
    n, k = 200, 5
    labels = rng.integers(0, k, n)
    logits = rng.normal(size=(n, k)) + 1.5 * np.eye(k)[labels]
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    feats = rng.normal(size=(n, 8)) + labels[:, None] * 0.1
    fitted = cal.DensityAwareCalibration().fit(probs, labels, feats)
    theta = np.concatenate([[fitted.intercept_], fitted.weights_])
    logp = numerics._log_probs(probs)
    scores = fitted._scores(None, None)
    _, grad = density_aware._dac_objective(theta, logp, labels, scores, fitted.t_floor)
    free = theta[1:] > 0  # weights at their lower bound 0 may keep a positive gradient
    assert abs(grad[0]) < 1e-12
    assert np.all(np.abs(grad[1:][free]) < 1e-12)


def test_snap_top_ties_breaks_rounding_level_ties_towards_the_lowest_index():
    probs = np.array(
        [
            [0.25, 0.375, 0.375 + 1e-16, 0.0],  # tie in exact arithmetic, rounding favours index 2
            [0.5, 0.25, 0.25, 0.0],  # no tie at the top: unchanged
            [0.4, 0.4 - 1e-9, 0.2, 0.0],  # a real (if small) difference: unchanged
        ]
    )
    before = probs.copy()
    out = snap_top_ties(probs)
    assert out is probs
    assert np.argmax(out, axis=1).tolist() == [1, 0, 0]
    assert np.array_equal(out.max(axis=1), before.max(axis=1))  # confidence kept
    assert np.array_equal(out[1:], before[1:])


# The committed entries under every OpenBLAS kernel family, validated and built with the cache off:
# tests/test_verification.py::test_the_committed_leaderboard_validates_and_builds_under_every_kernel (slow).


def test_temperature_fit_does_not_move_with_rounding_level_input_changes():
    """Brent compares NLL values, which pin a minimum down only to ~sqrt(eps): a 1e-13 change of the inputs
    (another CPU's BLAS upstream) moved the fitted temperature by ~1e-8.  The Newton polish on the NLL's
    derivative lands on its root to rounding level (issue 20: the drift that refused grasp-yolo/seed1)."""
    from spbench.scoring.calibration.temperature import _fit_temperature

    rng = np.random.default_rng(4)
    n, k = 136, 13
    labels = rng.integers(0, k, n)
    logits = rng.normal(size=(n, k)) + 1.5 * np.eye(k)[labels]
    logp = logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))
    t, _ = _fit_temperature(logp, labels, 1e-2, 1e2)
    nudged, _ = _fit_temperature(logp * (1 + 1e-13), labels, 1e-2, 1e2)
    assert abs(t - nudged) < 1e-11 * t
    # and it is a stationary point: the NLL's derivative in u = 1/T vanishes to rounding level
    u = 1.0 / t
    z = logp * u
    q = np.exp(z - z.max(axis=1, keepdims=True))
    q /= q.sum(axis=1, keepdims=True)
    derivative = np.mean((q * logp).sum(axis=1) - logp[np.arange(n), labels])
    assert abs(derivative) < 1e-10  # Brent alone: 4.9e-9 here
