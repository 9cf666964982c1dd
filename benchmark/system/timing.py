"""Measured per-sample latency of a model on this machine (docs/protocol.md §5).

A prosthesis classifies one camera frame at a time, so latency is timed at
batch size 1: ``warmup`` untimed calls (caches, lazy initialisation, JIT),
then one timed ``predict`` call per sample on ``n`` fixed samples.  Only the
``predict`` call is timed (images are decoded beforehand), with
``time.perf_counter_ns``.

Threads are pinned while timing, because a model's CPU latency depends on
how many cores its BLAS / OpenMP / torch pools use and a shared machine
otherwise gives numbers that move from run to run.  The default is **one
thread** (``DEFAULT_THREADS``): reproducible and closest to a small edge CPU.
Pinning uses ``threadpoolctl`` (OpenBLAS, MKL, OpenMP pools already loaded),
``torch.set_num_threads`` when torch is imported, and sets
``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` for
libraries loaded later.  The setting is recorded in ``latency.json``.

These figures describe *this* machine.  A model whose metadata names a device
profile (``latency_source``) is routed with the profile's distribution
instead; the routing report says which one it used.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

_In = TypeVar("_In")

if TYPE_CHECKING:  # annotations only: the plugin interface is a later stage
    from spbench.plugin import Batch, GraspModel

#: Threads used while timing unless told otherwise (see the module docstring).
DEFAULT_THREADS = 1
#: Untimed calls before timing starts.
DEFAULT_WARMUP = 5
#: Timed samples (one predict call each).
DEFAULT_SAMPLES = 50

_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass(frozen=True)
class LatencyResult:
    """Per-sample latencies in milliseconds (``raw_ms`` in sample order) and their summary."""

    raw_ms: np.ndarray
    sample_ids: tuple[str, ...]
    warmup: int
    threads: int
    timer: str = "perf_counter_ns"

    @property
    def median_ms(self) -> float:
        return float(np.median(self.raw_ms)) if len(self.raw_ms) else float("nan")

    @property
    def p95_ms(self) -> float:
        """95th percentile (linear interpolation between order statistics)."""
        return float(np.percentile(self.raw_ms, 95)) if len(self.raw_ms) else float("nan")

    @property
    def mean_ms(self) -> float:
        return float(np.mean(self.raw_ms)) if len(self.raw_ms) else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form stored in ``latency.json``."""
        return {
            "source": "measured",
            "batch_size": 1,
            "unit": "ms",
            "n_samples": len(self.raw_ms),
            "warmup": self.warmup,
            "threads": self.threads,
            "timer": self.timer,
            "median_ms": self.median_ms,
            "p95_ms": self.p95_ms,
            "mean_ms": self.mean_ms,
            "std_ms": float(np.std(self.raw_ms, ddof=1)) if len(self.raw_ms) > 1 else float("nan"),
            "min_ms": float(np.min(self.raw_ms)) if len(self.raw_ms) else float("nan"),
            "max_ms": float(np.max(self.raw_ms)) if len(self.raw_ms) else float("nan"),
            "sample_ids": list(self.sample_ids),
            "raw_ms": [float(v) for v in self.raw_ms],
        }


@contextmanager
def pinned_threads(threads: int) -> Iterator[dict[str, object]]:
    """Limit BLAS/OpenMP/torch thread pools to ``threads`` inside the block; restore afterwards.

    Yields a dict describing what was pinned (for ``latency.json``).
    """
    env: dict[str, str] = {}
    applied: dict[str, object] = {"threads": threads, "env": env, "threadpoolctl": None, "torch": None}
    old_env = {k: os.environ.get(k) for k in _THREAD_ENV}
    for key in _THREAD_ENV:
        os.environ[key] = str(threads)
        env[key] = str(threads)
    torch = sys.modules.get("torch")
    old_torch = None
    if torch is not None and hasattr(torch, "set_num_threads"):
        old_torch = torch.get_num_threads()
        torch.set_num_threads(threads)
        applied["torch"] = threads
    limiter = threadpool_limits(limits=threads)  # threadpoolctl is a core dependency
    applied["threadpoolctl"] = sorted({str(p.get("internal_api", "?")) for p in threadpool_info()})
    try:
        yield applied
    finally:
        limiter.restore_original_limits()
        if torch is not None and old_torch is not None:
            torch.set_num_threads(old_torch)
        for key, value in old_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def time_calls(
    call: Callable[[_In], object],
    inputs: Sequence[_In],
    *,
    warmup: int,
    synchronize: Callable[[], None] | None = None,
) -> np.ndarray:
    """Run ``call`` on ``inputs[i % len]`` ``warmup`` times untimed, then once per input timed.

    ``synchronize`` (a GPU's ``torch.cuda.synchronize``) is called before the clock
    starts and before it stops, so a call's queued device work counts in its time.
    Returns (len(inputs),) float64 milliseconds.
    """
    sync = synchronize or (lambda: None)
    for i in range(warmup):
        call(inputs[i % len(inputs)])
    raw = np.empty(len(inputs), dtype=np.float64)
    for i, item in enumerate(inputs):
        sync()
        start = time.perf_counter_ns()
        call(item)
        sync()
        raw[i] = (time.perf_counter_ns() - start) / 1e6
    return raw


def measure_latency(
    model: GraspModel,
    batches: Sequence[Batch],
    *,
    warmup: int = DEFAULT_WARMUP,
    threads: int = DEFAULT_THREADS,
    synchronize: Callable[[], None] | None = None,
) -> tuple[LatencyResult, dict[str, object]]:
    """Time ``model.predict`` on each single-sample :class:`~spbench.plugin.Batch` in ``batches``.

    ``synchronize``: see :func:`time_calls` (None on the CPU).
    Returns the result and a description of the thread pinning applied.
    """
    if any(len(b) != 1 for b in batches):
        raise ValueError("latency is measured at batch size 1")
    if threads < 1:
        raise ValueError(f"threads must be >= 1; got {threads}")
    with pinned_threads(threads) as applied:
        raw = time_calls(model.predict, list(batches), warmup=warmup if batches else 0, synchronize=synchronize)
    ids = tuple(b.sample_ids[0] for b in batches)
    timer = "perf_counter_ns" if synchronize is None else "perf_counter_ns, device synchronised before and after"
    return LatencyResult(raw_ms=raw, sample_ids=ids, warmup=warmup, threads=threads, timer=timer), applied


def pick_latency_samples(n_available: int, n: int) -> np.ndarray:
    """``n`` positions spread evenly over ``n_available`` (deterministic, no seed needed)."""
    n = min(n, n_available)
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.linspace(0, n_available - 1, n).round().astype(np.int64))


def read_latency(path: str | Path) -> dict[str, Any]:
    """Read a ``latency.json`` written by the runner (raw values as a float64 array)."""
    data: dict[str, Any] = json.loads(Path(path).read_text())
    data["raw_ms"] = np.asarray(data.get("raw_ms", []), dtype=np.float64)
    return data
