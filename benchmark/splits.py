"""The object-aware splitter (PROTOCOL §2) and frozen split files.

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
PROTOCOL v1.1 §1) and ``groups`` (object type → group, when the table had a
``group`` column).

The hash of a split is the SHA-256 of exactly these bytes, so
``split_hash(split)`` equals the hash of its file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd

from benchmark.errors import InvalidInputError, InvalidVocabularyError, SplitMismatchError, describe_ids
from benchmark.io import (
    atomic_path,
    file_sha256,  # noqa: F401 (re-exported)
    write_text_atomic,
)
from benchmark.vocabulary import Vocabulary, load_vocabulary

SPLIT_FORMAT = "spbench-split/1"
MANIFEST_FORMAT = "spbench-split-manifest/1"
MANIFEST_NAME = "MANIFEST.json"
#: The three parts of a split (a sample's ``split`` value).
SPLIT_NAMES = ("train", "val", "test")

#: The paper's proportion: 28 of 62 object types unseen (§4.2).
PAPER_UNSEEN_SHARE = 28 / 62
#: The paper's validation share of the seen samples (§4.2).
PAPER_VAL_SHARE = 0.1

REQUIRED_COLUMNS = ("sample_id", "object_type", "grasp_type")
#: Optional columns the splitter reads (PROTOCOL v1.1 §1): the physical object and the unit
#: that must not straddle seen and unseen.
OPTIONAL_COLUMNS = ("object_id", "group")
#: How a user-given split may name the sides of a group (``group,split`` table).
USER_SIDES = {"seen": "seen", "train": "seen", "unseen": "unseen", "test": "unseen"}


def _freeze(mapping: Mapping) -> Mapping:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True, eq=False)
class Split:
    """A frozen object-aware split.

    ``object_grasp`` maps every object type to its majority grasp type;
    ``sample_object`` maps every sample id (of every side) to its object type;
    ``sample_grasp`` holds the labels of the samples that differ from their
    type's majority (empty for one grasp per type); ``object_group`` maps object
    types to groups (empty without a ``group`` column).
    Id tuples are sorted; equality compares the canonical serialisation.
    """

    dataset: str
    dataset_version: str
    vocabulary: str
    seed: int
    params: Mapping[str, object]
    object_grasp: Mapping[str, str]
    seen_object_types: tuple[str, ...]
    unseen_object_types: tuple[str, ...]
    train_ids: tuple[str, ...]
    val_ids: tuple[str, ...]
    test_ids: tuple[str, ...]
    sample_object: Mapping[str, str] = field(repr=False)
    name: str = ""
    sample_grasp: Mapping[str, str] = field(default_factory=dict, repr=False)
    object_group: Mapping[str, str] = field(default_factory=dict, repr=False)

    def ids(self, side: str) -> tuple[str, ...]:
        """Sample ids of ``side`` ('train', 'val' or 'test')."""
        if side not in SPLIT_NAMES:
            raise InvalidInputError(f"unknown split side {side!r}; expected one of {', '.join(SPLIT_NAMES)}")
        return {"train": self.train_ids, "val": self.val_ids, "test": self.test_ids}[side]

    @property
    def n_samples(self) -> int:
        return len(self.train_ids) + len(self.val_ids) + len(self.test_ids)

    def grasp_of(self, sample_id: str) -> str:
        """The grasp label of one sample (its own, else its object type's majority)."""
        return self.sample_grasp.get(sample_id) or self.object_grasp[self.sample_object[sample_id]]

    def side_of(self) -> dict[str, str]:
        """Sample id → side."""
        out = {}
        for side in SPLIT_NAMES:
            out.update(dict.fromkeys(self.ids(side), side))
        return out

    def __eq__(self, other) -> bool:
        if not isinstance(other, Split):
            return NotImplemented
        return split_bytes(self) == split_bytes(other)

    def __hash__(self) -> int:
        return hash(split_hash(self))


# --------------------------------------------------------------------------- core


def check_samples(samples: pd.DataFrame, *, source: str = "samples") -> pd.DataFrame:
    """Validate a samples table for splitting; return ``sample_id, object_type,
    grasp_type`` (plus ``object_id`` and ``group`` where present) as strings,
    sorted by sample id.

    Raises InvalidInputError listing every problem: missing columns, empty or
    missing values, duplicate sample ids, an object type in two groups.  An
    object type may carry several grasp labels (PROTOCOL v1.1 §1).
    """
    missing = [c for c in REQUIRED_COLUMNS if c not in samples.columns]
    if missing:
        raise InvalidInputError(
            f"{source}: missing column(s) {', '.join(missing)}; a samples table needs "
            f"{', '.join(REQUIRED_COLUMNS)} (optional: {', '.join(OPTIONAL_COLUMNS)})"
        )
    columns = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in samples.columns]
    table = samples.loc[:, columns].copy()
    problems = []
    if len(table) == 0:
        raise InvalidInputError(f"{source}: no samples")
    for col in columns:
        bad = table[col].isna() | (table[col].astype(str).str.strip() == "")
        if bad.any():
            rows = [int(i) for i in np.flatnonzero(bad.to_numpy())]
            problems.append(f"{source}: empty {col} in rows {describe_ids(rows)}")
    if problems:
        raise InvalidInputError(problems)
    table = table.astype(str)
    dup = table["sample_id"][table["sample_id"].duplicated()].unique().tolist()
    if dup:
        problems.append(f"{source}: duplicate sample ids {describe_ids(sorted(dup))}; ids must be unique")
    if "group" in table.columns:
        groups = table.groupby("object_type")["group"].unique()
        split_types = groups[groups.map(len) > 1]
        if len(split_types):
            details = [f"{obj!r} in {', '.join(sorted(map(str, g)))}" for obj, g in split_types.items()]
            problems.append(
                f"{source}: {len(details)} object type(s) lie in more than one group "
                f"({'; '.join(details[:5])}); every object type belongs to one group"
            )
    if problems:
        raise InvalidInputError(problems)
    return table.sort_values("sample_id", kind="stable").reset_index(drop=True)


def majority_grasps(keys, grasp_types, order) -> dict[str, str]:
    """Key (object type or group) → its majority grasp type: the most frequent label among
    its samples, ties broken by the lowest index in ``order`` (the vocabulary's ids)."""
    rank = {g: i for i, g in enumerate(order)}
    counts: dict[str, dict[str, int]] = {}
    for key, grasp in zip(keys, grasp_types, strict=True):
        per = counts.setdefault(str(key), {})
        per[str(grasp)] = per.get(str(grasp), 0) + 1
    return {key: min(per, key=lambda g: (-per[g], rank.get(g, len(rank)), g)) for key, per in sorted(counts.items())}


def label_noise(object_types, grasp_types, order) -> float:
    """Share of samples whose label differs from their object type's majority grasp
    (the ceiling label noise puts on accuracy is 1 minus it); NaN for no samples."""
    objects = np.asarray(object_types, dtype=str)
    grasps = np.asarray(grasp_types, dtype=str)
    if len(objects) == 0:
        return float("nan")
    majority = majority_grasps(objects, grasps, order)
    return float(np.mean([majority[o] != g for o, g in zip(objects, grasps, strict=True)]))


def _round_half_up(x: float) -> int:
    return int(math.floor(x + 0.5))


def allocate_unseen_counts(n_types: Mapping[str, int], unseen_share: float, rng: np.random.Generator) -> dict[str, int]:
    """Number of unseen object types per grasp type.

    Grasp types with one object type get 0; the others get between 1 and
    n - 1, and the total is as close to ``unseen_share`` × (all object types) as
    those bounds allow.  Fractional parts decide who gets the remainder
    (largest first, ties broken by ``rng``), so different seeds may move one
    object type between grasp types.
    """
    grasps = sorted(n_types)
    total_types = sum(n_types.values())
    lo = {g: (1 if n_types[g] >= 2 else 0) for g in grasps}
    hi = {g: (n_types[g] - 1 if n_types[g] >= 2 else 0) for g in grasps}
    target = _round_half_up(unseen_share * total_types)
    target = min(max(target, sum(lo.values())), sum(hi.values()))
    ideal = {g: unseen_share * n_types[g] for g in grasps}
    counts = {g: min(max(int(math.floor(ideal[g])), lo[g]), hi[g]) for g in grasps}
    tiebreak = dict(zip(grasps, rng.random(len(grasps)), strict=True))
    remainder = {g: ideal[g] - counts[g] for g in grasps}
    while sum(counts.values()) < target:
        options = [g for g in grasps if counts[g] < hi[g]]
        best = max(options, key=lambda g: (remainder[g], tiebreak[g]))
        counts[best] += 1
        remainder[best] -= 1.0
    while sum(counts.values()) > target:
        options = [g for g in grasps if counts[g] > lo[g]]
        worst = min(options, key=lambda g: (remainder[g], tiebreak[g]))
        counts[worst] -= 1
        remainder[worst] += 1.0
    return counts


def val_count(n: int, val_share: float) -> int:
    """Validation samples taken from a seen object type with ``n`` samples:
    round(val_share·n), at least 1 when n ≥ 2, and always leaving ≥ 1 for training."""
    if n < 2:
        return 0
    return min(max(_round_half_up(val_share * n), 1), n - 1)


def _check_shares(seed, unseen_share, val_share) -> int:
    if not 0.0 < unseen_share < 1.0:
        raise InvalidInputError(f"unseen_share must lie in (0, 1); got {unseen_share!r}")
    if not 0.0 <= val_share < 1.0:
        raise InvalidInputError(f"val_share must lie in [0, 1); got {val_share!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


def _unit_column(table: pd.DataFrame) -> str:
    """The unit that is assigned to seen or unseen: the group where given, else the object type."""
    return "group" if "group" in table.columns else "object_type"


def _validation(
    table: pd.DataFrame, seen: list[str], val_share: float, rng: np.random.Generator
) -> tuple[list[str], list[str]]:
    """Train and validation ids of the seen object types (PROTOCOL §2.3).

    Per object type, about ``val_share`` of its samples go to validation
    (:func:`val_count`).  With an ``object_id`` column whole physical objects
    are taken (shuffled, until the count is reached, always leaving one for
    training), so no object has photos on both sides; a type with a single
    physical object stays in training.
    """
    train: list[str] = []
    val: list[str] = []
    by_object = {obj: rows for obj, rows in table.groupby("object_type", sort=True)}
    for obj in seen:
        rows = by_object[obj]  # sorted by sample id, because the table is
        ids = rows["sample_id"].tolist()
        k = val_count(len(ids), val_share)
        if "object_id" not in table.columns:
            order = rng.permutation(len(ids))
            val.extend(ids[i] for i in order[:k])
            train.extend(ids[i] for i in order[k:])
            continue
        physical = sorted(rows["object_id"].unique())
        order = rng.permutation(len(physical))
        taken: set[str] = set()
        n_taken = 0
        sizes = rows["object_id"].value_counts()
        for i in order[: max(len(physical) - 1, 0)]:
            if n_taken >= k:
                break
            taken.add(physical[i])
            n_taken += int(sizes[physical[i]])
        in_val = rows["object_id"].isin(taken).to_numpy()
        val.extend(rows["sample_id"][in_val])
        train.extend(rows["sample_id"][~in_val])
    return train, val


def _build_split(
    table: pd.DataFrame,
    vocab: Vocabulary,
    *,
    unseen_types: set[str],
    train,
    val,
    seed: int,
    params: dict,
    dataset: str,
    dataset_version: str,
    name: str,
) -> Split:
    object_grasp = majority_grasps(table["object_type"], table["grasp_type"], vocab.ids)
    sample_grasp = {
        sid: g
        for sid, obj, g in zip(table["sample_id"], table["object_type"], table["grasp_type"], strict=True)
        if object_grasp[obj] != g
    }
    object_group = (
        dict(sorted(table.groupby("object_type")["group"].first().items())) if "group" in table.columns else {}
    )
    test = table["sample_id"][table["object_type"].isin(unseen_types)].tolist()
    return Split(
        dataset=str(dataset),
        dataset_version=str(dataset_version),
        vocabulary=vocab.name,
        seed=seed,
        params=_freeze(params),
        object_grasp=_freeze(object_grasp),
        seen_object_types=tuple(sorted(o for o in object_grasp if o not in unseen_types)),
        unseen_object_types=tuple(sorted(unseen_types)),
        train_ids=tuple(sorted(train)),
        val_ids=tuple(sorted(val)),
        test_ids=tuple(sorted(test)),
        sample_object=_freeze(dict(zip(table["sample_id"], table["object_type"], strict=True))),
        name=str(name),
        sample_grasp=_freeze(dict(sorted(sample_grasp.items()))),
        object_group=_freeze(object_group),
    )


def make_split(
    samples: pd.DataFrame,
    *,
    seed: int,
    unseen_share: float = PAPER_UNSEEN_SHARE,
    val_share: float = PAPER_VAL_SHARE,
    vocabulary: Vocabulary | str = "v1",
    dataset: str = "custom",
    dataset_version: str = "unversioned",
    name: str = "",
    extra_params: Mapping[str, object] | None = None,
    source: str = "samples",
    unit_sides: Mapping[str, str] | None = None,
) -> Split:
    """Split ``samples`` (``sample_id, object_type, grasp_type``, optional ``object_id``,
    ``group``) by object type (PROTOCOL §2).

    1. Units (groups where a ``group`` column exists, else object types) are
       grouped by their majority grasp type (ties: lowest vocabulary index).
    2. Per grasp type with ≥ 2 units, a seeded shuffle puts at least one on
       each side; counts aim at ``unseen_share`` of all units.  Single-unit
       grasp types stay seen.  ``unit_sides`` (unit → ``seen``/``unseen``, a
       user's split) replaces this step; every unit must be in it.
    3. Seen samples go ~``val_share`` to validation per object type (stratified,
       seeded; whole physical objects where ``object_id`` exists), the rest to
       train; all unseen samples form the test split.

    The result depends only on the table's content (not its row order), the
    seed and the shares.
    """
    seed = _check_shares(seed, unseen_share, val_share)
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)
    table = check_samples(samples, source=source)
    vocab.encode(table["grasp_type"].unique(), source=source)
    unit = _unit_column(table)

    # Two independent streams: the unit assignment does not shift when
    # sample counts change, and vice versa.
    type_rng = np.random.default_rng([seed, 0])
    val_rng = np.random.default_rng([seed, 1])

    unit_grasp = majority_grasps(table[unit], table["grasp_type"], vocab.ids)
    if unit_sides is None:
        by_grasp: dict[str, list[str]] = {}
        for u in sorted(unit_grasp):
            by_grasp.setdefault(unit_grasp[u], []).append(u)
        counts = allocate_unseen_counts({g: len(v) for g, v in by_grasp.items()}, unseen_share, type_rng)
        unseen_units: set[str] = set()
        for grasp in sorted(by_grasp):
            units = by_grasp[grasp]
            order = type_rng.permutation(len(units))
            unseen_units.update(units[i] for i in order[: counts[grasp]])
        params = {"unseen_share": float(unseen_share), "val_share": float(val_share)}
    else:
        unseen_units = _user_unseen_units(unit_sides, set(unit_grasp), unit=unit, source=source)
        params = {"val_share": float(val_share), "assigned_by": "user"}
    if unit == "group":
        params["unit"] = "group"
    if "object_id" in table.columns:
        params["validation_by"] = "object_id"
    unseen_types = set(table["object_type"][table[unit].isin(unseen_units)])
    seen = sorted(set(table["object_type"]) - unseen_types)
    train, val = _validation(table, seen, val_share, val_rng)
    params.update(dict(extra_params or {}))
    return _build_split(
        table,
        vocab,
        unseen_types=unseen_types,
        train=train,
        val=val,
        seed=seed,
        params=params,
        dataset=dataset,
        dataset_version=dataset_version,
        name=name,
    )


def _user_unseen_units(unit_sides: Mapping[str, str], units: set[str], *, unit: str, source: str) -> set[str]:
    """The unseen units of a ``group,split`` table, after checking it names every unit once."""
    sides = {str(k): str(v).strip().lower() for k, v in unit_sides.items()}
    problems = []
    odd = sorted(k for k, v in sides.items() if v not in USER_SIDES)
    if odd:
        problems.append(
            f"{source}: {unit}s {describe_ids(odd)} have sides other than "
            f"{', '.join(USER_SIDES)} (validation is taken from the seen side by the splitter)"
        )
    missing = sorted(units - set(sides))
    if missing:
        problems.append(
            f"{source}: the split table does not place {unit}s {describe_ids(missing)}; every unit needs a side"
        )
    unknown = sorted(set(sides) - units)
    if unknown:
        problems.append(f"{source}: the split table names {unit}s {describe_ids(unknown)} that the samples lack")
    if problems:
        raise InvalidInputError(problems)
    unseen = {u for u, v in sides.items() if USER_SIDES[v] == "unseen"}
    if not unseen or unseen == units:
        raise InvalidInputError(
            f"{source}: a split needs seen and unseen {unit}s; this one has "
            f"{len(units) - len(unseen)} seen and {len(unseen)} unseen"
        )
    return unseen


def split_from_column(
    samples: pd.DataFrame,
    column: str = "split",
    *,
    vocabulary: Vocabulary | str = "v1",
    dataset: str = "custom",
    dataset_version: str = "unversioned",
    name: str = "",
    extra_params: Mapping[str, object] | None = None,
    source: str = "samples",
) -> Split:
    """Freeze a user's split given per sample in ``column`` (train / val / test).

    Checked against the protocol (§2.4): no unit (group, else object type) has
    samples both in test and in train or validation (test holds only unseen
    types), no physical object (``object_id``) has photos in both train and
    validation, and every value is train, val or test.  Raises one
    InvalidInputError listing every problem.
    """
    vocab = vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)
    if column not in samples.columns:
        raise InvalidInputError(
            f"{source}: no column {column!r}; a user's split needs one value per sample (train, val or test)"
        )
    table = check_samples(samples, source=source)
    vocab.encode(table["grasp_type"].unique(), source=source)
    side = samples.set_index(samples["sample_id"].astype(str))[column]
    side = table["sample_id"].map(side).astype(str).str.strip().str.lower()
    problems = []
    bad = ~side.isin(SPLIT_NAMES)
    if bad.any():
        problems.append(
            f"{source}: column {column!r} of samples {describe_ids(table['sample_id'][bad].tolist())} "
            f"holds {sorted(set(side[bad]))[:5]}; expected one of {', '.join(SPLIT_NAMES)}"
        )
    unit = _unit_column(table)
    is_test = side == "test"
    both = sorted(set(table[unit][is_test]) & set(table[unit][~is_test & ~bad]))
    if both:
        problems.append(
            f"{source}: {unit}s {describe_ids(both)} have samples in test and in train/val; "
            "a unit is either seen (train, val) or unseen (test only)"
        )
    if "object_id" in table.columns:
        straddle = sorted(set(table["object_id"][side == "train"]) & set(table["object_id"][side == "val"]))
        if straddle:
            problems.append(
                f"{source}: physical objects {describe_ids(straddle)} have photos in train and in "
                "val; validation takes whole objects"
            )
    if not bad.any() and (not is_test.any() or is_test.all()):
        problems.append(f"{source}: a split needs seen (train/val) and unseen (test) samples")
    if problems:
        raise InvalidInputError(problems)
    params = {"assigned_by": "user", "column": str(column)}
    if unit == "group":
        params["unit"] = "group"
    params.update(dict(extra_params or {}))
    unseen_types = set(table["object_type"][is_test])
    return _build_split(
        table,
        vocab,
        unseen_types=unseen_types,
        train=table["sample_id"][side == "train"].tolist(),
        val=table["sample_id"][side == "val"].tolist(),
        seed=0,
        params=params,
        dataset=dataset,
        dataset_version=dataset_version,
        name=name,
    )


def split_table(split: Split) -> pd.DataFrame:
    """``sample_id, split, object_type, grasp_type`` (each sample's own label) for every
    sample of the split, plus ``group`` where the split has groups; ordered train, val,
    test and by id within each."""
    rows = []
    for side in SPLIT_NAMES:
        for sid in split.ids(side):
            rows.append((sid, side, split.sample_object[sid], split.grasp_of(sid)))
    frame = pd.DataFrame(rows, columns=["sample_id", "split", "object_type", "grasp_type"])
    if split.object_group:
        frame["group"] = frame["object_type"].map(split.object_group)
    return frame


def split_summary(split: Split) -> pd.DataFrame:
    """Per grasp type (vocabulary order): seen/unseen object types and
    train/val/test samples, plus a final ``total`` row."""
    table = split_table(split)
    seen = set(split.seen_object_types)
    present = set(split.object_grasp.values())
    try:  # vocabulary order, as in every probability table
        order = list(load_vocabulary(split.vocabulary).ids)
    except InvalidVocabularyError:
        order = []
    grasps = [g for g in order if g in present] + sorted(present - set(order))
    rows = []
    for g in grasps:
        objs = [o for o, gg in split.object_grasp.items() if gg == g]
        sub = table[table["grasp_type"] == g]
        rows.append(
            {
                "grasp_type": g,
                "seen_types": sum(o in seen for o in objs),
                "unseen_types": sum(o not in seen for o in objs),
                "train": int((sub["split"] == "train").sum()),
                "val": int((sub["split"] == "val").sum()),
                "test": int((sub["split"] == "test").sum()),
            }
        )
    frame = pd.DataFrame(rows, columns=["grasp_type", "seen_types", "unseen_types", "train", "val", "test"])
    total = {"grasp_type": "total", **{c: int(frame[c].sum()) for c in frame.columns[1:]}}
    return pd.concat([frame, pd.DataFrame([total])], ignore_index=True)


# --------------------------------------------------------------- serialisation


def split_to_dict(split: Split) -> dict:
    """The JSON form of a split (see the module docstring)."""
    seen = set(split.seen_object_types)
    samples: dict[str, dict[str, list[str]]] = {}
    for side in SPLIT_NAMES:
        grouped: dict[str, list[str]] = {}
        for sid in split.ids(side):
            grouped.setdefault(split.sample_object[sid], []).append(sid)
        samples[side] = {obj: sorted(ids) for obj, ids in sorted(grouped.items())}
    return {
        "format": SPLIT_FORMAT,
        "name": split.name,
        "dataset": split.dataset,
        "dataset_version": split.dataset_version,
        "vocabulary": split.vocabulary,
        "seed": split.seed,
        "params": dict(split.params),
        "object_types": {
            obj: {"grasp_type": g, "side": "seen" if obj in seen else "unseen"}
            for obj, g in sorted(split.object_grasp.items())
        },
        "samples": samples,
        # optional keys, absent when empty so that splits without them keep their hashes
        **({"sample_grasp": dict(sorted(split.sample_grasp.items()))} if split.sample_grasp else {}),
        **({"groups": dict(sorted(split.object_group.items()))} if split.object_group else {}),
    }


def split_bytes(split: Split) -> bytes:
    """Canonical serialisation: sorted keys, indent 1, fixed separators, UTF-8,
    trailing newline.  Byte-stable, so its SHA-256 is the split's hash."""
    text = json.dumps(
        split_to_dict(split), sort_keys=True, indent=1, separators=(",", ": "), ensure_ascii=False, allow_nan=False
    )
    return (text + "\n").encode("utf-8")


def split_hash(split: Split) -> str:
    """SHA-256 (hex) of the split's canonical serialisation; every score carries it."""
    return hashlib.sha256(split_bytes(split)).hexdigest()


def split_from_dict(data: dict, *, source: str = "split") -> Split:
    """Rebuild a Split from its JSON form, checking its internal consistency."""
    problems = []
    if not isinstance(data, dict) or data.get("format") != SPLIT_FORMAT:
        raise InvalidInputError(f'{source}: not a split file (expected "format": {SPLIT_FORMAT!r})')
    for key in ("dataset", "dataset_version", "vocabulary", "seed", "params", "object_types", "samples"):
        if key not in data:
            problems.append(f"{source}: missing key {key!r}")
    if problems:
        raise InvalidInputError(problems)
    objects = data["object_types"]
    object_grasp = {o: str(v["grasp_type"]) for o, v in objects.items()}
    seen = sorted(o for o, v in objects.items() if v.get("side") == "seen")
    unseen = sorted(o for o, v in objects.items() if v.get("side") == "unseen")
    odd = sorted(o for o, v in objects.items() if v.get("side") not in ("seen", "unseen"))
    if odd:
        problems.append(f"{source}: object types with a side other than seen/unseen: {describe_ids(odd)}")
    sample_object: dict[str, str] = {}
    ids_by_side: dict[str, list[str]] = {}
    for side in SPLIT_NAMES:
        ids_by_side[side] = []
        for obj, ids in data["samples"].get(side, {}).items():
            if obj not in objects:
                problems.append(f"{source}: {side} lists object type {obj!r} that object_types lacks")
                continue
            expected_side = "unseen" if side == "test" else "seen"
            if objects[obj].get("side") != expected_side:
                problems.append(f"{source}: {side} holds samples of {objects[obj].get('side')} type {obj!r}")
            for sid in ids:
                if sid in sample_object:
                    problems.append(f"{source}: sample id {sid!r} listed twice")
                sample_object[sid] = obj
                ids_by_side[side].append(sid)
    sample_grasp = {str(k): str(v) for k, v in (data.get("sample_grasp") or {}).items()}
    stray = sorted(set(sample_grasp) - set(sample_object))
    if stray:
        problems.append(f"{source}: sample_grasp names samples {describe_ids(stray)} that no side lists")
    groups = {str(k): str(v) for k, v in (data.get("groups") or {}).items()}
    if groups and set(groups) != set(objects):
        problems.append(f"{source}: groups must name every object type once")
    if groups:
        sides_of_group: dict[str, set] = {}
        for obj, g in groups.items():
            sides_of_group.setdefault(g, set()).add(objects[obj].get("side"))
        both = sorted(g for g, v in sides_of_group.items() if len(v) > 1)
        if both:
            problems.append(f"{source}: groups {describe_ids(both)} are both seen and unseen")
    if problems:
        raise InvalidInputError(problems)
    return Split(
        dataset=str(data["dataset"]),
        dataset_version=str(data["dataset_version"]),
        vocabulary=str(data["vocabulary"]),
        seed=int(data["seed"]),
        params=_freeze(data["params"]),
        object_grasp=_freeze(dict(sorted(object_grasp.items()))),
        seen_object_types=tuple(seen),
        unseen_object_types=tuple(unseen),
        train_ids=tuple(sorted(ids_by_side["train"])),
        val_ids=tuple(sorted(ids_by_side["val"])),
        test_ids=tuple(sorted(ids_by_side["test"])),
        sample_object=_freeze(sample_object),
        name=str(data.get("name", "")),
        sample_grasp=_freeze(dict(sorted(sample_grasp.items()))),
        object_group=_freeze(dict(sorted(groups.items()))),
    )


# ------------------------------------------------------------------- manifest


def default_splits_dir() -> Path:
    """The repository's ``splits/`` folder (override with ``$SPBENCH_SPLITS_DIR``).

    A checkout or editable install reads the repository's folder; an installed
    wheel carries a copy as ``benchmark/_frozen_splits``.
    """
    env = os.environ.get("SPBENCH_SPLITS_DIR")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parent.parent / "splits"
    if repo.is_dir():
        return repo
    return Path(__file__).resolve().parent / "_frozen_splits"


def find_manifest(path: str | Path) -> Path | None:
    """The nearest ``MANIFEST.json`` in ``path``'s folder or one of its parents."""
    path = Path(path).resolve()
    for folder in [path.parent, *path.parent.parents]:
        candidate = folder / MANIFEST_NAME
        if candidate.is_file():
            return candidate
    return None


def read_manifest(manifest_path: str | Path) -> dict[str, str]:
    """Relative path (POSIX) → SHA-256 for every file a manifest lists."""
    manifest_path = Path(manifest_path)
    try:
        data = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise SplitMismatchError(f"{manifest_path}: cannot read split manifest ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("files"), dict):
        raise SplitMismatchError(
            f'{manifest_path}: not a split manifest (expected "format": {MANIFEST_FORMAT!r} and a "files" mapping)'
        )
    return {str(k): str(v) for k, v in data["files"].items()}


def write_manifest(manifest_path: str | Path, files: Mapping[str, str]) -> Path:
    """Write a manifest (sorted, canonical) atomically."""
    data = {"format": MANIFEST_FORMAT, "files": dict(sorted(files.items()))}
    text = json.dumps(data, sort_keys=True, indent=1, separators=(",", ": ")) + "\n"
    return write_text_atomic(manifest_path, text)


def _relative_key(path: Path, manifest_path: Path) -> str:
    return path.resolve().relative_to(manifest_path.resolve().parent).as_posix()


def save_split(split: Split, path: str | Path, *, manifest: str | Path | None = None) -> tuple[Path, str]:
    """Write ``split`` canonically to ``path`` and record its hash in a manifest.

    The manifest is ``manifest`` if given, else the nearest existing
    ``MANIFEST.json`` above ``path``, else a new one beside ``path``.  Returns
    ``(path, sha256)``.  The split is written first; should writing the
    manifest fail, loading reports the missing entry rather than a wrong one.
    """
    path = Path(path)
    manifest_path = Path(manifest) if manifest else (find_manifest(path) or path.parent / MANIFEST_NAME)
    payload = split_bytes(split)
    digest = hashlib.sha256(payload).hexdigest()
    files = read_manifest(manifest_path) if manifest_path.is_file() else {}
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        key = _relative_key(path, manifest_path)
    except ValueError:
        raise InvalidInputError(
            f"{path}: lies outside the folder of manifest {manifest_path}; save it below that folder"
        ) from None
    with atomic_path(path) as tmp:
        tmp.write_bytes(payload)
    files[key] = digest
    write_manifest(manifest_path, files)
    return path, digest


def resolve_split_path(path_or_name: str | Path, *, splits_dir: str | Path | None = None) -> Path:
    """A split file path, or a name relative to the splits folder
    (``graspsynth-v1/small/seed0`` → ``splits/graspsynth-v1/small/seed0.json``)."""
    candidate = Path(path_or_name)
    if candidate.is_file():
        return candidate
    root = Path(splits_dir) if splits_dir else default_splits_dir()
    for option in (root / candidate, root / f"{path_or_name}.json"):
        if option.is_file():
            return option
    raise SplitMismatchError(
        f"split {str(path_or_name)!r}: no such file, nor {root / f'{path_or_name}.json'}; "
        "run `spbench splits show` on a file, or list the folder"
    )


def verify_split_file(path: str | Path, *, manifest: str | Path | None = None) -> str:
    """Check one split file against its manifest; return its SHA-256.

    Raises SplitMismatchError naming the file when there is no manifest, the
    manifest has no entry for it, or the hashes differ.
    """
    path = Path(path)
    manifest_path = Path(manifest) if manifest else find_manifest(path)
    if manifest_path is None or not manifest_path.is_file():
        raise SplitMismatchError(
            f"{path}: no {MANIFEST_NAME} found beside it or in a parent folder; a frozen split must be "
            "recorded in a manifest (write it with `spbench splits make`)"
        )
    files = read_manifest(manifest_path)
    try:
        key = _relative_key(path, manifest_path)
    except ValueError:
        key = path.name
    if key not in files:
        raise SplitMismatchError(
            f"{path}: not listed in {manifest_path}; only splits recorded in the manifest can be loaded "
            "(write it with `spbench splits make`)"
        )
    digest = file_sha256(path)
    if digest != files[key]:
        raise SplitMismatchError(
            f"{path}: SHA-256 {digest[:12]}… does not match {files[key][:12]}… recorded in "
            f"{manifest_path}; the file was changed after it was frozen. Restore it (git checkout) "
            "or make a new split under a new name"
        )
    return digest


def load_split(
    path_or_name: str | Path,
    *,
    splits_dir: str | Path | None = None,
    manifest: str | Path | None = None,
) -> Split:
    """Load a frozen split after verifying its hash against the manifest.

    A mismatch or a missing manifest entry is a SplitMismatchError naming the file.
    """
    path = resolve_split_path(path_or_name, splits_dir=splits_dir)
    verify_split_file(path, manifest=manifest)
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SplitMismatchError(f"{path}: not valid JSON ({exc})") from None
    split = split_from_dict(data, source=str(path))
    if split_bytes(split) != path.read_bytes():
        raise SplitMismatchError(
            f"{path}: not in canonical form (its hash would differ from the split it describes); "
            "rewrite it with `spbench splits make`"
        )
    return split


def verify_manifest(splits_dir: str | Path | None = None) -> tuple[dict[str, str], list[str]]:
    """Verify every file under a splits folder against its ``MANIFEST.json``.

    Returns ``(ok, problems)``: ``ok`` maps relative paths to their verified
    hashes; ``problems`` has one line per missing file, changed file, or
    ``*.json`` split file that the manifest does not list.
    """
    root = Path(splits_dir) if splits_dir else default_splits_dir()
    manifest_path = root / MANIFEST_NAME
    if not manifest_path.is_file():
        return {}, [f"{root}: no {MANIFEST_NAME}; nothing can be verified"]
    files = read_manifest(manifest_path)
    ok: dict[str, str] = {}
    problems: list[str] = []
    for key, expected in sorted(files.items()):
        target = root / key
        if not target.is_file():
            problems.append(f"{target}: listed in {manifest_path} but missing")
            continue
        digest = file_sha256(target)
        if digest != expected:
            problems.append(
                f"{target}: SHA-256 {digest[:12]}… does not match {expected[:12]}… recorded in {manifest_path}"
            )
        else:
            ok[key] = digest
    for target in sorted(root.rglob("*.json")):
        key = target.relative_to(root).as_posix()
        if target.name != MANIFEST_NAME and key not in files:
            problems.append(f"{target}: split file not listed in {manifest_path}")
    return ok, problems
