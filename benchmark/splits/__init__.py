"""The object-aware splitter (docs/protocol.md §2) and frozen split files.

Object types, not samples, are split: seen object types give the train and
validation samples, unseen object types only the test samples.  The core
(:func:`make_split`) is a pure function of a samples table and a seed; the
shell writes a split as canonical JSON, records its SHA-256 in a manifest
(``MANIFEST.json``) and refuses to load a file whose hash does not match.

File layout (``format: spbench-split/1``), keys sorted, one id per line::

    {"dataset": "graspsynth-v1", "dataset_version": "...", "format": "spbench-split/1",
     "name": "graspsynth-v1/small/seed0", "params": {...}, "seed": 0, "vocabulary": "v1",
     "object_types": {"mug": {"grasp_type": "medium_wrap", "side": "seen"}, ...},
     "samples": {"train": {"mug": ["id", ...]}, "val": {...}, "test": {...}}}

Optional keys, written only when they carry something (so splits without
them keep their bytes and hashes): ``sample_grasp`` (sample id → grasp type,
for the samples whose label differs from their object type's majority grasp,
docs/protocol.md v1.1 §1) and ``groups`` (object type → group, when the table had a
``group`` column).

The hash of a split is the SHA-256 of exactly these bytes, so
``split_hash(split)`` equals the hash of its file.

A package by concern: :mod:`~spbench.splits.model` (the :class:`Split` value,
its tables and canonical serialisation), :mod:`~spbench.splits.make` (making
splits: the pure core) and :mod:`~spbench.splits.files` (split files, the hash
manifest, loading and verifying); the names other stages use are exported here.
"""

from __future__ import annotations

from spbench.splits.files import (
    MANIFEST_FORMAT,
    MANIFEST_NAME,
    default_splits_dir,
    find_manifest,
    load_split,
    read_manifest,
    resolve_split_path,
    save_split,
    verify_manifest,
    verify_split_file,
    write_manifest,
)
from spbench.splits.make import (
    OPTIONAL_COLUMNS,
    PAPER_UNSEEN_SHARE,
    PAPER_VAL_SHARE,
    REQUIRED_COLUMNS,
    USER_SIDES,
    allocate_unseen_counts,
    check_samples,
    label_noise,
    majority_grasps,
    make_split,
    split_from_column,
    val_count,
)
from spbench.splits.model import (
    SCORED_SPLITS,
    SPLIT_FORMAT,
    SPLIT_NAMES,
    Split,
    split_bytes,
    split_from_dict,
    split_hash,
    split_summary,
    split_table,
    split_to_dict,
)

__all__ = [
    "Split",
    "check_samples",
    "majority_grasps",
    "label_noise",
    "allocate_unseen_counts",
    "val_count",
    "make_split",
    "split_from_column",
    "split_table",
    "split_summary",
    "split_to_dict",
    "split_bytes",
    "split_hash",
    "split_from_dict",
    "default_splits_dir",
    "find_manifest",
    "read_manifest",
    "write_manifest",
    "save_split",
    "resolve_split_path",
    "verify_split_file",
    "load_split",
    "verify_manifest",
    "SPLIT_FORMAT",
    "SCORED_SPLITS",
    "SPLIT_NAMES",
    "MANIFEST_FORMAT",
    "MANIFEST_NAME",
    "PAPER_UNSEEN_SHARE",
    "PAPER_VAL_SHARE",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "USER_SIDES",
]
