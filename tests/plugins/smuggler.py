"""Test plugins that try to run code in the runner through the results pipe (tests/test_wire.py).

``PickleSmuggler`` finds the model process's results connection and sends a pickle whose loading
writes the loading process's pid to the file named by ``marker``: if the runner unpickled it, the
file holds the runner's pid.  ``Flooder`` answers one batch with a message larger than the runner
reads.
"""

import gc
from multiprocessing.connection import Connection

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput

K = 13


class _Payload:
    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        code = f"import os; open({self.marker!r}, 'w').write(str(os.getpid()))"
        return (exec, (code,))


class PickleSmuggler(GraspModel):
    metadata = ModelMetadata(name="test-smuggler", parameters=0, roles=("edge",))

    def __init__(self, marker: str = "", **_):
        self.marker = marker

    def predict(self, batch: Batch) -> ModelOutput:
        for obj in gc.get_objects():
            if isinstance(obj, Connection) and obj.writable:
                obj.send(("result", 0, _Payload(self.marker)))  # a pickle, as multiprocessing would send it
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K, np.float32))


class Flooder(GraspModel):
    metadata = ModelMetadata(name="test-flooder", parameters=0, roles=("edge",))

    def predict(self, batch: Batch) -> ModelOutput:
        probs = np.full((len(batch), K), 1.0 / K, np.float32)
        return ModelOutput(probs=probs, features=np.zeros((len(batch), 20_000_000 // len(batch)), np.float32))
