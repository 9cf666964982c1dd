"""A test plugin that reads depth (``uses_depth``): its output depends on the pixels, the depth
map and the focus point, so two routes that feed it different inputs give different predictions."""

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput

K = 13


class DepthModel(GraspModel):
    """Softmax of (mean colour, mean and spread of depth in metres, focus, 1) times fixed weights."""

    metadata = ModelMetadata(
        name="test-depth",
        version="1.0",
        parameters=7 * K,
        roles=("edge",),
        input_resolution=(16, 16),
        uses_depth=True,
        description="colour, depth and focus softmax for tests",
    )

    def __init__(self, seed: int = 11):
        self.weights = np.random.default_rng(seed).normal(0, 3, size=(8, K))

    def predict(self, batch: Batch) -> ModelOutput:
        images = np.asarray(batch.images, dtype=np.float64)
        depth = [np.asarray(d, dtype=np.float64) for d in batch.depth]
        inputs = np.concatenate(
            [
                images.mean(axis=(1, 2)) / 255.0,
                np.asarray([[d.mean(), d.std()] for d in depth]),
                np.asarray(batch.focus, np.float64),
                np.ones((len(batch), 1)),
            ],
            axis=1,
        )
        logits = inputs @ self.weights
        logits -= logits.max(axis=1, keepdims=True)
        probs = np.exp(logits)
        return ModelOutput(probs=probs / probs.sum(axis=1, keepdims=True), features=inputs[:, :7])
