"""`spbench score` at scale, ECE against its peers, and the cluster bootstrap (issue 14).

    python perf/bench_score.py                       # everything, sizes 10^4, 10^5, 10^6
    python perf/bench_score.py --baseline b28e76c    # also time the code of that commit side by side
    python perf/bench_score.py --only ece --repeats 9

Three tables, each measured side by side in this one run:

1. ``spbench score pred.parquet --truth truth.csv`` with every default output
   (1000-resample cluster intervals, temperature and Dirichlet calibration,
   figures; density-aware calibration is "n/a" because the synthetic model
   returns no features) at N = 10^4, 10^5, 10^6: K = 13, 400 object types,
   half seen (val), half unseen (test), float32 probabilities.  Each run is a
   fresh process; wall time and that process's peak RSS (``wait4``).  With
   ``--baseline REF`` the package as of git REF (extracted with ``git
   archive``) scores the same files alternately with the current code.
2. ECE of 10^6 x 13 probabilities (float32 as stored, and float64): this
   package, the package at ``--baseline``, plain vectorised numpy (max,
   argmax, digitize, bincount), the naive per-bin loop, torchmetrics (one
   thread and its default) and netcal, interleaved repeats.
3. 1000 cluster resamples (400 object types) of accuracy and ECE at N = 10^6:
   plan + both intervals, current and baseline.

torchmetrics and netcal are optional (``pip install spbench[perf]``).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from spbench.scoring import metrics, stats  # noqa: E402
from spbench.vocabulary import load_vocabulary  # noqa: E402

# --------------------------------------------------------------------------- data


def make_data(n: int, folder: Path, *, n_types: int = 400, seed: int = 0) -> tuple[Path, Path]:
    """truth_<n>.csv and pred_<n>.parquet: a weak model (seen types easier than unseen)."""
    import pandas as pd

    truth, pred = folder / f"truth_{n}.csv", folder / f"pred_{n}.parquet"
    if truth.is_file() and pred.is_file():
        return truth, pred
    vocab = load_vocabulary("v1")
    k = vocab.n_classes
    rng = np.random.default_rng(seed)
    type_label = rng.integers(0, k, n_types)
    obj = rng.integers(0, n_types, n)
    split = np.where(obj < n_types // 2, "val", "test")
    labels = type_label[obj]
    logits = rng.normal(0, 1.5, (n, k))
    logits[np.arange(n), labels] += np.where(split == "val", 2.5, 1.0)
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    p = (p / p.sum(axis=1, keepdims=True)).astype(np.float32)
    ids = np.char.add("s", np.arange(n).astype(str))
    pd.DataFrame(
        {
            "sample_id": ids,
            "split": split,
            "object_type": np.char.add("obj", obj.astype(str)),
            "grasp_type": np.array(vocab.ids)[labels],
        }
    ).to_csv(truth, index=False)
    frame = pd.DataFrame({"sample_id": ids})
    for j, g in enumerate(vocab.ids):
        frame[g] = p[:, j]
    frame.to_parquet(pred)
    return truth, pred


def baseline_tree(ref: str, folder: Path) -> Path:
    """The ``benchmark`` package as of git ``ref``, extracted under ``folder``."""
    target = folder / f"baseline-{ref}"
    if not (target / "benchmark").is_dir():
        target.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", ref, "benchmark"], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target


def load_module(tree: Path, name: str):
    """``benchmark.<name>`` from another tree, under a private name (its imports of
    other benchmark modules resolve to the current package)."""
    spec = importlib.util.spec_from_file_location(f"baseline_{name}", tree / "benchmark" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------- 1. scoring


def run_score(tree: Path, truth: Path, pred: Path, out: Path) -> tuple[float, float, str]:
    """(wall s, peak RSS MB, stdout tail) of one ``python -m benchmark score`` process."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "spbench", "score", str(pred), "--truth", str(truth), "--out", str(out), "--force"]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=str(out.parent))
    output = proc.stdout.read().decode()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{output}")
    return wall, usage.ru_maxrss / 1024, output


def bench_scoring(sizes, folder: Path, baseline: Path | None, baseline_sizes, repeats: int) -> None:
    print("\n1. spbench score pred.parquet --truth truth.csv (all defaults), one process per run")
    rows = []
    for n in sizes:
        truth, pred = make_data(n, folder)
        trees = [("current", ROOT)] + ([("baseline", baseline)] if baseline and n in baseline_sizes else [])
        times = {name: [] for name, _ in trees}
        peaks = {name: [] for name, _ in trees}
        for _ in range(repeats):
            for name, tree in trees:
                wall, peak, _ = run_score(tree, truth, pred, folder / f"out-{name}-{n}")
                times[name].append(wall)
                peaks[name].append(peak)
        same = None
        if len(trees) == 2:
            same = (folder / f"out-current-{n}" / "scores.json").read_text() == (
                folder / f"out-baseline-{n}" / "scores.json"
            ).read_text()
        rows.append((n, times, peaks, same))
        for name in times:
            print(
                f"  N = {n:>9,}  {name:<8}  wall {np.median(times[name]):7.2f} s "
                f"[{min(times[name]):.2f}-{max(times[name]):.2f}]  peak RSS {max(peaks[name]):7.0f} MB"
                + ("" if same is None or name != "baseline" else f"   scores.json {'identical' if same else 'DIFFERS'}")
            )
        print(f"      load average {os.getloadavg()[0]:.2f}")
    current = [np.median(t["current"]) for _, t, _, _ in rows]
    for (n, *_), (m, *_), a, b in zip(rows, rows[1:], current, current[1:]):
        print(f"  growth {n:,} -> {m:,}: x{b / a:.1f} time for x{m / n:.0f} rows")


# --------------------------------------------------------------------------- 2. ECE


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


def plain_numpy(probs, labels, n_bins=10):
    """Plain vectorised numpy: max, argmax, digitize on linspace edges, two bincounts."""
    conf = probs.max(axis=1)
    correct = probs.argmax(axis=1) == labels
    bins = np.clip(np.digitize(conf, np.linspace(0, 1, n_bins + 1)[1:-1], right=True), 0, n_bins - 1)
    acc = np.bincount(bins, weights=correct, minlength=n_bins)
    cs = np.bincount(bins, weights=conf, minlength=n_bins)
    return float(np.abs(acc - cs).sum() / len(labels))


def ece_competitors(baseline: Path | None) -> dict:
    out = {"spbench": metrics.expected_calibration_error}
    if baseline is not None:
        out["spbench (baseline)"] = load_module(baseline, "metrics").expected_calibration_error
    out["plain vectorised numpy"] = plain_numpy
    out["naive per-bin loop"] = naive_loop
    try:
        import torch
        from torchmetrics.functional.classification import multiclass_calibration_error

        default_threads = torch.get_num_threads()

        def torchmetrics(threads):
            def run(p, y):
                torch.set_num_threads(threads)
                return float(
                    multiclass_calibration_error(
                        torch.from_numpy(p), torch.from_numpy(y), num_classes=p.shape[1], n_bins=10, norm="l1"
                    )
                )

            return run

        out["torchmetrics (1 thread)"] = torchmetrics(1)
        out[f"torchmetrics ({default_threads} threads)"] = torchmetrics(default_threads)
    except Exception as exc:  # optional
        print(f"  torchmetrics unavailable: {exc}")
    try:
        from netcal.metrics import ECE

        metric = ECE(bins=10)
        out["netcal"] = lambda p, y: float(metric.measure(p, y))
    except Exception as exc:  # optional
        print(f"  netcal unavailable: {exc}")
    return out


def bench_ece(n: int, repeats: int, baseline: Path | None) -> None:
    print(f"\n2. ECE, N = {n:,}, K = 13, 10 bins; median [min] of {repeats} interleaved repeats")
    rng = np.random.default_rng(0)
    impls = ece_competitors(baseline)
    labels = rng.integers(0, 13, size=n)
    base = rng.dirichlet(np.full(13, 0.3), size=n)
    for dtype in (np.float32, np.float64):
        probs = base.astype(dtype)
        times = {name: [] for name in impls}
        values = {}
        for r in range(repeats):
            for name, fn in impls.items():
                if name == "netcal" and r >= 2:
                    continue  # 4x slower than the rest: two repeats are enough
                start = time.perf_counter()
                values[name] = fn(probs, labels)
                times[name].append(time.perf_counter() - start)
        ours = np.median(times["spbench"])
        print(f"  {np.dtype(dtype).name} input ({probs.nbytes / 1e6:.0f} MB), load average {os.getloadavg()[0]:.2f}")
        for name in impls:
            t = np.median(times[name])
            print(
                f"    {name:<26} {t * 1e3:8.1f} ms [{min(times[name]) * 1e3:6.1f}]  "
                f"{t / ours:5.2f}x ours   ECE {values[name]:.7f}"
            )


# --------------------------------------------------------------------------- 3. bootstrap


def bench_bootstrap(n: int, repeats: int, baseline: Path | None) -> None:
    print(
        f"\n3. cluster bootstrap, N = {n:,}, 400 object types (strings), 1000 resamples: "
        "plan + accuracy + ECE intervals"
    )
    rng = np.random.default_rng(1)
    names = np.array([f"obj{i}" for i in range(400)], dtype=object)
    clusters = names[rng.integers(0, 400, n)]
    conf = rng.random(n).astype(np.float32)
    correct = (rng.random(n) < conf).astype(np.float64)
    impls = {"spbench": stats}
    if baseline is not None:
        impls["spbench (baseline)"] = load_module(baseline, "stats")
    times = {name: [] for name in impls}
    results = {}
    for _ in range(repeats):
        for name, module in impls.items():
            start = time.perf_counter()
            plan = module.make_plan(n, clusters=clusters, n_resamples=1000, seed=0)
            acc = module.bootstrap_mean(correct, plan=plan)
            ece = module.bootstrap_ece(conf, correct, plan=plan)
            times[name].append(time.perf_counter() - start)
            results[name] = (acc.low, acc.high, ece.low, ece.high)
    same = len(set(results.values())) == 1
    for name in impls:
        print(
            f"  {name:<20} {np.median(times[name]):6.2f} s [{min(times[name]):.2f}]   "
            f"accuracy [{results[name][0]:.5f}, {results[name][1]:.5f}]  "
            f"ECE [{results[name][2]:.5f}, {results[name][3]:.5f}]"
        )
    if len(impls) > 1:
        print(f"  intervals {'identical' if same else 'DIFFER'} (load average {os.getloadavg()[0]:.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10000,100000,1000000", help="scoring sizes N")
    ap.add_argument("--repeats", type=int, default=1, help="scoring runs per size and implementation")
    ap.add_argument("--ece-repeats", type=int, default=7)
    ap.add_argument("--baseline", help="git ref whose benchmark package runs side by side (e.g. b28e76c)")
    ap.add_argument(
        "--baseline-sizes",
        default="10000,100000",
        help="sizes at which the baseline also scores (it took 240 s at 10^6)",
    )
    ap.add_argument("--data", type=Path, help="folder for the generated inputs (default: a temp dir)")
    ap.add_argument("--only", choices=["score", "ece", "bootstrap"])
    args = ap.parse_args()
    folder = args.data or Path(tempfile.mkdtemp(prefix="spbench-bench-score-"))
    folder.mkdir(parents=True, exist_ok=True)
    baseline = baseline_tree(args.baseline, folder) if args.baseline else None
    print(
        f"{os.cpu_count()} CPUs (affinity {len(os.sched_getaffinity(0))}), load average "
        f"{os.getloadavg()[0]:.2f}; data in {folder}"
    )
    if args.only in (None, "score"):
        bench_scoring(
            [int(s) for s in args.sizes.split(",")],
            folder,
            baseline,
            {int(s) for s in args.baseline_sizes.split(",") if s},
            args.repeats,
        )
    if args.only in (None, "ece"):
        bench_ece(1_000_000, args.ece_repeats, baseline)
    if args.only in (None, "bootstrap"):
        bench_bootstrap(1_000_000, 3, baseline)


if __name__ == "__main__":
    main()
