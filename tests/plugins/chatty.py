"""A test plugin that shows a progress bar in fit (a third-party library's tqdm, as models use)."""

import numpy as np
from tqdm import tqdm

from spbench.plugin import Batch, GraspModel, LabelledSamples, ModelMetadata, ModelOutput


class ChattyModel(GraspModel):
    """Vocabulary v1, uniform answers; a tqdm bar (no explicit ``disable``) while fitting."""

    metadata = ModelMetadata(
        name="test-chatty",
        version="1.0",
        parameters=0,
        roles=("edge",),
        input_resolution=(8, 8),
        uses_focus_point=False,
    )

    def fit(self, train: LabelledSamples, val: LabelledSamples) -> None:
        for _ in tqdm(range(3), desc="chatty-fit-bar", mininterval=0):
            pass

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.full((len(batch), 13), 1.0 / 13))
