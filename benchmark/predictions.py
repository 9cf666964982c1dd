"""The predictions table and its validation (PROTOCOL §3).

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
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from benchmark.errors import InvalidPredictionsError, SpbenchError, describe_ids
from benchmark.io import atomic_path, write_table_atomic
from benchmark.validation import ROW_SUM_TOLERANCE, probability_problems  # noqa: F401 (re-exported)
from benchmark.vocabulary import Vocabulary

if TYPE_CHECKING:
    import pandas as pd

#: The predictions table's file name in a run folder and in a submission's seed folder.
PREDICTIONS_FILE = "predictions.parquet"

#: Row-sum tolerance of PROTOCOL §3.
SUM_TOLERANCE = ROW_SUM_TOLERANCE  # one tolerance: benchmark.validation

#: Optional columns a predictions table may carry besides the probabilities.
OPTIONAL_COLUMNS = ("latency_ms", "features")

#: Prefix of the optional per-sample flag columns (``flag_no_box``).
FLAG_PREFIX = "flag_"
_FLAG_NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")

#: One batch a plugin returned, as benchmark.run passes it around: ``probs``, ``features``,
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


def predictions_from_frame(
    frame: pd.DataFrame, vocabulary: Vocabulary, *, source: str = "predictions", features: ArrayLike | None = None
) -> Predictions:
    """Validate a predictions DataFrame (columns as in the module docstring)."""
    import pandas as pd  # lazy: not in the model process (~0.5 s)

    columns = [str(c) for c in frame.columns]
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


def read_predictions(path: str | Path, vocabulary: Vocabulary) -> Predictions:
    """Read and validate a predictions file (CSV or Parquet, plus optional features sidecar)."""
    path = Path(path)
    frame = read_table(path, kind="predictions")
    features = None
    sidecar = features_sidecar(path)
    if sidecar.is_file():
        try:
            features = np.load(sidecar, allow_pickle=False)
        except Exception as exc:
            raise InvalidPredictionsError(f"{sidecar}: cannot read features ({exc})") from None
    try:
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
