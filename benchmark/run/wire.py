"""The messages of the model process to the runner: JSON and numpy arrays, never pickle.

The model process runs plugin code, so whatever it sends is hostile until checked.  A
``multiprocessing`` connection's ``send`` / ``recv`` pickle their objects, and unpickling runs
code: a plugin that wrote its own pickle to the results pipe ran code in the runner (the parent,
with the network and the truth).  Every message of the model process is therefore one
:func:`encode` frame, read with :func:`decode`:

- a 4-byte little-endian header length, a UTF-8 JSON header (the message, a list, with each
  numpy array replaced by ``{"__array__": i}``), then the arrays as ``.npy`` blocks, each read with
  ``allow_pickle=False`` (numbers, booleans and text only);
- a frame longer than :data:`MAX_MESSAGE_BYTES`, a header that is not JSON, an array marker that
  points nowhere, or an array of objects is refused with :class:`MalformedMessage`.

Messages from the runner to the model process stay pickled: the model process trusts its parent.
"""

from __future__ import annotations

import io
import json
import struct
from typing import Any

import numpy as np

from spbench.errors import PluginError

#: Largest message the runner reads from the model process (a batch's probabilities, features and
#: flags; 32 samples with 8 192 float32 features are 1 MiB).
MAX_MESSAGE_BYTES = 64 * 1024 * 1024
_ARRAY = "__array__"
_LENGTH = struct.Struct("<I")


class MalformedMessage(PluginError):
    """The model process sent something that is not a message of :mod:`spbench.run.wire`."""


def _plain(value: Any, arrays: list[np.ndarray]) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype == object:  # text the model gave as Python objects: as numpy text (or refused later)
            value = value.astype(str)
        arrays.append(value)
        return {_ARRAY: len(arrays) - 1}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _plain(v, arrays) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, arrays) for v in value]
    return value


def encode(message: tuple[Any, ...]) -> bytes:
    """One frame of ``message``: JSON for the structure, ``.npy`` blocks for its numpy arrays."""
    arrays: list[np.ndarray] = []
    header = json.dumps(_plain(list(message), arrays), allow_nan=True).encode("utf-8")
    out = io.BytesIO()
    out.write(_LENGTH.pack(len(header)))
    out.write(header)
    for array in arrays:
        block = io.BytesIO()
        np.save(block, array, allow_pickle=False)
        out.write(_LENGTH.pack(block.tell()))
        out.write(block.getvalue())
    return out.getvalue()


def _restore(value: Any, arrays: list[np.ndarray]) -> Any:
    if isinstance(value, dict):
        if set(value) == {_ARRAY}:
            index = value[_ARRAY]
            if not isinstance(index, int) or not 0 <= index < len(arrays):
                raise MalformedMessage(f"a message of the model process names array {index!r}, which it does not hold")
            return arrays[index]
        return {k: _restore(v, arrays) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore(v, arrays) for v in value]
    return value


def decode(frame: bytes) -> tuple[Any, ...]:
    """The message of one :func:`encode` frame; :class:`MalformedMessage` for anything else."""
    if len(frame) > MAX_MESSAGE_BYTES:
        raise MalformedMessage(f"a message of the model process holds {len(frame)} bytes; at most {MAX_MESSAGE_BYTES}")
    view = memoryview(frame)
    try:
        (size,) = _LENGTH.unpack_from(view, 0)
        header = json.loads(bytes(view[4 : 4 + size]).decode("utf-8"))
        offset = 4 + size
        arrays = []
        while offset < len(view):
            (length,) = _LENGTH.unpack_from(view, offset)
            block = bytes(view[offset + 4 : offset + 4 + length])
            if len(block) != length:
                raise ValueError("a truncated array block")
            arrays.append(np.load(io.BytesIO(block), allow_pickle=False))
            offset += 4 + length
    except (struct.error, UnicodeDecodeError, ValueError, EOFError, OSError) as exc:
        raise MalformedMessage(
            f"the model process sent a message that is not JSON and numpy arrays ({type(exc).__name__}: {exc}); "
            "nothing it sent was run"
        ) from None
    if not isinstance(header, list) or not header or not isinstance(header[0], str):
        raise MalformedMessage("the model process sent a message without a kind")
    return tuple(_restore(header, arrays))
