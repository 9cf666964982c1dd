"""``spbench data``: generate, inspect and export the embedded GraspSynth dataset."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click

from spbench.cli.options import from_config
from spbench.data.attributes import generate_attribute_corpus
from spbench.data.catalogue import load_catalogue
from spbench.data.examples import example_grid, write_example_grid
from spbench.data.graspsynth import APPEARANCES, SIZES, GenerationConfig, load_metadata
from spbench.jobs.data import EXPORT_FORMATS, ExportConfig, export_dataset, generate_dataset, generated_dir


@click.group("data")
def data() -> None:
    """The embedded GraspSynth dataset: generate, show, export."""


@data.command("generate")
@from_config(
    GenerationConfig,
    "size",
    "--size",
    type=click.Choice(list(SIZES)),
    help="tiny: 3 images per object type at 64 px (tests); small: 40 at 128 px; full: 323 at 224 px.",
)
@from_config(GenerationConfig, "seed", "--seed", type=int, help="Generation seed.")
@from_config(
    GenerationConfig,
    "appearance",
    "--appearance",
    type=click.Choice(APPEARANCES),
    help="fixed: colours fixed per object type (the benchmark); random: the control variant.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Output directory (default: the user cache that --dataset graspsynth-v1 reads).",
)
@click.option("--workers", type=int, default=None, help="Worker processes (default: all cores).")
@from_config(
    GenerationConfig,
    "off_target_share",
    "--off-target-share",
    type=float,
    help="Share of samples whose gaze falls off the target.",
)
@click.option("--force", is_flag=True, help="Regenerate a directory made with other settings.")
@click.option("--no-progress", is_flag=True, help="Hide the progress bar.")
@from_config(
    generate_dataset,
    "executor",
    "--executor",
    help="local (a process pool of --workers), or ray[:ADDRESS]: every chunk a Ray task writing into "
    "--out, which all workers must see (docs/scaling.md). Same files either way.",
)
def generate_cmd(
    size: str,
    seed: int,
    appearance: str,
    out: Path | None,
    workers: int | None,
    off_target_share: float,
    force: bool,
    no_progress: bool,
    executor: str,
) -> None:
    """Render GraspSynth images and write DIR/metadata.parquet (resumable)."""
    config = GenerationConfig(size=size, seed=seed, appearance=appearance, off_target_share=off_target_share)
    made = generate_dataset(config, out, workers=workers, progress=not no_progress, force=force, executor=executor)
    frame = made.metadata
    click.echo(
        f"{len(frame)} samples, {frame['object_type'].nunique()} object types, "
        f"{frame['grasp_type'].nunique()} grasp types in {made.folder} ({made.seconds:.1f} s)"
    )


_dir_options = [
    click.option(
        "--dir",
        "directory",
        type=click.Path(file_okay=False),
        default=None,
        help="A generated directory (default: the cache entry of --size/--seed/--appearance).",
    ),
    from_config(GenerationConfig, "size", "--size", type=click.Choice(list(SIZES))),
    from_config(GenerationConfig, "seed", "--seed", type=int),
    from_config(GenerationConfig, "appearance", "--appearance", type=click.Choice(APPEARANCES)),
]


def _with_dir_options(fn: Callable[..., None]) -> Callable[..., None]:
    for opt in reversed(_dir_options):
        fn = opt(fn)
    return fn


@data.command("show")
@_with_dir_options
def show_cmd(directory: str | None, size: str, seed: int, appearance: str) -> None:
    """Summarise a generated directory: samples per grasp type and object type."""
    path = generated_dir(directory, size, seed, appearance)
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
def catalogue_cmd() -> None:
    """List the object catalogue: grasp type, object types and the geometric rule."""
    cat = load_catalogue()
    for grasp, names in cat.by_grasp().items():
        click.echo(f"{grasp} ({len(names)}): {', '.join(names)}")
        click.echo(f"    rule: {cat.rules.get(grasp, '')}")


@data.command("export")
@click.argument("format", type=click.Choice(EXPORT_FORMATS))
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
@from_config(
    ExportConfig,
    "classes",
    "--classes",
    type=click.Choice(["grasp_type", "object_type"]),
    help="YOLO class names.",
)
@click.option("--force", is_flag=True, help="Write into a non-empty --out.")
def export_cmd(
    format: str,
    directory: str | None,
    size: str,
    seed: int,
    appearance: str,
    out: str,
    split_name: str | None,
    sides: str | None,
    focus: bool,
    classes: str,
    force: bool,
) -> None:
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
    explicit = click.get_current_context().get_parameter_source("size") not in (
        click.core.ParameterSource.DEFAULT,
        None,
    )
    result = export_dataset(
        ExportConfig(
            format=format,
            out=Path(out),
            directory=Path(directory) if directory else None,  # "" is no directory, as in generated_dir
            size=size,
            seed=seed,
            appearance=appearance,
            check_size=explicit,
            split=split_name,
            sides=sides,
            focus=focus,
            classes=classes,
            force=force,
        )
    )
    click.echo(result.summary)
    if result.warning:
        click.echo(f"warning: {result.warning}", err=True)


@data.command("examples")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="PNG file to write.")
@from_config(example_grid, "appearance", "--appearance", type=click.Choice(APPEARANCES))
@from_config(example_grid, "resolution", "--resolution", type=int)
@from_config(example_grid, "focus", "--focus/--no-focus", show_default=True, help="Draw the focus star.")
def examples_cmd(out: str, appearance: str, resolution: int, focus: bool) -> None:
    """Render one example per grasp type (two rows) into a grid PNG (for the dataset card)."""
    write_example_grid(out, appearance=appearance, resolution=resolution, focus=focus)
    click.echo(f"wrote {out}")


@data.command("attributes")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="Output directory.")
@from_config(generate_attribute_corpus, "n_types", "--types", "n_types", type=int, help="Procedural object types.")
@from_config(generate_attribute_corpus, "per_type", "--per-type", type=int, help="Images per object type.")
@from_config(generate_attribute_corpus, "resolution", "--resolution", type=int)
@from_config(generate_attribute_corpus, "seed", "--seed", type=int)
@click.option("--no-benchmark-types", is_flag=True, help="Leave the benchmark's own types out.")
@click.option("--workers", type=int, default=None)
@click.option("--force", is_flag=True)
def attributes_cmd(
    out: str,
    n_types: int,
    per_type: int,
    resolution: int,
    seed: int,
    no_benchmark_types: bool,
    workers: int | None,
    force: bool,
) -> None:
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
