"""``spbench compare``: paired bootstrap difference between two models."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.api import compare_files
from spbench.cli.options import from_config
from spbench.config import BOOTSTRAP_UNITS, ScoreConfig


@click.command("compare")
@click.argument("predictions_a", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("predictions_b", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--truth",
    "truth_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Ground-truth table (or --dataset/--split).",
)
@click.option("--dataset", help="Dataset name instead of --truth, e.g. graspsynth-v1.")
@from_config(compare_files, "split", "--split", "split_name", help="Frozen split of --dataset.")
@from_config(compare_files, "size", "--size", help="Dataset size of --dataset.")
@from_config(compare_files, "vocabulary", "--vocabulary", help="Grasp vocabulary: name or file.")
@from_config(ScoreConfig, "n_resamples", "--bootstrap", "n_resamples", type=int, help="Resamples.")
@from_config(
    ScoreConfig,
    "bootstrap_unit",
    "--bootstrap-unit",
    type=click.Choice(BOOTSTRAP_UNITS),
    help="Resample object types (cluster bootstrap) or samples.",
)
@from_config(ScoreConfig, "seed", "--seed", type=int, help="Seed of the bootstrap.")
@click.option(
    "--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), help="Also write the comparison as JSON."
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def compare(
    predictions_a: Path,
    predictions_b: Path,
    truth_path: Path | None,
    dataset: str | None,
    split_name: str,
    size: str,
    vocabulary: str,
    n_resamples: int,
    bootstrap_unit: str,
    seed: int,
    out_path: Path | None,
    force: bool,
) -> None:
    """Compare PREDICTIONS_A with PREDICTIONS_B on the same samples (paired bootstrap).

    Prints both models' conventional and SP accuracy and the 95 % interval of
    A − B computed on the same resamples; an interval that excludes 0 is a
    difference the split supports.
    """
    comparison = compare_files(
        predictions_a,
        predictions_b,
        truth=truth_path,
        dataset=dataset,
        split=split_name,
        size=size,
        vocabulary=vocabulary,
        config=ScoreConfig(n_resamples=n_resamples, seed=seed, bootstrap_unit=bootstrap_unit),
        out=out_path,
        overwrite=force,
    )
    result, names = comparison.summary, comparison.names
    for key, label in (
        ("conventional_accuracy", "conventional (seen)"),
        ("semantic_projection_accuracy", "SP (unseen)"),
    ):
        if key not in result:
            continue
        r = result[key]
        d = r["difference"]
        verdict = "A better" if d["low"] > 0 else "B better" if d["high"] < 0 else "no clear difference"
        click.echo(
            f"{label:<20} A {r[names[0]]['estimate']:.3f}  B {r[names[1]]['estimate']:.3f}  "
            f"A−B {d['estimate']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}]  ({verdict})"
        )
    click.echo(f"95% intervals: paired {result['bootstrap']['unit']}-level bootstrap, {n_resamples} resamples")
