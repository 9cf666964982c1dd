"""``spbench evaluate`` (run a model plugin, then score) and ``spbench merge`` (join shards).

Loading the samples, the options and the scoring step live in
:mod:`spbench.cli.run_inputs` (re-exported here).
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from spbench.api import evaluate as api_evaluate
from spbench.api import quiet_model_process, score_run  # noqa: F401 (quiet_model_process, score_run: their old home)
from spbench.cli.run_inputs import (  # noqa: F401 (read_samples_table, run_score_config: re-exported, their old home)
    _split_list,
    load_run_samples,
    parse_options,
    read_samples_table,
    run_score_config,
    run_scoring,
    run_vocabulary_argument,
    write_run_truth,
)
from spbench.config import RunConfig
from spbench.data.hf_dataset import config_name
from spbench.errors import InvalidInputError
from spbench.io import check_writable_dir
from spbench.jobs.executors import command_args, evaluate_on_ray, import_ray, parse_executor
from spbench.run import merge_shards, parse_shard
from spbench.run.files import RunFiles
from spbench.vocabulary import load_vocabulary


def scoring_options(command):
    """The options passed on to `spbench score` (shared by evaluate and merge)."""
    command = click.option(
        "--calibrators",
        help="Comma-separated calibrators fitted on the seen validation split ('none' for none); "
        "passed to `spbench score` [default: its default, temperature,dirichlet,density_aware].",
    )(command)
    return click.option(
        "--bootstrap",
        type=click.IntRange(min=1),
        default=1000,
        show_default=True,
        help="Bootstrap resamples for the 95% intervals of the scores (passed to `spbench score`).",
    )(command)


def executor_options(command):
    """``--executor``, ``--shards``, ``--cpus-per-shard``, ``--gpus-per-shard`` (spbench.jobs.executors)."""
    for option in reversed(
        [
            click.option(
                "--executor",
                default="local",
                show_default=True,
                help="local, or ray[:ADDRESS]: --shards tasks on a Ray cluster, each running this command "
                "with --shard i/n into OUT/shards/i, then merged into OUT (docs/scaling.md).",
            ),
            click.option(
                "--shards",
                type=click.IntRange(min=1),
                default=2,
                show_default=True,
                help="With --executor ray: shards (tasks) to cut the work into.",
            ),
            click.option(
                "--cpus-per-shard",
                type=float,
                default=1.0,
                show_default=True,
                help="With --executor ray: CPUs each shard task declares.",
            ),
            click.option(
                "--gpus-per-shard",
                type=float,
                default=0.0,
                show_default=True,
                help="With --executor ray: GPUs each shard task declares (Ray sets CUDA_VISIBLE_DEVICES).",
            ),
        ]
    ):
        command = option(command)
    return command


@click.command("evaluate")
@click.argument("model")
@click.option("--dataset", help="Built-in dataset (default graspsynth-v1 unless --manifest/--samples).")
@click.option(
    "--split",
    default="seed0",
    show_default=True,
    help="Frozen split: a name such as seed0 or a split file (with --manifest: a file or seed).",
)
@click.option("--size", default="small", show_default=True, help="Size of the built-in dataset.")
@click.option(
    "--appearance",
    type=click.Choice(["fixed", "random"]),
    default="fixed",
    show_default=True,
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
@click.option(
    "--splits",
    "splits",
    default="val,test",
    show_default=True,
    help="Splits to predict (comma-separated; add train if wanted).",
)
@click.option("--batch-size", type=int, default=32, show_default=True, help="Samples per predict() call.")
@click.option(
    "--timeout",
    type=float,
    default=300.0,
    show_default=True,
    help="Seconds one batch may take before the model is stopped (0: no limit).",
)
@click.option(
    "--load-timeout",
    type=float,
    default=900.0,
    show_default=True,
    help="Seconds the model may take to import and construct (0: no limit).",
)
@click.option(
    "--fit-timeout",
    type=float,
    default=3600.0,
    show_default=True,
    help="Seconds fit(train, val) may take before the model is stopped (0: no limit).",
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
@click.option(
    "--latency-samples",
    type=int,
    default=50,
    show_default=True,
    help="Samples timed one by one (batch 1) for latency.json; 0 skips.",
)
@click.option(
    "--latency-threads",
    type=int,
    default=1,
    show_default=True,
    help="CPU threads while timing latency (BLAS/OpenMP/torch pinned).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of python/numpy/torch in the model.")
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
@click.option(
    "--image-cache/--no-image-cache",
    default=True,
    show_default=True,
    help="Decode the images once into a cache ($SPBENCH_CACHE/image-cache, default "
    "~/.cache/spbench) that the model process slices per batch; same predictions either way.",
)
@click.option("--no-figures", is_flag=True, help="Score without the PNG/SVG figures (passed to `spbench score`).")
@click.option(
    "--quiet",
    is_flag=True,
    help="No progress bars, here or in the model process (sets SPBENCH_QUIET=1 and TQDM_DISABLE=1 there).",
)
@executor_options
def evaluate(
    model,
    dataset,
    split,
    size,
    appearance,
    manifest,
    mapping,
    split_column,
    samples_path,
    hf_dataset,
    truth,
    out_dir,
    splits,
    batch_size,
    timeout,
    load_timeout,
    fit_timeout,
    allow_network,
    shard,
    force,
    no_score,
    bootstrap,
    calibrators,
    no_fit,
    latency_samples,
    latency_threads,
    seed,
    options,
    vocabulary,
    no_generate,
    image_cache,
    no_figures,
    quiet,
    executor,
    shards,
    cpus_per_shard,
    gpus_per_shard,
):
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
    if hf_dataset is not None:
        frame, info = load_hf_run_samples(
            hf_dataset, split, dataset=dataset, size=size, appearance=appearance, others=(manifest, samples_path)
        )
    else:
        frame, info = load_run_samples(
            dataset,
            split,
            size,
            manifest,
            samples_path,
            not no_generate,
            mapping=mapping,
            vocabulary=vocabulary,
            split_column=split_column,
            appearance=appearance,
        )
    if executor != "local":  # the data is ready (rendered here once); every shard is a Ray task (docs/scaling.md)
        _evaluate_on_executor(executor, shard_tuple, shards, cpus_per_shard, gpus_per_shard, force)
        if not no_score:
            _score_merged(Path(out_dir), truth, vocabulary or "v1", bootstrap, calibrators, no_figures)
        return
    vocab = info.pop("vocabulary_object", None) or load_vocabulary(vocabulary or "v1")
    split_obj = info.pop("split_object", None)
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
    )
    # scored below, not by api.evaluate: a manifest run writes its truth and split first
    result = api_evaluate(
        model,
        frame,
        out=out_dir,
        source=info,
        config=config,
        options=kwargs,
        vocabulary=vocab,
        shard=shard_tuple,
        overwrite=force,
        score=None,
    ).run
    if result.force_note:
        click.echo(f"note: {result.force_note}", err=True)
    resumed = (
        f" ({result.chunks_resumed} of {result.chunks_resumed + result.chunks_computed} batches resumed)"
        if result.chunks_resumed
        else ""
    )
    click.echo(f"wrote {result.predictions} ({result.n_samples} samples){resumed} and {result.run_json}")
    if no_score:
        return
    if shard_tuple is not None:
        click.echo("shard run: score after `spbench merge` joins all shards")
        return
    split_path = None
    if manifest and truth is None and split_obj is not None:
        split_path, truth = write_run_truth(Path(out_dir), frame, split_obj)
    vocabulary_argument = run_vocabulary_argument(out_dir, vocab)
    if vocabulary_argument == str(Path(out_dir) / "vocabulary.json"):  # written into the run folder
        RunFiles(out_dir).add(["vocabulary.json"])
    run_scoring(
        Path(out_dir),
        truth=truth,
        dataset_info=info,
        vocabulary=vocabulary_argument,
        force=True,
        bootstrap=bootstrap,
        calibrators=calibrators,
        split=split_path,
        figures=not no_figures,
    )


def load_hf_run_samples(path: Path, split: str, *, dataset, size, appearance, others=()) -> tuple:
    """``--hf-dataset DIR``: the samples read back from an HF export and the record for run.json.

    The record is the embedded route's (``dataset``, ``split``, ``size``, ``appearance`` for
    the control variant, ``split_hash``) plus ``hf_dataset``: the scores come from the same
    frozen split's truth, so they are byte-identical to ``--dataset graspsynth-v1``'s.
    ``--size`` and ``--appearance``, when given, must agree with the export.
    """
    from spbench.data import datasets  # lazy: the dataset glue, as in load_run_samples

    ctx = click.get_current_context(silent=True)

    def given(name: str) -> bool:
        if ctx is None:
            return False
        return ctx.get_parameter_source(name) not in (click.core.ParameterSource.DEFAULT, None)

    if dataset or any(o is not None for o in others):
        raise InvalidInputError("pass one of --dataset, --manifest, --samples or --hf-dataset")
    if ctx is not None and (ctx.params.get("mapping") or ctx.params.get("split_column")):
        raise InvalidInputError("--mapping and --split-column go with --manifest, not --hf-dataset")
    loaded = datasets.load_hf_split_samples(path, split, size=size if given("size") else None)
    frame = loaded.samples
    kinds = sorted({str(a) for a in frame["appearance"]}) if "appearance" in frame.columns else ["fixed"]
    if len(kinds) != 1:
        raise InvalidInputError(f"{path}: samples of several appearances ({', '.join(kinds)})")
    if given("appearance") and appearance != kinds[0]:
        raise InvalidInputError(f"--appearance {appearance}: {path} holds the {kinds[0]!r} variant; drop --appearance")
    name = config_name(loaded.split)  # the config read (DIR may be a config folder itself)
    info = {"dataset": datasets.GRASPSYNTH, "split": name, "size": loaded.split.params.get("size") or size}
    if kinds[0] != "fixed":  # as load_run_samples records it
        info["appearance"] = kinds[0]
    info["split_hash"] = loaded.provenance.hash
    info["hf_dataset"] = str(path)
    return frame, info


def _evaluate_on_executor(executor, shard_tuple, shards, cpus_per_shard, gpus_per_shard, force) -> None:

    spec = parse_executor(executor)
    if shard_tuple is not None:
        raise InvalidInputError("--shard i/n runs one shard here; with --executor ray use --shards N instead")
    ctx = click.get_current_context()
    args = [
        "evaluate",
        *command_args(
            ctx,
            drop=(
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
            ),
        ),
    ]
    evaluate_on_ray(
        spec,
        args,
        ctx.params["out_dir"],
        shards=shards,
        cpus_per_shard=cpus_per_shard,
        gpus_per_shard=gpus_per_shard,
        force=force,
        echo=click.echo,
    )
    click.echo(f"merged {shards} shards into {Path(ctx.params['out_dir']) / 'predictions.parquet'}")


def _score_merged(out_dir: Path, truth, vocabulary, bootstrap, calibrators, no_figures) -> None:

    run = json.loads((out_dir / "run.json").read_text())
    run_scoring(
        out_dir,
        truth=truth,
        dataset_info=run.get("dataset") or {},
        vocabulary=vocabulary,
        force=True,
        bootstrap=bootstrap,
        calibrators=calibrators,
        figures=not no_figures,
    )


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
@click.option("--vocabulary", default="v1", show_default=True, help="Grasp vocabulary (name or file).")
def merge(shards, out_dir, truth, force, no_score, bootstrap, calibrators, vocabulary):
    """Join the shard runs SHARDS (from `evaluate --shard i/n`) into one run.

    Checks that every shard 0..n-1 is present once, that they come from the
    same model and split, and that every sample appears exactly once.
    """

    path = merge_shards(shards, out_dir, vocabulary=load_vocabulary(vocabulary), force=force)
    click.echo(f"merged {len(shards)} shards into {path}")
    if no_score:
        return
    run = json.loads((Path(out_dir) / "run.json").read_text())
    run_scoring(
        Path(out_dir),
        truth=truth,
        dataset_info=run.get("dataset") or {},
        vocabulary=vocabulary,
        force=True,
        bootstrap=bootstrap,
        calibrators=calibrators,
    )
