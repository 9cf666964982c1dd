"""submission.yaml: the metadata models of a leaderboard entry and their strict YAML reading/writing.

:class:`SubmissionMeta` (format ``spbench-submission/2``; a flat ``/1`` file is migrated
on load), its :class:`SeedRecord` and :class:`DeclaredPair` parts and the ``model:`` block
(:class:`SubmittedModel`, the model's :class:`spbench.plugin.ModelDeclaration`);
:func:`read_yaml_strict` (repeated keys are errors), :func:`meta_to_yaml` (the canonical
text) and :func:`meta_problems` (one message per bad field).  Pure: no folder is read here
except the YAML file itself.
"""

from __future__ import annotations

import datetime as _dt
import re
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, field_validator, model_validator

from spbench.errors import InvalidSubmissionError
from spbench.plugin import ModelDeclaration, check_entry_name

#: The ``format`` of the submission.yaml this toolkit writes (the model's fields in a ``model:`` block).
SUBMISSION_FORMAT = "spbench-submission/2"
#: The flat format before it, still read (migrated on load: :func:`migrate_submission_v1`).
SUBMISSION_FORMAT_V1 = "spbench-submission/1"
SUBMISSION_FILE = "submission.yaml"

_SEED_PATTERN = re.compile(r"^seed(\d+)$")
_SHA256_PATTERN = re.compile(r"^[0-9a-f]{64}$")


class SplitDesign(BaseModel):
    """How a custom split was made (``seeds.seedN.split_design`` in submission.yaml, written by ``spbench
    submit``): seeds of one entry are seeds of one design, so their mean is a mean over split seeds."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    manifest_sha256: str | None = Field(default=None, description="SHA-256 of the manifest the split was made from")
    assigned_by: Literal["splitter", "user"] = Field(
        description="'splitter': drawn by `spbench splits make`; 'user': the manifest's own split column"
    )
    unseen_share: float | None = Field(default=None, description="share of units held out unseen (splitter)")
    val_share: float | None = Field(default=None, description="share of seen units in validation")
    unit: str | None = Field(default=None, description="what is held out whole: 'group' or object types (None)")
    column: str | None = Field(default=None, description="the manifest's split column (user)")

    def describe(self) -> str:
        """One line: "manifest 1a2b3c4d5e6f…, splitter, unseen share 0.452, unit group"."""
        parts = [f"manifest {self.manifest_sha256[:12]}…" if self.manifest_sha256 else "manifest unknown"]
        if self.assigned_by == "user":
            parts.append(f"the manifest's column {self.column!r}" if self.column else "a user split")
        else:
            parts.append("splitter" + (f", unseen share {self.unseen_share:.3f}" if self.unseen_share else ""))
        if self.unit:
            parts.append(f"unit {self.unit}")
        return ", ".join(parts)


class SeedRecord(BaseModel):
    """What submission.yaml says about one seed folder."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    split_hash: str = Field(description="SHA-256 of the split the seed was scored on (scores.json's)")
    custom_split: StrictBool = Field(
        default=False, description="true: the split is not a frozen split of splits/MANIFEST.json"
    )
    predictions_sha256: str | None = Field(
        default=None, description="SHA-256 of the run's predictions.parquet (included or not)"
    )
    truth_sha256: str | None = Field(
        default=None,
        description="SHA-256 of the custom split's published truth.csv (`spbench submit --publish-truth`): with "
        "it the entry is ranked by the paired bootstrap and paired for HGN",
    )
    split_design: SplitDesign | None = Field(
        default=None,
        description="a custom split's design (manifest and how its unseen side was chosen); every seed of one "
        "entry has the same",
    )

    @field_validator("split_hash", "predictions_sha256", "truth_sha256")
    @classmethod
    def _check_sha(cls, value: str | None) -> str | None:
        if value is not None and not _SHA256_PATTERN.match(value):
            raise ValueError("must be 64 lower-case hex digits (a SHA-256)")
        return value


class DeclaredPair(BaseModel):
    """An HGN pair a submission declares as its own system (``hgn_pairs:`` in submission.yaml):
    the other entry (``cloud:`` for an edge entry, ``edge:`` for a cloud entry; exactly one) and,
    optionally, the calibrator its authors stand behind.  The pair is computed from both entries'
    published predictions like every other pair, whatever roles the two declare, and the site
    marks it "declared" (its calibrator row first)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cloud: str | None = Field(default=None, description="the cloud entry this (edge) entry pairs with")
    edge: str | None = Field(default=None, description="the edge entry this (cloud) entry pairs with")
    calibrator: Literal["raw", "temperature", "dirichlet", "density_aware"] | None = Field(
        default=None, description="the calibrator of the declared system (absent: every one scored)"
    )

    @field_validator("cloud", "edge")
    @classmethod
    def _check_other(cls, value: str | None) -> str | None:
        return None if value is None else check_entry_name(value)

    def model_post_init(self, _context: Any) -> None:
        if (self.cloud is None) == (self.edge is None):
            raise ValueError("name exactly one of 'cloud' (this entry is the edge) or 'edge' (this entry is the cloud)")


class SubmittedModel(ModelDeclaration):
    """The ``model:`` block of submission.yaml: the model's :class:`~spbench.plugin.ModelDeclaration`,
    read strictly (a YAML string is not a number, ``no`` in quotes is not a boolean) and with
    ``uses_focus_point``, ``uses_depth`` and ``latency_source`` stated, not defaulted."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    @field_validator("roles", mode="before")
    @classmethod
    def _roles_as_tuple(cls, value: object) -> object:
        return tuple(value) if isinstance(value, list) else value  # YAML has lists, not tuples

    @model_validator(mode="after")
    def _stated(self) -> SubmittedModel:
        missing = [f for f in STATED_MODEL_FIELDS if f not in self.model_fields_set]
        if missing:
            raise ValueError(
                f"must state {', '.join(map(repr, missing))}: a submission declares them (they have no default here)"
            )
        return self


#: Fields of the ``model:`` block that a submission states even where the plugin's metadata has a default.
STATED_MODEL_FIELDS = ("uses_focus_point", "uses_depth", "latency_source")
#: The fields of the ``model:`` block (spbench-submission/1 had them at the top level).
MODEL_BLOCK_FIELDS = tuple(ModelDeclaration.model_fields)


def migrate_submission_v1(raw: dict[str, Any]) -> dict[str, Any]:
    """A flat ``spbench-submission/1`` mapping as ``spbench-submission/2``: the model's declared
    fields move into ``model:`` (values unchanged, the other fields in their order)."""
    if raw.get("format") != SUBMISSION_FORMAT_V1:
        return raw
    model = {k: raw[k] for k in MODEL_BLOCK_FIELDS if k in raw}
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key == "format":
            out[key] = SUBMISSION_FORMAT
        elif key in model:
            out.setdefault("model", model)
        else:
            out[key] = value
    return out


class SubmissionMeta(BaseModel):
    """The metadata of a leaderboard entry (``submission.yaml``).

    Unknown fields are errors, so a typo (``autors:``) is reported instead of
    being silently dropped.  ``model`` holds what the model declares about itself
    (:class:`spbench.plugin.ModelDeclaration`: roles, parameters, backbone, inputs,
    latency source).  A flat ``spbench-submission/1`` mapping is migrated on input
    (:func:`migrate_submission_v1`), so ``SubmissionMeta(**old_fields)`` still works.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: Literal["spbench-submission/2"] = Field(description="schema version of this file")
    name: str = Field(description="unique entry name (letters, digits, '_', '.', '-')")
    version: str = Field(min_length=1, description="the model's own version")
    authors: tuple[str, ...] = Field(min_length=1, description="who made the model")
    url: str | None = Field(default=None, description="code or project page (http/https)")
    paper: str | None = Field(default=None, description="paper link (http/https) or citation")
    description: str = Field(default="", description="one or two sentences")
    model: SubmittedModel = Field(description="what the model declares about itself (ModelDeclaration)")
    licence: str = Field(min_length=1, description="licence of the model/weights, e.g. MIT")
    date: _dt.date = Field(description="submission date (YYYY-MM-DD)")
    toolkit_version: str = Field(min_length=1, description="spbench version that made the submission")
    #: the scores' vocabulary, by name (a model may declare 'learned'; its entry names what it was scored on)
    vocabulary: str = Field(default="v1", description="grasp vocabulary of the scores")
    seeds: dict[str, SeedRecord] = Field(min_length=1, description="seed folder -> its record")
    hgn_pairs: tuple[DeclaredPair, ...] = Field(
        default=(), description="HGN pairs this entry declares as its own system (see DeclaredPair)"
    )

    @model_validator(mode="before")
    @classmethod
    def _migrate_v1(cls, data: object) -> object:
        return migrate_submission_v1(data) if isinstance(data, dict) else data

    @field_validator("name")
    @classmethod
    def _check_name(cls, value: str) -> str:
        return check_entry_name(value)

    @field_validator("authors")
    @classmethod
    def _check_authors(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if any(not a.strip() for a in value):
            raise ValueError("an author is empty")
        return value

    @field_validator("url")
    @classmethod
    def _check_url(cls, value: str | None) -> str | None:
        # Only web links: a "javascript:" or "file:" link would be rendered on the site.
        if value is not None and not re.match(r"^https?://[^\s]+$", value):
            raise ValueError(f"must be an http:// or https:// link; found {value!r}")
        return value

    @field_validator("seeds")
    @classmethod
    def _check_seed_names(cls, value: dict[str, SeedRecord]) -> dict[str, SeedRecord]:
        bad = [k for k in value if not _SEED_PATTERN.match(k)]
        if bad:
            raise ValueError(f"seed folders must be named seedN (seed0, seed1, ...); found {bad}")
        return value

    def paper_is_link(self) -> bool:
        """Whether ``paper`` is an http(s) link (else it is shown as a citation)."""
        return bool(self.paper and re.match(r"^https?://[^\s]+$", self.paper))


# ------------------------------------------------------------------ YAML


class _StrictLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects repeated keys (YAML would keep the last silently)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(None, None, f"repeated key {key!r}", key_node.start_mark)
        keys.add(key)
    mapping: dict[Any, Any] = yaml.SafeLoader.construct_mapping(loader, node, deep=deep)
    return mapping


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml_strict(path: Path) -> object:
    """Parse a YAML file, refusing repeated keys; errors name the file and line."""
    if path.is_symlink() or not path.is_file():
        raise InvalidSubmissionError(
            f"{path}: not a regular file (a symlink or a device); a submission holds plain files only"
        )
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=_StrictLoader)
    except UnicodeDecodeError as exc:
        raise InvalidSubmissionError(
            f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); save it as UTF-8"
        ) from None
    except yaml.YAMLError as exc:
        raise InvalidSubmissionError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None


def meta_to_yaml(meta: SubmissionMeta) -> str:
    """The canonical YAML text of ``meta`` (field order as declared, dates as YYYY-MM-DD)."""
    data = meta.model_dump(mode="json", exclude_none=True)  # tuples as lists (roles, authors)
    data["date"] = meta.date  # YAML writes a date unquoted (YYYY-MM-DD)
    # leave out defaults: no custom_split: false, no predictions_sha256: null
    data["seeds"] = {k: {kk: vv for kk, vv in v.items() if vv not in (None, False)} for k, v in data["seeds"].items()}
    if not data.get("hgn_pairs"):
        data.pop("hgn_pairs", None)
    header = (
        "# spbench leaderboard submission (see submissions/README.md).\n"
        "# Unknown fields are errors; check with `spbench leaderboard validate`.\n"
    )
    return header + str(yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100))


def meta_problems(raw: object, *, source: str) -> tuple[SubmissionMeta | None, list[str]]:
    """Validate ``raw`` as :class:`SubmissionMeta`; return it and one message per bad field."""
    if not isinstance(raw, dict):
        return None, [
            (f"{source}: expected a mapping of fields (name, version, authors, ...); found {type(raw).__name__}")
        ]
    try:
        return SubmissionMeta(**raw), []
    except ValidationError as err:
        problems = []
        for e in err.errors():
            where = ".".join(str(p) for p in e["loc"]) or "submission"
            if e["type"] == "extra_forbidden":
                fields = {"model": SubmittedModel.model_fields, "hgn_pairs": DeclaredPair.model_fields}
                known = ", ".join(
                    SubmissionMeta.model_fields
                    if len(e["loc"]) == 1
                    else fields.get(str(e["loc"][0]), SeedRecord.model_fields)
                )
                msg = f"unknown field (typo?); known fields: {known}"
            elif e["type"] == "missing":
                msg = "required field is missing"
            elif e["type"] == "literal_error" and e["loc"] == ("format",):
                msg = (
                    f"unsupported format {e.get('input')!r}; this toolkit reads {SUBMISSION_FORMAT!r} "
                    f"and {SUBMISSION_FORMAT_V1!r} (upgrade spbench, or rewrite the file with `spbench submit`)"
                )
            else:
                msg = e["msg"]
            problems.append(f"{source}: field {where!r}: {msg}")
        return None, problems
