"""Test plugins that break the contract in one way each."""

import os
import time
from pathlib import Path

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput

K = 13


def uniform(n: int) -> np.ndarray:
    return np.full((n, K), 1.0 / K)


def meta(name: str) -> ModelMetadata:
    return ModelMetadata(name=name, parameters=0, roles=("edge",))


class NaNModel(GraspModel):
    """The second sample of every batch gets NaN."""

    metadata = meta("test-nan")

    def predict(self, batch: Batch) -> ModelOutput:
        probs = uniform(len(batch))
        if len(batch) > 1:
            probs[1, 3] = np.nan
        return ModelOutput(probs=probs)


class WrongShapeModel(GraspModel):
    """K - 1 columns."""

    metadata = meta("test-wrong-shape")

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.full((len(batch), K - 1), 1.0 / (K - 1)))


class BadSumModel(GraspModel):
    """Rows sum to 0.9 (forgot a softmax): never renormalised."""

    metadata = meta("test-bad-sum")

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=uniform(len(batch)) * 0.9)


class MissingSamplesModel(GraspModel):
    """Drops the last sample of each batch and says which rows it returns."""

    metadata = meta("test-missing")

    def predict(self, batch: Batch) -> ModelOutput:
        n = len(batch) - 1
        return ModelOutput(probs=uniform(n), sample_ids=list(batch.sample_ids[:n]))


class DroppedRowModel(GraspModel):
    """Returns one row fewer than the batch, without naming rows."""

    metadata = meta("test-dropped-row")

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=uniform(len(batch) - 1))


class RaisesOnThirdBatch(GraspModel):
    """Fine for two batches, then raises from a helper (so the traceback has depth)."""

    metadata = meta("test-raises")

    def __init__(self):
        self.calls = 0

    def _forward(self, n: int) -> np.ndarray:
        if self.calls == 3:
            raise ValueError("exploded on purpose in the third batch")
        return uniform(n)

    def predict(self, batch: Batch) -> ModelOutput:
        self.calls += 1
        return ModelOutput(probs=self._forward(len(batch)))


class HangsOnThirdBatch(GraspModel):
    """Never returns from the third batch."""

    metadata = meta("test-hangs")

    def __init__(self):
        self.calls = 0

    def predict(self, batch: Batch) -> ModelOutput:
        self.calls += 1
        if self.calls == 3:
            time.sleep(3600)
        return ModelOutput(probs=uniform(len(batch)))


class ExitsHard(GraspModel):
    """The process dies (as from a native crash) on the second batch."""

    metadata = meta("test-exits")

    def __init__(self):
        self.calls = 0

    def predict(self, batch: Batch) -> ModelOutput:
        self.calls += 1
        if self.calls == 2:
            os._exit(3)
        return ModelOutput(probs=uniform(len(batch)))


class CountsCalls(GraspModel):
    """Deterministic, slow-ish, and appends each batch's first id to ``log`` (to see what was recomputed)."""

    metadata = meta("test-counts")

    def __init__(self, log: str = "", delay: float = 0.0):
        self.log = Path(log) if log else None
        self.delay = delay

    def predict(self, batch: Batch) -> ModelOutput:
        time.sleep(self.delay)
        if self.log is not None:
            with open(self.log, "a") as fh:
                fh.write(batch.sample_ids[0] + "\n")
        images = np.asarray(batch.images, dtype=np.float64)
        logits = np.outer(images.mean(axis=(1, 2, 3)) / 255.0, np.arange(K)) + np.asarray(batch.focus)[:, :1]
        probs = np.exp(logits - logits.max(axis=1, keepdims=True))
        return ModelOutput(probs=probs / probs.sum(axis=1, keepdims=True))


class NoPredict:
    """Not a model: no predict()."""

    metadata = meta("test-no-predict")


class BadMetadata(GraspModel):
    """A typo in the metadata (``paramters``) and an unknown role."""

    metadata = {"name": "test-bad-meta", "paramters": 3, "roles": ["edge", "fog"]}

    def predict(self, batch):
        return ModelOutput(probs=uniform(len(batch)))


class FailsToConstruct(GraspModel):
    metadata = meta("test-fails-init")

    def __init__(self):
        raise RuntimeError("weights file missing")
