"""``spbench data``: generate, inspect and export the embedded GraspSynth dataset."""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path

import click

from spbench.data import datasets, hf_dataset
from spbench.data import export as ex
from spbench.data.attributes import generate_attribute_corpus
from spbench.data.catalogue import load_catalogue
from spbench.data.examples import write_example_grid
from spbench.data.graspsynth import GenerationConfig, cache_dir, generate, load_metadata
from spbench.errors import InvalidInputError, require_modules
from spbench.io import check_writable_dir, prepare_output_dir, write_text_atomic
from spbench.jobs.executors import generate_on_ray, parse_executor
from spbench.splits import split_hash


@click.group("data")
def data():
    """The embedded GraspSynth dataset: generate, show, export."""


@data.command("generate")
@click.option(
    "--size",
    type=click.Choice(["tiny", "small", "full"]),
    default="small",
    show_default=True,
    help="tiny: 3 images per object type at 64 px (tests); small: 40 at 128 px; full: 323 at 224 px.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Generation seed.")
@click.option(
    "--appearance",
    type=click.Choice(["fixed", "random"]),
    default="fixed",
    show_default=True,
    help="fixed: colours fixed per object type (the benchmark); random: the control variant.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Output directory (default: the user cache that --dataset graspsynth-v1 reads).",
)
@click.option("--workers", type=int, default=None, help="Worker processes (default: all cores).")
@click.option(
    "--off-target-share",
    type=float,
    default=0.05,
    show_default=True,
    help="Share of samples whose gaze falls off the target.",
)
@click.option("--force", is_flag=True, help="Regenerate a directory made with other settings.")
@click.option("--no-progress", is_flag=True, help="Hide the progress bar.")
@click.option(
    "--executor",
    default="local",
    show_default=True,
    help="local (a process pool of --workers), or ray[:ADDRESS]: every chunk a Ray task writing into "
    "--out, which all workers must see (docs/scaling.md). Same files either way.",
)
def generate_cmd(size, seed, appearance, out, workers, off_target_share, force, no_progress, executor):
    """Render GraspSynth images and write DIR/metadata.parquet (resumable)."""
    config = GenerationConfig(size=size, seed=seed, appearance=appearance, off_target_share=off_target_share)
    target = out if out is not None else cache_dir(size, seed, appearance)
    start = time.perf_counter()
    require_modules(("pybullet", "PIL"), "rendering GraspSynth")
    check_writable_dir(Path(target))
    spec = parse_executor(executor)
    if spec.is_local:
        generate(target, config, workers=workers, progress=not no_progress, force=force)
    else:
        generate_on_ray(spec, target, config, progress=not no_progress, force=force)
    frame = load_metadata(target)
    click.echo(
        f"{len(frame)} samples, {frame['object_type'].nunique()} object types, "
        f"{frame['grasp_type'].nunique()} grasp types in {target} ({time.perf_counter() - start:.1f} s)"
    )


def _resolve_dir(directory, size, seed, appearance) -> Path:
    path = Path(directory) if directory else cache_dir(size, seed, appearance)
    if not (path / "metadata.parquet").is_file():
        raise InvalidInputError(
            f"{path}: no GraspSynth data there; run `spbench data generate --size {size} "
            f"--seed {seed}` first, or pass --dir"
        )
    return path


_dir_options = [
    click.option(
        "--dir",
        "directory",
        type=click.Path(file_okay=False),
        default=None,
        help="A generated directory (default: the cache entry of --size/--seed/--appearance).",
    ),
    click.option("--size", type=click.Choice(["tiny", "small", "full"]), default="small", show_default=True),
    click.option("--seed", type=int, default=0, show_default=True),
    click.option("--appearance", type=click.Choice(["fixed", "random"]), default="fixed", show_default=True),
]


def _with_dir_options(fn):
    for opt in reversed(_dir_options):
        fn = opt(fn)
    return fn


@data.command("show")
@_with_dir_options
def show_cmd(directory, size, seed, appearance):
    """Summarise a generated directory: samples per grasp type and object type."""
    path = _resolve_dir(directory, size, seed, appearance)
    frame = load_metadata(path)
    click.echo(
        f"{path}: {len(frame)} samples, generator {frame['generator_version'].iloc[0]}, "
        f"appearance {frame['appearance'].iloc[0]}, {int(frame['width'].iloc[0])} px, "
        f"{frame['off_target_gaze'].mean():.1%} off-target gazes"
    )
    for grasp, group in frame.groupby("grasp_type", sort=False):
        types = ", ".join(f"{t} ({n})" for t, n in group.groupby("object_type", sort=False).size().items())
        click.echo(f"  {grasp}: {types}")


@data.command("catalogue")
def catalogue_cmd():
    """List the object catalogue: grasp type, object types and the geometric rule."""
    cat = load_catalogue()
    for grasp, names in cat.by_grasp().items():
        click.echo(f"{grasp} ({len(names)}): {', '.join(names)}")
        click.echo(f"    rule: {cat.rules.get(grasp, '')}")


_SIDE_ORDER = ("train", "val", "test")
_TRAINING_FORMATS = ("yolo", "llava")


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


def _split_size(path: Path, size: str) -> str:
    """The GraspSynth size whose frozen splits fit the directory: its dataset.json's size,
    unless --size was given explicitly (then both must agree)."""
    stamp = path / "dataset.json"
    recorded = None
    if stamp.is_file():
        try:
            recorded = json.loads(stamp.read_text(encoding="utf-8")).get("size")
        except (OSError, ValueError):
            recorded = None
    ctx = click.get_current_context()
    explicit = ctx.get_parameter_source("size") not in (click.core.ParameterSource.DEFAULT, None)
    if recorded is None:
        return size
    if explicit and recorded != size:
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


def _export_hf(path: Path, out: Path, size: str, split_name: str | None, wanted, focus, force: bool) -> None:
    """``export hf``: one DatasetDict per frozen split (all seeds of the size, or --split) and the card."""
    if focus is not None:
        raise InvalidInputError(
            "--focus/--no-focus: the hf export holds the images as rendered (a model that wants the "
            "focus star draws it; e.g. the -plus models)"
        )
    size = _split_size(path, size)
    names = [split_name] if split_name is not None else datasets.frozen_split_names(datasets.GRASPSYNTH, size=size)
    if not names:
        raise InvalidInputError(f"no frozen splits of GraspSynth size {size!r}; pass --split FILE")
    loaded = [datasets.resolve_split(datasets.GRASPSYNTH, n, size=size) for n in names]
    sides = wanted or list(_SIDE_ORDER)
    ex.export_hf_dataset(path, out, loaded, sides=sides, force=force)
    record = hf_dataset.read_export_record(out)
    parts = []
    for name, config in record["configs"].items():
        counts = ", ".join(f"{side} {n}" for side, n in config["num_examples"].items())
        parts.append(f"{name} (sha256 {config['split_sha256'][:12]}; {counts})")
    click.echo(
        f"exported hf: a DatasetDict per frozen split, {'; '.join(parts)}, to {out} "
        f"(dataset card {out / hf_dataset.CARD_NAME}; load with datasets.load_from_disk('{out / names[0]}'))"
    )
    if "test" in sides:
        click.echo(
            "warning: the export's test splits hold the unseen object types with their grasp labels; they are "
            "for evaluation only and must never be used for training, tuning or model selection",
            err=True,
        )


@data.command("export")
@click.argument("format", type=click.Choice(["imagefolder", "yolo", "llava", "hf"]))
@_with_dir_options
@click.option("--out", type=click.Path(file_okay=False), required=True, help="Output directory.")
@click.option(
    "--split",
    "split_name",
    default=None,
    help="Frozen split: a name (seed0, seed1, ...; of the directory's --size) or a split file. "
    "Default for yolo/llava: seed0; hf: every frozen split of the size (one DatasetDict each); "
    "imagefolder: none (whole dataset, no split column).",
)
@click.option(
    "--splits",
    "sides",
    default=None,
    help="Comma-separated sides of the split to export: train, val, test. Default for yolo/llava: "
    "train (test holds the unseen object types: it is never exported unless named here); "
    "imagefolder: all, with a split column; hf (with --split): the DatasetDict's splits, default all.",
)
@click.option(
    "--focus/--no-focus",
    default=None,
    help="Draw the green focus star into the images (default: on for llava, off otherwise).",
)
@click.option(
    "--classes",
    type=click.Choice(["grasp_type", "object_type"]),
    default="grasp_type",
    show_default=True,
    help="YOLO class names.",
)
@click.option("--force", is_flag=True, help="Write into a non-empty --out.")
def export_cmd(format, directory, size, seed, appearance, out, split_name, sides, focus, classes, force):
    """Export a generated directory as an image folder, YOLO layout, LLaVA conversations or HF dataset.

    YOLO and LLaVA exports are training data: by default they hold only the
    train side of a frozen split (seed0), and YOLO keeps only boxes of seen
    object types, so no grasp label of an unseen type leaks into training.
    `--splits train,val` adds validation (YOLO's val folder; LLaVA writes one
    subfolder per side); `--splits test` exports the unseen types, for
    evaluation only, with a warning.  Image-folder exports hold every
    sample; `--split` adds a split column.  The HF export is a Hugging Face
    dataset: one DatasetDict (train, val, test) per frozen split seed under
    OUT/seedN, image, depth, mask and seg as Image features, grasp_type a
    ClassLabel, and a dataset card OUT/README.md (docs/dataset.md).
    """
    path = _resolve_dir(directory, size, seed, appearance)
    out = Path(out)
    wanted = _parse_sides(sides)
    if format == "hf":
        if wanted is not None and split_name is None:
            raise InvalidInputError("--splits needs --split (a frozen split such as seed0) for hf exports")
        _export_hf(path, out, size, split_name, wanted, focus, force)
        return
    training = format in _TRAINING_FORMATS
    if split_name is None and (training or wanted is not None):
        if not training:
            raise InvalidInputError(f"--splits needs --split (a frozen split such as seed0) for {format} exports")
        split_name = "seed0"
    if split_name is None:  # whole image-folder export, as it always was
        frame = load_metadata(path)
        ex.export_imagefolder(path, out, focus=bool(focus), force=force)
        click.echo(
            f"exported {format}: all {len(frame)} samples of {path} (no split: seen and unseen "
            f"object types together; --split seed0 adds a split column) to {out}"
        )
        return

    loaded = datasets.resolve_split(datasets.GRASPSYNTH, split_name, size=_split_size(path, size))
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
    if format == "yolo" and "test" in wanted and len(wanted) > 1:
        raise InvalidInputError(
            "yolo: export test (unseen object types) to its own --out: train/val labels keep only boxes of "
            "seen types, test labels keep every box (e.g. --splits train,val --out A, then --splits test "
            "--out B)"
        )
    chosen = [i for s in wanted for i in ids[s]]
    seen = set(loaded.seen_object_types)
    digest = split_hash(loaded)
    extra = ""
    if format == "yolo":
        allowed = None if wanted == ["test"] else seen
        ex.export_yolo(
            path, out, splits={i: side_of[i] for i in chosen}, classes=classes, allowed_types=allowed, force=force
        )
        if allowed is not None:
            extra = f"; boxes restricted to the {len(seen)} seen object types"
    elif format == "llava":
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
    click.echo(
        f"exported {format}: split {loaded.name or split_name} (sha256 {digest[:12]}), sides {counts} "
        f"= {n_total} samples{extra}{note} to {out}"
    )
    if "test" in wanted and ids["test"]:
        n_unseen = len({loaded.sample_object[i] for i in ids["test"]})
        click.echo(
            f"warning: the export holds {len(ids['test'])} test samples of {n_unseen} unseen object "
            "types with their grasp labels; they are for evaluation only and must never be used for "
            "training, tuning or model selection",
            err=True,
        )


@data.command("examples")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="PNG file to write.")
@click.option("--appearance", type=click.Choice(["fixed", "random"]), default="fixed", show_default=True)
@click.option("--resolution", type=int, default=160, show_default=True)
@click.option("--focus/--no-focus", default=True, show_default=True, help="Draw the focus star.")
def examples_cmd(out, appearance, resolution, focus):
    """Render one example per grasp type (two rows) into a grid PNG (for the dataset card)."""
    write_example_grid(out, appearance=appearance, resolution=resolution, focus=focus)
    click.echo(f"wrote {out}")


@data.command("attributes")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="Output directory.")
@click.option("--types", "n_types", type=int, default=150, show_default=True, help="Procedural object types.")
@click.option("--per-type", type=int, default=8, show_default=True, help="Images per object type.")
@click.option("--resolution", type=int, default=128, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--no-benchmark-types", is_flag=True, help="Leave the benchmark's own types out.")
@click.option("--workers", type=int, default=None)
@click.option("--force", is_flag=True)
def attributes_cmd(out, n_types, per_type, resolution, seed, no_benchmark_types, workers, force):
    """Render the auxiliary attribute corpus (shape/size labels, no grasp labels)."""
    generate_attribute_corpus(
        out,
        n_types=n_types,
        per_type=per_type,
        resolution=resolution,
        seed=seed,
        include_benchmark_types=not no_benchmark_types,
        workers=workers,
        force=force,
    )
    click.echo(f"wrote attribute corpus to {out}")
