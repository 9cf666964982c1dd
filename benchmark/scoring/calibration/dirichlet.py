"""Dirichlet calibration (DC, Kull et al. 2019): ``softmax(W log p + b)`` with
ODIR regularisation, ``λ`` and ``μ`` picked by stratified k-fold
cross-validation (:mod:`spbench.scoring.calibration.selection`).

:class:`_DirichletProblem` is the convex fitting problem (L-BFGS in
Cholesky-preconditioned coordinates, LAPACK ``dtrtrs`` for the triangular
solves, Newton :meth:`~_DirichletProblem._polish` after it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import cho_factor, cho_solve, cholesky, solve_triangular
from scipy.linalg.lapack import dtrtrs
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from spbench.errors import InvalidInputError
from spbench.scoring.calibration.base import Calibrator, JsonDict, _fitted, register_calibrator
from spbench.scoring.calibration.numerics import (
    _ROW_BLOCK,
    PROB_FLOOR,
    FloatArray,
    IntArray,
    _by_row_blocks,
    _f64,
    _float_list,
    _log_probs,
    _nll_rows,
    _softmax_rows,
)
from spbench.scoring.calibration.selection import _stratified_folds, _stratified_subsample, first_near_minimum
from spbench.system.parallel import map_blocks
from spbench.validation import check_labels, check_probs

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
        self, x: FloatArray, labels: IntArray, k: int, *, blocked: bool = False, hessian_rows: int | None = None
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

    def split(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(W, b) for the parameter vector ``theta``."""
        big = theta.reshape(self.k, self.k + 1)
        return big[:, :-1].copy(), big[:, -1].copy()

    def _penalty(self, lam: float, mu: float) -> FloatArray:
        # ODIR as ½ θᵀ diag(r) θ.
        k = self.k
        return np.select([self.kind == 1.0, self.kind == 2.0], [2.0 * lam / (k * (k - 1)), 2.0 * mu / k], 0.0)

    def _block_sums(self, theta: FloatArray, start: int, stop: int) -> tuple[float, FloatArray]:
        """Summed NLL and gradient of the rows ``start:stop``."""
        design = self.design[start:stop]
        labels = self.labels[start:stop]
        z = design @ theta.reshape(self.k, self.k + 1).T
        nll, q = _nll_rows(z, labels)
        q.reshape(-1)[np.arange(q.shape[0], dtype=np.intp) * self.k + labels] -= 1.0
        return float(nll.sum()), q.T @ design

    def objective(self, theta: FloatArray, penalty: FloatArray) -> tuple[float, FloatArray]:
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

    def _data_hessian(self, theta: FloatArray) -> FloatArray:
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
        hessian: FloatArray = (h / z.shape[0]).reshape(k, k, c, c).transpose(0, 2, 1, 3).reshape(k * c, k * c)
        return hessian

    def fit(
        self,
        lam: float,
        mu: float,
        theta0: FloatArray | None = None,
        *,
        tight: bool = True,
        max_iter: int = 2000,
        hessian: FloatArray | None = None,
    ) -> tuple[FloatArray, bool]:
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

        def fun(phi: FloatArray) -> tuple[float, FloatArray]:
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

    def _polish(self, theta: FloatArray, penalty: FloatArray, steps: int = 4) -> FloatArray:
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


class _WarmStart(TypedDict, total=False):
    """What :func:`_fit_dirichlet_present` keeps between the fits of one fold's (λ, μ) grid."""

    problem: _DirichletProblem
    theta: FloatArray


def _fit_dirichlet_present(
    x: FloatArray,
    labels: IntArray,
    k: int,
    lam: float,
    mu: float,
    *,
    tight: bool,
    max_iter: int,
    warm: _WarmStart | None = None,
    hessian_rows: int | None = None,
) -> tuple[FloatArray, FloatArray, IntArray, bool]:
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
    x: FloatArray, labels: IntArray, k: int, lam: float, mu: float, sub: IntArray, *, max_iter: int
) -> tuple[FloatArray, FloatArray, IntArray, bool]:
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


def _dirichlet_apply(probs: FloatArray, w: FloatArray, b: FloatArray, absent: IntArray) -> FloatArray:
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


@register_calibrator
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
        self.weights_: FloatArray | None = None
        self.bias_: FloatArray | None = None
        self.lambda_: float | None = None
        self.mu_: float | None = None
        self.cv_results_: list[JsonDict] = []
        self.absent_classes_: list[int] = []
        self.converged_: bool | None = None
        self.cv_samples_: int | None = None
        self.n_classes_ = None

    def get_params(self) -> JsonDict:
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
        self, p: FloatArray, x: FloatArray, y: IntArray, k: int, *, hessian_rows: int | None = None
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
            warm: _WarmStart = {}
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

    def fit(self, probs: ArrayLike, labels: ArrayLike, features: ArrayLike | None = None) -> DirichletCalibration:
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

    def transform(self, probs: ArrayLike, features: ArrayLike | None = None) -> FloatArray:
        """Calibrated float64 ``(N, K)`` probabilities ``softmax(W log p + b)``
        (absent classes: see the class docstring)."""
        self._require_fitted()
        p = check_probs(probs, n_classes=self.n_classes_, keep_dtype=True)
        absent = np.asarray(self.absent_classes_, dtype=np.int64)
        w, b = _fitted(self.weights_), _fitted(self.bias_)
        return _by_row_blocks(lambda block: _dirichlet_apply(_f64(block), w, b, absent), p)

    def _state(self) -> JsonDict:
        return {
            "weights": _float_list(_fitted(self.weights_)),
            "bias": _float_list(_fitted(self.bias_)),
            "lambda": self.lambda_,
            "mu": self.mu_,
            "cv_results": self.cv_results_,
            "absent_classes": self.absent_classes_,
            "converged": self.converged_,
            "n_classes": self.n_classes_,
        }

    def _load_state(self, state: JsonDict) -> None:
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
