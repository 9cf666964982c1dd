"""The frozen split value and its canonical form: :class:`Split`, its tables
(:func:`split_table`, :func:`split_summary`) and its serialisation
(:func:`split_to_dict`, :func:`split_bytes`, :func:`split_hash`,
:func:`split_from_dict`).  Serialisation lives with the value because a split's
equality and hash are those of its canonical bytes.  See :mod:`spbench.splits`
for the file layout.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, TypeVar

import pandas as pd

from spbench.errors import InvalidInputError, InvalidVocabularyError, describe_ids
from spbench.vocabulary import load_vocabulary

SPLIT_FORMAT = "spbench-split/1"
#: The three parts of a split (a sample's ``split`` value).
SPLIT_NAMES = ("train", "val", "test")
#: The parts that are scored: the seen validation split and the unseen test split (train only fits).
SCORED_SPLITS = ("val", "test")


_K = TypeVar("_K")
_V = TypeVar("_V")


def _freeze(mapping: Mapping[_K, _V]) -> Mapping[_K, _V]:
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

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Split):
            return NotImplemented
        return split_bytes(self) == split_bytes(other)

    def __hash__(self) -> int:
        return hash(split_hash(self))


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


def split_to_dict(split: Split) -> dict[str, Any]:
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


def split_from_dict(data: dict[str, Any], *, source: str = "split") -> Split:
    """Rebuild a Split from its JSON form, checking its internal consistency."""
    problems: list[str] = []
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
        sides_of_group: dict[str, set[str | None]] = {}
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
