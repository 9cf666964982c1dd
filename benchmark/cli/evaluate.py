"""``spbench evaluate`` (run a model plugin, then score) and ``spbench merge`` (join shards).

Parsing and printing only: the samples, the run and its scores are :func:`spbench.api.evaluate`'s
(with a :class:`~spbench.config.DataConfig`), the merge :func:`spbench.api.merge_runs`', a Ray run
:func:`spbench.jobs.sharded.evaluate_on_executor`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import click
import yaml

from spbench.api import RunResult, ScoreResult, merge_runs, parse_shard
from spbench.api import evaluate as api_evaluate
from spbench.cli.options import from_config
from spbench.cli.score import echo_score_result, parse_calibrators
from spbench.config import SPLIT_SIDES, DataConfig, RunConfig, ScoreConfig, ShardConfig
from spbench.errors import InvalidInputError
from spbench.io import check_writable_dir
from spbench.jobs.executors import import_ray, parse_executor
from spbench.jobs.sharded import evaluate_on_executor


def parse_options(items: Iterable[str] | None) -> dict[str, Any]:
    """``("lr=0.1", "name=abc")`` -> ``{"lr": 0.1, "name": "abc"}`` (values parsed as YAML scalars)."""
    options: dict[str, Any] = {}
    for item in items or ():
        if "=" not in item:
            raise InvalidInputError(f"--option {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        if not key.isidentifier():
            raise InvalidInputError(f"--option {item!r}: {key!r} is not a valid argument name")
        try:
            options[key] = yaml.safe_load(value) if value else ""
        except yaml.YAMLError:
            options[key] = value
    return options


def _split_list(value: str) -> tuple[str, ...]:
    splits = tuple(v.strip() for v in value.split(",") if v.strip())
    unknown = [s for s in splits if s not in SPLIT_SIDES]
    if not splits or unknown:
        raise InvalidInputError(f"--splits {value!r}: expected a comma-separated subset of val,test,train")
    return splits


def score_config(bootstrap: int, calibrators: str | None) -> ScoreConfig:
    """The scoring options of a run: ``--bootstrap`` and ``--calibrators`` (None: the default set)."""
    return ScoreConfig(n_resamples=bootstrap, calibrators=parse_calibrators(calibrators))


def echo_run_scores(scores: ScoreResult | None, *, figures: bool = True) -> None:
    """What evaluate and merge print about a run's scores (or why there are none)."""
    if scores is None:
        click.echo(
            "no ground truth for this run (the samples carry no labels); scoring skipped. "
            "Run `spbench score PREDICTIONS --truth FILE` later"
        )
        return
    echo_score_result(scores, figures=figures)


def scoring_options(command: Callable[..., None]) -> Callable[..., None]:
    """The options passed on to `spbench score` (shared by evaluate and merge)."""
    command = click.option(
        "--calibrators",
        help="Comma-separated calibrators fitted on the seen validation split ('none' for none); "
        "passed to `spbench score` [default: its default, temperature,dirichlet,density_aware].",
    )(command)
    decorated: Callable[..., None] = from_config(
        ScoreConfig,
        "n_resamples",
        "--bootstrap",
        type=click.IntRange(min=1),
        help="Bootstrap resamples for the 95% intervals of the scores (passed to `spbench score`).",
    )(command)
    return decorated


def executor_options(command: Callable[..., None]) -> Callable[..., None]:
    """``--executor``, ``--shards``, ``--cpus-per-shard``, ``--gpus-per-shard`` (``ShardConfig``)."""
    for option in reversed(
        [
            from_config(
                ShardConfig,
                "executor",
                "--executor",
            ),
            from_config(
                ShardConfig,
                "shards",
                "--shards",
                type=click.IntRange(min=1),
            ),
            from_config(
                ShardConfig,
                "cpus_per_shard",
                "--cpus-per-shard",
                type=float,
            ),
            from_config(
                ShardConfig,
                "gpus_per_shard",
                "--gpus-per-shard",
                type=float,
            ),
        ]
    ):
        command = option(command)
    return command


@click.command("evaluate")
@click.argument("model")
@click.option("--dataset", help="Built-in dataset (default graspsynth-v1 unless --manifest/--samples).")
@from_config(
    DataConfig,
    "split",
    "--split",
    help="Frozen split: a name such as seed0 or a split file (with --manifest: a file or seed).",
)
@from_config(DataConfig, "size", "--size", help="Size of the built-in dataset.")
@from_config(
    DataConfig,
    "appearance",
    "--appearance",
    type=click.Choice(["fixed", "random"]),
    help="GraspSynth variant: random redraws every colour (the control; docs/dataset.md). Same split.",
)
@click.option(
    "--manifest",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Real data: a dataset manifest (see docs/real-data.md).",
)
@click.option(
    "--mapping",
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    help="With --manifest: the grasp-name mapping file (its vocabulary must agree with --vocabulary).",
)
@click.option(
    "--split-column",
    help="With --manifest: the manifest's own split (train/val/test per sample), checked and hashed "
    "like a frozen split (the hash `spbench splits make --split-column` freezes).",
)
@click.option(
    "--samples",
    "samples_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="A samples table (CSV/Parquet: sample_id, split, image, gaze_x, gaze_y[, object_type, grasp_type]).",
)
@click.option(
    "--hf-dataset",
    "hf_dataset",
    type=click.Path(file_okay=False, path_type=Path),
    help="GraspSynth read back from `spbench data export hf` (a folder; --split picks its seedN): "
    "checked against the frozen split, scored like --dataset graspsynth-v1 (docs/dataset.md).",
)
@click.option(
    "--truth",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Ground truth used for scoring (default: the labels of the samples).",
)
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Run folder, e.g. runs/NAME. Rerunning the same command resumes it.",
)
@from_config(
    RunConfig,
    "splits",
    "--splits",
    "splits",
)
@from_config(RunConfig, "batch_size", "--batch-size", type=int)
@from_config(
    RunConfig,
    "timeout",
    "--timeout",
    type=float,
)
@from_config(
    RunConfig,
    "load_timeout",
    "--load-timeout",
    type=float,
)
@from_config(
    RunConfig,
    "fit_timeout",
    "--fit-timeout",
    type=float,
)
@click.option(
    "--allow-network",
    is_flag=True,
    help="Let the model process reach the network (by default, on Linux, it runs in a network "
    "namespace with nothing to reach).",
)
@click.option("--shard", help="Evaluate slice i of n (0-based), e.g. 0/4; join with `spbench merge`.")
@click.option(
    "--force",
    is_flag=True,
    help="Discard an earlier run in --out and start over (removes only the files spbench wrote there).",
)
@click.option("--no-score", is_flag=True, help="Only predict; do not score.")
@scoring_options
@click.option("--no-fit", is_flag=True, help="Do not call the model's fit() even if it has one.")
@from_config(
    RunConfig,
    "latency_samples",
    "--latency-samples",
    type=int,
)
@from_config(
    RunConfig,
    "latency_threads",
    "--latency-threads",
    type=int,
)
@from_config(RunConfig, "seed", "--seed", type=int)
@from_config(
    RunConfig, "limits", "--limit", "limits", show=tuple, multiple=True, metavar="KEY=VALUE", show_default=False
)
@click.option(
    "--option",
    "-o",
    "options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Constructor argument for the model (repeatable).",
)
@click.option(
    "--vocabulary",
    default=None,
    help="Grasp vocabulary (name or file) [default: the mapping file's, else v1]. Models that learn "
    "their vocabulary in fit take it; a fixed-output model must declare the same one.",
)
@click.option("--no-generate", is_flag=True, help="Fail instead of rendering a missing built-in dataset.")
@from_config(
    RunConfig,
    "image_cache",
    "--image-cache/--no-image-cache",
    show_default=True,
)
@click.option("--no-figures", is_flag=True, help="Score without the PNG/SVG figures (passed to `spbench score`).")
@click.option(
    "--quiet",
    is_flag=True,
    help="No progress bars, here or in the model process (sets SPBENCH_QUIET=1 and TQDM_DISABLE=1 there).",
)
@executor_options
def evaluate(
    model: str,
    dataset: str | None,
    split: str,
    size: str,
    appearance: str,
    manifest: Path | None,
    mapping: Path | None,
    split_column: str | None,
    samples_path: Path | None,
    hf_dataset: Path | None,
    truth: Path | None,
    out_dir: Path,
    splits: str,
    batch_size: int,
    timeout: float,
    load_timeout: float,
    fit_timeout: float,
    allow_network: bool,
    shard: str | None,
    force: bool,
    no_score: bool,
    bootstrap: int,
    calibrators: str | None,
    no_fit: bool,
    latency_samples: int,
    latency_threads: int,
    seed: int,
    limits: tuple[str, ...],
    options: tuple[str, ...],
    vocabulary: str | None,
    no_generate: bool,
    image_cache: bool,
    no_figures: bool,
    quiet: bool,
    executor: str,
    shards: int,
    cpus_per_shard: float,
    gpus_per_shard: float,
) -> None:
    """Run MODEL on the validation and test splits and score it.

    MODEL is a registered name (`spbench models list`), 'module:Class' or
    'path/to/file.py:Class'. The model runs in a child process; every batch is
    validated; finished batches are written as atomic chunk files under
    OUT/chunks (about every 0.5 s), so after a crash, a timeout or kill -9
    the same command resumes. Writes OUT/predictions.parquet,
    OUT/run.json, OUT/latency.json and (unless --no-score) OUT/scores/.
    """
    shard_tuple = parse_shard(shard)
    kwargs = parse_options(options)
    if executor != "local":  # a typo is reported before the samples are loaded
        parse_executor(executor)
        import_ray()
    check_writable_dir(out_dir, keep=False)  # before the samples are loaded (or rendered: minutes)
    split_names = _split_list(splits)
    given = _given_options(click.get_current_context())
    data = DataConfig(
        dataset=dataset,
        split=split,
        # an HF export has its own size and appearance: --size / --appearance are checked only when given
        size=size if hf_dataset is None or "size" in given else None,
        appearance=appearance if hf_dataset is None or "appearance" in given else None,
        manifest=manifest,
        mapping=mapping,
        split_column=split_column,
        samples=samples_path,
        hf_dataset=hf_dataset,
        generate=not no_generate,
    )
    scoring = None if no_score else score_config(bootstrap, calibrators)
    if executor != "local":  # every shard is a Ray task (docs/scaling.md); the data is rendered here once
        ctx = click.get_current_context()
        scores = evaluate_on_executor(
            ShardConfig(executor, shards, cpus_per_shard, gpus_per_shard),
            data,
            ["evaluate", *command_args(ctx, drop=_NOT_PASSED_TO_SHARDS)],
            out_dir,
            shard=shard_tuple,
            overwrite=force,
            score=scoring,
            truth=truth,
            vocabulary=vocabulary,
            figures=not no_figures,
            echo=click.echo,
        )
        if scoring is not None:
            echo_run_scores(scores, figures=not no_figures)
        return
    config = RunConfig(
        splits=split_names,
        batch_size=batch_size,
        timeout=timeout or None,
        load_timeout=load_timeout or None,
        fit_timeout=fit_timeout or None,
        allow_network=allow_network,
        seed=seed,
        fit=not no_fit,
        latency_samples=latency_samples,
        latency_threads=latency_threads,
        image_cache=image_cache,
        progress=not quiet,
        limits=tuple(limits),
    )
    run = api_evaluate(
        model,
        out=out_dir,
        data=data,
        config=config,
        options=kwargs,
        vocabulary=vocabulary,
        shard=shard_tuple,
        overwrite=force,
        score=scoring,
        truth=truth,
        figures=not no_figures,
        on_predicted=_echo_run,
    )
    if no_score:
        return
    if shard_tuple is not None:
        click.echo("shard run: score after `spbench merge` joins all shards")
        return
    echo_run_scores(run.scores, figures=not no_figures)


def _given_options(ctx: click.Context) -> set[str]:
    """The parameters given on the command line (or by ctx.invoke), not left at their default."""
    return {
        name for name in ctx.params if ctx.get_parameter_source(name) not in (click.core.ParameterSource.DEFAULT, None)
    }


def _echo_run(result: RunResult) -> None:
    """What evaluate prints once the model ran (before the scores)."""
    if result.force_note:
        click.echo(f"note: {result.force_note}", err=True)
    resumed = (
        f" ({result.chunks_resumed} of {result.chunks_resumed + result.chunks_computed} batches resumed)"
        if result.chunks_resumed
        else ""
    )
    click.echo(f"wrote {result.predictions} ({result.n_samples} samples){resumed} and {result.run_json}")


#: evaluate's options that the shard tasks of --executor ray do not get (each shard has its own
#: --out and --shard; the driver merges, then scores).
_NOT_PASSED_TO_SHARDS = (
    "out_dir",
    "shard",
    "no_score",
    "force",
    "executor",
    "shards",
    "cpus_per_shard",
    "gpus_per_shard",
    "bootstrap",
    "calibrators",
    "no_figures",
    "truth",
)


def command_args(ctx: click.Context, drop: Iterable[str]) -> list[str]:
    """The command line that reproduces click context ``ctx`` (non-default values only), less ``drop``."""
    drop, args = set(drop), []
    for param in ctx.command.params:
        if param.name in drop:
            continue
        value = ctx.params.get(param.name)
        if isinstance(param, click.Argument):
            args += [str(v) for v in value or ()] if param.multiple or param.nargs != 1 else [str(value)]
            continue
        if value == param.default or (param.multiple and not value) or value is None:
            continue
        if isinstance(param, click.Option) and param.is_flag and param.secondary_opts:
            args.append(param.opts[0] if value else param.secondary_opts[0])
        elif isinstance(param, click.Option) and param.is_flag:
            if value:
                args.append(param.opts[0])
        elif param.multiple:
            for item in value:
                args += [param.opts[0], str(item)]
        else:
            args += [param.opts[0], str(value)]
    return args


@click.command("merge")
@click.argument("shards", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for the merged predictions.parquet and run.json.",
)
@click.option(
    "--truth",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Ground truth used for scoring (default: the shards' labels).",
)
@click.option("--force", is_flag=True, help="Overwrite the result files of an existing --out.")
@click.option("--no-score", is_flag=True, help="Only merge; do not score.")
@scoring_options
@from_config(merge_runs, "vocabulary", "--vocabulary", help="Grasp vocabulary (name or file).")
def merge(
    shards: tuple[Path, ...],
    out_dir: Path,
    truth: Path | None,
    force: bool,
    no_score: bool,
    bootstrap: int,
    calibrators: str | None,
    vocabulary: str,
) -> None:
    """Join the shard runs SHARDS (from `evaluate --shard i/n`) into one run.

    Checks that every shard 0..n-1 is present once, that they come from the
    same model and split, and that every sample appears exactly once.
    """
    merged = merge_runs(
        shards,
        out_dir,
        vocabulary=vocabulary,
        overwrite=force,
        score=None if no_score else score_config(bootstrap, calibrators),
        truth=truth,
        on_merged=lambda path: click.echo(f"merged {len(shards)} shards into {path}"),
    )
    if not no_score:
        echo_run_scores(merged.scores)
