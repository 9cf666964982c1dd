"""glibc malloc settings that reuse large blocks instead of mapping and unmapping them per call.

By default glibc serves every block above its mmap threshold (at most 32 MiB, raised dynamically
from 128 KiB) with its own ``mmap`` and returns it with ``munmap`` when freed, so code that
allocates and frees large arrays in a loop (a network's activations per batch, the (N, K)
temporaries of scoring) touches fresh pages every time: on a 2-core AMD EPYC the EfficientNet-Lite0
forward pass took 38 ms an image at batch 32 with the defaults and 10 ms with large blocks kept
(``docs/performance.md``, "The main job").  Nothing numeric changes: the same arithmetic on other
addresses.

:data:`MALLOC_DEFAULTS` is what the model process is started with (as environment variables, read
by glibc at start-up); :func:`tune_malloc` applies the same settings to a running process with
``mallopt`` (``perf/bench_models.py`` calls it, to time models as the model process runs them).
The CLI's own process keeps glibc's defaults: scoring gains nothing from them (10⁶ rows: 11.9 s
tuned, 11.6 s not) and would hold about 40 MB more at its peak.  Both leave everything as it is when the user set any
``MALLOC_*`` variable or ``GLIBC_TUNABLES``, or ``SPBENCH_MALLOC=default``, and off glibc.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping

#: Environment form, for a process about to start (parsed by glibc as size_t).
MALLOC_DEFAULTS = {
    "MALLOC_MMAP_THRESHOLD_": str(1024 * 1024 * 1024),
    "MALLOC_TRIM_THRESHOLD_": str(4 * 1024 * 1024 * 1024),
    "MALLOC_TOP_PAD_": str(256 * 1024 * 1024),
}
# mallopt's parameter numbers (malloc.h) and values (a C int: at most 2**31 - 1)
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
_MALLOPT = ((_M_MMAP_THRESHOLD, 1 << 30), (_M_TRIM_THRESHOLD, (1 << 31) - 1), (_M_TOP_PAD, 256 << 20))


def user_chose(environ: Mapping[str, str] | None = None) -> bool:
    """Whether the environment already says how malloc should behave (then nothing is changed)."""
    environ = os.environ if environ is None else environ
    return (
        any(k.startswith("MALLOC_") for k in environ)
        or "GLIBC_TUNABLES" in environ
        or environ.get("SPBENCH_MALLOC", "").strip().lower() == "default"
    )


def tune_malloc() -> bool:
    """Apply :data:`MALLOC_DEFAULTS` to this process with ``mallopt``; True if it did."""
    if not sys.platform.startswith("linux") or user_chose():
        return False
    try:
        import ctypes  # lazy: a Python built without _ctypes runs everything else

        libc = ctypes.CDLL("libc.so.6")
        return all(libc.mallopt(param, value) == 1 for param, value in _MALLOPT)
    except (OSError, AttributeError):  # not glibc (musl, ...): its allocator, its defaults
        return False
