"""A decoded-image cache: the images of a run, decoded once, as one uint8 ``.npy`` array.

Decoding a 64x64 PNG takes 0.1-0.25 ms, more than a small model spends on it,
so the runner decodes the images of a run once into an (N, H, W, 3) uint8
array at the model's input resolution and afterwards only slices it (opened
with ``np.load(mmap_mode="r")``: nothing is read until a batch needs it).

Layout, under :func:`cache_root` (``$SPBENCH_CACHE/image-cache``, default
``~/.cache/spbench/image-cache``)::

    <key>/index.json          what the array holds (the commit point of a build)
    <key>/images-<build>.npy  (N, H, W, 3) uint8, row i = image of paths[i]

``key`` hashes the format version, the resolution and the ordered list of
absolute image paths (:func:`cache_key`).  ``index.json`` records those, the
sample ids, and each source file's size and modification time (ns).  A cache
whose index does not match the files on disk now is *stale* and is rebuilt;
an edit that keeps both a file's size and its mtime is not noticed (delete the
folder or pass ``--no-image-cache``).

The cache is bounded: after each build the least recently used caches (by the
mtime of their ``index.json``, set whenever a cache is opened or built) are
removed until the whole cache is at most :func:`cache_max_bytes`
(``$SPBENCH_CACHE_MAX_GB``, default :data:`DEFAULT_CACHE_MAX_GB` GB; ``none``
for no limit).  The cache just built is always kept, and so is a folder whose
build another process is still writing.  Removing a cache another run still
maps is safe: its pages stay until that run closes them (unlink, not truncate).

A build writes the array to a temporary file through a thread pool (Pillow
releases the GIL while decoding), fsyncs it, renames it and then replaces
``index.json`` atomically: a killed build leaves either the old cache or none.
Decoding is :func:`decode_image`, the same function :func:`load_images` uses
(the runner without a cache, ``LabelledSamples.batches``, the baselines), so the
pixels are identical.  :func:`load_depths` reads depth maps.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from spbench.errors import InvalidInputError
from spbench.io import write_json_atomic

#: Bump when the layout or the decoding changes: older caches are then ignored.
CACHE_VERSION = 1
INDEX_FILE = "index.json"
#: ``max_bytes`` default: read :func:`cache_max_bytes` when the build ends.
_FROM_ENVIRONMENT = object()
#: The size limit without ``$SPBENCH_CACHE_MAX_GB``, in GB (10**9 bytes).
DEFAULT_CACHE_MAX_GB = 4.0
#: A temporary array younger than this (seconds) is a build in progress: never evicted.
BUILD_GRACE_S = 3600.0
#: Threads decoding images while a cache is built.
BUILD_THREADS = min(8, os.cpu_count() or 1)


class ImageCacheUnavailable(Exception):
    """The images cannot go into one array (native sizes differ); the runner decodes per batch instead."""


def decode_image(path: str, resolution: tuple[int, int] | None) -> np.ndarray:
    """One image as uint8 (H, W, 3) RGB, bilinearly resized to ``resolution`` = (height, width) if given."""
    from PIL import Image  # lazy: Pillow comes with the data / models extras; scoring never decodes images

    with Image.open(path) as opened:
        img = opened.convert("RGB")
        if resolution is not None and img.size != (resolution[1], resolution[0]):
            img = img.resize((resolution[1], resolution[0]), Image.Resampling.BILINEAR)
        return np.asarray(img, dtype=np.uint8)


# One decoder for both paths (per batch and into the image cache), so the pixels are identical.
_load_image = decode_image


def load_images(
    paths: Sequence[str], resolution: tuple[int, int] | None = None, *, pool: Executor | None = None
) -> np.ndarray | list[np.ndarray]:
    """Decode RGB images to uint8 (H, W, 3); resized to ``resolution`` = (height, width) if given.

    ``pool`` (a ``concurrent.futures`` executor) decodes in parallel (Pillow releases
    the GIL while decoding).  Returns one (B, H, W, 3) array when all share a size, else a list.
    """
    if pool is not None and len(paths) > 1:
        arrays = list(pool.map(_load_image, paths, [resolution] * len(paths)))
    else:
        arrays = [_load_image(path, resolution) for path in paths]
    if arrays and all(a.shape == arrays[0].shape for a in arrays):
        return np.stack(arrays)
    return arrays


def load_depths(paths: Sequence[str]) -> np.ndarray | list[np.ndarray]:
    """Depth maps in metres: ``.npy`` as stored, 16-bit PNG read as millimetres."""
    from PIL import Image  # lazy: Pillow comes with the data / models extras; scoring never decodes images

    arrays = []
    for path in paths:
        if str(path).endswith(".npy"):
            arrays.append(np.load(path, allow_pickle=False).astype(np.float32))
        else:
            with Image.open(path) as img:
                arrays.append(np.asarray(img, dtype=np.float32) / 1000.0)
    if arrays and all(a.shape == arrays[0].shape for a in arrays):
        return np.stack(arrays)
    return arrays


def cache_root() -> Path:
    """``$SPBENCH_CACHE/image-cache``, default ``~/.cache/spbench/image-cache``."""
    base = os.environ.get("SPBENCH_CACHE") or Path.home() / ".cache" / "spbench"
    return Path(base) / "image-cache"


def cache_max_bytes() -> int | None:
    """The image cache's size limit in bytes: ``$SPBENCH_CACHE_MAX_GB`` GB (a positive
    number; ``none`` for no limit), default :data:`DEFAULT_CACHE_MAX_GB`."""
    raw = os.environ.get("SPBENCH_CACHE_MAX_GB", "").strip()
    if not raw:
        return int(DEFAULT_CACHE_MAX_GB * 1e9)
    if raw.lower() in ("none", "unlimited"):
        return None
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise InvalidInputError(
            f"SPBENCH_CACHE_MAX_GB={raw!r}: expected a positive number of GB (e.g. 4 or 0.5) or 'none' for "
            f"no limit; unset it for the default {DEFAULT_CACHE_MAX_GB:g} GB"
        )
    return int(value * 1e9)


def _now() -> float:
    """Seconds since the epoch (a seam for tests of the eviction order)."""
    return time.time()


def _mark_used(folder: Path) -> None:
    """Set the mtime of ``folder/index.json`` (its contents unchanged): the cache's last use."""
    now = _now()
    try:
        os.utime(folder / INDEX_FILE, (now, now))
    except OSError:  # no index yet, or a read-only cache: it is only never ranked as recent
        pass


def _folder_bytes(folder: Path) -> int:
    total = 0
    for entry in folder.iterdir():
        try:
            total += entry.stat().st_size if entry.is_file() else 0
        except OSError:  # removed meanwhile
            pass
    return total


def _last_used(folder: Path) -> float:
    for path in (folder / INDEX_FILE, folder):
        try:
            return path.stat().st_mtime
        except OSError:
            continue
    return 0.0


def _building(folder: Path) -> bool:
    """A temporary array written recently: another process is building this cache."""
    for entry in folder.glob(".*.tmp"):
        try:
            if time.time() - entry.stat().st_mtime < BUILD_GRACE_S:
                return True
        except OSError:
            pass
    return False


def cache_size(root: str | Path | None = None) -> int:
    """Bytes held by every cache under ``root`` (default :func:`cache_root`)."""
    root = Path(root or cache_root())
    if not root.is_dir():
        return 0
    return sum(_folder_bytes(f) for f in root.iterdir() if f.is_dir())


def evict_caches(max_bytes: int | None, *, root: str | Path | None = None, keep: Sequence[Path] = ()) -> list[Path]:
    """Remove least recently used caches under ``root`` until they hold at most ``max_bytes``.

    ``keep`` folders and builds in progress are never removed (so the total can stay
    above the limit when they alone exceed it).  Returns the removed folders.
    """
    root = Path(root or cache_root())
    if max_bytes is None or not root.is_dir():
        return []
    kept = {Path(k).resolve() for k in keep}
    folders = [f for f in root.iterdir() if f.is_dir()]
    sizes = {f: _folder_bytes(f) for f in folders}
    total = sum(sizes.values())
    removed = []
    for folder in sorted(folders, key=_last_used):
        if total <= max_bytes:
            break
        if folder.resolve() in kept or _building(folder):
            continue
        shutil.rmtree(folder, ignore_errors=True)  # another process may be removing it too
        total -= sizes[folder]
        removed.append(folder)
    return removed


def cache_key(paths: Sequence[str], resolution: tuple[int, int] | None) -> str:
    """Folder name of the cache of ``paths`` (in this order) at ``resolution``: 24 hex digits."""
    digest = hashlib.sha256(f"spbench-image-cache v{CACHE_VERSION} {_resolution_text(resolution)}\n".encode())
    for path in paths:
        digest.update(os.path.abspath(str(path)).encode() + b"\n")
    return digest.hexdigest()[:24]


def _resolution_text(resolution: Sequence[int] | None) -> str:
    return "native" if resolution is None else f"{int(resolution[0])}x{int(resolution[1])}"


def file_fingerprints(paths: Sequence[str]) -> np.ndarray:
    """(N, 2) int64: size in bytes and modification time in ns of each file."""
    out = np.empty((len(paths), 2), dtype=np.int64)
    for i, path in enumerate(paths):
        try:
            st = os.stat(path)
        except OSError as exc:
            raise InvalidInputError(
                f"image {path} cannot be read ({exc.strerror or exc}); check the samples table's image paths"
            ) from None
        out[i] = st.st_size, st.st_mtime_ns
    return out


@dataclass(frozen=True)
class ImageCache:
    """An opened cache: ``images[i]`` is the decoded image of ``paths[i]``.

    ``built`` says whether this call decoded the images (cold) or found them
    (warm); ``build_s`` is the seconds the build took (0 when warm).
    """

    folder: Path
    array_path: Path
    images: np.ndarray
    paths: tuple[str, ...]
    resolution: tuple[int, int] | None
    built: bool = False
    build_s: float = 0.0

    def __len__(self) -> int:
        return len(self.paths)

    def info(self) -> dict[str, Any]:
        """What run.json records about the cache."""
        return {
            "used": True,
            "folder": str(self.folder),
            "file": self.array_path.name,
            "shape": list(self.images.shape),
            "built": self.built,
            "build_s": self.build_s,
        }


def stale_reasons(
    index: Mapping[str, Any], paths: Sequence[str], resolution: Sequence[int] | None, fingerprints: np.ndarray
) -> list[str]:
    """Why ``index`` does not describe these files (empty when the cache is fresh).  Pure."""
    reasons = []
    if index.get("version") != CACHE_VERSION:
        reasons.append(f"format version {index.get('version')} != {CACHE_VERSION}")
    if index.get("resolution") != _resolution_text(resolution):
        reasons.append(f"resolution {index.get('resolution')} != {_resolution_text(resolution)}")
    if index.get("paths") != [os.path.abspath(str(p)) for p in paths]:
        reasons.append("other image paths")
        return reasons
    stored = np.asarray([index.get("sizes", []), index.get("mtimes_ns", [])], dtype=np.int64).T
    if stored.shape != fingerprints.shape:
        reasons.append("index damaged")
    else:
        changed = np.flatnonzero((stored != fingerprints).any(axis=1))
        if len(changed):
            reasons.append(f"{len(changed)} image file(s) changed since the build, first {paths[changed[0]]}")
    return reasons


def open_cache(
    paths: Sequence[str],
    resolution: tuple[int, int] | None,
    *,
    root: str | Path | None = None,
    fingerprints: np.ndarray | None = None,
) -> ImageCache | None:
    """The fresh cache of ``paths`` at ``resolution``, memory-mapped read-only; None if absent or stale."""
    folder = Path(root or cache_root()) / cache_key(paths, resolution)
    try:
        index = json.loads((folder / INDEX_FILE).read_text())
    except (OSError, ValueError):
        return None
    if fingerprints is None:
        fingerprints = file_fingerprints(paths)
    if stale_reasons(index, paths, resolution, fingerprints):
        return None
    array_path = folder / str(index.get("array", ""))
    try:
        images = np.load(array_path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError):
        return None
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[0] != len(paths) or images.shape[3] != 3:
        return None
    _mark_used(folder)
    return ImageCache(
        folder=folder, array_path=array_path, images=images, paths=tuple(map(str, paths)), resolution=resolution
    )


def build_cache(
    paths: Sequence[str],
    resolution: tuple[int, int] | None,
    *,
    sample_ids: Sequence[str] | None = None,
    root: str | Path | None = None,
    threads: int | None = None,
    progress: bool = True,
    fingerprints: np.ndarray | None = None,
    max_bytes: int | None | object = _FROM_ENVIRONMENT,
) -> ImageCache:
    """Decode every image of ``paths`` into a new cache (replacing a stale one) and open it.

    Afterwards least recently used caches are evicted down to ``max_bytes``
    (default :func:`cache_max_bytes`; None: no limit), this one kept.

    Raises :class:`ImageCacheUnavailable` when ``resolution`` is None and the
    images differ in size, InvalidInputError naming the sample when an image
    cannot be read.
    """

    start = time.perf_counter()
    limit = cache_max_bytes() if max_bytes is _FROM_ENVIRONMENT else max_bytes
    paths = [str(p) for p in paths]
    ids = [str(s) for s in sample_ids] if sample_ids is not None else [str(i) for i in range(len(paths))]
    if not paths:
        raise ImageCacheUnavailable("no images")
    folder = Path(root or cache_root()) / cache_key(paths, resolution)
    folder.mkdir(parents=True, exist_ok=True)
    # Fingerprints before decoding: a file edited during the build makes the cache stale, not wrong.
    if fingerprints is None:
        fingerprints = file_fingerprints(paths)

    def decode(i: int) -> np.ndarray:
        try:
            return decode_image(paths[i], resolution)
        except Exception as exc:
            raise InvalidInputError(
                f"cannot read the image of sample {ids[i]!r} ({paths[i]}): {type(exc).__name__}: {exc}"
            ) from None

    first = decode(0)
    shape = (len(paths), *first.shape)
    build = uuid.uuid4().hex[:12]
    name = f"images-{build}.npy"
    tmp = folder / f".{name}.tmp"
    # Written through a memory map, straight to disk: a large dataset never has to fit in memory.
    try:
        array = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=shape)
        array[0] = first

        def fill(i: int) -> None:
            image = decode(i)
            if image.shape != first.shape:
                raise ImageCacheUnavailable(f"{paths[i]} is {image.shape}, {paths[0]} is {first.shape}")
            array[i] = image

        with (
            ThreadPoolExecutor(max_workers=threads or BUILD_THREADS, thread_name_prefix="spbench-cache") as pool,
            tqdm(
                total=len(paths), initial=1, unit="image", desc="image cache", disable=not progress, leave=False
            ) as bar,
        ):
            # Blocks of futures, not one per image up front: bounded memory for large datasets.
            for lo in range(1, len(paths), 4096):
                for _ in pool.map(fill, range(lo, min(lo + 4096, len(paths)))):
                    bar.update(1)
        array.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, folder / name)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    old = None
    try:
        old = json.loads((folder / INDEX_FILE).read_text()).get("array")
    except (OSError, ValueError):
        pass
    write_json_atomic(
        folder / INDEX_FILE,
        {
            "version": CACHE_VERSION,
            "resolution": _resolution_text(resolution),
            "shape": list(shape),
            "array": name,
            "n_images": len(paths),
            "sample_ids": ids,
            "paths": [os.path.abspath(p) for p in paths],
            "sizes": fingerprints[:, 0].tolist(),
            "mtimes_ns": fingerprints[:, 1].tolist(),
        },
    )
    if old and old != name:
        # A stale array; a process still mapping it keeps its pages (unlink, not truncate).
        (folder / os.path.basename(old)).unlink(missing_ok=True)
    images = np.load(folder / name, mmap_mode="r", allow_pickle=False)
    _mark_used(folder)
    evict_caches(limit if isinstance(limit, int) else None, root=root, keep=[folder])
    return ImageCache(
        folder=folder,
        array_path=folder / name,
        images=images,
        paths=tuple(paths),
        resolution=resolution,
        built=True,
        build_s=time.perf_counter() - start,
    )


def ensure_cache(
    paths: Sequence[str],
    resolution: tuple[int, int] | None,
    *,
    sample_ids: Sequence[str] | None = None,
    root: str | Path | None = None,
    threads: int | None = None,
    progress: bool = True,
    max_bytes: int | None | object = _FROM_ENVIRONMENT,
) -> ImageCache:
    """The fresh cache of ``paths`` at ``resolution``: opened if there is one, built otherwise
    (then older caches are evicted down to ``max_bytes``, see :func:`build_cache`)."""
    fingerprints = file_fingerprints(paths)
    cache = open_cache(paths, resolution, root=root, fingerprints=fingerprints)
    if cache is not None:
        return cache
    return build_cache(
        paths,
        resolution,
        sample_ids=sample_ids,
        root=root,
        threads=threads,
        progress=progress,
        fingerprints=fingerprints,
        max_bytes=max_bytes,
    )
