"""What a run is, before anything runs: the work order, shards, batches, opaque ids and the plan.

Pure functions of the samples table and the settings (nothing here touches the
output folder or the model): the deterministic work order (:func:`work_order`),
the contiguous shard of it (:func:`shard_bounds`, :func:`parse_shard`), its
batches (:func:`chunk_bounds`), the opaque ids the model sees
(:func:`model_ids`, :func:`to_real_ids`), the checks of a samples table
(:func:`samples_problems`) and the plan's fingerprint that every chunk file
records (:func:`plan_fingerprint`).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spbench.errors import InvalidInputError, describe_ids

if TYPE_CHECKING:
    import pandas as pd

#: Canonical order of splits in the work list.
SPLIT_ORDER = ("val", "test", "train")
#: Columns a samples table must have.
SAMPLE_COLUMNS = ("sample_id", "split", "image", "gaze_x", "gaze_y")
PLAN_VERSION = 2  # 2: batches in an order, under ids, drawn from the run's secret


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"1/4"`` -> (1, 4): shard index 0..n-1 of n.  None stays None."""
    if text is None or text == "":
        return None
    try:
        i_text, n_text = str(text).split("/")
        i, n = int(i_text), int(n_text)
    except ValueError:
        raise InvalidInputError(f"--shard {text!r}: expected 'i/n' with integers, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise InvalidInputError(f"--shard {text!r}: expected 0 <= i < n (shards are numbered from 0)")
    return i, n


def shard_bounds(n_samples: int, shard: tuple[int, int] | None) -> tuple[int, int]:
    """[start, stop) of shard ``(i, n)`` in a work list of ``n_samples``: contiguous, sizes differ by <= 1."""
    if shard is None:
        return 0, n_samples
    i, n = shard
    base, extra = divmod(n_samples, n)
    start = i * base + min(i, extra)
    return start, start + base + (1 if i < extra else 0)


def chunk_bounds(n_samples: int, batch_size: int) -> list[tuple[int, int]]:
    """[start, stop) of each batch (= chunk) over ``n_samples`` rows."""
    return [(s, min(s + batch_size, n_samples)) for s in range(0, n_samples, batch_size)]


def model_ids(n: int, offset: int = 0) -> list[str]:
    """The opaque sample ids the model sees: ``q{position:06d}`` for positions offset..offset+n-1.

    Positions are those of the run's deterministic (unsharded) work order, so a
    sample has the same model-facing id in every shard and on every resume, and
    the id says nothing about the sample (a real id may name its object type).
    """
    return [f"q{k:06d}" for k in range(offset, offset + n)]


def draw_secret() -> bytes:
    """A run's secret: 32 random bytes (:mod:`secrets`) that the runner keeps and the model never sees."""
    return secrets.token_bytes(32)


def _keyed(secret: bytes, domain: bytes, ids: Sequence[str]) -> list[str]:
    return [hmac.new(secret, domain + str(i).encode(), hashlib.sha256).hexdigest() for i in ids]


def secret_ids(secret: bytes, ids: Sequence[str], prefix: str = "q") -> list[str]:
    """The ids the model sees for ``ids``: ``prefix`` + 16 hex digits of an HMAC of the real id under the
    run's ``secret``.  Unrelated to the real id, to its position and to the ids of another ``prefix``
    (``v`` for fit's validation samples, ``q`` for the batches): without the secret, nothing joins them."""
    digests = _keyed(secret, prefix.encode() + b"\0", ids)
    out = [f"{prefix}{d[:16]}" for d in digests]
    if len(set(out)) != len(out):  # 64 bits: never in practice; refuse rather than merge two samples
        raise InvalidInputError("two samples drew the same model-facing id; rerun (a new secret is drawn)")
    return out


def secret_order(secret: bytes, ids: Sequence[str], domain: str = "order") -> np.ndarray:
    """A permutation of ``range(len(ids))`` drawn from ``secret``: position p of the run holds row
    ``order[p]`` of ``ids``.  The same secret and ids give the same order (a resumed run); the work order
    (val, test, each by sample id) cannot be read from it."""
    keys = _keyed(secret, domain.encode() + b"\0", ids)
    return np.asarray(sorted(range(len(ids)), key=keys.__getitem__), dtype=np.int64)


def to_real_ids(returned: object, real_of: dict[str, str]) -> np.ndarray:
    """Map the ids a model returned (``ModelOutput.sample_ids``) back to real sample ids.

    An id the runner never gave out is kept as it is, so that validation
    reports it as a sample that is not in the batch.
    """
    texts = np.asarray(returned).astype(str).reshape(-1)
    return np.array([real_of.get(t, t) for t in texts.tolist()], dtype=object).astype(str)


def ids_hash(ids: Sequence[str]) -> str:
    """SHA-256 of an ordered list of sample ids."""
    digest = hashlib.sha256()
    for sample_id in ids:
        digest.update(str(sample_id).encode() + b"\n")
    return digest.hexdigest()


def work_order(samples: pd.DataFrame, splits: Sequence[str]) -> pd.DataFrame:
    """Rows of ``splits``, in :data:`SPLIT_ORDER` and then by sample id: independent of row order."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    wanted = [s for s in SPLIT_ORDER if s in set(splits)]
    parts = [samples[samples["split"] == s].sort_values("sample_id", kind="stable") for s in wanted]
    return pd.concat(parts, ignore_index=True) if parts else samples.iloc[:0]


def samples_problems(
    samples: pd.DataFrame, splits: Sequence[str], *, source: str = "samples", check_files: bool = True
) -> list[str]:
    """Problems with a samples table for evaluating ``splits`` (empty if fine)."""
    missing = [c for c in SAMPLE_COLUMNS if c not in samples.columns]
    if missing:
        return [f"{source}: missing columns {', '.join(missing)}; expected {', '.join(SAMPLE_COLUMNS)}"]
    problems: list[str] = []
    unknown = sorted(set(splits) - set(SPLIT_ORDER))
    if unknown:
        problems.append(f"{source}: unknown splits {', '.join(unknown)}; expected some of train, val, test")
    ids = samples["sample_id"].astype(str)
    dup = ids[ids.duplicated()].unique()
    if len(dup):
        problems.append(f"{source}: duplicate sample ids {describe_ids(dup)}")
    present = set(samples["split"].astype(str))
    absent = [s for s in splits if s not in present]
    if absent:
        problems.append(
            f"{source}: no samples in split(s) {', '.join(absent)}; present: {', '.join(sorted(present)) or 'none'}"
        )
    rows = samples[samples["split"].isin(list(splits))]
    gaze = rows[["gaze_x", "gaze_y"]].to_numpy(dtype=np.float64)
    bad = ~np.isfinite(gaze).all(axis=1) | (gaze < 0).any(axis=1) | (gaze > 1).any(axis=1)
    if bad.any():
        problems.append(
            f"{source}: gaze of samples {describe_ids(rows['sample_id'][bad].astype(str))} is "
            "outside [0, 1]; expected normalised (x, y)"
        )
    if check_files:
        paths = rows["image"].astype(str).to_numpy()
        exists = np.fromiter((os.path.isfile(p) for p in paths), dtype=bool, count=len(paths))
        if not exists.all():
            problems.append(
                f"{source}: image files of samples "
                f"{describe_ids(rows['sample_id'][~exists].astype(str))} not found "
                f"(first: {paths[~exists][0]})"
            )
    return problems


def plan_fingerprint(plan: dict[str, Any]) -> str:
    """SHA-256 of a plan (canonical JSON): what every chunk file of the run records."""
    return hashlib.sha256(json.dumps(plan, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _describe_plan(plan: dict[str, Any]) -> str:
    keys = ("spec", "model_kwargs", "seed", "split_hash", "toolkit_version")
    return ", ".join(f"{k} {_short(plan.get(k))}" for k in keys if k in plan)


def _short(value: object) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data: dict[str, Any] = json.loads(path.read_text())
        return data
    except (OSError, ValueError):
        return {}
