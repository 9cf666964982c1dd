"""Row-wise numerics shared by the calibrators: logs, softmax, the per-row NLL,
blocked transforms and the float32 packing of stored matrices.

All inputs are float64 ``(N, K)`` arrays unless said otherwise; none of these
functions checks its inputs (the calibrators' ``fit`` / ``transform`` do).
"""

from __future__ import annotations

import base64
import math
from collections.abc import Callable
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from spbench.system.parallel import map_blocks

#: float64 arrays: probabilities, log-probabilities, logits, features, fitted parameters.
FloatArray = NDArray[np.float64]
#: integer arrays: labels, class and row indices.
IntArray = NDArray[np.int64]

#: Probabilities are clipped to this before ``log`` so that p = 0 stays finite.
PROB_FLOOR = 1e-12


def _log_probs(probs: FloatArray) -> FloatArray:
    """log of probabilities, with p = 0 clipped to :data:`PROB_FLOOR` (finite logs)."""
    logp: FloatArray = np.log(np.maximum(probs, PROB_FLOOR))
    return logp


@overload
def _nll_rows(
    z: FloatArray, labels: IntArray, *, with_probs: Literal[True] = True
) -> tuple[FloatArray, FloatArray]: ...
@overload
def _nll_rows(z: FloatArray, labels: IntArray, *, with_probs: Literal[False]) -> tuple[FloatArray, None]: ...


def _nll_rows(z: FloatArray, labels: IntArray, *, with_probs: bool = True) -> tuple[FloatArray, FloatArray | None]:
    """Per-row NLL (nats) of ``softmax(z)`` at ``labels``, and ``softmax(z)``
    (``None`` when ``with_probs`` is False).

    The NLL is ``(z_max − z_y) + log1p(Σ_{k ≠ argmax} exp(z_k − z_max))``,
    so a very confident correct row gets a tiny positive loss instead of
    rounding to 0: the temperature search then sees the NLL keep falling
    rather than a flat zero.  Entries are read and written through flat
    indices (``row · K + column``): the same values as ``z[rows, cols]``
    without numpy's slower two-array fancy indexing.
    """
    z = np.ascontiguousarray(z)
    n, k = z.shape
    flat = z.reshape(-1)
    base = np.arange(n, dtype=np.intp) * k
    at_top = base + z.argmax(axis=1)
    m = flat[at_top]
    e = z - m[:, None]
    np.exp(e, out=e)
    e_flat = e.reshape(-1)
    e_flat[at_top] = 0.0
    rest = e.sum(axis=1)
    nll = (m - flat[base + labels]) + np.log1p(rest)
    if not with_probs:
        return nll, None
    e_flat[at_top] = 1.0
    e /= (1.0 + rest)[:, None]
    return nll, e


#: Rows per block of the calibrators' row-wise transforms: inputs up to this
#: size are transformed in one piece, exactly as before; larger ones block by
#: block into one output (bounded temporaries at 10^6 rows, and in parallel).
TRANSFORM_BLOCK = 65536


def _f64(block: NDArray[np.floating]) -> FloatArray:
    return block.astype(np.float64, copy=False)


def _by_row_blocks(fn: Callable[[NDArray[np.floating]], FloatArray], p: NDArray[np.floating]) -> FloatArray:
    """``fn(p)`` for a row-wise ``fn`` returning (rows, K) float64, computed over
    blocks of :data:`TRANSFORM_BLOCK` rows into one preallocated array."""
    n = p.shape[0]
    if n <= TRANSFORM_BLOCK:
        return fn(p)
    out = np.empty(p.shape, dtype=np.float64)

    def work(start: int, stop: int) -> None:
        out[start:stop] = fn(p[start:stop])

    with threadpool_limits(limits=1, user_api="blas"):  # (rows, K) @ (K, K): threads only contend
        map_blocks(work, n, TRANSFORM_BLOCK)
    return out


def _softmax_rows(z: FloatArray) -> FloatArray:
    e = np.exp(z - z.max(axis=1, keepdims=True))
    probs: FloatArray = e / e.sum(axis=1, keepdims=True)
    return probs


def _l2_normalise(x: FloatArray) -> FloatArray:
    # The epsilon keeps an all-zero vector at zero instead of NaN.
    unit: FloatArray = x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-12)
    return unit


def _float_list(arr: ArrayLike) -> list[object]:
    """Nested lists of Python floats (JSON-able), of any shape."""
    values: list[object] = np.asarray(arr, dtype=np.float64).tolist()
    return values


def _as_float32_values(arr: FloatArray) -> FloatArray:
    """float64 array holding float32-representable values (what is stored)."""
    return np.asarray(arr, dtype=np.float32).astype(np.float64)


def _pack_float32(arr: FloatArray) -> dict[str, object]:
    """A matrix as little-endian float32 bytes in base64: ~4x smaller JSON than
    decimal lists, and exact for values from :func:`_as_float32_values`."""
    data = np.ascontiguousarray(arr, dtype="<f4")
    return {"dtype": "float32", "shape": list(data.shape), "base64": base64.b64encode(data.tobytes()).decode("ascii")}


def _unpack_float32(obj: object) -> FloatArray:
    if not isinstance(obj, dict) or obj.get("dtype") != "float32":
        raise ValueError("expected {'dtype': 'float32', 'shape': [...], 'base64': ...}")
    shape = tuple(int(v) for v in obj["shape"])
    flat = np.frombuffer(base64.b64decode(obj["base64"], validate=True), dtype="<f4")
    if flat.size != math.prod(shape):
        raise ValueError(f"base64 data holds {flat.size} values, shape {list(shape)} needs {math.prod(shape)}")
    arr = flat.reshape(shape).astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("stored matrix contains NaN or Inf")
    return arr


#: Rows per block in the large-N loops (8192 × 13 float64 = 0.8 MB: stays in cache).
_ROW_BLOCK = 8192
