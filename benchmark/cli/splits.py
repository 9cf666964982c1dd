"""``spbench splits make | verify | show``: object-aware splits (docs/protocol.md §2)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from spbench import splits as core
from spbench.cli.options import from_config
from spbench.errors import SplitMismatchError
from spbench.jobs.splits import SplitFilesConfig, make_split_files

if TYPE_CHECKING:
    import pandas as pd


@click.group()
def splits() -> None:
    """Make, verify and inspect frozen object-aware splits (docs/protocol.md §2)."""


@splits.command()
@click.argument("samples", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--dataset", "dataset", default=None, help="Built-in dataset to split instead of a SAMPLES table (graspsynth-v1)."
)
@from_config(
    SplitFilesConfig,
    "size",
    "--size",
    help="GraspSynth size (tiny, small, full) when --dataset graspsynth-v1.",
)
@click.option(
    "--seed",
    "seeds",
    type=int,
    multiple=True,
    help="Split seed; repeat for several splits (written as OUT/seed{N}.json).",
)
@click.option(
    "--split-column",
    default=None,
    help="Freeze the user's split in this column of SAMPLES (train/val/test per sample), "
    "checked against docs/protocol.md §2.4, instead of making one.",
)
@click.option(
    "--split-table",
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    default=None,
    help="Freeze a user's split given as a CSV of group,split (seen/unseen; train/test accepted) "
    "per group (per object type without a group column); validation is taken by --seed.",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(path_type=Path),
    help="Output .json file (one seed) or folder (seed{N}.json per seed).",
)
@click.option(
    "--unseen-share",
    type=float,
    default=None,
    help="Share of object types made unseen [default: 28/62, as in the paper].",
)
@from_config(
    SplitFilesConfig,
    "val_share",
    "--val-share",
    type=float,
    help="Share of each seen object type's samples used for validation.",
)
@click.option(
    "--mapping",
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    default=None,
    help="SAMPLES is a dataset manifest (docs/real-data.md): read it through this grasp-name mapping "
    "(a manifest without sample_id is read as one even without --mapping).",
)
@click.option("--vocabulary", default=None, help="Vocabulary name or file [default: the mapping file's, else v1].")
@click.option("--dataset-name", default=None, help="Dataset name recorded in the split (tables only).")
@click.option(
    "--dataset-version",
    default=None,
    help="Dataset or generator version recorded in the split (tables only) [default: 'manifest' for "
    "a manifest, as `evaluate --manifest` records it, else 'unversioned'].",
)
@click.option(
    "--manifest",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Manifest to record hashes in [default: nearest MANIFEST.json above OUT, else a new one beside it].",
)
@click.option("--force", is_flag=True, help="Overwrite existing split files.")
def make(
    samples: Path | None,
    dataset: str | None,
    size: str,
    seeds: tuple[int, ...],
    split_column: str | None,
    split_table: Path | None,
    out: Path,
    unseen_share: float | None,
    val_share: float,
    mapping: Path | None,
    vocabulary: str | None,
    dataset_name: str | None,
    dataset_version: str | None,
    manifest: Path | None,
    force: bool,
) -> None:
    """Split SAMPLES (CSV/Parquet with sample_id, object_type, grasp_type; optional object_id,
    group) by object type, or by group where a group column exists.

    Writes canonical split files and records their SHA-256 in the manifest.
    Example: `spbench splits make samples.csv --seed 0 --seed 1 --out mysplits/`;
    a split of your own: `spbench splits make samples.csv --split-column split --out mine.json`.
    """
    config = SplitFilesConfig(
        out=out,
        samples=samples,
        dataset=dataset,
        size=size,
        seeds=tuple(seeds),
        split_column=split_column,
        split_table=split_table,
        unseen_share=unseen_share,
        val_share=val_share,
        mapping=mapping,
        vocabulary=vocabulary,
        dataset_name=dataset_name,
        dataset_version=dataset_version,
        manifest=manifest,
        force=force,
    )
    for made in make_split_files(config):
        split = made.split
        click.echo(
            f"{made.path}  sha256 {made.sha256}  seen {len(split.seen_object_types)} / unseen "
            f"{len(split.unseen_object_types)} object types; train {len(split.train_ids)}, "
            f"val {len(split.val_ids)}, test {len(split.test_ids)}"
        )


@splits.command()
@click.argument("folder", required=False, type=click.Path(file_okay=False, path_type=Path))
def verify(folder: Path | None) -> None:
    """Check every split file in FOLDER (default: the repository's splits/) against its MANIFEST.json."""
    root = folder or core.default_splits_dir()
    ok, problems = core.verify_manifest(root)
    for key, digest in ok.items():
        click.echo(f"ok  {key}  {digest}")
    if problems:
        raise SplitMismatchError(problems)
    click.echo(f"{len(ok)} split file(s) in {root} match {core.MANIFEST_NAME}")


@splits.command()
@click.argument("split")
@click.option("--objects", is_flag=True, help="Also list the seen and unseen object types.")
def show(split: str, objects: bool) -> None:
    """Summarise SPLIT (a file, or a name like graspsynth-v1/small/seed0) after verifying its hash."""
    loaded = core.load_split(split)
    click.echo(f"split      {loaded.name or split}")
    click.echo(f"dataset    {loaded.dataset} ({loaded.dataset_version})")
    click.echo(f"vocabulary {loaded.vocabulary}    seed {loaded.seed}")
    click.echo("params     " + ", ".join(f"{k}={v}" for k, v in sorted(loaded.params.items())))
    click.echo(f"sha256     {core.split_hash(loaded)}")
    click.echo("")
    click.echo(_format_table(core.split_summary(loaded)))
    if objects:
        for side, names in (("seen", loaded.seen_object_types), ("unseen", loaded.unseen_object_types)):
            click.echo("")
            click.echo(f"{side} object types ({len(names)}):")
            for name in names:
                click.echo(f"  {name:<28} {loaded.object_grasp[name]}")


def _format_table(frame: pd.DataFrame) -> str:
    """Plain fixed-width table; the last row (total) is set off by a rule."""
    headers = ["grasp type", "seen types", "unseen types", "train", "val", "test"]
    rows = [[str(v) for v in row] for row in frame.itertuples(index=False)]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), rule, *(line(r) for r in rows[:-1]), rule, line(rows[-1])])
