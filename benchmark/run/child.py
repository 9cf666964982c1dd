"""The model process: what runs in the child that :class:`spbench.run.process.ModelProcess` starts.

Started as ``python -m spbench.run TASK_FD RESULT_FD`` (inside the sandbox of
:mod:`spbench.run.sandbox` where the machine has one), it reads its settings
from the first task, caps itself (:func:`~spbench.run.sandbox.apply_limits`),
isolates itself (process group, subreaper, no network: :func:`_isolate_child`),
and only then resolves and imports the plugin (:func:`main`): every line of
plugin code runs here, never in the runner.  It answers the parent's tasks
(:func:`_child_main`): open the image array, ``run`` a list of batches
(:func:`_child_run`, one ``result`` message per batch, which is also the
heartbeat of the per-batch timeout), ``fit``, ``check`` (``spbench models
check``) and the latency measurement.  Both directions are
:class:`spbench.run.wire.Channel` frames: no pickle.
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import sys
import time
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import suppress
from dataclasses import dataclass
from typing import Any

import numpy as np

from spbench.data.image_cache import load_depths, load_images
from spbench.errors import SpbenchError
from spbench.plugin import (
    Batch,
    GraspModel,
    LabelledSamples,
    ModelMetadata,
    check_model,
    is_trainable,
    metadata_problems,
    model_options,
)
from spbench.run import wire
from spbench.run.registry import load_model, load_object
from spbench.run.sandbox import apply_limits
from spbench.system.devices import constructor_kwargs, declared_preference, resolve_device, synchronizer
from spbench.system.timing import measure_latency

#: Without the image cache: batches the model process decodes ahead (in a loader thread)
#: of the one the model predicts.
PREFETCH = 3
#: Threads decoding images in the model process (overlapping with predict).
DECODE_THREADS = min(4, os.cpu_count() or 1)


def _to_numpy(value: object) -> np.ndarray | dict[Any, Any] | None:
    """numpy view of an array-like (torch tensors included, without importing torch); a dict (the
    flags) maps each value."""
    if value is None:
        return None
    if isinstance(value, dict):
        return {k: _to_numpy(v) for k, v in value.items()}
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value)


def _die_with_parent() -> None:
    """Linux: have the kernel kill this child when the parent dies (e.g. ``kill -9``)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes  # lazy: a Python built without _ctypes runs everything else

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


def _isolate_child(network: bool, *, sandboxed: bool = False) -> dict[str, Any]:
    """What the model process does to itself before the plugin is imported; returns what run.json records.

    - its own process group, and on Linux a *child subreaper*: every process the
      model starts, even one that double-forks or calls ``setsid``, stays its
      descendant, so the parent can find and kill them all at the end
      (:meth:`ModelProcess.kill_descendants`); in the sandbox its pid namespace
      ends with it, taking every process inside along;
    - without ``network``: in the sandbox, bubblewrap's network namespace; unsandboxed, on Linux, a new
      network namespace (only a loopback device that is down), through a user namespace where the process
      is not root.  Where the OS refuses, the reason is recorded.
    """
    info: dict[str, Any] = {"process_group": False, "subreaper": False, "network": "not isolated"}
    with suppress(OSError):
        os.setpgid(0, 0)
        info["process_group"] = True
    if sandboxed:
        info["process_group"] = True  # bubblewrap's --new-session
    if not sys.platform.startswith("linux"):
        info["network"] = "not isolated: no network namespaces on this OS"
        return info
    try:
        import ctypes  # lazy: a Python built without _ctypes runs everything else

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        if libc.prctl(36, 1, 0, 0, 0) == 0:  # PR_SET_CHILD_SUBREAPER
            info["subreaper"] = True
        if network:
            info["network"] = "allowed (--allow-network)"
            return info
        if sandboxed:
            info["network"] = "none (network namespace of the sandbox)"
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


def _close_other_fds(keep: set[int]) -> None:
    """Close every inherited descriptor but stdin/stdout/stderr and ``keep``."""
    with suppress(OSError):
        for name in os.listdir("/proc/self/fd"):
            fd = int(name)
            if fd > 2 and fd not in keep:
                with suppress(OSError):
                    os.close(fd)


def main(argv: list[str] | None = None) -> int:
    """``python -m spbench.run.child TASK_FD RESULT_FD``: the model process (see the module)."""
    args = list(sys.argv[1:] if argv is None else argv)
    tasks = wire.Channel(int(args[0]), None)
    results = wire.Channel(None, int(args[1]))
    _close_other_fds({int(args[0]), int(args[1])})
    _die_with_parent()
    start = tasks.receive(None)
    _, options = start
    limits_applied = apply_limits(options.get("limits") or {})
    isolation = _isolate_child(bool(options.get("network")), sandboxed=bool(options.get("sandboxed")))
    isolation["limits_applied"] = limits_applied
    if options.get("mode") == "describe":
        _describe(options["spec"], results)
        return 0
    _child_main(
        options["spec"], options.get("model_kwargs") or {}, int(options.get("seed", 0)), tasks, results, isolation
    )
    return 0


def _describe(spec: str, results: wire.Channel) -> None:
    """Import what ``spec`` names (without constructing it) and send its metadata or the problems."""
    try:
        target = load_object(spec)
        parsed, problems = metadata_problems(getattr(target, "metadata", None), source=spec)
        # the options its constructor takes (read here, in the model process: it is the plugin's code)
        options = [dataclasses.asdict(o) for o in model_options(target)]
        if parsed is None:
            results.send(("described", None, problems, options))
        else:
            results.send(("described", parsed.model_dump(mode="json"), [], options))
    except SpbenchError as err:
        results.send(("described", None, err.problems))
    except BaseException:
        results.send(("described", None, [f"loading model {spec!r} failed:\n{_format_exc()}"]))


def _child_main(
    spec: str,
    model_kwargs: dict[str, Any],
    seed: int,
    tasks: wire.Channel,
    results: wire.Channel,
    isolation: dict[str, Any],
) -> None:
    """Load the model, then answer tasks until told to stop (or the task pipe ends)."""
    _seed_everything(seed)
    try:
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
    results.send(
        (
            "ready",
            metadata.model_dump(mode="json"),
            {**_child_environment(), "device": device, "isolation": isolation},
            is_trainable(model),
        )
    )

    cached = None  # the inputs folder's copy of the image array once the parent names it
    while True:
        try:
            task = tasks.receive(None)
        except (EOFError, OSError, wire.MalformedMessage):
            return
        kind = task[0]
        if kind == "stop":
            return
        if kind == "cache":
            try:
                # Copy-on-write: batches are writable views (a model may modify its input)
                # and nothing reaches the file (a copy made for this run, read-only in the sandbox).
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
        elif kind == "check":
            _, n, check_seed = task
            try:
                results.send(("checked", *_check_outputs(model, metadata, int(n), int(check_seed))))
            except BaseException:
                results.send(("error", -3, _format_exc()))
        elif kind == "latency":
            _, rows, warmup, threads = task
            try:
                batches = [
                    Batch(
                        images=load_images([p], resolution),
                        focus=np.asarray([f], np.float32),
                        sample_ids=(i,),
                        depth=None if d is None else load_depths([d]),
                    )
                    for i, p, f, d in rows
                ]
                result, applied = measure_latency(
                    model, batches, warmup=warmup, threads=threads, synchronize=synchronizer(device)
                )
                results.send(("latency_done", {**result.to_dict(), "device": device}, applied))
            except BaseException:
                results.send(("error", -2, _format_exc()))


def synthetic_batch(n: int, resolution: tuple[int, int] | None, rng: np.random.Generator) -> Batch:
    """``n`` random RGB images (64x64 unless the model declares a resolution), focus points and depth maps."""
    h, w = resolution or (64, 64)
    images = rng.integers(0, 256, size=(n, h, w, 3), dtype=np.uint8)
    focus = rng.uniform(0.2, 0.8, size=(n, 2)).astype(np.float32)
    return Batch(
        images=images,
        focus=focus,
        sample_ids=tuple(f"synthetic-{i}" for i in range(n)),
        depth=rng.uniform(0.2, 1.5, size=(n, h, w)).astype(np.float32),
    )


def _check_outputs(
    model: GraspModel, metadata: ModelMetadata, n: int, seed: int
) -> tuple[dict[str, Any], list[dict[str, Any]], list[str], bool]:
    """``spbench models check`` in the model process: predict ``n`` synthetic images as one batch and one
    by one; the outputs (payload dicts) go to the parent, which validates them."""
    batch = synthetic_batch(n, metadata.input_resolution, np.random.default_rng(seed))
    if not metadata.uses_depth:
        batch = Batch(images=batch.images, focus=batch.focus, sample_ids=batch.sample_ids)

    def run(b: Batch, what: str) -> dict[str, Any]:
        try:
            output: object = model.predict(b)  # a plugin's: checked below
        except Exception as exc:
            return {
                "error": f"model {metadata.name!r} raised {type(exc).__name__}: {exc} on {what}",
                "traceback": _format_exc(),
            }
        if isinstance(output, dict):
            output = _DictOutput(**output)
        if not hasattr(output, "probs"):
            return {
                "error": f"model {metadata.name!r}: predict returned a {type(output).__name__} on {what}; "
                "expected ModelOutput(probs=..., features=None, latency_ms=None)"
            }
        return {k: _to_numpy(getattr(output, k, None)) for k in ("probs", "features", "latency_ms", "sample_ids")}

    singles = []
    for i in range(n):
        one = Batch(
            images=batch.images[i : i + 1],
            focus=batch.focus[i : i + 1],
            sample_ids=batch.sample_ids[i : i + 1],
            depth=None if batch.depth is None else batch.depth[i : i + 1],
        )
        singles.append(run(one, f"synthetic image {i} alone"))
    return run(batch, f"a batch of {n} synthetic images"), singles, list(batch.sample_ids), is_trainable(model)


def _child_run(
    model: GraspModel,
    job: dict[str, Any],
    resolution: tuple[int, int] | None,
    cached: np.ndarray | None,
    results: wire.Channel,
) -> None:
    """Predict the batches of one ``run`` task in order, sending one ``result`` message per batch.

    The per-batch message is also the heartbeat the parent's per-batch timeout
    waits for.  With the image cache (``cached``) a batch's images are a view of
    the memmap, made here in no time; otherwise a loader thread decodes up to
    :data:`PREFETCH` batches ahead while the model predicts.  The first failing
    batch ends the run with an ``input_error`` or ``error`` message.
    """
    ids, focus, paths, depth_paths = job["ids"], job["focus"], job["paths"], job["depth"]
    decoders = None
    if cached is not None:
        cached = np.asarray(cached)  # a plain ndarray view of the memmap: slicing it costs less

    def prepare(a: int, b: int) -> tuple[Batch, float]:
        start = time.perf_counter()
        depth = load_depths(depth_paths[a:b]) if depth_paths is not None else None
        images: np.ndarray | list[np.ndarray]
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
        decoders = ThreadPoolExecutor(max_workers=DECODE_THREADS, thread_name_prefix="spbench-decode")
        loader = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spbench-load")
        window: list[Future[tuple[Batch, float]] | None] = [loader.submit(prepare, a, b) for _, a, b in todo[:PREFETCH]]
    try:
        for position, (k, a, b) in enumerate(todo):
            try:
                if loader is None:
                    batch, load_s = prepare(a, b)
                else:
                    pending = window[position]
                    assert pending is not None  # each future is taken once, in order
                    batch, load_s = pending.result()
                    window[position] = None
                    if position + PREFETCH < len(todo):
                        _, a2, b2 = todo[position + PREFETCH]
                        window.append(loader.submit(prepare, a2, b2))
            except BaseException:
                results.send(("input_error", k, _format_exc()))
                return
            try:
                start, start_cpu = time.perf_counter(), time.process_time()
                output: object = model.predict(batch)  # a plugin's: checked below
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


def _labelled(data: dict[str, Any], resolution: tuple[int, int] | None) -> LabelledSamples:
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


def _child_environment() -> dict[str, Any]:
    """What only the model process knows: accelerators of the libraries the model imported."""
    info: dict[str, Any] = {"torch": None, "gpus": []}
    torch = sys.modules.get("torch")
    if torch is not None:
        info["torch"] = getattr(torch, "__version__", "?")
        try:
            if torch.cuda.is_available():
                info["gpus"] = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
        except Exception:
            pass
    return info
