"""GraspSynth as a Hugging Face dataset: one ``datasets.DatasetDict`` per frozen split, and back.

:func:`spbench.data.export.export_hf_dataset` (:func:`write_hf_export` here) writes what
``spbench data export hf`` writes::

    OUT/README.md               the dataset card: YAML metadata (licence, size, task, configs,
                                features, splits and their sizes, the spbench block below), then prose
    OUT/seed0/                  DatasetDict.save_to_disk: dataset_dict.json, train/, val/, test/
    OUT/seed1/ ...              one folder (a Hub "config") per frozen split

Every split folder holds the same samples, cut by its own frozen split.  Features, in
the order of the generator's ``metadata.parquet`` (so the table read back has the
embedded route's columns): ``sample_id``, ``object_type`` (strings); ``grasp_type``
(``ClassLabel`` whose names are the split's vocabulary in order); ``image``, ``depth``,
``mask``, ``seg`` (``datasets.Image``, the generator's PNG bytes as they are: RGB,
16-bit depth in millimetres from the camera plane, target mask 0/255, instance map);
``gaze_x``, ``gaze_y`` (float32, what a model's ``Batch.focus`` holds); every other
metadata column with its own type.

The card's ``spbench`` block is the machine-readable record: format
``spbench-hf-dataset/1``, dataset name, generator version, size, generator seed,
appearance, catalogue hash, vocabulary, and per split folder the split's name, file,
SHA-256 and sample counts, plus the SHA-256 of the split manifest (``splits/MANIFEST.json``).

:func:`dataset_dict_samples` turns a loaded DatasetDict back into spbench's samples
table: the image columns are written once, content-addressed, under
``$SPBENCH_CACHE/hf-files`` (a model process reads files) and replaced by their
paths.  :func:`spbench.data.datasets.load_hf_split_samples` checks that table against the
frozen split (``spbench evaluate --hf-dataset DIR``).

``datasets`` is optional (the ``hf`` extra); it is imported only when one of these
functions runs.
"""

from __future__ import annotations

import copy
import hashlib
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import pandas as pd
import yaml

from spbench.data.catalogue import load_catalogue
from spbench.data.graspsynth import GENERATOR_VERSION, cache_root
from spbench.errors import (
    InvalidInputError,
    MissingExtraError,
    OutputExistsError,
    SplitMismatchError,
    describe_ids,
    missing_extra_message,
)
from spbench.io import atomic_path, file_sha256, make_temp_dir, swap_directory, write_text_atomic
from spbench.splits import SPLIT_NAMES, Split, find_manifest, read_manifest, resolve_split_path, split_hash, split_table
from spbench.version import __version__ as spbench_version
from spbench.vocabulary import load_vocabulary

if TYPE_CHECKING:
    from datasets import DatasetDict, Features  # the hf extra (untyped: Any to mypy)

CARD_FORMAT = "spbench-hf-dataset/1"
CARD_NAME = "README.md"
#: The card's licence: GraspSynth is rendered by spbench's MIT-licensed code from its own catalogue.
DATA_LICENSE = "mit"
#: Columns stored as ``datasets.Image`` (paths in ``metadata.parquet``, bytes in the export).
IMAGE_COLUMNS = ("image", "depth", "mask", "seg")
#: Hub side names read as spbench's.
_SIDE_ALIASES = {"validation": "val"}

__all__ = [
    "CARD_FORMAT",
    "DATA_LICENSE",
    "IMAGE_COLUMNS",
    "check_export_target",
    "check_files",
    "check_sides",
    "config_name",
    "dataset_card",
    "dataset_dict_samples",
    "hf_features",
    "hf_files_root",
    "import_datasets",
    "load_export_config",
    "read_card",
    "read_export_record",
    "size_category",
    "split_provenance",
    "write_hf_export",
]


def import_datasets(purpose: str) -> Any:  # datasets ships no type information
    """The ``datasets`` module, or a MissingExtraError naming the ``hf`` extra."""
    try:
        import datasets  # lazy: the hf extra (spbench[hf]); the rest of spbench never needs it
    except ImportError:
        raise MissingExtraError(missing_extra_message("datasets", purpose)) from None
    return datasets


@contextmanager
def _quiet(hf: ModuleType) -> Iterator[None]:
    """No ``datasets`` progress bars (save_to_disk, load_from_disk) inside; restored after."""
    enabled = hf.utils.is_progress_bar_enabled()
    if enabled:
        hf.utils.disable_progress_bar()
    try:
        yield
    finally:
        if enabled:
            hf.utils.enable_progress_bar()


# ------------------------------------------------------------------------------- what is written
def config_name(split: Split) -> str:
    """The folder (Hub config) of a split: the last part of its name (``graspsynth-v1/tiny/seed0``
    → ``seed0``), ``seed{N}`` for an unnamed one."""
    return split.name.rsplit("/", 1)[-1] if split.name else f"seed{split.seed}"


def size_category(n: int) -> str:
    """The Hub's size category of ``n`` samples (``n<1K``, ``1K<n<10K``, ...)."""
    for limit, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M")):
        if n < limit:
            return label
    return "1M<n<10M"


def split_provenance(split: Split) -> dict[str, Any]:
    """Name, file (relative to its manifest), SHA-256 of a frozen split and the SHA-256 of the
    manifest that records it; ``split_file`` and ``manifest_sha256`` are None for a split
    that is not a file listed in a manifest."""
    digest = split_hash(split)
    record: dict[str, Any] = {"split_name": split.name or None, "split_sha256": digest}
    record.update(split_file=None, manifest_sha256=None)
    if not split.name:
        return record
    try:
        path = resolve_split_path(split.name)
    except SplitMismatchError:
        return record
    manifest = find_manifest(path)
    if manifest is None:
        return record
    key = path.resolve().relative_to(manifest.resolve().parent).as_posix()
    if read_manifest(manifest).get(key) == digest and file_sha256(path) == digest:
        record.update(split_file=key, manifest_sha256=file_sha256(manifest))
    return record


def hf_features(frame: pd.DataFrame, grasp_names: Sequence[str]) -> Features:
    """The ``datasets.Features`` of an export of ``frame`` (metadata columns, in export order)."""
    hf = import_datasets("the Hugging Face dataset")
    out = {}
    for col in frame.columns:
        if col in IMAGE_COLUMNS:
            out[col] = hf.Image()
        elif col in ("gaze_x", "gaze_y"):
            out[col] = hf.Value("float32")
        elif col == "grasp_type":
            out[col] = hf.ClassLabel(names=list(grasp_names))
        elif pd.api.types.is_bool_dtype(frame[col]):
            out[col] = hf.Value("bool")
        elif pd.api.types.is_integer_dtype(frame[col]):
            out[col] = hf.Value("int64")
        elif pd.api.types.is_float_dtype(frame[col]):
            out[col] = hf.Value("float64")
        else:
            out[col] = hf.Value("string")
    return hf.Features(out)


def _columns(rows: pd.DataFrame, src_dir: Path) -> dict[str, list[Any]]:
    data: dict[str, list[Any]] = {}
    for col in rows.columns:
        if col in IMAGE_COLUMNS:  # the PNG bytes as the generator wrote them: lossless, re-encoded never
            data[col] = [{"bytes": (src_dir / rel).read_bytes(), "path": str(rel)} for rel in rows[col]]
        else:
            data[col] = rows[col].tolist()
    return data


def check_files(frame: pd.DataFrame, src_dir: Path) -> None:
    """Every image, depth, mask and seg file the metadata lists is there."""
    missing = [str(rel) for col in IMAGE_COLUMNS if col in frame.columns for rel in frame[col]]
    missing = [rel for rel in missing if not (src_dir / rel).is_file()]
    if missing:
        raise InvalidInputError(
            f"{src_dir}: files listed in metadata.parquet are missing: {describe_ids(missing)}; "
            "regenerate or resume the dataset"
        )


def check_export_target(out: Path, force: bool) -> None:
    """Refuse a non-empty ``out`` without ``force``, and with it anything but an earlier export."""
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a directory; choose another --out")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not force:
        raise OutputExistsError(
            f"{out}: output directory exists and is not empty; pass --force to replace the "
            "Hugging Face export there, or choose another --out"
        )
    ours = (out / CARD_NAME).is_file() and _card_record(out / CARD_NAME) is not None
    older = (out / "export.json").is_file() and (out / "dataset").is_dir()  # spbench's flat export
    if not (ours or older):
        raise OutputExistsError(
            f"{out}: holds files that are not an spbench Hugging Face export; --force replaces only "
            "such an export (the whole folder): choose another --out"
        )


def write_hf_export(
    src_dir: str | Path,
    out: str | Path,
    frame: pd.DataFrame,
    assigned: Sequence[tuple[Split, pd.DataFrame]],
    *,
    sides: Sequence[str] = SPLIT_NAMES,
    force: bool = False,
) -> Path:
    """Write the export of ``frame`` (a generated directory's metadata) under ``out``: for every
    ``(split, table)`` of ``assigned`` (the metadata with that split's ``split`` column, checked
    by the caller) a DatasetDict of ``sides`` in ``out/{config_name(split)}``, then the card.

    Written into a temporary folder beside ``out`` and renamed onto it at the end: an
    interrupted export leaves ``out`` as it was.  :func:`spbench.data.export.export_hf_dataset`
    is the entry point (it loads and checks the directory).
    """
    hf = import_datasets("export --format hf")
    src_dir, out = Path(src_dir), Path(out)
    splits = [split for split, _ in assigned]
    if not splits:
        raise InvalidInputError("export_hf_dataset: no split given; pass the frozen splits to export")
    names = [config_name(s) for s in splits]
    if len(set(names)) != len(names):
        raise InvalidInputError(f"export_hf_dataset: two splits share a folder name: {', '.join(names)}")
    bad = [s for s in sides if s not in SPLIT_NAMES]
    if bad or not sides:
        raise InvalidInputError(
            f"export_hf_dataset: sides {list(sides)!r}; expected a subset of {', '.join(SPLIT_NAMES)}"
        )
    sides = [s for s in SPLIT_NAMES if s in sides]
    vocabularies = sorted({s.vocabulary for s in splits})
    if len(vocabularies) != 1:
        raise InvalidInputError(f"export_hf_dataset: the splits use several vocabularies: {', '.join(vocabularies)}")
    vocab = load_vocabulary(vocabularies[0])
    check_export_target(out, force)
    features = hf_features(frame, vocab.ids)
    stamp = _generator_stamp(src_dir, frame)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(out.parent, f".{out.name}.tmp-")
    try:
        configs: dict[str, dict[str, Any]] = {}
        infos: dict[str, dict[str, int]] = {}
        for (split, table), name in zip(assigned, names, strict=True):
            parts = {}
            for side in sides:
                rows = table[table["split"] == side].drop(columns="split").sort_values("sample_id")
                parts[side] = hf.Dataset.from_dict(_columns(rows, src_dir), features=features)
            with _quiet(hf):
                hf.DatasetDict(parts).save_to_disk(str(tmp / name))
            configs[name] = {
                **split_provenance(split),
                "num_examples": {side: len(parts[side]) for side in sides},
                "seen_object_types": len(split.seen_object_types),
                "unseen_object_types": len(split.unseen_object_types),
            }
            infos[name] = {side: int(parts[side].data.nbytes) for side in sides}
        manifests = {c["manifest_sha256"] for c in configs.values() if c["manifest_sha256"]}
        record = {
            "format": CARD_FORMAT,
            **stamp,
            "vocabulary": vocab.name,
            "grasp_types": list(vocab.ids),
            "spbench_version": spbench_version,
            "datasets_version": hf.__version__,
            "manifest_sha256": manifests.pop() if len(manifests) == 1 else None,
            "configs": configs,
        }
        write_text_atomic(tmp / CARD_NAME, dataset_card(record, features._to_yaml_list(), infos))
        swap_directory(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _generator_stamp(src_dir: Path, frame: pd.DataFrame) -> dict[str, Any]:
    """What the generated directory records about itself (dataset.json, else its metadata)."""
    import json  # lazy: only the export reads dataset.json

    stamp: dict[str, Any] = {}
    try:
        stamp = json.loads((src_dir / "dataset.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        stamp = {}

    def first(col: str, default: Any = None) -> Any:
        return frame[col].iloc[0].item() if col in frame.columns and len(frame) else default

    versions = sorted({str(v) for v in frame["generator_version"]}) if "generator_version" in frame else []
    return {
        "dataset": str(stamp.get("dataset") or first("dataset", "graspsynth-v1")),
        "generator_version": versions[0] if len(versions) == 1 else GENERATOR_VERSION,
        "size": stamp.get("size"),
        "generator_seed": stamp.get("seed", first("seed")),
        "appearance": str(stamp.get("appearance") or first("appearance", "fixed")),
        "image_size": stamp.get("image_size", first("width")),
        "catalogue_sha256": stamp.get("catalogue_sha256"),
        "n_samples": len(frame),
    }


# ------------------------------------------------------------------------------------ the card
def dataset_card(
    record: Mapping[str, Any], feature_list: list[dict[str, Any]], split_bytes: Mapping[str, Mapping[str, int]]
) -> str:
    """The dataset card (README.md): Hub YAML metadata (with the ``spbench`` ``record``), then prose.

    ``feature_list`` is ``Features._to_yaml_list()``; ``split_bytes`` the Arrow bytes of every
    config's sides.  Deterministic: the same export writes the same card.
    """
    configs = record["configs"]
    n = record["n_samples"]
    size = record.get("size") or "custom"
    meta = {
        "pretty_name": f"GraspSynth v1 ({size})",
        "license": DATA_LICENSE,
        "task_categories": ["image-classification"],
        "size_categories": [size_category(n)],
        "tags": ["synthetic", "grasping", "prosthetics", "grasp-type", "semantic-projection", "spbench"],
        "configs": [
            {
                "config_name": name,
                **({"default": True} if k == 0 else {}),
                "data_files": [{"split": side, "path": f"{name}/{side}/*.arrow"} for side in c["num_examples"]],
            }
            for k, (name, c) in enumerate(configs.items())
        ],
        "dataset_info": [
            {
                "config_name": name,
                "features": copy.deepcopy(feature_list),
                "splits": [
                    {"name": side, "num_bytes": split_bytes[name][side], "num_examples": count}
                    for side, count in c["num_examples"].items()
                ],
                "dataset_size": sum(split_bytes[name].values()),
            }
            for name, c in configs.items()
        ],
        "spbench": dict(record),
    }
    front = yaml.safe_dump(meta, sort_keys=False, allow_unicode=True, width=100)
    rows = "\n".join(
        f"| `{name}` | `{c['split_name'] or '-'}` | "
        + " | ".join(str(c["num_examples"].get(side, "-")) for side in SPLIT_NAMES)
        + f" | {c['seen_object_types']} / {c['unseen_object_types']} | `{c['split_sha256'][:16]}…` |"
        for name, c in configs.items()
    )
    first = next(iter(configs))
    n_types = len(load_catalogue().object_types)
    body = f"""
# GraspSynth v1 ({size})

GraspSynth is the embedded dataset of spbench, the open benchmark for
*semantic projection* in prosthetic grasp estimation: can a model pick the right grasp type for an
object type it has never seen? Every image shows a procedurally generated table-top scene rendered
on the CPU (pybullet), with a gaze point on the object to grasp. {n} samples, {n_types} object types,
{len(record["grasp_types"])} grasp types (vocabulary `{record["vocabulary"]}`), {record["image_size"]} px,
appearance `{record["appearance"]}`, generator `{record["generator_version"]}` (generator seed
{record["generator_seed"]}).

Each folder (a Hub *config*) is one frozen, object-aware split of spbench: the test split holds only
object types that train and val never show (the *unseen* types), so test accuracy measures semantic
projection. Use test for evaluation only: never for training, tuning or model selection.

| config | frozen split | train | val | test | seen / unseen types | split SHA-256 |
|---|---|---|---|---|---|---|
{rows}

## Features

| feature | type | content |
|---|---|---|
| `sample_id` | string | `gs1-{{object_type}}-{{index:04d}}` |
| `image` | Image (PNG, RGB) | the rendered scene |
| `depth` | Image (PNG, 16-bit, mode `I;16`) | depth in millimetres from the camera plane (metres: value / 1000) |
| `mask` | Image (PNG, 8-bit) | target mask, 255 = the object to grasp |
| `seg` | Image (PNG, 8-bit) | instance map: 0 table/background, 1 target, 2.. distractors |
| `gaze_x`, `gaze_y` | float32 | focus point, normalised to [0, 1], origin top-left, y down |
| `object_type` | string | the target's object type |
| `grasp_type` | ClassLabel | the target's grasp type; names = vocabulary `{record["vocabulary"]}` in order |

The other columns are the generator's metadata (boxes, attributes, camera, provenance), described
in spbench's `docs/dataset.md`. Images are the generator's PNG bytes, unchanged (lossless).

## Load

```python
from datasets import load_from_disk, load_dataset
splits = load_from_disk("{first}")               # this folder, offline: a DatasetDict
splits = load_dataset("PATH_OR_HUB_ID", "{first}")  # the same, through the card's configs
```

Evaluate a model on it with spbench (scores identical to `spbench evaluate` on the embedded data):
`spbench evaluate MODEL --hf-dataset DIR --split {first} --out runs/NAME`.

## Provenance

The `spbench` block of this card's metadata records the dataset, generator version, size, generator
seed, appearance and catalogue SHA-256, and for every config the frozen split's name, file, SHA-256
and sample counts; `manifest_sha256` is the SHA-256 of the split manifest (`splits/MANIFEST.json`)
that lists those files. Written by spbench {record["spbench_version"]} with `datasets`
{record["datasets_version"]}.

## Licence

`{DATA_LICENSE}`: the images are rendered by spbench's MIT-licensed code from its own object catalogue.

## Citation

Cite spbench (the toolkit, its protocol and this dataset):

```bibtex
@software{{spbench,
  title   = {{spbench: an open benchmark for semantic projection in prosthetic grasp estimation}},
  version = {{{record["spbench_version"]}}},
  note    = {{GraspSynth v1, generator {record["generator_version"]}}}
}}
```

spbench's protocol derives from Zandigohar et al., *Grasp-HGN: Grasping the Unexpected*; cite that
paper too when you use the benchmark (spbench's README shows the entry).
"""
    return f"---\n{front}---\n{body}"


def read_card(path: str | Path) -> dict[str, Any]:
    """The YAML metadata (front matter) of a dataset card; ``path`` is the card or its folder."""
    path = Path(path)
    if path.is_dir():
        path = path / CARD_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot read the dataset card ({exc.strerror or exc})") from None
    if not text.startswith("---\n") or "\n---\n" not in text[3:]:
        raise InvalidInputError(f"{path}: no YAML metadata (a card starts with a '---' block)")
    try:
        meta = yaml.safe_load(text[4 : text.index("\n---\n", 3) + 1])
    except yaml.YAMLError as exc:
        raise InvalidInputError(f"{path}: the card's YAML metadata does not parse ({exc})") from None
    if not isinstance(meta, dict):
        raise InvalidInputError(f"{path}: the card's YAML metadata is not a mapping")
    return meta


def _card_record(path: Path) -> dict[str, Any] | None:
    try:
        record = read_card(path).get("spbench")
    except InvalidInputError:
        return None
    return record if isinstance(record, dict) and record.get("format") == CARD_FORMAT else None


def read_export_record(root: str | Path) -> dict[str, Any]:
    """The ``spbench`` block of an export's card (``root/README.md``), checked."""
    root = Path(root)
    if not (root / CARD_NAME).is_file():
        raise InvalidInputError(
            f"{root}: no dataset card ({CARD_NAME}); not a folder written by `spbench data export hf`"
        )
    record = _card_record(root / CARD_NAME)
    if record is None:
        raise InvalidInputError(
            f"{root / CARD_NAME}: no 'spbench' block of format {CARD_FORMAT!r} in its metadata; "
            "not a folder written by `spbench data export hf` (re-export it)"
        )
    if not isinstance(record.get("configs"), dict) or not record["configs"]:
        raise InvalidInputError(f"{root / CARD_NAME}: its 'spbench' block lists no configs")
    return record


def load_export_config(root: str | Path, name: str) -> DatasetDict:
    """One config of an export as a DatasetDict: ``load_from_disk(root/name)`` where that folder
    was saved with ``save_to_disk`` (what the export writes), else ``load_dataset(root, name)``
    through the card's ``configs`` (a copy downloaded from the Hub after ``push_to_hub``, in
    Parquet; its cache under ``$SPBENCH_CACHE/hf-datasets``)."""
    hf = import_datasets("reading a Hugging Face dataset")
    root = Path(root)
    folder = root / name
    with _quiet(hf):
        if (folder / "dataset_dict.json").is_file():
            loaded = hf.load_from_disk(str(folder))
        elif name in {c.get("config_name") for c in read_card(root).get("configs") or [] if isinstance(c, dict)}:
            loaded = hf.load_dataset(str(root), name, cache_dir=str(cache_root() / "hf-datasets"))
        else:
            raise InvalidInputError(
                f"{folder}: no DatasetDict there (dataset_dict.json missing) and no config {name!r} in the card"
            )
    if not isinstance(loaded, hf.DatasetDict):
        raise InvalidInputError(f"{folder}: holds one Dataset, not a DatasetDict of train/val/test")
    return loaded


# ----------------------------------------------------------------------------- and back again
def hf_files_root() -> Path:
    """``$SPBENCH_CACHE/hf-files``: the image columns of loaded HF datasets, as files."""
    return cache_root() / "hf-files"


def _materialise(raw: Sequence[Mapping[str, Any] | None], column: str, root: Path) -> list[str | None]:
    """Each image's bytes written once under ``root/{column}/{sha[:2]}/{sha}{suffix}``; the paths."""
    paths: list[str | None] = []
    for item in raw:
        data = None if item is None else item.get("bytes")
        if data is None:  # a path-only Image (e.g. an image folder): used where it is
            where = None if item is None else item.get("path")
            if where and Path(where).is_file():
                paths.append(str(Path(where).resolve()))
                continue
            raise InvalidInputError(f"HF dataset: a {column!r} value has neither bytes nor a readable path")
        digest = hashlib.sha256(data).hexdigest()
        suffix = Path(str(item.get("path") or "")).suffix if item else ""
        target = root / column / digest[:2] / f"{digest}{suffix or '.png'}"
        if not (target.is_file() and target.stat().st_size == len(data)):
            # atomic, not flushed: a cache entry named by its own hash, rewritten if ever found short
            with atomic_path(target, fsync=False) as tmp:
                tmp.write_bytes(data)
        paths.append(str(target))
    return paths


def dataset_dict_samples(dataset_dict: DatasetDict, *, files_root: str | Path | None = None) -> pd.DataFrame:
    """spbench's samples table of a DatasetDict (train/val/test; ``validation`` read as val):
    a ``split`` column from the keys, ``grasp_type`` as names (ClassLabel decoded), float32
    columns as float64 (exactly), every Image column written as files under ``files_root``
    (default :func:`hf_files_root`; content-addressed, so written once) and given as paths.
    Where the table has the generator's ``image_sha256``, every image must match it."""
    hf = import_datasets("reading a Hugging Face dataset")
    root = (Path(files_root) if files_root is not None else hf_files_root()).absolute()
    frames = []
    for key in dataset_dict:
        side = _SIDE_ALIASES.get(key, key)
        if side not in SPLIT_NAMES:
            raise InvalidInputError(f"HF dataset: split {key!r}; expected {', '.join(SPLIT_NAMES)}")
        ds = dataset_dict[key]
        table = ds.with_format("arrow")[:]
        images = [c for c in ds.column_names if isinstance(ds.features[c], hf.Image)]
        frame = table.drop(images).to_pandas()
        for col in images:
            frame[col] = _materialise(table.column(col).to_pylist(), col, root)
        if "image" in images and "image_sha256" in frame.columns:  # the generator's own record of each image
            digests = [Path(p).stem if Path(p).is_relative_to(root) else file_sha256(p) for p in frame["image"]]
            changed = frame.loc[frame["image_sha256"].astype(str) != pd.Series(digests), "sample_id"].tolist()
            if changed:
                raise InvalidInputError(
                    f"HF dataset ({key}): the images of samples {describe_ids(changed)} are not the generator's "
                    "(their SHA-256 differs from image_sha256); re-export the dataset"
                )
        for col, feature in ds.features.items():
            if isinstance(feature, hf.ClassLabel):
                frame[col] = [feature.int2str(int(v)) for v in frame[col]]
            elif col in frame.columns and str(frame[col].dtype) == "float32":
                frame[col] = frame[col].astype("float64")
        frame.insert(1, "split", side)
        frames.append(frame[[c for c in ds.column_names[:1]] + ["split"] + [c for c in ds.column_names[1:]]])
    if not frames:
        raise InvalidInputError("HF dataset: the DatasetDict holds no split")
    out = pd.concat(frames, ignore_index=True)
    out["sample_id"] = out["sample_id"].astype(str)
    doubled = sorted(set(out.loc[out["sample_id"].duplicated(), "sample_id"]))
    if doubled:
        raise InvalidInputError(f"HF dataset: samples {describe_ids(doubled)} appear more than once")
    return out


def check_sides(samples: pd.DataFrame, split: Split, *, source: str) -> None:
    """Every sample of ``samples`` sits on the side of ``split`` that the split gives it."""
    truth = split_table(split).set_index("sample_id")["split"]
    known = samples["sample_id"].isin(truth.index)
    wrong = samples.loc[known & (samples["sample_id"].map(truth) != samples["split"]), "sample_id"].tolist()
    if wrong:
        raise SplitMismatchError(
            f"{source}: samples {describe_ids(wrong)} sit in another split (train/val/test) than the frozen "
            f"split {split.name or '(unnamed)'} gives them"
        )
