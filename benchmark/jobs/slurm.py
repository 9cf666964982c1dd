"""SLURM job scripts for a sharded evaluation: an array job and a dependent merge job.

``spbench evaluate MODEL … --shard $SLURM_ARRAY_TASK_ID/N`` is already the
array pattern; this module only writes it down.  Array task ``i`` evaluates
shard ``i`` into ``OUT/shards/i`` (a requeued or resubmitted task resumes from
its chunk files); the merge job, started by ``--dependency=afterok`` once every
array task succeeded, joins the shards into ``OUT`` with ``spbench merge`` and
scores the result.  ``OUT`` must be on a file system every node sees.
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from spbench.errors import InvalidInputError


@dataclass(frozen=True)
class SlurmJob:
    """What the scripts run and ask for.  ``evaluate_args``: MODEL and the options of
    ``spbench evaluate`` (not ``--out``, ``--shard``); ``setup``: shell lines run first
    on the node (``module load cuda``, ``source venv/bin/activate``)."""

    evaluate_args: tuple[str, ...]
    out: Path
    shards: int
    workdir: Path = field(default_factory=Path.cwd)
    job_name: str = "spbench"
    partition: str | None = None
    time: str = "04:00:00"
    cpus_per_shard: int = 4
    gpus_per_shard: int = 0
    mem: str | None = None
    setup: tuple[str, ...] = ()
    spbench: str = "spbench"  # the command on the nodes, e.g. "python -m spbench"
    merge_args: tuple[str, ...] = ()  # passed to spbench merge (--bootstrap, --calibrators, --no-score, …)

    def __post_init__(self) -> None:
        if self.shards < 1:
            raise InvalidInputError(f"--shards {self.shards}: expected at least 1")
        if not self.evaluate_args:
            raise InvalidInputError("slurm-script: name the MODEL to evaluate")
        for flag in ("--out", "--shard", "--executor"):
            if any(a == flag or a.startswith(flag + "=") for a in self.evaluate_args):
                raise InvalidInputError(
                    f"slurm-script: {flag} is set by the scripts; leave it out of the evaluate options"
                )


def _header(job: SlurmJob, name: str, log: str, *, cpus: int, gpus: int, extra: Sequence[str] = ()) -> list[str]:
    lines = [
        "#!/usr/bin/env bash",
        f"#SBATCH --job-name={job.job_name}-{name}",
        f"#SBATCH --output={job.out / 'slurm' / 'logs' / log}",
        f"#SBATCH --time={job.time}",
        f"#SBATCH --cpus-per-task={cpus}",
        *extra,
    ]
    if gpus:
        lines.append(f"#SBATCH --gpus-per-task={gpus}")
    if job.partition:
        lines.append(f"#SBATCH --partition={job.partition}")
    if job.mem:
        lines.append(f"#SBATCH --mem={job.mem}")
    return [*lines, "set -euo pipefail", f"cd {shlex.quote(str(job.workdir))}", *job.setup]


def shard_dir(job: SlurmJob, i: int | str) -> str:
    return f"{job.out}/shards/{i}"


def slurm_scripts(job: SlurmJob) -> dict[str, str]:
    """File name -> text of ``evaluate.sbatch`` (the array), ``merge.sbatch`` and ``submit.sh``."""
    args = " ".join(shlex.quote(a) for a in job.evaluate_args)
    out = shlex.quote(str(job.out))
    evaluate = _header(
        job,
        "evaluate",
        "evaluate-%A_%a.out",
        cpus=job.cpus_per_shard,
        gpus=job.gpus_per_shard,
        extra=[f"#SBATCH --array=0-{job.shards - 1}", "#SBATCH --requeue"],
    ) + [
        f"N={job.shards}",
        "# shard i of N; a requeued task resumes from OUT/shards/i/chunks",
        f'{job.spbench} evaluate {args} --shard "${{SLURM_ARRAY_TASK_ID}}/${{N}}" '
        f'--out {out}/shards/"${{SLURM_ARRAY_TASK_ID}}" --no-score',
    ]
    shards = " ".join(shlex.quote(shard_dir(job, i)) for i in range(job.shards))
    merge_args = "".join(" " + shlex.quote(a) for a in job.merge_args)
    merge = _header(job, "merge", "merge-%j.out", cpus=1, gpus=0) + [
        "# OUT holds the shards; --force rewrites only the merged files",
        f"{job.spbench} merge {shards} --out {out} --force{merge_args}",
    ]
    submit = [
        "#!/usr/bin/env bash",
        "# Submit the evaluation array, then the merge job once every array task succeeded.",
        "set -euo pipefail",
        'here="$(cd "$(dirname "$0")" && pwd)"',
        f"mkdir -p {shlex.quote(str(job.out / 'slurm' / 'logs'))}",
        'array=$(sbatch --parsable "$here/evaluate.sbatch")',
        'merge=$(sbatch --parsable --dependency=afterok:"${array%%;*}" "$here/merge.sbatch")',
        'echo "evaluation array ${array}, merge ${merge} (after the array succeeds)"',
    ]
    return {
        name: "\n".join(lines) + "\n"
        for name, lines in (("evaluate.sbatch", evaluate), ("merge.sbatch", merge), ("submit.sh", submit))
    }


def write_slurm_scripts(job: SlurmJob, folder: Path | None = None) -> list[Path]:
    """Write :func:`slurm_scripts` into ``folder`` (default ``OUT/slurm``); return the paths."""
    folder = Path(folder) if folder is not None else job.out / "slurm"
    (folder / "logs").mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in slurm_scripts(job).items():
        path = folder / name
        path.write_text(text)
        path.chmod(0o755)
        paths.append(path)
    return paths
