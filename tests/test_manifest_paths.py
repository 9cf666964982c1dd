"""Sample ids derived from image paths never carry private paths (issue 25, point 1).

A manifest's ``image_path`` may be absolute.  Without a ``sample_id`` column the id is
derived from the path, and that id reaches predictions, splits, submissions and the
site: it must be relative to the manifest's folder, and a path outside that folder is
refused with a message saying what to do.
"""

from __future__ import annotations

import pandas as pd
import pytest
from PIL import Image

from spbench.data.adapters.manifest import InvalidManifestError, load_manifest


def write_image(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", (8, 6), (10, 20, 30)).save(path)


def write_manifest(folder, paths):
    rows = [
        {"image_path": str(p), "object_type": f"obj{i % 2}", "grasp_type": "large_diameter"}
        for i, p in enumerate(paths)
    ]
    pd.DataFrame(rows).to_csv(folder / "manifest.csv", index=False)
    return folder / "manifest.csv"


def test_absolute_paths_inside_the_manifest_folder_give_relative_ids(tmp_path):
    data = tmp_path / "private" / "alice" / "photos"
    images = [data / "img" / "a.png", data / "img" / "sub" / "b.png"]
    for p in images:
        write_image(p)
    samples = load_manifest(write_manifest(data, [p.resolve() for p in images]))
    assert list(samples["sample_id"]) == ["img/a", "img/sub/b"]
    assert not any("alice" in s for s in samples["sample_id"])
    # the images are still found
    assert [str(p.resolve()) for p in images] == list(samples["image"])


def test_absolute_paths_outside_the_manifest_folder_are_refused(tmp_path):
    data = tmp_path / "manifests"
    data.mkdir()
    elsewhere = tmp_path / "home" / "alice" / "secret"
    images = [elsewhere / "a.png", elsewhere / "b.png"]
    for p in images:
        write_image(p)
    with pytest.raises(InvalidManifestError) as info:
        load_manifest(write_manifest(data, [p.resolve() for p in images]))
    message = str(info.value)
    assert "outside the manifest's folder" in message
    assert "sample_id" in message  # says how to fix it
    assert "rows 1, 2" in message


def test_parent_paths_are_refused_as_ids_too(tmp_path):
    data = tmp_path / "manifests"
    data.mkdir()
    write_image(tmp_path / "alice" / "a.png")
    write_image(tmp_path / "alice" / "b.png")
    with pytest.raises(InvalidManifestError, match="outside the manifest's folder"):
        load_manifest(write_manifest(data, ["../alice/a.png", "../alice/b.png"]))


def test_an_explicit_sample_id_column_allows_paths_anywhere(tmp_path):
    data = tmp_path / "manifests"
    data.mkdir()
    images = [tmp_path / "alice" / "a.png", tmp_path / "alice" / "b.png"]
    for p in images:
        write_image(p)
    path = write_manifest(data, [p.resolve() for p in images])
    frame = pd.read_csv(path)
    frame["sample_id"] = ["s1", "s2"]
    frame.to_csv(path, index=False)
    samples = load_manifest(path)
    assert list(samples["sample_id"]) == ["s1", "s2"]
