"""``spbench adapt manifest-check | mds1-convert | mix``: bring real datasets in."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.cli.options import from_config
from spbench.data.adapters.combine import mix_manifests
from spbench.data.adapters.mds1 import convert_mds1
from spbench.errors import InvalidInputError
from spbench.jobs.data import check_manifest


@click.group("adapt")
def datasets_cli() -> None:
    """Check dataset manifests, convert MeganePro MDS-1, mix two datasets (docs/real-data.md)."""


@datasets_cli.command("manifest-check")
@click.argument("manifest", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--mapping",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Grasp-name mapping file (YAML/JSON: dataset name → Feix number or grasp id).",
)
@click.option(
    "--vocabulary",
    default=None,
    help="Vocabulary name or file [default: the mapping file's, else v1]; must agree with the mapping file's.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the normalised samples table here (.csv or .parquet).",
)
@click.option("--force", is_flag=True, help="Overwrite --out if it exists.")
def manifest_check(manifest: Path, mapping: Path | None, vocabulary: str | None, out: Path | None, force: bool) -> None:
    """Validate MANIFEST (CSV/Parquet, or a folder with metadata.csv/parquet) and summarise it."""
    checked = check_manifest(manifest, mapping=mapping, vocabulary=vocabulary, out=out, overwrite=force)
    table = checked.samples
    click.echo(
        f"{manifest}: {len(table)} samples, {table['object_type'].nunique()} object types, "
        f"{table['grasp_type'].nunique()} grasp types ({checked.n_dropped} rows dropped)"
    )
    for grasp, row in checked.per_grasp.iterrows():
        click.echo(f"  {grasp:<24} {row['object_types']:>4} object types {row['samples']:>7} samples")
    off = checked.n_off_majority
    click.echo(
        f"label noise: {off} of {len(table)} samples ({100 * off / len(table):.1f} %) differ from their "
        f"object type's majority grasp"
    )
    click.echo(
        f"focus: {'gaze' if checked.focus != 'none' else 'none (no gaze columns)'}"
        + (f"; {', '.join(checked.units)}" if checked.units else "")
    )
    if out is not None:
        click.echo(f"wrote {out}")


@datasets_cli.command("mds1-convert")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Output folder (frames/, manifest.csv, conversion.json).",
)
@click.option(
    "--videos",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="Folder of scene videos / frame folders [default: ROOT].",
)
@from_config(convert_mds1, "n_frames", "--n-frames", type=int, help="Frames drawn uniformly over the whole set (§4.1).")
@from_config(convert_mds1, "seed", "--seed", type=int, help="Seed of the frame draw.")
@click.option(
    "--labels",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Label-code file [default: the shipped, unconfirmed mds1_labels.yaml].",
)
@from_config(convert_mds1, "vocabulary", "--vocabulary")
@click.option("--fps", type=float, default=None, help="Video frame rate [default: from the video, else 25].")
@from_config(
    convert_mds1,
    "offset_s",
    "--offset",
    "offset_s",
    type=float,
    help="Time (s of ts) at which video frame 0 was taken.",
)
@from_config(convert_mds1, "gaze_units", "--gaze-units", type=click.Choice(["normalised", "pixels"]))
@from_config(
    convert_mds1,
    "object_type_from",
    "--object-type-from",
    type=click.Choice(["object", "object_part", "object_grasp"]),
    help="How to name object types (MDS-1 grasps one object in several ways).",
)
@click.option(
    "--drop-unmapped",
    is_flag=True,
    help="Drop frames whose grasp has no counterpart in the vocabulary instead of failing.",
)
@click.option("--force", is_flag=True, help="Replace an earlier conversion in --out.")
def mds1_convert(
    root: Path,
    out: Path,
    videos: Path | None,
    n_frames: int,
    seed: int,
    labels: Path | None,
    vocabulary: str,
    fps: float | None,
    offset_s: float,
    gaze_units: str,
    object_type_from: str,
    drop_unmapped: bool,
    force: bool,
) -> None:
    """Convert MeganePro MDS-1 (per-subject .mat files + scene videos in ROOT) to frames + a manifest."""
    path = convert_mds1(
        root,
        out,
        videos=videos,
        n_frames=n_frames,
        seed=seed,
        labels=labels,
        vocabulary=vocabulary,
        fps=fps,
        offset_s=offset_s,
        gaze_units=gaze_units,
        object_type_from=object_type_from,
        drop_unmapped=drop_unmapped,
        force=force,
    )
    click.echo(f"wrote {path} (see {path.parent / 'conversion.json'})")


@datasets_cli.command("mix")
@click.argument("primary", type=click.Path(exists=True, path_type=Path))
@click.argument("secondary", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--out",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Mixed manifest (.csv or .parquet); a report goes to OUT.mix.json.",
)
@from_config(
    mix_manifests,
    "rule",
    "--rule",
    type=click.Choice(["primary", "strict"]),
    help="primary: common object types take PRIMARY's grasp type (the paper's §4.1 rule); "
    "strict: a disagreement is an error.",
)
@click.option("--mapping-primary", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--mapping-secondary", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option(
    "--aliases",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="YAML/JSON: secondary object name → primary object name.",
)
@from_config(mix_manifests, "names", "--names", help="Source names (sample-id prefixes), primary first.")
@from_config(mix_manifests, "vocabulary", "--vocabulary")
@click.option("--force", is_flag=True, help="Overwrite --out.")
def mix(
    primary: Path,
    secondary: Path,
    out: Path,
    rule: str,
    mapping_primary: Path | None,
    mapping_secondary: Path | None,
    aliases: Path | None,
    names: str,
    vocabulary: str,
    force: bool,
) -> None:
    """Mix two manifests (PRIMARY = HANDSv2 in the paper, SECONDARY = MDS-1)."""
    parts = tuple(n.strip() for n in names.split(","))
    if len(parts) != 2 or not all(parts):
        raise InvalidInputError(f"--names needs two comma-separated names; got {names!r}")
    path, report = mix_manifests(
        primary,
        secondary,
        out,
        rule=rule,
        mapping_primary=mapping_primary,
        mapping_secondary=mapping_secondary,
        aliases=aliases,
        vocabulary=vocabulary,
        names=parts,
        force=force,
    )
    click.echo(
        f"wrote {path}: {sum(report['sources'].values())} samples, "
        f"{report['object_types']['total']} object types, {len(report['common'])} common, "
        f"{len(report['relabelled'])} relabelled"
    )
    for item in report["relabelled"]:
        click.echo(f"  {item['object_type']}: {item['from']} → {item['to']} ({item['samples']} samples)")
