"""The parent's side of a run's phases in the model process: fit, the image cache, the batches, latency.

:func:`_run_fit` hands ``fit`` its data (:func:`fit_data`: real train, opaque
val); :func:`_attach_image_cache` builds or opens the decoded-image cache and
gives the child a link to it; :func:`_run_batches` is the batch loop (the
child predicts, this side validates and writes chunk files every
~:data:`FLUSH_SECONDS`); :func:`_run_latency` times batch-1 predictions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from contextlib import suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spbench.data.image_cache import ImageCacheUnavailable, ensure_cache
from spbench.errors import InvalidInputError, PluginCrashError, PluginError, SpbenchError, describe_ids
from spbench.io import write_json_atomic
from spbench.run.chunks import ChunkWriter
from spbench.run.files import CHUNK_DIR, RunFiles
from spbench.run.inputs import OpaqueInputs
from spbench.run.plan import draw_secret, model_ids, secret_ids, secret_order, to_real_ids
from spbench.run.process import ModelProcess
from spbench.run.provenance import _cpu_info
from spbench.run.validate import Signature, _signature, validate_block
from spbench.system.timing import pick_latency_samples
from spbench.wording import option

if TYPE_CHECKING:
    import pandas as pd

    from spbench.vocabulary import Vocabulary

#: Validated batches are written as one chunk file once they cover about this many seconds
#: of the model's work (a ``kill -9`` loses at most that), ...
FLUSH_SECONDS = 0.5
#: ... or this many batches, whichever comes first.
FLUSH_BATCHES = 256
#: When no batch output is waiting, the runner sleeps this long before it waits for one, so
#: that it wakes up once for several batches of a fast model (see :func:`_run_batches`).
COALESCE_SECONDS = 0.05
#: Seconds ``fit(train, val)`` may take unless told otherwise (``--fit-timeout``).
DEFAULT_FIT_TIMEOUT = 3600.0


def fit_data(
    samples: pd.DataFrame,
    vocab: Vocabulary,
    name: str,
    inputs: OpaqueInputs | None = None,
    secret: bytes | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """What ``fit(train, val)`` receives (as the dicts the child turns into LabelledSamples).

    ``train`` is seen training data: real ids, labels, grasp and object types.
    ``val`` keeps images, focus and labels (for model selection) but not what
    could name its objects or join it to the predicted batches: its ids are
    opaque and drawn from the run's ``secret`` (``v`` + 16 hex digits,
    :func:`~spbench.run.plan.secret_ids`, unrelated to the ``q...`` ids of the
    batches), its rows come in the secret's order, not by sample id, and its
    object types are withheld (empty strings).  ``train`` keeps its fixed
    order (by sample id), so a model's training does not depend on the secret.  With ``inputs``, the val
    images are given under their opaque ids' names, since their paths name the
    objects.  Where the samples have an ``objects`` column (GraspSynth), ``train``'s
    extra also holds ``yolo_labels`` (:func:`train_yolo_labels`; never for ``val``).
    """

    def part(split: str, hide: bool) -> dict[str, Any]:
        rows = samples[samples["split"] == split].sort_values("sample_id", kind="stable")
        if hide:  # the val rows in the secret's order: the order of the shipped split files says nothing
            key = secret if secret is not None else draw_secret()
            rows = rows.iloc[secret_order(key, rows["sample_id"].astype(str).tolist(), "val")]
        if "grasp_type" not in rows.columns or "object_type" not in rows.columns:
            raise PluginError(
                f"model {name!r} wants training (fit) but the samples carry no labels; "
                f"pass {option('no_fit')} or provide grasp_type and object_type"
            )
        n = len(rows)
        opaque = secret_ids(secret if secret is not None else draw_secret(), rows["sample_id"].astype(str), "v")
        paths = rows["image"].astype(str).tolist()
        if inputs is not None:  # copies in the model's inputs folder: the sandbox shows nothing else
            key = secret if secret is not None else draw_secret()
            names = opaque if hide else secret_ids(key, rows["sample_id"].astype(str), "t")
            paths = inputs.paths(paths, names)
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


def train_yolo_labels(rows: pd.DataFrame, vocab: Vocabulary) -> list[list[str]]:
    """Per training row, the YOLO label lines ``"k cx cy w h"`` (normalised; k = the vocabulary
    index of the object's grasp type) of its objects of seen types (those of ``rows``), from the
    ``objects`` column: boxes of other types are dropped, so no unseen type's label reaches fit."""
    from spbench.data.export import yolo_lines  # lazy: not in the model process (export loads pandas)

    seen = set(rows["object_type"].astype(str))
    class_of = {g: k for k, g in enumerate(vocab.ids)}
    return [yolo_lines(o, class_of, allowed_types=seen) if isinstance(o, str) else [] for o in rows["objects"]]


def focus_of(samples: pd.DataFrame) -> str:
    """``"none"`` for samples without gaze (a ``focus`` column of ``none``), else ``"gaze"``."""
    if "focus" in samples.columns and (samples["focus"].astype(str) == "none").all():
        return "none"
    return "gaze"


def _run_fit(
    proc: ModelProcess,
    samples: pd.DataFrame,
    vocab: Vocabulary,
    name: str,
    *,
    timeout: float | None = DEFAULT_FIT_TIMEOUT,
    inputs: OpaqueInputs | None = None,
    secret: bytes | None = None,
) -> float:
    train, val = fit_data(samples, vocab, name, inputs, secret)
    if not train["sample_ids"]:
        raise PluginError(
            f"model {name!r} wants training (fit) but the samples have no train split; "
            f"pass {option('no_fit')} or use a split with training samples"
        )
    proc.send("fit", train, val)
    message = proc.receive(timeout, doing="training (fit)", limit="fit_timeout")
    if message[0] == "error":
        raise PluginCrashError([f"model {name!r} raised in fit(train, val)", f"model traceback:\n{message[2]}"])
    return float(message[1])


def _attach_image_cache(
    proc: ModelProcess,
    work: pd.DataFrame,
    resolution: Sequence[int] | None,
    *,
    root: str | Path | None,
    progress: bool,
    timeout: float | None,
    inputs: OpaqueInputs | None = None,
    order: Sequence[int] | np.ndarray | None = None,
) -> dict[str, Any]:
    """Open (or build) the decoded-image cache of ``work`` and give the child a fresh copy of its rows in
    the run's ``order`` (row p = work row ``order[p]``); what run.json records.

    The cache itself (its ``index.json`` lists the sample ids beside the array) never reaches the model:
    it gets a copy of the pixels alone, in the inputs folder, so a model that writes into its input
    changes nothing another run reads.  Falls back to decoding per batch (``used: False`` with the
    reason) when the images cannot share one array or the cache cannot be written or opened.
    """
    size = None if resolution is None else (int(resolution[0]), int(resolution[1]))
    try:
        cache = ensure_cache(
            work["image"].astype(str).tolist(),
            size,
            sample_ids=work["sample_id"].astype(str).tolist(),
            root=root,
            progress=progress,
        )
    except ImageCacheUnavailable as exc:
        return {"used": False, "reason": f"the images differ in size and the model takes native sizes ({exc})"}
    except OSError as exc:
        return {"used": False, "reason": f"cannot write the image cache ({exc})"}
    order = np.arange(len(work)) if order is None else np.asarray(order)
    if inputs is None:
        raise ValueError("the image cache reaches the model only as a copy in its inputs folder")
    try:
        array_path = inputs.copy_rows(np.asarray(cache.images), order)
    except OSError as exc:
        return {"used": False, "reason": f"cannot copy the images for the model ({exc})"}
    proc.send("cache", array_path, (len(order), *cache.images.shape[1:]))
    message = proc.receive(timeout, doing="opening the image cache")
    if not message[1]:
        return {
            "used": False,
            "reason": "the model process cannot open the image cache: " + message[2].strip().splitlines()[-1],
        }
    return {**cache.info(), "model_sees": "a fresh copy of the pixels, in the run's order"}


def _run_batches(
    proc: ModelProcess,
    work: pd.DataFrame,
    chunks: list[tuple[int, int]],
    todo: list[int],
    out: Path,
    *,
    vocab: Vocabulary,
    name: str,
    timeout: float | None,
    use_depth: bool,
    progress: bool,
    done_count: int,
    tqdm: Callable[..., Any],  # tqdm.tqdm (an untyped library)
    cached: bool = False,
    ids: list[str] | None = None,
    facing_ids: list[str] | None = None,
    fingerprint: str | None = None,
    inputs: OpaqueInputs | None = None,
    files: RunFiles | None = None,
) -> tuple[float, float, dict[str, Any]]:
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
    so chunks, errors and the table hold real ids.  ``files``: the run's list of
    its files, where each chunk file is named before it is written.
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
    max_features = getattr(getattr(proc, "limits", None), "features_per_sample", None)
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

    pending: list[tuple[int, dict[str, Any]]] = []  # received, not yet validated
    signature: list[Signature] = []  # of the first batch's output
    writer = ChunkWriter(out, vocab, fingerprint, files)
    in_chunk, started = 0, 0.0  # batches since the last commit, and when the first of them arrived
    drained = 0  # bytes read since the last sleep

    def validate_pending() -> None:
        """Validate the pending batches, append them to the open chunk file; on an error commit the rest."""
        if not pending:
            return
        preds, n_valid, error = validate_block(
            pending, chunks, all_ids, n_classes=vocab.n_classes, signature=signature[0], describe=describe
        )
        if n_valid:
            assert preds is not None  # validate_block gives predictions for n_valid > 0 batches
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
            if index != k:
                raise PluginCrashError(f"model {name!r}: the model process answered batch {index} for batch {k}")
            features = payload.get("features")
            if max_features and isinstance(features, np.ndarray) and features.ndim == 2:
                if features.shape[1] > max_features:
                    flush()
                    raise PluginError(
                        [
                            f"{describe(k)}: features of {features.shape[1]} values per sample; at most "
                            f"{max_features} (raise it with --limit features=N)",
                            kept,
                        ]
                    )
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
    proc: ModelProcess,
    work: pd.DataFrame,
    path: Path,
    *,
    name: str,
    timeout: float | None,
    n: int,
    warmup: int,
    threads: int,
    use_depth: bool,
    facing_ids: Sequence[str] | None = None,
    inputs: OpaqueInputs | None = None,
) -> None:
    """Time batch-1 predictions in the child; write ``path`` (with the real ids of the timed samples).

    The model sees the opaque ids ``facing_ids`` (default :func:`model_ids` from 0), as in the batches.
    """
    facing = model_ids(len(work)) if facing_ids is None else list(facing_ids)
    picks = pick_latency_samples(len(work), n)
    real_of = {facing[i]: str(work["sample_id"].iloc[i]) for i in picks}

    def opened(column: str, suffix: str = "") -> list[str]:
        sources = [str(work[column].iloc[i]) for i in picks]
        return sources if inputs is None else inputs.paths(sources, [facing[i] + suffix for i in picks])

    images = opened("image")
    depths: Sequence[str | None] = opened("depth", "-depth") if use_depth else [None] * len(picks)
    rows = [
        (facing[i], image, [float(work["gaze_x"].iloc[i]), float(work["gaze_y"].iloc[i])], depth)
        for i, image, depth in zip(picks, images, depths)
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
