"""Parallel loops: row blocks on threads, whole tasks on processes.

- :func:`map_blocks`, :func:`run_all`: the large-N loops of the metrics and
  calibrators.  numpy releases the GIL inside its kernels (argmax, take,
  searchsorted, ufuncs), so per-row work over blocks of rows runs on a few
  threads at once.  Callers only ever combine the blocks' results in block
  order (or write them into disjoint slices of one output array), so a result
  never depends on the number of threads.
- :func:`process_map`: independent tasks that hold the GIL (re-scoring whole
  submissions, drawing a site's figures with matplotlib) on worker processes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from spbench.errors import SpbenchError
from spbench.system.spawn import spawn_context

#: At most this many worker threads (the scoring machine has 2 cores).
MAX_THREADS = 4

_POOL: ThreadPoolExecutor | None = None
_T = TypeVar("_T")


def n_threads() -> int:
    """Threads the row-block loops use: the CPUs this process may run on, capped."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cpus, MAX_THREADS))


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=n_threads(), thread_name_prefix="spbench-rows")
    return _POOL


def map_blocks(fn: Callable[[int, int], _T], n_rows: int, block: int) -> list[_T]:
    """``[fn(start, stop) for each block of rows]`` in block order, on the thread
    pool when there is more than one block and more than one thread."""
    bounds = [(s, min(s + block, n_rows)) for s in range(0, n_rows, block)]
    if len(bounds) < 2 or n_threads() < 2:
        return [fn(s, e) for s, e in bounds]
    return list(_pool().map(lambda b: fn(*b), bounds))


def split_rows(n_rows: int, min_rows: int) -> int:
    """Block size that gives each thread about one contiguous share of the rows
    (at least ``min_rows`` per block, so small inputs stay in one block)."""
    threads = n_threads()
    return max(min_rows, -(-n_rows // threads))


def run_all(tasks: Iterable[Callable[[], _T]]) -> list[_T]:
    """Run independent no-argument callables on the pool; results in order."""
    todo = list(tasks)
    if len(todo) < 2 or n_threads() < 2:
        return [t() for t in todo]
    return [f.result() for f in [_pool().submit(t) for t in todo]]


class WorkerCrashed(SpbenchError):
    """A worker process of :func:`process_map` died (a signal, the memory limit, an illegal
    instruction under a forced ``OPENBLAS_CORETYPE``) before returning its task."""


def process_map(
    fn: Callable[..., _T],
    items: Iterable[tuple[Any, ...]],
    jobs: int,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> list[_T]:
    """``[fn(*args) for args in items]``, on up to ``jobs`` worker processes when there are two
    tasks or more (in this process otherwise); results in the order of ``items``.
    ``progress(done, total)`` is called after each task.

    ``fn`` must be a module-level function of an importable module (not ``__main__``) and its
    arguments picklable.  Workers are spawned, not forked: the parent may hold BLAS or torch
    threads, which a fork can deadlock; and they never import the caller's ``__main__``
    (:func:`spbench.system.spawn.spawn_context`), so a script without a main guard and a notebook
    can call this.  Each worker imports ``fn``'s module first (about a second for the
    site's), so it pays for tasks of a second or more.  A worker that dies raises
    :class:`WorkerCrashed` (one line, not a pool traceback).
    """
    work = list(items)
    total = len(work)
    if jobs <= 1 or total < 2:
        out: list[_T] = []
        for done, args in enumerate(work, 1):
            out.append(fn(*args))
            if progress is not None:
                progress(done, total)
        return out
    results: dict[int, _T] = {}
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, total), mp_context=spawn_context()) as pool:
            futures = {pool.submit(fn, *args): k for k, args in enumerate(work)}
            for done, future in enumerate(as_completed(futures), 1):
                results[futures[future]] = future.result()
                if progress is not None:
                    progress(done, total)
    except BrokenProcessPool:
        raise WorkerCrashed(
            f"a worker process of {fn.__name__} died before finishing its task (killed by a signal, out of "
            "memory, or an instruction this CPU lacks, e.g. a forced OPENBLAS_CORETYPE); run again with "
            "--jobs 1 to see the error in this process"
        ) from None
    return [results[k] for k in range(total)]
