"""grasp-llava: parameters, recipe's trainable parameters, and per-sample latency (generate vs score).

For a local LLaVA model directory (``--model DIR``; default ``tiny``, the tiny random test
model, whose figures only show the plugin's fixed overhead), prints one JSON object:

- ``parameters``: total parameters of the loaded model; ``trainable_lora_recipe``: what the
  Table 1 recipe trains (LoRA r = 128 on the language model plus the projector), computed
  from ``config.json`` (:func:`spbench.baselines.llava.finetune.trainable_parameters`);
- ``latency_ms``: per-sample ``predict`` time at batch 1 (median of ``--n`` calls after two
  warm-up calls) and per-sample time of one batch of ``--batch`` images, each also split into
  the greedy answer (``generate``) and the name scoring (``score``).  On a GPU the device is
  synchronised around every timed call.

CPU threads: ``--threads`` (default 1).  Run on a GPU machine to get the paper-sized figures:
    python perf/bench_llava.py --model ~/models/llava-1.5-7b-hf --device cuda:0 --n 20 --batch 8
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="tiny")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--dtype", default="auto")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--n", type=int, default=10, help="batch-1 calls timed")
    parser.add_argument("--batch", type=int, default=8, help="images in the batched call")
    parser.add_argument("--size", type=int, default=336, help="image side in pixels")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import torch

    from spbench.baselines.llava.finetune import trainable_parameters
    from spbench.baselines.llava.model import GraspLLaVAPlus
    from spbench.plugin import Batch

    torch.set_num_threads(args.threads)
    model = GraspLLaVAPlus(model=args.model, device=args.device, dtype=args.dtype, batch_size=args.batch)
    sync = torch.cuda.synchronize if model.device.type == "cuda" else (lambda: None)
    rng = np.random.default_rng(0)

    def batch(n):
        return Batch(
            images=rng.integers(0, 256, (n, args.size, args.size, 3), dtype=np.uint8),
            focus=rng.uniform(0.2, 0.8, (n, 2)).astype(np.float32),
            sample_ids=tuple(map(str, range(n))),
        )

    def timed(fn, *a):
        sync()
        start = time.perf_counter()
        out = fn(*a)
        sync()
        return out, (time.perf_counter() - start) * 1000

    def parts(b):
        with torch.inference_mode():
            inputs = model._inputs(model.images(b))
            _, gen = timed(model.generate, inputs)
            _, score = timed(model.score, inputs)
        return gen, score

    for _ in range(2):
        model.predict(batch(1))
    single = [timed(model.predict, batch(1))[1] for _ in range(args.n)]
    single_parts = [parts(batch(1)) for _ in range(max(3, args.n // 2))]
    big = batch(args.batch)
    _, batched = timed(model.predict, big)
    gen_b, score_b = parts(big)
    config = json.loads((Path(model.model_dir) / "config.json").read_text())
    print(
        json.dumps(
            {
                "model": str(model.model_dir),
                "device": str(model.device),
                "dtype": str(model.dtype).replace("torch.", ""),
                "threads": args.threads,
                "image_size": args.size,
                "classes": model.vocab.n_classes,
                "parameters": model.metadata.parameters,
                "trainable_lora_recipe": trainable_parameters(config),
                "latency_ms": {
                    "batch1_predict_median": round(statistics.median(single), 2),
                    "batch1_generate_median": round(statistics.median(g for g, _ in single_parts), 2),
                    "batch1_score_median": round(statistics.median(s for _, s in single_parts), 2),
                    f"batch{args.batch}_predict_per_sample": round(batched / args.batch, 2),
                    f"batch{args.batch}_generate_per_sample": round(gen_b / args.batch, 2),
                    f"batch{args.batch}_score_per_sample": round(score_b / args.batch, 2),
                },
                "load_average_1min": os.getloadavg()[0],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
