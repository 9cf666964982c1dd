"""The evaluation runner: a model plugin, a samples table -> a predictions table.

What it guarantees:

- **Isolation.**  The model runs in a child process (``python -m spbench.run``,
  started with :mod:`subprocess` inside the bubblewrap sandbox of
  :mod:`spbench.run.sandbox` where the machine has one; run.json ``sandbox``)
  that alone resolves, imports and runs the plugin.  It receives the list of
  batches to compute in one message and makes them itself (slices of a fresh
  copy of the decoded images, or copied files); each batch's output streams
  back as one small frame of JSON and arrays (:mod:`spbench.run.wire`), which
  is also the heartbeat of the per-batch timeout.  An exception in the model
  comes back with the model's own traceback and the failing batch's sample
  ids; a batch that takes longer than ``timeout`` seconds stops the child.
- **Validation.**  Every batch is checked against PROTOCOL §3 in the parent
  (:func:`spbench.tables.predictions.validate_output`) before it is kept; the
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
  table equals an uninterrupted run's.  ``force=True`` starts over: it removes
  only the files spbench listed in ``OUT/.spbench-files.json`` (each before it
  was written, :mod:`spbench.run.files`), never a person's file or through a link.
- **Sharding.**  ``shard=(i, n)`` evaluates the i-th of n contiguous slices
  (0-based) of the deterministic work order; :func:`merge_shards` joins them
  and checks that every sample appears exactly once.

Outputs in ``OUT``: ``predictions.parquet`` (the scoring core's table),
``truth.csv`` (when the samples carry labels), ``latency.json`` (measured
batch-1 latency, see :mod:`spbench.system.timing`) and ``run.json``
(model metadata, versions, machine, git commit, seeds, split hash, wall time).

The samples table (a DataFrame) has columns ``sample_id``, ``split``
(``train``/``val``/``test``), ``image`` (path to an RGB image), ``gaze_x``,
``gaze_y`` (normalised, in [0, 1]), optionally ``depth`` (``.npy`` in metres
or a 16-bit PNG in millimetres), ``object_type`` and ``grasp_type``.  Only
pixels and gaze reach the model (PROTOCOL §3): the sample ids it sees are
opaque and the batches come in an order, both drawn from a secret the runner
keeps (:func:`~spbench.run.plan.secret_ids`, :func:`~spbench.run.plan.secret_order`),
because real ids may name the object (``gs1-apple-0003``) and the sorted work
order is public; the runner maps them back and writes the table in the work order.

Modules, by concern (this package re-exports their public names):

- :mod:`spbench.run.plan`        the work order, shards, batches, opaque ids, the plan's fingerprint
- :mod:`spbench.run.child`       the model process itself (isolation, loading, answering tasks)
- :mod:`spbench.run.process`     the parent's handle on it (:class:`ModelProcess`: environment, timeouts, killing)
- :mod:`spbench.run.sandbox`     the bubblewrap sandbox around it and its limits (:class:`SandboxLimits`)
- :mod:`spbench.run.inputs`      the model's input files under opaque names (:class:`OpaqueInputs`)
- :mod:`spbench.run.chunks`      the output folder: lock, plan file, chunk files, reading them back
- :mod:`spbench.run.files`       the list of the files a run wrote, and the ``force`` that removes only those
- :mod:`spbench.run.validate`    checking batch outputs (:func:`validate_block`)
- :mod:`spbench.run.batches`     the phases in the model process: fit, image cache, batches, latency
- :mod:`spbench.run.provenance`  versions, machine and git commits for run.json
- :mod:`spbench.run.evaluate`    :func:`evaluate`, which ties them together
- :mod:`spbench.run.merge`       :func:`merge_shards`

Image decoding (:func:`~spbench.data.image_cache.load_images`, ``load_depths``) lives in
:mod:`spbench.data.image_cache`, spec checking (:func:`~spbench.run.registry.check_spec`) in
:mod:`spbench.run.registry`, and the two errors of a failing model
(:class:`~spbench.errors.PluginTimeoutError`, :class:`~spbench.errors.PluginCrashError`)
in :mod:`spbench.errors`.  The former ``runner`` module remains, as a re-export for old imports.
"""

from __future__ import annotations

from spbench.errors import PluginCrashError, PluginTimeoutError
from spbench.run.batches import (
    COALESCE_SECONDS,
    DEFAULT_FIT_TIMEOUT,
    FLUSH_BATCHES,
    FLUSH_SECONDS,
    fit_data,
    focus_of,
    train_yolo_labels,
)
from spbench.run.child import DECODE_THREADS, PREFETCH
from spbench.run.chunks import (
    CHUNK_PLAN_KEY,
    ChunkWriter,
    ForeignChunkError,
    chunk_files,
    finished_chunks,
    lock_output,
    read_chunks,
    write_chunk,
)
from spbench.run.evaluate import RunResult, evaluate
from spbench.run.files import CHUNK_DIR, INPUTS_DIR, LOCK_FILE, RUN_FILES
from spbench.run.inputs import OpaqueInputs
from spbench.run.merge import merge_shards
from spbench.run.plan import (
    PLAN_VERSION,
    SAMPLE_COLUMNS,
    SPLIT_ORDER,
    chunk_bounds,
    ids_hash,
    model_ids,
    parse_shard,
    plan_fingerprint,
    samples_problems,
    shard_bounds,
    to_real_ids,
    work_order,
)
from spbench.run.process import CHILD_ENV_KEEP, DEFAULT_LOAD_TIMEOUT, ModelProcess, child_environment, descendants
from spbench.run.provenance import environment_info, git_commit
from spbench.run.sandbox import SandboxLimits, sandbox_status, sandboxed, unsandboxed_reason
from spbench.run.validate import validate_block
from spbench.tables.predictions import PREDICTIONS_FILE

__all__ = [
    "CHILD_ENV_KEEP",
    "CHUNK_DIR",
    "CHUNK_PLAN_KEY",
    "COALESCE_SECONDS",
    "ChunkWriter",
    "DECODE_THREADS",
    "DEFAULT_FIT_TIMEOUT",
    "DEFAULT_LOAD_TIMEOUT",
    "FLUSH_BATCHES",
    "FLUSH_SECONDS",
    "ForeignChunkError",
    "INPUTS_DIR",
    "LOCK_FILE",
    "ModelProcess",
    "OpaqueInputs",
    "PLAN_VERSION",
    "PREDICTIONS_FILE",
    "PREFETCH",
    "PluginCrashError",
    "PluginTimeoutError",
    "RUN_FILES",
    "RunResult",
    "SandboxLimits",
    "SAMPLE_COLUMNS",
    "SPLIT_ORDER",
    "child_environment",
    "chunk_bounds",
    "chunk_files",
    "descendants",
    "environment_info",
    "evaluate",
    "finished_chunks",
    "fit_data",
    "focus_of",
    "git_commit",
    "ids_hash",
    "lock_output",
    "merge_shards",
    "model_ids",
    "parse_shard",
    "plan_fingerprint",
    "read_chunks",
    "samples_problems",
    "sandbox_status",
    "sandboxed",
    "shard_bounds",
    "to_real_ids",
    "train_yolo_labels",
    "unsandboxed_reason",
    "validate_block",
    "work_order",
    "write_chunk",
]
