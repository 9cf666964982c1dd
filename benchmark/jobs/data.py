"""The data jobs: render GraspSynth, export it cut by a frozen split, check a real dataset's manifest.

What ``spbench data generate``, ``spbench data export`` and ``spbench adapt manifest-check`` do.

:func:`generate_dataset` renders (or resumes) a GraspSynth folder here or on Ray;
:func:`check_manifest` validates a manifest and measures its label noise.
:func:`export_dataset` takes an :class:`ExportConfig` and writes an image folder, a YOLO layout,
LLaVA conversations or a Hugging Face dataset (:mod:`spbench.data.export`).  YOLO and LLaVA
exports are training data: by default they hold only the train side of a frozen split (seed0),
and YOLO keeps only boxes of seen object types, so no grasp label of an unseen type leaks into
training.  The result says what was written (:attr:`ExportResult.summary`) and warns when the
export holds the unseen test types with their labels (:attr:`ExportResult.warning`).
Moved here from the command line (``spbench.cli.data``).
"""

from __future__ import annotations

import csv
import inspect
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from spbench.data import datasets, hf_dataset
from spbench.data import export as ex
from spbench.data.adapters.manifest import load_manifest_table, manifest_vocabulary
from spbench.data.graspsynth import GenerationConfig, cache_dir, generate, load_metadata
from spbench.errors import InvalidInputError, OutputExistsError, require_modules
from spbench.io import check_writable_dir, prepare_output_dir, write_table_atomic, write_text_atomic
from spbench.jobs.executors import generate_on_ray, parse_executor
from spbench.splits import majority_grasps, split_hash

__all__ = [
    "EXPORT_FORMATS",
    "ExportConfig",
    "ExportResult",
    "Generated",
    "ManifestCheck",
    "check_manifest",
    "export_dataset",
    "generate_dataset",
    "generated_dir",
]

#: What ``spbench data export FORMAT`` writes.
EXPORT_FORMATS = ("imagefolder", "yolo", "llava", "hf")
_SIDE_ORDER = ("train", "val", "test")
_TRAINING_FORMATS = ("yolo", "llava")
_DEFAULTS = GenerationConfig()
#: YOLO's class names unless asked otherwise (:func:`spbench.data.export.export_yolo`'s default).
_YOLO_CLASSES: str = inspect.signature(ex.export_yolo).parameters["classes"].default


@dataclass(frozen=True)
class Generated:
    """A GraspSynth folder :func:`generate_dataset` rendered (or found finished)."""

    folder: Path
    metadata: pd.DataFrame
    seconds: float


def generate_dataset(
    config: GenerationConfig | None = None,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    executor: str = "local",
) -> Generated:
    """Render GraspSynth ``config`` into ``out`` (None: the user cache that ``dataset="graspsynth-v1"``
    reads), resuming a partial folder; ``force`` regenerates a folder made with other settings.
    ``executor``: ``local`` (a pool of ``workers`` processes) or ``ray[:ADDRESS]`` (every chunk a
    Ray task writing into ``out``, which all workers must see; the same files either way).
    ``config`` None: :class:`GenerationConfig`'s defaults."""
    config = config or GenerationConfig()
    target = Path(out) if out is not None else cache_dir(config.size, config.seed, config.appearance)
    start = time.perf_counter()
    require_modules(("pybullet", "PIL"), "rendering GraspSynth")
    check_writable_dir(target)
    spec = parse_executor(executor)
    if spec.is_local:
        generate(target, config, workers=workers, progress=progress, force=force)
    else:
        generate_on_ray(spec, target, config, progress=progress, force=force)
    return Generated(target, load_metadata(target), time.perf_counter() - start)


@dataclass(frozen=True)
class ExportConfig:
    """What ``spbench data export`` exports, and where to.

    The source: ``directory``, else the cache entry of ``size`` / ``seed`` / ``appearance``;
    ``check_size``: ``size`` was asked for, so the directory's dataset.json must agree (else its
    own size picks the frozen splits).  ``split``: a frozen split name or file (None: seed0 for
    yolo/llava, every frozen split of the size for hf, none for imagefolder); ``sides``:
    comma-separated train, val, test; ``focus``: draw the focus star (None: on for llava only);
    ``classes``: YOLO's class names (``grasp_type`` or ``object_type``); ``force``: write into a
    non-empty ``out``.
    """

    format: str
    out: Path
    directory: Path | None = None
    size: str = _DEFAULTS.size
    seed: int = _DEFAULTS.seed
    appearance: str = _DEFAULTS.appearance
    check_size: bool = False
    split: str | None = None
    sides: str | None = None
    focus: bool | None = None
    classes: str = _YOLO_CLASSES
    force: bool = False

    def __post_init__(self) -> None:
        if self.format not in EXPORT_FORMATS:
            raise InvalidInputError(f"export format {self.format!r}: expected one of {', '.join(EXPORT_FORMATS)}")


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_dataset` wrote: one line saying so, and a warning when it holds test labels."""

    out: Path
    summary: str
    warning: str | None = None


def generated_dir(directory: str | Path | None, size: str, seed: int, appearance: str) -> Path:
    """A generated GraspSynth folder: ``directory``, else the cache entry of size/seed/appearance;
    a one-line error when it holds no GraspSynth data."""
    path = Path(directory) if directory else cache_dir(size, seed, appearance)
    if not (path / "metadata.parquet").is_file():
        raise InvalidInputError(
            f"{path}: no GraspSynth data there; run `spbench data generate --size {size} "
            f"--seed {seed}` first, or pass --dir"
        )
    return path


def _parse_sides(text: str | None) -> list[str] | None:
    """``"train,val"`` → ``["train", "val"]`` (canonical order, no repeats)."""
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    names = [{"validation": "val"}.get(n, n) for n in names]
    bad = sorted(set(names) - set(_SIDE_ORDER))
    if bad or not names:
        raise InvalidInputError(
            f"--splits {text!r}: expected a comma-separated list of {', '.join(_SIDE_ORDER)} (e.g. --splits train,val)"
        )
    return [s for s in _SIDE_ORDER if s in names]


def _split_size(path: Path, size: str, check: bool) -> str:
    """The GraspSynth size whose frozen splits fit the directory: its dataset.json's size,
    unless the size was asked for (``check``; then both must agree)."""
    stamp = path / "dataset.json"
    recorded = None
    if stamp.is_file():
        try:
            recorded = json.loads(stamp.read_text(encoding="utf-8")).get("size")
        except (OSError, ValueError):
            recorded = None
    if recorded is None:
        return size
    if check and recorded != size:
        raise InvalidInputError(
            f"{path}: holds GraspSynth size {recorded!r} (dataset.json), but --size is "
            f"{size!r}; drop --size or pass --size {recorded}"
        )
    return str(recorded)


def _add_split_column_csv(table: Path, side_of: dict[str, str]) -> None:
    """Append a ``split`` column to an exported CSV without re-parsing its other cells."""
    with open(table, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    key = head.index("sample_id")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*head, "split"])
    for row in rows[1:]:
        writer.writerow([*row, side_of[row[key]]])
    write_text_atomic(table, buf.getvalue())


_TEST_WARNING = "they are for evaluation only and must never be used for training, tuning or model selection"


def _export_hf(path: Path, config: ExportConfig, wanted: list[str] | None) -> ExportResult:
    """``export hf``: one DatasetDict per frozen split (all seeds of the size, or ``split``) and the card."""
    out = Path(config.out)
    if config.focus is not None:
        raise InvalidInputError(
            "--focus/--no-focus: the hf export holds the images as rendered (a model that wants the "
            "focus star draws it; e.g. the -plus models)"
        )
    size = _split_size(path, config.size, config.check_size)
    names = [config.split] if config.split is not None else datasets.frozen_split_names(datasets.GRASPSYNTH, size=size)
    if not names:
        raise InvalidInputError(f"no frozen splits of GraspSynth size {size!r}; pass --split FILE")
    loaded = [datasets.resolve_split(datasets.GRASPSYNTH, n, size=size) for n in names]
    sides = wanted or list(_SIDE_ORDER)
    ex.export_hf_dataset(path, out, loaded, sides=sides, force=config.force)
    record = hf_dataset.read_export_record(out)
    parts = []
    for name, split_config in record["configs"].items():
        counts = ", ".join(f"{side} {n}" for side, n in split_config["num_examples"].items())
        parts.append(f"{name} (sha256 {split_config['split_sha256'][:12]}; {counts})")
    summary = (
        f"exported hf: a DatasetDict per frozen split, {'; '.join(parts)}, to {out} "
        f"(dataset card {out / hf_dataset.CARD_NAME}; load with datasets.load_from_disk('{out / names[0]}'))"
    )
    warning = None
    if "test" in sides:
        warning = "the export's test splits hold the unseen object types with their grasp labels; " + _TEST_WARNING
    return ExportResult(out, summary, warning)


def export_dataset(config: ExportConfig) -> ExportResult:
    """Export a generated directory as an image folder, YOLO layout, LLaVA conversations or HF dataset.

    Image-folder exports hold every sample (a ``split`` adds a split column); yolo and llava
    hold the train side of seed0 unless ``sides`` says otherwise (``test`` only with a warning,
    and for yolo to its own folder); hf holds one DatasetDict (train, val, test) per frozen
    split seed under ``out/seedN`` and a dataset card ``out/README.md`` (docs/dataset.md).
    """
    path = generated_dir(config.directory, config.size, config.seed, config.appearance)
    out, fmt, split_name, force, focus = Path(config.out), config.format, config.split, config.force, config.focus
    wanted = _parse_sides(config.sides)
    if fmt == "hf":
        if wanted is not None and split_name is None:
            raise InvalidInputError("--splits needs --split (a frozen split such as seed0) for hf exports")
        return _export_hf(path, config, wanted)
    training = fmt in _TRAINING_FORMATS
    if split_name is None and (training or wanted is not None):
        if not training:
            raise InvalidInputError(f"--splits needs --split (a frozen split such as seed0) for {fmt} exports")
        split_name = "seed0"
    if split_name is None:  # whole image-folder export, as it always was
        frame = load_metadata(path)
        ex.export_imagefolder(path, out, focus=bool(focus), force=force)
        return ExportResult(
            out,
            f"exported {fmt}: all {len(frame)} samples of {path} (no split: seen and unseen "
            f"object types together; --split seed0 adds a split column) to {out}",
        )

    loaded = datasets.resolve_split(
        datasets.GRASPSYNTH, split_name, size=_split_size(path, config.size, config.check_size)
    )
    frame = load_metadata(path)
    assigned = datasets.assign_split(
        frame, loaded, source=str(path / "metadata.parquet"), complete=False, check_version=True
    )
    side_of = dict(zip(assigned["sample_id"], assigned["split"], strict=True))
    if wanted is None:
        wanted = ["train"] if training else list(_SIDE_ORDER)
    ids = {s: [i for i in assigned["sample_id"] if side_of[i] == s] for s in wanted}
    n_total = sum(len(v) for v in ids.values())
    if n_total == 0:
        raise InvalidInputError(
            f"{path}: no samples of split side(s) {', '.join(wanted)} of {loaded.name or split_name}"
        )
    if fmt == "yolo" and "test" in wanted and len(wanted) > 1:
        raise InvalidInputError(
            "yolo: export test (unseen object types) to its own --out: train/val labels keep only boxes of "
            "seen types, test labels keep every box (e.g. --splits train,val --out A, then --splits test "
            "--out B)"
        )
    chosen = [i for s in wanted for i in ids[s]]
    seen = set(loaded.seen_object_types)
    digest = split_hash(loaded)
    extra = ""
    if fmt == "yolo":
        allowed = None if wanted == ["test"] else seen
        ex.export_yolo(
            path,
            out,
            splits={i: side_of[i] for i in chosen},
            classes=config.classes,
            allowed_types=allowed,
            force=force,
        )
        if allowed is not None:
            extra = f"; boxes restricted to the {len(seen)} seen object types"
    elif fmt == "llava":
        use_focus = True if focus is None else focus
        if len(wanted) == 1:
            ex.export_llava(path, out, sample_ids=chosen, focus=use_focus, force=force)
        else:
            prepare_output_dir(out, force=force)
            for s in wanted:
                ex.export_llava(path, out / s, sample_ids=ids[s], focus=use_focus, force=force)
            extra = f"; one folder per side ({', '.join(f'{out / s}' for s in wanted)})"
    else:
        ex.export_imagefolder(path, out, sample_ids=chosen, focus=bool(focus), force=force)
        _add_split_column_csv(out / "metadata.csv", side_of)
        extra = "; split column in metadata.csv"
    counts = ", ".join(f"{s} {len(ids[s])}" for s in wanted)
    missing = len(loaded.train_ids) + len(loaded.val_ids) + len(loaded.test_ids) - len(assigned)
    note = f" ({missing} samples of the split are not in {path})" if missing else ""
    summary = (
        f"exported {fmt}: split {loaded.name or split_name} (sha256 {digest[:12]}), sides {counts} "
        f"= {n_total} samples{extra}{note} to {out}"
    )
    warning = None
    if "test" in wanted and ids["test"]:
        n_unseen = len({loaded.sample_object[i] for i in ids["test"]})
        warning = (
            f"the export holds {len(ids['test'])} test samples of {n_unseen} unseen object "
            "types with their grasp labels; " + _TEST_WARNING
        )
    return ExportResult(out, summary, warning)


@dataclass(frozen=True)
class ManifestCheck:
    """A manifest :func:`check_manifest` validated: the normalised samples and what to say about them."""

    samples: pd.DataFrame
    #: rows the manifest dropped (unmapped grasps, missing files: see its loader)
    n_dropped: int
    #: "gaze", or "none" when the manifest has no gaze columns
    focus: str
    #: samples whose grasp type differs from their object type's majority grasp
    n_off_majority: int
    #: per grasp type: object types and samples
    per_grasp: pd.DataFrame
    #: "N groups", "N object_ids": the units the manifest names
    units: tuple[str, ...]


def check_manifest(
    manifest: str | Path,
    *,
    mapping: str | Path | None = None,
    vocabulary: str | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
) -> ManifestCheck:
    """Validate ``manifest`` (CSV/Parquet, or a folder with metadata.csv/parquet) through its grasp-name
    ``mapping`` and ``vocabulary`` (None: the mapping file's, else v1; both must agree), and summarise it:
    samples per grasp type, label noise, focus, units.  With ``out``, the normalised samples table is
    written there (``overwrite``: over an existing file)."""
    checked = load_manifest_table(manifest, mapping=mapping, vocabulary=vocabulary)
    table = checked.samples
    per_grasp = table.groupby("grasp_type").agg(object_types=("object_type", "nunique"), samples=("sample_id", "size"))
    vocab, _ = manifest_vocabulary(mapping, vocabulary)
    majority = majority_grasps(table["object_type"], table["grasp_type"], vocab.ids)
    off = int((table["object_type"].map(majority) != table["grasp_type"]).sum())
    units = tuple(f"{table[c].nunique()} {c}s" for c in ("group", "object_id") if c in table.columns)
    if out is not None:
        out = Path(out)
        if out.exists() and not overwrite:
            raise OutputExistsError(f"{out}: exists; pass --force to overwrite")
        write_table_atomic(out, table)
    return ManifestCheck(table, checked.n_dropped, checked.focus, off, per_grasp, units)
