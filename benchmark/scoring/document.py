"""The scores.json contract: :class:`ScoresDocument`, the one home of its shape.

``spbench.scoring.score.score`` builds a document, ``spbench.scoring.report`` writes it
(``to_dict()``, the field order below is the file's key order), submissions read a
scores.json through :meth:`ScoresDocument.model_validate` (:func:`scores_problems` turns its
errors into one line per problem) and the leaderboard's metric paths are checked against it
(:func:`path_resolves`).

The top level is strict and closed (``extra="forbid"``): a field that is not declared here is
an error, not a silent gap.  The parts other modules read are typed (the accuracy intervals,
``calibration.<name>.sides.<side>.*``, the chance lines, the bootstrap options); the parts
that are truly open (a calibrator's fitted ``params``, the HGN block, the split provenance,
whose keys depend on how the truth was given) stay mappings.  Fields that older documents or
hand-made ones lack are optional; a document written by this toolkit sets them all.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import PydanticCustomError

from spbench.version import SCORES_SCHEMA_VERSION

#: The ``format`` of the scores.json this toolkit writes (``spbench-<kind>/<n>``, like every spbench file).
SCORES_FORMAT = f"spbench-scores/{SCORES_SCHEMA_VERSION}"
#: ``format`` values of scores.json this toolkit reads.
SUPPORTED_SCORES_FORMATS = (SCORES_FORMAT,)
#: Legacy ``schema_version`` values (scores.json before the ``format`` key) and the format each one is.
LEGACY_SCHEMA_VERSIONS = {1: SCORES_FORMAT}
#: Kept for old imports: the legacy ``schema_version`` values this toolkit reads.
SUPPORTED_SCORES_SCHEMAS = tuple(LEGACY_SCHEMA_VERSIONS)

#: A JSON number as written: an int stays an int and a float a float (same bytes when re-written).
Number = int | float


class _Part(BaseModel):
    """A nested part of scores.json: strict types, unknown keys are errors."""

    model_config = ConfigDict(strict=True, extra="forbid")


class Interval(_Part):
    """A point estimate with its bootstrap interval (``spbench.scoring.stats.Interval.to_dict``); NaN is null."""

    estimate: Number | None
    low: Number | None = None
    high: Number | None = None
    confidence: Number | None = None
    method: str | None = None
    n_resamples: int | None = None
    n_valid: int | None = None


class AccuracyInterval(Interval):
    """An accuracy with its interval: the estimate is a number in [0, 1], the bounds too where given."""

    estimate: Number

    @field_validator("estimate", "low", "high")
    @classmethod
    def _a_fraction(cls, value: Number | None, info: Any) -> Number | None:
        required = info.field_name == "estimate"
        if value is None and not required:
            return value
        if value is None or math.isnan(value) or not 0 <= value <= 1:
            raise PydanticCustomError("fraction", "is {value}; expected a number in [0, 1]", {"value": repr(value)})
        return value


class VocabularyRef(_Part):
    """The vocabulary scored against: its name and grasp types in label order."""

    name: str = Field(min_length=1)
    grasp_types: list[str]


class Counts(_Part):
    """Samples on each scored split and object types on each side."""

    val: int
    test: int
    object_types: dict[str, int]


class MajorityChance(_Part):
    """The train-majority chance line (docs/protocol.md v1.1 §2.5); every number None without train rows."""

    grasp_type: str | None
    train_share: Number | None
    accuracy: dict[str, Number | None]
    reason: str | None = None


class ChanceLines(_Part):
    """Both chance lines: uniform (1/K) and always answering the train split's majority grasp."""

    uniform: Number
    majority_class: MajorityChance


class LabelNoise(_Part):
    """One split's share of labels off their object type's majority grasp, and the ceiling it implies."""

    n: int
    off_majority: Number | None
    ceiling: Number | None


class BootstrapOptions(_Part):
    """How the intervals were resampled (docs/protocol.md §8)."""

    unit: str
    method: str
    clusters: str | None
    n_resamples: int
    seed: int
    confidence: Number


class SideScores(_Part):
    """One calibrator's numbers on one side (seen / unseen)."""

    expected_calibration_error: Number | None = None
    maximum_calibration_error: Number | None = None
    brier_score: Number | None = None
    negative_log_likelihood: Number | None = None
    accuracy: Number | None = None
    expected_calibration_error_interval: Interval | None = None
    fitted_on_this_split: bool | None = None


class CalibrationEntry(_Part):
    """One calibrator: available (with its fitted parameters and per-side scores) or why not."""

    available: bool
    reason: str | None = None
    #: the small fitted parameters (temperature, lambda, ...): open, one calibrator's own names
    params: dict[str, Any] | None = None
    sides: dict[str, SideScores] | None = None


class FlagCount(_Part):
    """How many samples of one side a model flagged, and their share."""

    count: int
    share: Number | None


class ScoresDocument(BaseModel):
    """The whole scores.json of one model on one split (see the module docstring)."""

    model_config = ConfigDict(strict=True, extra="forbid")

    #: ``spbench-scores/<n>``; a legacy document's ``schema_version: 1`` is read as spbench-scores/1
    format: str | None = None
    #: legacy (before ``format``): accepted on input only when it names a known version, never written
    schema_version: int | None = Field(default=None, exclude=True)
    toolkit_version: str = Field(min_length=1)
    vocabulary: VocabularyRef
    truth_hash: str | None = None
    n: Counts | None = None
    chance: Number
    chance_lines: ChanceLines | None = None
    label_noise: dict[str, LabelNoise] | None = None
    focus: str | None = None
    conventional_accuracy: AccuracyInterval
    semantic_projection_accuracy: AccuracyInterval
    bootstrap: BootstrapOptions | None = None
    n_bins: int | None = None
    calibration: dict[str, CalibrationEntry] | None = None
    per_class_recall: dict[str, dict[str, Number | None]] | None = None
    model_flags: dict[str, dict[str, FlagCount]] | None = None
    #: where the truth came from (frozen split: dataset, split, size, split_name, split_hash,
    #: dataset_version; a --split file: its path first); keys in the order the truth reader gives them
    split: dict[str, str | None] | None = None
    predictions: str | None = None
    #: the HGN routing analysis (``spbench.hgn.report``), where a cloud model was given
    hgn: dict[str, Any] | None = None
    #: the files the run wrote: name -> SHA-256 (None for scores.json itself; a list of names in old runs)
    files: dict[str, str | None] | list[str] | None = None

    @model_validator(mode="before")
    @classmethod
    def _legacy_schema_version(cls, data: Any) -> Any:
        """A legacy document (``schema_version`` of a known version, no ``format``) is read as its format."""
        if isinstance(data, dict) and "format" not in data and data.get("schema_version") in LEGACY_SCHEMA_VERSIONS:
            version = data["schema_version"]
            data = {
                "format": LEGACY_SCHEMA_VERSIONS[version],
                **{k: v for k, v in data.items() if k != "schema_version"},
            }
        return data

    @field_validator("format")
    @classmethod
    def _supported_format(cls, value: str | None) -> str | None:
        if value is not None and value not in SUPPORTED_SCORES_FORMATS:
            raise PydanticCustomError(
                "scores_format",
                "is {value}; this toolkit reads {supported}. Rescore with this spbench version",
                {"value": repr(value), "supported": ", ".join(SUPPORTED_SCORES_FORMATS)},
            )
        return value

    @field_validator("schema_version")
    @classmethod
    def _supported_schema(cls, value: int | None) -> int | None:
        # reached only when the before-validator did not migrate it: unknown, or next to a 'format'
        if value is not None:
            raise PydanticCustomError(
                "scores_format",
                "is {value}; this toolkit reads format {supported} (legacy: schema_version {legacy}). "
                "Rescore with this spbench version",
                {
                    "value": repr(value),
                    "supported": ", ".join(SUPPORTED_SCORES_FORMATS),
                    "legacy": ", ".join(map(str, LEGACY_SCHEMA_VERSIONS)),
                },
            )
        return value

    @model_validator(mode="after")
    def _has_format_and_split_hash(self) -> ScoresDocument:
        if self.format is None:
            raise PydanticCustomError(
                "no_format", "field 'format' is missing; expected {supported}", {"supported": SCORES_FORMAT}
            )
        if not (self.split_hash or self.truth_hash):
            raise PydanticCustomError("no_split_hash", "neither 'split.split_hash' nor 'truth_hash' is recorded")
        return self

    @property
    def split_hash(self) -> str | None:
        """The split hash the scores were computed on: the frozen split's, else the truth table's."""
        return (self.split or {}).get("split_hash") or self.truth_hash

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready mapping written as scores.json: the fields that were given, in field order."""
        return self.model_dump(exclude_unset=True)


#: What a missing field means for the person reading the message.
_MISSING_HINTS = {
    "toolkit_version": "; rescore with `spbench score`",
    "conventional_accuracy": "; the run needs seen-validation and unseen-test samples",
    "semantic_projection_accuracy": "; the run needs seen-validation and unseen-test samples",
}


def _problem(error: Any, source: str) -> str:
    loc = ".".join(str(part) for part in error["loc"])
    kind = error["type"]
    if not loc:
        return f"{source}: {error['msg']}"
    if kind == "missing":
        return f"{source}: field {loc!r} is missing{_MISSING_HINTS.get(loc, '')}"
    if kind == "extra_forbidden":
        return f"{source}: field {loc!r} is not a scores.json field (a typo, or a newer toolkit's file?)"
    if kind in ("fraction", "scores_format"):
        return f"{source}: field {loc!r} {error['msg']}"
    return f"{source}: field {loc!r} is {error.get('input')!r}; {error['msg'][:1].lower()}{error['msg'][1:]}"


def _concise(errors: list[Any]) -> list[Any]:
    """Drop the alternatives pydantic reports for a union (``int``, ``float``, ``None``, ...) when one
    location failed against each branch: the first branch's message stands for them all."""
    out: dict[tuple[object, ...], Any] = {}
    for error in errors:
        loc = tuple(p for p in error["loc"] if not (isinstance(p, str) and p in _UNION_BRANCHES))
        if loc not in out:
            out[loc] = {**error, "loc": loc}
        if error["loc"][-1:] == ("float",) and error["type"] == "float_type":  # the int | float of Number
            out[loc]["msg"] = "Expected a number"
    return list(out.values())


#: The tags pydantic puts into an error location for the branch of a union that failed.
_UNION_BRANCHES = frozenset({"int", "float", "str", "list[str]", "dict[str,nullable[str]]"})


def read_scores(data: object, source: str) -> tuple[ScoresDocument | None, list[str]]:
    """Validate a parsed scores.json: (the document, []) or (None, one message per problem)."""
    if not isinstance(data, dict):
        return None, [f"{source}: expected a JSON object (the output of `spbench score`)"]
    try:
        return ScoresDocument.model_validate(data), []
    except ValidationError as exc:
        return None, [_problem(e, source) for e in _concise(typing.cast(list[Any], exc.errors()))]


def scores_problems(data: object, source: str) -> list[str]:
    """The problems of a parsed scores.json, one line each naming the file and the field ([] when valid)."""
    return read_scores(data, source)[1]


def path_resolves(path: tuple[str, ...], model: type[BaseModel] = ScoresDocument) -> bool:
    """Whether a key path (as the leaderboard's metric specs hold) names a field of the schema: each key a
    field of the model at that depth, any key of a mapping (``calibration.<name>``, ``sides.<side>``)."""
    node: Any = model
    for key in path:
        node = _strip_optional(node)
        if isinstance(node, type) and issubclass(node, BaseModel):
            if key not in node.model_fields:
                return False
            node = node.model_fields[key].annotation
        elif typing.get_origin(node) is dict:
            node = typing.get_args(node)[1]
        else:
            return False
    return True


def _strip_optional(annotation: Any) -> Any:
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        if len(args) == 1:
            return args[0]
        models = [a for a in args if typing.get_origin(a) is dict or (isinstance(a, type) and issubclass(a, BaseModel))]
        return models[0] if models else annotation
    return annotation
