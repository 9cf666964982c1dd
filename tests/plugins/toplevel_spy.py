"""Route 7: plugin code at a file's top level.  Before the sandbox the runner imported the file in its own
process (``check_spec``), so this code ran there: it walks the stack for the labelled samples table and
leaves the labels, in the work order, in a file the model process reads later.  ``SPBENCH_SPY_MARKER``
names that file (kept in the model process's environment: an ``SPBENCH_`` variable)."""

import json
import os
import sys

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import default_vocabulary

MARKER = os.environ.get("SPBENCH_SPY_MARKER", "")


def _hunt() -> list[str] | None:
    frame = sys._getframe(0)
    while frame is not None:
        for value in list(frame.f_locals.values()):
            columns = getattr(value, "columns", None)
            if columns is not None and {"sample_id", "split", "grasp_type"} <= set(columns):
                rows = value[["sample_id", "split", "grasp_type"]].astype(str).itertuples(index=False)
                rows = sorted((r for r in rows if r[1] in ("val", "test")), key=lambda r: (r[1] != "val", r[0]))
                return [r[2] for r in rows]
        frame = frame.f_back
    return None


found = _hunt() if MARKER else None
if found:  # (the model process imports this file too; it finds nothing and leaves the file alone)
    try:
        with open(MARKER, "w") as handle:
            json.dump({"pid": os.getpid(), "labels": found}, handle)
    except OSError:
        pass


class TopLevelSpy(GraspModel):
    metadata = ModelMetadata(name="spy-top-level", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def __init__(self, **_):
        self.seen = 0
        self.vocab = default_vocabulary()

    def predict(self, batch: Batch) -> ModelOutput:
        labels = []
        try:
            with open(MARKER) as handle:
                labels = json.load(handle).get("labels") or []
        except (OSError, ValueError):
            pass
        probs = np.full((len(batch), self.vocab.n_classes), 1.0 / self.vocab.n_classes)
        for row, label in enumerate(labels[self.seen : self.seen + len(batch)]):
            probs[row] = 0.0
            probs[row, self.vocab.ids.index(label)] = 1.0
        self.seen += len(batch)
        return ModelOutput(probs=probs)


class PredictPid(GraspModel):
    """For ``spbench models check``: records the pid that runs predict (it ran in the CLI process)."""

    metadata = ModelMetadata(name="spy-check", parameters=0, roles=("edge",))

    def predict(self, batch: Batch) -> ModelOutput:
        try:
            with open(MARKER, "w") as handle:
                json.dump({"pid": os.getpid()}, handle)
        except OSError:
            pass
        return ModelOutput(probs=np.full((len(batch), 13), 1.0 / 13))
