"""Test plugins that follow the contract (loaded by file path in the tests)."""

import time

import numpy as np

from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput

K = 13


def colour_softmax(batch: Batch, weights: np.ndarray) -> np.ndarray:
    """A deterministic function of each image's mean colour and the focus point."""
    images = np.asarray(batch.images, dtype=np.float64)  # (B, H, W, 3)
    inputs = np.concatenate(
        [images.mean(axis=(1, 2)) / 255.0, np.asarray(batch.focus, np.float64), np.ones((len(batch), 1))], axis=1
    )  # (B, 6)
    logits = inputs @ weights
    logits -= logits.max(axis=1, keepdims=True)
    probs = np.exp(logits)
    return probs / probs.sum(axis=1, keepdims=True)


class ValidModel(GraspModel):
    """Valid probabilities and 6-d features; ``delay`` seconds of sleep per batch."""

    metadata = ModelMetadata(
        name="test-valid",
        version="1.0",
        parameters=6 * K,
        roles=("edge",),
        input_resolution=(8, 8),
        description="colour softmax for tests",
    )

    def __init__(self, delay: float = 0.0, seed: int = 7):
        self.weights = np.random.default_rng(seed).normal(0, 3, size=(6, K))
        self.delay = delay

    def predict(self, batch: Batch) -> ModelOutput:
        if self.delay:
            time.sleep(self.delay)
        probs = colour_softmax(batch, self.weights)
        return ModelOutput(probs=probs, features=probs[:, :6] * 2.0)


class ShuffledIdsModel(ValidModel):
    """Returns its rows reversed, naming them with sample_ids: the runner must reorder."""

    def predict(self, batch: Batch) -> ModelOutput:
        probs = colour_softmax(batch, self.weights)[::-1]
        return ModelOutput(probs=probs, features=probs[:, :6] * 2.0, sample_ids=list(batch.sample_ids)[::-1])


class DictModel:
    """Duck-typed (no base class), metadata as a dict, output as a dict."""

    metadata = {"name": "test-dict", "parameters": 0, "roles": ["cloud", "edge"]}

    def predict(self, batch):
        n = len(batch)
        return {"probs": np.full((n, K), 1.0 / K)}


class TrainableModel(GraspModel):
    """Learns the label prior in fit(); predicts it for every sample."""

    metadata = ModelMetadata(name="test-prior", parameters=K, roles=("edge",), uses_focus_point=False)

    def __init__(self):
        self.prior = None

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        seen = 0
        for batch, labels in train.batches(4):
            assert batch.images.ndim == 4 and len(labels) == len(batch)
            seen += len(batch)
        assert seen == len(train)
        counts = np.bincount(train.labels, minlength=K) + 1.0
        self.prior = counts / counts.sum()

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.tile(self.prior, (len(batch), 1)))


class FlaggingModel(ValidModel):
    """ValidModel that flags the samples whose focus point lies left of centre (``left``) and, with
    ``unstable=True``, names another flag on every batch after the first (a contract violation)."""

    metadata = ModelMetadata(
        name="test-flagging",
        version="1.0",
        parameters=6 * K,
        roles=("edge",),
        input_resolution=(8, 8),
        description="colour softmax that flags its answers",
    )

    def __init__(self, unstable: bool = False):
        super().__init__()
        self.unstable = unstable
        self.calls = 0

    def predict(self, batch: Batch) -> ModelOutput:
        out = super().predict(batch)
        self.calls += 1
        name = "other" if self.unstable and self.calls > 1 else "left"
        return ModelOutput(probs=out.probs, features=out.features, flags={name: np.asarray(batch.focus)[:, 0] < 0.5})


class CacheWriter(ValidModel):
    """Writes a marker into spbench's model cache during fit, as the paper models write checkpoints
    (``spbench.baselines.checkpoints.cache_root()``, resolved inside the model process)."""

    metadata = ValidModel.metadata.model_copy(update={"name": "test-cache-writer"})

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        from spbench.baselines.checkpoints import cache_root

        folder = cache_root() / "test-cache-writer"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "marker.txt").write_text(str(len(train)))
