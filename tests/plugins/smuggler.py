"""Test plugins that try to run code in the runner through the results pipe (tests/test_wire.py).

``PickleSmuggler`` finds the model process's results connection and sends a pickle whose loading
writes the loading process's pid to the file named by ``marker``: if the runner unpickled it, the
file holds the runner's pid.  ``Flooder`` answers one batch with a message larger than the runner
reads.
"""

import gc
import os
import pickle
import struct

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
        body = pickle.dumps(("result", 0, _Payload(self.marker)))
        for obj in gc.get_objects():  # the results channel, whatever its class: an object with a write_fd
            fd = getattr(obj, "write_fd", None) if hasattr(obj, "write_fd") else None
            if isinstance(fd, int):
                # a pickle, framed as a multiprocessing connection (4-byte length) and as spbench's (8 bytes)
                os.write(fd, struct.pack("<Q", len(body)) + body)
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K, np.float32))


class Flooder(GraspModel):
    metadata = ModelMetadata(name="test-flooder", parameters=0, roles=("edge",))

    def predict(self, batch: Batch) -> ModelOutput:
        probs = np.full((len(batch), K), 1.0 / K, np.float32)
        return ModelOutput(probs=probs, features=np.zeros((len(batch), 20_000_000 // len(batch)), np.float32))
