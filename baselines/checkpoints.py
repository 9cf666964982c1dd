"""The trained-checkpoint cache of the paper-style baselines (train once, evaluate many times).

A training run is identified by what determines its weights: the model's
name and version, its options (those that change training; not ``threads``,
``device`` or where files go), the seed, the SHA-256 of a weights file (passed
by the model in ``extra``), and the data ``fit`` receives --
the SHA-256 of every train and validation image file's *bytes* with its
gaze and label, in order.  Paths and sample ids are not part of the key
(the runner hands validation images under opaque per-run names), so the same
split of the same rendered dataset hits the same entry from any run folder,
and a re-rendered or different dataset (e.g. ``--appearance random``) never
does.

Layout: ``$SPBENCH_CACHE/paper-models/<model>/<key>/`` (default
``~/.cache/spbench/paper-models``; the runner's model process keeps
``SPBENCH_*`` variables) holding ``model.pt`` (the kept weights and what is
needed to rebuild the model), ``state.pt`` (the per-epoch training state a
killed run resumes from), ``curve.csv``, ``curve.png`` and ``info.json``.
A lock file serialises two runs training the same entry.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from spbench.plugin import LabelledSamples

#: Options that never change the trained weights (left out of the key).
NON_TRAINING_OPTIONS = frozenset({"threads", "device", "cache", "checkpoint", "save", "batch_size_predict"})


def cache_root() -> Path:
    """``$SPBENCH_CACHE/paper-models`` (default ``~/.cache/spbench/paper-models``)."""
    env = os.environ.get("SPBENCH_CACHE")
    base = Path(env).expanduser() if env else Path.home() / ".cache" / "spbench"
    return base / "paper-models"


def _file_digest(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def data_digest(samples: LabelledSamples) -> str:
    """SHA-256 over (image bytes digest, gaze, label) of every sample of a ``LabelledSamples``, in order."""
    h = hashlib.sha256()
    focus = np.asarray(samples.focus, dtype=np.float64).reshape(len(samples), 2)
    labels = np.asarray(samples.labels, dtype=np.int64)
    for i, path in enumerate(samples.image_paths):
        h.update(f"{_file_digest(path)}|{focus[i, 0]!r}|{focus[i, 1]!r}|{int(labels[i])}\n".encode())
    return h.hexdigest()


def run_key(
    model: str,
    version: str,
    options: Mapping[str, Any],
    seed: int,
    train: LabelledSamples,
    val: LabelledSamples,
    extra: Mapping[str, Any] | None = None,
) -> str:
    """The cache key (24 hex digits) of one training run; see the module docstring."""
    kept = {k: v for k, v in sorted(options.items()) if k not in NON_TRAINING_OPTIONS}
    record = {
        "model": model,
        "version": version,
        "options": kept,
        "seed": int(seed),
        "train": data_digest(train),
        "val": data_digest(val),
        "extra": extra or {},
    }
    text = json.dumps(record, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def entry_dir(model: str, key: str, root: str | Path | None = None) -> Path:
    return (Path(root) if root is not None else cache_root()) / model / key


@contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``folder/.lock`` (blocks while another process trains this entry)."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
