"""The image cache is bounded (issue 25, point 7): a size limit with least-recently-used eviction."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from spbench.data import image_cache
from spbench.data.image_cache import ensure_cache
from spbench.errors import InvalidInputError


def _images(folder, n, seed):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(n):
        path = folder / f"img{i:02d}.png"
        Image.fromarray(rng.integers(0, 256, size=(16, 16, 3), dtype=np.uint8)).save(path)
        paths.append(str(path))
    return paths


def _folders(root):
    return sorted(p.name for p in root.iterdir() if p.is_dir())


def test_the_least_recently_used_cache_is_evicted_past_the_limit(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    sets = [_images(tmp_path / f"set{k}", 8, k) for k in range(3)]
    clock = iter(range(1_000_000, 2_000_000, 10))
    monkeypatch.setattr(image_cache, "_now", lambda: float(next(clock)))
    a = ensure_cache(sets[0], (16, 16), root=root, progress=False, max_bytes=None)
    b = ensure_cache(sets[1], (16, 16), root=root, progress=False, max_bytes=None)
    assert _folders(root) == sorted([a.folder.name, b.folder.name])
    limit = image_cache.cache_size(root) + 100  # room for two caches, not three
    # use A again: B is now the least recently used
    again = ensure_cache(sets[0], (16, 16), root=root, progress=False, max_bytes=limit)
    assert not again.built
    c = ensure_cache(sets[2], (16, 16), root=root, progress=False, max_bytes=limit)
    assert _folders(root) == sorted([a.folder.name, c.folder.name])
    assert image_cache.cache_size(root) <= limit
    # B is rebuilt when asked for again, with the same pixels
    b2 = ensure_cache(sets[1], (16, 16), root=root, progress=False, max_bytes=limit)
    assert b2.built
    np.testing.assert_array_equal(np.asarray(b2.images), np.asarray(b.images))


def test_the_cache_just_built_is_kept_even_when_alone_over_the_limit(tmp_path):
    root = tmp_path / "cache"
    paths = _images(tmp_path / "set", 4, 0)
    cache = ensure_cache(paths, (16, 16), root=root, progress=False, max_bytes=10)
    assert cache.folder.is_dir()
    assert np.asarray(cache.images).shape == (4, 16, 16, 3)


def test_the_limit_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv("SPBENCH_CACHE_MAX_GB", raising=False)
    assert image_cache.cache_max_bytes() == int(image_cache.DEFAULT_CACHE_MAX_GB * 1e9)
    monkeypatch.setenv("SPBENCH_CACHE_MAX_GB", "0.5")
    assert image_cache.cache_max_bytes() == 500_000_000
    monkeypatch.setenv("SPBENCH_CACHE_MAX_GB", "none")
    assert image_cache.cache_max_bytes() is None
    for bad in ("lots", "-1", "0", "nan"):
        monkeypatch.setenv("SPBENCH_CACHE_MAX_GB", bad)
        with pytest.raises(InvalidInputError, match="SPBENCH_CACHE_MAX_GB"):
            image_cache.cache_max_bytes()


def test_a_build_in_progress_elsewhere_is_not_evicted(tmp_path):
    root = tmp_path / "cache"
    busy = root / ("0" * 24)
    busy.mkdir(parents=True)
    (busy / ".images-x.npy.tmp").write_bytes(b"\0" * 50_000)
    paths = _images(tmp_path / "set", 4, 0)
    ensure_cache(paths, (16, 16), root=root, progress=False, max_bytes=20_000)
    assert (busy / ".images-x.npy.tmp").is_file()
