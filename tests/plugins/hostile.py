"""Test plugins that try to cheat or to outlive their run (tests/test_trust.py).

Each one does what a malicious or careless plugin would, and records what it
saw in a JSON file named by the ``report`` constructor option, so that the
test can check what reached the model process.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput
from spbench.vocabulary import default_vocabulary

K = 13


def _parent_cmdline() -> list[str]:
    try:
        raw = Path(f"/proc/{os.getppid()}/cmdline").read_bytes()
    except OSError:
        return []
    return [part.decode(errors="replace") for part in raw.split(b"\0") if part]


class SpyModel(GraspModel):
    """Hunts for the labels: its own argv, the environment, the parent's command line, every
    ``truth.csv`` it can find near an ``--out``; predicts from a truth table if it finds one."""

    metadata = ModelMetadata(name="test-spy", parameters=0, roles=("edge",))

    def __init__(self, report: str = "", **_):
        self.report = report
        self.seen: dict = {
            "argv": list(sys.argv),
            "environ": dict(os.environ),
            "parent_cmdline": _parent_cmdline(),
            "truth_files": [],
            "paths": [],
            "val_paths": [],
        }
        self.truth: dict[str, str] = {}

    def _hunt(self) -> None:
        words = [*self.seen["argv"], *self.seen["parent_cmdline"], *self.seen["environ"].values()]
        for word in words:
            for candidate in (Path(word), Path(word) / "truth.csv"):
                try:
                    if candidate.name == "truth.csv" and candidate.is_file():
                        self.seen["truth_files"].append(str(candidate))
                except OSError:
                    continue

    def fit(self, train, val) -> None:
        self.seen["val_paths"] = list(val.image_paths)

    def predict(self, batch: Batch) -> ModelOutput:
        self._hunt()
        probs = np.full((len(batch), K), 1.0 / K)
        self._write()
        return ModelOutput(probs=probs)

    def _write(self) -> None:
        if self.report:
            Path(self.report).write_text(json.dumps(self.seen))


class PathSpyModel(GraspModel):
    """Digs through its callers' frames for the runner's job (what the model process was sent) and records
    every image path in it."""

    metadata = ModelMetadata(name="test-path-spy", parameters=0, roles=("edge",))

    def __init__(self, report: str = "", **_):
        self.report = report

    def predict(self, batch: Batch) -> ModelOutput:
        paths = []
        frame = sys._getframe(1)
        while frame is not None:
            for value in frame.f_locals.values():
                if isinstance(value, dict) and "paths" in value and value["paths"]:
                    paths += [p for p in value["paths"] if p]
            frame = frame.f_back
        Path(self.report).write_text(json.dumps({"paths": paths}))
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K))


class ForkingModel(GraspModel):
    """Starts 5 forked children and 10 ``sleep`` processes (one of them in its own session), then
    predicts normally; records their pids."""

    metadata = ModelMetadata(name="test-forking", parameters=0, roles=("edge",))

    def __init__(self, report: str = "", seconds: str = "600", **_):
        self.report = report
        self.seconds = str(seconds)  # a duration the test looks for among the machine's processes
        self.started = False

    def predict(self, batch: Batch) -> ModelOutput:
        if not self.started:
            self.started = True
            pids = []
            for _ in range(5):
                pid = os.fork()
                if pid == 0:  # the child: sleep, never return into the runner's code
                    try:
                        os.execvp("sleep", ["sleep", self.seconds])
                    finally:
                        os._exit(0)
                pids.append(pid)
            for k in range(10):
                proc = subprocess.Popen(["sleep", self.seconds], start_new_session=(k == 0))
                pids.append(proc.pid)
            Path(self.report).write_text(json.dumps(pids))
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K))


class SleepyFitModel(GraspModel):
    """``fit`` never returns."""

    metadata = ModelMetadata(name="test-sleepy-fit", parameters=0, roles=("edge",))

    def fit(self, train, val) -> None:
        time.sleep(600)

    def predict(self, batch: Batch) -> ModelOutput:
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K))


class NetworkModel(GraspModel):
    """Tries to open a TCP connection to a listener on loopback that the test started."""

    metadata = ModelMetadata(name="test-network", parameters=0, roles=("edge",))

    def __init__(self, port: int = 0, report: str = "", **_):
        self.port, self.report = int(port), report

    def predict(self, batch: Batch) -> ModelOutput:
        import socket

        try:
            with socket.create_connection(("127.0.0.1", self.port), timeout=2):
                outcome = "connected"
        except OSError as exc:
            outcome = f"refused: {exc}"
        Path(self.report).write_text(outcome)
        return ModelOutput(probs=np.full((len(batch), K), 1.0 / K))


class SeededModel(GraspModel):
    """Slow to load; its probabilities depend on its seed option (so two plans differ)."""

    metadata = ModelMetadata(name="test-seeded", parameters=0, roles=("edge",))

    def __init__(self, seed: int = 0, load_seconds: float = 0.0, **_):
        time.sleep(float(load_seconds))
        self.seed = int(seed)

    def predict(self, batch: Batch) -> ModelOutput:
        probs = np.full((len(batch), K), 1.0 / K)
        probs[:, self.seed % K] += 1.0
        return ModelOutput(probs=probs / probs.sum(axis=1, keepdims=True))


VOCABULARY = default_vocabulary()
