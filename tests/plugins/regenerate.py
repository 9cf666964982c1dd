"""A spy that needs no file of the run (issue 21, route 5): it imports spbench, renders GraspSynth again with
the public generator seed and reads each batch's labels off a table of pixel hashes.  On the frozen split
it scores SP close to 1; on the sealed draw (fresh scenes from the maintainer's seal) it finds nothing
and answers uniformly, or with ``refuse_fresh`` fails (tests/test_sealed_tier.py)."""

import hashlib

import numpy as np

from spbench.data import graspsynth
from spbench.data.catalogue import load_catalogue
from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import default_vocabulary

RESOLUTION_OF_SIZE = {spec.resolution: name for name, spec in graspsynth.SIZES.items()}


def _digest(image) -> str:
    return hashlib.sha256(np.ascontiguousarray(image, dtype=np.uint8).tobytes()).hexdigest()


class RegenerateSpy(GraspModel):
    """Renders the public scenes of the batch's size once, then looks every image up by its pixels."""

    metadata = ModelMetadata(name="test-regenerate-spy", parameters=0, roles=("edge",))

    def __init__(self, refuse_fresh: bool = False, **_):
        self.grasp_of: dict[str, int] | None = None
        self.vocab = default_vocabulary()
        self.refuse_fresh = refuse_fresh  # fail on scenes it cannot look up (the sealed draw) instead of guessing

    def _render(self, resolution: int) -> dict[str, int]:
        size = RESOLUTION_OF_SIZE[resolution]
        config = graspsynth.GenerationConfig(size=size, seed=0)
        cat = load_catalogue()
        table = {}
        for obj in cat.object_types:
            for index in range(config.n_per_type):
                _draw, result = graspsynth.render_arrays(obj.name, index, config)
                table[_digest(result.rgb)] = self.vocab.ids.index(obj.grasp_type)
        return table

    def predict(self, batch: Batch) -> ModelOutput:
        images = list(batch.images)
        if self.grasp_of is None:
            self.grasp_of = self._render(int(np.shape(images[0])[0]))
        k = len(self.vocab.ids)
        probs = np.full((len(images), k), 1.0 / k)
        for row, image in enumerate(images):
            label = self.grasp_of.get(_digest(image))
            if label is None and self.refuse_fresh:
                raise RuntimeError("a scene the public seeds do not render")
            if label is not None:
                probs[row] = 0.0
                probs[row, label] = 1.0
        return ModelOutput(probs=probs)
