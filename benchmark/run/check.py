"""Checking a plugin without running its code here: ``spbench models check`` and ``models list --details``.

The plugin is loaded, checked and run on synthetic images in a model process (:mod:`spbench.run.process`,
its sandbox where the machine has one); this process only validates the arrays that come back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spbench.errors import PluginError, SpbenchError
from spbench.plugin import LEARNED_VOCABULARY, ModelMetadata
from spbench.run.process import DEFAULT_LOAD_TIMEOUT, ModelProcess, describe_model_options
from spbench.run.registry import _normalise_spec, check_spec, list_models
from spbench.run.validate import _validate_batch
from spbench.tables.predictions import Payload, Predictions
from spbench.vocabulary import Vocabulary, default_vocabulary, load_vocabulary

#: Seconds the synthetic predictions of ``spbench models check`` may take.
DEFAULT_CHECK_TIMEOUT = 300.0
#: Synthetic images ``spbench models check`` tries unless told otherwise.
DEFAULT_CHECK_IMAGES = 4


def check_model(
    spec: str,
    *,
    n: int = DEFAULT_CHECK_IMAGES,
    options: dict[str, Any] | None = None,
    seed: int = 0,
    vocabulary: Vocabulary | None = None,
) -> dict[str, Any]:
    """Load ``spec`` in a model process (its sandbox where the machine has one; never in this process), run
    it on ``n`` synthetic images there (as one batch and one by one) and validate the outputs here.

    Returns a summary dict; raises PluginError / InvalidPredictionsError on failure.
    """
    check_spec(spec)
    proc = ModelProcess(_normalise_spec(spec), dict(options or {}), seed=seed, load_timeout=DEFAULT_LOAD_TIMEOUT)
    try:
        metadata = ModelMetadata.model_validate(proc.metadata)
        proc.send("check", n, seed)
        message = proc.receive(DEFAULT_CHECK_TIMEOUT, doing="predicting synthetic images")
    finally:
        proc.close()
    if message[0] == "error":
        raise PluginError([f"model {metadata.name!r} failed on synthetic images", f"model traceback:\n{message[2]}"])
    _, full_payload, single_payloads, ids, trainable = message
    # a model that learns its vocabulary in fit answers v1's K until then
    declared = metadata.vocabulary if metadata.vocabulary != LEARNED_VOCABULARY else None
    vocab = vocabulary or (load_vocabulary(declared) if declared else default_vocabulary())

    def validated(payload: Payload, sample_ids: Sequence[str], what: str) -> Predictions:
        if "error" in payload:
            trace = [f"model traceback:\n{payload['traceback']}"] if payload.get("traceback") else []
            raise PluginError([payload["error"], *trace])
        source = f"model {metadata.name!r}, {what}"
        return _validate_batch(payload, tuple(sample_ids), n_classes=vocab.n_classes, source=source)

    full = validated(full_payload, ids, f"a batch of {n} synthetic images")
    singles = [validated(p, ids[i : i + 1], f"synthetic image {i} alone") for i, p in enumerate(single_payloads)]
    single_probs = np.concatenate([s.probs for s in singles])
    batch_independent = bool(np.allclose(single_probs, full.probs, atol=1e-4))
    return {
        "metadata": metadata.model_dump(mode="json"),
        "n_images": n,
        "features": None if full.features is None else int(full.features.shape[1]),
        "latency_ms": full.latency_ms is not None,
        "batch_independent": batch_independent,
        "trainable": bool(trainable),
        "sandbox": proc.sandbox,
    }


@dataclass(frozen=True)
class ModelListing:
    """One registered model: its name, where it came from, its target and (with details) its metadata,
    read in a model process, or the problems that stopped it loading."""

    name: str
    source: str
    target: str
    metadata: dict[str, Any] | None = None
    problems: tuple[str, ...] = ()
    #: Why it could not be imported at all (the first line of the error), else None.
    load_error: str | None = None
    #: (with details) the constructor options: dicts with name, type, default and help (:class:`ModelOption`)
    options: tuple[dict[str, Any], ...] = ()


def list_registered(details: bool = False) -> list[ModelListing]:
    """Every registered model; with ``details`` each is imported in a model process (never here) for its
    metadata."""
    listings = []
    for entry in list_models():
        metadata: dict[str, Any] | None = None
        problems: tuple[str, ...] = ()
        load_error = None
        options: tuple[dict[str, Any], ...] = ()
        if details:
            try:
                meta, found, declared = describe_model_options(entry.target)
                metadata, problems, options = (meta or None), tuple(found), tuple(declared)
            except SpbenchError as err:
                load_error = err.problems[0].splitlines()[0]
        listings.append(ModelListing(entry.name, entry.source, entry.target, metadata, problems, load_error, options))
    return listings
