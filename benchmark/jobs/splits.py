"""``spbench splits make``: frozen object-aware split files from a samples table, a manifest or a dataset.

:func:`make_split_files` reads the table (a samples CSV/Parquet, a real-data manifest through its
grasp-name mapping, as ``evaluate --manifest`` reads it, or a built-in dataset), makes one split
per seed (:func:`spbench.splits.make_split`) or freezes the user's own (a split column, or a
group → side table), validates all of them, and only then writes the canonical files and their
SHA-256 in the manifest.  Moved here from the command line (``spbench.cli.splits``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from spbench import splits as core
from spbench.config import DEFAULT_SIZE
from spbench.data import datasets
from spbench.data.adapters.manifest import load_manifest, manifest_vocabulary
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.tables.predictions import read_table
from spbench.vocabulary import Vocabulary

__all__ = ["MadeSplit", "SplitFilesConfig", "make_split_files", "read_sides"]


@dataclass(frozen=True)
class SplitFilesConfig:
    """What ``spbench splits make`` splits and where the files go.

    The table: ``samples`` (CSV/Parquet with sample_id, object_type, grasp_type; a manifest when
    ``mapping`` is given or it has no sample_id but image paths), or a built-in ``dataset`` of
    ``size``.  One split per seed of ``seeds`` (``unseen_share``: None for the paper's 28/62;
    ``val_share`` of each seen type's samples for validation), or the user's own: ``split_column``
    of the table, or ``split_table`` (group,split per group; validation taken by the seed).
    ``out``: a .json file (one seed) or a folder (seed{N}.json each); ``manifest``: where the hashes
    go (None: the nearest MANIFEST.json above ``out``, else a new one beside it).
    """

    out: Path
    samples: Path | None = None
    dataset: str | None = None
    size: str = DEFAULT_SIZE
    seeds: tuple[int, ...] = ()
    split_column: str | None = None
    split_table: Path | None = None
    unseen_share: float | None = None
    val_share: float = core.PAPER_VAL_SHARE
    mapping: Path | None = None
    vocabulary: str | None = None
    dataset_name: str | None = None
    dataset_version: str | None = None
    manifest: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class MadeSplit:
    """One split file written: its path, SHA-256 and the split."""

    path: Path
    sha256: str
    split: core.Split


def make_split_files(config: SplitFilesConfig) -> list[MadeSplit]:
    """Make (or freeze) the splits ``config`` asks for; every one is made and validated before any is written."""
    samples, dataset, seeds = config.samples, config.dataset, config.seeds
    if (samples is None) == (dataset is None):
        raise InvalidInputError("give either a SAMPLES table or --dataset, not both and not neither")
    if config.split_column and config.split_table:
        raise InvalidInputError("give --split-column or --split-table, not both")
    if (config.split_column or config.split_table) and samples is None:
        raise InvalidInputError("--split-column and --split-table freeze a split of a SAMPLES table")
    if config.split_column:
        seeds = seeds or (0,)
        if len(seeds) != 1:
            raise InvalidInputError("--split-column freezes one split; pass no --seed (or one)")
    if not seeds:
        raise InvalidInputError("pass --seed N (repeatable), or --split-column to freeze your own split")
    share = core.PAPER_UNSEEN_SHARE if config.unseen_share is None else config.unseen_share
    vocabulary: str | Vocabulary | None = config.vocabulary
    if dataset is not None:
        table = datasets.dataset_sample_table(dataset, size=config.size)
        info = datasets.dataset_info(dataset, size=config.size)
        name_stem = f"{dataset}/{config.size}"
        ds_name, ds_version, extra = info["dataset"], info["dataset_version"], {"size": config.size}
    else:
        assert samples is not None
        table = read_table(samples, kind="samples", error=InvalidInputError)
        is_manifest = config.mapping is not None or (
            "sample_id" not in table.columns and bool({"image_path", "file_name"} & set(table.columns))
        )
        if is_manifest:  # the same table, split and names as `evaluate --manifest` makes
            vocab, grasp_mapping = manifest_vocabulary(config.mapping, config.vocabulary)
            table = load_manifest(samples, mapping=grasp_mapping, vocabulary=vocab)
            vocabulary = vocab
        name_stem = config.dataset_name or samples.stem
        ds_name, extra = config.dataset_name or samples.stem, {}
        ds_version = config.dataset_version or ("manifest" if is_manifest else "unversioned")
    vocabulary = vocabulary or "v1"

    out = Path(config.out)
    single_file = len(seeds) == 1 and out.suffix.lower() == ".json"
    targets = [out] if single_file else [out / f"seed{s}.json" for s in seeds]
    existing = [t for t in targets if t.exists()]
    if existing and not config.force:
        raise OutputExistsError(f"{existing[0]}: exists; pass --force to overwrite, or choose another --out")
    if config.split_column:
        made = [
            core.split_from_column(
                table,
                config.split_column,
                vocabulary=vocabulary,
                dataset=ds_name,
                dataset_version=ds_version,
                name=f"{name_stem}/user",
                extra_params=extra,
                source=str(samples),
            )
        ]
    else:
        sides = read_sides(config.split_table) if config.split_table else None
        made = [
            core.make_split(
                table,
                seed=s,
                unseen_share=share,
                val_share=config.val_share,
                vocabulary=vocabulary,
                dataset=ds_name,
                dataset_version=ds_version,
                name=f"{name_stem}/{'user-' if sides else ''}seed{s}",
                extra_params=extra,
                source=str(config.split_table or samples or dataset),
                unit_sides=sides,
            )
            for s in seeds
        ]  # all splits are made (and validated) before anything is written
    written = []
    for split, target in zip(made, targets, strict=True):
        path, digest = core.save_split(split, target, manifest=config.manifest)
        written.append(MadeSplit(path, digest, split))
    return written


def read_sides(path: Path) -> dict[str, str]:
    """A ``group,split`` table (CSV/Parquet; the first column may also be ``object_type``) as a dict."""
    frame = read_table(path, kind="split table", error=InvalidInputError)
    key = next((c for c in ("group", "object_type") if c in frame.columns), None)
    if key is None or "split" not in frame.columns:
        raise InvalidInputError(f"{path}: expected columns group,split (or object_type,split)")
    dup = frame[key][frame[key].duplicated()].astype(str).tolist()
    if dup:
        raise InvalidInputError(f"{path}: {key}s listed twice: {', '.join(sorted(set(dup))[:5])}")
    return dict(zip(frame[key].astype(str), frame["split"].astype(str), strict=True))
