"""``spbench compare``: paired bootstrap difference between two models."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.errors import OutputExistsError
from spbench.io import write_json_atomic
from spbench.scoring.compare import compare as run_compare
from spbench.tables.predictions import read_predictions
from spbench.tables.truth import load_truth
from spbench.vocabulary import load_vocabulary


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
@click.option("--split", "split_name", default="seed0", show_default=True, help="Frozen split of --dataset.")
@click.option("--size", default="small", show_default=True, help="Dataset size of --dataset.")
@click.option("--vocabulary", default="v1", show_default=True, help="Grasp vocabulary: name or file.")
@click.option("--bootstrap", "n_resamples", type=int, default=1000, show_default=True, help="Resamples.")
@click.option(
    "--bootstrap-unit",
    type=click.Choice(["object", "sample"]),
    default="object",
    show_default=True,
    help="Resample object types (cluster bootstrap) or samples.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap.")
@click.option(
    "--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), help="Also write the comparison as JSON."
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def compare(
    predictions_a,
    predictions_b,
    truth_path,
    dataset,
    split_name,
    size,
    vocabulary,
    n_resamples,
    bootstrap_unit,
    seed,
    out_path,
    force,
):
    """Compare PREDICTIONS_A with PREDICTIONS_B on the same samples (paired bootstrap).

    Prints both models' conventional and SP accuracy and the 95 % interval of
    A − B computed on the same resamples; an interval that excludes 0 is a
    difference the split supports.
    """
    vocab = load_vocabulary(vocabulary)
    truth, _ = load_truth(truth_path, dataset, split_name, size, vocab)
    a, b = read_predictions(predictions_a, vocab), read_predictions(predictions_b, vocab)
    if out_path and out_path.exists() and not force:
        raise OutputExistsError(f"{out_path}: exists; pass --force to overwrite")
    names = (str(predictions_a), str(predictions_b))
    result = run_compare(a, b, truth, n_resamples=n_resamples, seed=seed, bootstrap_unit=bootstrap_unit, names=names)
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
    if out_path:
        write_json_atomic(out_path, result)
