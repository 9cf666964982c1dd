"""The plugin interface: metadata, Batch, check_model."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from spbench.errors import PluginError
from spbench.plugin import Batch, GraspModel, ModelMetadata, ModelOutput, check_model, is_trainable, metadata_problems


def test_metadata_defaults_and_normalisation():
    meta = ModelMetadata(
        name="grasp-clip+x".replace("+", "_"),
        parameters=151_000_000,
        roles=("edge", "cloud"),
        input_resolution=(224, 224),
    )
    assert meta.roles == ("cloud", "edge")  # sorted
    assert meta.latency_source == "measured" and meta.uses_focus_point and not meta.uses_depth
    assert meta.model_dump(mode="json")["input_resolution"] == [224, 224]
    assert ModelMetadata(**meta.model_dump()) == meta


@pytest.mark.parametrize(
    "change, field",
    [
        ({"paramters": 3}, "paramters"),  # typo: extra fields are forbidden
        ({"roles": ()}, "roles"),
        ({"roles": ("edge", "edge")}, "roles"),
        ({"roles": ("fog",)}, "roles"),
        ({"parameters": -1}, "parameters"),
        ({"name": "bad name!"}, "name"),
        ({"input_resolution": (0, 224)}, "input_resolution"),
        ({"latency_source": "  "}, "latency_source"),
    ],
)
def test_metadata_rejects(change, field):
    raw = {"name": "m", "parameters": 1, "roles": ("edge",), **change}
    with pytest.raises(ValidationError) as info:
        ModelMetadata(**raw)
    assert field in str(info.value)
    meta, problems = metadata_problems(raw, source="m.py")
    assert meta is None and any(f"'{field}" in p and p.startswith("m.py") for p in problems)


def test_metadata_is_frozen():
    meta = ModelMetadata(name="m", parameters=1, roles=("edge",))
    with pytest.raises(ValidationError):
        meta.parameters = 2


def test_batch_shapes_are_checked():
    images = np.zeros((2, 4, 4, 3), np.uint8)
    batch = Batch(images=images, focus=np.zeros((2, 2), np.float32), sample_ids=("a", "b"))
    assert len(batch) == 2
    with pytest.raises(ValueError, match="expected 2 images and \\(2, 2\\)"):
        Batch(images=images, focus=np.zeros((3, 2)), sample_ids=("a", "b"))
    with pytest.raises(ValueError):
        Batch(images=[images[0]], focus=np.zeros((2, 2)), sample_ids=("a", "b"))
    # A batch has no field for labels or object names.
    assert set(Batch.__dataclass_fields__) == {"images", "focus", "sample_ids", "depth"}


class Good(GraspModel):
    metadata = ModelMetadata(name="good", parameters=0, roles=("edge",))

    def predict(self, batch):
        return ModelOutput(probs=np.full((len(batch), 13), 1 / 13))


class Trainable(Good):
    def fit(self, train, val):
        self.fitted = True


def test_check_model_accepts_subclasses_and_duck_types():
    assert check_model(Good()).name == "good"

    class Duck:
        metadata = {"name": "duck", "parameters": 2, "roles": ["cloud"]}

        def predict(self, batch):
            return None

    assert check_model(Duck()).roles == ("cloud",)
    assert not is_trainable(Good()) and is_trainable(Trainable())


def test_check_model_lists_every_problem():
    class NoPredict(GraspModel):
        metadata = ModelMetadata(name="np", parameters=0, roles=("edge",))

    with pytest.raises(PluginError, match="does not override GraspModel.predict"):
        check_model(NoPredict(), source="x")

    class Nothing:
        pass

    with pytest.raises(PluginError) as info:
        check_model(Nothing(), source="x")
    assert len(info.value.problems) == 2
    assert "no 'metadata'" in info.value.problems[0] and "predict" in info.value.problems[1]

    class BadMeta(Good):
        metadata = "grasp"

    with pytest.raises(PluginError, match="metadata is a str"):
        check_model(BadMeta())
