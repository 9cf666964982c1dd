"""Bootstrap intervals: vectorised (spbench.scoring.stats) vs a plain loop over resamples.

    python perf/bench_bootstrap.py [--n 20000] [--resamples 1000] [--clusters 62]

One plan (resample indices drawn once) serves accuracy, UUI and ECE, cluster
(object types) and sample level; the plain loop recomputes the accuracy from
explicit indices for every resample, as a reference, on the same plan.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from spbench.scoring import stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--resamples", type=int, default=stats.DEFAULT_N_RESAMPLES)
    ap.add_argument("--clusters", type=int, default=62)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n, r = args.n, args.resamples
    clusters = rng.integers(0, args.clusters, n)
    conf = rng.random(n)
    correct = (rng.random(n) < conf).astype(float)
    penalty = rng.choice([0, 1, 5, 6, 7], size=n).astype(float)

    timings = {}
    for unit, cl in (("cluster", clusters), ("sample", None)):
        t0 = time.perf_counter()
        plan = stats.make_plan(n, clusters=cl, n_resamples=r, seed=0)
        acc = stats.bootstrap_mean(correct, plan=plan)
        stats.bootstrap_mean(penalty, plan=plan)
        stats.bootstrap_ece(conf, correct, plan=plan)
        stats.paired_bootstrap_difference("mean", correct, 1 - correct, plan=plan)
        timings[unit] = time.perf_counter() - t0
        t0 = time.perf_counter()
        reps = np.array([correct[i].mean() for i in plan.indices()])
        timings[unit + "_loop"] = time.perf_counter() - t0
        lo, hi = np.quantile(reps, [0.025, 0.975])
        assert np.isclose(lo, acc.low) and np.isclose(hi, acc.high)
    print(f"N = {n:,}, {r} resamples, {args.clusters} clusters (loop intervals identical)")
    for unit in ("cluster", "sample"):
        print(
            f"{unit:7s}: plan + accuracy + UUI + ECE + paired difference {timings[unit]:6.2f} s; "
            f"plain loop (accuracy only, index building included) {timings[unit + '_loop']:6.2f} s"
        )


if __name__ == "__main__":
    main()
