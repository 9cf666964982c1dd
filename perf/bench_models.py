"""Every bundled baseline: parameters (total / trainable) and per-sample CPU predict latency.

For each registered bundled model (``spbench models list``), in this process:

1. build it with its defaults plus the short-training options below (``FAST``: one epoch, so
   that the whole table takes minutes; latency and parameter counts do not depend on how long
   a model trained), and ``fit`` it on GraspSynth ``--size`` (default ``tiny``) split seed0,
   with exactly what the runner gives ``fit`` (:func:`spbench.run.fit_data`);
2. read the parameter counts from its metadata (``total_parameters``, else ``parameters``,
   and ``parameters`` = trainable);
3. time ``predict`` on that split's test images, decoded beforehand (the runner's image
   decoding is not part of the model's latency), three settings measured side by side:

   - batch 1 at 1 thread (the runner's ``latency.json`` setting): median and p90 over
     ``--samples`` calls after ``--warmup`` calls;
   - batch ``--batch`` at 1 thread and at ``--threads`` threads: median time per sample over
     the batches.

Threads: torch's intra-op threads and, through threadpoolctl, BLAS / OpenMP.  glibc's malloc is
tuned as in the runner's model process (:mod:`spbench.system.memory`; ``SPBENCH_MALLOC=default`` keeps
glibc's defaults, to see what they cost).  grasp-llava runs
the tiny random LLaVA (``model=tiny``: a few hundred thousand parameters), so its row is the
plugin's fixed cost, not a 7 B model's (``perf/bench_llava.py`` for a real checkpoint).  The load
average (1 min) is printed before every model: on a shared machine the times are indicative.

Writes a JSON line per model to ``--log`` (appended) and prints a markdown table.

Run: python perf/bench_models.py [--size tiny] [--samples 50] [--batch 32] [--threads 2]
     [--models uniform,grasp-vit]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

#: Short-training options per model (everything else is the plugin's default).
FAST: dict[str, dict] = {
    "small-cnn": {"epochs": 1},
    "grasp-vit": {"epochs": 1, "cache": False},
    "grasp-vit-plus": {"epochs": 1, "cache": False},
    "grasp-clip": {"epochs": 1, "cache": False},
    "grasp-clip-plus": {"epochs": 1, "cache": False},
    "grasp-effnet": {"epochs": 1, "cache": False},
    "grasp-effnet-plus": {"epochs": 1, "cache": False},
    "grasp-yolo": {"epochs": 1, "cache": False},
    "grasp-yolo-plus": {"epochs": 1, "cache": False},
    "grasp-llava": {"model": "tiny"},
    "grasp-llava-plus": {"model": "tiny"},
}


def _threads(n: int):
    """Pin torch and BLAS/OpenMP to ``n`` threads (a context manager from threadpoolctl)."""
    from threadpoolctl import threadpool_limits

    try:
        import torch

        torch.set_num_threads(n)
    except ImportError:  # torch is optional: the light baselines run without it
        pass
    return threadpool_limits(n)


def _time_calls(call, starts, size: int) -> list[float]:
    out = []
    for lo in starts:
        start = time.perf_counter()
        call(lo, lo + size)
        out.append((time.perf_counter() - start) * 1e3 / size)
    return out


def measure(name: str, samples, args) -> dict:
    from spbench.data.image_cache import load_images
    from spbench.plugin import Batch, check_model
    from spbench.run import fit_data
    from spbench.run.child import _labelled
    from spbench.run.registry import load_model
    from spbench.vocabulary import load_vocabulary

    vocab = load_vocabulary("v1")
    options = dict(FAST.get(name, {}))
    model = load_model(name, **options)
    meta = check_model(model, source=name)
    resolution = tuple(meta.input_resolution) if meta.input_resolution else None
    fit_s = 0.0
    if hasattr(model, "fit"):
        train, val = fit_data(samples, vocab, name)
        start = time.perf_counter()
        with _threads(args.threads):
            model.fit(_labelled(train, resolution), _labelled(val, resolution))
        fit_s = time.perf_counter() - start
        meta = check_model(model, source=name)  # some models size themselves in fit
    test = samples[samples["split"] == "test"].sort_values("sample_id")
    need = max(args.samples + args.warmup, args.batch * args.batches)
    test = test.iloc[np.arange(need) % len(test)]
    images = load_images(test["image"].tolist(), resolution)
    focus = test[["gaze_x", "gaze_y"]].to_numpy(np.float32)

    def call(lo, hi):
        return model.predict(
            Batch(images=images[lo:hi], focus=focus[lo:hi], sample_ids=tuple(f"q{i:06d}" for i in range(lo, hi)))
        )

    with _threads(1):
        for i in range(args.warmup):
            call(i, i + 1)
        single = _time_calls(call, range(args.warmup, args.warmup + args.samples), 1)
        call(0, args.batch)
        batched_1 = _time_calls(call, range(0, args.batch * args.batches, args.batch), args.batch)
    with _threads(args.threads):
        call(0, args.batch)
        batched_n = _time_calls(call, range(0, args.batch * args.batches, args.batch), args.batch)
    trainable = int(meta.parameters)
    total = int(meta.total_parameters) if meta.total_parameters is not None else trainable
    return {
        "model": name,
        "options": options,
        "role": list(meta.roles),
        "input_resolution": list(resolution) if resolution else None,
        "total_parameters": total,
        "trainable_parameters": trainable,
        "fit_s": round(fit_s, 2),
        "batch1_threads1_median_ms": float(np.median(single)),
        "batch1_threads1_p90_ms": float(np.percentile(single, 90)),
        f"batch{args.batch}_threads1_ms_per_sample": float(np.median(batched_1)),
        f"batch{args.batch}_threads{args.threads}_ms_per_sample": float(np.median(batched_n)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="tiny", help="GraspSynth size to fit on and whose test images are timed")
    parser.add_argument("--models", default=None, help="comma-separated (default: every bundled model)")
    parser.add_argument("--samples", type=int, default=50, help="batch-1 calls timed")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--batches", type=int, default=4, help="batches timed per batched setting")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--log", default=None, help="JSON lines appended here")
    args = parser.parse_args(argv)

    from spbench.data.datasets import load_samples
    from spbench.run.registry import list_models
    from spbench.system.memory import tune_malloc

    # as the runner's model process runs them (spbench.system.memory): glibc keeps large blocks
    print(f"malloc tuned: {tune_malloc()}", flush=True)

    samples = load_samples(size=args.size)  # renders the dataset into the shared cache if needed
    names = args.models.split(",") if args.models else [e.name for e in list_models() if e.source == "bundled"]
    rows = []
    for name in names:
        print(f"{name}: load average (1 min) {os.getloadavg()[0]:.2f}", flush=True)
        row = measure(name, samples, args)
        row["load_average"] = os.getloadavg()[0]
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.log:
            with Path(args.log).open("a") as fh:
                fh.write(json.dumps(row) + "\n")
    b, t = args.batch, args.threads
    print(
        f"\n| model | role | input | parameters total / trainable | batch 1, 1 thread: median / p90 ms "
        f"| batch {b}, 1 thread: ms/sample | batch {b}, {t} threads: ms/sample |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:

        def ms(x: float) -> str:
            return f"{x:.3g}"

        res = "×".join(map(str, r["input_resolution"])) if r["input_resolution"] else "native"
        print(
            f"| {r['model']} | {'/'.join(r['role'])} | {res} | {r['total_parameters']:,} / "
            f"{r['trainable_parameters']:,} | {ms(r['batch1_threads1_median_ms'])} / "
            f"{ms(r['batch1_threads1_p90_ms'])} | {ms(r[f'batch{b}_threads1_ms_per_sample'])} | "
            f"{ms(r[f'batch{b}_threads{t}_ms_per_sample'])} |".replace(",", " ")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
