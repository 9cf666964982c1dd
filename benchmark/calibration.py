"""Post-hoc calibrators, fitted on the seen validation split (PROTOCOL §4).

Three calibrators with the scikit-learn shape::

    cal = TemperatureScaling().fit(probs_val, labels_val)
    calibrated = cal.transform(probs_test)

- :class:`TemperatureScaling` (TS, Guo et al. 2017): one temperature ``T``;
  ``softmax(log p / T)``.
- :class:`DirichletCalibration` (DC, Kull et al. 2019): ``softmax(W log p + b)``
  with ODIR regularisation (off-diagonal weights and biases penalised
  separately), ``λ`` and ``μ`` picked by stratified k-fold cross-validation.
- :class:`DensityAwareCalibration` (DAC, Tomani et al. 2023): a sample-wise
  temperature from k-nearest-neighbour distances of the model's features to
  the fitting set's features, combined with a base calibrator.  Needs the
  model's ``features``; without them it raises
  :class:`CalibrationNeedsFeaturesError` (reports show "n/a").

Inputs: ``probs`` is ``(N, K)`` with non-negative finite rows summing to
1 ± 1e-4, ``labels`` is ``(N,)`` integer class indices in ``[0, K)``,
``features`` is ``(N, D)`` finite.  Everything is computed in float64 and
returned as float64 probabilities (the caller stores float32).  Zero
probabilities are clipped to ``1e-12`` before taking logs.

Each fitted calibrator round-trips through JSON: ``cal.save(path)`` (atomic,
via :mod:`benchmark.io`) and :func:`load_calibrator` (any of the three);
``to_dict()`` / :func:`calibrator_from_dict` are the in-memory forms.
:data:`CALIBRATORS` maps the protocol names ``temperature``, ``dirichlet``,
``density_aware`` to the classes.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.linalg import cho_factor, cho_solve, cholesky, solve_triangular
from scipy.linalg.lapack import dtrtrs
from scipy.optimize import minimize, minimize_scalar
from threadpoolctl import threadpool_limits

from benchmark.errors import InvalidInputError
from benchmark.io import write_json_atomic
from benchmark.parallel import map_blocks
from benchmark.validation import ROW_SUM_TOLERANCE, check_features, check_labels, check_probs  # noqa: F401 (re-exported)

__all__ = [
    "CALIBRATORS",
    "CALIBRATOR_SCHEMA",
    "CalibrationNeedsFeaturesError",
    "Calibrator",
    "DensityAwareCalibration",
    "DirichletCalibration",
    "NotFittedError",
    "TemperatureScaling",
    "calibrator_from_dict",
    "check_features",
    "check_labels",
    "check_probs",
    "load_calibrator",
]

#: Identifier of the JSON layout written by :meth:`Calibrator.save`.
CALIBRATOR_SCHEMA = "spbench.calibrator/1"

#: Probabilities are clipped to this before ``log`` so that p = 0 stays finite.
PROB_FLOOR = 1e-12


class CalibrationNeedsFeaturesError(InvalidInputError):
    """A feature-based calibrator (DAC) was given predictions without features."""


class NotFittedError(InvalidInputError):
    """``transform`` (or ``save``) was called on a calibrator that was not fitted."""


# --------------------------------------------------------------------------- numerics


def _log_probs(probs: np.ndarray) -> np.ndarray:
    """log of probabilities, with p = 0 clipped to :data:`PROB_FLOOR` (finite logs)."""
    return np.log(np.maximum(probs, PROB_FLOOR))


def _nll_rows(z: np.ndarray, labels: np.ndarray, *, with_probs: bool = True):
    """Per-row NLL (nats) of ``softmax(z)`` at ``labels``, and ``softmax(z)``
    (``None`` when ``with_probs`` is False).

    The NLL is ``(z_max − z_y) + log1p(Σ_{k ≠ argmax} exp(z_k − z_max))``,
    so a very confident correct row gets a tiny positive loss instead of
    rounding to 0: the temperature search then sees the NLL keep falling
    rather than a flat zero.  Entries are read and written through flat
    indices (``row · K + column``): the same values as ``z[rows, cols]``
    without numpy's slower two-array fancy indexing.
    """
    z = np.ascontiguousarray(z)
    n, k = z.shape
    flat = z.reshape(-1)
    base = np.arange(n, dtype=np.intp) * k
    at_top = base + z.argmax(axis=1)
    m = flat[at_top]
    e = z - m[:, None]
    np.exp(e, out=e)
    e_flat = e.reshape(-1)
    e_flat[at_top] = 0.0
    rest = e.sum(axis=1)
    nll = (m - flat[base + labels]) + np.log1p(rest)
    if not with_probs:
        return nll, None
    e_flat[at_top] = 1.0
    e /= (1.0 + rest)[:, None]
    return nll, e


#: Rows per block of the calibrators' row-wise transforms: inputs up to this
#: size are transformed in one piece, exactly as before; larger ones block by
#: block into one output (bounded temporaries at 10^6 rows, and in parallel).
TRANSFORM_BLOCK = 65536


def _f64(block: np.ndarray) -> np.ndarray:
    return block.astype(np.float64, copy=False)


def _by_row_blocks(fn, p: np.ndarray) -> np.ndarray:
    """``fn(p)`` for a row-wise ``fn`` returning (rows, K) float64, computed over
    blocks of :data:`TRANSFORM_BLOCK` rows into one preallocated array."""
    n = p.shape[0]
    if n <= TRANSFORM_BLOCK:
        return fn(p)
    out = np.empty(p.shape, dtype=np.float64)

    def work(start: int, stop: int) -> None:
        out[start:stop] = fn(p[start:stop])

    with threadpool_limits(limits=1, user_api="blas"):  # (rows, K) @ (K, K): threads only contend
        map_blocks(work, n, TRANSFORM_BLOCK)
    return out


def _softmax_rows(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _l2_normalise(x: np.ndarray) -> np.ndarray:
    # The epsilon keeps an all-zero vector at zero instead of NaN.
    return x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-12)


def _float_list(arr) -> list:
    return np.asarray(arr, dtype=np.float64).tolist()


def _as_float32_values(arr: np.ndarray) -> np.ndarray:
    """float64 array holding float32-representable values (what is stored)."""
    return np.asarray(arr, dtype=np.float32).astype(np.float64)


def _pack_float32(arr: np.ndarray) -> dict:
    """A matrix as little-endian float32 bytes in base64: ~4x smaller JSON than
    decimal lists, and exact for values from :func:`_as_float32_values`."""
    data = np.ascontiguousarray(arr, dtype="<f4")
    return {"dtype": "float32", "shape": list(data.shape), "base64": base64.b64encode(data.tobytes()).decode("ascii")}


def _unpack_float32(obj: dict) -> np.ndarray:
    if not isinstance(obj, dict) or obj.get("dtype") != "float32":
        raise ValueError("expected {'dtype': 'float32', 'shape': [...], 'base64': ...}")
    shape = tuple(int(v) for v in obj["shape"])
    flat = np.frombuffer(base64.b64decode(obj["base64"], validate=True), dtype="<f4")
    if flat.size != math.prod(shape):
        raise ValueError(f"base64 data holds {flat.size} values, shape {list(shape)} needs {math.prod(shape)}")
    arr = flat.reshape(shape).astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("stored matrix contains NaN or Inf")
    return arr


# --------------------------------------------------------------------------- base class


class Calibrator:
    """Common shape of the calibrators: ``fit`` → ``transform``, JSON round trip.

    Subclasses set :attr:`name` (the protocol name, key of :data:`CALIBRATORS`)
    and :attr:`needs_features`, and implement ``fit``, ``transform``,
    ``get_params`` and the private ``_state`` / ``_load_state`` pair.
    """

    name: str = ""
    #: Whether ``fit`` / ``transform`` need the model's ``features``.
    needs_features: bool = False

    n_classes_: int | None = None

    # -- interface
    def fit(self, probs, labels, features=None):  # pragma: no cover - abstract
        raise NotImplementedError

    def transform(self, probs, features=None) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def fit_transform(self, probs, labels, features=None) -> np.ndarray:
        """``fit`` then ``transform`` the same data."""
        return self.fit(probs, labels, features).transform(probs, features)

    def get_params(self) -> dict:
        """Constructor arguments as a JSON-able dict (``type(self)(**params)``)."""
        raise NotImplementedError  # pragma: no cover

    @property
    def is_fitted(self) -> bool:
        return self.n_classes_ is not None

    # -- serialisation
    def to_dict(self) -> dict:
        """JSON-able description: schema, calibrator name, params and fitted state
        (``None`` when not fitted)."""
        return {
            "schema": CALIBRATOR_SCHEMA,
            "calibrator": self.name,
            "params": self.get_params(),
            "state": self._state() if self.is_fitted else None,
        }

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "calibrator dict") -> Calibrator:
        """Rebuild a calibrator written by :meth:`to_dict` (must be of this class)."""
        cal = calibrator_from_dict(data, source=source)
        if not isinstance(cal, cls):
            raise InvalidInputError(f"{source}: holds a {type(cal).__name__} ('{cal.name}'), expected {cls.__name__}")
        return cal

    def save(self, path: str | Path) -> Path:
        """Write the fitted calibrator to ``path`` as JSON, atomically."""
        self._require_fitted("save")
        return write_json_atomic(path, self.to_dict())

    # -- helpers for subclasses
    def _state(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def _load_state(self, state: dict) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _require_fitted(self, action: str = "transform") -> None:
        if not self.is_fitted:
            raise NotFittedError(
                f"{type(self).__name__}: cannot {action} before fit; call "
                f"fit(probs_val, labels_val{', features_val' if self.needs_features else ''}) first"
            )

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


# --------------------------------------------------------------------------- temperature scaling


#: Above this many fitting rows the temperature is found by safeguarded Newton
#: steps on the NLL as a function of ``1/T`` (about ten passes over the data)
#: instead of the 61-point grid and Brent search (about 80 passes); both find
#: the same minimum of a convex function (agreement to ~1e-10 is tested).  At
#: or below it the search is unchanged, so small fitting sets get the same
#: temperature bit for bit.
TS_NEWTON_MIN_ROWS = 20_000

#: Rows per block in the large-N loops (8192 × 13 float64 = 0.8 MB: stays in cache).
_ROW_BLOCK = 8192


def _fit_temperature(
    logp: np.ndarray, labels: np.ndarray, t_min: float, t_max: float, n_grid: int = 61
) -> tuple[float, float]:
    """Temperature minimising the mean NLL of ``softmax(logp / T)``, and that NLL.

    The NLL is convex in ``1/T``, hence unimodal in ``log T``: a log-spaced grid
    brackets the minimum between the neighbours of the best grid point, and a
    bounded Brent search inside that bracket converges to ``xatol = 1e-12`` in
    ``log T``.  The grid value is kept if Brent ever returned something worse.
    Above :data:`TS_NEWTON_MIN_ROWS` rows, :func:`_fit_temperature_newton`.
    """

    def nll(log_t: float) -> float:
        return float(np.mean(_nll_rows(logp * math.exp(-log_t), labels, with_probs=False)[0]))

    if logp.shape[0] > TS_NEWTON_MIN_ROWS:
        t = _fit_temperature_newton(logp, labels, t_min, t_max)
        return t, nll(math.log(t))
    grid = np.linspace(math.log(t_min), math.log(t_max), n_grid)
    values = np.array([nll(g) for g in grid])
    best = int(np.argmin(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, n_grid - 1)]
    res = minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12, "maxiter": 500})
    log_t, value = (
        (float(res.x), float(res.fun))
        if res.success and res.fun <= values[best]
        else (float(grid[best]), float(values[best]))
    )
    # exp(log t_max) may round just above t_max.
    return min(max(math.exp(log_t), t_min), t_max), value


def _fit_temperature_newton(
    logp: np.ndarray, labels: np.ndarray, t_min: float, t_max: float, max_iter: int = 100
) -> float:
    """The NLL-minimising temperature by Newton steps in ``u = 1/T``.

    ``f(u) = mean(logsumexp(u·x) − u·x_y)`` is convex with ``f'(u) = mean(E_q[x] − x_y)``
    and ``f''(u) = mean(Var_q[x])`` (``q = softmax(u·x)``), so one pass over
    the rows gives both.  A bracket on the sign of ``f'`` guards every step;
    a step that leaves it is replaced by the bracket's geometric midpoint.
    Stops when a step moves ``u`` by less than 1e-11 relative.
    """
    logp = np.ascontiguousarray(logp)
    n, k = logp.shape
    x_y = logp.reshape(-1)[np.arange(n, dtype=np.intp) * k + labels]
    top = logp.max(axis=1)  # u > 0: max(u·x) = u·max(x) exactly (rounding is monotone)
    mean_x, var = np.empty(n), np.empty(n)

    def derivatives(u: float) -> tuple[float, float]:
        # Blocks of rows that stay in cache: the arithmetic is per row, so
        # the result does not depend on the block size.
        for s in range(0, n, _ROW_BLOCK):
            x = logp[s : s + _ROW_BLOCK]
            e = x * u
            e -= (top[s : s + _ROW_BLOCK] * u)[:, None]
            np.exp(e, out=e)  # unnormalised q
            s0 = e.sum(axis=1)
            e *= x
            m = e.sum(axis=1) / s0
            e *= x
            mean_x[s : s + _ROW_BLOCK] = m
            var[s : s + _ROW_BLOCK] = e.sum(axis=1) / s0 - m * m
        return float(np.mean(mean_x - x_y)), float(np.mean(np.maximum(var, 0.0)))

    lo, hi = 1.0 / t_max, 1.0 / t_min
    if derivatives(lo)[0] >= 0.0:
        return t_max  # the NLL rises from the smallest u on: the optimum is the largest T
    if derivatives(hi)[0] <= 0.0:
        return t_min
    u = min(max(1.0, lo), hi)
    for _ in range(max_iter):
        grad, curv = derivatives(u)
        if grad > 0.0:
            hi = u
        else:
            lo = u
        step = -grad / curv if curv > 0.0 else math.inf
        new = u + step
        if not lo < new < hi:
            new = math.sqrt(lo * hi)
        # 1e-11 relative: far below what the NLL can resolve (and below the
        # grid-and-Brent search's own ~1e-8 relative tolerance in log T)
        done = abs(new - u) <= 1e-11 * u
        u = new
        if done:
            break
    return min(max(1.0 / u, t_min), t_max)


class TemperatureScaling(Calibrator):
    """Temperature scaling: ``softmax(log p / T)`` with one ``T`` minimising NLL.

    ``T`` is searched in ``[t_min, t_max]`` (log-spaced grid, then bounded
    Brent; see :func:`_fit_temperature`).  If the optimum sits on a bound
    (e.g. a fitting set the model classifies perfectly wants ``T → 0``),
    ``at_bound_`` is True.  Temperature scaling never changes the argmax.

    Fitted attributes: ``temperature_`` (float), ``nll_`` (mean fitting NLL,
    nats), ``at_bound_``, ``n_classes_``.
    """

    name = "temperature"
    needs_features = False

    def __init__(self, t_min: float = 1e-2, t_max: float = 1e2):
        if not (0 < t_min < t_max) or not math.isfinite(t_max):
            raise InvalidInputError(
                f"TemperatureScaling: expected 0 < t_min < t_max < inf, found t_min={t_min}, t_max={t_max}"
            )
        self.t_min = float(t_min)
        self.t_max = float(t_max)
        self.temperature_: float | None = None
        self.nll_: float | None = None
        self.at_bound_: bool | None = None
        self.n_classes_ = None

    def get_params(self) -> dict:
        return {"t_min": self.t_min, "t_max": self.t_max}

    def fit(self, probs, labels, features=None) -> TemperatureScaling:
        """Fit ``T`` on ``probs`` (N, K) and ``labels`` (N,); ``features`` is ignored."""
        p = check_probs(probs, name="probs (fit)")
        y = check_labels(labels, p.shape[0], p.shape[1])
        t, nll = _fit_temperature(_log_probs(p), y, self.t_min, self.t_max)
        self.temperature_, self.nll_ = t, nll
        span = math.log(self.t_max / self.t_min)
        self.at_bound_ = bool(min(abs(math.log(t / self.t_min)), abs(math.log(self.t_max / t))) < 1e-6 * span)
        self.n_classes_ = p.shape[1]
        return self

    def transform(self, probs, features=None) -> np.ndarray:
        """Calibrated float64 ``(N, K)`` probabilities ``softmax(log p / T)``."""
        self._require_fitted()
        p = check_probs(probs, n_classes=self.n_classes_, keep_dtype=True)
        return _by_row_blocks(lambda block: _softmax_rows(_log_probs(_f64(block)) / self.temperature_), p)

    def _state(self) -> dict:
        return {
            "temperature": self.temperature_,
            "nll": self.nll_,
            "at_bound": self.at_bound_,
            "n_classes": self.n_classes_,
        }

    def _load_state(self, state: dict) -> None:
        self.temperature_ = float(state["temperature"])
        if not (self.temperature_ > 0 and math.isfinite(self.temperature_)):
            raise ValueError(f"temperature must be a positive finite number, found {self.temperature_}")
        self.nll_ = None if state.get("nll") is None else float(state["nll"])
        self.at_bound_ = bool(state.get("at_bound", False))
        self.n_classes_ = int(state["n_classes"])


# --------------------------------------------------------------------------- Dirichlet calibration

#: Default ODIR grids for λ and μ (Kull et al. 2019 pick both on a log grid by
#: CV).  The penalty is added to the *mean* NLL, and log-probabilities are
#: large (tens of nats), so useful λ reach 1e3–1e5 on validation-sized sets;
#: the top of the grid is close to the diagonal (per-class temperature) map.
DEFAULT_LAMBDAS = (1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3, 1e4, 1e5)
DEFAULT_MUS = (1e-2, 1.0, 1e2)


#: Fitting sets above this many rows: the (λ, μ) search runs on a stratified
#: subsample of about this size (the same 5-fold CV as below it), and the map is
#: then refitted on all rows at the selected values, warm-started from the
#: subsample's fit and preconditioned with its Hessian.  At or below it, nothing
#: changes.  See docs/performance.md ("Dirichlet calibration at large N").
CV_MAX_SAMPLES = 5000
#: ... and each fit of that search is preconditioned with the Hessian of about
#: this many of its rows (an estimate of the same matrix: same minimum, ~4x
#: cheaper preconditioner).
CV_HESSIAN_ROWS = 1024
#: Held-out NLLs of the (λ, μ) search closer than this (relative) to the lowest are ties, broken
#: towards the stronger regularisation; far below any difference that matters (nats per sample),
#: far above the search fits' tolerance-level noise from machine to machine.
CV_TIE_RTOL = 1e-6


def first_near_minimum(values: np.ndarray, rtol: float = CV_TIE_RTOL) -> int:
    """Index of the first value within ``rtol`` (relative, at least absolute) of the minimum."""
    lowest = float(np.min(values))
    return int(np.flatnonzero(values <= lowest + rtol * max(abs(lowest), 1.0))[0])


def _stratified_subsample(labels: np.ndarray, size: int, rng: np.random.Generator) -> np.ndarray:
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


class _DirichletProblem:
    """ODIR-regularised multinomial regression ``softmax(W x + b)`` on
    log-probabilities ``x`` (N, K) with labels in ``[0, K)``: one smooth convex
    problem over ``θ = vec [W | b]`` (K × (K+1), row-major).

    Loss: mean NLL (nats) + ``λ/(K(K−1)) Σ_{i≠j} w_ij² + μ/K Σ_j b_j²``; the
    diagonal of W is not penalised.

    L-BFGS runs in coordinates preconditioned by the exact Hessian (plus
    the penalty) at the starting point (Cholesky ``P = L Lᵀ``, ``φ = Lᵀ θ``):
    log-probabilities are strongly correlated, and without it L-BFGS needed
    ~1000-2000 iterations instead of ~40 on a 13-class set.
    """

    def __init__(
        self, x: np.ndarray, labels: np.ndarray, k: int, *, blocked: bool = False, hessian_rows: int | None = None
    ):
        n = x.shape[0]
        self.k = k
        # hessian_rows: precondition with the Hessian of an evenly strided subset
        # of about this many rows (an estimate of the same mean; large-N search only)
        self.hessian_step = 1 if hessian_rows is None else max(1, -(-n // hessian_rows))
        self.design = np.hstack([x, np.ones((n, 1))])
        self.labels = labels
        # blocked: the objective runs over blocks of rows on a few threads
        # (large fitting sets; sums in a fixed block order, so the result does
        # not depend on the thread count), without an (N, K) one-hot matrix.
        self.blocked = blocked
        if not blocked:
            self.onehot = np.zeros((n, k))
            self.onehot[np.arange(n), labels] = 1.0
        kind = np.ones((k, k + 1))  # 1 = off-diagonal weight
        kind[np.arange(k), np.arange(k)] = 0.0  # diagonal: not penalised
        kind[:, k] = 2.0  # bias
        self.kind = kind.ravel()
        self.theta_identity = np.hstack([np.eye(k), np.zeros((k, 1))]).ravel()

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(W, b) for the parameter vector ``theta``."""
        big = theta.reshape(self.k, self.k + 1)
        return big[:, :-1].copy(), big[:, -1].copy()

    def _penalty(self, lam: float, mu: float) -> np.ndarray:
        # ODIR as ½ θᵀ diag(r) θ.
        k = self.k
        return np.select([self.kind == 1.0, self.kind == 2.0], [2.0 * lam / (k * (k - 1)), 2.0 * mu / k], 0.0)

    def _block_sums(self, theta: np.ndarray, start: int, stop: int) -> tuple[float, np.ndarray]:
        """Summed NLL and gradient of the rows ``start:stop``."""
        design = self.design[start:stop]
        labels = self.labels[start:stop]
        z = design @ theta.reshape(self.k, self.k + 1).T
        nll, q = _nll_rows(z, labels)
        q.reshape(-1)[np.arange(q.shape[0], dtype=np.intp) * self.k + labels] -= 1.0
        return float(nll.sum()), q.T @ design

    def objective(self, theta: np.ndarray, penalty: np.ndarray) -> tuple[float, np.ndarray]:
        """Mean NLL (nats) + ODIR and its analytic gradient in ``theta``."""
        if self.blocked:
            n = self.design.shape[0]
            parts = map_blocks(lambda start, stop: self._block_sums(theta, start, stop), n, _ROW_BLOCK)
            loss = math.fsum(part[0] for part in parts) / n
            grad = np.sum([part[1] for part in parts], axis=0).ravel() / n
            return loss + 0.5 * float(theta @ (penalty * theta)), grad + penalty * theta
        z = self.design @ theta.reshape(self.k, self.k + 1).T
        nll, q = _nll_rows(z, self.labels)
        loss = float(np.mean(nll))
        g = (q - self.onehot) / z.shape[0]
        grad = (g.T @ self.design).ravel()
        return loss + 0.5 * float(theta @ (penalty * theta)), grad + penalty * theta

    def _data_hessian(self, theta: np.ndarray) -> np.ndarray:
        """Exact Hessian of the mean NLL in ``theta``, accumulated over blocks of
        4096 rows: ``Σ_n (diag q_n − q_n q_nᵀ) ⊗ x̃_n x̃_nᵀ / N``."""
        k, c = self.k, self.k + 1
        design = self.design if self.hessian_step == 1 else self.design[:: self.hessian_step]
        z = design @ theta.reshape(k, c).T
        h = np.zeros((k * k, c * c))
        for s in range(0, z.shape[0], 4096):
            q = _softmax_rows(z[s : s + 4096])
            xb = design[s : s + 4096]
            a = (q[:, :, None] * np.eye(k)[None] - q[:, :, None] * q[:, None, :]).reshape(-1, k * k)
            h += a.T @ (xb[:, :, None] * xb[:, None, :]).reshape(-1, c * c)
        return (h / z.shape[0]).reshape(k, k, c, c).transpose(0, 2, 1, 3).reshape(k * c, k * c)

    def fit(
        self,
        lam: float,
        mu: float,
        theta0: np.ndarray | None = None,
        *,
        tight: bool = True,
        max_iter: int = 2000,
        hessian: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool]:
        """Minimise from ``theta0`` (default: the identity map); returns (theta, converged).

        ``hessian``: the data Hessian to precondition with (default: the exact
        one at the start point); any positive semi-definite estimate gives the
        same minimum, only the number of iterations depends on it.
        """
        penalty = self._penalty(lam, mu)
        start = self.theta_identity if theta0 is None else theta0
        prec = (self._data_hessian(start) if hessian is None else hessian) + np.diag(penalty)
        # The softmax shift is a null direction when μ = 0: a tiny ridge keeps P positive definite.
        prec[np.diag_indices_from(prec)] += 1e-8 * max(float(np.mean(np.diag(prec))), 1e-12)
        # check_finite=False: the same LAPACK calls without scipy's per-call input scan (a third of
        # the (λ, μ) search's time on a 13-class set); the matrices are finite by construction
        chol = cholesky(prec, lower=True, check_finite=False)

        def fun(phi):
            # LAPACK's trtrs directly: what solve_triangular(chol.T, ...) / (chol, ...) call, bit for bit,
            # without scipy's per-call wrapping (the search makes ~2 000 of these calls)
            loss, grad = self.objective(dtrtrs(chol, phi, lower=1, trans=1)[0], penalty)
            return loss, dtrtrs(chol, grad, lower=1)[0]

        ftol, gtol = (1e-15, 1e-10) if tight else (1e-11, 1e-7)
        res = minimize(
            fun,
            chol.T @ start,
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": max_iter, "maxfun": 2 * max_iter, "ftol": ftol, "gtol": gtol},
        )
        theta = solve_triangular(chol.T, res.x, lower=False, check_finite=False)
        if tight and not self.blocked:
            theta = self._polish(theta, penalty)
        return theta, bool(res.success)

    def _polish(self, theta: np.ndarray, penalty: np.ndarray, steps: int = 4) -> np.ndarray:
        """A few Newton steps with the exact Hessian after L-BFGS.  L-BFGS stops at its
        tolerances, and where it stops depends on the last bits of the BLAS in use (another
        CPU, another result in the 7th digit: re-scoring a submission on another machine then
        disagreed); Newton's quadratic convergence takes the same convex minimum to rounding
        level, so the fit no longer depends on the machine.  A step that does not lower the
        objective is refused (the L-BFGS solution is kept)."""
        loss, grad = self.objective(theta, penalty)
        for _ in range(steps):
            if not np.all(np.isfinite(grad)) or float(np.max(np.abs(grad))) < 1e-15:
                break
            hess = self._data_hessian(theta) + np.diag(penalty)
            hess[np.diag_indices_from(hess)] += 1e-12 * max(float(np.mean(np.diag(hess))), 1e-12)
            try:
                step = cho_solve(cho_factor(hess, lower=True), grad)
            except np.linalg.LinAlgError:
                break
            candidate = theta - step
            new_loss, new_grad = self.objective(candidate, penalty)
            if not (np.isfinite(new_loss) and new_loss <= loss + 1e-15 * abs(loss)):
                break
            if float(np.max(np.abs(new_grad))) >= float(np.max(np.abs(grad))):
                break
            theta, loss, grad = candidate, new_loss, new_grad
        return theta


def _fit_dirichlet_present(
    x: np.ndarray,
    labels: np.ndarray,
    k: int,
    lam: float,
    mu: float,
    *,
    tight: bool,
    max_iter: int,
    warm: dict | None = None,
    hessian_rows: int | None = None,
):
    """Fit Dirichlet calibration on the classes present in ``labels``.

    Returns full-size ``(W, b, absent, converged)``: the present block of W is
    fitted, absent rows are the identity and absent columns are 0 (their use
    at transform time is in :func:`_dirichlet_apply`).  ``warm`` caches the
    problem and the last solution between calls on the same data.
    """
    counts = np.bincount(labels, minlength=k)
    present = np.flatnonzero(counts > 0)
    absent = np.flatnonzero(counts == 0)
    w, b = np.eye(k), np.zeros(k)
    if present.size < 2:
        # One class only: the conditional model over present classes is
        # constant, so the identity map is the fit.
        return w, b, absent, True
    if warm is not None and "problem" in warm:
        problem = warm["problem"]
    else:
        relabel = np.full(k, -1)
        relabel[present] = np.arange(present.size)
        problem = _DirichletProblem(x[:, present], relabel[labels], present.size, hessian_rows=hessian_rows)
        if warm is not None:
            warm["problem"] = problem
    theta, converged = problem.fit(lam, mu, None if warm is None else warm.get("theta"), tight=tight, max_iter=max_iter)
    if warm is not None:
        warm["theta"] = theta
    w_sub, b_sub = problem.split(theta)
    w[np.ix_(present, present)] = w_sub
    b[present] = b_sub
    return w, b, absent, converged


def _fit_dirichlet_large(
    x: np.ndarray, labels: np.ndarray, k: int, lam: float, mu: float, sub: np.ndarray, *, max_iter: int
):
    """:func:`_fit_dirichlet_present` on all rows of a large fitting set, started
    from the fit on the subsample ``sub`` (which holds every present class) and
    preconditioned with the subsample's Hessian there: the same convex
    objective and tolerances, in a few passes over the rows instead of ~100."""
    counts = np.bincount(labels, minlength=k)
    present = np.flatnonzero(counts > 0)
    absent = np.flatnonzero(counts == 0)
    w, b = np.eye(k), np.zeros(k)
    if present.size < 2:
        return w, b, absent, True
    relabel = np.full(k, -1)
    relabel[present] = np.arange(present.size)
    small = _DirichletProblem(x[np.ix_(sub, present)], relabel[labels[sub]], present.size)
    theta0, _ = small.fit(lam, mu, tight=False, max_iter=max_iter)
    hessian = small._data_hessian(theta0)
    x_present = x if present.size == k else x[:, present]  # no copy when every class is present
    problem = _DirichletProblem(x_present, relabel[labels], present.size, blocked=True)
    theta, converged = problem.fit(lam, mu, theta0, tight=True, max_iter=max_iter, hessian=hessian)
    w_sub, b_sub = problem.split(theta)
    w[np.ix_(present, present)] = w_sub
    b[present] = b_sub
    return w, b, absent, converged


def _dirichlet_apply(probs: np.ndarray, w: np.ndarray, b: np.ndarray, absent: np.ndarray) -> np.ndarray:
    """Calibrated probabilities: ``softmax(W log p + b)``; with absent classes,
    each absent class keeps its raw probability and the present classes share
    the rest by the softmax over the present rows."""
    z = _log_probs(probs) @ w.T + b
    if absent.size == 0:
        return _softmax_rows(z)
    present = np.setdiff1d(np.arange(w.shape[0]), absent)
    out = np.empty_like(z)
    out[:, absent] = probs[:, absent]
    rest = np.clip(1.0 - probs[:, absent].sum(axis=1), 0.0, 1.0)
    out[:, present] = rest[:, None] * _softmax_rows(z[:, present])
    return out


def _stratified_folds(labels: np.ndarray, n_folds: int, rng: np.random.Generator) -> np.ndarray:
    """Fold index per sample: each class dealt round-robin over the folds, in a
    random order (a class with fewer members than folds misses some folds)."""
    order = np.lexsort((rng.permutation(labels.shape[0]), labels))
    folds = np.empty(labels.shape[0], dtype=np.int64)
    folds[order] = np.arange(labels.shape[0]) % n_folds
    return folds


class DirichletCalibration(Calibrator):
    """Full Dirichlet calibration (Kull et al. 2019): ``softmax(W log p + b)``.

    Fits a K×K matrix ``W`` and a bias ``b`` by minimising the mean NLL (nats)
    plus the ODIR penalty ``λ/(K(K−1)) Σ_{i≠j} w_ij² + μ/K Σ_j b_j²`` (the
    diagonal of ``W`` is not penalised), with L-BFGS and analytic gradients,
    starting at the identity map.  Strong regularisation therefore shrinks
    towards a per-class rescaling of ``log p`` (never towards a constant), so
    accuracy does not collapse.

    ``λ`` and ``μ`` are chosen by stratified ``n_folds``-fold cross-validation
    on the fitting data over ``lambdas`` × ``mus`` (lowest held-out NLL; ties
    go to the stronger regularisation); pass ``reg_lambda`` / ``reg_mu`` to fix
    one or both instead.  Folds are reduced to ``N // 2`` on tiny sets; below
    4 samples CV is skipped and the strongest grid values are used.

    A class absent from the fitting labels cannot be calibrated (the fit would
    push its probability to 0 everywhere, fatal for unseen object types whose
    grasp is missing from the seen validation split).  The map is then fitted
    on the present classes only (softmax over them, log-probabilities of the
    present classes as inputs), an absent class keeps the model's own
    probability and the present classes share the remaining mass.  Absent
    classes have identity rows and zero columns in ``weights_`` and are listed
    in ``absent_classes_``.

    Fitted attributes: ``weights_`` (K, K), ``bias_`` (K,), ``lambda_``,
    ``mu_``, ``cv_results_`` (list of ``{"lambda", "mu", "nll"}``; empty when
    no CV ran), ``cv_samples_`` (rows the CV ran on: all of them up to
    :data:`CV_MAX_SAMPLES`, a stratified subsample above; 0 without CV; not
    saved), ``absent_classes_``, ``converged_``, ``n_classes_``.
    """

    name = "dirichlet"
    needs_features = False

    def __init__(
        self,
        reg_lambda: float | None = None,
        reg_mu: float | None = None,
        *,
        lambdas: Sequence[float] = DEFAULT_LAMBDAS,
        mus: Sequence[float] = DEFAULT_MUS,
        n_folds: int = 5,
        seed: int = 0,
        max_iter: int = 2000,
    ):
        for label, value in (("reg_lambda", reg_lambda), ("reg_mu", reg_mu)):
            if value is not None and not (value >= 0 and math.isfinite(value)):
                raise InvalidInputError(f"DirichletCalibration: {label} must be a finite number >= 0, found {value}")
        for label, grid in (("lambdas", lambdas), ("mus", mus)):
            if len(grid) == 0 or any(not (g >= 0 and math.isfinite(g)) for g in grid):
                raise InvalidInputError(
                    f"DirichletCalibration: {label} must be a non-empty list of finite numbers >= 0, found {list(grid)}"
                )
        if int(n_folds) < 2:
            raise InvalidInputError(f"DirichletCalibration: n_folds must be >= 2, found {n_folds}")
        self.reg_lambda = None if reg_lambda is None else float(reg_lambda)
        self.reg_mu = None if reg_mu is None else float(reg_mu)
        self.lambdas = tuple(float(v) for v in lambdas)
        self.mus = tuple(float(v) for v in mus)
        self.n_folds = int(n_folds)
        self.seed = int(seed)
        self.max_iter = int(max_iter)
        self.weights_: np.ndarray | None = None
        self.bias_: np.ndarray | None = None
        self.lambda_: float | None = None
        self.mu_: float | None = None
        self.cv_results_: list[dict] = []
        self.absent_classes_: list[int] = []
        self.converged_: bool | None = None
        self.cv_samples_: int | None = None
        self.n_classes_ = None

    def get_params(self) -> dict:
        return {
            "reg_lambda": self.reg_lambda,
            "reg_mu": self.reg_mu,
            "lambdas": list(self.lambdas),
            "mus": list(self.mus),
            "n_folds": self.n_folds,
            "seed": self.seed,
            "max_iter": self.max_iter,
        }

    def _grid(self) -> list[tuple[float, float]]:
        lams = [self.reg_lambda] if self.reg_lambda is not None else sorted(set(self.lambdas), reverse=True)
        mus = [self.reg_mu] if self.reg_mu is not None else sorted(set(self.mus), reverse=True)
        # Strongest regularisation first: warm starts then move away from identity.
        return [(lam, mu) for lam in lams for mu in mus]

    def _select(
        self, p: np.ndarray, x: np.ndarray, y: np.ndarray, k: int, *, hessian_rows: int | None = None
    ) -> tuple[float, float]:
        grid = self._grid()
        self.cv_results_ = []
        if len(grid) == 1:
            return grid[0]
        n = x.shape[0]
        n_folds = min(self.n_folds, n // 2)
        if n_folds < 2:
            # Too few samples to cross-validate: take the most conservative values.
            return grid[0]
        folds = _stratified_folds(y, n_folds, np.random.default_rng(self.seed))
        held_out = np.zeros(len(grid))
        for f in range(n_folds):
            train, test = folds != f, folds == f
            warm: dict = {}
            for g, (lam, mu) in enumerate(grid):
                w, b, absent, _ = _fit_dirichlet_present(
                    x[train],
                    y[train],
                    k,
                    lam,
                    mu,
                    tight=False,
                    max_iter=self.max_iter,
                    warm=warm,
                    hessian_rows=hessian_rows,
                )
                q = _dirichlet_apply(p[test], w, b, absent)
                held_out[g] -= np.log(np.maximum(q[np.arange(q.shape[0]), y[test]], PROB_FLOOR)).sum()
        held_out /= n
        self.cv_results_ = [{"lambda": lam, "mu": mu, "nll": float(v)} for (lam, mu), v in zip(grid, held_out)]
        # First value within CV_TIE_RTOL of the minimum = strongest regularisation on ties: exact
        # ties (e.g. a constant model, where every grid point gives log K) must not be broken by the
        # rounding of one CPU's BLAS, or another machine selects another (λ, μ).
        best = first_near_minimum(held_out)
        return grid[best]

    def fit(self, probs, labels, features=None) -> DirichletCalibration:
        """Fit on ``probs`` (N, K) and ``labels`` (N,); ``features`` is ignored."""
        p = check_probs(probs, name="probs (fit)")
        k = p.shape[1]
        y = check_labels(labels, p.shape[0], k)
        x = _log_probs(p)
        # The matrices are small (K ≈ 13): multi-threaded BLAS only adds
        # contention here (measured 10-30x slower on 2 shared cores).
        with threadpool_limits(limits=1, user_api="blas"):
            if p.shape[0] > CV_MAX_SAMPLES:
                # Large fitting set: search (λ, μ) on a stratified subsample, refit on all rows.
                sub = _stratified_subsample(y, CV_MAX_SAMPLES, np.random.default_rng(self.seed))
                lam, mu = self._select(p[sub], x[sub], y[sub], k, hessian_rows=CV_HESSIAN_ROWS)
                w, b, absent, converged = _fit_dirichlet_large(x, y, k, lam, mu, sub, max_iter=self.max_iter)
                self.cv_samples_ = int(sub.size)
            else:
                lam, mu = self._select(p, x, y, k)
                w, b, absent, converged = _fit_dirichlet_present(x, y, k, lam, mu, tight=True, max_iter=self.max_iter)
                self.cv_samples_ = p.shape[0] if self.cv_results_ else 0
        self.weights_, self.bias_ = w, b
        self.lambda_, self.mu_ = float(lam), float(mu)
        self.absent_classes_ = absent.tolist()
        self.converged_ = converged
        self.n_classes_ = k
        return self

    def transform(self, probs, features=None) -> np.ndarray:
        """Calibrated float64 ``(N, K)`` probabilities ``softmax(W log p + b)``
        (absent classes: see the class docstring)."""
        self._require_fitted()
        p = check_probs(probs, n_classes=self.n_classes_, keep_dtype=True)
        absent = np.asarray(self.absent_classes_, dtype=np.int64)
        return _by_row_blocks(lambda block: _dirichlet_apply(_f64(block), self.weights_, self.bias_, absent), p)

    def _state(self) -> dict:
        return {
            "weights": _float_list(self.weights_),
            "bias": _float_list(self.bias_),
            "lambda": self.lambda_,
            "mu": self.mu_,
            "cv_results": self.cv_results_,
            "absent_classes": self.absent_classes_,
            "converged": self.converged_,
            "n_classes": self.n_classes_,
        }

    def _load_state(self, state: dict) -> None:
        k = int(state["n_classes"])
        w = np.asarray(state["weights"], dtype=np.float64)
        b = np.asarray(state["bias"], dtype=np.float64)
        if w.shape != (k, k) or b.shape != (k,) or not (np.isfinite(w).all() and np.isfinite(b).all()):
            raise ValueError(f"expected finite weights ({k}, {k}) and bias ({k},), found {w.shape} and {b.shape}")
        absent = [int(c) for c in state.get("absent_classes") or []]
        if any(not 0 <= c < k for c in absent):
            raise ValueError(f"absent_classes must lie in [0, {k}), found {absent}")
        self.weights_, self.bias_ = w, b
        self.lambda_ = float(state["lambda"])
        self.mu_ = float(state["mu"])
        self.cv_results_ = list(state.get("cv_results") or [])
        self.absent_classes_ = absent
        self.converged_ = state.get("converged")
        self.n_classes_ = k


# --------------------------------------------------------------------------- density-aware calibration


def _knn_scores(reference: np.ndarray, queries: np.ndarray | None, k: int) -> np.ndarray:
    """Distance (Euclidean, on L2-normalised vectors, so in [0, 2]) from each
    query to its k-th nearest reference vector.  ``queries=None`` scores the
    reference set itself leaving each point out (a point is not its own
    neighbour)."""
    from sklearn.neighbors import NearestNeighbors  # heavy import, only when used

    nn = NearestNeighbors(n_neighbors=k).fit(reference)
    dist, _ = nn.kneighbors(queries, n_neighbors=k)
    return dist[:, -1]


def _polish_bounded(fun, theta: np.ndarray, bounds, args: tuple, steps: int = 4) -> np.ndarray:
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


def _dac_objective(theta, logp, labels, scores, t_floor):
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
        self.weights_: np.ndarray | None = None
        self.n_neighbors_: int | None = None
        self.n_features_: int | None = None
        self.base_: Calibrator | None = None
        self.nll_: float | None = None
        self._ref_features: np.ndarray | None = None
        self._ref_logits: np.ndarray | None = None
        self.n_classes_ = None

    def get_params(self) -> dict:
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

    def _needs(self, features, action: str):
        if features is None:
            raise CalibrationNeedsFeaturesError(
                f"density_aware calibration needs features: {action} was called without them. "
                "The model must return `features` (a Parquet list column or an .npy beside the "
                "predictions, in row order); otherwise density_aware is reported as n/a"
            )

    @staticmethod
    def _centred(logp: np.ndarray) -> np.ndarray:
        return _l2_normalise(logp - logp.mean(axis=1, keepdims=True))

    def _scores(self, feats: np.ndarray | None, logp: np.ndarray | None) -> np.ndarray:
        """(N, m) density scores; ``None`` inputs = leave-one-out on the fitting set."""
        k = self.n_neighbors_
        cols = [_knn_scores(self._ref_features, None if feats is None else _l2_normalise(feats), k)]
        if self.use_logits:
            cols.append(_knn_scores(self._ref_logits, None if logp is None else self._centred(logp), k))
        return np.stack(cols, axis=1)

    def fit(self, probs, labels, features=None) -> DensityAwareCalibration:
        """Fit on ``probs`` (N, K), ``labels`` (N,) and the model's ``features`` (N, D)."""
        self._needs(features, "fit")
        p = check_probs(probs, name="probs (fit)")
        n, k = p.shape
        y = check_labels(labels, n, k)
        f = check_features(features, n, name="features (fit)")
        if n < 2:
            raise InvalidInputError(
                f"density_aware calibration needs at least 2 fitting samples (k-nearest neighbours "
                f"leave each sample out), found {n}"
            )
        with threadpool_limits(limits=1, user_api="blas"):  # small matrices: see DirichletCalibration.fit
            self._fit(p, y, f)
        return self

    def _fit(self, p: np.ndarray, y: np.ndarray, f: np.ndarray) -> None:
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

    def _temperatures(self, scores: np.ndarray) -> np.ndarray:
        return np.maximum(self.intercept_ + scores @ self.weights_, self.t_floor)

    def fit_transform(self, probs, labels, features=None) -> np.ndarray:
        """Fit, then calibrate the fitting rows with leave-one-out densities.

        A fitting sample is its own nearest neighbour under :meth:`transform`;
        the fit itself scores each one without itself, so its calibrated output
        on the fitting set must too (as the fit saw it).
        """
        self.fit(probs, labels, features)
        logp = _log_probs(check_probs(probs, n_classes=self.n_classes_))
        scaled = _softmax_rows(logp / self._temperatures(self._scores(None, None))[:, None])
        return scaled if self.base_ is None else self.base_.transform(scaled)

    def temperatures(self, probs, features=None) -> np.ndarray:
        """Sample-wise density temperature ``T(x)`` (N,), before the base calibrator."""
        self._require_fitted()
        self._needs(features, "temperatures")
        p = check_probs(probs, n_classes=self.n_classes_)
        f = check_features(features, p.shape[0], n_dims=self.n_features_)
        return self._temperatures(self._scores(f, _log_probs(p)))

    def transform(self, probs, features=None) -> np.ndarray:
        """Calibrated float64 ``(N, K)`` probabilities: ``base(softmax(log p / T(x)))``."""
        self._require_fitted()
        self._needs(features, "transform")
        p = check_probs(probs, n_classes=self.n_classes_)
        f = check_features(features, p.shape[0], n_dims=self.n_features_)
        logp = _log_probs(p)
        scaled = _softmax_rows(logp / self._temperatures(self._scores(f, logp))[:, None])
        return scaled if self.base_ is None else self.base_.transform(scaled)

    def _state(self) -> dict:
        return {
            "intercept": self.intercept_,
            "weights": _float_list(self.weights_),
            "n_neighbors": self.n_neighbors_,
            "n_features": self.n_features_,
            "n_classes": self.n_classes_,
            "nll": self.nll_,
            "reference_features": _pack_float32(self._ref_features),
            "reference_logits": _pack_float32(self._ref_logits) if self.use_logits else None,
            "base": None if self.base_ is None else self.base_.to_dict(),
        }

    def _load_state(self, state: dict) -> None:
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


# --------------------------------------------------------------------------- registry and loading

#: Protocol name → calibrator class.
CALIBRATORS: dict[str, type[Calibrator]] = {
    "temperature": TemperatureScaling,
    "dirichlet": DirichletCalibration,
    "density_aware": DensityAwareCalibration,
}


def calibrator_from_dict(data: dict, *, source: str = "calibrator dict") -> Calibrator:
    """Rebuild any calibrator from :meth:`Calibrator.to_dict` output (fitted or not)."""
    if not isinstance(data, dict):
        raise InvalidInputError(f"{source}: expected a JSON object, found {type(data).__name__}")
    schema = data.get("schema", CALIBRATOR_SCHEMA)
    if schema != CALIBRATOR_SCHEMA:
        raise InvalidInputError(f"{source}: unknown schema {schema!r}; expected {CALIBRATOR_SCHEMA!r}")
    name = data.get("calibrator")
    if name not in CALIBRATORS:
        raise InvalidInputError(f"{source}: unknown calibrator {name!r}; expected one of {sorted(CALIBRATORS)}")
    params = dict(data.get("params") or {})
    try:
        if name == "density_aware" and params.get("base") is not None:
            base = params["base"]
            params["base"] = calibrator_from_dict(
                {"calibrator": base.get("calibrator"), "params": base.get("params")}, source=source
            )
        cal = CALIBRATORS[name](**params)
        if data.get("state") is not None:
            cal._load_state(data["state"])
    except InvalidInputError:
        raise
    except (TypeError, KeyError, ValueError, AttributeError) as exc:
        raise InvalidInputError(
            f"{source}: malformed {name} calibrator ({type(exc).__name__}: {exc}); re-create it with Calibrator.save"
        ) from None
    return cal


def load_calibrator(path: str | Path) -> Calibrator:
    """Load a calibrator saved with :meth:`Calibrator.save` (any of the three)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: calibrator file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{path}: not a readable calibrator JSON file ({exc})") from None
    return calibrator_from_dict(data, source=str(path))
