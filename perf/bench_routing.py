"""Routing sweep: vectorised (spbench.hgn.routing.sweep) vs a plain per-threshold loop.

    python perf/bench_routing.py [--n 1000000] [--k 13]

Both run in this process on the same data (101 thresholds, per-sample
latencies, 150 ms deadline) and must give the same table; the plain loop
already has every per-sample array precomputed and only does the per-θ
masking, counting and np.quantile (the lean "one pass per θ" baseline);
``routing.sweep_loop`` is the package's plain reference (``route()`` per θ,
as the tests use it).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from spbench.hgn.inputs import DEFAULT_THRESHOLDS, check_routing_inputs
from spbench.hgn.latency import effective_latency
from spbench.hgn.routing import sweep, sweep_loop
from spbench.hgn.uui import assign_scenarios


def plain_loop(probs, cloud, labels, le, ln, lc, deadline, thresholds):
    inp = check_routing_inputs(probs, cloud, labels)
    kept_ms, off_ms, late_off = effective_latency(le, ln, lc, deadline)
    e_ok = inp.edge_pred == inp.labels
    c_ok = inp.cloud_pred == inp.labels
    ideal_c = ~e_ok & c_ok
    n = inp.n
    rows = []
    for t in thresholds:  # one full pass over the samples per threshold
        off = inp.confidence <= inp.comparable(t)  # θ in the probabilities' float type, as the library
        late = off & late_off
        kept = ~off
        tp = np.sum(kept & ~ideal_c)
        fp = np.sum(kept & ideal_c)
        fn = np.sum(off & ~ideal_c)
        tn = np.sum(off & ideal_c)
        correct = np.where(off & ~late, c_ok, e_ok)
        lat = np.where(off, off_ms, kept_ms)
        scen = assign_scenarios(inp.edge_pred, inp.cloud_pred, inp.labels, off, late)
        rows.append(
            (
                t,
                tp,
                fp,
                fn,
                tn,
                correct.mean(),
                lat.mean(),
                np.quantile(lat, 0.95),
                late.mean(),
                np.bincount(scen, minlength=6)[1:] / n,
            )
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--k", type=int, default=13)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n, k = args.n, args.k
    probs = rng.dirichlet(np.ones(k) * 0.3, size=n).astype(np.float32)
    labels = rng.integers(0, k, n)
    cloud = np.where(rng.random(n) < 0.6, labels, rng.integers(0, k, n))
    le = rng.lognormal(np.log(25), 0.1, n)
    ln = np.full(n, 50.0)
    lc = rng.lognormal(np.log(100), 0.2, n)
    thr = DEFAULT_THRESHOLDS

    t0 = time.perf_counter()
    fast = sweep(probs, cloud, labels, thr, edge_latency_ms=le, network_ms=ln, cloud_latency_ms=lc, deadline_ms=150.0)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    sweep(
        probs, cloud, labels, thr, edge_latency_ms=le, network_ms=ln, cloud_latency_ms=lc, deadline_ms=150.0, p95=False
    )
    t_fast_nop95 = time.perf_counter() - t0
    t0 = time.perf_counter()
    slow = plain_loop(probs, cloud, labels, le, ln, lc, 150.0, thr)
    t_slow = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = sweep_loop(
        probs, cloud, labels, thr, edge_latency_ms=le, network_ms=ln, cloud_latency_ms=lc, deadline_ms=150.0
    )
    t_ref = time.perf_counter() - t0
    assert np.allclose(
        ref.drop(columns=["precision", "recall", "f1", "specificity"]).to_numpy(dtype=float),
        fast.drop(columns=["precision", "recall", "f1", "specificity"]).to_numpy(dtype=float),
    )

    # same numbers
    for j, r in enumerate(slow):
        f = fast.iloc[j]
        assert (f.tp, f.fp, f.fn, f.tn) == tuple(int(x) for x in r[1:5])
        assert np.isclose(f.accuracy, r[5]) and np.isclose(f.mean_latency_ms, r[6])
        assert np.isclose(f.p95_latency_ms, r[7]) and np.isclose(f.deadline_miss_rate, r[8])
        assert np.allclose(f[["s1", "s2", "s3", "s4", "s5"]].to_numpy(dtype=float), r[9])
    print(f"N = {n:,}, K = {k}, {thr.size} thresholds (results identical)")
    print(f"vectorised sweep (with p95):    {t_fast:7.3f} s")
    print(f"vectorised sweep (without p95): {t_fast_nop95:7.3f} s")
    print(
        f"lean per-threshold loop (arrays precomputed once):       {t_slow:7.3f} s "
        f"-> {t_slow / t_fast:.1f}x with p95, {t_slow / t_fast_nop95:.1f}x without"
    )
    print(f"routing.sweep_loop (route() per threshold, revalidating): {t_ref:7.3f} s -> {t_ref / t_fast:.1f}x with p95")


if __name__ == "__main__":
    main()
