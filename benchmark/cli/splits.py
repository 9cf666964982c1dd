"""``spbench splits make | verify | show``: object-aware splits (PROTOCOL §2)."""

from __future__ import annotations

from pathlib import Path

import click

from spbench import splits as core
from spbench.data import datasets
from spbench.data.adapters.manifest import load_manifest, manifest_vocabulary
from spbench.errors import InvalidInputError, OutputExistsError, SplitMismatchError
from spbench.tables.predictions import read_table


@click.group()
def splits():
    """Make, verify and inspect frozen object-aware splits (PROTOCOL §2)."""


@splits.command()
@click.argument("samples", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--dataset", "dataset", default=None, help="Built-in dataset to split instead of a SAMPLES table (graspsynth-v1)."
)
@click.option(
    "--size",
    default="small",
    show_default=True,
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
    "checked against PROTOCOL §2.4, instead of making one.",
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
@click.option(
    "--val-share",
    type=float,
    default=0.1,
    show_default=True,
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
    samples,
    dataset,
    size,
    seeds,
    split_column,
    split_table,
    out,
    unseen_share,
    val_share,
    mapping,
    vocabulary,
    dataset_name,
    dataset_version,
    manifest,
    force,
):
    """Split SAMPLES (CSV/Parquet with sample_id, object_type, grasp_type; optional object_id,
    group) by object type, or by group where a group column exists.

    Writes canonical split files and records their SHA-256 in the manifest.
    Example: `spbench splits make samples.csv --seed 0 --seed 1 --out mysplits/`;
    a split of your own: `spbench splits make samples.csv --split-column split --out mine.json`.
    """
    if (samples is None) == (dataset is None):
        raise InvalidInputError("give either a SAMPLES table or --dataset, not both and not neither")
    if split_column and split_table:
        raise InvalidInputError("give --split-column or --split-table, not both")
    if (split_column or split_table) and samples is None:
        raise InvalidInputError("--split-column and --split-table freeze a split of a SAMPLES table")
    if split_column:
        seeds = seeds or (0,)
        if len(seeds) != 1:
            raise InvalidInputError("--split-column freezes one split; pass no --seed (or one)")
    if not seeds:
        raise InvalidInputError("pass --seed N (repeatable), or --split-column to freeze your own split")
    share = core.PAPER_UNSEEN_SHARE if unseen_share is None else unseen_share
    if dataset is not None:
        table = datasets.dataset_sample_table(dataset, size=size)
        info = datasets.dataset_info(dataset, size=size)
        name_stem = f"{dataset}/{size}"
        ds_name, ds_version, extra = info["dataset"], info["dataset_version"], {"size": size}
    else:
        table = read_table(samples, kind="samples", error=InvalidInputError)
        is_manifest = mapping is not None or (
            "sample_id" not in table.columns and ({"image_path", "file_name"} & set(table.columns))
        )
        if is_manifest:  # the same table, split and names as `evaluate --manifest` makes
            vocab, grasp_mapping = manifest_vocabulary(mapping, vocabulary)
            table = load_manifest(samples, mapping=grasp_mapping, vocabulary=vocab)
            vocabulary = vocab
        name_stem = dataset_name or samples.stem
        ds_name, extra = dataset_name or samples.stem, {}
        ds_version = dataset_version or ("manifest" if is_manifest else "unversioned")
    vocabulary = vocabulary or "v1"

    single_file = len(seeds) == 1 and out.suffix.lower() == ".json"
    targets = [out] if single_file else [out / f"seed{s}.json" for s in seeds]
    existing = [t for t in targets if t.exists()]
    if existing and not force:
        raise OutputExistsError(f"{existing[0]}: exists; pass --force to overwrite, or choose another --out")
    if split_column:
        made = [
            core.split_from_column(
                table,
                split_column,
                vocabulary=vocabulary,
                dataset=ds_name,
                dataset_version=ds_version,
                name=f"{name_stem}/user",
                extra_params=extra,
                source=str(samples),
            )
        ]
    else:
        sides = _read_sides(split_table) if split_table else None
        made = [
            core.make_split(
                table,
                seed=s,
                unseen_share=share,
                val_share=val_share,
                vocabulary=vocabulary,
                dataset=ds_name,
                dataset_version=ds_version,
                name=f"{name_stem}/{'user-' if sides else ''}seed{s}",
                extra_params=extra,
                source=str(split_table or samples or dataset),
                unit_sides=sides,
            )
            for s in seeds
        ]  # all splits are made (and validated) before anything is written
    for split, target in zip(made, targets, strict=True):
        path, digest = core.save_split(split, target, manifest=manifest)
        click.echo(
            f"{path}  sha256 {digest}  seen {len(split.seen_object_types)} / unseen "
            f"{len(split.unseen_object_types)} object types; train {len(split.train_ids)}, "
            f"val {len(split.val_ids)}, test {len(split.test_ids)}"
        )


def _read_sides(path: Path) -> dict[str, str]:
    """A ``group,split`` table (CSV/Parquet; the first column may also be ``object_type``) as a dict."""
    frame = read_table(path, kind="split table", error=InvalidInputError)
    key = next((c for c in ("group", "object_type") if c in frame.columns), None)
    if key is None or "split" not in frame.columns:
        raise InvalidInputError(f"{path}: expected columns group,split (or object_type,split)")
    dup = frame[key][frame[key].duplicated()].astype(str).tolist()
    if dup:
        raise InvalidInputError(f"{path}: {key}s listed twice: {', '.join(sorted(set(dup))[:5])}")
    return dict(zip(frame[key].astype(str), frame["split"].astype(str), strict=True))


@splits.command()
@click.argument("folder", required=False, type=click.Path(file_okay=False, path_type=Path))
def verify(folder):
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
def show(split, objects):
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


def _format_table(frame) -> str:
    """Plain fixed-width table; the last row (total) is set off by a rule."""
    headers = ["grasp type", "seen types", "unseen types", "train", "val", "test"]
    rows = [[str(v) for v in row] for row in frame.itertuples(index=False)]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), rule, *(line(r) for r in rows[:-1]), rule, line(rows[-1])])
