"""GraspSynth v1: deterministic, cached, resumable generation of the embedded dataset.

Every sample is a pure function of (generator version, catalogue, size, seed,
appearance mode, object type, per-type index): its random numbers come from
``np.random.SeedSequence([seed, crc32(object_type), index, appearance])``, and
each image is rendered from an empty world.  So the same command gives the
same ids, labels, gazes and image bytes for any number of worker processes.

Layout of a generated directory::

    DIR/metadata.parquet         one row per sample (written last, atomically)
    DIR/dataset.json             configuration, counts, catalogue hash
    DIR/images/{type}/{id}.png   RGB
    DIR/depth/{type}/{id}.png    16-bit depth in millimetres from the camera plane
    DIR/mask/{type}/{id}.png     target mask (255 = target)
    DIR/seg/{type}/{id}.png      instance map (0 table/background, 1 target, 2.. distractors)
    DIR/.parts/                  per-chunk partial metadata (resume state)

The pure scene sampling lives in :mod:`spbench.data.scenes`; this module is the shell
around it (the configuration, seeds, rendering, files and the cache).

Coordinates: gaze and boxes are normalised to [0, 1] with the origin at the
top-left image corner, x to the right, y down.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
from tqdm import tqdm

from spbench.data import DATASET_NAME
from spbench.data.catalogue import Catalogue, load_catalogue, size_attributes
from spbench.data.render import Renderer, RenderResult
from spbench.data.scenes import SceneDraw, boxes_from_instance, sample_gaze, sample_scene
from spbench.errors import InvalidInputError, OutputExistsError, require_modules
from spbench.io import write_json_atomic, write_table_atomic
from spbench.system.spawn import spawn_context  # spawned without re-importing the caller's __main__

GENERATOR_VERSION = "graspsynth-1.0"
APPEARANCES = ("fixed", "random")


@dataclass(frozen=True)
class SizeSpec:
    """Images per object type and square resolution (px) of a named size."""

    per_type: int
    resolution: int


SIZES: dict[str, SizeSpec] = {
    "tiny": SizeSpec(3, 64),
    "small": SizeSpec(40, 128),
    "full": SizeSpec(323, 224),  # 62 types x 323 = 20 026 images, the paper's ~20 000
}


@dataclass(frozen=True)
class GenerationConfig:
    """What determines a GraspSynth directory (all of it is stored in dataset.json)."""

    size: str = "small"
    seed: int = 0
    appearance: str = "fixed"
    off_target_share: float = 0.05
    gaze_sigma_deg: float = 1.0
    per_type: int | None = None
    resolution: int | None = None
    generator_version: str = GENERATOR_VERSION

    def __post_init__(self) -> None:
        problems = []
        if self.size not in SIZES:
            problems.append(f"size {self.size!r}; expected one of {', '.join(SIZES)}")
        if self.appearance not in APPEARANCES:
            problems.append(f"appearance {self.appearance!r}; expected one of {', '.join(APPEARANCES)}")
        if not 0.0 <= self.off_target_share <= 1.0:
            problems.append(f"off_target_share {self.off_target_share}; expected a share in [0, 1]")
        if self.gaze_sigma_deg < 0:
            problems.append(f"gaze_sigma_deg {self.gaze_sigma_deg}; expected >= 0 degrees")
        if self.per_type is not None and self.per_type < 1:
            problems.append(f"per_type {self.per_type}; expected >= 1")
        if self.resolution is not None and not 16 <= self.resolution <= 1024:
            problems.append(f"resolution {self.resolution}; expected 16..1024 px")
        if problems:
            raise InvalidInputError(problems)

    @property
    def n_per_type(self) -> int:
        return self.per_type or SIZES[self.size].per_type

    @property
    def image_size(self) -> int:
        return self.resolution or SIZES[self.size].resolution


# --------------------------------------------------------------------------- ids and seeds
def sample_id(object_type: str, index: int) -> str:
    """The stable id of the ``index``-th (0-based) sample of ``object_type``."""
    return f"gs1-{object_type}-{index:04d}"


def sample_rng(config: GenerationConfig, object_type: str, index: int) -> np.random.Generator:
    """The generator of one sample, independent of order and worker count."""
    key = [int(config.seed), zlib.crc32(object_type.encode()), int(index), APPEARANCES.index(config.appearance)]
    return np.random.default_rng(np.random.SeedSequence(key))


def cache_root() -> Path:
    """``$SPBENCH_CACHE`` (default ``~/.cache/spbench``)."""
    env = os.environ.get("SPBENCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "spbench"


def cache_dir(size: str = "small", seed: int = 0, appearance: str = "fixed") -> Path:
    """Cache directory of one generated variant: ``$SPBENCH_CACHE/graspsynth-v1/{size}-seed{seed}``
    (``-random`` appended for the appearance control variant)."""
    suffix = "" if appearance == "fixed" else f"-{appearance}"
    return cache_root() / DATASET_NAME / f"{size}-seed{seed}{suffix}"


# --------------------------------------------------------------------------- one sample (I/O)
_RENDERER: Renderer | None = None


def _renderer() -> Renderer:
    global _RENDERER
    if _RENDERER is None:
        _RENDERER = Renderer()
    return _RENDERER


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _png(path: Path, array: np.ndarray, mode: str | None = None) -> str:
    """Write an RGB PNG with Pillow (compress level 4, deterministic bytes); return its SHA-256.

    The RGB images keep Pillow's encoder and level so their bytes (and the
    ``image_sha256`` column) match data generated before the auxiliary images
    got the faster encoder below.
    """
    from PIL import Image  # lazy: Pillow comes with the data / models extras

    buf = io.BytesIO()
    Image.fromarray(array, mode=mode).save(buf, format="PNG", compress_level=4)
    data = buf.getvalue()
    _write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def encode_gray_png(array: np.ndarray, level: int = 1) -> bytes:
    """Lossless greyscale PNG of a (H, W) uint8 or uint16 array: no row filter, zlib ``level``.

    Pillow tries every PNG row filter on every row; for the flat auxiliary
    maps (depth, mask, instance map) that costs more than it saves, so these
    are written directly (a valid PNG any reader decodes to the same array).
    """
    array = np.asarray(array)
    if array.ndim != 2 or array.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"encode_gray_png: expected a 2-D uint8 or uint16 array, got {array.dtype} {array.shape}")
    h, w = array.shape
    depth_bits = 8 * array.dtype.itemsize
    rows = array.astype(array.dtype.newbyteorder(">"), copy=False).view(np.uint8).reshape(h, -1)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()  # filter byte 0 per row

    def chunk(tag: bytes, body: bytes) -> bytes:
        return len(body).to_bytes(4, "big") + tag + body + zlib.crc32(tag + body).to_bytes(4, "big")

    header = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([depth_bits, 0, 0, 0, 0])
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, level)) + chunk(b"IEND", b"")
    )


def render_sample(
    cat: Catalogue, config: GenerationConfig, object_type: str, index: int, out_dir: Path | None = None
) -> dict[str, Any]:
    """Render one sample; write its PNGs under ``out_dir`` (if given); return its metadata row."""
    obj = cat.get(object_type)
    rng = sample_rng(config, object_type, index)
    renderer = _renderer()
    for attempt in range(20):  # noqa: B007 - read after the loop (scene_attempts)
        draw = sample_scene(cat, obj, config, rng)
        result = renderer.render(draw.scene)
        target = result.instance == 1
        if target.any():
            break
    else:  # pragma: no cover - the camera always looks at the target
        raise RuntimeError(f"{object_type} #{index}: target not visible after 20 scene draws")
    off = bool(rng.random() < config.off_target_share)
    gx, gy = sample_gaze(target, draw.scene.camera.fov_deg, rng, off_target=off, sigma_deg=config.gaze_sigma_deg)
    n_obj = len(draw.scene.objects)
    boxes = boxes_from_instance(result.instance, n_obj)
    target_box = boxes[0]
    if target_box is None:  # pragma: no cover - the loop above keeps only scenes with the target visible
        raise RuntimeError(f"{object_type} #{index}: target has no box")
    objects = [
        {
            "object_type": o.object_type,
            "role": "target" if k == 0 else "distractor",
            "grasp_type": cat.get(o.object_type).grasp_type,
            "box": None if b is None else [round(float(v), 6) for v in b],
            "pixels": int((result.instance == k + 1).sum()),
        }
        for k, (o, b) in enumerate(zip(draw.scene.objects, boxes))
    ]
    sid = sample_id(object_type, index)
    rel = {kind: f"{kind}/{object_type}/{sid}.png" for kind in ("images", "depth", "mask", "seg")}
    row = {
        "sample_id": sid,
        "object_type": object_type,
        "grasp_type": obj.grasp_type,
        "index": index,
        "image": rel["images"],
        "depth": rel["depth"],
        "mask": rel["mask"],
        "seg": rel["seg"],
        "gaze_x": float(gx),
        "gaze_y": float(gy),
        "off_target_gaze": off,
        "box_x0": target_box[0],
        "box_y0": target_box[1],
        "box_x1": target_box[2],
        "box_y1": target_box[3],
        "target_pixels": int(target.sum()),
        "objects": json.dumps(objects, separators=(",", ":")),
        "n_distractors": n_obj - 1,
        "shape_family": obj.shape_family,
        "has_handle": obj.has_handle,
        **size_attributes(obj, draw.dims),
        "dims_cm": json.dumps({k: round(v, 3) for k, v in draw.dims.items()}),
        "material": draw.material,
        "camera_distance_m": draw.distance_m,
        "camera_elevation_deg": draw.elevation_deg,
        "camera_azimuth_deg": draw.azimuth_deg,
        "fov_deg": draw.scene.camera.fov_deg,
        "scene_attempts": attempt + 1,
        "width": draw.scene.width,
        "height": draw.scene.height,
        "appearance": config.appearance,
        "seed": config.seed,
        "generator_version": config.generator_version,
        "dataset": DATASET_NAME,
    }
    if out_dir is not None:
        row["image_sha256"] = _png(out_dir / rel["images"], result.rgb)
        depth_mm = np.clip(np.round(result.depth * 1000.0), 0, 65535).astype(np.uint16)
        _write_bytes(out_dir / rel["depth"], encode_gray_png(depth_mm))
        _write_bytes(out_dir / rel["mask"], encode_gray_png((target * 255).astype(np.uint8)))
        _write_bytes(out_dir / rel["seg"], encode_gray_png(result.instance.astype(np.uint8)))
    return row


def render_arrays(
    object_type: str, index: int, config: GenerationConfig | None = None
) -> tuple[SceneDraw, RenderResult]:
    """(scene draw, render result) of one sample without writing files (for examples and tests)."""
    cat = load_catalogue()
    config = config or GenerationConfig(size="tiny")
    obj = cat.get(object_type)
    rng = sample_rng(config, object_type, index)
    while True:
        draw = sample_scene(cat, obj, config, rng)
        result = _renderer().render(draw.scene)
        if (result.instance == 1).any():
            return draw, result


# --------------------------------------------------------------------------- generation (I/O shell)
CHUNK_SIZE = 48


class ChunkExecutor(Protocol):
    """Runs the chunk jobs elsewhere (:class:`spbench.jobs.executors.RayChunkMap`): each job's
    (position in ``jobs``, its metadata rows), in the order they finish."""

    def map_unordered(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]: ...


def plan(cat: Catalogue, config: GenerationConfig) -> list[tuple[str, int]]:
    """All (object_type, index) pairs in generation order (index-major, so chunks mix types)."""
    return [(o.name, i) for i in range(config.n_per_type) for o in cat.object_types]


def _chunk_job(args: tuple[dict[str, Any], list[tuple[str, int]], str]) -> list[dict[str, Any]]:
    config_dict, items, out_dir = args
    config = GenerationConfig(**config_dict)
    cat = load_catalogue()
    return [render_sample(cat, config, t, i, Path(out_dir)) for t, i in items]


def catalogue_sha256() -> str:
    return hashlib.sha256(resources.files("spbench.data").joinpath("catalogue.yaml").read_bytes()).hexdigest()


def _describe(config: GenerationConfig, cat: Catalogue) -> dict[str, Any]:
    return {
        "dataset": DATASET_NAME,
        **asdict(config),
        "n_per_type": config.n_per_type,
        "image_size": config.image_size,
        "n_object_types": len(cat),
        "catalogue_sha256": catalogue_sha256(),
    }


def _chunk_complete(out_dir: Path, part: Path) -> bool:
    """A chunk is done when its partial metadata exists and every image hash matches."""
    if not part.is_file():
        return False
    try:
        frame = pd.read_parquet(part)
    except (OSError, ValueError):  # a truncated or foreign file: render the chunk again
        return False
    for rel, digest in zip(frame["image"], frame["image_sha256"]):
        path = out_dir / rel
        if not path.is_file() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            return False
    for kind in ("depth", "mask", "seg"):
        if not all((out_dir / rel).is_file() for rel in frame[kind]):
            return False
    return True


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def generate(
    out_dir: str | Path,
    config: GenerationConfig | None = None,
    *,
    workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    executor: ChunkExecutor | None = None,
) -> Path:
    """Generate (or finish generating) a GraspSynth directory; return its path.

    ``executor``: None renders the chunks in a local process pool of ``workers``;
    else an object whose ``map_unordered(fn, jobs)`` yields ``(position, fn(job))``
    as jobs finish (:class:`spbench.jobs.executors.RayChunkMap`).  The files are the
    same either way.

    Resumable: chunks whose partial metadata and image hashes check out are
    skipped.  ``metadata.parquet`` is written atomically once every chunk is
    done.  A directory generated with another configuration is refused unless
    ``force`` (which starts it afresh).
    """
    require_modules(("pybullet", "PIL"), "rendering GraspSynth")  # before a pool of workers fails on it
    config = config or GenerationConfig()
    cat = load_catalogue()
    out_dir = Path(out_dir)
    parts_dir = out_dir / ".parts"
    desc = _describe(config, cat)
    stamp = parts_dir / "config.json"
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputExistsError(f"{out_dir}: exists and is not a directory; choose another --out")
    if stamp.is_file() or (out_dir / "dataset.json").is_file():
        old = json.loads((stamp if stamp.is_file() else out_dir / "dataset.json").read_text())
        old = {k: old.get(k) for k in desc}
        if old != desc and not force:
            diff = sorted(k for k in desc if old.get(k) != desc[k])
            raise OutputExistsError(
                f"{out_dir}: holds GraspSynth data generated with other settings "
                f"({', '.join(diff)} differ); pass --force to regenerate it, or choose "
                "another --out"
            )
        if old != desc:
            shutil.rmtree(parts_dir, ignore_errors=True)
            (out_dir / "metadata.parquet").unlink(missing_ok=True)
            (out_dir / "dataset.json").unlink(missing_ok=True)
        elif (out_dir / "metadata.parquet").is_file():
            return out_dir
    elif out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise OutputExistsError(
            f"{out_dir}: directory exists, is not empty and holds no GraspSynth data; "
            "choose another --out or pass --force"
        )
    parts_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(stamp, desc)

    items = plan(cat, config)
    chunks = [items[k : k + CHUNK_SIZE] for k in range(0, len(items), CHUNK_SIZE)]
    part_paths = [parts_dir / f"chunk-{k:05d}.parquet" for k in range(len(chunks))]
    todo = [k for k, part in enumerate(part_paths) if not _chunk_complete(out_dir, part)]
    workers = default_workers() if workers is None else max(1, int(workers))
    cfg = asdict(config)
    jobs = [(cfg, chunks[k], str(out_dir)) for k in todo]
    bar = tqdm(
        total=len(items),
        initial=len(items) - sum(len(chunks[k]) for k in todo),
        unit="img",
        desc=f"graspsynth {config.size}",
        disable=not progress,
    )
    try:
        if executor is not None:
            for position, rows in executor.map_unordered(_chunk_job, jobs):
                write_table_atomic(part_paths[todo[position]], pd.DataFrame(rows))
                bar.update(len(rows))
        elif workers == 1 or len(jobs) <= 1:
            results = map(_chunk_job, jobs)
            for k, rows in zip(todo, results):
                write_table_atomic(part_paths[k], pd.DataFrame(rows))
                bar.update(len(rows))
        else:
            with spawn_context().Pool(min(workers, len(jobs))) as pool:
                for k, rows in zip(todo, pool.imap(_chunk_job, jobs)):
                    write_table_atomic(part_paths[k], pd.DataFrame(rows))
                    bar.update(len(rows))
    finally:
        bar.close()
    frame = pd.concat([pd.read_parquet(p) for p in part_paths], ignore_index=True)
    order = {name: k for k, name in enumerate(cat.names)}
    frame = frame.assign(_o=frame["object_type"].map(order)).sort_values(["_o", "index"]).drop(columns="_o")
    frame = frame.reset_index(drop=True)
    write_table_atomic(out_dir / "metadata.parquet", frame)
    counts = frame.groupby("grasp_type").size().to_dict()
    write_json_atomic(
        out_dir / "dataset.json",
        {
            **desc,
            "n_samples": len(frame),
            "samples_per_grasp": counts,
            "off_target_gazes": int(frame["off_target_gaze"].sum()),
        },
    )
    return out_dir


def ensure_generated(
    size: str = "small", seed: int = 0, workers: int | None = None, progress: bool = True, appearance: str = "fixed"
) -> Path:
    """The cache directory of (size, seed, appearance), generated first if missing or incomplete."""
    out = cache_dir(size, seed, appearance)
    if (out / "metadata.parquet").is_file() and (out / "dataset.json").is_file():
        return out
    return generate(
        out, GenerationConfig(size=size, seed=seed, appearance=appearance), workers=workers, progress=progress
    )


def load_metadata(directory: str | Path) -> pd.DataFrame:
    """The metadata table of a generated GraspSynth directory (pandas DataFrame)."""
    path = Path(directory) / "metadata.parquet"
    if not path.is_file():
        raise InvalidInputError(
            f"{path}: no GraspSynth metadata; generate it with "
            f"`spbench data generate --out {directory}` (or resume an interrupted run)"
        )
    return pd.read_parquet(path)


def with_overrides(config: GenerationConfig, **changes: Any) -> GenerationConfig:
    """A copy of ``config`` with ``changes`` (None values ignored)."""
    return replace(config, **{k: v for k, v in changes.items() if v is not None})
