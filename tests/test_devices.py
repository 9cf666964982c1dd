"""Device preference (spbench.system.devices): resolution, what the constructor gets, and the
synchronised latency path.  No GPU here: the CUDA branch runs against a stand-in for
``torch.cuda`` that records calls; the CPU branch runs for real through the runner."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from spbench.plugin import Batch, ModelMetadata
from spbench.system.devices import constructor_kwargs, declared_preference, resolve_device, synchronizer
from spbench.system.timing import measure_latency, time_calls


def fake_torch(available: bool, log: list | None = None):
    log = [] if log is None else log
    cuda = SimpleNamespace(
        is_available=lambda: available,
        current_device=lambda: 0,
        get_device_name=lambda i: "NVIDIA H100 80GB HBM3",
        synchronize=lambda device=None: log.append(("sync", device)),
    )
    return SimpleNamespace(cuda=cuda)


def test_cpu_preference_stays_on_the_cpu_without_asking_torch():
    device = resolve_device("cpu", torch_module=fake_torch(True))
    assert device["type"] == "cpu" and device["device"] == "cpu" and device["name"]
    assert synchronizer(device) is None


@pytest.mark.parametrize("preference", ["cuda", "auto"])
def test_a_visible_gpu_is_taken(preference):
    device = resolve_device(preference, torch_module=fake_torch(True))
    assert device == {"requested": preference, "type": "cuda", "device": "cuda:0", "name": "NVIDIA H100 80GB HBM3"}


@pytest.mark.parametrize("preference", ["cuda", "auto"])
def test_without_a_gpu_the_cpu_is_used_and_said(preference):
    device = resolve_device(preference, torch_module=fake_torch(False))
    assert device["type"] == "cpu" and "torch.cuda.is_available() is False" in device["note"]


def test_unknown_preference():
    with pytest.raises(ValueError, match="expected one of cpu, cuda, auto"):
        resolve_device("tpu")
    with pytest.raises(ValueError):
        ModelMetadata(name="m", parameters=0, roles=("edge",), device="tpu")


class Takes:
    metadata = ModelMetadata(name="takes", parameters=0, roles=("edge",), device="auto")

    def __init__(self, device=None, seed=0):
        self.device = device

    def predict(self, batch):
        raise NotImplementedError


class Ignores:
    metadata = {"name": "ignores", "parameters": 0, "roles": ["edge"], "device": "cuda"}

    def __init__(self, seed=0):
        pass


def test_constructor_gets_the_device_only_when_it_takes_one():
    gpu = resolve_device("cuda", torch_module=fake_torch(True))
    assert declared_preference(Takes) == "auto" and declared_preference(Ignores) == "cuda"
    assert declared_preference(object()) == "cpu"
    assert constructor_kwargs(Takes, {"seed": 1}, gpu) == {"seed": 1, "device": "cuda:0"}
    assert constructor_kwargs(Takes, {"device": "cuda:1"}, gpu) == {"device": "cuda:1"}  # -o device=… wins
    assert constructor_kwargs(Ignores, {}, gpu) == {}
    assert constructor_kwargs(Takes(), {}, gpu) == {}  # an instance is not constructed
    assert constructor_kwargs(Takes, {}, resolve_device("cpu")) == {}


def test_synchronised_timing_waits_for_the_device_around_every_timed_call():
    log = []
    sync = synchronizer(resolve_device("cuda", torch_module=fake_torch(True, log)), torch_module=fake_torch(True, log))
    raw = time_calls(lambda item: log.append(("call", item)), ["a", "b"], warmup=1, synchronize=sync)
    assert len(raw) == 2 and np.all(raw >= 0)
    assert log == [
        ("call", "a"),
        ("sync", "cuda:0"),
        ("call", "a"),
        ("sync", "cuda:0"),
        ("sync", "cuda:0"),
        ("call", "b"),
        ("sync", "cuda:0"),
    ]


def test_measure_latency_names_its_timer():
    class Model:
        def predict(self, batch):
            return None

    batches = [
        Batch(images=np.zeros((1, 4, 4, 3), np.uint8), focus=np.zeros((1, 2), np.float32), sample_ids=(f"q{i}",))
        for i in range(3)
    ]
    plain, _ = measure_latency(Model(), batches, warmup=1)
    assert plain.to_dict()["timer"] == "perf_counter_ns"
    synced, _ = measure_latency(Model(), batches, warmup=1, synchronize=lambda: None)
    assert "synchronised" in synced.to_dict()["timer"]


PLUGIN = """
import numpy as np
from spbench.plugin import GraspModel, ModelMetadata, ModelOutput

class AutoModel(GraspModel):
    metadata = ModelMetadata(name="auto-device", parameters=0, roles=("edge",), input_resolution=(8, 8),
                             device="auto")

    def __init__(self, device=None):
        if device not in ("cpu", "cuda:0"):
            raise ValueError(f"the runner passed device={device!r}")
        self.device = device

    def predict(self, batch):
        return ModelOutput(probs=np.full((len(batch), 13), 1 / 13))
"""


def test_the_runner_resolves_passes_and_records_the_device(tmp_path):
    import importlib.util

    if not all(importlib.util.find_spec(m) for m in ("pybullet", "PIL")):
        pytest.skip("rendering GraspSynth needs the data extra")
    from spbench.cli import main

    plugin = tmp_path / "auto_model.py"
    plugin.write_text(PLUGIN)
    out = tmp_path / "run"
    assert (
        main(
            [
                "evaluate",
                f"{plugin}:AutoModel",
                "--size",
                "tiny",
                "--out",
                str(out),
                "--no-score",
                "--quiet",
                "--latency-samples",
                "2",
            ]
        )
        == 0
    )
    latency = json.loads((out / "latency.json").read_text())
    run = json.loads((out / "run.json").read_text())
    here = resolve_device("auto")  # what this machine has
    assert latency["device"]["requested"] == "auto" and latency["device"]["type"] == here["type"]
    assert run["environment"]["model_process"]["device"] == latency["device"]
    assert ("synchronised" in latency["timer"]) == (here["type"] == "cuda")
    assert Path(out / "predictions.parquet").is_file()
