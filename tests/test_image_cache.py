"""The decoded-image cache: identical pixels, staleness, atomic builds, and the runner with and without it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from spbench.data.image_cache import (
    INDEX_FILE,
    ImageCacheUnavailable,
    build_cache,
    cache_key,
    cache_root,
    ensure_cache,
    file_fingerprints,
    open_cache,
    stale_reasons,
)
from spbench.errors import InvalidInputError

PLUGINS = Path(__file__).parent / "plugins"
VALID = f"{PLUGINS / 'valid.py'}:ValidModel"


def _write_images(root: Path, n: int, seed: int = 0, size=(10, 12)) -> list[str]:
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        path = root / f"img{i:02d}.png"
        Image.fromarray(rng.integers(0, 256, size=(*size, 3), dtype=np.uint8)).save(path)
        paths.append(str(path))
    return paths


def _pil_reference(path: str, resolution) -> np.ndarray:
    """Independent of benchmark code: Pillow's RGB conversion and bilinear resize, as documented."""
    img = Image.open(path).convert("RGB")
    if resolution is not None:
        img = img.resize((resolution[1], resolution[0]), Image.BILINEAR)
    return np.array(img)


def _touch_changed(path: str, seed: int) -> None:
    """New pixels in an image file, with an mtime certainly different from before (coarse clocks)."""
    before = os.stat(path).st_mtime_ns
    rng = np.random.default_rng(seed)
    Image.fromarray(rng.integers(0, 256, size=(10, 12, 3), dtype=np.uint8)).save(path)
    os.utime(path, ns=(before + 10**9, before + 10**9))


def test_build_then_open_gives_the_decoded_pixels(tmp_path):
    paths = _write_images(tmp_path, 7)
    root = tmp_path / "cache"
    cold = ensure_cache(paths, (8, 6), sample_ids=[f"s{i}" for i in range(7)], root=root, threads=3, progress=False)
    assert cold.built and cold.build_s > 0
    expected = np.stack([_pil_reference(p, (8, 6)) for p in paths])
    np.testing.assert_array_equal(cold.images, expected)

    warm = ensure_cache(paths, (8, 6), root=root, progress=False)
    assert not warm.built and warm.build_s == 0.0
    assert isinstance(warm.images, np.memmap) and not warm.images.flags.writeable
    assert warm.images.shape == (7, 8, 6, 3) and warm.images.dtype == np.uint8
    np.testing.assert_array_equal(warm.images, expected)
    assert warm.folder == root / cache_key(paths, (8, 6))
    index = json.loads((warm.folder / INDEX_FILE).read_text())
    assert index["sample_ids"] == [f"s{i}" for i in range(7)] and index["resolution"] == "8x6"
    assert index["sizes"] == [os.stat(p).st_size for p in paths]

    # Native size: no resizing at all.
    native = ensure_cache(paths, None, root=root, progress=False)
    np.testing.assert_array_equal(native.images, np.stack([_pil_reference(p, None) for p in paths]))


def test_a_changed_image_makes_the_cache_stale(tmp_path):
    paths = _write_images(tmp_path, 5)
    root = tmp_path / "cache"
    first = ensure_cache(paths, (4, 4), root=root, progress=False)
    old_file = first.array_path
    _touch_changed(paths[3], seed=99)
    assert open_cache(paths, (4, 4), root=root) is None
    again = ensure_cache(paths, (4, 4), root=root, progress=False)
    assert again.built and again.folder == first.folder and again.array_path != old_file
    assert not old_file.exists()  # the stale array is removed
    np.testing.assert_array_equal(again.images[3], _pil_reference(paths[3], (4, 4)))
    assert not np.array_equal(again.images[3], first.images[3])  # the old mapping still reads the old pixels
    np.testing.assert_array_equal(again.images[:3], first.images[:3])


def test_stale_reasons_by_hand():
    paths = ["/a.png", "/b.png"]
    prints = np.array([[10, 100], [20, 200]])
    index = {"version": 1, "resolution": "8x8", "paths": paths, "sizes": [10, 20], "mtimes_ns": [100, 200]}
    assert stale_reasons(index, paths, (8, 8), prints) == []
    assert stale_reasons(index, paths, None, prints) == ["resolution 8x8 != native"]
    assert stale_reasons(index, paths[::-1], (8, 8), prints) == ["other image paths"]
    assert stale_reasons(index, paths, (8, 8), np.array([[10, 100], [20, 201]])) == [
        "1 image file(s) changed since the build, first /b.png"
    ]
    assert stale_reasons({**index, "version": 0}, paths, (8, 8), prints)[0].startswith("format version")
    assert cache_key(paths, (8, 8)) != cache_key(paths[::-1], (8, 8)) != cache_key(paths, (8, 9))
    assert cache_key(paths, (8, 8)) == cache_key(list(paths), (8, 8)) and len(cache_key(paths, None)) == 24


def test_cache_root_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("SPBENCH_CACHE", str(tmp_path))
    assert cache_root() == tmp_path / "image-cache"
    monkeypatch.delenv("SPBENCH_CACHE")
    assert cache_root() == Path.home() / ".cache" / "spbench" / "image-cache"


def test_failed_build_leaves_the_old_cache_and_no_temporary_file(tmp_path, monkeypatch):
    import spbench.data.image_cache as module

    paths = _write_images(tmp_path, 6)
    root = tmp_path / "cache"
    good = ensure_cache(paths, (4, 4), root=root, progress=False)
    _touch_changed(paths[0], seed=5)
    real = module.decode_image

    def flaky(path, resolution):
        if path == paths[4]:
            raise OSError("disk went away")
        return real(path, resolution)

    monkeypatch.setattr(module, "decode_image", flaky)
    with pytest.raises(InvalidInputError, match=r"sample 's4'.*img04.png.*disk went away"):
        build_cache(paths, (4, 4), sample_ids=[f"s{i}" for i in range(6)], root=root, progress=False)
    assert sorted(p.name for p in good.folder.iterdir()) == sorted([INDEX_FILE, good.array_path.name])
    monkeypatch.setattr(module, "decode_image", real)
    assert open_cache(paths, (4, 4), root=root) is None  # still stale: the failed build committed nothing


def test_mixed_native_sizes_and_missing_files(tmp_path):
    (tmp_path / "other").mkdir()
    paths = _write_images(tmp_path, 3) + _write_images(tmp_path / "other", 1, size=(5, 5))
    with pytest.raises(ImageCacheUnavailable):
        build_cache(paths, None, root=tmp_path / "cache", progress=False)
    assert ensure_cache(paths, (4, 4), root=tmp_path / "cache", progress=False).images.shape == (4, 4, 4, 3)
    with pytest.raises(InvalidInputError, match="nope.png cannot be read"):
        file_fingerprints([paths[0], str(tmp_path / "nope.png")])


# ----------------------------------------------------------------------------- through the runner


def _samples(root: Path) -> pd.DataFrame:
    paths = _write_images(root, 9, seed=4)
    rng = np.random.default_rng(1)
    return pd.DataFrame(
        {
            "sample_id": [f"s{i}" for i in range(9)],
            "split": ["val"] * 4 + ["test"] * 5,
            "image": paths,
            "gaze_x": rng.uniform(size=9),
            "gaze_y": rng.uniform(size=9),
        }
    )


def test_runner_predictions_are_identical_with_and_without_the_cache(tmp_path):
    from spbench.run import evaluate
    from spbench.vocabulary import default_vocabulary

    samples = _samples(tmp_path)
    root = tmp_path / "cache"

    def run(name: str, cache: bool):
        result = evaluate(
            VALID,
            samples,
            tmp_path / name,
            batch_size=4,
            latency_samples=0,
            progress=False,
            image_cache=cache,
            image_cache_root=root,
        )
        return pd.read_parquet(result.predictions), json.loads(result.run_json.read_text())["image_cache"]

    cached, info = run("cached", True)
    plain, plain_info = run("plain", False)
    assert info["used"] and info["built"] and info["shape"] == [9, 8, 8, 3]
    assert not plain_info["used"]
    pd.testing.assert_frame_equal(cached, plain)

    # A changed image: the next cached run rebuilds and predicts from the new pixels.
    _touch_changed(samples["image"][6], seed=11)
    cached2, info2 = run("cached2", True)
    plain2, _ = run("plain2", False)
    assert info2["used"] and info2["built"]
    pd.testing.assert_frame_equal(cached2, plain2)
    changed = cached2["sample_id"] == "s6"
    grasps = list(default_vocabulary().ids)
    assert not np.allclose(cached2.loc[changed, grasps].to_numpy(), cached.loc[changed, grasps].to_numpy())
    pd.testing.assert_frame_equal(cached2.loc[~changed], cached.loc[~changed])

    warm, info3 = run("warm", True)
    assert info3["used"] and not info3["built"]
    pd.testing.assert_frame_equal(warm, plain2)
