"""GraspSynth generation throughput: the local process pool against Ray tasks, 1 and 2 workers.

    python perf/bench_ray.py --size small            # local 1, local 2, ray 1, ray 2 (one run each)
    python perf/bench_ray.py --size tiny --repeats 2

Each variant generates from scratch into a fresh temporary folder with
:func:`spbench.data.graspsynth.generate` (the code path of ``spbench data
generate``): ``local N`` with ``workers=N`` (a spawn pool), ``ray N`` with
``--executor ray`` on a local Ray instance started with ``num_cpus=N`` (so at
most N chunk tasks run at once).  Ray's start-up (``ray.init``) is timed apart
and not counted in the throughput; worker start-up inside the first tasks is.
The variants run one after another in one process; the load average is
sampled every 5 s (the machine may be shared: a load above the core count
means the workers did not have the cores to themselves).  At the end the
files of all variants are compared (they must be byte-identical).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path


def tree_hash(root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file():
            digest.update(str(path.relative_to(root)).encode() + hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


class LoadSampler:
    def __init__(self, every: float = 5.0):
        self.samples, self.every, self._stop = [], every, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(self.every):
            self.samples.append(os.getloadavg()[0])

    def __enter__(self):
        self.samples.append(os.getloadavg()[0])
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def run_variant(kind: str, workers: int, config, out: Path) -> dict:
    from spbench.data.graspsynth import generate, load_metadata

    init_s = 0.0
    with LoadSampler() as load:
        if kind == "local":
            start = time.perf_counter()
            generate(out, config, workers=workers, progress=False)
            wall = time.perf_counter() - start
        else:
            import ray  # optional extra spbench[ray]

            from spbench.jobs.executors import RayChunkMap, worker_env

            t0 = time.perf_counter()
            ray.init(
                num_cpus=workers, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": worker_env()}
            )
            init_s = time.perf_counter() - t0
            try:
                start = time.perf_counter()
                generate(out, config, progress=False, executor=RayChunkMap(ray))
                wall = time.perf_counter() - start
            finally:
                ray.shutdown()
    n = len(load_metadata(out))
    return {
        "variant": f"{kind} {workers}",
        "images": n,
        "wall_s": wall,
        "images_per_s": n / wall,
        "ray_init_s": init_s,
        "load_mean": statistics.mean(load.samples),
        "load_max": max(load.samples),
        "hash": tree_hash(out),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="small", choices=["tiny", "small", "full"])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--variants", default="local 1,local 2,ray 1,ray 2")
    args = parser.parse_args()

    from spbench.data.graspsynth import GenerationConfig

    config = GenerationConfig(size=args.size)
    variants = [(v.split()[0], int(v.split()[1])) for v in args.variants.split(",")]
    print(f"GraspSynth {args.size}, {os.cpu_count()} CPUs, load before: {os.getloadavg()}")
    rows = []
    for repeat in range(args.repeats):
        for kind, workers in variants:  # interleaved over repeats: drift in the machine's load hits all
            out = Path(tempfile.mkdtemp(prefix=f"bench-ray-{kind}{workers}-"))
            try:
                row = run_variant(kind, workers, config, out / "data")
            finally:
                shutil.rmtree(out, ignore_errors=True)
            rows.append(row)
            print(
                f"  [{repeat}] {row['variant']:<8} {row['images']} images in {row['wall_s']:7.1f} s = "
                f"{row['images_per_s']:6.1f} img/s   (ray.init {row['ray_init_s']:4.1f} s, load mean "
                f"{row['load_mean']:.1f} max {row['load_max']:.1f})",
                flush=True,
            )
    print(f"\n{'variant':<10}{'img/s (median)':>16}{'wall s':>10}{'vs local 1':>12}")
    base = (
        statistics.median(r["images_per_s"] for r in rows if r["variant"] == "local 1")
        if any(r["variant"] == "local 1" for r in rows)
        else None
    )
    for kind, workers in variants:
        mine = [r for r in rows if r["variant"] == f"{kind} {workers}"]
        ips = statistics.median(r["images_per_s"] for r in mine)
        rel = f"{ips / base:.2f}x" if base else "n/a"
        print(
            f"{kind + ' ' + str(workers):<10}{ips:>16.1f}{statistics.median(r['wall_s'] for r in mine):>10.1f}{rel:>12}"
        )
    hashes = {r["hash"] for r in rows}
    print(f"\nfiles byte-identical across all variants: {len(hashes) == 1}")


if __name__ == "__main__":
    main()
