"""``spbench slurm-script``: write a SLURM array job (one shard per task) and its merge job."""

from __future__ import annotations

from pathlib import Path

import click

from spbench.cli.options import from_config
from spbench.jobs.slurm import SlurmJob, write_slurm_scripts


@click.command("slurm-script", context_settings={"ignore_unknown_options": True})
@click.argument("evaluate_args", nargs=-1, type=click.UNPROCESSED, required=True)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Run folder (on a shared file system): shards go to OUT/shards/i, the merged run to OUT.",
)
@click.option("--shards", type=click.IntRange(min=1), required=True, help="Array tasks (shards).")
@click.option(
    "--scripts",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder for the scripts [default: OUT/slurm].",
)
@from_config(SlurmJob, "job_name", "--job-name")
@click.option("--partition", default=None, help="SLURM partition.")
@from_config(SlurmJob, "time", "--time", "time_limit", help="Time limit per task.")
@from_config(SlurmJob, "cpus_per_shard", "--cpus-per-shard", type=click.IntRange(min=1))
@from_config(SlurmJob, "gpus_per_shard", "--gpus-per-shard", type=click.IntRange(min=0))
@click.option("--mem", default=None, help="Memory per task, e.g. 32G.")
@click.option("--setup", multiple=True, help="Shell line run first on the node (repeatable), e.g. 'module load cuda'.")
@from_config(
    SlurmJob,
    "spbench",
    "--spbench",
    "spbench_command",
    help="The spbench command on the nodes, e.g. 'python -m spbench'.",
)
@click.option(
    "--merge-option",
    "merge_args",
    multiple=True,
    help="Argument passed to `spbench merge` (repeatable), e.g. --merge-option=--no-score.",
)
def slurm_script(
    evaluate_args: tuple[str, ...],
    out: Path,
    shards: int,
    scripts: Path | None,
    job_name: str,
    partition: str | None,
    time_limit: str,
    cpus_per_shard: int,
    gpus_per_shard: int,
    mem: str | None,
    setup: tuple[str, ...],
    spbench_command: str,
    merge_args: tuple[str, ...],
) -> None:
    """Write OUT/slurm/{evaluate.sbatch,merge.sbatch,submit.sh} for `spbench evaluate EVALUATE_ARGS`.

    EVALUATE_ARGS are MODEL and the options of `spbench evaluate` (without --out
    and --shard). Array task i runs `spbench evaluate … --shard i/N --out OUT/shards/i`;
    the merge job runs after all of them succeeded. Submit with `OUT/slurm/submit.sh`.
    """
    job = SlurmJob(
        evaluate_args=tuple(evaluate_args),
        out=out.resolve(),
        shards=shards,
        job_name=job_name,
        partition=partition,
        time=time_limit,
        cpus_per_shard=cpus_per_shard,
        gpus_per_shard=gpus_per_shard,
        mem=mem,
        setup=tuple(setup),
        spbench=spbench_command,
        merge_args=tuple(merge_args),
    )
    for path in write_slurm_scripts(job, scripts):
        click.echo(f"wrote {path}")
    click.echo(f"submit: {(scripts or out / 'slurm') / 'submit.sh'}")
