"""``spbench pipeline``: the main job (data → baselines → scores → HGN → leaderboard)."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.errors import InvalidInputError
from spbench.jobs.pipeline import SUITES, PipelineConfig, run_pipeline, summary_lines


def _csv(value: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in value.split(",") if v.strip())


@click.command("pipeline")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("spbench-out"),
    show_default=True,
    help="Folder for runs, HGN reports, submissions and the site.",
)
@click.option(
    "--size",
    default="small",
    show_default=True,
    help="GraspSynth size: tiny (seconds), small (minutes), full (the paper's ~20 000 images).",
)
@click.option("--seeds", default="0,1,2", show_default=True, help="Frozen split seeds to evaluate.")
@click.option(
    "--suite",
    type=click.Choice(["default", "paper"]),
    default="default",
    show_default=True,
    help="default: the fast baselines (uniform, colour-histogram, efficientnet-lite0-probe, "
    "attribute-bottleneck; the main job's budget). paper: the paper's edge models, plain and "
    "'-plus' (grasp-yolo, grasp-vit, grasp-clip, grasp-effnet; ~30 min of training on 2 cores) "
    "with attribute-bottleneck as the cloud.",
)
@click.option(
    "--models",
    default=None,
    help="Bundled baselines (or plugin specs) to evaluate, comma-separated; default: the suite's.",
)
@click.option(
    "--edge",
    default=None,
    help="HGN edge model; default: the suite's (efficientnet-lite0-probe, grasp-effnet-plus for paper).",
)
@click.option("--cloud", default=None, help="HGN cloud model; default: attribute-bottleneck.")
@click.option(
    "--latency",
    default="paper",
    show_default=True,
    help="Latency profile for the routing analysis: a YAML file or a built-in name (paper).",
)
@click.option(
    "--bootstrap",
    "n_resamples",
    type=int,
    default=1000,
    show_default=True,
    help="Bootstrap resamples of the HGN intervals.",
)
@click.option("--batch-size", type=int, default=32, show_default=True, help="Samples per predict() call.")
@click.option("--force", is_flag=True, help="Redo every step instead of keeping finished ones.")
@click.option(
    "--executor",
    default="local",
    show_default=True,
    help="local, or ray[:ADDRESS]: data, each model × seed run and each HGN scoring as Ray tasks "
    "(in that order of dependency); submissions and the site are built here (docs/scaling.md).",
)
def pipeline(out, size, seeds, suite, models, edge, cloud, latency, n_resamples, batch_size, force, executor):
    """Run the main job on the embedded GraspSynth dataset.

    Renders (or reuses) the dataset, evaluates each baseline on every split
    seed and scores it, runs the HGN edge/cloud routing analysis, makes one
    submission per model and builds the static leaderboard in OUT/site.
    Finished steps are kept, so an interrupted job continues where it stopped.
    Models whose packages are missing are skipped with the install command.
    """
    try:
        seed_list = tuple(int(s) for s in _csv(seeds))
    except ValueError:
        raise InvalidInputError(f"--seeds {seeds!r}: expected integers such as 0,1,2") from None
    suite_models, suite_edge, suite_cloud = SUITES[suite]
    config = PipelineConfig(
        out=out,
        size=size,
        seeds=seed_list,
        models=_csv(models) if models is not None else suite_models,
        edge=edge or suite_edge,
        cloud=cloud or suite_cloud,
        latency=latency,
        n_resamples=n_resamples,
        batch_size=batch_size,
        force=force,
        executor=executor,
    )
    result = run_pipeline(config, echo=click.echo)
    click.echo("")
    for line in summary_lines(result):
        click.echo(line)
