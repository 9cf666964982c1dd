"""The evaluation runner: a model plugin, a samples table -> a predictions table.

What it guarantees:

- **Isolation.**  The model runs in a child process (multiprocessing
  ``spawn``) that loads the plugin from its spec.  It receives the list of
  batches to compute in one message and makes them itself (slices of the
  decoded-image cache, or decoded files); each batch's output streams back as
  one small message, which is also the heartbeat of the per-batch timeout.  An
  exception in the model comes back with the model's own traceback and the
  failing batch's sample ids; a batch that takes longer than ``timeout``
  seconds stops the child.
- **Validation.**  Every batch is checked against PROTOCOL §3 in the parent
  (:func:`benchmark.predictions.validate_output`) before it is kept; the
  batches of a chunk are checked in one vectorised pass, and an error names
  the first failing batch and its samples (:func:`validate_block`).
- **Resumability.**  Predictions are written as atomic chunk files
  ``OUT/chunks/chunk-00012-00040.arrow`` (Arrow IPC, batches 12 to 40, temp
  file + rename; ``chunk-00012.arrow`` for one batch), each holding the
  consecutive batches finished within about :data:`FLUSH_SECONDS`, and
  ``OUT/plan.json`` fixes what the run is.  A failing, hanging or dying model
  loses no finished batch (they are written before the error is raised); a
  ``kill -9`` of the runner loses at most the last ~:data:`FLUSH_SECONDS`.
  The same call continues with the batches no chunk file holds; the final
  table equals an uninterrupted run's.  ``force=True`` starts over.
- **Sharding.**  ``shard=(i, n)`` evaluates the i-th of n contiguous slices
  (0-based) of the deterministic work order; :func:`merge_shards` joins them
  and checks that every sample appears exactly once.

Outputs in ``OUT``: ``predictions.parquet`` (the scoring core's table),
``truth.csv`` (when the samples carry labels), ``latency.json`` (measured
batch-1 latency, see :mod:`benchmark.latency_measure`) and ``run.json``
(model metadata, versions, machine, git commit, seeds, split hash, wall time).

The samples table (a DataFrame) has columns ``sample_id``, ``split``
(``train``/``val``/``test``), ``image`` (path to an RGB image), ``gaze_x``,
``gaze_y`` (normalised, in [0, 1]), optionally ``depth`` (``.npy`` in metres
or a 16-bit PNG in millimetres), ``object_type`` and ``grasp_type``.  Only
pixels and gaze reach the model (PROTOCOL §3): the sample ids it sees are
opaque (``q000012`` = row 12 of the work order, see :func:`model_ids`), because
real ids may name the object (``gs1-apple-0003``); the runner maps them back.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import random
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmark.errors import (
    InvalidInputError,
    OutputExistsError,
    PluginError,
    SpbenchError,
    describe_ids,
)
from benchmark.image_cache import decode_image
from benchmark.predictions import FLAG_PREFIX

#: Canonical order of splits in the work list.
SPLIT_ORDER = ("val", "test", "train")
#: Columns a samples table must have.
SAMPLE_COLUMNS = ("sample_id", "split", "image", "gaze_x", "gaze_y")
PLAN_VERSION = 1
CHUNK_DIR = "chunks"
PREDICTIONS_FILE = "predictions.parquet"
#: Without the image cache: batches the model process decodes ahead (in a loader thread)
#: of the one the model predicts.
PREFETCH = 3
#: Validated batches are written as one chunk file once they cover about this many seconds
#: of the model's work (a ``kill -9`` loses at most that), ...
FLUSH_SECONDS = 0.5
#: ... or this many batches, whichever comes first.
FLUSH_BATCHES = 256
#: When no batch output is waiting, the runner sleeps this long before it waits for one, so
#: that it wakes up once for several batches of a fast model (see :func:`_run_batches`).
COALESCE_SECONDS = 0.05
#: Threads decoding images in the model process (overlapping with predict).
DECODE_THREADS = min(4, os.cpu_count() or 1)
#: Seconds the model may take to import and construct unless told otherwise (``--load-timeout``).
DEFAULT_LOAD_TIMEOUT = 900.0
#: Seconds ``fit(train, val)`` may take unless told otherwise (``--fit-timeout``).
DEFAULT_FIT_TIMEOUT = 3600.0
#: Files a run writes in its output directory (``force`` removes exactly these).
RUN_FILES = ("plan.json", "model.json", PREDICTIONS_FILE, "truth.csv", "latency.json", "run.json")
#: The lock a run holds on its output directory for its whole lifetime (fcntl, see :func:`lock_output`).
LOCK_FILE = ".spbench.lock"
#: Where the model process finds its input files, under names that say nothing (see :class:`OpaqueInputs`).
INPUTS_DIR = ".model-inputs"
#: Arrow schema metadata key of a chunk file: the fingerprint of the plan that wrote it.
CHUNK_PLAN_KEY = b"spbench_plan"
#: Environment variables the model process keeps (names, or prefixes ending in "_"); every other one
#: of the parent's (tokens, paths of the user's shell, ...) is withheld.
CHILD_ENV_KEEP = (
    "PATH",
    "HOME",
    "USER",
    "LOGNAME",
    "LANG",
    "LANGUAGE",
    "TZ",
    "TERM",
    "TMPDIR",
    "TEMP",
    "TMP",
    "SHELL",
    "PWD",
    "VIRTUAL_ENV",
    "CONDA_PREFIX",
    "LD_LIBRARY_PATH",
    "PYTHONPATH",
    "PYTHONHASHSEED",
    "PYTHONUTF8",
    "PYTHONDONTWRITEBYTECODE",
    "MPLBACKEND",
    "MPLCONFIGDIR",
    "XDG_CACHE_HOME",
    "LC_",
    "OMP_",
    "MKL_",
    "OPENBLAS_",
    "KMP_",
    "CUDA_",
    "NVIDIA_",
    "CUBLAS_",
    "CUDNN_",
    "NCCL_",
    "TORCH_",
    "HF_",
    "TRANSFORMERS_",
    "TIMM_",
    "YOLO_",
    "ULTRALYTICS_",
    "SPBENCH_",
    "TQDM_",
    "COVERAGE_",
    "COV_CORE_",
)


class PluginTimeoutError(PluginError):
    """The model did not answer a batch within the per-batch timeout."""


class PluginCrashError(PluginError):
    """The model raised, or its process died, while predicting."""


# --------------------------------------------------------------------------- pure helpers


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"1/4"`` -> (1, 4): shard index 0..n-1 of n.  None stays None."""
    if text is None or text == "":
        return None
    try:
        i_text, n_text = str(text).split("/")
        i, n = int(i_text), int(n_text)
    except ValueError:
        raise InvalidInputError(f"--shard {text!r}: expected 'i/n' with integers, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise InvalidInputError(f"--shard {text!r}: expected 0 <= i < n (shards are numbered from 0)")
    return i, n


def shard_bounds(n_samples: int, shard: tuple[int, int] | None) -> tuple[int, int]:
    """[start, stop) of shard ``(i, n)`` in a work list of ``n_samples``: contiguous, sizes differ by <= 1."""
    if shard is None:
        return 0, n_samples
    i, n = shard
    base, extra = divmod(n_samples, n)
    start = i * base + min(i, extra)
    return start, start + base + (1 if i < extra else 0)


def chunk_bounds(n_samples: int, batch_size: int) -> list[tuple[int, int]]:
    """[start, stop) of each batch (= chunk) over ``n_samples`` rows."""
    return [(s, min(s + batch_size, n_samples)) for s in range(0, n_samples, batch_size)]


def model_ids(n: int, offset: int = 0) -> list[str]:
    """The opaque sample ids the model sees: ``q{position:06d}`` for positions offset..offset+n-1.

    Positions are those of the run's deterministic (unsharded) work order, so a
    sample has the same model-facing id in every shard and on every resume, and
    the id says nothing about the sample (a real id may name its object type).
    """
    return [f"q{k:06d}" for k in range(offset, offset + n)]


def to_real_ids(returned, real_of: dict) -> np.ndarray:
    """Map the ids a model returned (``ModelOutput.sample_ids``) back to real sample ids.

    An id the runner never gave out is kept as it is, so that validation
    reports it as a sample that is not in the batch.
    """
    texts = np.asarray(returned).astype(str).reshape(-1)
    return np.array([real_of.get(t, t) for t in texts.tolist()], dtype=object).astype(str)


def ids_hash(ids: Sequence[str]) -> str:
    """SHA-256 of an ordered list of sample ids."""
    digest = hashlib.sha256()
    for sample_id in ids:
        digest.update(str(sample_id).encode() + b"\n")
    return digest.hexdigest()


def work_order(samples, splits: Sequence[str]):
    """Rows of ``splits``, in :data:`SPLIT_ORDER` and then by sample id: independent of row order."""
    import pandas as pd

    wanted = [s for s in SPLIT_ORDER if s in set(splits)]
    parts = [samples[samples["split"] == s].sort_values("sample_id", kind="stable") for s in wanted]
    return pd.concat(parts, ignore_index=True) if parts else samples.iloc[:0]


def samples_problems(samples, splits: Sequence[str], *, source: str = "samples", check_files: bool = True) -> list[str]:
    """Problems with a samples table for evaluating ``splits`` (empty if fine)."""
    missing = [c for c in SAMPLE_COLUMNS if c not in samples.columns]
    if missing:
        return [f"{source}: missing columns {', '.join(missing)}; expected {', '.join(SAMPLE_COLUMNS)}"]
    problems = []
    unknown = sorted(set(splits) - set(SPLIT_ORDER))
    if unknown:
        problems.append(f"{source}: unknown splits {', '.join(unknown)}; expected some of train, val, test")
    ids = samples["sample_id"].astype(str)
    dup = ids[ids.duplicated()].unique()
    if len(dup):
        problems.append(f"{source}: duplicate sample ids {describe_ids(dup)}")
    present = set(samples["split"].astype(str))
    absent = [s for s in splits if s not in present]
    if absent:
        problems.append(
            f"{source}: no samples in split(s) {', '.join(absent)}; present: {', '.join(sorted(present)) or 'none'}"
        )
    rows = samples[samples["split"].isin(list(splits))]
    gaze = rows[["gaze_x", "gaze_y"]].to_numpy(dtype=np.float64)
    bad = ~np.isfinite(gaze).all(axis=1) | (gaze < 0).any(axis=1) | (gaze > 1).any(axis=1)
    if bad.any():
        problems.append(
            f"{source}: gaze of samples {describe_ids(rows['sample_id'][bad].astype(str))} is "
            "outside [0, 1]; expected normalised (x, y)"
        )
    if check_files:
        paths = rows["image"].astype(str).to_numpy()
        exists = np.fromiter((os.path.isfile(p) for p in paths), dtype=bool, count=len(paths))
        if not exists.all():
            problems.append(
                f"{source}: image files of samples "
                f"{describe_ids(rows['sample_id'][~exists].astype(str))} not found "
                f"(first: {paths[~exists][0]})"
            )
    return problems


# One decoder for both paths (per batch and into the image cache), so the pixels are identical.
_load_image = decode_image


def load_images(paths: Sequence[str], resolution: tuple[int, int] | None = None, *, pool=None):
    """Decode RGB images to uint8 (H, W, 3); resized to ``resolution`` = (height, width) if given.

    ``pool`` (a ``concurrent.futures`` executor) decodes in parallel (Pillow releases
    the GIL while decoding).  Returns one (B, H, W, 3) array when all share a size, else a list.
    """
    if pool is not None and len(paths) > 1:
        arrays = list(pool.map(_load_image, paths, [resolution] * len(paths)))
    else:
        arrays = [_load_image(path, resolution) for path in paths]
    if arrays and all(a.shape == arrays[0].shape for a in arrays):
        return np.stack(arrays)
    return arrays


def load_depths(paths: Sequence[str]):
    """Depth maps in metres: ``.npy`` as stored, 16-bit PNG read as millimetres."""
    from PIL import Image

    arrays = []
    for path in paths:
        if str(path).endswith(".npy"):
            arrays.append(np.load(path, allow_pickle=False).astype(np.float32))
        else:
            with Image.open(path) as img:
                arrays.append(np.asarray(img, dtype=np.float32) / 1000.0)
    if arrays and all(a.shape == arrays[0].shape for a in arrays):
        return np.stack(arrays)
    return arrays


def _to_numpy(value):
    """numpy view of an array-like (torch tensors included, without importing torch); a dict (the
    flags) maps each value."""
    if value is None:
        return None
    if isinstance(value, dict):
        return {k: _to_numpy(v) for k, v in value.items()}
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value)


# --------------------------------------------------------------------------- the child process


def _die_with_parent() -> None:
    """Linux: have the kernel kill this child when the parent dies (e.g. ``kill -9``)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except Exception:  # best effort: EOF on the task pipe also stops the child
        pass


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def _format_exc() -> str:
    return traceback.format_exc().rstrip()


def _isolate_child(network: bool) -> dict:
    """What the model process does to itself before the plugin is imported; returns what run.json records.

    - its own process group, and on Linux a *child subreaper*: every process the
      model starts, even one that double-forks or calls ``setsid``, stays its
      descendant, so the parent can find and kill them all at the end
      (:meth:`ModelProcess.kill_descendants`);
    - without ``network``, on Linux, a new network namespace (only a loopback
      device that is down: nothing can be reached), through a user namespace where
      the process is not root.  Where the OS refuses, the reason is recorded.
    """
    info: dict = {"process_group": False, "subreaper": False, "network": "not isolated"}
    with suppress(OSError):
        os.setpgid(0, 0)
        info["process_group"] = True
    if not sys.platform.startswith("linux"):
        info["network"] = "not isolated: no network namespaces on this OS"
        return info
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        if libc.prctl(36, 1, 0, 0, 0) == 0:  # PR_SET_CHILD_SUBREAPER
            info["subreaper"] = True
        if network:
            info["network"] = "allowed (--allow-network)"
            return info
        clone_newnet, clone_newuser = 0x40000000, 0x10000000
        if libc.unshare(clone_newnet) == 0:
            info["network"] = "none (network namespace)"
        elif libc.unshare(clone_newuser | clone_newnet) == 0:
            info["network"] = "none (user and network namespace)"
        else:
            info["network"] = f"not isolated: unshare failed ({os.strerror(ctypes.get_errno())})"
    except OSError as exc:
        info["network"] = f"not isolated: {exc}"
    return info


def _child_main(spec: str, model_kwargs: dict, seed: int, tasks, results, network: bool = False) -> None:
    """Entry point of the model process: isolate, load, then answer tasks until told to stop."""
    _die_with_parent()
    isolation = _isolate_child(network)
    _seed_everything(seed)
    try:
        from benchmark.devices import constructor_kwargs, declared_preference, resolve_device
        from benchmark.plugin import check_model
        from benchmark.registry import load_model, load_object

        target = load_object(spec)
        device = resolve_device(declared_preference(target))  # cpu unless the model asks for cuda/auto
        model = load_model(spec, **constructor_kwargs(target, model_kwargs, device))
        metadata = check_model(model, source=f"model {spec!r}")
        _seed_everything(seed)  # the model may have imported torch
    except SpbenchError as err:
        results.send(("load_error", err.problems, type(err).__name__))
        return
    except BaseException:
        results.send(("load_error", [f"loading model {spec!r} failed:\n{_format_exc()}"], "PluginError"))
        return
    resolution = metadata.input_resolution
    from benchmark.plugin import is_trainable

    results.send(
        (
            "ready",
            metadata.model_dump(mode="json"),
            {**_child_environment(), "device": device, "isolation": isolation},
            is_trainable(model),
        )
    )

    cached = None  # the image cache's copy-on-write memmap once the parent names it
    while True:
        try:
            task = tasks.recv()
        except (EOFError, OSError):
            return
        kind = task[0]
        if kind == "stop":
            return
        if kind == "cache":
            try:
                # Copy-on-write: batches are writable views (a model may modify its input)
                # and nothing reaches the file.
                cached = np.load(task[1], mmap_mode="c", allow_pickle=False)
                if tuple(cached.shape) != tuple(task[2]):
                    raise ValueError(f"shape {cached.shape}, expected {tuple(task[2])}")
                results.send(("cache_ready", True, ""))
            except BaseException:
                cached = None
                results.send(("cache_ready", False, _format_exc()))
        elif kind == "run":
            _child_run(model, task[1], resolution, cached if task[1]["cached"] else None, results)
        elif kind == "fit":
            _, train, val = task
            try:
                start = time.perf_counter()
                model.fit(_labelled(train, resolution), _labelled(val, resolution))
                results.send(("fit_done", time.perf_counter() - start))
            except BaseException:
                results.send(("error", -1, _format_exc()))
        elif kind == "latency":
            _, rows, warmup, threads = task
            try:
                from benchmark.latency_measure import measure_latency
                from benchmark.plugin import Batch

                batches = [
                    Batch(
                        images=load_images([p], resolution),
                        focus=np.asarray([f], np.float32),
                        sample_ids=(i,),
                        depth=None if d is None else load_depths([d]),
                    )
                    for i, p, f, d in rows
                ]
                from benchmark.devices import synchronizer

                result, applied = measure_latency(
                    model, batches, warmup=warmup, threads=threads, synchronize=synchronizer(device)
                )
                results.send(("latency_done", {**result.to_dict(), "device": device}, applied))
            except BaseException:
                results.send(("error", -2, _format_exc()))


def _child_run(model, job: dict, resolution, cached, results) -> None:
    """Predict the batches of one ``run`` task in order, sending one ``result`` message per batch.

    The per-batch message is also the heartbeat the parent's per-batch timeout
    waits for.  With the image cache (``cached``) a batch's images are a view of
    the memmap, made here in no time; otherwise a loader thread decodes up to
    :data:`PREFETCH` batches ahead while the model predicts.  The first failing
    batch ends the run with an ``input_error`` or ``error`` message.
    """
    from benchmark.plugin import Batch

    ids, focus, paths, depth_paths = job["ids"], job["focus"], job["paths"], job["depth"]
    decoders = None
    if cached is not None:
        cached = np.asarray(cached)  # a plain ndarray view of the memmap: slicing it costs less

    def prepare(a: int, b: int):
        start = time.perf_counter()
        depth = load_depths(depth_paths[a:b]) if depth_paths is not None else None
        if cached is not None:
            images = cached[a:b]
        else:
            images = load_images(paths[a:b], resolution, pool=decoders)
        return Batch(
            images=images, focus=focus[a:b], sample_ids=tuple(ids[a:b]), depth=depth
        ), time.perf_counter() - start

    todo = job["todo"]
    cpu_start = time.process_time()
    loader = None
    if cached is None or depth_paths is not None:
        from concurrent.futures import ThreadPoolExecutor

        decoders = ThreadPoolExecutor(max_workers=DECODE_THREADS, thread_name_prefix="spbench-decode")
        loader = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spbench-load")
        window = [loader.submit(prepare, a, b) for _, a, b in todo[:PREFETCH]]
    try:
        for position, (k, a, b) in enumerate(todo):
            try:
                if loader is None:
                    batch, load_s = prepare(a, b)
                else:
                    batch, load_s = window[position].result()
                    window[position] = None
                    if position + PREFETCH < len(todo):
                        _, a2, b2 = todo[position + PREFETCH]
                        window.append(loader.submit(prepare, a2, b2))
            except BaseException:
                results.send(("input_error", k, _format_exc()))
                return
            try:
                start, start_cpu = time.perf_counter(), time.process_time()
                output = model.predict(batch)
                predict_s, predict_cpu = time.perf_counter() - start, time.process_time() - start_cpu
                if isinstance(output, dict):
                    output = _DictOutput(**output)
                if not hasattr(output, "probs"):
                    raise TypeError(
                        f"predict returned a {type(output).__name__}; expected "
                        "ModelOutput(probs=..., features=None, latency_ms=None)"
                    )
                payload = {
                    key: _to_numpy(getattr(output, key, None))
                    for key in ("probs", "features", "latency_ms", "sample_ids", "flags")
                }
            except BaseException:
                results.send(("error", k, _format_exc()))
                return
            del batch, output  # the model's arrays are not kept alive across batches
            results.send(
                (
                    "result",
                    k,
                    payload,
                    predict_s,
                    load_s,
                    predict_cpu,
                    time.process_time() - cpu_start,
                    time.perf_counter(),
                )
            )
    finally:
        for pool in (loader, decoders):
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)


@dataclass(frozen=True)
class _DictOutput:
    probs: object
    features: object = None
    latency_ms: object = None
    sample_ids: object = None
    flags: object = None


def _labelled(data: dict, resolution):
    from benchmark.plugin import LabelledSamples

    return LabelledSamples(
        sample_ids=tuple(data["sample_ids"]),
        image_paths=tuple(data["image_paths"]),
        focus=np.asarray(data["focus"], np.float32),
        labels=np.asarray(data["labels"], np.int64),
        grasp_types=tuple(data["grasp_types"]),
        object_types=tuple(data["object_types"]),
        input_resolution=resolution,
        extra=dict(data.get("extra") or {}),
    )


def _child_environment() -> dict:
    """What only the model process knows: accelerators of the libraries the model imported."""
    info: dict = {"torch": None, "gpus": []}
    torch = sys.modules.get("torch")
    if torch is not None:
        info["torch"] = getattr(torch, "__version__", "?")
        try:
            if torch.cuda.is_available():
                info["gpus"] = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
        except Exception:
            pass
    return info


# --------------------------------------------------------------------------- the parent side


@contextmanager
def _main_module_hidden():
    """Stop ``spawn`` from re-importing the caller's ``__main__`` in the child.

    The child needs nothing from it (the model is loaded from its spec), and a
    script without an ``if __name__ == "__main__"`` guard, ``python -c`` or
    stdin would otherwise be run again or fail to import.
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved = {k: getattr(main, k) for k in ("__file__", "__spec__") if hasattr(main, k)}
    try:
        if "__file__" in saved:
            del main.__file__
        main.__spec__ = None
        yield
    finally:
        for key, value in saved.items():
            setattr(main, key, value)
        if "__spec__" not in saved:
            del main.__spec__


def child_environment(environ: dict | None = None) -> dict:
    """The parent's environment less what the model process does not need (:data:`CHILD_ENV_KEEP`)."""
    environ = dict(os.environ if environ is None else environ)
    names = tuple(k for k in CHILD_ENV_KEEP if not k.endswith("_"))
    prefixes = tuple(k for k in CHILD_ENV_KEEP if k.endswith("_"))
    return {k: v for k, v in environ.items() if k in names or k.startswith(prefixes)}


@contextmanager
def _parent_hidden():
    """While the model process is started: the parent's argv and most of its environment are not passed on.

    ``spawn`` hands the child ``sys.argv`` (which names ``--out``, the manifest,
    ...) and ``os.environ``; both are swapped for the duration of ``start()``
    (the child is exec-ed then) and restored at once.
    """
    saved_argv, saved_env = sys.argv, dict(os.environ)
    kept = child_environment(saved_env)
    try:
        sys.argv = ["spbench-model"]
        for key in set(saved_env) - set(kept):
            del os.environ[key]
        yield {"argv": "withheld", "environment_variables": f"{len(kept)} of {len(saved_env)} passed"}
    finally:
        sys.argv = saved_argv
        for key, value in saved_env.items():
            if os.environ.get(key) != value:
                os.environ[key] = value


def _proc_children() -> dict[int, list[int]]:
    """Linux: parent pid -> child pids of every process (from /proc/PID/stat)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if len(fields) > 1 and fields[1].isdigit():
            children.setdefault(int(fields[1]), []).append(int(entry))
    return children


def descendants(pid: int) -> list[int]:
    """Every living descendant of ``pid`` (Linux; empty elsewhere)."""
    if not os.path.isdir("/proc"):
        return []
    tree, found, stack = _proc_children(), [], [pid]
    while stack:
        for child in tree.get(stack.pop(), []):
            found.append(child)
            stack.append(child)
    return found


@dataclass
class ModelProcess:
    """Handle on the child process running a model (see :func:`_child_main`).

    The child is started without the parent's argv and with a reduced
    environment (:func:`_parent_hidden`), isolates itself (:func:`_isolate_child`)
    and, with everything it started, is killed at the end (:meth:`close`).
    """

    spec: str
    model_kwargs: dict
    seed: int = 0
    load_timeout: float | None = DEFAULT_LOAD_TIMEOUT
    network: bool = False
    metadata: dict = field(default_factory=dict)
    environment: dict = field(default_factory=dict)
    trainable: bool = False
    pipe_bytes: int = 1 << 16  # capacity of the results pipe

    def __post_init__(self) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        task_recv, self._tasks = ctx.Pipe(duplex=False)
        self._results, result_send = ctx.Pipe(duplex=False)
        self._process = ctx.Process(
            target=_child_main,
            name="spbench-model",
            args=(self.spec, self.model_kwargs, self.seed, task_recv, result_send, self.network),
            daemon=True,
        )
        with _main_module_hidden(), _parent_hidden() as hidden:
            self._process.start()
        task_recv.close()
        result_send.close()
        self.pipe_bytes = _widen_pipe(self._results.fileno())
        message = self.receive(self.load_timeout, doing=f"loading model {self.spec!r}")
        if message[0] == "load_error":
            self.close()
            raise PluginError(message[1])
        _, self.metadata, self.environment, self.trainable = message
        self.environment.setdefault("isolation", {}).update(hidden)

    def send(self, *task) -> None:
        try:
            self._tasks.send(task)
        except (BrokenPipeError, OSError):
            pass  # the child died; receive() reports how

    def poll(self, wait: float | None) -> bool:
        """Whether a message (or the end of a dead child's pipe) can be read within ``wait`` seconds."""
        try:
            return self._results.poll(wait)
        except OSError:
            return True  # receive() reports the death

    def timed_out(self, timeout: float | None, *, doing: str) -> PluginTimeoutError:
        """Stop the child and describe why: it did not answer within ``timeout`` seconds."""
        self.kill()
        return PluginTimeoutError(
            f"model {self.spec!r} did not finish {doing} within {timeout:g} s; "
            "it was stopped (raise --timeout if it is just slow)"
        )

    def receive(self, timeout: float | None, *, doing: str):
        """The next message from the child; PluginTimeoutError / PluginCrashError otherwise."""
        if not self.poll(timeout):
            raise self.timed_out(timeout, doing=doing)
        try:
            return self._results.recv()
        except (EOFError, OSError):
            self._process.join(5)
            code = self._process.exitcode
            how = f"exit code {code}" if code is None or code >= 0 else f"signal {-code}"
            raise PluginCrashError(
                f"the model process of {self.spec!r} died ({how}) while {doing} "
                "(out of memory? a crash in native code?)"
            ) from None

    def kill_descendants(self) -> int:
        """SIGKILL every process the model started (they are all its descendants: it is a subreaper)."""
        import signal

        pid, killed = self._process.pid, 0
        if pid is None:
            return 0
        for _ in range(10):  # a process may fork while its siblings are killed: repeat until none is left
            found = descendants(pid)
            if not found:
                break
            for child in found:
                with suppress(OSError):
                    os.kill(child, signal.SIGKILL)
                    killed += 1
            time.sleep(0.01)
        with suppress(OSError):  # and whatever else is in its process group
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
        return killed

    def kill(self) -> None:
        if self._process.is_alive():
            self.kill_descendants()
            self._process.kill()
        self._process.join(5)

    def close(self) -> None:
        """Kill what the model started, ask the child to stop; kill it if it does not within a few seconds."""
        if self._process.is_alive():
            self.kill_descendants()
        self.send("stop")
        self._process.join(5)
        self.kill()
        self._tasks.close()
        self._results.close()


def _widen_pipe(fd: int) -> int:
    """Ask Linux for a 1 MiB pipe buffer (the default 64 KiB holds ~9 batch outputs); its size in bytes."""
    try:
        import fcntl

        set_size, get_size = getattr(fcntl, "F_SETPIPE_SZ", 1031), getattr(fcntl, "F_GETPIPE_SZ", 1032)
        try:
            fcntl.fcntl(fd, set_size, 1 << 20)
        except OSError:  # above /proc/sys/fs/pipe-max-size: keep the default
            pass
        return int(fcntl.fcntl(fd, get_size))
    except (ImportError, OSError):
        return 1 << 16


def _package_versions() -> dict:
    from importlib import metadata

    names = (
        "numpy",
        "scipy",
        "pandas",
        "pyarrow",
        "scikit-learn",
        "pydantic",
        "pillow",
        "torch",
        "torchvision",
        "timm",
        "spbench",
    )
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return versions


def _cpu_info() -> dict:
    model = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"model": model, "logical_cores": os.cpu_count(), "usable_cores": usable, "machine": platform.machine()}


def _gpu_info() -> list[str]:
    if shutil.which("nvidia-smi") is None:
        return []
    try:
        out = subprocess.run(["nvidia-smi", "-L"], check=False, capture_output=True, text=True, timeout=10)
        return [line.strip() for line in out.stdout.splitlines() if line.strip()]
    except (OSError, subprocess.SubprocessError):
        return []


def git_commit(path: str | Path) -> dict | None:
    """``{"commit": sha, "dirty": bool}`` of the git work tree holding ``path``, or None."""
    path = Path(path)
    where = path if path.is_dir() else path.parent
    if shutil.which("git") is None or not where.exists():
        return None
    try:
        sha = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "HEAD"], check=False, capture_output=True, text=True, timeout=10
        )
        if sha.returncode != 0:
            return None
        status = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            check=False,
            capture_output=True,
            text=True,
            timeout=20,
        )
        return {"commit": sha.stdout.strip(), "dirty": bool(status.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return None


def environment_info() -> dict:
    """Python, platform, package versions, CPU and GPU of this machine (for run.json)."""
    import benchmark

    return {
        "toolkit_version": benchmark.__version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": _package_versions(),
        "cpu": _cpu_info(),
        "gpus": _gpu_info(),
    }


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


class OpaqueInputs:
    """Input files for the model process under names that say nothing: ``OUT/.model-inputs/q000012.png``.

    Real image paths name the object (``…/aerosol_can/gs1-aerosol_can-0002.png``),
    so the model never gets them: each file it may open is hard-linked (or,
    across file systems, copied) to the name of the opaque id it is given.  The
    folder is removed when the run ends.
    """

    def __init__(self, out: Path) -> None:
        self.root = Path(out) / INPUTS_DIR
        self.linked = self.copied = 0

    def path(self, source: str, name: str) -> str:
        suffix = "".join(Path(source).suffixes[-1:]).lower()
        target = self.root / f"{name}{suffix}"
        if not target.exists():
            self.root.mkdir(parents=True, exist_ok=True)
            try:
                os.link(source, target)
                self.linked += 1
            except OSError:
                shutil.copyfile(source, target)
                self.copied += 1
        return str(target)

    def paths(self, sources: Sequence[str], names: Sequence[str]) -> list[str]:
        return [self.path(s, n) for s, n in zip(sources, names)]

    def info(self) -> dict:
        return {
            "image_paths": "opaque links" if not self.copied else "opaque copies",
            "files_linked": self.linked,
            "files_copied": self.copied,
        }

    def clear(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)


@contextmanager
def lock_output(out: Path):
    """Hold an exclusive lock on ``out`` (``OUT/.spbench.lock``, fcntl) for the block; refuse if another run has it."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_FILE
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock, as before
        yield
        return
    handle = open(path, "a+")
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise OutputExistsError(
                f"{out}: another spbench run ({holder}) is writing to this folder; wait for "
                "it to finish, or choose another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {platform.node()}\n")
        handle.flush()
        yield
    finally:
        handle.close()  # releases the lock


def plan_fingerprint(plan: dict) -> str:
    """SHA-256 of a plan (canonical JSON): what every chunk file of the run records."""
    return hashlib.sha256(json.dumps(plan, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _describe_plan(plan: dict) -> str:
    keys = ("spec", "model_kwargs", "seed", "split_hash", "toolkit_version")
    return ", ".join(f"{k} {_short(plan.get(k))}" for k in keys if k in plan)


class ForeignChunkError(OutputExistsError):
    """A chunk file in ``OUT/chunks`` was written by a run of another plan."""


def _normalise_spec(spec: str) -> str:
    """Make a file spec absolute (the child may run elsewhere, and resume compares it)."""
    from benchmark.registry import _split_spec, is_file_spec

    if is_file_spec(spec):
        left, attr = _split_spec(spec)
        return f"{Path(left).resolve()}:{attr}"
    return spec


def check_spec(spec: str) -> None:
    """Raise PluginError unless ``spec`` resolves: a known name, an importable module or
    an existing Python file that imports, and the attribute it names.

    Runs in this process before anything is written (the model is not constructed:
    that happens in the child).  A plugin *file* imported here is dropped from
    ``sys.modules`` again, so an edited file is read afresh by the next check.
    """
    from benchmark.registry import load_object

    before = set(sys.modules)
    try:
        load_object(spec)
    finally:
        for module in set(sys.modules) - before:
            if module.startswith("spbench_plugin_"):
                sys.modules.pop(module, None)


def _chunk_path(out: Path, first: int, last: int | None = None) -> Path:
    """``chunk-00012.arrow`` holds batch 12; ``chunk-00012-00040.arrow`` batches 12 to 40 (inclusive)."""
    name = f"chunk-{first:05d}" if last is None or last == first else f"chunk-{first:05d}-{last:05d}"
    return out / CHUNK_DIR / f"{name}.arrow"


def chunk_files(out: Path) -> list[tuple[int, int, Path]]:
    """(first batch, last batch, path) of the chunk files in ``out``, by first batch; other names ignored."""
    found = []
    folder = out / CHUNK_DIR
    if not folder.is_dir():
        return found
    for path in folder.glob("chunk-*.arrow"):
        parts = path.stem.split("-")[1:]
        if not 1 <= len(parts) <= 2 or not all(p.isdigit() for p in parts):
            continue
        first, last = int(parts[0]), int(parts[-1])
        if last >= first:
            found.append((first, last, path))
    return sorted(found)


def _chunk_table(predictions, vocabulary, fingerprint: str | None = None):
    """Validated predictions as an Arrow table with the predictions-table columns (and the plan's fingerprint)."""
    import pyarrow as pa

    columns = {"sample_id": pa.array(predictions.sample_ids.astype(str))}
    probs = np.asarray(predictions.probs, dtype=np.float32)
    for k, grasp in enumerate(vocabulary.ids):
        columns[grasp] = pa.array(probs[:, k])
    if predictions.latency_ms is not None:
        columns["latency_ms"] = pa.array(predictions.latency_ms.astype(np.float64))
    if predictions.features is not None:
        feats = np.ascontiguousarray(predictions.features, dtype=np.float32)
        columns["features"] = pa.FixedSizeListArray.from_arrays(pa.array(feats.reshape(-1)), feats.shape[1])
    for flag, values in sorted((predictions.flags or {}).items()):
        columns[FLAG_PREFIX + flag] = pa.array(np.asarray(values, dtype=bool))
    table = pa.table(columns)
    if fingerprint is not None:
        table = table.replace_schema_metadata({CHUNK_PLAN_KEY: fingerprint.encode()})
    return table


class ChunkWriter:
    """One chunk file being written: validated batches are appended to a temp file, then renamed.

    Arrow IPC with pyarrow directly and without fsync: 0.1-0.5 ms per file
    and about 0.1 ms per appended block, against 0.6 ms for a Parquet file and
    17 ms through :func:`benchmark.predictions.write_predictions` (pandas +
    fsync), which matters on a shared machine where this CPU time is taken
    from the model.  :meth:`commit` renames the temp file to
    ``chunk-FIRST-LAST.arrow``: a killed process never leaves a half-written
    chunk under a final name (temp files are removed on resume), and after a
    power loss a damaged chunk is detected and recomputed (see
    :func:`finished_chunks`).  The final table is written once, with fsync, by
    ``write_predictions``.
    """

    def __init__(self, out: Path, vocabulary, fingerprint: str | None = None) -> None:
        self.out, self.vocabulary, self.fingerprint = out, vocabulary, fingerprint
        self.first: int | None = None
        self.last: int | None = None
        self._tmp = self._sink = self._writer = None

    def append(self, first: int, last: int, predictions) -> None:
        """Add batches ``first..last`` (right after those already in the file) to the open file."""
        import pyarrow as pa

        table = _chunk_table(predictions, self.vocabulary, self.fingerprint)
        if self._writer is not None and (first != self.last + 1 or not table.schema.equals(self._schema)):
            self.commit()
        if self._writer is None:
            self._tmp = self.out / CHUNK_DIR / f".chunk-{first:05d}.{os.getpid()}.tmp"
            self._sink = pa.OSFile(str(self._tmp), "wb")
            self._writer = pa.ipc.new_file(self._sink, table.schema)
            self._schema, self.first = table.schema, first
        self._writer.write_table(table)
        self.last = last

    def commit(self) -> Path | None:
        """Close the file and give it its final name; None if nothing was appended."""
        if self._writer is None:
            return None
        self._writer.close()
        self._sink.close()
        path = _chunk_path(self.out, self.first, self.last)
        os.replace(self._tmp, path)
        self._tmp = self._sink = self._writer = None
        self.first = self.last = None
        return path

    def abort(self) -> None:
        """Drop the open file (after an error in writing it)."""
        for closable in (self._writer, self._sink):
            with suppress(Exception):
                closable.close()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
        self._tmp = self._sink = self._writer = None
        self.first = self.last = None


def write_chunk(path: Path, predictions, vocabulary, fingerprint: str | None = None) -> Path:
    """Write validated predictions as one Arrow IPC chunk file at once (temp file + rename)."""
    import pyarrow as pa

    table = _chunk_table(predictions, vocabulary, fingerprint)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, table.schema) as writer:
            writer.write_table(table)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _read_chunk(path: Path):
    import pyarrow as pa

    with pa.memory_map(str(path)) as source:
        return pa.ipc.open_file(source).read_all()


def finished_chunks(
    out: Path, chunks: list[tuple[int, int]], ids: Sequence[str] | None = None, *, plan: dict | None = None
) -> set[int]:
    """Indices of the batches held by intact chunk files of this plan; other chunk files are removed.

    A file counts if its batch range lies within the plan, overlaps no earlier
    file and has the rows of those batches (with ``ids``: the plan's sample
    ids, in order); a truncated or corrupt one is deleted so that its batches
    are recomputed.  With ``plan``, a readable chunk that another plan wrote
    (its recorded fingerprint differs, or it has none) is refused with
    :class:`ForeignChunkError` naming both plans: its predictions come from
    another model or settings and must never be taken for this run's.
    """
    done: set[int] = set()
    expected = plan_fingerprint(plan) if plan is not None else None
    for first, last, path in chunk_files(out):
        ok = False
        if last < len(chunks) and done.isdisjoint(range(first, last + 1)):
            a, b = chunks[first][0], chunks[last][1]
            try:
                table = _read_chunk(path)
            except Exception:  # truncated or corrupt: recompute it
                table = None
            if table is not None and expected is not None:
                found = (table.schema.metadata or {}).get(CHUNK_PLAN_KEY, b"").decode() or None
                if found != expected:
                    raise ForeignChunkError(
                        f"{path}: written by another run (plan {str(found)[:12] if found else 'unrecorded'}…) "
                        f"than this one (plan {expected[:12]}…: {_describe_plan(plan)}); its predictions are "
                        "not this run's. Pass --force to start over, or choose another --out"
                    )
            ok = (
                table is not None
                and table.num_rows == b - a
                and (ids is None or table["sample_id"].to_pylist() == [str(s) for s in ids[a:b]])
            )
        if ok:
            done.update(range(first, last + 1))
        else:
            path.unlink(missing_ok=True)
    return done


def read_chunks(out: Path, n_chunks: int, vocabulary):
    """The chunk files of a run's ``n_chunks`` batches, concatenated in order and validated as one table."""
    import pyarrow as pa

    from benchmark.errors import InvalidPredictionsError
    from benchmark.predictions import Predictions, validate_output

    source = str(out / CHUNK_DIR)
    files = [(first, last, path) for first, last, path in chunk_files(out) if first < n_chunks]
    covered = [k for first, last, _ in files for k in range(first, last + 1)]
    if covered != list(range(n_chunks)):
        raise InvalidPredictionsError(
            f"{source}: the chunk files do not hold batches 0..{n_chunks - 1} "
            "exactly once; rerun the same command to recompute, or pass --force"
        )
    tables = [_read_chunk(path) for _, _, path in files]
    if not tables:
        return Predictions(sample_ids=np.zeros(0, dtype=str), probs=np.zeros((0, vocabulary.n_classes), np.float32))
    try:
        table = pa.concat_tables(tables)
    except pa.ArrowInvalid as exc:
        raise InvalidPredictionsError(f"{source}: chunks have different columns ({exc}); pass --force") from None
    missing = [c for c in ("sample_id", *vocabulary.ids) if c not in table.column_names]
    if missing:
        raise InvalidPredictionsError(f"{source}: chunks lack columns {', '.join(missing)}; pass --force")
    probs = np.column_stack([table[g].to_numpy() for g in vocabulary.ids])
    features = None
    if "features" in table.column_names:
        column = table["features"].combine_chunks()
        features = column.flatten().to_numpy().reshape(len(column), column.type.list_size)
    latency = table["latency_ms"].to_numpy() if "latency_ms" in table.column_names else None
    flags = {
        c[len(FLAG_PREFIX) :]: table[c].to_numpy(zero_copy_only=False)
        for c in table.column_names
        if c.startswith(FLAG_PREFIX)
    } or None
    return validate_output(
        probs,
        np.asarray(table["sample_id"].to_pylist(), dtype=str),
        n_classes=vocabulary.n_classes,
        features=features,
        latency_ms=latency,
        flags=flags,
        source=source,
    )


def _prepare(out: Path, plan: dict, *, force: bool) -> bool:
    """Create ``out`` for ``plan``; return True if an earlier run of the same plan is resumed."""
    plan_path = out / "plan.json"
    if force and out.is_dir():
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(out / CHUNK_DIR, ignore_errors=True)
    if plan_path.is_file():
        old = _read_json(plan_path)
        differ = [k for k in sorted(set(old) | set(plan)) if old.get(k) != plan.get(k)]
        if differ and not _produced_anything(out):
            # That run never finished a batch (its model failed to load, say): nothing to keep.
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
            shutil.rmtree(out / CHUNK_DIR, ignore_errors=True)
            return _prepare(out, plan, force=False)
        if differ:
            details = "; ".join(f"{k}: was {_short(old.get(k))}, now {_short(plan.get(k))}" for k in differ[:4])
            raise OutputExistsError(
                f"{out}: holds an unfinished or finished run with different settings ({details}); rerun with "
                "the same settings to resume, pass --force to start over, or choose another --out"
            )
        # Temporary files of a chunk that was being written when the process died.
        for tmp in (out / CHUNK_DIR).glob(".chunk-*"):
            tmp.unlink(missing_ok=True)
        return True
    from benchmark.io import prepare_output_dir, write_json_atomic

    prepare_output_dir(out, force=force, ignore=(LOCK_FILE, INPUTS_DIR))
    write_json_atomic(plan_path, plan)
    return False


def _produced_anything(out: Path) -> bool:
    """Whether the run in ``out`` wrote a chunk file or a final table (else its plan can be replaced)."""
    return bool(chunk_files(out)) or (out / PREDICTIONS_FILE).is_file() or (out / "run.json").is_file()


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _validate_batch(payload: dict, ids: tuple[str, ...], *, n_classes: int, source: str):
    """Check one batch's output against the contract; rows reordered to ``ids`` if the model named them."""
    from benchmark.errors import InvalidPredictionsError
    from benchmark.predictions import validate_output

    probs, features, latency = payload["probs"], payload["features"], payload["latency_ms"]
    flags = payload.get("flags")
    returned = payload.get("sample_ids")
    if returned is not None:
        returned = np.asarray(returned).astype(str)
        expected = set(ids)
        missing = [i for i in ids if i not in set(returned)]
        extra = sorted(set(returned) - expected)
        problems = []
        if missing:
            problems.append(
                f"{source}: no output for samples {describe_ids(missing)}; expected one row per sample of the batch"
            )
        if extra:
            problems.append(f"{source}: output for samples not in the batch {describe_ids(extra)}")
        if not problems and len(returned) == len(ids):
            order = {s: k for k, s in enumerate(returned)}
            index = np.array([order[s] for s in ids])
            probs = np.asarray(probs)[index] if np.ndim(probs) == 2 and len(probs) == len(ids) else probs
            features = None if features is None else np.asarray(features)[index]
            latency = None if latency is None else np.asarray(latency)[index]
            if isinstance(flags, dict):
                flags = {k: (np.asarray(v)[index] if np.shape(v) == (len(ids),) else v) for k, v in flags.items()}
            returned = returned[index]
        if problems:
            # Duplicates are reported by validate_output; the rest here.
            try:
                validate_output(
                    probs,
                    returned,
                    n_classes=n_classes,
                    features=features,
                    latency_ms=latency,
                    flags=flags,
                    source=source,
                )
            except InvalidPredictionsError as err:
                problems = [*problems, *err.problems]
            raise InvalidPredictionsError(problems)
        ids_for_check = returned
    else:
        ids_for_check = np.asarray(ids)
        rows = np.shape(probs)[0] if np.ndim(probs) >= 1 else 0
        if np.ndim(probs) == 2 and rows != len(ids):
            raise InvalidPredictionsError(
                f"{source}: {rows} probability rows for the {len(ids)} samples {describe_ids(ids)}; "
                "expected one row per sample, in batch order"
            )
    return validate_output(
        probs, ids_for_check, n_classes=n_classes, features=features, latency_ms=latency, flags=flags, source=source
    )


def evaluate(
    spec: str,
    samples,
    out: str | Path,
    *,
    vocabulary=None,
    splits: Sequence[str] = ("val", "test"),
    batch_size: int = 32,
    timeout: float | None = 300.0,
    load_timeout: float | None = DEFAULT_LOAD_TIMEOUT,
    fit_timeout: float | None = DEFAULT_FIT_TIMEOUT,
    allow_network: bool = False,
    shard: tuple[int, int] | None = None,
    force: bool = False,
    model_kwargs: dict | None = None,
    seed: int = 0,
    fit: bool = True,
    latency_samples: int = 50,
    latency_warmup: int = 5,
    latency_threads: int = 1,
    split_hash: str | None = None,
    dataset: dict | None = None,
    progress: bool = True,
    check_files: bool = True,
    image_cache: bool = True,
    image_cache_root: str | Path | None = None,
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
    skips the latency measurement.  ``image_cache`` decodes the images once into
    a cache (:mod:`benchmark.image_cache`, under ``image_cache_root`` or
    ``$SPBENCH_CACHE``) that the model process slices per batch; the predictions
    are identical either way.  Raises PluginError subclasses when the model
    fails (finished chunks are kept; the same call resumes), InvalidPredictionsError
    when it breaks the output contract, InvalidInputError for a bad samples table.
    """
    from benchmark.vocabulary import default_vocabulary

    started = time.perf_counter()
    started_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    vocab = vocabulary or default_vocabulary()
    out = Path(out)
    splits = tuple(dict.fromkeys(splits))
    if batch_size < 1:
        raise InvalidInputError(f"--batch-size {batch_size}: expected a positive integer")
    problems = samples_problems(samples, splits, check_files=check_files)
    if problems:
        raise InvalidInputError(problems)
    spec = _normalise_spec(spec)
    check_spec(spec)  # a typo in the spec must not leave a plan.json behind
    model_kwargs = dict(model_kwargs or {})
    from benchmark.io import check_writable_dir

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
            started=started,
            started_at=started_at,
        )


def _evaluate_locked(
    spec,
    samples,
    out: Path,
    *,
    vocab,
    splits,
    batch_size,
    timeout,
    load_timeout,
    fit_timeout,
    allow_network,
    shard,
    force,
    model_kwargs,
    seed,
    fit,
    latency_samples,
    latency_warmup,
    latency_threads,
    split_hash,
    dataset,
    progress,
    image_cache,
    image_cache_root,
    started,
    started_at,
) -> RunResult:
    """:func:`evaluate` once the output folder is locked."""
    from tqdm import tqdm

    import benchmark
    from benchmark.io import write_json_atomic, write_table_atomic
    from benchmark.predictions import write_predictions

    full = work_order(samples, splits)
    start, stop = shard_bounds(len(full), shard)
    work = full.iloc[start:stop].reset_index(drop=True)
    ids = work["sample_id"].astype(str).tolist()
    facing = model_ids(len(ids), offset=start)  # what the model sees instead of ids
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
        "sample_ids_hash": ids_hash(ids),
        "all_sample_ids_hash": ids_hash(full["sample_id"].astype(str)),
        "toolkit_version": benchmark.__version__,
    }
    if shard is not None:
        # Lets `merge` name every missing or doubled sample.
        plan["all_sample_ids"] = full["sample_id"].astype(str).tolist()
    resumed = _prepare(out, plan, force=force)
    fingerprint = plan_fingerprint(plan)

    done = finished_chunks(out, chunks, ids, plan=plan)
    todo = [k for k in range(len(chunks)) if k not in done]
    latency_path = out / "latency.json"
    need_latency = latency_samples > 0 and not latency_path.is_file()

    # The truth table is written only after the last prediction (below): never while a model runs.
    (out / "truth.csv").unlink(missing_ok=True)
    inputs = OpaqueInputs(out)
    inputs.clear()  # links of a run that was killed

    use_depth_col = "depth" in work.columns
    predict_time = load_time = fit_time = batch_phase = 0.0
    batch_cpu: dict = {}
    # Versions, machine and git state (subprocesses) are gathered while the model runs.
    from concurrent.futures import ThreadPoolExecutor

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
    cache_info: dict = {"used": False, "reason": "disabled" if not image_cache else "no batches to compute"}
    metadata: dict = {}
    child_env: dict = {}
    proc = None
    try:
        if todo or need_latency:
            proc = ModelProcess(spec, model_kwargs, seed=seed, load_timeout=load_timeout, network=allow_network)
            metadata, child_env = proc.metadata, proc.environment
            # Kept for run.json even if the process is killed before run.json is written.
            write_json_atomic(out / "model.json", {"metadata": metadata, "environment": child_env})
            name = metadata.get("name", spec)
            from benchmark.plugin import vocabulary_problem

            problem = vocabulary_problem(metadata.get("vocabulary"), vocab, model=name, fits=fit and proc.trainable)
            if problem:
                raise PluginError(problem)
            if metadata.get("uses_depth") and not use_depth_col:
                raise PluginError(f"model {name!r} declares uses_depth but the samples have no 'depth' column")
            if fit and proc.trainable:
                fit_time = _run_fit(proc, samples, vocab, name, timeout=fit_timeout, inputs=inputs)
            if todo and image_cache:
                cache_info = _attach_image_cache(
                    proc,
                    work,
                    metadata.get("input_resolution"),
                    root=image_cache_root,
                    progress=progress,
                    timeout=timeout,
                    inputs=inputs,
                )
            phase_start = time.perf_counter()
            predict_time, load_time, batch_cpu = _run_batches(
                proc,
                work,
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
            )
            batch_phase = time.perf_counter() - phase_start
            if need_latency:
                _run_latency(
                    proc,
                    work,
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
        raise OutputExistsError(f"{out / CHUNK_DIR}: the chunks hold other samples than the plan; pass --force")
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
    )


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def fit_data(samples, vocab, name: str, inputs: OpaqueInputs | None = None) -> tuple[dict, dict]:
    """What ``fit(train, val)`` receives (as the dicts the child turns into LabelledSamples).

    ``train`` is seen training data: real ids, labels, grasp and object types.
    ``val`` keeps images, focus and labels (for model selection) but not what
    could name its objects or join it to the predicted batches: its ids are
    opaque (``v000000``, ..., unlike the ``q...`` ids of the batches) and its
    object types are withheld (empty strings).  With ``inputs``, the val
    images are given under their opaque ids' names, since their paths name the
    objects.  Where the samples have an ``objects`` column (GraspSynth), ``train``'s
    extra also holds ``yolo_labels`` (:func:`train_yolo_labels`; never for ``val``).
    """

    def part(split: str, hide: bool) -> dict:
        rows = samples[samples["split"] == split].sort_values("sample_id", kind="stable")
        if "grasp_type" not in rows.columns or "object_type" not in rows.columns:
            raise PluginError(
                f"model {name!r} wants training (fit) but the samples carry no labels; "
                "pass --no-fit or provide grasp_type and object_type"
            )
        n = len(rows)
        opaque = [f"v{k:06d}" for k in range(n)]
        paths = rows["image"].astype(str).tolist()
        if hide and inputs is not None:
            paths = inputs.paths(paths, opaque)
        data = {
            "sample_ids": opaque if hide else rows["sample_id"].astype(str).tolist(),
            "image_paths": paths,
            "focus": rows[["gaze_x", "gaze_y"]].to_numpy(np.float32),
            "labels": vocab.encode(rows["grasp_type"], source="samples"),
            "grasp_types": rows["grasp_type"].astype(str).tolist(),
            "object_types": [""] * n if hide else rows["object_type"].astype(str).tolist(),
            "extra": {"vocabulary": vocab.to_dict(), "focus": focus_of(samples)},
        }
        if not hide and "objects" in rows.columns:  # detectors (grasp-yolo) train on boxes
            data["extra"]["yolo_labels"] = train_yolo_labels(rows, vocab)
        return data

    return part("train", hide=False), part("val", hide=True)


def train_yolo_labels(rows, vocab) -> list[list[str]]:
    """Per training row, the YOLO label lines ``"k cx cy w h"`` (normalised; k = the vocabulary
    index of the object's grasp type) of its objects of seen types (those of ``rows``), from the
    ``objects`` column: boxes of other types are dropped, so no unseen type's label reaches fit."""
    from benchmark.data.export import yolo_lines

    seen = set(rows["object_type"].astype(str))
    class_of = {g: k for k, g in enumerate(vocab.ids)}
    return [yolo_lines(o, class_of, allowed_types=seen) if isinstance(o, str) else [] for o in rows["objects"]]


def focus_of(samples) -> str:
    """``"none"`` for samples without gaze (a ``focus`` column of ``none``), else ``"gaze"``."""
    if "focus" in samples.columns and (samples["focus"].astype(str) == "none").all():
        return "none"
    return "gaze"


def _run_fit(
    proc: ModelProcess,
    samples,
    vocab,
    name: str,
    *,
    timeout: float | None = DEFAULT_FIT_TIMEOUT,
    inputs: OpaqueInputs | None = None,
) -> float:
    train, val = fit_data(samples, vocab, name, inputs)
    if not train["sample_ids"]:
        raise PluginError(
            f"model {name!r} wants training (fit) but the samples have no train split; "
            "pass --no-fit or use a split with training samples"
        )
    proc.send("fit", train, val)
    try:
        message = proc.receive(timeout, doing="training (fit)")
    except PluginTimeoutError as err:
        raise PluginTimeoutError(
            [*err.problems[:-1], err.problems[-1].replace("raise --timeout", "raise --fit-timeout")]
        ) from None
    if message[0] == "error":
        raise PluginCrashError([f"model {name!r} raised in fit(train, val)", f"model traceback:\n{message[2]}"])
    return float(message[1])


def _attach_image_cache(proc, work, resolution, *, root, progress, timeout, inputs: OpaqueInputs | None = None) -> dict:
    """Open (or build) the decoded-image cache of ``work`` and hand it to the child; what run.json records.

    Falls back to decoding per batch (``used: False`` with the reason) when the
    images cannot share one array or the cache cannot be written or opened.
    """
    from benchmark.image_cache import ImageCacheUnavailable, ensure_cache

    resolution = None if resolution is None else (int(resolution[0]), int(resolution[1]))
    try:
        cache = ensure_cache(
            work["image"].astype(str).tolist(),
            resolution,
            sample_ids=work["sample_id"].astype(str).tolist(),
            root=root,
            progress=progress,
        )
    except ImageCacheUnavailable as exc:
        return {"used": False, "reason": f"the images differ in size and the model takes native sizes ({exc})"}
    except OSError as exc:
        return {"used": False, "reason": f"cannot write the image cache ({exc})"}
    # The cache's index.json lists the sample ids beside the array: the model gets a hard link of the
    # array alone (same file system), else the cache path itself (recorded as such in run.json).
    array_path, visible = str(cache.array_path), True
    if inputs is not None:
        try:
            inputs.root.mkdir(parents=True, exist_ok=True)
            link = inputs.root / "images.npy"
            link.unlink(missing_ok=True)
            os.link(cache.array_path, link)
            array_path, visible = str(link), False
        except OSError:
            pass
    proc.send("cache", array_path, cache.images.shape)
    message = proc.receive(timeout, doing="opening the image cache")
    if not message[1]:
        return {
            "used": False,
            "reason": "the model process cannot open the image cache: " + message[2].strip().splitlines()[-1],
        }
    return {**cache.info(), "model_sees": "the cache folder" if visible else "a private link to the array"}


def _signature(payload: dict) -> tuple:
    """(feature dimension or None, whether latency_ms is given, flag names): must stay the same over a run's
    batches."""
    features, flags = payload["features"], payload.get("flags")
    return (
        None if features is None else tuple(np.shape(features)[1:]),
        payload["latency_ms"] is not None,
        tuple(sorted(flags)) if isinstance(flags, dict) else (),
    )


def _is_plain(payload: dict, rows: int, n_classes: int, signature: tuple) -> bool:
    """True if a batch's output has the shapes of a valid one, so it can be checked together with others."""
    probs, features, latency = payload["probs"], payload["features"], payload["latency_ms"]
    return (
        payload.get("sample_ids") is None
        and isinstance(probs, np.ndarray)
        and probs.shape == (rows, n_classes)
        and (features is None or (features.ndim == 2 and len(features) == rows))
        and (latency is None or np.shape(latency) == (rows,))
        and _signature(payload) == signature
        and all(isinstance(v, np.ndarray) and v.shape == (rows,) for v in (payload.get("flags") or {}).values())
    )


def _concat_predictions(parts: list):
    from benchmark.predictions import Predictions, concat_flags

    if len(parts) == 1:
        return parts[0]

    def cat(name):
        values = [getattr(p, name) for p in parts]
        return None if values[0] is None else np.concatenate(values)

    return Predictions(
        sample_ids=cat("sample_ids"),
        probs=cat("probs"),
        latency_ms=cat("latency_ms"),
        features=cat("features"),
        flags=concat_flags(parts),
    )


def validate_block(
    block: list[tuple[int, dict]],
    chunks: list[tuple[int, int]],
    all_ids: Sequence[str],
    *,
    n_classes: int,
    signature: tuple,
    describe,
) -> tuple[object | None, int, Exception | None]:
    """Validate the outputs of consecutive batches ``block`` = [(batch index, payload), ...] at once.

    Returns (predictions of the leading valid batches or None, how many batches
    that is, the first failing batch's InvalidPredictionsError or None).  When
    every output has the expected shapes the whole block is checked by one
    vectorised :func:`~benchmark.predictions.validate_output`; only if that
    finds a problem is it checked batch by batch, so that the error names the
    batch (``describe(k)``) and its samples, as checking each batch alone would.
    ``signature`` (see :func:`_signature`) is what every batch must match.
    """
    from benchmark.errors import InvalidPredictionsError
    from benchmark.predictions import concat_flags, validate_output

    start, stop = chunks[block[0][0]][0], chunks[block[-1][0]][1]
    if all(_is_plain(p, chunks[k][1] - chunks[k][0], n_classes, signature) for k, p in block):

        def cat(name):
            return None if block[0][1][name] is None else np.concatenate([p[name] for _, p in block])

        try:
            preds = validate_output(
                cat("probs"),
                all_ids[start:stop],
                n_classes=n_classes,
                features=cat("features"),
                latency_ms=cat("latency_ms"),
                flags=concat_flags([p for _, p in block]),
                source="block",
            )
            return preds, len(block), None
        except InvalidPredictionsError:
            pass  # find the batch, below
    parts = []
    for k, payload in block:
        a, b = chunks[k]
        source = describe(k)
        try:
            preds = _validate_batch(payload, tuple(str(s) for s in all_ids[a:b]), n_classes=n_classes, source=source)
            found = (
                None if preds.features is None else preds.features.shape[1:],
                preds.latency_ms is not None,
                tuple(sorted(preds.flags or {})),
            )
            if found != signature:
                raise InvalidPredictionsError(
                    f"{source}: returns {_describe_signature(found)}, the run's first batch returned "
                    f"{_describe_signature(signature)}; return the same outputs for every batch"
                )
        except InvalidPredictionsError as err:
            return (_concat_predictions(parts) if parts else None), len(parts), err
        parts.append(preds)
    return _concat_predictions(parts), len(parts), None


def _describe_signature(signature: tuple) -> str:
    features, latency, flags = signature
    shape = "features of shape (N, " + ", ".join(map(str, features)) + ")" if features else "no features"
    flagged = ("flags " + ", ".join(flags)) if flags else "no flags"
    return f"{shape}, {'latency_ms' if latency else 'no latency_ms'} and {flagged}"


def _run_batches(
    proc,
    work,
    chunks,
    todo,
    out,
    *,
    vocab,
    name,
    timeout,
    use_depth,
    progress,
    done_count,
    tqdm,
    cached: bool = False,
    ids: list[str] | None = None,
    facing_ids: list[str] | None = None,
    fingerprint: str | None = None,
    inputs: OpaqueInputs | None = None,
) -> tuple[float, float, dict]:
    """Have the child predict the batches ``todo``; validate them and write them as chunk files.

    The child gets the whole list in one ``run`` task and makes the batches
    itself (slices of the image cache when ``cached``, row i = work row i;
    decoded files otherwise), sending one small message per batch back: its
    output, which is also the heartbeat the per-batch ``timeout`` waits for.
    This loop keeps the outputs of consecutive batches until the oldest has
    waited about :data:`FLUSH_SECONDS` (or :data:`FLUSH_BATCHES` are kept),
    then validates them in one vectorised pass (:func:`validate_block`) and
    writes them as one atomic chunk file.  When the model fails, times out or
    returns an invalid batch, the valid batches before it are written first, so
    a crash or a timeout costs no finished batch; a ``kill -9`` of this process
    loses at most the last ~``FLUSH_SECONDS``.

    Waking up costs more CPU than reading a message on a busy machine, so
    when the pipe is empty this loop sleeps :data:`COALESCE_SECONDS` before it
    waits for the next message and then reads all that arrived (but not when the
    last reads nearly filled the pipe, so a fast model never waits for room).

    Returns the summed predict and image-preparation seconds (the child's own
    timings) and CPU seconds: this thread's over the loop (``parent_s``), the
    model process's from receiving the task to its last answer
    (``model_process_s``) and the part of that spent inside ``predict``
    (``model_predict_s``), so that the runner's own CPU cost is
    ``parent_s + model_process_s - model_predict_s``.  ``ids``: the sample ids
    of ``work`` as strings, if the caller has them already.  ``facing_ids``: the
    opaque ids the model sees instead (default :func:`model_ids` from 0); ids a
    model returns in ``ModelOutput.sample_ids`` are mapped back before validation,
    so chunks, errors and the table hold real ids.
    """
    all_ids = work["sample_id"].astype(str).tolist() if ids is None else ids
    facing = model_ids(len(all_ids)) if facing_ids is None else list(facing_ids)
    if len(facing) != len(all_ids):
        raise ValueError(f"{len(facing)} model-facing ids for {len(all_ids)} samples")
    real_of: dict[str, str] = {}  # facing -> real, built when a model first names its rows
    # (Selecting two columns of a DataFrame costs ~1 ms; stacking them 0.03 ms.)
    focus = np.column_stack([work["gaze_x"].to_numpy(np.float32), work["gaze_y"].to_numpy(np.float32)])
    paths = None if cached else work["image"].astype(str).tolist()
    depth = work["depth"].astype(str).tolist() if use_depth else None
    if inputs is not None:  # the model opens files under its opaque ids' names, never the real paths
        needed = sorted({i for k in todo for i in range(*chunks[k])})
        if paths is not None:
            paths = [None] * len(all_ids)
            for i, path in zip(
                needed, inputs.paths([str(work["image"].iloc[i]) for i in needed], [facing[i] for i in needed])
            ):
                paths[i] = path
        if depth is not None:
            linked = inputs.paths([depth[i] for i in needed], [f"{facing[i]}-depth" for i in needed])
            depth = [None] * len(all_ids)
            for i, path in zip(needed, linked):
                depth[i] = path
    job = {
        "todo": [(k, *chunks[k]) for k in todo],
        "ids": facing,
        "focus": focus,
        "paths": paths,
        "depth": depth,
        "cached": cached,
    }
    kept = f"finished chunks are kept in {out / CHUNK_DIR}; rerun the same command to resume"

    def describe(k: int) -> str:
        a, b = chunks[k]
        return f"model {name!r}, batch {k} of {len(chunks)} (samples {describe_ids(all_ids[a:b])})"

    pending: list[tuple[int, dict]] = []  # received, not yet validated
    signature: list = []  # of the first batch's output
    writer = ChunkWriter(out, vocab, fingerprint)
    in_chunk, started = 0, 0.0  # batches since the last commit, and when the first of them arrived

    def validate_pending() -> None:
        """Validate the pending batches, append them to the open chunk file; on an error commit the rest."""
        if not pending:
            return
        preds, n_valid, error = validate_block(
            pending, chunks, all_ids, n_classes=vocab.n_classes, signature=signature[0], describe=describe
        )
        if n_valid:
            writer.append(pending[0][0], pending[n_valid - 1][0], preds)
        pending.clear()
        if error is not None:
            writer.commit()
            raise error

    def flush() -> None:
        """Validate what is pending and commit the chunk file (raising the first invalid batch's error)."""
        nonlocal in_chunk
        validate_pending()
        writer.commit()
        in_chunk = 0

    def wait_for_message(since: float, doing: str) -> None:
        """Return once a message can be read; validate and write on the way; raise if ``timeout`` passes."""
        nonlocal drained
        if proc.poll(0):
            return
        if in_chunk and time.perf_counter() + COALESCE_SECONDS - started >= FLUSH_SECONDS:
            flush()  # rather than after the sleep
        elif (len(todo) - received) * per_batch <= 2 * COALESCE_SECONDS:
            validate_pending()  # near the end, while waiting anyway: less to do after the last batch
        # No sleep through the last batch (the phase would end late) or when the pipe was nearly full.
        pause = min(COALESCE_SECONDS, (len(todo) - received - 1) * per_batch)
        if timeout is not None:
            pause = min(pause, since + timeout - time.perf_counter())
        if pause > 0 and drained < proc.pipe_bytes // 2:
            time.sleep(pause)
        drained = 0
        while True:
            now = time.perf_counter()
            limit = math.inf if timeout is None else since + timeout
            due = started + FLUSH_SECONDS if in_chunk else math.inf
            wait = min(limit, due) - now
            if proc.poll(None if wait == math.inf else max(wait, 0.0)):
                return
            if in_chunk and time.perf_counter() >= due:
                flush()
            elif timeout is not None and time.perf_counter() >= limit:
                raise proc.timed_out(timeout, doing=doing)

    predict_time = load_time = 0.0
    cpu_start = time.thread_time()
    cpu = {"parent_s": 0.0, "model_process_s": 0.0, "model_predict_s": 0.0}
    bar = tqdm(
        total=len(work), initial=done_count, unit="sample", desc=f"evaluate {name}", disable=not progress, leave=False
    )
    if todo:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
        proc.send("run", job)
    last = time.perf_counter()  # the previous message's arrival: the per-batch timeout counts from it
    drained = 0  # bytes read since the last sleep
    received, first_sent, per_batch, previous = 0, None, 0.0, -1
    try:
        for k in todo:
            try:
                short = f"batch {k} of {len(chunks)}"
                wait_for_message(last, short)
                message = proc.receive(0, doing=short)
            except PluginError as err:  # timed out or died: name the batch's samples too
                where = describe(k).split(", ", 1)[1]
                flush()
                raise type(err)([p.replace(short, where) for p in err.problems] + [kept]) from None
            if message[0] in ("input_error", "error"):
                where = describe(k).split(", ", 1)[1]
                flush()
                if message[0] == "input_error":
                    raise InvalidInputError([f"cannot read the images of {where}", message[2], kept])
                last_line = message[2].strip().splitlines()[-1]
                raise PluginCrashError(
                    [f"model {name!r} raised {last_line} on {where}", f"model traceback:\n{message[2]}", kept]
                )
            _, index, payload, predict_s, load_s, predict_cpu, child_cpu, sent_at = message
            assert index == k, (index, k)
            if payload.get("sample_ids") is not None:  # the model named its rows: with the ids it saw
                if not real_of:
                    real_of.update(zip(facing, all_ids))
                payload["sample_ids"] = to_real_ids(payload["sample_ids"], real_of)
            last = time.perf_counter()
            first_sent = sent_at if first_sent is None else first_sent
            received += 1
            # Seconds per batch of the model process so far (from its own clock).
            per_batch = (sent_at - first_sent) / (received - 1) if received > 1 else 0.0
            drained += 256 + sum(v.nbytes for v in payload.values() if isinstance(v, np.ndarray))
            if in_chunk and (k != previous + 1 or in_chunk >= FLUSH_BATCHES):
                flush()  # a chunk file holds consecutive batches only
            if not in_chunk:
                started = last
            if not signature:
                signature.append(_signature(payload))
            pending.append((k, payload))
            in_chunk, previous = in_chunk + 1, k
            predict_time += predict_s
            load_time += load_s
            cpu["model_predict_s"] += predict_cpu
            cpu["model_process_s"] = child_cpu
            a, b = chunks[k]
            bar.update(b - a)
            if last - started >= FLUSH_SECONDS:
                flush()
        flush()
    except KeyboardInterrupt:
        proc.kill()
        with suppress(SpbenchError):
            flush()  # keep what is finished, then stop
        raise
    except BaseException:
        proc.kill()  # it may be computing batches that nobody will take
        writer.abort()  # only left open by an error in writing it
        raise
    finally:
        bar.close()
    cpu["parent_s"] = time.thread_time() - cpu_start
    return predict_time, load_time, cpu


def _run_latency(
    proc,
    work,
    path: Path,
    *,
    name,
    timeout,
    n,
    warmup,
    threads,
    use_depth,
    facing_ids: Sequence[str] | None = None,
    inputs: OpaqueInputs | None = None,
) -> None:
    """Time batch-1 predictions in the child; write ``path`` (with the real ids of the timed samples).

    The model sees the opaque ids ``facing_ids`` (default :func:`model_ids` from 0), as in the batches.
    """
    from benchmark.io import write_json_atomic
    from benchmark.latency_measure import pick_latency_samples

    facing = model_ids(len(work)) if facing_ids is None else list(facing_ids)
    picks = pick_latency_samples(len(work), n)
    real_of = {facing[i]: str(work["sample_id"].iloc[i]) for i in picks}

    def opened(source: str, name: str) -> str:
        return source if inputs is None else inputs.path(source, name)

    rows = [
        (
            facing[i],
            opened(str(work["image"].iloc[i]), facing[i]),
            [float(work["gaze_x"].iloc[i]), float(work["gaze_y"].iloc[i])],
            opened(str(work["depth"].iloc[i]), f"{facing[i]}-depth") if use_depth else None,
        )
        for i in picks
    ]
    proc.send("latency", rows, warmup, threads)
    limit = None if timeout is None else timeout * (len(rows) + warmup)
    message = proc.receive(limit, doing="the latency measurement")
    if message[0] == "error":
        raise PluginCrashError(
            [f"model {name!r} raised during the latency measurement (batch size 1)", f"model traceback:\n{message[2]}"]
        )
    _, result, applied = message
    if "sample_ids" in result:
        result = {**result, "sample_ids": [real_of.get(str(s), str(s)) for s in result["sample_ids"]]}
    write_json_atomic(
        path,
        {
            **result,
            "model": name,
            "thread_pinning": applied,
            "cpu": _cpu_info(),
            "note": "batch-1 predict() time on this machine",
        },
    )


# --------------------------------------------------------------------------- merging shards


def _merged_flags(parts) -> dict | None:
    """The shards' flags joined in shard order; None unless every shard carries the same flag names."""
    names = {tuple(sorted(p.flags)) if p.flags else () for p in parts}
    if len(names) != 1 or names == {()}:
        return None
    return {k: np.concatenate([p.flags[k] for p in parts]) for k in next(iter(names))}


def merge_shards(shard_dirs: Sequence[str | Path], out: str | Path, *, vocabulary=None, force: bool = False) -> Path:
    """Join the predictions of shard runs into ``out/predictions.parquet``.

    Checks that the shards come from one plan (same model, split hash, samples),
    that every shard 0..n-1 is present once and that every sample appears
    exactly once.  Returns the merged predictions path.
    """
    from benchmark.errors import InvalidInputError
    from benchmark.io import prepare_output_dir, write_json_atomic
    from benchmark.predictions import Predictions, read_predictions, write_predictions
    from benchmark.vocabulary import load_vocabulary

    dirs = [Path(d) for d in shard_dirs]
    if not dirs:
        raise InvalidInputError("merge: no shard directories given")
    plans, runs, problems = [], [], []
    for d in dirs:
        plan, run = _read_json(d / "plan.json"), _read_json(d / "run.json")
        if not plan:
            problems.append(f"{d}: no plan.json; not an `spbench evaluate --shard` output")
        elif plan.get("shard") is None:
            problems.append(f"{d}: not a shard run (evaluated without --shard)")
        elif not (d / PREDICTIONS_FILE).is_file() or not run:
            problems.append(
                f"{d}: shard {plan['shard'][0]}/{plan['shard'][1]} is unfinished; rerun its "
                "evaluate command to resume it"
            )
        plans.append(plan)
        runs.append(run)
    if problems:
        raise InvalidInputError(problems)
    for key in (
        "spec",
        "model_kwargs",
        "vocabulary",
        "splits",
        "split_hash",
        "all_sample_ids_hash",
        "seed",
        "batch_size",
    ):
        values = {json.dumps(p.get(key), sort_keys=True) for p in plans}
        if len(values) > 1:
            problems.append(
                f"merge: shards disagree on {key!r}: "
                + ", ".join(f"{d} has {_short(p.get(key))}" for d, p in zip(dirs, plans))
            )
    counts = {p["shard"][1] for p in plans}
    if len(counts) > 1:
        problems.append(f"merge: shards were cut into different counts {sorted(counts)}")
    if problems:
        raise InvalidInputError(problems)
    n = counts.pop()
    indices = [p["shard"][0] for p in plans]
    dup = sorted({i for i in indices if indices.count(i) > 1})
    missing = sorted(set(range(n)) - set(indices))
    if dup:
        problems.append(f"merge: shard(s) {dup} given more than once")
    if missing:
        problems.append(f"merge: shard(s) {missing} of {n} missing; evaluate them with --shard i/{n}")
    if problems:
        raise InvalidInputError(problems)

    vocab = vocabulary or load_vocabulary(plans[0]["vocabulary"])
    order = np.argsort(indices)
    parts = [read_predictions(dirs[i] / PREDICTIONS_FILE, vocab) for i in order]
    ids = np.concatenate([p.sample_ids for p in parts])
    expected = [str(s) for s in plans[0]["all_sample_ids"]]
    uniq, counts_ = np.unique(ids, return_counts=True)
    doubled = uniq[counts_ > 1]
    absent = sorted(set(expected) - set(ids.tolist()))
    unknown = sorted(set(ids.tolist()) - set(expected))
    if len(doubled):
        problems.append(f"merge: samples {describe_ids(doubled)} appear in more than one shard")
    if absent:
        problems.append(f"merge: samples {describe_ids(absent)} are in no shard")
    if unknown:
        problems.append(f"merge: samples {describe_ids(unknown)} are not in the evaluated splits")
    if problems:
        raise InvalidInputError(problems)
    # Back in the unsharded work order, so the merged table equals an unsharded run's.
    position = {s: k for k, s in enumerate(ids.tolist())}
    index = np.array([position[s] for s in expected])
    merged = Predictions(
        sample_ids=ids[index],
        probs=np.concatenate([p.probs for p in parts])[index],
        latency_ms=np.concatenate([p.latency_ms for p in parts])[index]
        if all(p.latency_ms is not None for p in parts)
        else None,
        features=np.concatenate([p.features for p in parts])[index]
        if all(p.features is not None for p in parts)
        else None,
        flags={k: v[index] for k, v in flags.items()} if (flags := _merged_flags(parts)) else None,
    )
    out = prepare_output_dir(out, force=force)
    path = write_predictions(out / PREDICTIONS_FILE, merged, vocab)
    truths = [d / "truth.csv" for d in (dirs[i] for i in order) if (d / "truth.csv").is_file()]
    if len(truths) == len(dirs):
        import pandas as pd

        from benchmark.io import write_table_atomic

        truth = pd.concat([pd.read_csv(t, dtype={"sample_id": str}) for t in truths], ignore_index=True)
        write_table_atomic(out / "truth.csv", truth.set_index("sample_id").loc[expected].reset_index())
    first = dirs[order[0]]
    if (first / "latency.json").is_file():
        shutil.copyfile(first / "latency.json", out / "latency.json")
    run = dict(runs[order[0]])
    run.update(
        {
            "shard": None,
            "n_samples": len(expected),
            "merged_from": [
                {"dir": str(dirs[i]), "shard": plans[i]["shard"], "wall_time_s": runs[i].get("total_wall_time_s")}
                for i in order
            ],
            "wall_time_s": float(sum(r.get("total_wall_time_s") or 0.0 for r in runs)),
            "predict_time_s": float(sum(r.get("predict_time_s") or 0.0 for r in runs)),
            "n_samples_per_split": {
                s: int(sum((r.get("n_samples_per_split") or {}).get(s, 0) for r in runs)) for s in plans[0]["splits"]
            },
        }
    )
    write_json_atomic(out / "run.json", run)
    return path
