"""Where the work runs: here (``--executor local``) or on a Ray cluster (``--executor ray[:ADDRESS]``).

Nothing here schedules anything itself: Ray does.  This module only cuts the
existing work into Ray tasks, so that the files written are the ones the local
executor writes, byte for byte:

- **generation**: each GraspSynth chunk (48 samples) is one task running the
  same ``_chunk_job`` the local process pool runs; images land in the output
  folder from the worker, the chunk's part file is written by the driver.
  A rerun skips every chunk whose part file and image hashes check out.
- **evaluation**: shard ``i`` of ``n`` is one task running the ordinary
  command ``spbench evaluate … --shard i/n --out OUT/shards/i --no-score``
  in a child process (the runner's model-process isolation, chunk files and
  resume are untouched), with the resources ``--cpus-per-shard`` and
  ``--gpus-per-shard``; the driver then joins the shards with
  :func:`spbench.run.merge_shards` into ``OUT`` and scores it.
- **pipeline**: the model × seed runs are tasks that depend on the data task;
  the HGN scoring tasks depend on their two runs; the submissions and the site
  are made on the driver after every task finished.

Every worker must see the output folder under the same path (a shared file
system: NFS, Lustre, a cloud file store mounted alike on every node) and the
driver's working directory (relative paths in the arguments are resolved
there).  A task killed with its worker (node lost, OOM, ``kill -9``) is retried
by Ray (``max_retries``); the retried shard resumes from its chunk files.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from spbench.data.graspsynth import GenerationConfig, ensure_generated, generate
from spbench.errors import InvalidInputError, PluginError
from spbench.run import merge_shards
from spbench.run.files import RunFiles, clear_run

#: Ray retries a task whose worker died this many times (application errors are not retried).
MAX_RETRIES = 3
INSTALL_HINT = "pip install 'spbench[ray]'"


@dataclass(frozen=True)
class ExecutorSpec:
    """``local``, or ``ray`` with an optional cluster address (``ray:auto``, ``ray:10.0.0.1:6379``)."""

    kind: str = "local"
    address: str | None = None

    @property
    def is_local(self) -> bool:
        return self.kind == "local"

    def __str__(self) -> str:
        return self.kind if self.address is None else f"{self.kind}:{self.address}"


def parse_executor(text: str | None) -> ExecutorSpec:
    """``"local"`` / ``"ray"`` / ``"ray:ADDRESS"`` -> :class:`ExecutorSpec`; a one-line error otherwise."""
    text = (text or "local").strip()
    kind, _, address = text.partition(":")
    if kind == "local" and not address:
        return ExecutorSpec()
    if kind == "ray":
        return ExecutorSpec("ray", address or None)
    raise InvalidInputError(f"--executor {text!r}: expected local, ray or ray:ADDRESS (e.g. ray:auto)")


def import_ray() -> ModuleType:
    """The ``ray`` module, or a one-line error naming the extra to install.

    Imported here and not at the top: Ray is an optional extra (``spbench[ray]``,
    ~80 MB) and importing it costs seconds, which every local command would pay.
    """
    try:
        import ray  # lazy: the ray extra (spbench[ray]); only --executor ray needs it
    except ImportError:
        raise InvalidInputError(f"--executor ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def worker_env() -> dict[str, str]:
    """Environment variables every task gets: the driver's ``PYTHONPATH`` (workers import the spbench
    installed in the same environment, an editable install included) and the data cache location."""
    env = {"PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    for key in ("SPBENCH_CACHE", "SPBENCH_QUIET", "TQDM_DISABLE"):
        if key in os.environ:
            env[key] = os.environ[key]
    return env


@contextlib.contextmanager
def ray_session(spec: ExecutorSpec) -> Iterator[ModuleType]:
    """Connect to (or start) the Ray cluster of ``spec``; disconnect at the end if we connected.

    A session already open in this process (``ray.init`` by the caller, a test) is used as it is.
    """
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    ray.init(address=spec.address, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": worker_env()})
    try:
        yield ray
    finally:
        ray.shutdown()


def _options(**resources: float | None) -> dict[str, Any]:
    return {
        "max_retries": MAX_RETRIES,
        "retry_exceptions": False,
        "runtime_env": {"env_vars": worker_env()},
        **{k: v for k, v in resources.items() if v is not None},
    }


def _as_completed(ray: ModuleType, refs: Sequence[object]) -> Iterator[tuple[int, object]]:
    """``(position, result)`` of each task in ``refs`` as it finishes; task errors re-raised as one line."""
    position = {ref: k for k, ref in enumerate(refs)}
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            try:
                yield position[ref], ray.get(ref)
            except ray.exceptions.RayTaskError as err:
                cause = err.as_instanceof_cause()
                if isinstance(cause, PluginError):
                    raise PluginError(cause.problems) from None
                raise
            except ray.exceptions.RayError as err:  # the worker or node died once more than retried
                raise PluginError(
                    f"task {position[ref]} of {len(refs)} failed on the Ray cluster after "
                    f"{MAX_RETRIES} retries: {type(err).__name__}: {str(err).strip()[:300]}; "
                    "rerun the same command to resume from the finished files"
                ) from None


# --------------------------------------------------------------------------- generation


class RayChunkMap:
    """What :func:`spbench.data.graspsynth.generate` takes as ``executor``: runs ``fn(job)`` for
    every job as one Ray task (``cpus`` each) and yields ``(position, result)`` as they finish."""

    def __init__(self, ray: ModuleType, cpus: float = 1) -> None:
        self.ray, self.cpus = ray, cpus

    def map_unordered(self, fn: Callable[[Any], object], jobs: Sequence[object]) -> Iterator[tuple[int, object]]:
        task = self.ray.remote(fn).options(**_options(num_cpus=self.cpus))
        return _as_completed(self.ray, [task.remote(job) for job in jobs])


def generate_on_ray(
    spec: ExecutorSpec,
    out_dir: str | Path,
    config: GenerationConfig | None,
    *,
    progress: bool = True,
    force: bool = False,
) -> Path:
    """:func:`~spbench.data.graspsynth.generate` with every chunk a Ray task."""
    with ray_session(spec) as ray:
        return generate(out_dir, config, progress=progress, force=force, executor=RayChunkMap(ray))


# --------------------------------------------------------------------------- commands as tasks


def _die_with_parent() -> None:
    """In the command's process: SIGKILL when the Ray worker that started it dies, so that a
    killed worker leaves no run holding its folder's lock while Ray retries the task."""
    if sys.platform.startswith("linux"):
        import ctypes  # lazy: a Python built without _ctypes runs everything else

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def run_command(args: Sequence[str], cwd: str, *_after: object) -> str:
    """Run ``spbench ARGS`` (``python -m spbench``) in ``cwd``; return its output.

    The body of every evaluation and pipeline task.  ``_after`` are the results of
    the tasks this one waits for (Ray passes them once they are done).
    """
    proc = subprocess.run(
        [sys.executable, "-m", "spbench", *args],
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_die_with_parent,
    )
    if proc.returncode != 0:
        tail = "\n".join(proc.stdout.strip().splitlines()[-15:])
        raise PluginError(f"`spbench {' '.join(args[:2])} …` failed on a Ray worker (exit {proc.returncode}):\n{tail}")
    return proc.stdout


def resource_note(available: dict[str, float], *, cpus: float, gpus: float) -> str | None:
    """A warning when no node of the cluster has what one shard declares (Ray then waits, e.g. for an
    autoscaler to add a GPU node, instead of failing)."""
    for name, need in (("CPU", cpus), ("GPU", gpus)):
        if need and available.get(name, 0) < need:
            return (
                f"note: each shard asks for {need:g} {name}(s) but the Ray cluster has "
                f"{available.get(name, 0):g} now; the shards wait until it has them"
            )
    return None


def evaluate_on_ray(
    spec: ExecutorSpec,
    args: Sequence[str],
    out: Path,
    *,
    shards: int,
    cpus_per_shard: float = 1,
    gpus_per_shard: float = 0,
    force: bool = False,
    echo: Callable[[str], None] = print,
) -> list[Path]:
    """Evaluate ``shards`` shards of ``spbench evaluate ARGS`` as Ray tasks into ``out/shards/i``,
    then merge them into ``out`` (``predictions.parquet``, ``truth.csv``, ``latency.json``, ``run.json``).

    ``force`` discards earlier shard runs; otherwise a rerun resumes every shard
    from its chunk files.  Returns the shard folders.
    """
    if shards < 1:
        raise InvalidInputError(f"--shards {shards}: expected at least 1")
    out = Path(out).resolve()
    root = out / "shards"
    if force and root.is_dir() and not root.is_symlink():
        # each shard is a run folder: remove what spbench wrote there (its list of files), keep the rest
        for shard in sorted(p for p in root.iterdir() if p.is_dir() and not p.is_symlink()):
            note = clear_run(shard, RunFiles(shard)).note
            if note:
                echo(f"note: {shard.name}: {note}")
    dirs = [root / str(i) for i in range(shards)]
    with ray_session(spec) as ray:
        note = resource_note(ray.cluster_resources(), cpus=cpus_per_shard, gpus=gpus_per_shard)
        if note:
            echo(note)
        task = ray.remote(run_command).options(**_options(num_cpus=cpus_per_shard, num_gpus=gpus_per_shard or None))
        refs = [
            task.remote(
                [*args, "--shard", f"{i}/{shards}", "--out", str(d), "--no-score", *(["--force"] if force else [])],
                os.getcwd(),
            )
            for i, d in enumerate(dirs)
        ]
        for k, _ in _as_completed(ray, refs):
            echo(f"shard {k}/{shards} finished: {dirs[k]}")
    merge_shards(dirs, out, force=True)  # out holds the shards: the merged files are derived, rewritten
    return dirs


# --------------------------------------------------------------------------- pipeline


def _ensure_data(size: str, seed: int) -> str:
    return str(ensure_generated(size, seed=seed, progress=False))


def run_pipeline_tasks(
    spec: ExecutorSpec,
    *,
    data: tuple[str, int],
    evaluations: dict[str, list[str]],
    scorings: dict[str, tuple[list[str], Sequence[str]]],
    echo: Callable[[str], None] = print,
) -> str:
    """The pipeline's task graph: data → ``evaluations`` (name -> evaluate args) → ``scorings``
    (name -> (score args, names of the evaluations it needs)).  Returns the data folder."""
    cwd = os.getcwd()
    with ray_session(spec) as ray:
        data_ref = ray.remote(_ensure_data).options(**_options(num_cpus=1)).remote(*data)
        command = ray.remote(run_command)
        refs = {
            name: command.options(**_options(num_cpus=1)).remote(["evaluate", *args], cwd, data_ref)
            for name, args in evaluations.items()
        }
        score_refs = {
            name: command.options(**_options(num_cpus=1)).remote(["score", *args], cwd, *[refs[n] for n in needs])
            for name, (args, needs) in scorings.items()
        }
        names = [*refs, *score_refs]
        for k, _ in _as_completed(ray, [*refs.values(), *score_refs.values()]):
            echo(f"      {names[k]}: done")
        data_dir: str = ray.get(data_ref)  # _ensure_data's result
        return data_dir
