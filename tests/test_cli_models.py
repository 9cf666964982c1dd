"""``spbench models list/new/check`` and the documented example plugin."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from spbench.api import check_model as check_plugin
from spbench.cli import main
from spbench.run import registry
from spbench.run.template import class_name, render_template

PLUGINS = Path(__file__).parent / "plugins"
DOCS = Path(__file__).parents[1] / "docs" / "plugins.md"


def test_new_writes_a_plugin_that_passes_check(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["models", "new", "my-model"]) == 0
    path = tmp_path / "my_model.py"
    text = path.read_text()
    assert "class MyModel(GraspModel)" in text and 'name="my-model"' in text
    assert "spbench models check my_model.py:MyModel" in capsys.readouterr().out
    assert main(["models", "check", "my_model.py:MyModel"]) == 0
    out = capsys.readouterr().out
    assert "ok: my_model.py:MyModel follows the plugin contract" in out
    assert "78 parameters" in out and "features: 6 dimensions" in out and "warning" not in out
    # never overwritten silently
    assert main(["models", "new", "my-model"]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["models", "new", "my-model", "--force", "--out", "sub/other.py"]) == 0
    assert (tmp_path / "sub" / "other.py").is_file()
    assert main(["models", "new", "bad name"]) == 2


def test_docs_show_the_template_verbatim():
    text = DOCS.read_text()
    block = re.search(
        r"<!-- example-plugin:start -->\n```python\n(.*?)```\n<!-- example-plugin:end -->", text, re.DOTALL
    )
    assert block is not None
    assert block.group(1) == render_template("my-model", "my_model.py")
    assert len(block.group(1).splitlines()) <= 40


def test_class_name():
    assert class_name("my-model") == "MyModel"
    assert class_name("grasp_clip.v2") == "GraspClipV2"
    assert class_name("3d-net") == "Model3dNet"


@pytest.mark.parametrize(
    "cls, message",
    [
        ("NaNModel", "'synthetic-1' (1 in total) contain NaN"),
        ("WrongShapeModel", "expected (N, 13)"),
        ("BadSumModel", "do not sum to 1"),
        ("MissingSamplesModel", "no output for samples 'synthetic-3'"),
        ("RaisesOnThirdBatch", "exploded on purpose"),
        ("NoPredict", "no callable predict"),
        ("BadMetadata", "'paramters': unknown field"),
    ],
)
def test_check_rejects_broken_plugins(cls, message, capsys):
    assert main(["models", "check", f"{PLUGINS / 'broken.py'}:{cls}"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("error: ")


def test_check_plugin_summary_and_options():
    summary = check_plugin(f"{PLUGINS / 'valid.py'}:ValidModel", n=3, options={"seed": 1})
    assert summary["metadata"]["name"] == "test-valid" and summary["features"] == 6
    assert summary["batch_independent"] and not summary["trainable"]
    reordered = check_plugin(f"{PLUGINS / 'valid.py'}:ShuffledIdsModel", n=3)
    assert reordered["batch_independent"]  # rows were put back in batch order


def test_list_shows_registered_models(monkeypatch, capsys):
    monkeypatch.setattr(registry, "_REGISTERED", {})
    registry.register_builtin("test-valid", f"{PLUGINS / 'valid.py'}:ValidModel")
    assert main(["models", "list", "--details"]) == 0
    out = capsys.readouterr().out
    line = next(row for row in out.splitlines() if row.startswith("test-valid"))
    assert "registered" in line and "roles=edge params=78 latency=measured" in line
