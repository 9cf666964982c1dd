"""The model process's sandbox (bubblewrap, issue 21): its cost per batch and per run, sandboxed vs not.

Every repeat runs :func:`spbench.run.evaluate` twice on the same samples, side by side: once with the
sandbox (``bwrap`` around the model process: namespaces, read-only binds, rlimits) and once without it
(``SPBENCH_SANDBOX=none``: the same subprocess, frames, secret order and copied inputs, no bwrap).  From
each run.json: the *batch phase* (first batch sent -> last chunk file written) divided by the number of
batches, and the *whole call* (process start, sandbox set-up, model load, the inputs' copy, the final
table).  Figures are medians over ``--repeats`` with the range; the ratio sandboxed / unsandboxed is
printed for both.  The order of the two runs alternates between repeats, and the image cache is warm
(built once before the first repeat).

Models: ``trivial`` (mean colour + focus -> linear -> softmax) and ``null`` (uniform output: the
runner's own cost per batch).  BLAS is pinned to one thread.

Run: python perf/bench_sandbox.py [--samples 1024] [--batch-size 64] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402 (after the thread pinning above)

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput  # noqa: E402

K = 13


class TrivialModel(GraspModel):
    metadata = ModelMetadata(name="trivial", parameters=6 * K, roles=("edge",), input_resolution=(64, 64))

    def __init__(self):
        self.weights = np.random.default_rng(0).normal(size=(6, K))

    def predict(self, batch: Batch) -> ModelOutput:
        x = np.concatenate([batch.images.mean(axis=(1, 2)) / 255.0, batch.focus, np.ones((len(batch), 1))], axis=1)
        logits = x @ self.weights
        e = np.exp(logits - logits.max(axis=1, keepdims=True))
        return ModelOutput(probs=e / e.sum(axis=1, keepdims=True))


class NullModel(GraspModel):
    metadata = ModelMetadata(name="null", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K))


def make_samples(root: Path, n: int, size: int):
    import pandas as pd
    from PIL import Image

    rng = np.random.default_rng(0)
    rows = []
    for i in range(n):
        path = root / f"img{i:05d}.png"
        Image.fromarray(rng.integers(0, 256, (size, size, 3), dtype=np.uint8)).save(path)
        split = "val" if i % 4 == 0 else "test"
        rows.append({"sample_id": f"s{i:05d}", "split": split, "image": str(path), "gaze_x": 0.5, "gaze_y": 0.5})
    return pd.DataFrame(rows)


def one_run(spec: str, samples, out: Path, batch_size: int, sandboxed: bool) -> dict:
    from spbench.run import evaluate

    saved = os.environ.get("SPBENCH_SANDBOX")
    if sandboxed:
        os.environ.pop("SPBENCH_SANDBOX", None)
    else:
        os.environ["SPBENCH_SANDBOX"] = "none"
    try:
        start = time.perf_counter()
        result = evaluate(spec, samples, out, batch_size=batch_size, latency_samples=0, progress=False, fit=False)
        whole = time.perf_counter() - start
    finally:
        if saved is None:
            os.environ.pop("SPBENCH_SANDBOX", None)
        else:
            os.environ["SPBENCH_SANDBOX"] = saved
    run = json.loads(result.run_json.read_text())
    assert (run["sandbox"]["kind"] == "bubblewrap") == sandboxed, run["sandbox"]
    return {
        "per_batch_ms": 1000 * run["batch_phase_s"] / run["chunks"],
        "whole_s": whole,
        "predict_ms": 1000 * run["predict_time_s"] / run["chunks"],
    }


def summary(values: list[float]) -> str:
    return f"{statistics.median(values):8.3f} ({min(values):.3f}-{max(values):.3f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1024)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from spbench.run.sandbox import sandbox_status

    status = sandbox_status()
    if status["kind"] != "bubblewrap":
        raise SystemExit(f"no sandbox on this machine ({status.get('reason')}): nothing to compare")
    with tempfile.TemporaryDirectory(prefix="spbench-bench-sandbox-") as tmp:
        root = Path(tmp)
        os.environ["SPBENCH_CACHE"] = str(root / "cache")
        (root / "images").mkdir()
        samples = make_samples(root / "images", args.samples, args.size)
        this = Path(__file__).resolve()
        print(
            f"bubblewrap {status['version']}; {args.samples} samples of {args.size}x{args.size}, batch "
            f"{args.batch_size} ({-(-args.samples // args.batch_size)} batches); load {os.getloadavg()[0]:.2f}"
        )
        for name in ("trivial", "null"):
            spec = f"{this}:{'TrivialModel' if name == 'trivial' else 'NullModel'}"
            one_run(spec, samples, root / f"warm-{name}", args.batch_size, True)  # builds the image cache
            figures: dict[bool, list[dict]] = {True: [], False: []}
            for repeat in range(args.repeats):
                for sandboxed in (True, False) if repeat % 2 == 0 else (False, True):
                    out = root / f"{name}-{repeat}-{'box' if sandboxed else 'open'}"
                    figures[sandboxed].append(one_run(spec, samples, out, args.batch_size, sandboxed))
            print(f"\n{name}: median (min-max) of {args.repeats}")
            print(f"{'':14}{'batch phase per batch, ms':>30}{'whole call, s':>26}")
            for sandboxed in (False, True):
                rows = figures[sandboxed]
                label = "sandboxed" if sandboxed else "unsandboxed"
                print(
                    f"{label:14}{summary([r['per_batch_ms'] for r in rows]):>30}"
                    f"{summary([r['whole_s'] for r in rows]):>26}"
                )
            per_batch = [b["per_batch_ms"] / a["per_batch_ms"] for a, b in zip(figures[False], figures[True])]
            whole = [b["whole_s"] / a["whole_s"] for a, b in zip(figures[False], figures[True])]
            extra = [b["whole_s"] - a["whole_s"] for a, b in zip(figures[False], figures[True])]
            print(
                f"ratio sandboxed / unsandboxed: per batch {statistics.median(per_batch):.3f} "
                f"({min(per_batch):.3f}-{max(per_batch):.3f}), whole call {statistics.median(whole):.3f} "
                f"({min(whole):.3f}-{max(whole):.3f}); the sandbox adds {statistics.median(extra):+.3f} s per run"
            )


if __name__ == "__main__":
    main()
