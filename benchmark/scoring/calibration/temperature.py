"""Temperature scaling (TS, Guo et al. 2017): ``softmax(log p / T)`` with one
temperature ``T`` minimising the mean NLL on the fitting set."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar

from spbench.errors import InvalidInputError
from spbench.scoring.calibration.base import Calibrator, JsonDict, _fitted, register_calibrator
from spbench.scoring.calibration.numerics import (
    _ROW_BLOCK,
    FloatArray,
    IntArray,
    _by_row_blocks,
    _f64,
    _log_probs,
    _nll_rows,
    _softmax_rows,
)
from spbench.validation import check_labels, check_probs

#: Above this many fitting rows the temperature is found by safeguarded Newton
#: steps on the NLL as a function of ``1/T`` (about ten passes over the data)
#: instead of the 61-point grid and Brent search (about 80 passes); both find
#: the same minimum of a convex function (agreement to ~1e-10 is tested).  At
#: or below it the search is unchanged, so small fitting sets get the same
#: temperature bit for bit.
TS_NEWTON_MIN_ROWS = 20_000


def _fit_temperature(
    logp: FloatArray, labels: IntArray, t_min: float, t_max: float, n_grid: int = 61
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
    # Brent compares NLL values, which pin a minimum down only to ~sqrt(eps) ~ 1e-8: where it stops
    # moves with the last bits of the inputs (another CPU's BLAS upstream).  Newton on the NLL's
    # derivative from there finds the root of f'(1/T) to rounding level, the same on every machine.
    # It is kept only where it is no worse than Brent (an optimum on a bound stays Brent's).
    t = min(max(math.exp(log_t), t_min), t_max)  # exp(log t_max) may round just above t_max
    if t_min < t < t_max:
        polished = _fit_temperature_newton(logp, labels, math.exp(lo), math.exp(hi), start=t)
        polished_value = nll(math.log(polished))
        if polished_value <= value + 1e-12 * abs(value):
            return polished, polished_value
    return t, value


def _fit_temperature_newton(
    logp: FloatArray, labels: IntArray, t_min: float, t_max: float, max_iter: int = 100, start: float | None = None
) -> float:
    """The NLL-minimising temperature by Newton steps in ``u = 1/T``.

    ``f(u) = mean(logsumexp(u·x) − u·x_y)`` is convex with ``f'(u) = mean(E_q[x] − x_y)``
    and ``f''(u) = mean(Var_q[x])`` (``q = softmax(u·x)``), so one pass over
    the rows gives both.  A bracket on the sign of ``f'`` guards every step;
    a step that leaves it is replaced by the bracket's geometric midpoint.
    Stops when a step moves ``u`` by less than 1e-11 relative.  ``start``: the first temperature
    tried (default 1, clipped to the range).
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
    u = min(max(1.0 if start is None else 1.0 / start, lo), hi)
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


@register_calibrator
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

    def get_params(self) -> JsonDict:
        return {"t_min": self.t_min, "t_max": self.t_max}

    def fit(self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None) -> TemperatureScaling:
        """Fit ``T`` on ``probs`` (N, K) and ``labels`` (N,); ``features`` is ignored."""
        p = check_probs(probs, name="probs (fit)")
        y = check_labels(labels, p.shape[0], p.shape[1])
        t, nll = _fit_temperature(_log_probs(p), y, self.t_min, self.t_max)
        self.temperature_, self.nll_ = t, nll
        span = math.log(self.t_max / self.t_min)
        self.at_bound_ = bool(min(abs(math.log(t / self.t_min)), abs(math.log(self.t_max / t))) < 1e-6 * span)
        self.n_classes_ = p.shape[1]
        return self

    def transform(self, probs: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """Calibrated float64 ``(N, K)`` probabilities ``softmax(log p / T)``."""
        self._require_fitted()
        p = check_probs(probs, n_classes=self.n_classes_, keep_dtype=True)
        t = _fitted(self.temperature_)
        return _by_row_blocks(lambda block: _softmax_rows(_log_probs(_f64(block)) / t), p)

    def _state(self) -> JsonDict:
        return {
            "temperature": self.temperature_,
            "nll": self.nll_,
            "at_bound": self.at_bound_,
            "n_classes": self.n_classes_,
        }

    def _load_state(self, state: JsonDict) -> None:
        self.temperature_ = float(state["temperature"])
        if not (self.temperature_ > 0 and math.isfinite(self.temperature_)):
            raise ValueError(f"temperature must be a positive finite number, found {self.temperature_}")
        self.nll_ = None if state.get("nll") is None else float(state["nll"])
        self.at_bound_ = bool(state.get("at_bound", False))
        self.n_classes_ = int(state["n_classes"])
