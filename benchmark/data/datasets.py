"""Glue: a dataset plus a frozen split → a samples table and a ground-truth table.

For the embedded dataset the sample ids are a deterministic function of the
catalogue and the number of images per object type of a size
(``gs1-{object_type}-{index:04d}``), so splits and ground truth need no
rendering; only :func:`load_samples` needs the images (and generates them on
request).  Real datasets come in through a manifest
(:func:`load_samples_from_manifest`).

Where a table came from travels beside it, not inside it: :func:`load_split_truth`,
:func:`load_split_samples` and :func:`load_manifest_split` return a
:class:`LoadedSplit`, the table plus its :class:`SplitProvenance` (split name,
SHA-256, dataset, dataset version).  A frame's ``attrs`` dict is not used: pandas
drops it without a word on a concat, a merge or some indexing.  Scores computed
on different hashes are never mixed (docs/protocol.md §2).  :func:`truth_table`,
:func:`load_samples` and :func:`load_samples_from_manifest` keep returning the
plain table.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from spbench.data import graspsynth, hf_dataset
from spbench.data.adapters.manifest import GraspMapping, load_manifest, manifest_vocabulary
from spbench.data.catalogue import load_catalogue
from spbench.errors import InvalidInputError, SplitMismatchError, describe_ids
from spbench.splits import (
    PAPER_UNSEEN_SHARE,
    SPLIT_NAMES,
    Split,
    load_split,
    make_split,
    resolve_split_path,
    split_from_column,
    split_hash,
    split_table,
)
from spbench.vocabulary import Vocabulary

if TYPE_CHECKING:
    from datasets import DatasetDict  # the data extra's Hugging Face datasets

GRASPSYNTH = "graspsynth-v1"
DATASETS = (GRASPSYNTH,)
GRASPSYNTH_SIZES = ("tiny", "small", "full")
TRUTH_COLUMNS = ("sample_id", "split", "object_type", "grasp_type")

__all__ = [
    "DATASETS",
    "GRASPSYNTH",
    "LoadedSplit",
    "SplitProvenance",
    "assign_split",
    "dataset_info",
    "dataset_sample_table",
    "frozen_split_names",
    "graspsynth_sample_id",
    "load_hf_split_samples",
    "load_manifest_split",
    "load_samples",
    "load_samples_from_manifest",
    "load_split_samples",
    "load_split_truth",
    "resolve_split",
    "split_hash",
    "truth_table",
]


def _check_dataset(dataset: str) -> None:
    if dataset not in DATASETS:
        raise InvalidInputError(
            f"unknown dataset {dataset!r}; built-in datasets: {', '.join(DATASETS)}. Real data comes in "
            "through a manifest (see docs/real-data.md)"
        )


def _check_size(size: str) -> None:
    if size not in GRASPSYNTH_SIZES:
        raise InvalidInputError(f"unknown GraspSynth size {size!r}; expected one of {', '.join(GRASPSYNTH_SIZES)}")


def graspsynth_sample_id(object_type: str, index: int) -> str:
    """The GraspSynth v1 sample id of image ``index`` (0-based, per object type)."""
    return graspsynth.sample_id(object_type, index)


def graspsynth_images_per_type(size: str) -> int:
    """Images per object type of a GraspSynth size, as the generator defines it."""
    _check_size(size)
    return int(graspsynth.SIZES[size].per_type)


def dataset_info(dataset: str = GRASPSYNTH, *, size: str = "small") -> dict[str, str]:
    """Name and generator version recorded in the dataset's splits."""
    _check_dataset(dataset)
    _check_size(size)
    return {"dataset": dataset, "dataset_version": str(graspsynth.GENERATOR_VERSION), "size": size}


def dataset_sample_table(dataset: str = GRASPSYNTH, *, size: str = "small") -> pd.DataFrame:
    """``sample_id, object_type, grasp_type`` of every sample of a built-in dataset size,
    computed from the catalogue and the per-type image count (no rendering)."""
    _check_dataset(dataset)
    n = graspsynth_images_per_type(size)
    rows = [
        (graspsynth_sample_id(obj.name, i), obj.name, obj.grasp_type)
        for obj in load_catalogue().object_types
        for i in range(n)
    ]
    table = pd.DataFrame(rows, columns=["sample_id", "object_type", "grasp_type"])
    check_one_grasp_per_type(table, source=f"{dataset}/{size}")
    return table


def check_one_grasp_per_type(table: pd.DataFrame, *, source: str) -> None:
    """GraspSynth promises one grasp type per object type.  That is a property of this
    dataset (checked here), not a rule of the protocol, where labels belong to samples
    (docs/protocol.md v1.1 §1)."""
    per_type = table.groupby("object_type")["grasp_type"].nunique()
    several = sorted(per_type[per_type > 1].index)
    if several:
        raise InvalidInputError(
            f"{source}: object types {describe_ids(several)} carry more than one grasp "
            "type, but this dataset promises one per type; the catalogue is broken"
        )


_SEED_NAME = re.compile(r"^seed(\d+)$")


def resolve_split(dataset: str, split: str | Path | Split, *, size: str = "small") -> Split:
    """A verified frozen split: ``"seed0"`` → ``splits/{dataset}/{size}/seed0.json``;
    a path is loaded as it is.  Checks that the split belongs to this dataset, size and
    generator version (a split frozen under another GraspSynth version is an error)."""
    if isinstance(split, Split):
        loaded, where = split, split.name or "(unnamed split)"
    elif isinstance(split, str) and _SEED_NAME.match(split):
        _check_dataset(dataset)
        _check_size(size)
        where = str(resolve_split_path(f"{dataset}/{size}/{split}"))
        loaded = load_split(where)
    else:
        where = str(resolve_split_path(split))
        loaded = load_split(where)
    if loaded.dataset != dataset:
        raise SplitMismatchError(f"split {loaded.name or split!s} is for dataset {loaded.dataset!r}, not {dataset!r}")
    split_size = loaded.params.get("size")
    if split_size is not None and split_size != size:
        raise SplitMismatchError(
            f"split {loaded.name or split!s} is for GraspSynth size {split_size!r}, not {size!r}; pass "
            f"--size {split_size} or a split of size {size}"
        )
    if dataset == GRASPSYNTH:
        current = str(graspsynth.GENERATOR_VERSION)
        if loaded.dataset_version != current:
            shown_size = split_size or size
            raise SplitMismatchError(
                f"{where}: split was frozen for GraspSynth generator version {loaded.dataset_version!r}, "
                f"but this spbench generates version {current!r}; samples and labels may differ. Re-freeze "
                f"the splits with `spbench splits make --dataset {dataset} --size {shown_size} --seed 0 "
                f"--seed 1 --seed 2 --out splits/{dataset}/{shown_size} --force` (then commit splits/ and "
                "splits/MANIFEST.json), or use the spbench version that froze them"
            )
    return loaded


def assign_split(
    samples: pd.DataFrame, split: Split, *, source: str, complete: bool = True, check_version: bool = False
) -> pd.DataFrame:
    """``samples`` with a ``split`` column (train/val/test) taken from a frozen split.

    Every sample must be in the split with the object and grasp type the split
    records; with ``complete`` the split's samples must all be present too
    (``complete=False`` accepts a dataset that holds only part of them, e.g. one
    generated with fewer images per type).  With ``check_version`` (built-in
    datasets) a ``generator_version`` column must equal the split's ``dataset_version``.
    Row order is kept; mismatches raise one SplitMismatchError listing them.
    """
    truth = split_table(split)
    ids = set(samples["sample_id"].astype(str))
    expected = set(truth["sample_id"])
    label = split.name or "(unnamed)"
    problems = []
    if ids - expected:
        problems.append(
            f"{source}: samples {describe_ids(sorted(ids - expected))} are not in split "
            f"{label}; wrong split, size or dataset version?"
        )
    if complete and expected - ids:
        problems.append(
            f"{source}: split {label} lists samples {describe_ids(sorted(expected - ids))} that the dataset lacks"
        )
    if check_version and "generator_version" in samples.columns:
        versions = sorted({str(v) for v in samples["generator_version"].unique()})
        if versions != [split.dataset_version]:
            problems.append(
                f"{source}: generated with GraspSynth {', '.join(versions)}, but split {label} is for "
                f"{split.dataset_version!r}; regenerate the data (`spbench data generate ... --force`) or use "
                "a split frozen for that version"
            )
    if problems:
        raise SplitMismatchError(problems)
    sides = truth.set_index("sample_id")
    keys = samples["sample_id"].astype(str)
    out = samples.copy()
    out["split"] = keys.map(sides["split"]).to_numpy()
    clash = (out["object_type"].astype(str).to_numpy() != keys.map(sides["object_type"]).to_numpy()) | (
        out["grasp_type"].astype(str).to_numpy() != keys.map(sides["grasp_type"]).to_numpy()
    )
    if clash.any():
        raise SplitMismatchError(
            f"{source}: samples {describe_ids(out.loc[clash, 'sample_id'].tolist())} have other object or "
            f"grasp types than split {label} records"
        )
    return out


@dataclass(frozen=True)
class SplitProvenance:
    """Which frozen split a table was cut by: recorded in run.json and scores.json.

    ``hash`` is the split's SHA-256 (:func:`spbench.splits.split_hash`); ``name``
    is the split's own name (e.g. ``graspsynth-v1/small/seed0``), None when unnamed.
    """

    name: str | None
    hash: str
    dataset: str
    dataset_version: str

    @classmethod
    def of(cls, split: Split) -> SplitProvenance:
        """The provenance of a frozen split."""
        return cls(
            name=split.name, hash=split_hash(split), dataset=split.dataset, dataset_version=split.dataset_version
        )


@dataclass(frozen=True)
class LoadedSplit:
    """A samples (or ground-truth) table, the split it was joined with and that split's provenance."""

    samples: pd.DataFrame
    split: Split
    provenance: SplitProvenance


def _loaded(frame: pd.DataFrame, split: Split) -> LoadedSplit:
    return LoadedSplit(samples=frame, split=split, provenance=SplitProvenance.of(split))


def load_split_truth(
    dataset: str = GRASPSYNTH, split: str | Path | Split = "seed0", size: str = "small"
) -> LoadedSplit:
    """Ground truth ``sample_id, split, object_type, grasp_type`` of a dataset and split
    (what ``spbench score --dataset D --split S`` scores against) with its provenance;
    needs no images."""
    loaded = resolve_split(dataset, split, size=size)
    return _loaded(split_table(loaded), loaded)


def truth_table(dataset: str = GRASPSYNTH, split: str | Path | Split = "seed0", size: str = "small") -> pd.DataFrame:
    """Ground truth ``sample_id, split, object_type, grasp_type`` of a dataset and split
    (what ``spbench score --dataset D --split S`` scores against); needs no images.
    :func:`load_split_truth` returns it with its provenance."""
    return load_split_truth(dataset, split, size).samples


def _join(samples: pd.DataFrame, split: Split, *, source: str, check_version: bool = False) -> pd.DataFrame:
    """Attach the split column; the table's ids must be exactly the split's ids."""
    merged = assign_split(samples, split, source=source, complete=True, check_version=check_version)
    order = {"train": 0, "val": 1, "test": 2}
    merged = merged.sort_values(["split", "sample_id"], key=lambda s: s.map(order) if s.name == "split" else s)
    lead = ["sample_id", "split", "image", "gaze_x", "gaze_y", "object_type", "grasp_type"]
    cols = [c for c in lead if c in merged.columns] + [c for c in merged.columns if c not in lead]
    return merged[cols].reset_index(drop=True)


def load_samples(
    dataset: str = GRASPSYNTH,
    split: str | Path | Split = "seed0",
    size: str = "small",
    *,
    generate: bool = True,
    seed: int = 0,
    appearance: str = "fixed",
) -> pd.DataFrame:
    """Samples of a built-in dataset joined with a frozen split (the table of
    :func:`load_split_samples`, which returns it with its provenance)."""
    return load_split_samples(dataset, split, size, generate=generate, seed=seed, appearance=appearance).samples


def load_split_samples(
    dataset: str = GRASPSYNTH,
    split: str | Path | Split = "seed0",
    size: str = "small",
    *,
    generate: bool = True,
    seed: int = 0,
    appearance: str = "fixed",
) -> LoadedSplit:
    """Samples of a built-in dataset joined with a frozen split, with the split's provenance.

    Columns ``sample_id, split, image`` (absolute path), ``gaze_x, gaze_y,
    object_type, grasp_type``, then the rest of the generator's metadata.
    ``generate=True`` renders (or resumes) the dataset into the cache when it
    is missing; ``seed`` is the generator seed and ``appearance`` its variant
    (``"random"`` is the control); the split depends on neither.
    """
    loaded = resolve_split(dataset, split, size=size)
    if generate:
        folder = Path(graspsynth.ensure_generated(size, seed=seed, appearance=appearance))
    else:
        folder = Path(graspsynth.cache_dir(size, seed=seed, appearance=appearance))
        if not (folder / "metadata.parquet").is_file():
            raise InvalidInputError(
                f"{folder}: GraspSynth {size} (seed {seed}) is not generated; run `spbench data generate "
                f"--size {size} --seed {seed}` or pass generate=True"
            )
    meta = graspsynth.load_metadata(folder)
    meta = meta.copy()
    for col in ("image", *(c for c in ("depth", "mask", "seg") if c in meta.columns)):  # paths a model may open
        meta[col] = [str((folder / p).resolve()) if not Path(p).is_absolute() else str(p) for p in meta[col]]
    return _loaded(_join(meta, loaded, source=str(folder), check_version=True), loaded)


def frozen_split_names(dataset: str = GRASPSYNTH, *, size: str = "small") -> list[str]:
    """The names of the frozen splits of a built-in dataset size (``["seed0", "seed1", ...]``,
    by seed), the files ``splits/{dataset}/{size}/seed{N}.json``."""
    _check_dataset(dataset)
    _check_size(size)
    try:
        folder = resolve_split_path(f"{dataset}/{size}/seed0").parent
    except SplitMismatchError:
        return []
    seeds = sorted(int(m.group(1)) for p in folder.glob("seed*.json") if (m := _SEED_NAME.match(p.stem)))
    return [f"seed{n}" for n in seeds]


def load_hf_split_samples(
    source: str | Path | DatasetDict,
    split: str = "seed0",
    *,
    size: str | None = None,
    files_root: str | Path | None = None,
) -> LoadedSplit:
    """Samples of GraspSynth read back from a Hugging Face export, joined with the frozen split,
    with its provenance: the table :func:`load_split_samples` gives, for ``spbench evaluate
    --hf-dataset DIR``.

    ``source`` is a folder written by ``spbench data export hf`` (``split`` names its config,
    ``seed0``, ...; ``size`` is read from its card and, when given, must agree) or one of its
    config folders, or a loaded ``datasets.DatasetDict`` (then ``size`` is required).  Checked:
    the card's split hash is the frozen split's; the DatasetDict's train/val/test hold exactly
    the split's samples on the split's sides, with its object and grasp types and generator
    version.  The image columns become files under ``files_root`` (default
    ``$SPBENCH_CACHE/hf-files``, content-addressed: written once) and their paths.  Gaze is
    float32 in the export, as in every model's ``Batch.focus``.
    """
    recorded_hash = None
    if isinstance(source, (str, Path)):
        root = Path(source)
        if (root / "dataset_dict.json").is_file() and not (root / hf_dataset.CARD_NAME).is_file():
            if split not in ("seed0", root.name):
                raise InvalidInputError(f"{root}: a config folder of {root.parent}; it holds {root.name}, not {split}")
            root, split = root.parent, root.name
        record = hf_dataset.read_export_record(root)
        configs = record["configs"]
        if split not in configs:
            raise InvalidInputError(
                f"{root}: no split {split!r} in this export; it holds {', '.join(configs)} (pass --split NAME)"
            )
        if record.get("dataset") != GRASPSYNTH:
            raise SplitMismatchError(f"{root}: an export of dataset {record.get('dataset')!r}, not {GRASPSYNTH!r}")
        recorded_size = str(record.get("size"))
        if size is not None and size != recorded_size:
            raise SplitMismatchError(
                f"{root}: holds GraspSynth size {recorded_size!r} (its card), not {size!r}; drop --size or pass "
                f"--size {recorded_size}"
            )
        size = recorded_size
        recorded_hash = configs[split].get("split_sha256")
        dataset_dict = hf_dataset.load_export_config(root, split)
        where = str(root / split)
    else:
        if size is None:
            raise InvalidInputError("load_hf_split_samples: pass size= (tiny, small, full) with a DatasetDict")
        dataset_dict, where = source, f"DatasetDict ({split})"
    frozen = resolve_split(GRASPSYNTH, split, size=size)
    if recorded_hash is not None and recorded_hash != split_hash(frozen):
        raise SplitMismatchError(
            f"{where}: exported from split {split} with SHA-256 {str(recorded_hash)[:12]}…, but this spbench's "
            f"frozen {split} of size {size} has {split_hash(frozen)[:12]}…; re-export it with this spbench"
        )
    samples = hf_dataset.dataset_dict_samples(dataset_dict, files_root=files_root)
    absent = [side for side in SPLIT_NAMES if side not in set(samples["split"])]
    if absent:
        raise InvalidInputError(
            f"{where}: holds no {', '.join(absent)} split; the benchmark's samples are train, val and test "
            "(export them all: no --splits)"
        )
    hf_dataset.check_sides(samples, frozen, source=where)
    return _loaded(_join(samples.drop(columns="split"), frozen, source=where, check_version=True), frozen)


def load_samples_from_manifest(
    manifest_path: str | Path,
    split_path_or_seed: str | Path | int | Split | None = 0,
    *,
    mapping: GraspMapping | str | Path | None = None,
    vocabulary: Vocabulary | str | None = None,
    unseen_share: float | None = None,
    val_share: float = 0.1,
    check_images: bool = True,
    split_column: str | None = None,
    return_split: bool = False,
) -> pd.DataFrame | tuple[pd.DataFrame, Split]:
    """Samples of a real dataset (a manifest, see docs/real-data.md) joined with a split:
    the table of :func:`load_manifest_split` (which takes the same arguments and returns
    it with its split and provenance); ``return_split``: return ``(samples, split)``."""
    loaded = load_manifest_split(
        manifest_path,
        split_path_or_seed,
        mapping=mapping,
        vocabulary=vocabulary,
        unseen_share=unseen_share,
        val_share=val_share,
        check_images=check_images,
        split_column=split_column,
    )
    return (loaded.samples, loaded.split) if return_split else loaded.samples


def load_manifest_split(
    manifest_path: str | Path,
    split_path_or_seed: str | Path | int | Split | None = 0,
    *,
    mapping: GraspMapping | str | Path | None = None,
    vocabulary: Vocabulary | str | None = None,
    unseen_share: float | None = None,
    val_share: float = 0.1,
    check_images: bool = True,
    split_column: str | None = None,
) -> LoadedSplit:
    """Samples of a real dataset (a manifest, see docs/real-data.md) joined with a split,
    with the split and its provenance.

    ``split_path_or_seed`` is a frozen split file (verified against its
    manifest) or an integer seed: then the split is made in memory from the
    manifest itself (freeze it with ``spbench splits make`` to share it).
    With ``split_column`` the manifest's own column (train/val/test per
    sample) is the split, checked like a frozen one (:func:`spbench.splits.split_from_column`);
    its hash is the hash ``spbench splits make --split-column`` would freeze.
    ``vocabulary`` must agree with the mapping file's (None: the mapping's, else v1).
    """
    vocab, mapping = manifest_vocabulary(mapping, vocabulary)
    samples = load_manifest(manifest_path, mapping=mapping, vocabulary=vocab, check_images=check_images)
    stem = Path(manifest_path).stem
    if split_column is not None:
        split = split_from_column(
            samples,
            split_column,
            vocabulary=vocab,
            dataset=stem,
            dataset_version="manifest",
            name=f"{stem}/user",
            source=str(manifest_path),
        )
    elif isinstance(split_path_or_seed, Split):
        split = split_path_or_seed
    elif isinstance(split_path_or_seed, int) or (isinstance(split_path_or_seed, str) and split_path_or_seed.isdigit()):
        split = make_split(
            samples,
            seed=int(split_path_or_seed),
            unseen_share=PAPER_UNSEEN_SHARE if unseen_share is None else unseen_share,
            val_share=val_share,
            vocabulary=vocab,
            dataset=stem,
            dataset_version="manifest",
            name=f"{stem}/seed{int(split_path_or_seed)}",
            source=str(manifest_path),
        )
    elif split_path_or_seed is None:
        raise InvalidInputError(
            f"{manifest_path}: no split given; pass a frozen split file, an integer seed or split_column"
        )
    else:
        split = load_split(split_path_or_seed)
    if split.vocabulary != vocab.name:
        raise SplitMismatchError(
            f"split {split.name or split_path_or_seed!s} is for vocabulary "
            f"{split.vocabulary!r}; this run uses {vocab.name!r}"
        )
    return _loaded(_join(samples, split, source=str(manifest_path)), split)
