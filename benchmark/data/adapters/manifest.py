"""Generic manifest adapter: any image dataset described by one table.

A manifest is a CSV or Parquet file (or a folder holding ``metadata.parquet``,
``metadata.csv``, ``metadata.jsonl``, ``manifest.parquet`` or ``manifest.csv``,
the Hugging Face image-folder convention) with one row per sample:

==============  ==============================================================
column          meaning
==============  ==============================================================
image_path      image file, relative to the manifest's folder (``file_name`` is
                accepted as an alias)
object_type     the target object's type
grasp_type      the sample's grasp label (an object type may carry several):
                the dataset's name, mapped to the vocabulary by the mapping
                file (without one: a grasp id of the vocabulary)
gaze_x, gaze_y  optional focus point, normalised to [0, 1] (x right, y down);
                without them the manifest is marked ``focus: none`` and the
                focus is the image centre (docs/protocol.md v1.1)
sample_id       optional; default: image_path relative to the manifest's folder,
                without its suffix (without a sample_id column, a path outside
                that folder is refused: the id would publish it)
object_id       optional: the physical object shown (validation takes whole objects)
group           optional: a unit that never straddles seen and unseen (a category)
box_x0 … box_y1 optional target box, normalised (x0, y0, x1, y1)
==============  ==============================================================

Other columns pass through unchanged.  A grasp-name mapping file (YAML or
JSON) ties the dataset's names to Feix numbers (or grasp ids) of a vocabulary::

    vocabulary: v1
    grasp_names:
      Power sphere: 11        # Feix number
      lateral: lateral_pinch  # or a grasp id of the vocabulary
    drop: [rest]              # names whose rows are left out

Names match case-insensitively after trimming spaces.  Every problem of the
table is collected and raised as one :class:`InvalidManifestError`, one line
per kind of problem, listing the first offending rows and their count.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from spbench.errors import InvalidInputError, InvalidVocabularyError
from spbench.io import read_mapping_file
from spbench.vocabulary import Vocabulary, agree_vocabularies, load_vocabulary

REQUIRED_COLUMNS = ("image_path", "object_type", "grasp_type")
GAZE_COLUMNS = ("gaze_x", "gaze_y")
#: Optional columns with a meaning (docs/protocol.md v1.1 §1): physical object and group.
UNIT_COLUMNS = ("object_id", "group")
#: The focus point a manifest without gaze gets: the image centre (documented fallback).
NO_GAZE_FOCUS = (0.5, 0.5)
BOX_COLUMNS = ("box_x0", "box_y0", "box_x1", "box_y1")
FOLDER_TABLES = ("metadata.parquet", "metadata.csv", "metadata.jsonl", "manifest.parquet", "manifest.csv")
#: Leading columns of a normalised samples table, in this order.
SAMPLE_COLUMNS = ("sample_id", "image", "image_path", "object_type", "grasp_type", "source_grasp", "gaze_x", "gaze_y")


class InvalidManifestError(InvalidInputError):
    """A dataset manifest or grasp-name mapping file is malformed."""


def describe_rows(rows: Iterable[int | np.integer], limit: int = 5) -> str:
    """``"rows 3, 8, 9 (and 4 more; 7 in total)"`` for 0-based positions (shown 1-based)."""
    lines = [int(r) + 1 for r in rows]
    shown = ", ".join(map(str, lines[:limit]))
    n = len(lines)
    more = f" (and {n - limit} more; {n} in total)" if n > limit else f" ({n} in total)"
    return f"row{'s' if n != 1 else ''} {shown}{more}"


def plain(value: object) -> bool | int | float | str | None:
    """A cell value as plain Python for messages: numpy scalars become int/float/str/bool
    (so a message shows ``1.5``, never ``np.float64(1.5)``); missing values become None."""
    if isinstance(value, np.generic):
        value = value.item()
    try:
        if value is not None and not isinstance(value, (list, tuple, dict)) and pd.isna(value):
            return None
    except (TypeError, ValueError):  # array-like cells: leave them as they are
        pass
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return str(value)


def show(value: object) -> str:
    """``repr`` of :func:`plain`: strings quoted, numbers plain, missing as ``missing``."""
    cell = plain(value)
    return "missing" if cell is None else repr(cell)


def relative_to_folder(image_path: str, root: Path) -> str | None:
    """``image_path`` relative to ``root`` (POSIX form), or None where it lies outside it.

    An absolute path inside ``root`` becomes relative; a relative path stays as it is
    unless it climbs out of ``root`` (``../…``).  Sample ids derived from paths use this
    form, so a private absolute path never becomes an id (issue 25).
    """
    path = Path(image_path)
    if path.is_absolute():
        for base, target in ((root, path), (root.resolve(), path.resolve())):
            if target.is_relative_to(base):
                return target.relative_to(base).as_posix()
        return None
    normal = os.path.normpath(path.as_posix())
    if normal == ".." or normal.startswith("../") or normal.startswith(".." + os.sep):
        return None
    return path.as_posix()


def _key(name: object) -> str:
    return " ".join(str(name).split()).casefold()


@dataclass(frozen=True)
class GraspMapping:
    """Dataset grasp names → grasp ids of ``vocabulary``; ``drop`` names are left out."""

    vocabulary: Vocabulary
    names: Mapping[str, str]
    drop: frozenset[str] = field(default_factory=frozenset)
    source: str = "identity mapping"

    @classmethod
    def identity(cls, vocabulary: Vocabulary) -> GraspMapping:
        """Names are already grasp ids of the vocabulary."""
        return cls(
            vocabulary,
            {_key(g): g for g in vocabulary.ids},
            frozenset(),
            f"grasp ids of vocabulary {vocabulary.name!r}",
        )

    def lookup(self, values: Iterable[object]) -> tuple[np.ndarray, np.ndarray]:
        """Map names; return ``(ids, dropped)``: ids are None where the name is unknown."""
        keys = [_key(v) for v in values]
        dropped = np.fromiter((k in self.drop for k in keys), dtype=bool, count=len(keys))
        ids = np.array([self.names.get(k) for k in keys], dtype=object)
        return ids, dropped


def grasp_mapping_from_dict(
    data: object,
    *,
    source: str = "mapping",
    vocabulary: str | Path | Vocabulary | None = None,
    base: str | Path | None = None,
) -> GraspMapping:
    """Build a GraspMapping from the mapping file's dict form (see module docstring).

    The file's ``vocabulary`` (a name, or a file relative to ``base``) and
    ``vocabulary`` (e.g. ``--vocabulary``) must agree by content where both are
    given; the one given is used, else ``v1``.
    """
    if not isinstance(data, dict) or not isinstance(data.get("grasp_names"), dict):
        raise InvalidManifestError(
            f"{source}: expected a mapping with 'grasp_names' (dataset name → Feix number or grasp id), "
            "an optional 'vocabulary' and an optional 'drop' list"
        )
    own = data.get("vocabulary")
    vocab = agree_vocabularies(
        {
            f"mapping file {source}": None if own is None else load_vocabulary(str(own), base=base),
            "--vocabulary": None if vocabulary is None else load_vocabulary(vocabulary),
        }
    )
    names: dict[str, str] = {}
    problems = []
    for name, target in data["grasp_names"].items():
        if isinstance(target, bool):
            problems.append(
                f"{source}: grasp name {show(name)} maps to {show(target)}; expected a Feix number or grasp id"
            )
            continue
        if isinstance(target, (int, np.integer)) or (isinstance(target, str) and target.strip().isdigit()):
            try:
                names[_key(name)] = vocab.by_feix(int(target)).id
            except InvalidVocabularyError:
                problems.append(
                    f"{source}: grasp name {show(name)} maps to Feix number {int(target)}, which vocabulary "
                    f"{vocab.name!r} lacks (it has {', '.join(str(g.feix) for g in vocab.grasp_types)}); "
                    "map it to one of those or add it to 'drop'"
                )
        elif isinstance(target, str) and target in vocab.ids:
            names[_key(name)] = target
        else:
            problems.append(
                f"{source}: grasp name {show(name)} maps to {show(target)}, neither a Feix number nor a grasp id of "
                f"vocabulary {vocab.name!r} ({', '.join(vocab.ids)})"
            )
    drop = data.get("drop", []) or []
    if not isinstance(drop, list):
        problems.append(f"{source}: 'drop' must be a list of grasp names")
        drop = []
    both = sorted(set(map(_key, drop)) & set(names))
    if both:
        problems.append(f"{source}: names both mapped and dropped: {', '.join(both)}")
    if problems:
        raise InvalidManifestError(problems)
    return GraspMapping(vocab, names, frozenset(map(_key, drop)), source)


def load_grasp_mapping(path: str | Path, *, vocabulary: str | Path | Vocabulary | None = None) -> GraspMapping:
    """Read a grasp-name mapping file (YAML or JSON)."""
    path = Path(path)
    data = read_mapping_file(path, error=InvalidManifestError, kind="grasp mapping")
    return grasp_mapping_from_dict(data, source=str(path), vocabulary=vocabulary, base=path.parent)


def read_manifest_table(path: str | Path) -> tuple[pd.DataFrame, Path, str]:
    """Read a manifest file, or a folder's metadata table; return ``(frame, root, source)``."""
    path = Path(path)
    if path.is_dir():
        for name in FOLDER_TABLES:
            if (path / name).is_file():
                return read_manifest_table(path / name)
        raise InvalidManifestError(f"{path}: folder has no metadata table; expected one of {', '.join(FOLDER_TABLES)}")
    if not path.is_file():
        raise InvalidManifestError(f"{path}: manifest not found")
    suffix = path.suffix.lower()
    try:
        if suffix == ".parquet":
            frame = pd.read_parquet(path)
        elif suffix == ".csv":
            frame = pd.read_csv(
                path,
                dtype={"sample_id": str, "image_path": str, "file_name": str, "object_type": str, "grasp_type": str},
            )
        elif suffix == ".jsonl":
            frame = pd.read_json(path, lines=True, dtype={"sample_id": str})
        else:
            raise InvalidManifestError(
                f"{path}: unsupported manifest format {suffix!r}; expected .csv, .parquet or .jsonl"
            )
    except InvalidManifestError:
        raise
    except Exception as exc:  # pandas/pyarrow raise many kinds
        raise InvalidManifestError(f"{path}: cannot read manifest ({type(exc).__name__}: {exc})") from None
    return frame, path.parent, str(path)


@dataclass(frozen=True)
class ManifestTable:
    """A normalised samples table and what normalising it found: ``n_dropped`` rows the
    mapping dropped, the ``vocabulary`` name, ``focus`` (``"gaze"``, or ``"none"`` for a
    manifest without gaze columns) and the ``source`` it was read from."""

    samples: pd.DataFrame
    source: str
    n_dropped: int
    vocabulary: str
    focus: str


def normalise_manifest(
    frame: pd.DataFrame,
    *,
    root: str | Path,
    mapping: GraspMapping | None = None,
    vocabulary: Vocabulary | str = "v1",
    source: str = "manifest",
    check_images: bool = True,
) -> pd.DataFrame:
    """Validate a manifest table and return the normalised samples table (the table of
    :func:`normalise_manifest_table`, which returns it with its drop count and focus)."""
    return normalise_manifest_table(
        frame, root=root, mapping=mapping, vocabulary=vocabulary, source=source, check_images=check_images
    ).samples


def normalise_manifest_table(
    frame: pd.DataFrame,
    *,
    root: str | Path,
    mapping: GraspMapping | None = None,
    vocabulary: Vocabulary | str = "v1",
    source: str = "manifest",
    check_images: bool = True,
) -> ManifestTable:
    """Validate a manifest table and return the normalised samples table with what was found.

    Rows whose grasp name the mapping drops are left out (their count is
    ``result.n_dropped``).  Every other problem is collected and raised
    as one InvalidManifestError: missing columns, missing image files, unknown
    grasp names, gazes or boxes outside [0, 1], duplicate sample ids, empty
    object ids or groups, and object types in more than one group.  Labels
    belong to samples: an object type may carry several grasp types.

    Without gaze columns the result's ``focus`` is ``"none"``, and the table gets
    a ``focus`` column ``"none"`` and the image centre as its focus point.
    """
    root = Path(root)
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)
    mapping = mapping or GraspMapping.identity(vocab)
    frame = frame.copy()
    if "image_path" not in frame.columns and "file_name" in frame.columns:
        frame = frame.rename(columns={"file_name": "image_path"})
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise InvalidManifestError(
            f"{source}: missing column(s) {', '.join(missing)}; a manifest needs "
            f"{', '.join(REQUIRED_COLUMNS)} (optional: gaze_x, gaze_y, sample_id, object_id, group, "
            f"{', '.join(BOX_COLUMNS)})"
        )
    gaze_present = [c for c in GAZE_COLUMNS if c in frame.columns]
    if len(gaze_present) == 1:
        raise InvalidManifestError(
            f"{source}: gaze columns come together (gaze_x, gaze_y); found only "
            f"{gaze_present[0]}. Drop both for a dataset without gaze"
        )
    has_gaze = bool(gaze_present)
    boxes_present = [c for c in BOX_COLUMNS if c in frame.columns]
    problems: list[str] = []
    if boxes_present and len(boxes_present) != len(BOX_COLUMNS):
        problems.append(
            f"{source}: box columns must come together ({', '.join(BOX_COLUMNS)}); found only "
            f"{', '.join(boxes_present)}"
        )

    grasp_ids, dropped = mapping.lookup(frame["grasp_type"].tolist())
    n_dropped = int(dropped.sum())
    frame = frame.loc[~dropped].reset_index(drop=True)
    grasp_ids = grasp_ids[~dropped]
    if len(frame) == 0:
        raise InvalidManifestError(f"{source}: no samples left (after dropping {n_dropped} rows)")

    def text_column(col: str) -> tuple[pd.Series, np.ndarray]:
        values = frame[col]
        empty = values.isna().to_numpy() | (values.astype(str).str.strip() == "").to_numpy()
        return values.astype(str).str.strip(), empty

    image_rel, empty_image = text_column("image_path")
    objects, empty_object = text_column("object_type")
    if empty_image.any():
        problems.append(f"{source}: empty image_path in {describe_rows(np.flatnonzero(empty_image))}")
    if empty_object.any():
        problems.append(f"{source}: empty object_type in {describe_rows(np.flatnonzero(empty_object))}")

    unknown = np.array([g is None for g in grasp_ids], dtype=bool)
    if unknown.any():
        names = sorted({str(plain(v)) for v in frame.loc[unknown, "grasp_type"]})
        shown = ", ".join(repr(n) for n in names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
        problems.append(
            f"{source}: unknown grasp names {shown} in {describe_rows(np.flatnonzero(unknown))}; "
            f"{mapping.source} knows {', '.join(sorted(mapping.names)) or 'no names'}. Add them to the "
            "mapping file's grasp_names (or to its drop list)"
        )

    absolute = [(root / p) for p in image_rel]
    inside_rel = [relative_to_folder(p, root) for p in image_rel]
    if check_images:
        missing_img = np.array([not e and not a.is_file() for a, e in zip(absolute, empty_image)], dtype=bool)
        if missing_img.any():
            first = image_rel[missing_img].iloc[0]
            problems.append(
                f"{source}: image files missing for {describe_rows(np.flatnonzero(missing_img))} "
                f"(first: {show(first)} under {root}); image_path is relative to the manifest's "
                "folder"
            )

    gaze = {}
    for col in GAZE_COLUMNS if has_gaze else ():
        values = pd.to_numeric(frame[col], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values) | (values < 0.0) | (values > 1.0)
        if bad.any():
            problems.append(
                f"{source}: {col} missing or outside [0, 1] in {describe_rows(np.flatnonzero(bad))}"
                f" (first value: {show(frame[col].iloc[int(np.flatnonzero(bad)[0])])}); gazes are "
                "normalised image coordinates"
            )
        gaze[col] = values
    if not has_gaze:
        gaze = {c: np.full(len(frame), v, dtype=np.float64) for c, v in zip(GAZE_COLUMNS, NO_GAZE_FOCUS)}
    units = {}
    for col in UNIT_COLUMNS:
        if col in frame.columns:
            values, empty = text_column(col)
            if empty.any():
                problems.append(
                    f"{source}: empty {col} in {describe_rows(np.flatnonzero(empty))}; give every "
                    f"row one, or drop the column"
                )
            units[col] = values
    box = {}
    if len(boxes_present) == len(BOX_COLUMNS):
        for col in BOX_COLUMNS:
            box[col] = pd.to_numeric(frame[col], errors="coerce").to_numpy(dtype=np.float64)
        stacked = np.column_stack([box[c] for c in BOX_COLUMNS])
        bad = (
            (~np.isfinite(stacked) | (stacked < 0) | (stacked > 1)).any(axis=1)
            | (stacked[:, 0] > stacked[:, 2])
            | (stacked[:, 1] > stacked[:, 3])
        )
        if bad.any():
            problems.append(
                f"{source}: boxes outside [0, 1] or with x0 > x1 / y0 > y1 in {describe_rows(np.flatnonzero(bad))}"
            )

    if "sample_id" in frame.columns:
        ids, empty_id = text_column("sample_id")
        if empty_id.any():
            problems.append(f"{source}: empty sample_id in {describe_rows(np.flatnonzero(empty_id))}")
    else:
        outside = np.array([not e and inside is None for inside, e in zip(inside_rel, empty_image)], dtype=bool)
        if outside.any():
            first = image_rel[outside].iloc[0]
            problems.append(
                f"{source}: image_path lies outside the manifest's folder in {describe_rows(np.flatnonzero(outside))} "
                f"(first: {show(first)}, folder {root}); a sample id derived from it would publish that path in "
                "predictions, splits and submissions. Move the manifest to a folder above the images, or add a "
                "sample_id column"
            )
        ids = pd.Series(
            [Path(r if r is not None else p).with_suffix("").as_posix() for r, p in zip(inside_rel, image_rel)],
            index=image_rel.index,
        )
    dup = ids.duplicated(keep=False).to_numpy()
    if dup.any():
        hint = "" if "sample_id" in frame.columns else " (several rows share an image: add a sample_id column)"
        problems.append(f"{source}: duplicate sample ids in {describe_rows(np.flatnonzero(dup))}{hint}")

    if "group" in units and not empty_object.all():
        pairs = pd.DataFrame({"o": objects.to_numpy(), "g": units["group"].to_numpy()})[~empty_object]
        per_object = pairs.groupby("o")["g"].unique()
        straddling = per_object[per_object.map(len) > 1]
        if len(straddling):
            rows = np.flatnonzero(objects.isin(straddling.index).to_numpy())
            details = "; ".join(f"{show(o)}: {', '.join(sorted(map(str, g)))}" for o, g in list(straddling.items())[:5])
            problems.append(
                f"{source}: {len(straddling)} object type(s) lie in more than one group ({details}) "
                f"in {describe_rows(rows)}; a group holds whole object types"
            )
    if problems:
        raise InvalidManifestError(problems)

    out = pd.DataFrame(
        {
            "sample_id": ids.to_numpy(),
            "image": [str(a.resolve()) for a in absolute],
            "image_path": [r if r is not None else p for r, p in zip(inside_rel, image_rel)],
            "object_type": objects.to_numpy(),
            "grasp_type": grasp_ids.astype(str),
            "source_grasp": frame["grasp_type"].astype(str).to_numpy(),
            "gaze_x": gaze["gaze_x"],
            "gaze_y": gaze["gaze_y"],
        }
    )
    for col, values in units.items():
        out[col] = values.to_numpy()
    if not has_gaze:
        out["focus"] = "none"
    for col, values in box.items():
        out[col] = values
    taken = set(REQUIRED_COLUMNS) | set(GAZE_COLUMNS) | set(BOX_COLUMNS) | {"sample_id"}
    for col in frame.columns:
        if col not in taken and col not in out.columns:
            out[col] = frame[col].to_numpy()
    return ManifestTable(
        samples=out, source=source, n_dropped=n_dropped, vocabulary=vocab.name, focus="gaze" if has_gaze else "none"
    )


def manifest_vocabulary(
    mapping: GraspMapping | str | Path | None = None, vocabulary: Vocabulary | str | None = None
) -> tuple[Vocabulary, GraspMapping | None]:
    """The run's one vocabulary and the loaded mapping: ``vocabulary`` (e.g. ``--vocabulary``)
    and the mapping file's ``vocabulary`` must agree by content where both are given
    (else InvalidVocabularyError naming both); the one given is used, else v1."""
    if mapping is not None and not isinstance(mapping, GraspMapping):
        mapping = load_grasp_mapping(mapping, vocabulary=vocabulary)
    if isinstance(mapping, GraspMapping):
        vocab = agree_vocabularies(
            {
                f"mapping {mapping.source}": mapping.vocabulary,
                "--vocabulary": None if vocabulary is None else load_vocabulary(vocabulary),
            }
        )
    else:
        vocab = load_vocabulary("v1" if vocabulary is None else vocabulary)
    return vocab, mapping


def load_manifest(
    path: str | Path,
    *,
    mapping: GraspMapping | str | Path | None = None,
    vocabulary: Vocabulary | str | None = None,
    check_images: bool = True,
) -> pd.DataFrame:
    """Read and validate a manifest (file or folder); return the normalised samples table
    (columns :data:`SAMPLE_COLUMNS`, then optional object_id, group, focus, boxes and
    pass-through columns).  The vocabulary is :func:`manifest_vocabulary`'s.
    :func:`load_manifest_table` returns it with its drop count and focus."""
    return load_manifest_table(path, mapping=mapping, vocabulary=vocabulary, check_images=check_images).samples


def load_manifest_table(
    path: str | Path,
    *,
    mapping: GraspMapping | str | Path | None = None,
    vocabulary: Vocabulary | str | None = None,
    check_images: bool = True,
) -> ManifestTable:
    """:func:`load_manifest`'s table with its drop count, vocabulary and focus."""
    vocab, mapping = manifest_vocabulary(mapping, vocabulary)
    frame, root, source = read_manifest_table(path)
    return normalise_manifest_table(
        frame, root=root, mapping=mapping, vocabulary=vocab, source=source, check_images=check_images
    )
