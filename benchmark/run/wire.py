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

The runner's tasks to the model process are frames of the same kind (:class:`Channel`, over pipes of a
process started with :mod:`subprocess`, so no multiprocessing pickle in either direction).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import select
import struct
import time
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


#: Each frame on a pipe is preceded by its length (8 bytes, little-endian).
_FRAME = struct.Struct("<Q")


class FrameTooLarge(MalformedMessage):
    """A frame announced more bytes than the reader takes."""


class Channel:
    """Frames of :func:`encode` over a pair of pipe file descriptors (``read_fd`` may be None: send only).

    Both directions use it: the parent's tasks to the model process and the model process's messages
    back.  Reading is incremental, so a half-written frame never blocks :meth:`poll`, and
    :meth:`receive` waits at most until its deadline for the rest of a frame.
    """

    def __init__(self, read_fd: int | None, write_fd: int | None) -> None:
        self.read_fd, self.write_fd = read_fd, write_fd
        self._buffer = bytearray()
        self._eof = False

    # ---------------------------------------------------------------- sending
    def send(self, message: tuple[Any, ...], wait: float | None = None) -> None:
        """Write one frame; BrokenPipeError when the reader is gone, TimeoutError when the pipe has not
        taken it within ``wait`` seconds (a reader that stopped reading cannot block the writer for ever)."""
        if self.write_fd is None:
            raise OSError("this channel cannot send")
        frame = encode(message)
        data = memoryview(_FRAME.pack(len(frame)) + frame)
        deadline = None if wait is None else time.monotonic() + wait
        while data:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise TimeoutError("the reader did not take the message in time")
            _, ready, _ = select.select([], [self.write_fd], [], left)
            if not ready:
                continue
            try:
                written = os.write(self.write_fd, data[: 1 << 16])  # at most a pipe's worth: never blocks long
            except BlockingIOError:
                continue
            data = data[written:]

    # ---------------------------------------------------------------- receiving
    def _complete(self, limit: int) -> bool:
        if len(self._buffer) < _FRAME.size:
            return False
        size: int = _FRAME.unpack_from(self._buffer, 0)[0]
        if size > limit:
            raise FrameTooLarge(f"a message of the model process announces {size} bytes; at most {limit}")
        return len(self._buffer) >= _FRAME.size + size

    def _read_some(self, wait: float | None) -> bool:
        """Read what is there within ``wait`` seconds; whether anything (or the end) came."""
        if self._eof or self.read_fd is None:
            return self._eof
        ready, _, _ = select.select([self.read_fd], [], [], None if wait is None else max(wait, 0.0))
        if not ready:
            return False
        chunk = os.read(self.read_fd, 1 << 20)
        if not chunk:
            self._eof = True
        self._buffer += chunk
        return True

    def poll(self, wait: float | None, limit: int = MAX_MESSAGE_BYTES) -> bool:
        """Whether a whole frame (or the end of the pipe) can be read within ``wait`` seconds."""
        deadline = None if wait is None else time.monotonic() + wait
        while True:
            if self._eof or self._complete(limit):
                return True
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return self._read_some(0) and (self._eof or self._complete(limit))
            self._read_some(left)

    def receive(self, wait: float | None = None, limit: int = MAX_MESSAGE_BYTES) -> tuple[Any, ...]:
        """The next message; TimeoutError after ``wait`` seconds, EOFError at the end of the pipe,
        :class:`MalformedMessage` for a frame that is too large or not a message."""
        if not self.poll(wait, limit):
            raise TimeoutError("no message within the time limit")
        if not self._complete(limit):
            raise EOFError("the pipe ended")
        (size,) = _FRAME.unpack_from(self._buffer, 0)
        frame = bytes(self._buffer[_FRAME.size : _FRAME.size + size])
        del self._buffer[: _FRAME.size + size]
        return decode(frame)

    def close(self) -> None:
        for fd in (self.read_fd, self.write_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.read_fd = self.write_fd = None
