"""The predictions table and its validation (docs/protocol.md §3).

A predictions table has one row per sample:

============  =====================================================
column        meaning
============  =====================================================
sample_id     string, unique
<grasp id>    one probability column per grasp type of the vocabulary
latency_ms    optional, measured per-sample time in milliseconds
features      optional (Parquet only): a list column of floats, same
              length on every row; or an ``.npy`` file beside the
              table named ``<stem>.features.npy`` with the table's
              row order
flag_<name>   optional, any number: a per-sample true/false the model
              raises about its own answer (``flag_no_box``: the
              detector found no box; ``flag_unparsed``: the answer
              named no grasp type).  Never scored; counted in reports
============  =====================================================

Probabilities must be finite, non-negative and sum to 1 within 1e-4 per
row.  Nothing is silently renormalised: a bad row is an error that names the
sample.  Columns are matched by name; the vocabulary fixes their order in the
arrays returned here.

Reading a file is bounded (issue 20).  :func:`read_predictions` takes ``max_rows``
(the frozen split's rows when validating a submission; :data:`MAX_ROWS` when not
given) and, before it decodes any data, checks the file's size
(:data:`MAX_FILE_BYTES`, and the row budget below), a Parquet file's footer (rows,
columns, the declared uncompressed size and the value count of every column against
:data:`BYTES_PER_ROW` a row) and a features sidecar's ``.npy`` header.  Text columns
are read dictionary-encoded and their decoded size checked before they are expanded;
a CSV is read for at most ``max_rows + 1`` rows.  A file of a few kilobytes that
would decode to millions of rows is refused from its footer, in milliseconds.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidPredictionsError, SpbenchError, describe_ids
from spbench.io import atomic_path, write_table_atomic
from spbench.validation import probability_problems
from spbench.vocabulary import Vocabulary

if TYPE_CHECKING:
    import pandas as pd

#: The predictions table's file name in a run folder and in a submission's seed folder.
PREDICTIONS_FILE = "predictions.parquet"

#: Optional columns a predictions table may carry besides the probabilities.
OPTIONAL_COLUMNS = ("latency_ms", "features")

#: Prefix of the optional per-sample flag columns (``flag_no_box``).
FLAG_PREFIX = "flag_"
_FLAG_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")

#: Rows a predictions file may hold when the caller names no ``max_rows``: 13x the largest
#: frozen-split evaluation the project runs (380 000 rows, docs/scaling.md), so reading is always bounded.
MAX_ROWS = 5_000_000

#: The longest features vector a predictions file may carry per sample (list column or sidecar).
MAX_FEATURES = 8192

#: Columns allowed beyond ``sample_id`` and the K probability columns (latency_ms, features, flag_*).
MAX_EXTRA_COLUMNS = 64

#: Bytes one row may take, declared (a Parquet footer's uncompressed sizes) or decoded: a features
#: vector of MAX_FEATURES float64 values plus 8 KiB for the sample id, probabilities, latency and flags.
BYTES_PER_ROW = 8 * MAX_FEATURES + 8192

#: Bytes allowed on top of the per-row budget: the footer, dictionary pages, page headers.
TABLE_OVERHEAD_BYTES = 1 << 20

#: The most bytes any predictions table may take, declared or decoded, whatever its rows (8 GiB).
MAX_TABLE_BYTES = 8 << 30

#: The largest predictions file (or features sidecar) read at all (2 GiB on disk).
MAX_FILE_BYTES = 2 << 30

#: The largest Parquet footer parsed (an honest file's is a few kB).
MAX_FOOTER_BYTES = 16 << 20

# Bytes a value of each Parquet physical type decodes to (BYTE_ARRAY: its offset; the text is checked when read).
_VALUE_BYTES = {"BOOLEAN": 1, "INT32": 4, "FLOAT": 4, "INT64": 8, "DOUBLE": 8, "INT96": 12, "BYTE_ARRAY": 8}

#: One batch a plugin returned, as spbench.run passes it around: ``probs``, ``features``,
#: ``latency_ms`` (arrays or None) and ``flags`` (name -> (n,) array, or None).
Payload = dict[str, Any]


@dataclass(frozen=True)
class Predictions:
    """Validated model output for N samples.

    ``probs`` is (N, K) float32 in vocabulary order; ``latency_ms`` (N,)
    float64 or None; ``features`` (N, D) float32 or None; ``flags`` maps a
    flag name (``no_box``) to an (N,) bool array, or is None.
    """

    sample_ids: NDArray[np.str_]
    probs: NDArray[np.float32]
    latency_ms: NDArray[np.float64] | None = None
    features: NDArray[np.float32] | None = None
    flags: Mapping[str, NDArray[np.bool_]] | None = None

    def __len__(self) -> int:
        return len(self.sample_ids)

    @property
    def predicted(self) -> NDArray[np.intp]:
        """Argmax class per row, lowest index on ties (numpy's argmax rule)."""
        predicted: NDArray[np.intp] = np.argmax(self.probs, axis=1)
        return predicted

    @property
    def confidence(self) -> NDArray[np.float64]:
        """S(x) = max probability (Eq. 1), float64."""
        confidence: NDArray[np.float64] = self.probs.max(axis=1).astype(np.float64)
        return confidence

    def take(self, index: NDArray[np.integer[Any]]) -> Predictions:
        """Rows ``index`` (integer positions), in that order."""
        return Predictions(
            sample_ids=self.sample_ids[index],
            probs=self.probs[index],
            latency_ms=None if self.latency_ms is None else self.latency_ms[index],
            features=None if self.features is None else self.features[index],
            flags=None if self.flags is None else {k: v[index] for k, v in self.flags.items()},
        )

    def flag_counts(self) -> dict[str, int]:
        """How many samples raise each flag ({} when the model raises none)."""
        return {name: int(values.sum()) for name, values in sorted((self.flags or {}).items())}


def concat_flags(parts: Sequence[Predictions | Payload]) -> dict[str, NDArray[Any]] | None:
    """The flags of consecutive :class:`Predictions` (or payload dicts) joined row-wise."""
    values = [p.get("flags") if isinstance(p, dict) else p.flags for p in parts]
    first = values[0] if values else None
    if first is None:
        return None
    # a part without flags (or missing a name) is the caller's contract violation: validation reports it
    return {name: np.concatenate([np.asarray((v or {}).get(name, ())) for v in values]) for name in first}


def flag_problems(
    flags: object, n: int, ids: NDArray[np.str_], *, source: str
) -> tuple[list[str], dict[str, NDArray[np.bool_]] | None]:
    """Check ``flags`` (name -> (n,) booleans or 0/1) and return (problems, flags as bool arrays)."""
    if flags is None:
        return [], None
    if not isinstance(flags, Mapping):
        return [f"{source}: flags is a {type(flags).__name__}; expected a dict of flag name -> (N,) booleans"], None
    problems: list[str] = []
    clean: dict[str, NDArray[np.bool_]] = {}
    for name, values in flags.items():
        if not isinstance(name, str) or not _FLAG_NAME.match(name):
            problems.append(
                f"{source}: flag name {name!r} is not allowed; expected lower-case letters, digits "
                "and '_', starting with a letter (at most 40)"
            )
            continue
        arr = np.asarray(values)
        if arr.shape != (n,):
            problems.append(f"{source}: flag {name!r} has shape {arr.shape}; expected ({n},), one per sample")
            continue
        if arr.dtype == np.bool_:
            clean[name] = arr.copy()
            continue
        if not np.issubdtype(arr.dtype, np.number):
            problems.append(f"{source}: flag {name!r} holds values of type {arr.dtype}; expected booleans")
            continue
        bad = ~np.isin(arr, (0, 1))
        if bad.any():
            problems.append(f"{source}: flag {name!r} of samples {describe_ids(ids[bad])} is not true/false (0/1)")
            continue
        clean[name] = arr.astype(bool)
    return problems, dict(sorted(clean.items()))


def duplicate_values(values: ArrayLike) -> NDArray[Any]:
    """The values that occur more than once, sorted and each listed once (what
    ``np.unique(values, return_counts=True)`` finds with a count above 1), by
    one hash pass instead of sorting all N strings."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    array = np.asarray(values)
    if len(pd.unique(array)) == len(array):  # the usual case: all distinct
        return array[:0]
    repeated = pd.Series(array, copy=False).duplicated(keep=False).to_numpy()
    return np.unique(array[repeated])


def id_problems(sample_ids: ArrayLike, *, source: str = "predictions") -> list[str]:
    """Problems with the sample ids themselves: empty, missing or duplicated."""
    ids = np.asarray(sample_ids).astype(str)
    problems: list[str] = []
    if len(ids) == 0:
        return [f"{source}: no rows; expected one row per sample"]
    empty = (ids == "") | (ids == "nan") | (ids == "None")
    if empty.any():
        problems.append(f"{source}: {int(empty.sum())} rows have an empty sample_id")
    dup = duplicate_values(ids)
    if len(dup):
        problems.append(f"{source}: duplicate sample ids {describe_ids(dup)}; expected each sample once")
    return problems


def validate_output(
    probs: ArrayLike,
    sample_ids: ArrayLike,
    *,
    n_classes: int,
    features: ArrayLike | None = None,
    latency_ms: ArrayLike | None = None,
    flags: object = None,
    source: str = "predictions",
) -> Predictions:
    """Validate raw model output and return it as :class:`Predictions`.

    Raises :class:`InvalidPredictionsError` listing every problem found.
    Used for files (``read_predictions``) and for each batch a plugin returns.
    """
    ids = np.asarray(sample_ids).astype(str)
    problems = id_problems(ids, source=source)
    problems += probability_problems(np.asarray(probs), ids, n_classes=n_classes, source=source)
    n = len(ids)
    feats = None
    if features is not None:
        feats = np.asarray(features)
        if feats.ndim != 2 or feats.shape[0] != n:
            problems.append(
                f"{source}: features have shape {feats.shape}; expected ({n}, D), one fixed-length vector per sample"
            )
        elif not np.isfinite(feats.astype(np.float64)).all():
            bad = ~np.isfinite(feats.astype(np.float64)).all(axis=1)
            problems.append(f"{source}: features of samples {describe_ids(ids[bad])} are not finite")
    lat = None
    if latency_ms is not None:
        lat = np.asarray(latency_ms, dtype=np.float64)
        if lat.shape != (n,):
            problems.append(f"{source}: latency_ms has shape {lat.shape}; expected ({n},)")
        else:
            bad = ~np.isfinite(lat) | (lat < 0)
            if bad.any():
                problems.append(
                    f"{source}: latency_ms of samples {describe_ids(ids[bad])} is negative "
                    "or not finite; expected milliseconds >= 0"
                )
    flag_issues, clean_flags = flag_problems(flags, n, ids, source=source)
    problems += flag_issues
    if problems:
        raise InvalidPredictionsError(problems)
    return Predictions(
        sample_ids=ids,
        probs=np.ascontiguousarray(probs, dtype=np.float32),  # row-major: row-wise work reads rows
        latency_ms=lat,
        features=None if feats is None else feats.astype(np.float32),
        flags=clean_flags,
    )


def features_sidecar(path: str | Path) -> Path:
    """Where the optional features ``.npy`` of a predictions file lives."""
    path = Path(path)
    return path.with_name(path.name.split(".")[0] + ".features.npy")


def release_table_memory() -> None:
    """Hand the memory of dropped tables back to the system.

    pandas' Arrow-backed columns live in pyarrow's memory pool, which keeps
    freed blocks for reuse: after a 10^6-row table is read and dropped that is
    0.1-0.15 GB the scorer's peak would carry on top of everything after it.
    """
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

    pa.default_memory_pool().release_unused()


def read_table(path: str | Path, *, kind: str, error: type[SpbenchError] = InvalidPredictionsError) -> pd.DataFrame:
    """Read a CSV or Parquet file into a DataFrame, with a clear error if unreadable."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {kind} file not found")
    suffix = path.suffix.lower()
    try:
        if suffix == ".parquet":
            return pd.read_parquet(path)
        if suffix in (".csv", ".txt"):
            return pd.read_csv(path, dtype={"sample_id": str}, keep_default_na=True)
    except Exception as exc:  # pandas/pyarrow raise many kinds
        raise error(f"{path}: cannot read {kind} table ({type(exc).__name__}: {exc})") from None
    raise error(f"{path}: unsupported {kind} format {suffix!r}; expected .csv or .parquet")


def _column_problems(columns: Sequence[str], vocabulary: Vocabulary, *, source: str) -> tuple[list[str], list[str]]:
    """Problems with a predictions table's column names, and its flag columns (module docstring)."""
    problems: list[str] = []
    if "sample_id" not in columns:
        problems.append(f"{source}: missing column 'sample_id'")
    missing = [g for g in vocabulary.ids if g not in columns]
    if missing:
        problems.append(
            f"{source}: missing probability columns {', '.join(missing)}; expected one column per grasp "
            f"type of vocabulary {vocabulary.name!r}: {', '.join(vocabulary.ids)}"
        )
    allowed = {"sample_id", *vocabulary.ids, *OPTIONAL_COLUMNS}
    flag_columns = [c for c in columns if c.startswith(FLAG_PREFIX) and c not in allowed]
    unknown = [c for c in columns if c not in allowed and c not in flag_columns]
    if unknown:
        problems.append(
            f"{source}: unknown columns {', '.join(map(repr, unknown))} (unknown grasp names or typos); "
            f"expected sample_id, the grasp ids of vocabulary {vocabulary.name!r}, and optionally "
            + ", ".join(OPTIONAL_COLUMNS)
            + f" and {FLAG_PREFIX}<name> columns"
        )
    return problems, flag_columns


def predictions_from_frame(
    frame: pd.DataFrame, vocabulary: Vocabulary, *, source: str = "predictions", features: ArrayLike | None = None
) -> Predictions:
    """Validate a predictions DataFrame (columns as in the module docstring)."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    columns = [str(c) for c in frame.columns]
    problems, flag_columns = _column_problems(columns, vocabulary, source=source)
    if problems:
        raise InvalidPredictionsError(problems)
    if len(frame) == 0:
        raise InvalidPredictionsError(
            f"{source}: the table has a header but no rows; expected one row per predicted sample"
        )
    probs_frame = frame[list(vocabulary.ids)]
    ids = frame["sample_id"].astype(str).to_numpy()
    problems = []
    for column in [*vocabulary.ids, *(["latency_ms"] if "latency_ms" in columns else [])]:
        values = frame[column]
        if pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values):
            continue
        bad = pd.to_numeric(values, errors="coerce").isna() & values.notna()
        problems.append(
            f"{source}: column {column!r} holds non-numeric values at samples "
            f"{describe_ids(ids[bad.to_numpy()])}; expected numbers"
        )
    if problems:
        raise InvalidPredictionsError(problems)
    if "features" in columns:
        if features is not None:
            raise InvalidPredictionsError(f"{source}: features given both as a column and as a .npy file")
        lengths = np.array([len(v) if isinstance(v, list | tuple | np.ndarray) else 0 for v in frame["features"]])
        too_long = lengths > MAX_FEATURES
        if too_long.any():
            raise InvalidPredictionsError(
                f"{source}: the features of samples {describe_ids(ids[too_long])} hold up to "
                f"{int(lengths.max())} values; at most {MAX_FEATURES} (MAX_FEATURES) are allowed: "
                "write a shorter embedding, or leave the features out"
            )
        try:
            features = np.stack([np.asarray(v, dtype=np.float64) for v in frame["features"]])
        except ValueError:
            raise InvalidPredictionsError(
                f"{source}: the 'features' column must hold one fixed-length float list per row"
            ) from None
    latency = frame["latency_ms"].to_numpy(dtype=np.float64) if "latency_ms" in columns else None
    flags: dict[str, NDArray[Any]] | None = None
    if flag_columns:
        flags = {}
        for column in flag_columns:
            values = frame[column]
            if values.isna().any():
                raise InvalidPredictionsError(
                    f"{source}: column {column!r} has empty cells at samples "
                    f"{describe_ids(ids[values.isna().to_numpy()])}; expected "
                    "true/false on every row"
                )
            flags[column[len(FLAG_PREFIX) :]] = _as_flag_values(values)
    return validate_output(
        probs_frame.to_numpy(dtype=np.float64),
        frame["sample_id"].astype(str).to_numpy(),
        n_classes=vocabulary.n_classes,
        features=features,
        latency_ms=latency,
        flags=flags,
        source=source,
    )


def _as_flag_values(values: pd.Series) -> NDArray[Any]:
    """A flag column as numbers or booleans (CSV cells 'True'/'False' read as text are mapped)."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    if pd.api.types.is_bool_dtype(values) or pd.api.types.is_numeric_dtype(values):
        numbers: NDArray[Any] = values.to_numpy()
        return numbers
    words = {"true": 1, "false": 0, "1": 1, "0": 0}
    return np.array([words.get(str(v).strip().lower(), -1) for v in values])


def _row_budget_bytes(rows: int) -> int:
    """The bytes a predictions table of ``rows`` rows may take, declared or decoded (module constants)."""
    return min(max(rows, 1) * BYTES_PER_ROW + TABLE_OVERHEAD_BYTES, MAX_TABLE_BYTES)


def _budget_text(rows: int) -> str:
    """How :func:`_row_budget_bytes` arrived at its figure, for error messages."""
    if _row_budget_bytes(rows) == MAX_TABLE_BYTES:
        return "MAX_TABLE_BYTES, the cap on any predictions table"
    return f"{BYTES_PER_ROW} bytes a row (BYTES_PER_ROW) for {rows} rows, plus {TABLE_OVERHEAD_BYTES}"


def _row_limit(max_rows: int | None) -> tuple[int, str]:
    """The rows a file may hold, and why (for messages)."""
    if max_rows is None:
        return MAX_ROWS, "MAX_ROWS, the cap on any predictions file"
    if isinstance(max_rows, bool) or not isinstance(max_rows, int | np.integer) or max_rows < 0:
        raise ValueError(f"max_rows must be a non-negative integer or None, not {max_rows!r}")
    return int(max_rows), "the number of samples it is scored on"


def _check_file_size(path: Path, limit: int, *, source: str) -> None:
    """Refuse a file larger than MAX_FILE_BYTES or than ``limit`` rows can take."""
    size = path.stat().st_size
    cap = min(MAX_FILE_BYTES, _row_budget_bytes(limit))
    if size > cap:
        why = "MAX_FILE_BYTES, the cap on any file read" if cap == MAX_FILE_BYTES else _budget_text(limit)
        raise InvalidPredictionsError(
            f"{source}: the file is {size} bytes; at most {cap} are allowed ({why}); "
            "write one row per sample of the split, features as float32 vectors of at most "
            f"{MAX_FEATURES} values"
        )


def _too_many_rows(rows: int | str, limit: int, why: str, *, source: str) -> InvalidPredictionsError:
    return InvalidPredictionsError(
        f"{source}: holds {rows} rows; at most {limit} are allowed ({why}); "
        "write one row per sample of the split and nothing else"
    )


def _check_column_count(columns: Sequence[str], vocabulary: Vocabulary, *, source: str) -> None:
    most = 1 + vocabulary.n_classes + MAX_EXTRA_COLUMNS
    if len(columns) > most:
        raise InvalidPredictionsError(
            f"{source}: holds {len(columns)} columns; at most {most} are allowed (sample_id, the "
            f"{vocabulary.n_classes} probability columns of vocabulary {vocabulary.name!r} and "
            f"{MAX_EXTRA_COLUMNS} more (MAX_EXTRA_COLUMNS): latency_ms, features and {FLAG_PREFIX}<name>); "
            "drop the other columns"
        )


def _parquet_footer_bytes(path: Path) -> int | None:
    """The length a Parquet file's last 8 bytes declare for its footer (None: not a plain Parquet file)."""
    with path.open("rb") as handle:
        handle.seek(0, 2)
        if handle.tell() < 12:
            return None
        handle.seek(-8, 2)
        tail = handle.read(8)
    return int.from_bytes(tail[:4], "little") if tail[4:] == b"PAR1" else None


def _pandas_index_columns(schema: Any) -> set[str]:
    """The columns pandas' metadata names as the index (``pd.read_parquet`` makes them the index)."""
    try:
        metadata = schema.pandas_metadata
    except Exception:  # malformed JSON: reading the table reports it
        return set()
    if not isinstance(metadata, dict):
        return set()
    return {c for c in metadata.get("index_columns", []) if isinstance(c, str)}


def _is_text(data_type: Any) -> bool:
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)

    if pa.types.is_dictionary(data_type):
        return _is_text(data_type.value_type)
    return bool(
        pa.types.is_string(data_type)
        or pa.types.is_large_string(data_type)
        or pa.types.is_binary(data_type)
        or pa.types.is_large_binary(data_type)
        or str(data_type) in ("string_view", "binary_view")  # pyarrow >= 16 has is_string_view
    )


def _holds_text(data_type: Any) -> bool:
    """Whether a (nested) Arrow type holds text anywhere."""
    if _is_text(data_type):
        return True
    return any(_holds_text(data_type.field(i).type) for i in range(data_type.num_fields))


def _read_parquet_bounded(path: Path, vocabulary: Vocabulary, limit: int, why: str, *, source: str) -> pd.DataFrame:
    """``pd.read_parquet(path)``, after the footer shows that the data fits ``limit`` rows."""
    import pyarrow as pa  # lazy: not in the model process (~0.5 s)
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    footer = _parquet_footer_bytes(path)
    if footer is not None and footer > MAX_FOOTER_BYTES:
        raise InvalidPredictionsError(
            f"{source}: its Parquet footer is {footer} bytes; at most {MAX_FOOTER_BYTES} are allowed "
            "(MAX_FOOTER_BYTES); write the table in few row groups (pandas' to_parquet writes one)"
        )
    meta = pq.read_metadata(path)
    schema = meta.schema.to_arrow_schema()
    groups = [meta.row_group(i) for i in range(meta.num_row_groups)]
    rows = max(meta.num_rows, sum(group.num_rows for group in groups))
    if rows > limit:
        raise _too_many_rows(rows, limit, why, source=source)
    index_columns = _pandas_index_columns(schema)
    columns = [name for name in schema.names if name not in index_columns]
    _check_column_count(columns, vocabulary, source=source)
    problems, _ = _column_problems(columns, vocabulary, source=source)
    nested_text = [f.name for f in schema if pa.types.is_nested(f.type) and _holds_text(f.type)]
    if nested_text:
        problems.append(
            f"{source}: columns {', '.join(map(repr, nested_text))} hold text inside lists or structs; "
            "expected features as a list of floats"
        )
    if problems:
        raise InvalidPredictionsError(problems)
    budget = _row_budget_bytes(rows)
    declared = decoded = listed = 0
    leaves = [meta.schema.column(j) for j in range(meta.num_columns)]
    for group in groups:
        chunks = [group.column(j) for j in range(group.num_columns)]
        declared += max(group.total_byte_size, sum(chunk.total_uncompressed_size for chunk in chunks))
        for leaf, chunk in zip(leaves, chunks):
            fixed = leaf.physical_type == "FIXED_LEN_BYTE_ARRAY"
            width = leaf.length if fixed else _VALUE_BYTES.get(leaf.physical_type, 8)
            decoded += chunk.num_values * max(width or 0, 1)
            if leaf.max_repetition_level > 0:
                listed += chunk.num_values
    if listed > max(rows, 1) * MAX_FEATURES:
        nested = [f.name for f in schema if pa.types.is_nested(f.type)]
        problems.append(
            f"{source}: its list columns ({', '.join(nested)}) hold {listed} values for {rows} rows, more than "
            f"{MAX_FEATURES} a row (MAX_FEATURES); write at most {MAX_FEATURES} feature values per sample"
        )
    if declared > budget:
        problems.append(
            f"{source}: its footer declares {declared} bytes of uncompressed data for {rows} rows; at most "
            f"{budget} are allowed ({_budget_text(rows)}); write one row per sample and features of at most "
            f"{MAX_FEATURES} values"
        )
    elif decoded > budget:
        problems.append(
            f"{source}: its values would decode to {decoded} bytes for {rows} rows; at most {budget} are "
            f"allowed ({_budget_text(rows)}); write one row per sample and features of at most {MAX_FEATURES} values"
        )
    if problems:
        raise InvalidPredictionsError(problems)
    # text is read dictionary-encoded, so that its decoded size is known before it is expanded
    text = [f.name for f in schema if _is_text(f.type)]
    table = pq.read_table(path, use_pandas_metadata=True, read_dictionary=text or None)
    text_bytes = 0
    for name in text:
        for array in table.column(name).chunks:
            if pa.types.is_dictionary(array.type):
                lengths = pc.take(pc.binary_length(array.dictionary), array.indices)
            else:
                lengths = pc.binary_length(array)
            text_bytes += int(pc.sum(lengths).as_py() or 0)
    if decoded + text_bytes > budget:
        raise InvalidPredictionsError(
            f"{source}: its text columns ({', '.join(text)}) hold {text_bytes} bytes once decoded, for {rows} "
            f"rows; at most {max(budget - decoded, 0)} are allowed ({_budget_text(rows)}, less the other "
            "columns); write short sample ids"
        )
    for i, field in enumerate(table.schema):
        stored = schema.field(field.name).type if field.name in schema.names else field.type
        if pa.types.is_dictionary(field.type) and not pa.types.is_dictionary(stored):
            table = table.set_column(i, field.with_type(stored), table.column(i).cast(stored))
    frame: pd.DataFrame = table.to_pandas()
    del table
    return frame


def _read_csv_bounded(path: Path, vocabulary: Vocabulary, limit: int, why: str, *, source: str) -> pd.DataFrame:
    """``pd.read_csv`` of a predictions CSV, at most ``limit + 1`` rows of it."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    header = pd.read_csv(path, nrows=0)
    columns = [str(c) for c in header.columns]
    _check_column_count(columns, vocabulary, source=source)
    problems, _ = _column_problems(columns, vocabulary, source=source)
    if problems:
        raise InvalidPredictionsError(problems)
    frame = pd.read_csv(path, dtype={"sample_id": str}, keep_default_na=True, nrows=limit + 1)
    if len(frame) > limit:
        raise _too_many_rows(f"more than {limit}", limit, why, source=source)
    return frame


def read_predictions_table(path: str | Path, vocabulary: Vocabulary, *, max_rows: int | None = None) -> pd.DataFrame:
    """A predictions file (CSV or Parquet) as a DataFrame, read within bounds (module docstring).

    ``max_rows``: the most rows the file may hold (the frozen split's rows); None: :data:`MAX_ROWS`.
    Raises :class:`InvalidPredictionsError` before decoding a file that exceeds them.
    """
    path = Path(path)
    limit, why = _row_limit(max_rows)
    if not path.is_file():
        raise InvalidPredictionsError(f"{path}: predictions file not found")
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".csv", ".txt"):
        raise InvalidPredictionsError(f"{path}: unsupported predictions format {suffix!r}; expected .csv or .parquet")
    source = str(path)
    try:
        _check_file_size(path, limit, source=source)
        if suffix == ".parquet":
            return _read_parquet_bounded(path, vocabulary, limit, why, source=source)
        return _read_csv_bounded(path, vocabulary, limit, why, source=source)
    except InvalidPredictionsError:
        raise
    except Exception as exc:  # pandas/pyarrow raise many kinds
        raise InvalidPredictionsError(f"{path}: cannot read predictions table ({type(exc).__name__}: {exc})") from None


def _npy_shape(path: Path) -> tuple[int, ...] | None:
    """The shape an ``.npy`` header declares (None: a format version not read here; np.load checks it)."""
    from numpy.lib import format as npy  # lazy: only a features .npy beside the table needs its header

    with path.open("rb") as handle:
        version = npy.read_magic(handle)
        if version == (1, 0):
            shape, _, _ = npy.read_array_header_1_0(handle)
        elif version == (2, 0):
            shape, _, _ = npy.read_array_header_2_0(handle)
        else:
            return None
    return tuple(int(n) for n in shape)


def _features_shape_problem(shape: tuple[int, ...], limit: int, *, source: str) -> str | None:
    if len(shape) == 2 and shape[1] > MAX_FEATURES:
        return (
            f"{source}: features of {shape[1]} values a sample; at most {MAX_FEATURES} (MAX_FEATURES) are "
            "allowed: write a shorter embedding, or leave the features out"
        )
    if len(shape) >= 1 and shape[0] > limit:
        return f"{source}: features for {shape[0]} samples; at most {limit} are allowed, one row per sample"
    return None


def _read_features_sidecar(sidecar: Path, *, predictions: Path, max_rows: int | None = None) -> NDArray[Any]:
    """The features ``.npy`` beside a predictions file, its header checked against the bounds first."""
    limit, _ = _row_limit(max_rows)
    source = f"{sidecar} (features of {predictions})"
    try:
        _check_file_size(sidecar, limit, source=source)
        shape = _npy_shape(sidecar)
        problem = None if shape is None else _features_shape_problem(shape, limit, source=source)
        if problem:
            raise InvalidPredictionsError(problem)
        features: NDArray[Any] = np.load(sidecar, allow_pickle=False)
    except InvalidPredictionsError:
        raise
    except Exception as exc:
        raise InvalidPredictionsError(f"{sidecar}: cannot read features ({exc})") from None
    problem = _features_shape_problem(tuple(features.shape), limit, source=source)
    if problem:
        raise InvalidPredictionsError(problem)
    return features


def read_predictions(path: str | Path, vocabulary: Vocabulary, *, max_rows: int | None = None) -> Predictions:
    """Read and validate a predictions file (CSV or Parquet, plus optional features sidecar).

    ``max_rows`` is the most rows the file may hold: ``spbench.submission.verify`` passes the frozen
    split's rows; None means :data:`MAX_ROWS`.  The file's size, a Parquet footer and a
    sidecar's header are checked against it before any data is decoded (module docstring).
    """
    path = Path(path)
    frame = read_predictions_table(path, vocabulary, max_rows=max_rows)
    features = None
    sidecar = features_sidecar(path)
    try:
        if sidecar.is_file():
            features = _read_features_sidecar(sidecar, predictions=path, max_rows=max_rows)
        return predictions_from_frame(frame, vocabulary, source=str(path), features=features)
    finally:
        del frame
        release_table_memory()


def predictions_to_frame(
    predictions: Predictions, vocabulary: Vocabulary, *, with_features: bool = True
) -> pd.DataFrame:
    """The DataFrame form of ``predictions`` (features as a list column if present)."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    frame = pd.DataFrame({"sample_id": predictions.sample_ids})
    for k, grasp in enumerate(vocabulary.ids):
        frame[grasp] = predictions.probs[:, k].astype(np.float32)
    if predictions.latency_ms is not None:
        frame["latency_ms"] = predictions.latency_ms
    if with_features and predictions.features is not None:
        frame["features"] = list(predictions.features.astype(np.float32))
    for name, values in sorted((predictions.flags or {}).items()):
        frame[FLAG_PREFIX + name] = np.asarray(values, dtype=bool)
    return frame


def write_predictions(path: str | Path, predictions: Predictions, vocabulary: Vocabulary) -> Path:
    """Write ``predictions`` atomically as Parquet (features inline) or CSV (features sidecar)."""
    path = Path(path)
    is_parquet = path.suffix.lower() == ".parquet"
    frame = predictions_to_frame(predictions, vocabulary, with_features=is_parquet)
    if not is_parquet and predictions.features is not None:
        with atomic_path(features_sidecar(path), suffix=".npy") as tmp:
            np.save(tmp, predictions.features.astype(np.float32), allow_pickle=False)
    return write_table_atomic(path, frame)
