"""Runner overhead over the model's own predict time, and throughput (samples/s), image cache warm.

For each model below (batch 64), every repeat measures side by side, in one run:

- ``in-process predict``: the model's own time, ``predict`` called in this process in a loop
  over the same batches (sliced from the warm image cache beforehand; only the calls are timed);
- ``runner``: :func:`spbench.run.evaluate` on the same samples into a fresh folder
  (child process, validation of every batch, chunk files, warm image cache, progress bar off):
  its *batch phase* (the batch list sent -> last chunk file written, from run.json), the
  child's own timing of the ``predict`` calls (its first call is cold: a fresh process, no
  warm-up), and the *whole call* (process start, model load, cache check, final table,
  run.json included).

overhead (wall) = (runner time - in-process predict) / in-process predict.  Because the
machine may be shared, CPU seconds are measured too, which scheduling noise affects far
less: overhead (CPU) = (CPU of both processes in the batch phase - CPU of the in-process
predict calls) / CPU of the in-process predict calls, and the runner's own CPU per batch
(runner process + model process outside ``predict``).  Each figure is the median over
``--repeats`` repeats with the range (min-max) beside it; the load average (1 min) is
printed before every repeat.  The cold cache
(decode every PNG once on a thread pool) is timed separately, as the first runner call of
a fresh cache folder, and once with ``--no-image-cache`` for comparison.

Models: ``trivial`` (mean colour + focus -> linear -> softmax, ~5 ms per batch of 64: the
issue's target, < 5 %) and ``null`` (uniform output, ~0 ms: the runner's own cost per batch).

BLAS is pinned to one thread (environment, inherited by the model process).

Run: python perf/bench_runner.py [--samples 2048] [--size 64] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# numpy is imported after the pinning above, so its BLAS pool starts with one thread.
import numpy as np  # noqa: E402 (after the thread pinning above)

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput  # noqa: E402
from spbench.splits import SCORED_SPLITS  # noqa: E402

K = 13


def _softmax(logits: np.ndarray) -> np.ndarray:
    e = np.exp(logits - logits.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


class TrivialModel(GraspModel):
    metadata = ModelMetadata(name="trivial", parameters=6 * K, roles=("edge",), input_resolution=(64, 64))

    def __init__(self):
        self.weights = np.random.default_rng(0).normal(size=(6, K))

    def predict(self, batch: Batch) -> ModelOutput:
        x = np.concatenate([batch.images.mean(axis=(1, 2)) / 255.0, batch.focus, np.ones((len(batch), 1))], 1)
        return ModelOutput(probs=_softmax(x @ self.weights))


class NullModel(GraspModel):
    """Uniform probabilities: isolates the runner's own per-batch cost."""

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
        Image.fromarray(rng.integers(0, 256, size=(size, size, 3), dtype=np.uint8)).save(path)
        rows.append(
            {
                "sample_id": f"s{i:05d}",
                "split": "val" if i % 2 else "test",
                "image": str(path),
                "gaze_x": 0.5,
                "gaze_y": 0.5,
            }
        )
    return pd.DataFrame(rows)


def cached_batches(samples, batch_size: int, resolution, cache_root: Path) -> list[Batch]:
    """The runner's batches, images sliced from the (warm) image cache as the model process does."""
    from spbench.data.image_cache import ensure_cache
    from spbench.run import chunk_bounds, work_order

    order = work_order(samples, SCORED_SPLITS)
    cache = ensure_cache(order["image"].tolist(), resolution, root=cache_root, progress=False)
    assert not cache.built, "the cache should be warm here"
    ids = order["sample_id"].to_numpy()
    focus = order[["gaze_x", "gaze_y"]].to_numpy(np.float32)
    return [
        Batch(images=np.array(cache.images[a:b]), focus=focus[a:b], sample_ids=tuple(ids[a:b]))
        for a, b in chunk_bounds(len(order), batch_size)
    ]


def in_process_predict_s(model, batches) -> tuple[float, float]:
    """Summed wall and CPU seconds of ``predict`` over ``batches`` in this process (after one warm-up call)."""
    model.predict(batches[0])
    wall = cpu = 0.0
    for batch in batches:
        start, start_cpu = time.perf_counter(), time.process_time()
        model.predict(batch)
        wall += time.perf_counter() - start
        cpu += time.process_time() - start_cpu
    return wall, cpu


def run_once(cls, samples, out: Path, batch_size: int, cache_root: Path, image_cache: bool = True) -> dict:
    from spbench.run import evaluate

    start = time.perf_counter()
    result = evaluate(
        f"{Path(__file__).resolve()}:{cls.__name__}",
        samples,
        out,
        batch_size=batch_size,
        latency_samples=0,
        progress=False,
        image_cache=image_cache,
        image_cache_root=cache_root,
    )
    run = json.loads(result.run_json.read_text())
    run["call_s"] = time.perf_counter() - start
    return run


def _stat(values, scale: float = 1.0, fmt: str = "8.1f") -> str:
    v = np.asarray(values, dtype=np.float64) * scale
    digits = fmt.split(".")[-1]  # the range with the median's precision
    return f"{np.median(v):{fmt}}  [{v.min():.{digits}}-{v.max():.{digits}}]"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2048)
    parser.add_argument("--size", type=int, default=64, help="stored image side in pixels (PNG)")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cache_root = root / "cache"
        samples = make_samples(root, args.samples, args.size)
        n_batches = -(-args.samples // args.batch_size)
        print(
            f"{args.samples} samples, {args.size}x{args.size} PNG, batch {args.batch_size}, {n_batches} batches, "
            f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}"
        )

        cold = run_once(TrivialModel, samples, root / "cold", args.batch_size, cache_root)
        plain = run_once(TrivialModel, samples, root / "plain", args.batch_size, cache_root, image_cache=False)
        info = cold["image_cache"]
        print(
            f"\ncold image cache (first runner call; decoding {args.samples} PNGs on a thread pool): "
            f"build {info['build_s'] * 1e3:.0f} ms, whole call {cold['call_s'] * 1e3:.0f} ms "
            f"(built: {info['built']}, {np.prod(info['shape']) / 2**20:.1f} MiB)"
        )
        print(
            f"without the cache (--no-image-cache, decoding in the model process): batch phase "
            f"{plain['batch_phase_s'] * 1e3:.0f} ms, child predict {plain['predict_time_s'] * 1e3:.0f} ms, "
            f"decoding {plain['image_load_time_s'] * 1e3:.0f} ms, whole call {plain['call_s'] * 1e3:.0f} ms"
        )

        for cls in (TrivialModel, NullModel):
            model = cls()
            batches = cached_batches(samples, args.batch_size, cls.metadata.input_resolution, cache_root)
            rows = []
            for r in range(args.repeats):
                load = os.getloadavg()[0]
                direct, direct_cpu = in_process_predict_s(model, batches)
                run = run_once(cls, samples, root / f"{cls.__name__}-{r}", args.batch_size, cache_root)
                assert run["image_cache"]["used"] and not run["image_cache"]["built"]
                cpu = run["batch_phase_cpu"]
                rows.append(
                    {
                        "load": load,
                        "direct": direct,
                        "direct_cpu": direct_cpu,
                        "child": run["predict_time_s"],
                        "phase": run["batch_phase_s"],
                        "call": run["call_s"],
                        "slice": run["image_load_time_s"],
                        "parent_cpu": cpu["parent_s"],
                        "child_cpu": cpu["model_process_s"],
                        "child_predict_cpu": cpu["model_predict_s"],
                    }
                )
            col = {k: np.array([row[k] for row in rows]) for k in rows[0]}
            name = cls.metadata.name
            print(
                f"\n{name}: median [min-max] of {args.repeats} repeats, image cache warm; load average "
                f"(1 min) before each: {', '.join(f'{x:.2f}' for x in col['load'])}"
            )
            print(
                f"  in-process predict (model's own)   {_stat(col['direct'], 1e3)} ms  "
                f"({np.median(col['direct']) / n_batches * 1e3:.3f} ms per batch; CPU "
                f"{np.median(col['direct_cpu']) / n_batches * 1e3:.3f} ms per batch)"
            )
            print(f"  child's predict timing             {_stat(col['child'], 1e3)} ms")
            print(f"  batch preparation in the child     {_stat(col['slice'], 1e3)} ms  (views of the cache)")
            print(
                f"  runner batch phase                 {_stat(col['phase'], 1e3)} ms  "
                f"(runner cost {np.median(col['phase'] - col['direct']) / n_batches * 1e3:.3f} ms per batch)"
            )
            print(f"  runner whole call                  {_stat(col['call'], 1e3)} ms")
            own = col["parent_cpu"] + col["child_cpu"] - col["child_predict_cpu"]
            per = {k: col[k] / n_batches for k in ("parent_cpu", "child_cpu", "child_predict_cpu")}
            print(
                f"  CPU per batch, batch phase: runner process {_stat(per['parent_cpu'], 1e3, '.3f')} ms; "
                f"model process {_stat(per['child_cpu'], 1e3, '.3f')} ms, of which in predict "
                f"{_stat(per['child_predict_cpu'], 1e3, '.3f')} ms"
            )
            print(
                f"  runner's own CPU per batch         {_stat(own / n_batches, 1e3, '8.3f')} ms  "
                "(runner process + model process outside predict)"
            )
            if name != "null":
                wall = (col["phase"] - col["direct"]) / col["direct"]
                print(
                    f"  overhead, batch phase (wall)       {_stat(wall, 100)} %"
                    f"  (over the child's own predict time: "
                    f"{_stat((col['phase'] - col['child']) / col['child'], 100, '.1f')} %)"
                )
                total_cpu = col["parent_cpu"] + col["child_cpu"]
                print(
                    f"  overhead, batch phase (CPU)        "
                    f"{_stat((total_cpu - col['direct_cpu']) / col['direct_cpu'], 100)} %  "
                    f"(runner's own CPU over the child's predict CPU: "
                    f"{_stat(own / col['child_predict_cpu'], 100, '.1f')} %)"
                )
                call = (col["call"] - col["direct"]) / col["direct"]
                print(f"  overhead, whole call (wall)        {_stat(call, 100)} %")
            print(f"  throughput, batch phase            {_stat(args.samples / col['phase'], 1, '8.0f')} samples/s")
            print(f"  throughput, whole call             {_stat(args.samples / col['call'], 1, '8.0f')} samples/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
