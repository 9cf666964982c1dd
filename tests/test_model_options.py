"""Provenance never lies (issue 25, point 2): an option that cannot apply is an error, and
``spbench models list --details`` lists every option with its type, default and meaning.

Before: ``-o view=crop -o crop_share=0.6667`` on photos without gaze gave the whole-image predictions
while run.json recorded the crop; ``models list --details`` showed no options at all.
"""

from __future__ import annotations

import inspect

import pytest
from test_real_data import make_photo_folder

import spbench.api as api
from spbench.cli import main
from spbench.errors import SpbenchError
from spbench.plugin import GraspModel, model_options

#: bundled models whose every option declares its meaning
DECLARED = {
    "efficientnet-lite0-probe": "spbench.baselines.efficientnet_probe:EfficientNetProbe",
    "attribute-bottleneck": "spbench.baselines.attribute_bottleneck:AttributeBottleneck",
    "label-semantics": "spbench.baselines.semantic_cloud:LabelSemantics",
    "colour-histogram": "spbench.baselines.colour_histogram:ColourHistogramModel",
    "small-cnn": "spbench.baselines.small_cnn:SmallCNN",
    "uniform": "spbench.baselines.uniform:UniformModel",
    "grasp-vit": "spbench.baselines.paper_models:GraspViT",
    "grasp-clip-plus": "spbench.baselines.paper_models:GraspCLIPPlus",
    "grasp-effnet": "spbench.baselines.paper_models:GraspEffNet",
    "grasp-yolo": "spbench.baselines.grasp_yolo:GraspYolo",
    "grasp-llava-plus": "spbench.baselines.llava.model:GraspLLaVAPlus",
}


def test_model_options_come_from_the_signature_and_the_declared_meanings():
    class Toy(GraspModel):
        OPTIONS = {"size": "side in pixels"}

        def __init__(self, size: int = 64, name=None, *, share=0.5, **extra):
            pass

    options = {o.name: o for o in model_options(Toy)}
    assert list(options) == ["size", "name", "share"]  # **extra is not an option
    assert (options["size"].type, options["size"].default, options["size"].help) == ("int", "64", "side in pixels")
    assert (options["name"].type, options["name"].default, options["name"].help) == ("any", "None", "")
    assert (options["share"].type, options["share"].default) == ("float", "0.5")


def test_models_list_details_shows_every_option_with_type_default_and_meaning(capsys):
    from spbench.run.registry import load_object

    assert main(["models", "list", "--details"]) == 0
    out = capsys.readouterr().out
    blocks: dict[str, list[str]] = {}
    current = None
    for line in out.splitlines():
        if line.startswith("    -o ") and current is not None:
            blocks[current].append(line.strip())
        elif line and not line.startswith(" "):
            current = line.split()[0]
            blocks[current] = []
    from spbench.run.registry import list_models

    bundled = {e.name: e.target for e in list_models() if e.source == "bundled"}
    assert set(DECLARED) <= set(bundled)
    for name, target in bundled.items():  # every bundled model declares every option's meaning
        cls = load_object(target)
        params, seen = [], set()
        for klass in cls.__mro__:  # **options are forwarded to the base class's constructor
            if "__init__" not in klass.__dict__ or klass is object:
                continue
            own = list(inspect.signature(klass.__dict__["__init__"]).parameters.values())[1:]
            params += [p for p in own if p.kind != p.VAR_KEYWORD and p.name not in seen]
            seen |= {p.name for p in own}
            if not any(p.kind == p.VAR_KEYWORD for p in own):
                break
        lines = {line.split(":")[0][3:]: line for line in blocks[name]}
        assert list(lines) == [p.name for p in params], name
        for p in params:
            line = lines[p.name]
            assert f"default {p.default!r}" in line, line
            meaning = line.split("; ", 1)[1] if "; " in line else ""
            assert len(meaning) > 10, f"{name} -o {p.name}: no meaning shown ({line})"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    from spbench.config import DataConfig

    root = tmp_path_factory.mktemp("options")
    labels = make_photo_folder(root / "photos")
    return DataConfig(manifest=labels, mapping=root / "photos" / "grasps.yaml", split_column="split")


@pytest.mark.parametrize(
    ("model", "options", "named"),
    [
        ("efficientnet-lite0-probe", {"view": "crop", "crop_share": 0.6667}, "view=crop -o crop_share=0.6667"),
        ("efficientnet-lite0-probe", {"crop_share": 0.6667}, "crop_share=0.6667"),
        ("colour-histogram", {"window": 0.5}, "window=0.5"),
    ],
)
def test_an_explicit_crop_on_photos_without_gaze_is_an_error(photos, tmp_path, model, options, named):
    from spbench.config import RunConfig

    out = tmp_path / "run"
    with pytest.raises(SpbenchError) as err:
        api.evaluate(model, out=out, data=photos, options=options, config=RunConfig(latency_samples=0, progress=False))
    text = " ".join(str(err.value).split())
    assert f"-o {named} cannot apply" in text and "no gaze" in text, text
    assert not (out / "predictions.parquet").exists()  # nothing predicted under a crop it did not use


def test_crop_share_cannot_apply_to_the_whole_view():
    from spbench.baselines.backbone import InputConfig

    with pytest.raises(SpbenchError, match="crop_share 0.6 cannot apply to view 'whole'"):
        InputConfig.from_options("whole", 0.6, 224)
    assert InputConfig.from_options(None, None, 224) == InputConfig()  # not given: the defaults


def test_the_default_crop_says_it_is_the_whole_image_without_gaze():
    from spbench.baselines.backbone import InputConfig

    assert "whole image on samples without gaze" in InputConfig.from_options(None, None, 224).view_words
    assert InputConfig.from_options("crop", None, 224).view_words == "crop view"  # given: refused without gaze
