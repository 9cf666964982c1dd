"""A run's output folder: its lock, its plan file, and the chunk files that make it resumable.

Predictions are written as atomic Arrow IPC chunk files
``OUT/chunks/chunk-00012-00040.arrow`` (batches 12 to 40; :class:`ChunkWriter`,
:func:`write_chunk`), each recording the plan's fingerprint; on resume
:func:`finished_chunks` keeps the intact ones of this plan (and refuses another
plan's, :class:`ForeignChunkError`), and :func:`read_chunks` joins them into
the validated table.  :func:`lock_output` holds ``OUT/.spbench.lock`` for the
whole run; :func:`_prepare` creates the folder for a plan or resumes it.  Every
file is listed in ``OUT/.spbench-files.json`` before it is made
(:mod:`spbench.run.files`), and ``force`` removes only the listed files.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from spbench.errors import InvalidPredictionsError, OutputExistsError
from spbench.io import prepare_output_dir, write_json_atomic
from spbench.run.files import (
    CHUNK_DIR,
    FILES_LIST,
    INPUTS_DIR,
    LOCK_FILE,
    RUN_FILES,
    Cleared,
    RunFiles,
    clear_run,
    well_known_files,
)
from spbench.run.plan import _describe_plan, _read_json, _short, plan_fingerprint
from spbench.tables.predictions import FLAG_PREFIX, PREDICTIONS_FILE, Predictions, validate_output
from spbench.wording import option

if TYPE_CHECKING:
    import pyarrow as pa

    from spbench.vocabulary import Vocabulary

#: Arrow schema metadata key of a chunk file: the fingerprint of the plan that wrote it.
CHUNK_PLAN_KEY = b"spbench_plan"


@contextmanager
def lock_output(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` (``OUT/.spbench.lock``, fcntl) for the block; refuse if another run has it."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_FILE
    try:
        import fcntl  # lazy: POSIX only (the ImportError below is the other platforms)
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
                f"it to finish, or choose another {option('out')}"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {platform.node()}\n")
        handle.flush()
        yield
    finally:
        handle.close()  # releases the lock


class ForeignChunkError(OutputExistsError):
    """A chunk file in ``OUT/chunks`` was written by a run of another plan."""


def _chunk_path(out: Path, first: int, last: int | None = None) -> Path:
    """``chunk-00012.arrow`` holds batch 12; ``chunk-00012-00040.arrow`` batches 12 to 40 (inclusive)."""
    name = f"chunk-{first:05d}" if last is None or last == first else f"chunk-{first:05d}-{last:05d}"
    return out / CHUNK_DIR / f"{name}.arrow"


def chunk_files(out: Path) -> list[tuple[int, int, Path]]:
    """(first batch, last batch, path) of the chunk files in ``out``, by first batch; other names ignored."""
    found: list[tuple[int, int, Path]] = []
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


def _chunk_table(predictions: Predictions, vocabulary: Vocabulary, fingerprint: str | None = None) -> pa.Table:
    """Validated predictions as an Arrow table with the predictions-table columns (and the plan's fingerprint)."""
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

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
    17 ms through :func:`spbench.tables.predictions.write_predictions` (pandas +
    fsync), which matters on a shared machine where this CPU time is taken
    from the model.  :meth:`commit` renames the temp file to
    ``chunk-FIRST-LAST.arrow``: a killed process never leaves a half-written
    chunk under a final name (temp files are removed on resume), and after a
    power loss a damaged chunk is detected and recomputed (see
    :func:`finished_chunks`).  The final table is written once, with fsync, by
    ``write_predictions``.  Both names are listed in the run's ``files``
    (:class:`~spbench.run.files.RunFiles`) before they exist: the temporary
    file's (one per process) when it is first opened, each chunk's before its rename.
    """

    def __init__(
        self, out: Path, vocabulary: Vocabulary, fingerprint: str | None = None, files: RunFiles | None = None
    ) -> None:
        self.out, self.vocabulary, self.fingerprint = out, vocabulary, fingerprint
        self.files = files if files is not None else RunFiles(out)
        self.first: int | None = None
        self.last: int | None = None
        self._tmp: Path | None = None
        self._sink: pa.OSFile | None = None
        self._writer: pa.ipc.RecordBatchFileWriter | None = None
        self._schema: pa.Schema | None = None

    def append(self, first: int, last: int, predictions: Predictions) -> None:
        """Add batches ``first..last`` (right after those already in the file) to the open file."""
        import pyarrow as pa  # lazy: not in the model process (~0.5 s)

        table = _chunk_table(predictions, self.vocabulary, self.fingerprint)
        if self._writer is not None and (
            self.last is None or first != self.last + 1 or not table.schema.equals(self._schema)
        ):
            self.commit()
        if self._writer is None:
            self._tmp = self.out / CHUNK_DIR / f".chunk-writing.{os.getpid()}.tmp"
            self.files.add_paths([self._tmp])
            self._sink = pa.OSFile(str(self._tmp), "wb")
            self._writer = pa.ipc.new_file(self._sink, table.schema)
            self._schema, self.first = table.schema, first
        writer = self._writer
        writer.write_table(table)
        self.last = last

    def commit(self) -> Path | None:
        """Close the file and give it its final name; None if nothing was appended."""
        if self._writer is None:
            return None
        assert self._sink is not None and self._tmp is not None and self.first is not None and self.last is not None
        self._writer.close()
        self._sink.close()
        path = _chunk_path(self.out, self.first, self.last)
        self.files.add_paths([path])
        os.replace(self._tmp, path)
        self._tmp = self._sink = self._writer = None
        self.first = self.last = None
        return path

    def abort(self) -> None:
        """Drop the open file (after an error in writing it)."""
        for closable in (self._writer, self._sink):
            if closable is not None:
                with suppress(Exception):
                    closable.close()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
        self._tmp = self._sink = self._writer = None
        self.first = self.last = None


def write_chunk(
    path: Path,
    predictions: Predictions,
    vocabulary: Vocabulary,
    fingerprint: str | None = None,
    files: RunFiles | None = None,
) -> Path:
    """Write validated predictions as one Arrow IPC chunk file at once (temp file + rename);
    with ``files`` (the run's list), both names are listed first."""
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

    table = _chunk_table(predictions, vocabulary, fingerprint)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if files is not None:
        files.add_paths([tmp, path])
    try:
        with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, table.schema) as writer:
            writer.write_table(table)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _read_chunk(path: Path) -> pa.Table:
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

    with pa.memory_map(str(path)) as source:
        return pa.ipc.open_file(source).read_all()


def finished_chunks(
    out: Path, chunks: list[tuple[int, int]], ids: Sequence[str] | None = None, *, plan: dict[str, Any] | None = None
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
            if table is not None and plan is not None and expected is not None:
                found = (table.schema.metadata or {}).get(CHUNK_PLAN_KEY, b"").decode() or None
                if found != expected:
                    raise ForeignChunkError(
                        f"{path}: written by another run (plan {str(found)[:12] if found else 'unrecorded'}…) "
                        f"than this one (plan {expected[:12]}…: {_describe_plan(plan)}); its predictions are "
                        f"not this run's. Pass {option('force')} to start over, or choose another {option('out')}"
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


def read_chunks(out: Path, n_chunks: int, vocabulary: Vocabulary) -> Predictions:
    """The chunk files of a run's ``n_chunks`` batches, concatenated in order and validated as one table."""
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

    source = str(out / CHUNK_DIR)
    files = [(first, last, path) for first, last, path in chunk_files(out) if first < n_chunks]
    covered = [k for first, last, _ in files for k in range(first, last + 1)]
    if covered != list(range(n_chunks)):
        raise InvalidPredictionsError(
            f"{source}: the chunk files do not hold batches 0..{n_chunks - 1} "
            f"exactly once; rerun the same command to recompute, or pass {option('force')}"
        )
    tables = [_read_chunk(path) for _, _, path in files]
    if not tables:
        return Predictions(sample_ids=np.zeros(0, dtype=str), probs=np.zeros((0, vocabulary.n_classes), np.float32))
    try:
        table = pa.concat_tables(tables)
    except pa.ArrowInvalid as exc:
        raise InvalidPredictionsError(
            f"{source}: chunks have different columns ({exc}); pass {option('force')}"
        ) from None
    missing = [c for c in ("sample_id", *vocabulary.ids) if c not in table.column_names]
    if missing:
        raise InvalidPredictionsError(f"{source}: chunks lack columns {', '.join(missing)}; pass {option('force')}")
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


def _prepare(
    out: Path, plan: dict[str, Any], *, force: bool, files: RunFiles | None = None
) -> tuple[bool, Cleared | None]:
    """Create ``out`` for ``plan``: (True if an earlier run of the same plan is resumed, what ``force`` kept).

    ``force`` removes only the files spbench listed in ``files`` (without a
    list: its well-known names, see :func:`~spbench.run.files.clear_run`).
    """
    files = files if files is not None else RunFiles(out)
    plan_path = out / "plan.json"
    cleared = clear_run(out, files) if force and out.is_dir() else None
    if plan_path.is_file():
        if not files.found:  # a folder of an older spbench, resumed: its well-known files are spbench's
            files.add(well_known_files(out))
        old = _read_json(plan_path)
        differ = [k for k in sorted(set(old) | set(plan)) if old.get(k) != plan.get(k)]
        if differ and not _produced_anything(out):
            # That run never finished a batch (its model failed to load, say): nothing to keep.
            clear_run(out, files)
            return _prepare(out, plan, force=False, files=files)[0], cleared
        if differ:
            details = "; ".join(f"{k}: was {_short(old.get(k))}, now {_short(plan.get(k))}" for k in differ[:4])
            raise OutputExistsError(
                f"{out}: holds an unfinished or finished run with different settings ({details}); rerun with "
                f"the same settings to resume, pass {option('force')} to start over, or choose another {option('out')}"
            )
        files.add(RUN_FILES)
        # Temporary files of a chunk that was being written when the process died.
        files.remove([n for n in files.files if n.startswith(f"{CHUNK_DIR}/.chunk-")])
        return True, cleared
    prepare_output_dir(out, force=force, ignore=(LOCK_FILE, INPUTS_DIR, FILES_LIST))
    files.add(RUN_FILES)  # before any of them is written
    write_json_atomic(plan_path, plan)
    return False, cleared


def _produced_anything(out: Path) -> bool:
    """Whether the run in ``out`` wrote a chunk file or a final table (else its plan can be replaced)."""
    return bool(chunk_files(out)) or (out / PREDICTIONS_FILE).is_file() or (out / "run.json").is_file()
