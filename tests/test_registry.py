"""Finding and loading plugins: file specs, module specs, entry points, bundled names, collisions."""

from __future__ import annotations

import sys
import textwrap
import types
from pathlib import Path

import pytest

from spbench.errors import PluginError
from spbench.run import registry

PLUGINS = Path(__file__).parent / "plugins"

MODULE = textwrap.dedent("""
    import numpy as np
    from spbench.plugin import GraspModel, ModelMetadata, ModelOutput

    class FakeModel(GraspModel):
        metadata = ModelMetadata(name="fake-model", parameters=5, roles=("cloud",))

        def __init__(self, scale=1.0):
            self.scale = scale

        def predict(self, batch):
            return ModelOutput(probs=np.full((len(batch), 13), 1 / 13))

    def make_fake(scale=2.0):
        return FakeModel(scale)

    INSTANCE = FakeModel(3.0)
    NOT_A_MODEL = object()
""")


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A folder on sys.path with an importable plugin module and an installed distribution
    declaring it in the ``spbench.models`` entry-point group."""
    (tmp_path / "fakeplug_mod.py").write_text(MODULE)
    dist = tmp_path / "fakeplug-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeplug\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[spbench.models]\nfake-model = fakeplug_mod:FakeModel\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_REGISTERED", {})
    yield tmp_path
    sys.modules.pop("fakeplug_mod", None)


def test_file_spec_loads_and_validates():
    model = registry.load_model(f"{PLUGINS / 'valid.py'}:ValidModel", delay=0.0, seed=3)
    assert model.metadata.name == "test-valid"
    again = registry.load_object(f"{PLUGINS / 'valid.py'}:ValidModel")
    assert again is type(model)  # one module per file and process
    assert registry.is_file_spec("plugins/x.py:A") and not registry.is_file_spec("pkg.mod:A")


def test_module_spec_class_factory_and_instance(site):
    assert registry.load_model("fakeplug_mod:FakeModel", scale=4.0).scale == 4.0
    assert registry.load_model("fakeplug_mod:make_fake").scale == 2.0
    assert registry.load_model("fakeplug_mod:INSTANCE").scale == 3.0
    with pytest.raises(PluginError, match="names an instance; it takes no options"):
        registry.load_model("fakeplug_mod:INSTANCE", scale=1.0)
    with pytest.raises(PluginError, match="has no 'metadata'"):
        registry.load_model("fakeplug_mod:NOT_A_MODEL")
    with pytest.raises(PluginError, match="has no attribute 'Fake'.*FakeModel"):
        registry.load_model("fakeplug_mod:Fake")
    with pytest.raises(PluginError, match="no module named 'nonexistent_mod_xyz'"):
        registry.load_model("nonexistent_mod_xyz:Model")


def test_entry_points_and_collisions(site):
    entries = {e.name: e for e in registry.list_models()}
    assert entries["fake-model"].source == "entry point (fakeplug)"
    assert registry.load_model("fake-model").metadata.name == "fake-model"

    registry.register_builtin("my-valid", f"{PLUGINS / 'valid.py'}:ValidModel")
    registry.register_builtin("my-valid", f"{PLUGINS / 'valid.py'}:ValidModel")  # same target: fine
    with pytest.raises(PluginError, match="already registered"):
        registry.register_builtin("my-valid", "other:Model")
    assert registry.load_model("my-valid").metadata.name == "test-valid"

    registry.register_builtin("fake-model", "elsewhere:Model")
    with pytest.raises(PluginError, match="'fake-model' is claimed twice.*fakeplug"):
        registry.list_models()


def test_bundled_registry_of_baselines(monkeypatch, site):
    fake = types.ModuleType("spbench.baselines")
    fake.REGISTRY = {"tiny-baseline": "fakeplug_mod:FakeModel"}
    monkeypatch.setitem(sys.modules, "spbench.baselines", fake)
    entries = {e.name: e for e in registry.list_models()}
    assert entries["tiny-baseline"].source == "bundled"
    assert registry.load_model("tiny-baseline").metadata.roles == ("cloud",)


def test_unknown_name_and_broken_files(tmp_path, monkeypatch):
    monkeypatch.setattr(registry, "_REGISTERED", {})
    with pytest.raises(PluginError, match="unknown model 'nope'"):
        registry.load_model("nope")
    with pytest.raises(PluginError, match="not found"):
        registry.load_model(f"{tmp_path / 'missing.py'}:M")
    broken = tmp_path / "broken_import.py"
    broken.write_text("import math\n\ndef helper():\n    return 1 / 0\n\nhelper()\n")
    with pytest.raises(PluginError, match="ZeroDivisionError") as info:
        registry.load_model(f"{broken}:M")
    assert "helper" in str(info.value)  # the traceback of the plugin's own code
    with pytest.raises(PluginError, match="weights file missing"):
        registry.load_model(f"{PLUGINS / 'broken.py'}:FailsToConstruct")
    with pytest.raises(PluginError, match="'paramters': unknown field"):
        registry.load_model(f"{PLUGINS / 'broken.py'}:BadMetadata")
    with pytest.raises(PluginError, match="expected 'module:Class'"):
        registry.load_model("a:not an identifier")
