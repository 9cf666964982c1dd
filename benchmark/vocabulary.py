"""Grasp vocabularies: ordered lists of grasp types tied to Feix numbers.

A vocabulary is data, not code.  ``v1`` ships with the package
(``benchmark/vocabularies/v1.json``); any other vocabulary is a small JSON or
YAML file with the same fields::

    {"name": "my5", "grasp_types": [
        {"id": "power", "display_name": "Power", "feix": 1}, ...]}

The order of ``grasp_types`` is the column order of every probability table.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from spbench.errors import InvalidVocabularyError, describe_ids
from spbench.io import read_mapping_file

_ID_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class GraspType:
    """One grasp class: a stable snake_case ``id``, a display name and its
    number in the Feix GRASP taxonomy (1..33)."""

    id: str
    display_name: str
    feix: int


@dataclass(frozen=True)
class Vocabulary:
    """An ordered, immutable list of grasp types (K classes)."""

    name: str
    grasp_types: tuple[GraspType, ...]
    description: str = ""

    def __post_init__(self) -> None:
        problems = []
        if not self.grasp_types:
            problems.append(f"vocabulary {self.name!r}: needs at least one grasp type")
        ids = [g.id for g in self.grasp_types]
        feix = [g.feix for g in self.grasp_types]
        for g in self.grasp_types:
            if not _ID_PATTERN.match(g.id):
                problems.append(
                    f"vocabulary {self.name!r}: grasp id {g.id!r} must be snake_case "
                    "(lower-case letters, digits, underscores)"
                )
            if not (isinstance(g.feix, int) and 1 <= g.feix <= 33):
                problems.append(
                    f"vocabulary {self.name!r}: grasp {g.id!r} has Feix number {g.feix!r}; expected an integer in 1..33"
                )
        dup_ids = sorted({i for i in ids if ids.count(i) > 1})
        if dup_ids:
            problems.append(f"vocabulary {self.name!r}: duplicate grasp ids {describe_ids(dup_ids)}")
        dup_feix = sorted({f for f in feix if feix.count(f) > 1})
        if dup_feix:
            problems.append(f"vocabulary {self.name!r}: duplicate Feix numbers {dup_feix}")
        if problems:
            raise InvalidVocabularyError(problems)

    @property
    def ids(self) -> tuple[str, ...]:
        """Grasp ids in column order."""
        return tuple(g.id for g in self.grasp_types)

    @property
    def n_classes(self) -> int:
        """K, the number of grasp types."""
        return len(self.grasp_types)

    @property
    def chance(self) -> float:
        """Chance accuracy 1/K."""
        return 1.0 / self.n_classes

    def index(self, grasp_id: str) -> int:
        """Column index of ``grasp_id``; raises InvalidVocabularyError if unknown."""
        try:
            return self.ids.index(grasp_id)
        except ValueError:
            raise InvalidVocabularyError(
                f"unknown grasp type {grasp_id!r}; vocabulary {self.name!r} has {', '.join(self.ids)}"
            ) from None

    def encode(self, grasp_ids: Iterable[object], *, source: str = "input") -> NDArray[np.int64]:
        """Map grasp ids to integer labels (N,) int64, reporting every unknown name."""
        import pandas as pd  # lazy: not in the model process (~0.5 s)

        lookup = {g: i for i, g in enumerate(self.ids)}
        arr = np.asarray(grasp_ids)
        if arr.ndim == 1 and arr.dtype.kind in "UO":
            # Strings (the usual case): hash them once, look up each distinct name.
            codes, names = pd.factorize(arr)
            if (codes >= 0).all() and all(isinstance(g, str) for g in names):
                unknown = sorted(g for g in names if g not in lookup)
                if not unknown:
                    table = np.array([lookup[g] for g in names], dtype=np.int64)
                    return table[codes] if len(codes) else np.zeros(0, dtype=np.int64)
        values = [str(g) for g in grasp_ids]
        unknown = sorted({g for g in values if g not in lookup})
        if unknown:
            raise InvalidVocabularyError(
                f"{source}: unknown grasp types {describe_ids(unknown)}; vocabulary "
                f"{self.name!r} expects one of {', '.join(self.ids)}. Map the dataset's "
                "names onto the vocabulary, or pass --vocabulary FILE."
            )
        return np.fromiter((lookup[g] for g in values), dtype=np.int64, count=len(values))

    def decode(self, labels: Iterable[int | np.integer]) -> list[str]:
        """Map integer labels back to grasp ids."""
        return [self.ids[int(i)] for i in labels]

    def by_feix(self, feix: int) -> GraspType:
        """The grasp type with Feix number ``feix``."""
        for g in self.grasp_types:
            if g.feix == feix:
                return g
        raise InvalidVocabularyError(f"vocabulary {self.name!r} has no grasp type with Feix number {feix}")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (the same layout as the vocabulary files)."""
        return {
            "name": self.name,
            "description": self.description,
            "grasp_types": [{"id": g.id, "display_name": g.display_name, "feix": g.feix} for g in self.grasp_types],
        }

    @classmethod
    def from_dict(cls, data: object, *, source: str = "vocabulary") -> Vocabulary:
        """Build a vocabulary from its dict form, with messages naming ``source``."""
        if not isinstance(data, dict) or "grasp_types" not in data or "name" not in data:
            raise InvalidVocabularyError(
                f"{source}: expected a mapping with 'name' and 'grasp_types' (a list of {{id, display_name, feix}})"
            )
        items = []
        for n, g in enumerate(data["grasp_types"]):
            missing = [k for k in ("id", "feix") if k not in g]
            if missing:
                raise InvalidVocabularyError(f"{source}: grasp_types[{n}] lacks {', '.join(missing)}")
            items.append(GraspType(str(g["id"]), str(g.get("display_name", g["id"])), g["feix"]))
        return cls(str(data["name"]), tuple(items), str(data.get("description", "")))


BUILTIN_VOCABULARIES = ("v1",)


@cache
def _builtin(name: str) -> Vocabulary:
    text = resources.files("spbench.vocabularies").joinpath(f"{name}.json").read_text()
    return Vocabulary.from_dict(json.loads(text), source=f"builtin vocabulary {name}")


def load_vocabulary(name_or_path: str | Path | Vocabulary = "v1", *, base: str | Path | None = None) -> Vocabulary:
    """Load a built-in vocabulary by name (``"v1"``) or a JSON/YAML file by path.

    A relative path is looked up in the working folder, then in ``base`` (the folder
    of the file that named it, e.g. a mapping file).  A Vocabulary is returned as is.
    """
    if isinstance(name_or_path, Vocabulary):
        return name_or_path
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_VOCABULARIES:
        return _builtin(name_or_path)
    path = Path(name_or_path)
    if not path.is_file() and base is not None and not path.is_absolute() and (Path(base) / path).is_file():
        path = Path(base) / path
    if not path.is_file():
        raise InvalidVocabularyError(
            f"vocabulary {str(name_or_path)!r}: neither a built-in name "
            f"({', '.join(BUILTIN_VOCABULARIES)}) nor an existing file"
        )
    data = read_mapping_file(path, error=InvalidVocabularyError, kind="vocabulary file")
    return Vocabulary.from_dict(data, source=str(path))


def same_vocabulary(a: Vocabulary, b: Vocabulary) -> bool:
    """Whether two vocabularies have the same classes in the same order (ids and Feix
    numbers): compared by content, so a file path and the name inside it agree."""
    return [(g.id, g.feix) for g in a.grasp_types] == [(g.id, g.feix) for g in b.grasp_types]


def describe_vocabulary(vocab: Vocabulary) -> str:
    """``'cncr5' (5 classes: power, ...)`` for messages."""
    shown = ", ".join(vocab.ids[:6]) + (", …" if vocab.n_classes > 6 else "")
    return f"{vocab.name!r} ({vocab.n_classes} classes: {shown})"


def agree_vocabularies(named: Mapping[str, Vocabulary | None], *, default: str | Vocabulary = "v1") -> Vocabulary:
    """The one vocabulary of a run, from the places that may name one.

    ``named`` maps where a vocabulary came from (``"--vocabulary"``, ``"mapping file
    G"``, ``"model 'x'"``) to a Vocabulary, or None where that place names none.
    All given ones must agree by content, else InvalidVocabularyError names the two
    that differ; with none given, ``default`` is loaded.
    """
    given = [(where, v) for where, v in named.items() if v is not None]
    if not given:
        return load_vocabulary(default)
    first_where, first = given[0]
    for where, other in given[1:]:
        if not same_vocabulary(first, other):
            raise InvalidVocabularyError(
                f"{first_where} uses vocabulary {describe_vocabulary(first)} but {where} uses "
                f"{describe_vocabulary(other)}; one run has one vocabulary: make them the same (or drop one)"
            )
    return first


def default_vocabulary() -> Vocabulary:
    """The built-in 13-class vocabulary ``v1``."""
    return _builtin("v1")
