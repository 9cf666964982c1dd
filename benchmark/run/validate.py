"""Checking the model's batch outputs against PROTOCOL §3 in the parent, before they are kept.

One batch (:func:`_validate_batch`, rows reordered when the model names them),
or a block of consecutive batches in one vectorised pass
(:func:`validate_block`) that falls back to batch by batch only to name the
first failing batch; every batch must match the first one's outputs
(:func:`_signature`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from spbench.errors import InvalidPredictionsError, describe_ids
from spbench.tables.predictions import Payload, Predictions, concat_flags, validate_output

#: (feature shape after N or None, whether latency_ms is given, flag names): see :func:`_signature`.
Signature = tuple[tuple[int, ...] | None, bool, tuple[str, ...]]


def _validate_batch(payload: Payload, ids: tuple[str, ...], *, n_classes: int, source: str) -> Predictions:
    """Check one batch's output against the contract; rows reordered to ``ids`` if the model named them."""
    probs, features, latency = payload["probs"], payload["features"], payload["latency_ms"]
    flags = payload.get("flags")
    returned = payload.get("sample_ids")
    if returned is not None:
        returned = np.asarray(returned).astype(str)
        expected = set(ids)
        missing = [i for i in ids if i not in set(returned)]
        extra = sorted(set(returned) - expected)
        problems: list[str] = []
        if missing:
            problems.append(
                f"{source}: no output for samples {describe_ids(missing)}; expected one row per sample of the batch"
            )
        if extra:
            problems.append(f"{source}: output for samples not in the batch {describe_ids(extra)}")
        if not problems and len(returned) == len(ids):
            order = {s: k for k, s in enumerate(returned)}
            index = np.array([order[s] for s in ids])
            probs = np.asarray(probs)[index] if np.ndim(probs) == 2 and len(probs) == len(ids) else probs
            features = None if features is None else np.asarray(features)[index]
            latency = None if latency is None else np.asarray(latency)[index]
            if isinstance(flags, dict):
                flags = {k: (np.asarray(v)[index] if np.shape(v) == (len(ids),) else v) for k, v in flags.items()}
            returned = returned[index]
        if problems:
            # Duplicates are reported by validate_output; the rest here.
            try:
                validate_output(
                    probs,
                    returned,
                    n_classes=n_classes,
                    features=features,
                    latency_ms=latency,
                    flags=flags,
                    source=source,
                )
            except InvalidPredictionsError as err:
                problems = [*problems, *err.problems]
            raise InvalidPredictionsError(problems)
        ids_for_check = returned
    else:
        ids_for_check = np.asarray(ids)
        rows = np.shape(probs)[0] if np.ndim(probs) >= 1 else 0
        if np.ndim(probs) == 2 and rows != len(ids):
            raise InvalidPredictionsError(
                f"{source}: {rows} probability rows for the {len(ids)} samples {describe_ids(ids)}; "
                "expected one row per sample, in batch order"
            )
    return validate_output(
        probs, ids_for_check, n_classes=n_classes, features=features, latency_ms=latency, flags=flags, source=source
    )


def _signature(payload: Payload) -> Signature:
    """(feature dimension or None, whether latency_ms is given, flag names): must stay the same over a run's
    batches."""
    features, flags = payload["features"], payload.get("flags")
    return (
        None if features is None else tuple(np.shape(features)[1:]),
        payload["latency_ms"] is not None,
        tuple(sorted(flags)) if isinstance(flags, dict) else (),
    )


def _is_plain(payload: Payload, rows: int, n_classes: int, signature: Signature) -> bool:
    """True if a batch's output has the shapes of a valid one, so it can be checked together with others."""
    probs, features, latency = payload["probs"], payload["features"], payload["latency_ms"]
    return (
        payload.get("sample_ids") is None
        and isinstance(probs, np.ndarray)
        and probs.shape == (rows, n_classes)
        and (features is None or (features.ndim == 2 and len(features) == rows))
        and (latency is None or np.shape(latency) == (rows,))
        and _signature(payload) == signature
        and all(isinstance(v, np.ndarray) and v.shape == (rows,) for v in (payload.get("flags") or {}).values())
    )


def _concat_predictions(parts: list[Predictions]) -> Predictions:
    if len(parts) == 1:
        return parts[0]

    def cat(name: str) -> Any:  # a field of Predictions, by name
        values = [getattr(p, name) for p in parts]
        return None if values[0] is None else np.concatenate(values)

    return Predictions(
        sample_ids=cat("sample_ids"),
        probs=cat("probs"),
        latency_ms=cat("latency_ms"),
        features=cat("features"),
        flags=concat_flags(parts),
    )


def validate_block(
    block: list[tuple[int, Payload]],
    chunks: list[tuple[int, int]],
    all_ids: Sequence[str],
    *,
    n_classes: int,
    signature: Signature,
    describe: Callable[[int], str],
) -> tuple[Predictions | None, int, Exception | None]:
    """Validate the outputs of consecutive batches ``block`` = [(batch index, payload), ...] at once.

    Returns (predictions of the leading valid batches or None, how many batches
    that is, the first failing batch's InvalidPredictionsError or None).  When
    every output has the expected shapes the whole block is checked by one
    vectorised :func:`~spbench.tables.predictions.validate_output`; only if that
    finds a problem is it checked batch by batch, so that the error names the
    batch (``describe(k)``) and its samples, as checking each batch alone would.
    ``signature`` (see :func:`_signature`) is what every batch must match.
    """
    start, stop = chunks[block[0][0]][0], chunks[block[-1][0]][1]
    if all(_is_plain(p, chunks[k][1] - chunks[k][0], n_classes, signature) for k, p in block):

        def cat(name: str) -> Any:  # a payload entry, by name
            return None if block[0][1][name] is None else np.concatenate([p[name] for _, p in block])

        try:
            preds = validate_output(
                cat("probs"),
                all_ids[start:stop],
                n_classes=n_classes,
                features=cat("features"),
                latency_ms=cat("latency_ms"),
                flags=concat_flags([p for _, p in block]),
                source="block",
            )
            return preds, len(block), None
        except InvalidPredictionsError:
            pass  # find the batch, below
    parts: list[Predictions] = []
    for k, payload in block:
        a, b = chunks[k]
        source = describe(k)
        try:
            preds = _validate_batch(payload, tuple(str(s) for s in all_ids[a:b]), n_classes=n_classes, source=source)
            found = (
                None if preds.features is None else preds.features.shape[1:],
                preds.latency_ms is not None,
                tuple(sorted(preds.flags or {})),
            )
            if found != signature:
                raise InvalidPredictionsError(
                    f"{source}: returns {_describe_signature(found)}, the run's first batch returned "
                    f"{_describe_signature(signature)}; return the same outputs for every batch"
                )
        except InvalidPredictionsError as err:
            return (_concat_predictions(parts) if parts else None), len(parts), err
        parts.append(preds)
    return _concat_predictions(parts), len(parts), None


def _describe_signature(signature: Signature) -> str:
    features, latency, flags = signature
    shape = "features of shape (N, " + ", ".join(map(str, features)) + ")" if features else "no features"
    flagged = ("flags " + ", ".join(flags)) if flags else "no flags"
    return f"{shape}, {'latency_ms' if latency else 'no latency_ms'} and {flagged}"
