"""``spbench score``: every per-model number of the protocol from a predictions file."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.api import ScoreResult, is_run_folder, parse_penalties, score_files, score_run_folder, summary_text
from spbench.cli.options import from_config
from spbench.config import (
    BOOTSTRAP_UNITS,
    DEFAULT_CALIBRATORS,
    DEFAULT_SPLIT,
    OBJECTIVES,
    DataConfig,
    HgnConfig,
    ScoreConfig,
)


def parse_calibrators(value: str | None) -> tuple[str, ...]:
    """``--calibrators``: comma-separated names, ``none`` for none, None for the default set."""
    if value is None:
        return DEFAULT_CALIBRATORS
    if value.strip().lower() in ("", "none"):
        return ()
    return tuple(v.strip() for v in value.split(",") if v.strip())


@click.command("score")
@click.argument("predictions", type=click.Path(path_type=Path))
@click.option(
    "--truth",
    "truth_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Ground-truth table (CSV/Parquet: sample_id, split, object_type, grasp_type).",
)
@click.option("--dataset", help="Dataset name instead of --truth, e.g. graspsynth-v1.")
@from_config(
    DataConfig,
    "split",
    "--split",
    "split_name",
    show_default=False,
    help="Frozen split of --dataset (a name such as seed0, or a split file; with --dataset, default "
    f"{DEFAULT_SPLIT}); with "
    "--truth, the frozen split file the truth was cut from (checked against it; the scores carry its hash) "
    "(without it: no split hash, and score notes what the truth alone cannot tell); a run folder "
    "brings its own.",
)
@from_config(score_files, "size", "--size", help="Dataset size of --dataset.")
@from_config(score_files, "vocabulary", "--vocabulary", help="Grasp vocabulary: a built-in name or a JSON/YAML file.")
@from_config(
    ScoreConfig,
    "n_bins",
    "--bins",
    "n_bins",
    type=int,
    help="Equal-width confidence bins for ECE/MCE and reliability diagrams.",
)
@from_config(
    ScoreConfig,
    "calibrators",
    "--calibrators",
    help="Comma-separated calibrators fitted on the seen validation split ('none' for none).",
)
@from_config(
    ScoreConfig,
    "n_resamples",
    "--bootstrap",
    "n_resamples",
    type=int,
    help="Bootstrap resamples for the 95% intervals.",
)
@from_config(
    ScoreConfig,
    "bootstrap_unit",
    "--bootstrap-unit",
    type=click.Choice(BOOTSTRAP_UNITS),
    help="Resample object types (cluster bootstrap) or single samples.",
)
@from_config(ScoreConfig, "seed", "--seed", type=int, help="Seed of the bootstrap.")
@click.option(
    "--cloud",
    "cloud_path",
    type=click.Path(path_type=Path),
    help="Cloud model predictions, or its run folder: adds the HGN routing / UUI analysis.",
)
@click.option(
    "--latency",
    "latency_path",
    help="Latencies for --cloud: a device profile YAML, a built-in profile ('paper': Jetson Orin NX "
    "edge, A100 cloud, 50 ms round trip; declared), or 'measured' (latency_ms columns, else the "
    "latency.json of `spbench evaluate` runs) [default: measured].",
)
@from_config(
    HgnConfig,
    "deadline_ms",
    "--deadline",
    "deadline_ms",
    type=float,
)
@from_config(
    HgnConfig,
    "penalties",
    "--penalties",
)
@from_config(
    HgnConfig,
    "objective",
    "--objective",
    type=click.Choice(OBJECTIVES),
)
@click.option(
    "--latency-budget",
    "latency_budget_ms",
    type=float,
    help="Mean-latency budget in ms for --objective max_accuracy (and the budget point of the "
    "Pareto summary) [default: the deadline].",
)
@from_config(
    HgnConfig,
    "mix_seen_share",
    "--mix-seen-share",
    type=float,
)
@from_config(
    HgnConfig,
    "network_ms",
    "--network-ms",
    type=float,
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Output directory [default: <predictions stem>-scores beside the file; RUN/scores for a run folder].",
)
@click.option("--force", is_flag=True, help="Overwrite the result files of an existing --out.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG/SVG figures.")
def score(
    predictions: Path,
    truth_path: Path | None,
    dataset: str | None,
    split_name: str,
    size: str,
    vocabulary: str,
    n_bins: int,
    calibrators: str,
    n_resamples: int,
    bootstrap_unit: str,
    seed: int,
    cloud_path: Path | None,
    latency_path: str | None,
    deadline_ms: float,
    penalties: str,
    objective: str,
    latency_budget_ms: float | None,
    mix_seen_share: float,
    network_ms: float,
    out_dir: Path | None,
    force: bool,
    no_figures: bool,
) -> None:
    """Score PREDICTIONS (CSV or Parquet) against ground truth, or score a run folder again.

    PREDICTIONS may be a run folder of `spbench evaluate --out RUN`: it is scored with its own
    split, truth and vocabulary and, unless scoring options are given, the options it was scored
    with, into RUN/scores (--force to replace them): the same scores.json as evaluate wrote.
    `spbench score EDGE_RUN --cloud CLOUD_RUN` adds the HGN analysis of two runs.

    Writes scores.json (conventional and semantic-projection accuracy with
    bootstrap intervals, ECE/MCE/Brier/NLL raw and after each calibrator, on
    the seen and unseen sides), reliability.csv, confusion tables, fitted
    calibrators and figures (PNG and SVG).
    """
    calibrator_names = parse_calibrators(calibrators)
    config = ScoreConfig(
        n_bins=n_bins, calibrators=calibrator_names, n_resamples=n_resamples, seed=seed, bootstrap_unit=bootstrap_unit
    )
    hgn = None
    if cloud_path is not None:
        hgn = HgnConfig(
            deadline_ms=deadline_ms,
            penalties=parse_penalties(penalties),
            objective=objective,
            latency_budget_ms=latency_budget_ms,
            mix_seen_share=mix_seen_share,
            network_ms=network_ms,
            n_resamples=n_resamples,
            seed=seed,
            bootstrap_unit=bootstrap_unit,
        )
    ctx = click.get_current_context()
    if is_run_folder(predictions):
        if truth_path is not None or dataset is not None:
            raise click.UsageError(
                f"{predictions} is a run folder: it brings its own ground truth; drop --truth/--dataset, "
                "or pass its predictions.parquet instead"
            )
        scoring = ("n_bins", "calibrators", "n_resamples", "bootstrap_unit", "seed")
        given_options = any(ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE for n in scoring)
        result = score_run_folder(
            predictions,
            cloud=cloud_path,
            config=config if given_options else None,
            latency=latency_path,
            hgn=hgn,
            out=out_dir,
            overwrite=force,
            figures=not no_figures,
        )
        echo_score_result(result, figures=not no_figures)
        return
    if predictions.is_dir():
        raise click.BadParameter(
            f"{predictions} is a folder without run.json: pass a predictions file, or a run folder of spbench evaluate",
            param_hint="PREDICTIONS",
        )
    if cloud_path is not None and is_run_folder(cloud_path):
        cloud_path = cloud_path / "predictions.parquet"
    # --split given with --truth (on the command line, or a non-default value from ctx.invoke)
    source = ctx.get_parameter_source("split_name")
    given = source == click.core.ParameterSource.COMMANDLINE or split_name != DEFAULT_SPLIT
    out_dir = out_dir or predictions.with_name(predictions.name.split(".")[0] + "-scores")
    result = score_files(
        predictions,
        truth=truth_path,
        dataset=dataset,
        split=split_name if given else None,
        size=size,
        vocabulary=vocabulary,
        config=config,
        cloud=cloud_path,
        latency=latency_path,
        hgn=hgn,
        out=out_dir,
        overwrite=force,
        figures=not no_figures,
    )
    echo_score_result(result, figures=not no_figures)


def echo_score_result(result: ScoreResult, *, figures: bool = True) -> None:
    """What ``spbench score`` prints: notes on kept files, the summary, where it wrote."""
    out = result.out or Path(".")
    for rel in result.kept:
        click.echo(
            f"note: kept {out / rel}: an earlier run wrote it, but it has changed since, so it is not removed", err=True
        )
    for caveat in result.caveats:
        click.echo(f"note: not known from the truth table alone: {caveat}", err=True)
    click.echo(summary_text(result.summary))
    click.echo(
        f"wrote {out}/scores.json"
        + ("" if not figures else " and figures")
        + (f"; removed {len(result.removed)} files of the earlier run" if result.removed else "")
    )
