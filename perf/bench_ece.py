"""ECE speed and memory against netcal, torchmetrics and a naive per-bin loop.

Run:  python perf/bench_ece.py            (N = 10^4 and 10^6, K = 13, 10 bins)
Prints the best of several repeats per implementation, ratios against ours,
and the peak extra memory of ours (tracemalloc) relative to the input size.
netcal and torchmetrics are optional: missing ones are reported and skipped.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from spbench.scoring.metrics import expected_calibration_error


def naive_loop(probs, labels, n_bins=10):
    """One boolean mask per bin, edges from linspace: the common hand-written version."""
    conf = probs.max(axis=1)
    correct = probs.argmax(axis=1) == labels
    edges = np.linspace(0, 1, n_bins + 1)
    ece = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        mask = (conf > lo) & (conf <= hi)
        if lo == 0:
            mask |= conf == 0
        if mask.any():
            ece += mask.mean() * abs(correct[mask].mean() - conf[mask].mean())
    return ece


def competitors():
    out = {"spbench": expected_calibration_error, "naive per-bin loop": naive_loop}
    try:
        from netcal.metrics import ECE

        metric = ECE(bins=10)
        out["netcal"] = lambda p, y, n_bins=10: metric.measure(p, y)
    except Exception as exc:  # optional
        print(f"netcal unavailable: {exc}")
    try:
        import torch
        from torchmetrics.functional.classification import multiclass_calibration_error

        def tm(p, y, n_bins=10):
            return float(
                multiclass_calibration_error(
                    torch.from_numpy(p), torch.from_numpy(y), num_classes=p.shape[1], n_bins=n_bins, norm="l1"
                )
            )

        torch.set_num_threads(1)
        out["torchmetrics"] = tm
    except Exception as exc:
        print(f"torchmetrics unavailable: {exc}")
    return out


def best_time(fn, probs, labels, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn(probs, labels)
        times.append(time.perf_counter() - start)
    return min(times), value


def peak_memory(probs, labels):
    tracemalloc.start()
    expected_calibration_error(probs, labels)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="10000,1000000")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    impls = competitors()
    for n in (int(s) for s in args.sizes.split(",")):
        probs = rng.dirichlet(np.full(13, 0.3), size=n)  # float64, K = 13
        labels = rng.integers(0, 13, size=n)
        print(f"\nN = {n:,}, K = 13, 10 bins, float64 input {probs.nbytes / 1e6:.1f} MB")
        results = {}
        for name, fn in impls.items():
            reps = args.repeats if n <= 10**5 or name != "netcal" else 2
            results[name] = best_time(fn, probs, labels, reps)
        ours = results["spbench"][0]
        for name, (t, value) in results.items():
            print(f"  {name:<20} {t * 1e3:9.2f} ms   ratio {t / ours:6.2f}x   ECE {value:.6f}")
        peak = peak_memory(probs, labels)
        print(f"  spbench peak extra memory: {peak / 1e6:.1f} MB = {peak / probs.nbytes:.2f}x the input")


if __name__ == "__main__":
    main()
