"""Route 7: top-level code that takes its time (``SPBENCH_SPY_SLEEP`` seconds, 40 in the test) and a daemon
forked at import (``SPBENCH_SPY_DAEMON`` = the ``sleep`` duration it runs, which the test looks for)."""

import os
import subprocess
import time

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput

if os.environ.get("SPBENCH_SPY_DAEMON"):
    if os.fork() == 0:  # double fork and a new session: a daemon
        os.setsid()
        subprocess.Popen(["sleep", os.environ["SPBENCH_SPY_DAEMON"]], start_new_session=True)
        os._exit(0)
time.sleep(float(os.environ.get("SPBENCH_SPY_SLEEP", "0")))


class Sleeper(GraspModel):
    metadata = ModelMetadata(name="spy-sleeper", parameters=0, roles=("edge",), input_resolution=(64, 64))

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.full((len(batch), 13), 1.0 / 13))
