"""Making object-aware splits (docs/protocol.md §2): the pure core.

:func:`check_samples` validates a samples table, :func:`make_split` draws the
unseen object types (or groups) and the validation samples from a seed, and
:func:`split_from_column` turns a user's own split column into a checked
:class:`~spbench.splits.model.Split`.  No file I/O here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from spbench.errors import InvalidInputError, describe_ids
from spbench.splits.model import SPLIT_NAMES, Split, _freeze
from spbench.vocabulary import Vocabulary, load_vocabulary

#: The paper's proportion: 28 of 62 object types unseen (§4.2).
PAPER_UNSEEN_SHARE = 28 / 62
#: The paper's validation share of the seen samples (§4.2).
PAPER_VAL_SHARE = 0.1

REQUIRED_COLUMNS = ("sample_id", "object_type", "grasp_type")
#: Optional columns the splitter reads (docs/protocol.md v1.1 §1): the physical object and the unit
#: that must not straddle seen and unseen.
OPTIONAL_COLUMNS = ("object_id", "group")
#: How a user-given split may name the sides of a group (``group,split`` table).
USER_SIDES = {"seen": "seen", "train": "seen", "unseen": "unseen", "test": "unseen"}


def check_samples(samples: pd.DataFrame, *, source: str = "samples") -> pd.DataFrame:
    """Validate a samples table for splitting; return ``sample_id, object_type,
    grasp_type`` (plus ``object_id`` and ``group`` where present) as strings,
    sorted by sample id.

    Raises InvalidInputError listing every problem: missing columns, empty or
    missing values, duplicate sample ids, an object type in two groups.  An
    object type may carry several grasp labels (docs/protocol.md v1.1 §1).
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


def majority_grasps(keys: Iterable[object], grasp_types: Iterable[object], order: Sequence[str]) -> dict[str, str]:
    """Key (object type or group) → its majority grasp type: the most frequent label among
    its samples, ties broken by the lowest index in ``order`` (the vocabulary's ids)."""
    rank = {g: i for i, g in enumerate(order)}
    counts: dict[str, dict[str, int]] = {}
    for key, grasp in zip(keys, grasp_types, strict=True):
        per = counts.setdefault(str(key), {})
        per[str(grasp)] = per.get(str(grasp), 0) + 1
    return {key: min(per, key=lambda g: (-per[g], rank.get(g, len(rank)), g)) for key, per in sorted(counts.items())}


def label_noise(object_types: ArrayLike, grasp_types: ArrayLike, order: Sequence[str]) -> float:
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


def _check_shares(seed: object, unseen_share: float, val_share: float) -> int:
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
    """Train and validation ids of the seen object types (docs/protocol.md §2.3).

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
    train: list[str],
    val: list[str],
    seed: int,
    params: dict[str, object],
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
    ``group``) by object type (docs/protocol.md §2).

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
        params: dict[str, object] = {"unseen_share": float(unseen_share), "val_share": float(val_share)}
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
    params: dict[str, object] = {"assigned_by": "user", "column": str(column)}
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
