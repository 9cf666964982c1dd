"""``spbench pipeline``: the main job (data → baselines → scores → HGN → leaderboard)."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.cli.options import from_config
from spbench.errors import InvalidInputError
from spbench.jobs.pipeline import SUITES, PipelineConfig, run_pipeline, suite_models, summary_lines


def _csv(value: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in value.split(",") if v.strip())


@click.command("pipeline")
@from_config(
    PipelineConfig,
    "out",
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for runs, HGN reports, submissions and the site.",
)
@from_config(
    PipelineConfig,
    "size",
    "--size",
    help="GraspSynth size: tiny (seconds), small (minutes), full (the paper's ~20 000 images).",
)
@from_config(PipelineConfig, "seeds", "--seeds", help="Frozen split seeds to evaluate.")
@from_config(
    suite_models,
    "suite",
    "--suite",
    type=click.Choice(list(SUITES)),
    help="default: the fast baselines (uniform, colour-histogram, efficientnet-lite0-probe, "
    "attribute-bottleneck; the main job's budget). paper: the paper's edge models, plain and "
    "'-plus' (grasp-yolo, grasp-vit, grasp-clip, grasp-effnet; under 60 min on 2 cores, docs/performance.md) "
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
@from_config(
    PipelineConfig,
    "latency",
    "--latency",
    help="Latency profile for the routing analysis: a YAML file or a built-in name (paper).",
)
@from_config(
    PipelineConfig,
    "n_resamples",
    "--bootstrap",
    "n_resamples",
    type=int,
    help="Bootstrap resamples of the HGN intervals.",
)
@from_config(PipelineConfig, "batch_size", "--batch-size", type=int, help="Samples per predict() call.")
@click.option("--force", is_flag=True, help="Redo every step instead of keeping finished ones.")
@from_config(
    PipelineConfig,
    "executor",
    "--executor",
    help="local, or ray[:ADDRESS]: data, each model × seed run and each HGN scoring as Ray tasks "
    "(in that order of dependency); submissions and the site are built here (docs/scaling.md).",
)
@from_config(
    PipelineConfig,
    "publish",
    "--publish",
    type=click.Path(file_okay=False, path_type=Path),
    help="Also write each model's submission into this folder (e.g. the repository's submissions/, to "
    "re-make the committed entries): each replaces the entry of its name there after validation, other "
    "entries are left alone, and the folder's HGN pairs are recomputed.",
)
def pipeline(
    out: Path,
    size: str,
    seeds: str,
    suite: str,
    models: str | None,
    edge: str | None,
    cloud: str | None,
    latency: str,
    n_resamples: int,
    batch_size: int,
    force: bool,
    executor: str,
    publish: Path | None,
) -> None:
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
    models_of_suite, suite_edge, suite_cloud = suite_models(suite)
    config = PipelineConfig(
        out=out,
        size=size,
        seeds=seed_list,
        models=_csv(models) if models is not None else models_of_suite,
        edge=edge or suite_edge,
        cloud=cloud or suite_cloud,
        latency=latency,
        n_resamples=n_resamples,
        batch_size=batch_size,
        force=force,
        executor=executor,
        suite=suite if models is None else None,
        publish=publish,
    )
    result = run_pipeline(config, echo=click.echo)
    click.echo("")
    for line in summary_lines(result):
        click.echo(line)
