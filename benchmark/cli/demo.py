"""``spbench demo``: the scoring demo on a generated example predictions file."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.api import score_files
from spbench.cli.score import echo_score_result
from spbench.config import ScoreConfig
from spbench.jobs.demo import write_demo_inputs


@click.command("demo")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("spbench-demo"),
    show_default=True,
    help="Where to write inputs and scores.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the synthetic example.")
@click.option(
    "--bootstrap",
    "n_resamples",
    type=int,
    default=1000,
    show_default=True,
    help="Bootstrap resamples for the intervals.",
)
@click.option("--force", is_flag=True, help="Overwrite an existing --out.")
def demo(out_dir, seed, n_resamples, force):
    """Write a synthetic truth table, an edge and a cloud model's predictions, then score them.

    The example is synthetic (spbench.jobs.demo): it shows every output of
    `spbench score` and says nothing about real models.
    """
    inputs = write_demo_inputs(out_dir, seed=seed, overwrite=force)
    click.echo(
        f"wrote synthetic inputs to {inputs.folder}/ (truth.csv, edge_predictions.parquet, cloud_predictions.csv)"
    )
    result = score_files(
        inputs.edge,
        truth=inputs.truth,
        config=ScoreConfig(n_resamples=n_resamples),
        cloud=inputs.cloud,
        latency=inputs.profile,
        out=Path(out_dir) / "scores",
        overwrite=True,
    )
    echo_score_result(result)
