"""Density-aware calibration (DAC, Tomani et al. 2023): a sample-wise
temperature from k-nearest-neighbour distances of the model's features to the
fitting set's, followed by a base calibrator; bounded L-BFGS, then Newton
steps (:func:`_polish_bounded`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from spbench.errors import InvalidInputError
from spbench.scoring.calibration.base import (
    CALIBRATORS,
    CalibrationNeedsFeaturesError,
    Calibrator,
    JsonDict,
    _fitted,
    calibrator_from_dict,
    register_calibrator,
)
from spbench.scoring.calibration.numerics import (
    FloatArray,
    IntArray,
    _as_float32_values,
    _float_list,
    _l2_normalise,
    _log_probs,
    _nll_rows,
    _pack_float32,
    _softmax_rows,
    _unpack_float32,
)
from spbench.scoring.calibration.temperature import _fit_temperature
from spbench.validation import check_features, check_labels, check_probs


def _knn_scores(reference: FloatArray, queries: FloatArray | None, k: int) -> FloatArray:
    """Distance (Euclidean, on L2-normalised vectors, so in [0, 2]) from each
    query to its k-th nearest reference vector.  ``queries=None`` scores the
    reference set itself leaving each point out (a point is not its own
    neighbour)."""
    from sklearn.neighbors import NearestNeighbors  # lazy: sklearn.neighbors takes seconds to import; only DAC needs it

    nn = NearestNeighbors(n_neighbors=k).fit(reference)
    dist, _ = nn.kneighbors(queries, n_neighbors=k)
    kth: FloatArray = dist[:, -1]
    return kth


#: An objective for :func:`_polish_bounded`: ``fun(theta, *args) -> (loss, gradient)``.
_Objective = Callable[..., tuple[float, FloatArray]]


def _polish_bounded(
    fun: _Objective, theta: FloatArray, bounds: Sequence[tuple[float, float]], args: tuple[object, ...], steps: int = 4
) -> FloatArray:
    """Newton steps on the free coordinates after bounded L-BFGS (Hessian by central
    differences of the analytic gradient; a few parameters only).  Like
    :meth:`_DirichletProblem._polish`: the same minimum to rounding level whatever CPU's BLAS
    ran the search.  A coordinate at a bound with the gradient pushing outwards stays there; a
    step that does not lower both the objective and the free gradient is refused."""
    lo = np.array([b[0] for b in bounds], dtype=np.float64)
    hi = np.array([b[1] for b in bounds], dtype=np.float64)
    theta = np.clip(np.asarray(theta, dtype=np.float64), lo, hi)
    loss, grad = fun(theta, *args)
    for _ in range(steps):
        free = np.flatnonzero(~(((theta <= lo) & (grad > 0)) | ((theta >= hi) & (grad < 0))))
        if free.size == 0 or not np.all(np.isfinite(grad)) or float(np.max(np.abs(grad[free]))) < 1e-15:
            break
        hess = np.empty((free.size, free.size))
        for col, i in enumerate(free):
            eps = 1e-6 * max(1.0, abs(float(theta[i])))
            up, down = theta.copy(), theta.copy()
            up[i] += eps
            down[i] -= eps
            hess[:, col] = (fun(up, *args)[1][free] - fun(down, *args)[1][free]) / (2.0 * eps)
        hess = 0.5 * (hess + hess.T)
        try:
            step = np.linalg.solve(hess, grad[free])
        except np.linalg.LinAlgError:
            break
        candidate = theta.copy()
        candidate[free] -= step
        candidate = np.clip(candidate, lo, hi)
        new_loss, new_grad = fun(candidate, *args)
        if not (np.isfinite(new_loss) and new_loss <= loss + 1e-15 * abs(loss)):
            break
        if float(np.max(np.abs(new_grad[free]))) >= float(np.max(np.abs(grad[free]))):
            break
        theta, loss, grad = candidate, new_loss, new_grad
    return theta


def _dac_objective(
    theta: FloatArray, logp: FloatArray, labels: IntArray, scores: FloatArray, t_floor: float
) -> tuple[float, FloatArray]:
    """Mean NLL of ``softmax(logp / T)`` with ``T = max(w0 + scores @ w, t_floor)``
    and its analytic gradient in ``theta = (w0, w)``."""
    n = logp.shape[0]
    t_raw = theta[0] + scores @ theta[1:]
    t = np.maximum(t_raw, t_floor)
    nll, q = _nll_rows(logp / t[:, None], labels)
    loss = float(np.mean(nll))
    # d loss_i / d T_i = -(q_i · x_i - x_{i,y}) / T_i²
    d_t = -((q * logp).sum(axis=1) - logp[np.arange(n), labels]) / (t * t) / n
    d_t = np.where(t_raw > t_floor, d_t, 0.0)
    return loss, np.concatenate([[d_t.sum()], scores.T @ d_t])


@register_calibrator
class DensityAwareCalibration(Calibrator):
    """Density-aware calibration (Tomani et al. 2023, ICML), sample-wise temperature.

    Formulation (following the paper and its reference implementation):

    - Density scores ``s_j(x)``: the distance from the sample to its k-th
      nearest neighbour among the fitting samples, on L2-normalised vectors,
      computed in each "layer" the model exposes: its ``features`` (N, D) and,
      with ``use_logits=True`` (the paper scores the logit layer too), the
      row-centred log-probabilities (= centred logits).  On the fitting set a
      sample is left out of its own neighbours.  The paper uses the training
      set as reference; the protocol only allows the seen validation split,
      so the reference set is the fitting set (stored in the JSON as float32
      base64; fitting uses the same float32-rounded values).
    - Temperature ``T(x) = w0 + Σ_j w_j s_j(x)`` with ``w_j ≥ 0`` (a sample far
      from the fitting data gets a higher temperature, i.e. lower confidence),
      floored at ``t_floor``; ``w0 ∈ [-100, 100]``, ``w_j ∈ [0, 1e4]`` as in
      the reference code.  Fitted by bounded L-BFGS (analytic gradient) on the
      mean NLL, started at ``w = 0`` and ``w0`` = the plain TS temperature, so
      the fit is never worse than TS on the fitting data.  (The reference code
      offers NLL or MSE; NLL is used here, as for TS and DC.)
    - Combination: as in the paper, the logits are rescaled first
      (``softmax(log p / T(x))``), then the ``base`` calibrator
      (``"temperature"`` by default, ``"dirichlet"``, an unfitted calibrator
      instance, or ``None``) is fitted on the rescaled fitting outputs and
      applied after the rescaling.

    Without features, ``fit`` / ``transform`` raise
    :class:`CalibrationNeedsFeaturesError`.

    Fitted attributes: ``intercept_`` (w0), ``weights_`` (one per score:
    features, then logits), ``n_neighbors_`` (k used: ``n_neighbors`` clipped
    to N − 1), ``base_`` (fitted base or None), ``n_classes_``,
    ``n_features_``.
    """

    name = "density_aware"
    needs_features = True

    def __init__(
        self,
        base: str | Calibrator | None = "temperature",
        n_neighbors: int = 50,
        *,
        use_logits: bool = True,
        t_floor: float = 1e-2,
        max_iter: int = 1000,
    ):
        if isinstance(base, str):
            if base not in CALIBRATORS or CALIBRATORS[base].needs_features:
                choices = sorted(n for n, c in CALIBRATORS.items() if not c.needs_features)
                raise InvalidInputError(
                    f"DensityAwareCalibration: unknown base calibrator {base!r}; expected one of {choices} or None"
                )
            base = CALIBRATORS[base]()
        elif base is not None and (not isinstance(base, Calibrator) or base.needs_features):
            raise InvalidInputError(
                "DensityAwareCalibration: base must be 'temperature', 'dirichlet', None or a "
                f"calibrator that needs no features, found {base!r}"
            )
        if int(n_neighbors) < 1:
            raise InvalidInputError(f"DensityAwareCalibration: n_neighbors must be >= 1, found {n_neighbors}")
        if not (t_floor > 0 and math.isfinite(t_floor)):
            raise InvalidInputError(f"DensityAwareCalibration: t_floor must be > 0, found {t_floor}")
        self.base = base
        self.n_neighbors = int(n_neighbors)
        self.use_logits = bool(use_logits)
        self.t_floor = float(t_floor)
        self.max_iter = int(max_iter)
        self.intercept_: float | None = None
        self.weights_: FloatArray | None = None
        self.n_neighbors_: int | None = None
        self.n_features_: int | None = None
        self.base_: Calibrator | None = None
        self.nll_: float | None = None
        self._ref_features: FloatArray | None = None
        self._ref_logits: FloatArray | None = None
        self.n_classes_ = None

    def get_params(self) -> JsonDict:
        base = None
        if self.base is not None:
            base = {"calibrator": self.base.name, "params": self.base.get_params()}
        return {
            "base": base,
            "n_neighbors": self.n_neighbors,
            "use_logits": self.use_logits,
            "t_floor": self.t_floor,
            "max_iter": self.max_iter,
        }

    def _needs(self, features: ArrayLike | None, action: str) -> ArrayLike:
        """``features``, or :class:`CalibrationNeedsFeaturesError` when there are none."""
        if features is None:
            raise CalibrationNeedsFeaturesError(
                f"density_aware calibration needs features: {action} was called without them. "
                "The model must return `features` (a Parquet list column or an .npy beside the "
                "predictions, in row order); otherwise density_aware is reported as n/a"
            )
        return features

    @staticmethod
    def _centred(logp: FloatArray) -> FloatArray:
        return _l2_normalise(logp - logp.mean(axis=1, keepdims=True))

    def _scores(self, feats: FloatArray | None, logp: FloatArray | None) -> FloatArray:
        """(N, m) density scores; ``None`` inputs = leave-one-out on the fitting set."""
        k = _fitted(self.n_neighbors_)
        cols = [_knn_scores(_fitted(self._ref_features), None if feats is None else _l2_normalise(feats), k)]
        if self.use_logits:
            cols.append(_knn_scores(_fitted(self._ref_logits), None if logp is None else self._centred(logp), k))
        return np.stack(cols, axis=1)

    def fit(self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None) -> DensityAwareCalibration:
        """Fit on ``probs`` (N, K), ``labels`` (N,) and the model's ``features`` (N, D)."""
        feats = self._needs(features, "fit")
        p = check_probs(probs, name="probs (fit)")
        n, k = p.shape
        y = check_labels(labels, n, k)
        f = check_features(feats, n, name="features (fit)")
        if n < 2:
            raise InvalidInputError(
                f"density_aware calibration needs at least 2 fitting samples (k-nearest neighbours "
                f"leave each sample out), found {n}"
            )
        with threadpool_limits(limits=1, user_api="blas"):  # small matrices: see DirichletCalibration.fit
            self._fit(p, y, f)
        return self

    def _fit(self, p: FloatArray, y: IntArray, f: FloatArray) -> None:
        n, k = p.shape
        logp = _log_probs(p)
        # The reference set is stored in the JSON as float32; use the same
        # rounded values here so a loaded calibrator transforms identically.
        self._ref_features = _as_float32_values(_l2_normalise(f))
        self._ref_logits = _as_float32_values(self._centred(logp))
        self.n_neighbors_ = min(self.n_neighbors, n - 1)
        scores = self._scores(None, None)

        t0, _ = _fit_temperature(logp, y, 1e-2, 1e2)
        theta0 = np.concatenate([[t0], np.zeros(scores.shape[1])])
        bounds = [(-100.0, 100.0)] + [(0.0, 1e4)] * scores.shape[1]
        res = minimize(
            _dac_objective,
            theta0,
            jac=True,
            method="L-BFGS-B",
            args=(logp, y, scores, self.t_floor),
            bounds=bounds,
            options={"maxiter": self.max_iter, "ftol": 1e-15, "gtol": 1e-10},
        )
        theta = _polish_bounded(_dac_objective, res.x, bounds, (logp, y, scores, self.t_floor))
        res.fun = _dac_objective(theta, logp, y, scores, self.t_floor)[0]
        start_loss = _dac_objective(theta0, logp, y, scores, self.t_floor)[0]
        if not float(res.fun) <= start_loss:  # never worse than the TS start
            theta = theta0
        self.intercept_ = float(theta[0])
        self.weights_ = np.asarray(theta[1:], dtype=np.float64)
        self.n_features_ = f.shape[1]
        self.n_classes_ = k
        self.nll_ = float(min(res.fun, start_loss))
        scaled = _softmax_rows(logp / self._temperatures(scores)[:, None])
        if self.base is not None:
            self.base_ = calibrator_from_dict(self.base.to_dict() | {"state": None}).fit(scaled, y)
        else:
            self.base_ = None

    def _temperatures(self, scores: FloatArray) -> FloatArray:
        temperatures: FloatArray = np.maximum(_fitted(self.intercept_) + scores @ _fitted(self.weights_), self.t_floor)
        return temperatures

    def fit_transform(self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """Fit, then calibrate the fitting rows with leave-one-out densities.

        A fitting sample is its own nearest neighbour under :meth:`transform`;
        the fit itself scores each one without itself, so its calibrated output
        on the fitting set must too (as the fit saw it).
        """
        self.fit(probs, labels, features)
        logp = _log_probs(check_probs(probs, n_classes=self.n_classes_))
        scaled = _softmax_rows(logp / self._temperatures(self._scores(None, None))[:, None])
        return scaled if self.base_ is None else self.base_.transform(scaled)

    def temperatures(self, probs: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """Sample-wise density temperature ``T(x)`` (N,), before the base calibrator."""
        self._require_fitted()
        feats = self._needs(features, "temperatures")
        p = check_probs(probs, n_classes=self.n_classes_)
        f = check_features(feats, p.shape[0], n_dims=self.n_features_)
        return self._temperatures(self._scores(f, _log_probs(p)))

    def transform(self, probs: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """Calibrated float64 ``(N, K)`` probabilities: ``base(softmax(log p / T(x)))``."""
        self._require_fitted()
        feats = self._needs(features, "transform")
        p = check_probs(probs, n_classes=self.n_classes_)
        f = check_features(feats, p.shape[0], n_dims=self.n_features_)
        logp = _log_probs(p)
        scaled = _softmax_rows(logp / self._temperatures(self._scores(f, logp))[:, None])
        return scaled if self.base_ is None else self.base_.transform(scaled)

    def _state(self) -> JsonDict:
        return {
            "intercept": self.intercept_,
            "weights": _float_list(_fitted(self.weights_)),
            "n_neighbors": self.n_neighbors_,
            "n_features": self.n_features_,
            "n_classes": self.n_classes_,
            "nll": self.nll_,
            "reference_features": _pack_float32(_fitted(self._ref_features)),
            "reference_logits": _pack_float32(_fitted(self._ref_logits)) if self.use_logits else None,
            "base": None if self.base_ is None else self.base_.to_dict(),
        }

    def _load_state(self, state: JsonDict) -> None:
        self.intercept_ = float(state["intercept"])
        self.weights_ = np.asarray(state["weights"], dtype=np.float64)
        self.n_neighbors_ = int(state["n_neighbors"])
        self.n_features_ = int(state["n_features"])
        k = int(state["n_classes"])
        self.nll_ = None if state.get("nll") is None else float(state["nll"])
        ref = _unpack_float32(state["reference_features"])
        if ref.ndim != 2 or ref.shape[1] != self.n_features_ or ref.shape[0] < self.n_neighbors_:
            raise ValueError(f"reference_features: expected (n, {self.n_features_}), found {ref.shape}")
        self._ref_features = ref
        if self.use_logits:
            ref_l = _unpack_float32(state["reference_logits"])
            if ref_l.shape != (ref.shape[0], k):
                raise ValueError(f"reference_logits: expected ({ref.shape[0]}, {k}), found {ref_l.shape}")
            self._ref_logits = ref_l
        if self.weights_.shape != (1 + int(self.use_logits),):
            raise ValueError(f"weights: expected {1 + int(self.use_logits)} values, found {self.weights_.shape}")
        self.base_ = None if state.get("base") is None else calibrator_from_dict(state["base"])
        self.n_classes_ = k
