"""``spbench demo``: the scoring demo on a generated example predictions file."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.cli.options import from_config
from spbench.cli.score import echo_score_result
from spbench.config import ScoreConfig
from spbench.jobs.demo import run_demo


@click.command("demo")
@from_config(
    run_demo,
    "out",
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Where to write inputs and scores.",
)
@from_config(run_demo, "seed", "--seed", type=int, help="Seed of the synthetic example.")
@from_config(
    ScoreConfig,
    "n_resamples",
    "--bootstrap",
    "n_resamples",
    type=int,
    help="Bootstrap resamples for the intervals.",
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def demo(out_dir: Path, seed: int, n_resamples: int, force: bool) -> None:
    """Write a synthetic truth table, an edge and a cloud model's predictions, then score them.

    The example is synthetic (spbench.jobs.demo): it shows every output of
    `spbench score` and says nothing about real models.
    """
    inputs, result = run_demo(out_dir, seed=seed, config=ScoreConfig(n_resamples=n_resamples), overwrite=force)
    click.echo(
        f"wrote synthetic inputs to {inputs.folder}/ (truth.csv, edge_predictions.parquet, cloud_predictions.csv)"
    )
    echo_score_result(result)
