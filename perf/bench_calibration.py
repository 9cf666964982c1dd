"""Fit/transform times of the calibrators, and the two speed choices in
Dirichlet calibration measured side by side in one process:

- L-BFGS on the raw parameters vs. preconditioned by the Hessian at the start;
- BLAS limited to one thread (what ``fit`` does) vs. the default thread pool.

Run:  python perf/bench_calibration.py [--n 1000] [--k 13] [--repeats 3]
Not part of the test run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from spbench.scoring import calibration as cal
from spbench.scoring.calibration import dirichlet, numerics


def softmax(z):
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def make(rng, n, k):
    logits = rng.normal(0.0, 2.0, (n, k))
    labels = (softmax(logits).cumsum(1) > rng.random((n, 1))).argmax(1)
    return softmax(2.5 * logits + np.linspace(1.0, -1.0, k)), labels, rng.normal(size=(n, 64))


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def raw_lbfgs(problem, lam, mu, max_iter=20000):
    """Plain L-BFGS on θ (no preconditioning), same objective and tolerances."""
    penalty = problem._penalty(lam, mu)
    res = minimize(
        problem.objective,
        problem.theta_identity,
        jac=True,
        method="L-BFGS-B",
        args=(penalty,),
        options={"maxiter": max_iter, "maxfun": 2 * max_iter, "ftol": 1e-15, "gtol": 1e-10},
    )
    return res.nit, res.fun


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--k", type=int, default=13)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    probs, labels, feats = make(rng, args.n, args.k)
    print(f"N = {args.n}, K = {args.k}, features D = 64; best of {args.repeats}")

    for name, make_cal in [
        ("temperature", cal.TemperatureScaling),
        ("dirichlet (CV 8x3 grid, 5 folds)", cal.DirichletCalibration),
        ("density_aware (k=50, TS base)", cal.DensityAwareCalibration),
    ]:
        t_fit, c = best_of(lambda m=make_cal: m().fit(probs, labels, feats), args.repeats)
        t_tr, _ = best_of(lambda c=c: c.transform(probs, feats), args.repeats)
        print(f"  {name:36s} fit {t_fit * 1e3:9.1f} ms   transform {t_tr * 1e3:7.2f} ms")

    x = np.log(np.maximum(probs, numerics.PROB_FLOOR))
    problem = dirichlet._DirichletProblem(x, labels, args.k)
    print("DC single fit (λ, μ): preconditioned vs raw L-BFGS, 1 BLAS thread")
    with threadpool_limits(limits=1, user_api="blas"):
        for lam, mu in [(1e4, 1.0), (1.0, 1e-2), (0.0, 0.0)]:
            t_pre, (theta, _) = best_of(lambda lam=lam, mu=mu: problem.fit(lam, mu), args.repeats)
            f_pre = problem.objective(theta, problem._penalty(lam, mu))[0]
            t_raw, (nit_raw, f_raw) = best_of(lambda lam=lam, mu=mu: raw_lbfgs(problem, lam, mu), 1)
            print(
                f"  λ={lam:<7g} μ={mu:<5g} preconditioned {t_pre * 1e3:8.1f} ms (loss {f_pre:.12f})   "
                f"raw {t_raw * 1e3:8.1f} ms, {nit_raw} it (loss {f_raw:.12f})   ratio {t_raw / t_pre:6.1f}x"
            )
    t_one, _ = best_of(lambda: cal.DirichletCalibration().fit(probs, labels), args.repeats)

    def default_threads():
        # fit() limits BLAS itself; lift the limit inside to measure the default pool.
        orig = dirichlet.threadpool_limits
        dirichlet.threadpool_limits = lambda **kw: threadpool_limits(limits=None)
        try:
            return cal.DirichletCalibration().fit(probs, labels)
        finally:
            dirichlet.threadpool_limits = orig

    t_many, _ = best_of(default_threads, args.repeats)
    print(
        f"DC fit with CV: 1 BLAS thread {t_one * 1e3:.1f} ms, default threads {t_many * 1e3:.1f} ms, "
        f"ratio {t_many / t_one:.1f}x"
    )


if __name__ == "__main__":
    main()
