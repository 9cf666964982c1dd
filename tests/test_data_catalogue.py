"""Invariants of the GraspSynth object catalogue."""

import copy
import re

import numpy as np
import pytest
import yaml

from spbench.data.catalogue import (
    CatalogueError,
    evaluate_expression,
    load_catalogue,
    parse_catalogue,
    part_extents,
    size_attributes,
)
from spbench.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def cat():
    return load_catalogue()


@pytest.fixture(scope="module")
def raw():
    from importlib import resources

    return yaml.safe_load(resources.files("spbench.data").joinpath("catalogue.yaml").read_text())


def test_size_and_coverage(cat):
    vocab = load_vocabulary("v1")
    assert len(cat) >= 62
    counts = {g: sum(o.grasp_type == g for o in cat.object_types) for g in vocab.ids}
    assert set(counts) == set(vocab.ids)
    assert min(counts.values()) >= 4, counts


def test_names_unique_and_snake_case(cat):
    assert len(set(cat.names)) == len(cat.names)
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", n) for n in cat.names)


def test_dims_positive_and_parts_positive(cat):
    rng = np.random.default_rng(0)
    for o in cat.object_types:
        assert all(0 < lo <= hi for _, lo, hi in o.dims), o.name
        for _ in range(5):
            parts = o.resolve(o.sample_dims(rng))
            assert all(min(p.size) > 0 for p in parts), o.name
            box = part_extents(parts)
            # nothing sinks below the table top (1 mm tolerance)
            assert box[0, 2] >= -1e-3, o.name


def test_reasoning_names_size_and_shape(cat):
    shape_words = {
        "cylinder",
        "sphere",
        "disk",
        "rod",
        "plate",
        "cube",
        "block",
        "box",
        "blade",
        "handle",
        "piece",
        "cap",
    }
    for o in cat.object_types:
        assert re.search(r"\d+(\.\d+)?\s*cm", o.reasoning), o.name
        words = set(re.findall(r"[a-z]+", o.reasoning.lower()))
        assert words & shape_words, (o.name, o.reasoning)


def test_same_grasp_types_differ_in_appearance(cat):
    for grasp, names in cat.by_grasp().items():
        looks = {(cat.get(n).appearance.palette[0], cat.get(n).appearance.material) for n in names}
        assert len(looks) == len(names), grasp


def test_size_attributes_follow_geometry(cat):
    # hand-worked: a soda can of diameter 6.5 cm and height 12 cm
    can = cat.get("soda_can")
    attrs = size_attributes(can, {"diameter": 6.5, "height": 12.0})
    assert attrs["size_max_cm"] == pytest.approx(12.0)
    assert attrs["size_min_cm"] == pytest.approx(6.5)
    # every sphere type: power spheres are strictly larger than precision spheres
    power = [
        size_attributes(cat.get(n), {"diameter": lo})["size_min_cm"]
        for n in cat.by_grasp()["power_sphere"]
        for _, lo, _ in cat.get(n).dims
    ]
    precision = [
        size_attributes(cat.get(n), {"diameter": hi})["size_max_cm"]
        for n in cat.by_grasp()["precision_sphere"]
        for _, _, hi in cat.get(n).dims
    ]
    assert min(power) > max(precision)


def test_expressions():
    assert evaluate_expression("height*0.5+1", {"height": 10}) == pytest.approx(6.0)
    assert evaluate_expression("-(a-b)/2", {"a": 3, "b": 1}) == pytest.approx(-1.0)
    with pytest.raises(ValueError):
        evaluate_expression("__import__('os')", {})


def test_bad_catalogue_lists_every_problem(raw):
    bad = copy.deepcopy(raw)
    bad["objects"][0]["grasp_type"] = "mystery"
    bad["objects"][1]["dims"]["diameter"] = [-1, 2]
    bad["objects"][2]["parts"][0]["size"] = ["diamtr", "height"]
    with pytest.raises(CatalogueError) as err:
        parse_catalogue(bad, source="bad.yaml")
    text = str(err.value)
    assert "mystery" in text and "0 < low" in text and "diamtr" in text
    assert len(err.value.problems) >= 3


def test_too_few_types_per_grasp(raw):
    bad = copy.deepcopy(raw)
    bad["objects"] = [o for o in bad["objects"] if o["grasp_type"] != "tip_pinch"]
    keep = [o for o in raw["objects"] if o["grasp_type"] == "tip_pinch"][:3]
    bad["objects"] += keep
    with pytest.raises(CatalogueError, match="tip_pinch.*3 object types"):
        parse_catalogue(bad)


def test_duplicate_names(raw):
    bad = copy.deepcopy(raw)
    bad["objects"].append(copy.deepcopy(bad["objects"][0]))
    with pytest.raises(CatalogueError, match="duplicate"):
        parse_catalogue(bad)
