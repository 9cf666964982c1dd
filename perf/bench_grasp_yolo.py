"""grasp-yolo / grasp-yolo-plus: per-sample CPU predict latency and parameter counts.

For each variant, ``predict`` (gaze -> box -> probabilities, the plus variant drawing the star
first) is timed in this process on GraspSynth images at their native resolution:

- batch 1 at 1 torch thread (the runner's latency setting): median and p90 over ``--samples`` calls
  after ``--warmup`` calls;
- batched (``--batch``) at ``--threads`` threads: median per-sample time over the batches.

The detector is a checkpoint (``--weights``, e.g. one from ``$SPBENCH_CACHE/checkpoints/grasp-yolo``)
or, by default, a randomly initialised YOLOv8n with a near-zero ``conf`` so that every image has
boxes (the cost of box selection is then included; a trained detector keeps fewer boxes).
Parameter counts: total and trainable (ultralytics freezes only the DFL convolution in training).
The load average (1 min) is printed: on a shared machine the times are indicative only.

Run: python perf/bench_grasp_yolo.py [--size small] [--samples 100] [--batch 32] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="small", help="GraspSynth size whose test images are used")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--weights", default=None, help="an ultralytics .pt (default: random YOLOv8n)")
    args = parser.parse_args()

    import torch

    from spbench.baselines.grasp_yolo import GraspYolo, GraspYoloPlus
    from spbench.data.datasets import load_samples
    from spbench.data.image_cache import load_images
    from spbench.plugin import Batch

    samples = load_samples(size=args.size)
    test = samples[samples["split"] == "test"].head(max(args.samples + args.warmup, args.batch * 4))
    images = load_images(test["image"].tolist(), None)
    focus = test[["gaze_x", "gaze_y"]].to_numpy(np.float32)
    print(
        f"load average (1 min) {os.getloadavg()[0]:.2f}; {len(test)} images {images[0].shape}; "
        f"torch {torch.__version__}"
    )
    for cls in (GraspYolo, GraspYoloPlus):
        if args.weights:
            model = cls(weights=args.weights)
        else:
            model = cls(conf=1e-4)
            model.fitted = True  # random detector, prior fallback: time the whole path
        total = sum(p.numel() for p in model.net.parameters())
        trainable = total - sum(p.numel() for n, p in model.net.named_parameters() if ".dfl" in n)

        def call(lo, hi, model=model):
            return model.predict(
                Batch(images=images[lo:hi], focus=focus[lo:hi], sample_ids=tuple(f"q{i}" for i in range(lo, hi)))
            )

        torch.set_num_threads(1)
        for i in range(args.warmup):
            call(i, i + 1)
        times = []
        for i in range(args.warmup, args.warmup + args.samples):
            start = time.perf_counter()
            out = call(i, i + 1)
            times.append((time.perf_counter() - start) * 1e3)
        torch.set_num_threads(args.threads)
        call(0, args.batch)
        per_sample = []
        for lo in range(0, len(test) - args.batch + 1, args.batch):
            start = time.perf_counter()
            call(lo, lo + args.batch)
            per_sample.append((time.perf_counter() - start) * 1e3 / args.batch)
        no_box = float(np.mean(out.flags["no_box"]))
        print(
            f"{model.NAME:16s} params total {total:,} trainable {trainable:,} | batch 1, 1 thread: median "
            f"{np.median(times):6.1f} ms p90 {np.percentile(times, 90):6.1f} ms | batch {args.batch}, "
            f"{args.threads} threads: {np.median(per_sample):5.1f} ms/sample | no_box (last call) {no_box:.0%}"
        )


if __name__ == "__main__":
    main()
