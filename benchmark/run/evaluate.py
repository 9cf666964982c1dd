""":func:`evaluate`: one model on a samples table, from the plan to ``predictions.parquet`` and run.json.

It checks the inputs and the spec, locks the output folder, fixes the plan
(:mod:`spbench.run.plan`), prepares or resumes the folder
(:mod:`spbench.run.chunks`; every file it writes is listed first, see
:mod:`spbench.run.files`), runs the phases in the model process
(:mod:`spbench.run.batches`), then assembles the final table from the chunk
files and writes ``truth.csv`` and ``run.json`` (:mod:`spbench.run.provenance`).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from spbench.data.image_cache import cache_root
from spbench.errors import InvalidInputError, OutputExistsError, PluginError
from spbench.io import check_writable_dir, write_json_atomic, write_table_atomic
from spbench.plugin import vocabulary_problem
from spbench.run.batches import DEFAULT_FIT_TIMEOUT, _attach_image_cache, _run_batches, _run_fit, _run_latency, focus_of
from spbench.run.chunks import (
    _prepare,
    chunk_files,
    finished_chunks,
    lock_output,
    read_chunks,
)
from spbench.run.files import CHUNK_DIR, LOCK_FILE, SECRET_FILE, RunFiles
from spbench.run.inputs import OpaqueInputs
from spbench.run.plan import (
    PLAN_VERSION,
    _read_json,
    chunk_bounds,
    draw_secret,
    ids_hash,
    plan_fingerprint,
    samples_problems,
    secret_ids,
    secret_order,
    shard_bounds,
    work_order,
)
from spbench.run.process import DEFAULT_LOAD_TIMEOUT, MODEL_CACHES, ModelProcess
from spbench.run.provenance import environment_info, git_commit
from spbench.run.registry import _normalise_spec, check_spec
from spbench.run.sandbox import INPUTS_MOUNT, SandboxLimits, limits_from_environment, sandbox_status
from spbench.tables.predictions import PREDICTIONS_FILE, write_predictions
from spbench.version import __version__ as spbench_version
from spbench.vocabulary import default_vocabulary
from spbench.wording import option

if TYPE_CHECKING:
    import pandas as pd

    from spbench.vocabulary import Vocabulary


@dataclass(frozen=True)
class RunResult:
    """Where a finished run's files are and what it did."""

    out: Path
    predictions: Path
    run_json: Path
    n_samples: int
    chunks_resumed: int
    chunks_computed: int
    wall_time_s: float
    predict_time_s: float
    latency: Path | None = None
    truth: Path | None = None
    #: with ``force``: the files in the folder that spbench did not write, so it kept them
    kept: tuple[str, ...] = ()
    #: with ``force``: the one line that says what was kept (None: nothing to say)
    force_note: str | None = None


def evaluate(
    spec: str,
    samples: pd.DataFrame,
    out: str | Path,
    *,
    vocabulary: Vocabulary | None = None,
    splits: Sequence[str] = ("val", "test"),
    batch_size: int = 32,
    timeout: float | None = 300.0,
    load_timeout: float | None = DEFAULT_LOAD_TIMEOUT,
    fit_timeout: float | None = DEFAULT_FIT_TIMEOUT,
    allow_network: bool = False,
    shard: tuple[int, int] | None = None,
    force: bool = False,
    model_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
    fit: bool = True,
    latency_samples: int = 50,
    latency_warmup: int = 5,
    latency_threads: int = 1,
    split_hash: str | None = None,
    dataset: dict[str, Any] | None = None,
    progress: bool = True,
    check_files: bool = True,
    image_cache: bool = True,
    image_cache_root: str | Path | None = None,
    limits: SandboxLimits | dict[str, Any] | Sequence[str] | None = None,
) -> RunResult:
    """Run the model ``spec`` on ``splits`` of ``samples`` and write its predictions under ``out``.

    ``timeout`` is seconds per batch, ``load_timeout`` for importing and
    constructing the model, ``fit_timeout`` for ``fit(train, val)`` (None: no
    limit).  The run holds a lock on ``out`` (a second run into the same folder
    is refused) and every chunk file records the plan's fingerprint (resume
    refuses chunks of another plan).  The model process gets no labels: the
    truth table is written only after the last prediction, image files reach
    it under opaque names, and it runs without the parent's argv, with a reduced
    environment and (on Linux, unless ``allow_network``) without network; what
    was in force is recorded in run.json under ``isolation``.  ``latency_samples`` = 0
    skips the latency measurement.  ``force`` starts over: it removes only the
    files an earlier run listed in ``OUT/.spbench-files.json`` (a person's
    files stay; :attr:`RunResult.kept` and ``force_note`` name them).
    The model process runs in the bubblewrap sandbox of :mod:`spbench.run.sandbox` where the
    machine has one (run.json ``sandbox``; else ``{"kind": "none", "reason": ...}``, one line on
    stderr); ``limits`` caps it (:class:`~spbench.run.sandbox.SandboxLimits`, or ``KEY=VALUE``
    texts; None: ``$SPBENCH_LIMITS``, e.g. ``memory=8G,processes=64``, else the defaults).  It
    sees the batches in an order and under ids drawn from a secret kept in ``OUT``, and fresh
    copies of the images only; the table is written in the work order as before.
    ``image_cache`` decodes the images once into a cache
    (:mod:`spbench.data.image_cache`, under ``image_cache_root`` or
    ``$SPBENCH_CACHE``) that the model process slices per batch; the predictions
    are identical either way.  Raises PluginError subclasses when the model
    fails (finished chunks are kept; the same call resumes), InvalidPredictionsError
    when it breaks the output contract, InvalidInputError for a bad samples table.
    """
    started = time.perf_counter()
    started_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    vocab = vocabulary or default_vocabulary()
    out = Path(out)
    splits = tuple(dict.fromkeys(splits))
    if batch_size < 1:
        raise InvalidInputError(f"{option('batch_size')} {batch_size}: expected a positive integer")
    problems = samples_problems(samples, splits, check_files=check_files)
    if problems:
        raise InvalidInputError(problems)
    spec = _normalise_spec(spec)
    check_spec(spec)  # a typo in the spec must not leave a plan.json behind
    model_kwargs = dict(model_kwargs or {})
    check_writable_dir(out)
    with lock_output(out):
        return _evaluate_locked(
            spec,
            samples,
            out,
            vocab=vocab,
            splits=splits,
            batch_size=batch_size,
            timeout=timeout,
            load_timeout=load_timeout,
            fit_timeout=fit_timeout,
            allow_network=allow_network,
            shard=shard,
            force=force,
            model_kwargs=model_kwargs,
            seed=seed,
            fit=fit,
            latency_samples=latency_samples,
            latency_warmup=latency_warmup,
            latency_threads=latency_threads,
            split_hash=split_hash,
            dataset=dataset,
            progress=progress,
            image_cache=image_cache,
            image_cache_root=image_cache_root,
            limits=limits,
            started=started,
            started_at=started_at,
        )


def _evaluate_locked(
    spec: str,
    samples: pd.DataFrame,
    out: Path,
    *,
    vocab: Vocabulary,
    splits: tuple[str, ...],
    batch_size: int,
    timeout: float | None,
    load_timeout: float | None,
    fit_timeout: float | None,
    allow_network: bool,
    shard: tuple[int, int] | None,
    force: bool,
    model_kwargs: dict[str, Any],
    seed: int,
    fit: bool,
    latency_samples: int,
    latency_warmup: int,
    latency_threads: int,
    split_hash: str | None,
    dataset: dict[str, Any] | None,
    progress: bool,
    image_cache: bool,
    image_cache_root: str | Path | None,
    limits: SandboxLimits | dict[str, Any] | Sequence[str] | None,
    started: float,
    started_at: str,
) -> RunResult:
    """:func:`evaluate` once the output folder is locked."""
    full = work_order(samples, splits)
    start, stop = shard_bounds(len(full), shard)
    work = full.iloc[start:stop].reset_index(drop=True)
    work_ids = work["sample_id"].astype(str).tolist()
    # The run's secret (kept in OUT, outside the model's view): the order of the batches and the ids
    # the model sees are drawn from it, so neither the shipped split files nor the sorted work order
    # tell the model which sample it is looking at.  A resumed run reads it back.
    secret_path = out / SECRET_FILE
    secret = None if force else _read_secret(secret_path)
    secret = secret or draw_secret()
    order = secret_order(secret, work_ids)  # run position p holds work row order[p]
    run_work = work.iloc[order].reset_index(drop=True)
    ids = [work_ids[i] for i in order]  # real ids in the run's order: the chunk files' rows
    facing_of = dict(zip(work_ids, secret_ids(secret, work_ids, "q")))
    facing = [facing_of[i] for i in ids]  # what the model sees instead of ids
    chunks = chunk_bounds(len(ids), batch_size)
    plan = {
        "plan_version": PLAN_VERSION,
        "spec": spec,
        "model_kwargs": model_kwargs,
        "vocabulary": vocab.name,
        "splits": list(splits),
        "batch_size": batch_size,
        "shard": list(shard) if shard else None,
        "seed": seed,
        "fit": fit,
        "split_hash": split_hash,
        "n_samples": len(ids),
        "sample_ids_hash": ids_hash(work_ids),  # the work order, as the final table
        "all_sample_ids_hash": ids_hash(full["sample_id"].astype(str)),
        "toolkit_version": spbench_version,
    }
    # (The secret stays out of the plan: a chunk file of another secret holds other samples in its rows,
    # which finished_chunks sees and recomputes; --force draws a new secret for the same plan.)
    if shard is not None:
        # Lets `merge` name every missing or doubled sample.
        plan["all_sample_ids"] = full["sample_id"].astype(str).tolist()
    files = RunFiles(out)
    resumed, cleared = _prepare(out, plan, force=force, files=files)
    if _read_secret(secret_path) != secret:
        _write_secret(secret_path, secret)
    fingerprint = plan_fingerprint(plan)

    done = finished_chunks(out, chunks, ids, plan=plan)
    todo = [k for k in range(len(chunks)) if k not in done]
    latency_path = out / "latency.json"
    need_latency = latency_samples > 0 and not latency_path.is_file()

    # The truth table is written only after the last prediction (below): never while a model runs.
    (out / "truth.csv").unlink(missing_ok=True)
    sandbox = sandbox_status()
    sandboxed = sandbox["kind"] == "bubblewrap"
    inputs = OpaqueInputs(out, files, visible=INPUTS_MOUNT if sandboxed else None)
    inputs.clear()  # copies of a run that was killed

    use_depth_col = "depth" in work.columns
    predict_time = load_time = fit_time = batch_phase = 0.0
    batch_cpu: dict[str, Any] = {}
    # Versions, machine and git state (subprocesses) are gathered while the model runs.
    background = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spbench-env")
    spec_path = spec.rsplit(":", 1)[0]
    env_future = background.submit(
        lambda: (
            environment_info(),
            {
                "toolkit": git_commit(Path(__file__).parent),
                "plugin": git_commit(spec_path) if Path(spec_path).exists() else None,
                "cwd": git_commit(Path.cwd()),
            },
        )
    )
    background.shutdown(wait=False)
    cache_info: dict[str, Any] = {"used": False, "reason": "disabled" if not image_cache else "no batches to compute"}
    metadata: dict[str, Any] = {}
    child_env: dict[str, Any] = {}
    proc = None
    try:
        if todo or need_latency:
            if not sandboxed:
                sys.stderr.write(f"spbench: the model runs unsandboxed: {sandbox.get('reason')}\n")
            proc = ModelProcess(
                spec,
                model_kwargs,
                seed=seed,
                load_timeout=load_timeout,
                network=allow_network,
                limits=SandboxLimits.parse(limits if limits else limits_from_environment()),
                inputs=inputs.prepare(),
                protected=_protected_places(out, work, image_cache_root),
            )
            metadata, child_env, sandbox = proc.metadata, proc.environment, proc.sandbox
            # Kept for run.json even if the process is killed before run.json is written.
            write_json_atomic(out / "model.json", {"metadata": metadata, "environment": child_env})
            name = metadata.get("name", spec)
            problem = vocabulary_problem(metadata.get("vocabulary"), vocab, model=name, fits=fit and proc.trainable)
            if problem:
                raise PluginError(problem)
            if metadata.get("uses_depth") and not use_depth_col:
                raise PluginError(f"model {name!r} declares uses_depth but the samples have no 'depth' column")
            if fit and proc.trainable:
                fit_time = _run_fit(proc, samples, vocab, name, timeout=fit_timeout, inputs=inputs, secret=secret)
            if todo and image_cache:
                cache_info = _attach_image_cache(
                    proc,
                    work,
                    metadata.get("input_resolution"),
                    order=order,
                    root=image_cache_root,
                    progress=progress,
                    timeout=timeout,
                    inputs=inputs,
                )
            phase_start = time.perf_counter()
            predict_time, load_time, batch_cpu = _run_batches(
                proc,
                run_work,
                chunks,
                todo,
                out,
                vocab=vocab,
                name=name,
                timeout=timeout,
                use_depth=bool(metadata.get("uses_depth")) and use_depth_col,
                progress=progress,
                done_count=sum(chunks[k][1] - chunks[k][0] for k in done),
                tqdm=tqdm,
                cached=bool(cache_info.get("used")),
                ids=ids,
                facing_ids=facing,
                fingerprint=fingerprint,
                inputs=inputs,
                files=files,
            )
            batch_phase = time.perf_counter() - phase_start
            if need_latency:
                # In the run's secret order: which samples are timed, and in what order, says nothing
                # about the work order (the split files list it), so nothing joins a timed image to a label.
                _run_latency(
                    proc,
                    run_work,
                    latency_path,
                    name=name,
                    timeout=timeout,
                    n=latency_samples,
                    warmup=latency_warmup,
                    threads=latency_threads,
                    use_depth=bool(metadata.get("uses_depth")) and use_depth_col,
                    facing_ids=facing,
                    inputs=inputs,
                )
    finally:
        if proc is not None:
            proc.close()
        inputs.clear()

    # Assemble the final table from the chunks, in plan order.
    predictions = read_chunks(out, len(chunks), vocab)
    if predictions.sample_ids.tolist() != ids:
        raise OutputExistsError(
            f"{out / CHUNK_DIR}: the chunks hold other samples than the plan; pass {option('force')}"
        )
    predictions = predictions.take(np.argsort(order))  # back to the work order (val, test; by sample id)
    ids = work_ids
    predictions_path = write_predictions(out / PREDICTIONS_FILE, predictions, vocab)
    truth_path = None
    if "grasp_type" in work.columns and "object_type" in work.columns:
        truth_path = write_table_atomic(out / "truth.csv", work[["sample_id", "split", "object_type", "grasp_type"]])

    env_info, git_info = env_future.result()
    wall = time.perf_counter() - started
    old_run = _read_json(out / "run.json")
    if not metadata:
        saved = _read_json(out / "model.json")
        metadata = saved.get("metadata") or old_run.get("model", {})
        child_env = saved.get("environment") or child_env
    run = {
        "model": metadata,
        "spec": spec,
        "model_kwargs": model_kwargs,
        "vocabulary": vocab.name,
        "dataset": dataset or {},
        "focus": focus_of(work),
        "split_hash": split_hash,
        "splits": list(splits),
        "n_samples": len(ids),
        "n_samples_per_split": {s: int((work["split"] == s).sum()) for s in splits},
        "shard": {"index": shard[0], "count": shard[1], "start": start, "stop": stop} if shard else None,
        "batch_size": batch_size,
        "timeout_s": timeout,
        "seeds": {
            "seed": seed,
            "python_random": seed,
            "numpy_global": seed % 2**32,
            "torch": seed if child_env.get("torch") else None,
        },
        "fit": fit,
        "latency": {
            "file": "latency.json" if latency_path.is_file() else None,
            "source": metadata.get("latency_source", "measured"),
            "samples": latency_samples,
            "warmup": latency_warmup,
            "threads": latency_threads,
        },
        "started_at": old_run.get("started_at", started_at) if resumed else started_at,
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_time_s": wall,
        "total_wall_time_s": wall + (old_run.get("total_wall_time_s", 0.0) if resumed else 0.0),
        "predict_time_s": predict_time,
        # first batch sent -> last chunk written; minus predict_time_s = the runner's own cost
        "batch_phase_s": batch_phase,
        # preparing the batches' images in the child (cache slice or decoding), overlapped with predict
        "image_load_time_s": load_time,
        # CPU seconds of the batch phase: the runner's loop, the model process, inside predict (_run_batches)
        "batch_phase_cpu": batch_cpu,
        "image_cache": cache_info,
        "sandbox": sandbox if proc is not None else old_run.get("sandbox", sandbox),
        "network": _network_of(child_env, allow_network),
        "isolation": {
            **child_env.get("isolation", {}),
            **inputs.info(),
            "truth": "written after the last prediction",
            "lock": LOCK_FILE,
            "plan_fingerprint": fingerprint,
            "load_timeout_s": load_timeout,
            "fit_timeout_s": fit_timeout,
            "batch_timeout_s": timeout,
        },
        "fit_time_s": fit_time,
        # how many samples raised each of the model's own flags (ModelOutput.flags), e.g. {"no_box": 3}
        "flags": predictions.flag_counts(),
        "resumed": resumed,
        # counted in batches; a chunk file holds one or more consecutive batches
        "chunks": len(chunks),
        "chunks_resumed": len(done),
        "chunks_computed": len(todo),
        "chunk_files": len(chunk_files(out)),
        "environment": {**env_info, "model_process": child_env},
        "git": git_info,
        "files": {"predictions": PREDICTIONS_FILE, "truth": "truth.csv" if truth_path else None},
    }
    run_path = write_json_atomic(out / "run.json", run)
    files.prune()  # names of temporary files since renamed, of files this run did not need
    return RunResult(
        out=out,
        predictions=predictions_path,
        run_json=run_path,
        n_samples=len(ids),
        chunks_resumed=len(done),
        chunks_computed=len(todo),
        wall_time_s=wall,
        predict_time_s=predict_time,
        latency=latency_path if latency_path.is_file() else None,
        truth=truth_path,
        kept=cleared.kept if cleared is not None else (),
        force_note=cleared.note if cleared is not None else None,
    )


def _read_secret(path: Path) -> bytes | None:
    try:
        data = path.read_bytes()
    except OSError:
        return None
    return data if len(data) == 32 else None


def _write_secret(path: Path, secret: bytes) -> None:
    """The run's secret, readable by its owner only (a model process never sees the run folder)."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as handle:
        handle.write(secret)
    os.replace(tmp, path)


def _protected_places(out: Path, work: pd.DataFrame, image_cache_root: str | Path | None) -> tuple[Path, ...]:
    """What no model option may show the model: the run folder, the image cache, the datasets and every
    other folder of spbench's cache but the models' own caches (:data:`~spbench.run.process.MODEL_CACHES`:
    checkpoints, rendered corpora, features), and the images' common folder."""
    places = [Path(out), cache_root() if image_cache_root is None else Path(image_cache_root)]
    spbench_cache = cache_root().parent
    with suppress(OSError):
        places += [p for p in spbench_cache.iterdir() if p.name not in MODEL_CACHES]
    images = work["image"].astype(str).tolist() if "image" in work.columns else []
    if images:
        with suppress(ValueError):
            places.append(Path(os.path.commonpath([os.path.abspath(p) for p in images])))
    return tuple(places)


def _network_of(child_env: dict[str, Any], allow_network: bool) -> bool:
    """Whether the model process could reach a network: what run.json's ``network`` says.  False only where
    it could not get back either: in the sandbox's namespaces, or in a network namespace entered through a
    user namespace.  A network namespace entered as root alone is no barrier (root can ``setns`` back)."""
    if allow_network:
        return True
    network = str(child_env.get("isolation", {}).get("network", "not isolated"))
    return not network.startswith(("none (network namespace of the sandbox)", "none (user and network namespace)"))
