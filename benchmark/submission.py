"""Leaderboard submissions: strict metadata and folder validation.

A submission is one leaderboard entry: one model, scored on one or more frozen
split seeds.  Its folder (``submissions/<name>/``) holds::

    submission.yaml           metadata (:class:`SubmissionMeta`, unknown fields are errors)
    seed0/scores.json         the output of ``spbench score`` / ``spbench evaluate``
    seed0/figures/*.png|svg   optional: reliability diagrams, confusion matrices, ...
    seed0/run.json            optional: the runner's record (versions, machine, seeds)
    seed0/model.json          optional: the model's declared metadata
    seed0/latency.json        optional: measured batch-1 latency
    seed0/predictions.parquet required on a frozen split (re-scored); its SHA-256 is in submission.yaml
    seed1/...

:func:`load_submission` reads and checks a folder and returns a
:class:`Submission`; every problem is collected into one
:class:`~benchmark.errors.InvalidSubmissionError` naming the file and the field.
Checks: the metadata schema; the scores schema version; every split hash is a
frozen split of ``splits/MANIFEST.json`` unless the seed is marked
``custom_split: true``; a frozen split's seed matches its folder name; all
seeds share the dataset, size, dataset version and vocabulary (the metadata's
vocabulary, and for a built-in vocabulary exactly its grasp types); no split
appears twice; the seeds listed in ``submission.yaml`` are exactly the seed
folders, with matching hashes; included predictions match their SHA-256.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, field_validator, model_validator

from benchmark.errors import InvalidInputError, InvalidSubmissionError
from benchmark.io import file_sha256, swap_directory  # noqa: F401 (re-exported)
from benchmark.plugin import ModelDeclaration, check_entry_name
from benchmark.predictions import PREDICTIONS_FILE  # noqa: F401 (re-exported: the one name of the file)
from benchmark.scores_document import SUPPORTED_SCORES_SCHEMAS, read_scores, scores_problems  # noqa: F401 (re-exported)

#: The ``format`` of the submission.yaml this toolkit writes (the model's fields in a ``model:`` block).
SUBMISSION_FORMAT = "spbench-submission/2"
#: The flat format before it, still read (migrated on load: :func:`migrate_submission_v1`).
SUBMISSION_FORMAT_V1 = "spbench-submission/1"
SUBMISSION_FILE = "submission.yaml"
SCORES_FILE = "scores.json"
FIGURES_DIR = "figures"
FIGURE_SUFFIXES = (".png", ".svg")
#: Optional per-seed files copied from a run folder.
RUN_RECORD_FILES = ("run.json", "model.json", "latency.json")

_SEED_PATTERN = re.compile(r"^seed(\d+)$")
_SHA256_PATTERN = re.compile(r"^[0-9a-f]{64}$")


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

    @field_validator("split_hash", "predictions_sha256")
    @classmethod
    def _check_sha(cls, value):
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
    def _check_other(cls, value):
        return None if value is None else check_entry_name(value)

    def model_post_init(self, _context) -> None:
        if (self.cloud is None) == (self.edge is None):
            raise ValueError("name exactly one of 'cloud' (this entry is the edge) or 'edge' (this entry is the cloud)")


class SubmittedModel(ModelDeclaration):
    """The ``model:`` block of submission.yaml: the model's :class:`~benchmark.plugin.ModelDeclaration`,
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


def migrate_submission_v1(raw: dict) -> dict:
    """A flat ``spbench-submission/1`` mapping as ``spbench-submission/2``: the model's declared
    fields move into ``model:`` (values unchanged, the other fields in their order)."""
    if raw.get("format") != SUBMISSION_FORMAT_V1:
        return raw
    model = {k: raw[k] for k in MODEL_BLOCK_FIELDS if k in raw}
    out: dict = {}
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
    (:class:`benchmark.plugin.ModelDeclaration`: roles, parameters, backbone, inputs,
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
    def _check_authors(cls, value):
        if any(not a.strip() for a in value):
            raise ValueError("an author is empty")
        return value

    @field_validator("url")
    @classmethod
    def _check_url(cls, value):
        # Only web links: a "javascript:" or "file:" link would be rendered on the site.
        if value is not None and not re.match(r"^https?://[^\s]+$", value):
            raise ValueError(f"must be an http:// or https:// link; found {value!r}")
        return value

    @field_validator("seeds")
    @classmethod
    def _check_seed_names(cls, value):
        bad = [k for k in value if not _SEED_PATTERN.match(k)]
        if bad:
            raise ValueError(f"seed folders must be named seedN (seed0, seed1, ...); found {bad}")
        return value

    def paper_is_link(self) -> bool:
        """Whether ``paper`` is an http(s) link (else it is shown as a citation)."""
        return bool(self.paper and re.match(r"^https?://[^\s]+$", self.paper))


@dataclass(frozen=True)
class SeedScores:
    """One seed folder of a submission, read and checked."""

    name: str  # "seed0"
    index: int  # 0
    scores: dict  # the parsed scores.json
    split_hash: str
    custom_split: bool
    #: the manifest key of a frozen split ("graspsynth-v1/small/seed0"), None for a custom split
    frozen_split: str | None
    figures: tuple[str, ...] = ()  # paths relative to the submission folder
    files: tuple[str, ...] = ()  # the optional record files present (run.json, ...)
    #: parsed optional record files: "run.json" -> dict, ...
    records: dict = field(default_factory=dict)
    predictions_sha256: str | None = None
    predictions_included: bool = False
    #: True when ``scores`` were recomputed here from the predictions and the frozen split
    rescored: bool = False

    @property
    def split(self) -> dict:
        """The scores' split description (empty for a custom truth table)."""
        return self.scores.get("split") or {}


@dataclass(frozen=True)
class Submission:
    """A validated submission folder."""

    path: Path
    meta: SubmissionMeta
    seeds: tuple[SeedScores, ...] = field(default_factory=tuple)

    @property
    def name(self) -> str:
        return self.meta.name


# ------------------------------------------------------------------ YAML


class _StrictLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects repeated keys (YAML would keep the last silently)."""


def _construct_mapping(loader, node, deep=False):
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(None, None, f"repeated key {key!r}", key_node.start_mark)
        keys.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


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
    return header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)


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


# ------------------------------------------------------------------ loading


def frozen_split_hashes(splits_dir: str | Path | None = None) -> dict[str, str]:
    """SHA-256 → manifest key ("graspsynth-v1/small/seed0") of every frozen split."""
    from benchmark.splits import MANIFEST_NAME, default_splits_dir, read_manifest

    root = Path(splits_dir) if splits_dir else default_splits_dir()
    manifest = root / MANIFEST_NAME
    if not manifest.is_file():
        return {}
    return {digest: key.removesuffix(".json") for key, digest in read_manifest(manifest).items()}


def scores_split_hash(scores: dict) -> str | None:
    """The split hash a scores.json was computed on: the frozen split's, else the truth table's."""
    split = scores.get("split") or {}
    return split.get("split_hash") or scores.get("truth_hash")


def _scores_problems(scores: object, source: str) -> list[str]:
    """A scores.json read through :class:`~benchmark.scores_document.ScoresDocument`: one line per problem."""
    return scores_problems(scores, source)


def _seed_problems(
    folder: Path, name: str, record: SeedRecord, frozen: dict[str, str], vocabulary: str, *, rescore: bool = True
) -> tuple[SeedScores | None, list[str]]:
    from benchmark.vocabulary import BUILTIN_VOCABULARIES, load_vocabulary

    seed_dir = folder / name
    scores_path = seed_dir / SCORES_FILE
    where = f"{scores_path}"
    if not scores_path.is_file():
        return None, [f"{seed_dir}: no {SCORES_FILE}; every seed folder needs the scores of `spbench score`"]
    try:
        scores = json.loads(scores_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, [f"{where}: not valid JSON ({exc})"]
    document, problems = read_scores(scores, where)
    if document is None:
        return None, problems
    scores = document.to_dict()  # a legacy document (schema_version) reads as its format from here on

    split_hash = scores_split_hash(scores)
    split = scores.get("split") or {}
    index = int(_SEED_PATTERN.match(name).group(1))
    if record.split_hash != split_hash:
        problems.append(
            f"{folder / SUBMISSION_FILE}: field 'seeds.{name}.split_hash' is {record.split_hash[:12]}… "
            f"but {where} was scored on {split_hash[:12]}…; rewrite it with `spbench submit`"
        )
    frozen_key = frozen.get(split_hash)
    if frozen_key is None and not record.custom_split:
        problems.append(
            f"{where}: split {split_hash[:12]}… is not a frozen split of splits/MANIFEST.json; score on a "
            f"frozen split (--dataset … --split seed{index}) or mark it 'custom_split: true' under "
            f"'seeds.{name}' in {SUBMISSION_FILE}"
        )
    if frozen_key is not None and record.custom_split:
        problems.append(
            f"{folder / SUBMISSION_FILE}: field 'seeds.{name}.custom_split' is true but {where} "
            f"was scored on the frozen split {frozen_key}; remove 'custom_split'"
        )
    if frozen_key is not None:
        seed_of_key = frozen_key.rsplit("/", 1)[-1]
        if seed_of_key != name:
            problems.append(
                f"{where}: scored on frozen split {frozen_key} but lies in folder {name!r}; move it to {seed_of_key}/"
            )
        if split.get("split_hash") is None:
            problems.append(
                f"{where}: the truth table matches frozen split {frozen_key} but 'split' is not "
                "recorded; rescore with --dataset … --split …"
            )
    vocab = scores["vocabulary"]
    if vocab["name"] != vocabulary:
        problems.append(
            f"{where}: field 'vocabulary.name' is {vocab['name']!r}; {SUBMISSION_FILE} declares "
            f"vocabulary {vocabulary!r}"
        )
    elif vocabulary in BUILTIN_VOCABULARIES and tuple(vocab["grasp_types"]) != load_vocabulary(vocabulary).ids:
        problems.append(
            f"{where}: field 'vocabulary.grasp_types' differs from built-in vocabulary "
            f"{vocabulary!r} (order or names); rescore with this spbench version"
        )

    from benchmark.verify import png_problem, sanitize_svg

    figures = []
    fig_dir = seed_dir / FIGURES_DIR
    if fig_dir.is_dir():
        figures = sorted(
            p.relative_to(folder).as_posix()
            for p in fig_dir.rglob("*")
            if p.is_file() and p.suffix.lower() in FIGURE_SUFFIXES
        )
        for rel in figures:
            path = folder / rel
            if path.suffix.lower() == ".png":
                problem = png_problem(path)
                if problem:
                    problems.append(problem)
            else:
                try:
                    sanitize_svg(path.read_bytes(), source=str(path))
                except InvalidSubmissionError as err:
                    problems += err.problems
    files = tuple(f for f in RUN_RECORD_FILES if (seed_dir / f).is_file())
    records = {}
    for f in files:
        try:
            records[f] = json.loads((seed_dir / f).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            problems.append(f"{seed_dir / f}: not valid JSON ({exc})")
    pred_path = seed_dir / PREDICTIONS_FILE
    included = pred_path.is_file()
    if included:
        digest = file_sha256(pred_path)
        if record.predictions_sha256 is None:
            problems.append(
                f"{folder / SUBMISSION_FILE}: field 'seeds.{name}.predictions_sha256' is missing "
                f"but {pred_path} is included; record its SHA-256 {digest}"
            )
        elif digest != record.predictions_sha256:
            problems.append(
                f"{pred_path}: SHA-256 {digest[:12]}… does not match "
                f"'seeds.{name}.predictions_sha256' {record.predictions_sha256[:12]}…; "
                "the file changed after submitting"
            )
    if problems:
        return None, problems
    rescored = False
    if rescore and frozen_key is not None:
        if not included:
            return None, [
                f"{seed_dir}: no {PREDICTIONS_FILE}; an entry on a frozen split includes its predictions "
                "so that the leaderboard can re-score it (`spbench submit` copies them from the run)"
            ]
        from benchmark.errors import SpbenchError
        from benchmark.verify import cached_rescore, score_differences

        try:
            recomputed = cached_rescore(pred_path, record.predictions_sha256, scores, vocab["name"])
        except SpbenchError as err:
            return None, [f"{pred_path}: cannot be re-scored: {p}" for p in err.problems]
        differences = score_differences(scores, recomputed)
        if differences:
            return None, [
                f"{where}: differs from re-scoring {PREDICTIONS_FILE} on frozen split {frozen_key} "
                f"(the file was edited, or made from other predictions): {d}"
                for d in differences
            ]
        scores = {**recomputed, **{k: scores[k] for k in ("predictions",) if k in scores}}
        rescored = True
    return SeedScores(
        name=name,
        index=index,
        scores=scores,
        split_hash=split_hash,
        custom_split=record.custom_split,
        frozen_split=frozen_key,
        figures=tuple(figures),
        files=files,
        records=records,
        predictions_sha256=record.predictions_sha256,
        predictions_included=included,
        rescored=rescored,
    ), []


def _dataset_key(seed: SeedScores) -> tuple:
    split = seed.split
    return (
        split.get("dataset"),
        split.get("size"),
        split.get("dataset_version"),
        seed.scores["vocabulary"]["name"],
        tuple(seed.scores["vocabulary"]["grasp_types"]),
    )


def submission_problems(
    folder: str | Path,
    *,
    splits_dir: str | Path | None = None,
    frozen: dict[str, str] | None = None,
    rescore: bool = True,
) -> tuple[Submission | None, list[str]]:
    """Read and check one submission folder; return it (or None) and every problem found.

    Nothing in the folder is followed or believed: a symlink or special file
    anywhere is a problem, and with ``rescore`` every frozen-split seed is
    re-scored from its predictions (:mod:`benchmark.verify`).
    """
    from benchmark.verify import tree_problems

    folder = Path(folder)
    meta_path = folder / SUBMISSION_FILE
    if not folder.is_dir() or folder.is_symlink():
        return None, [
            f"{folder}: not a directory"
            if not folder.is_symlink()
            else f"{folder}: is a symlink; a submission is a plain folder"
        ]
    unsafe = tree_problems(folder)
    if unsafe:
        return None, unsafe
    if not meta_path.is_file():
        return None, [f"{folder}: no {SUBMISSION_FILE}; make a submission with `spbench submit RUN... --name NAME`"]
    try:
        raw = read_yaml_strict(meta_path)
    except InvalidSubmissionError as err:
        return None, err.problems
    meta, problems = meta_problems(raw, source=str(meta_path))
    if meta is None:
        return None, problems
    if folder.name != meta.name:
        problems.append(
            f"{meta_path}: field 'name' is {meta.name!r} but the folder is {folder.name!r}; rename one of them"
        )
    on_disk = sorted(p.name for p in folder.iterdir() if p.is_dir() and _SEED_PATTERN.match(p.name))
    for name in on_disk:
        if name not in meta.seeds:
            problems.append(f"{folder / name}: seed folder not listed under 'seeds' in {meta_path}")
    frozen = frozen_split_hashes(splits_dir) if frozen is None else frozen
    seeds = []
    for name, record in sorted(meta.seeds.items(), key=lambda kv: int(kv[0][4:])):
        if not (folder / name).is_dir():
            problems.append(f"{meta_path}: field 'seeds.{name}' names a folder {folder / name} that does not exist")
            continue
        seed, seed_problems = _seed_problems(folder, name, record, frozen, meta.vocabulary, rescore=rescore)
        problems += seed_problems
        if seed is not None:
            seeds.append(seed)
    by_hash: dict[str, str] = {}
    for seed in seeds:
        if seed.split_hash in by_hash:
            problems.append(
                f"{folder}: {seed.name} and {by_hash[seed.split_hash]} were scored on the same split "
                f"({seed.split_hash[:12]}…); a submission holds one score per split seed"
            )
        by_hash.setdefault(seed.split_hash, seed.name)
    keys = {_dataset_key(s) for s in seeds}
    if len(keys) > 1:
        problems.append(
            f"{folder}: seeds come from different datasets, sizes, dataset versions or vocabularies ("
            + "; ".join(f"{s.name}: {'/'.join(str(k) for k in _dataset_key(s)[:4])}" for s in seeds)
            + "); make one submission per dataset and size"
        )
    if problems:
        return None, problems
    return Submission(path=folder, meta=meta, seeds=tuple(seeds)), []


def load_submission(folder: str | Path, *, splits_dir: str | Path | None = None, rescore: bool = True) -> Submission:
    """Read and validate one submission folder; raise InvalidSubmissionError listing every problem."""
    submission, problems = submission_problems(folder, splits_dir=splits_dir, rescore=rescore)
    if problems:
        raise InvalidSubmissionError(problems)
    return submission


def submission_folders(root: str | Path) -> list[Path]:
    """The submission folders under ``root`` (every sub-folder, hidden ones excepted), sorted."""
    root = Path(root)
    if not root.is_dir():
        raise InvalidSubmissionError(f"{root}: no such directory of submissions")
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))


def default_jobs() -> int:
    """Worker processes for re-scoring: ``SPBENCH_JOBS``, else the CPUs this process may use."""
    value = os.environ.get("SPBENCH_JOBS")
    if value:
        try:
            return max(1, int(value))
        except ValueError:
            raise InvalidInputError(f"SPBENCH_JOBS={value!r}: expected a whole number of processes") from None
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _rescore_tasks(folders: list[Path], frozen: dict[str, str]) -> list[tuple[Path, dict, str]]:
    """What validation will re-score, read without trusting anything (a folder with a link or a
    special file is skipped; its validation reports it): every seed's predictions and scores.json
    on a frozen split."""
    from benchmark.verify import tree_problems

    tasks = []
    hashes = set(frozen.values())
    for folder in folders:
        if not folder.is_dir() or folder.is_symlink() or tree_problems(folder):
            continue
        for seed_dir in sorted(p for p in folder.iterdir() if p.is_dir() and _SEED_PATTERN.match(p.name)):
            pred, scores_path = seed_dir / PREDICTIONS_FILE, seed_dir / SCORES_FILE
            if not (pred.is_file() and scores_path.is_file()):
                continue
            try:
                scores = json.loads(scores_path.read_text(encoding="utf-8"))
                vocab = scores["vocabulary"]["name"]
            except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
                continue
            if isinstance(scores, dict) and isinstance(vocab, str) and scores_split_hash(scores) in hashes:
                tasks.append((pred, scores, vocab))
    return tasks


def load_submissions(
    paths: list[str | Path] | str | Path, *, splits_dir: str | Path | None = None, jobs: int | None = None
) -> list[Submission]:
    """Load a folder of submissions (or a list of submission folders) and validate all of them.

    Every problem of every submission is reported in one InvalidSubmissionError;
    two submissions with the same name are an error.  Frozen-split entries are
    re-scored on ``jobs`` processes (default :func:`default_jobs`) before the
    validation, which then compares; re-scores are cached across runs
    (:func:`benchmark.verify.rescore_cache_dir`).
    """
    from benchmark.verify import prefetch_rescores

    if isinstance(paths, (str, Path)):
        folders = submission_folders(paths)
    else:
        folders = [Path(p) for p in paths]
    frozen = frozen_split_hashes(splits_dir)
    prefetch_rescores(_rescore_tasks(folders, frozen), default_jobs() if jobs is None else int(jobs))
    problems: list[str] = []
    loaded: list[Submission] = []
    for folder in folders:
        sub, sub_problems = submission_problems(folder, frozen=frozen)
        problems += sub_problems
        if sub is not None:
            loaded.append(sub)
    names: dict[str, Path] = {}
    for sub in loaded:
        if sub.name in names:
            problems.append(f"{sub.path}: name {sub.name!r} is already used by {names[sub.name]}")
        names.setdefault(sub.name, sub.path)
    if problems:
        raise InvalidSubmissionError(problems)
    return loaded


# ------------------------------------------------------------------ making a submission (I/O shell)

#: ModelMetadata fields copied into submission.yaml.
_MODEL_FIELDS = (
    "name",
    "version",
    "parameters",
    "total_parameters",
    "backbone",
    "pretraining",
    "roles",
    "uses_focus_point",
    "uses_depth",
    "latency_source",
    "description",
    "vocabulary",
)
#: Predictions larger than this (MiB) are not copied; their SHA-256 is still recorded.
DEFAULT_MAX_PREDICTIONS_MB = 5.0


@dataclass(frozen=True)
class RunInput:
    """One input of ``spbench submit``: a scores folder and the run folder around it (if any)."""

    source: Path
    scores_dir: Path
    run_dir: Path | None
    scores: dict
    model: dict  # the model's declared metadata from run.json / model.json ({} if none)


def _read_json_file(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidSubmissionError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidSubmissionError(f"{path}: expected a JSON object")
    return data


def read_run_input(path: str | Path) -> RunInput:
    """Resolve a run folder (``runs/NAME-seedN`` with ``scores/``) or a scores folder."""
    path = Path(path)
    if (path / SCORES_FILE).is_file():
        scores_dir = path
        parent = path.parent
        run_dir = parent if any((parent / f).is_file() for f in ("run.json", "model.json")) else None
    elif (path / "scores" / SCORES_FILE).is_file():
        scores_dir, run_dir = path / "scores", path
    else:
        raise InvalidSubmissionError(
            f"{path}: neither a run folder (with scores/{SCORES_FILE}) nor a scores folder (with {SCORES_FILE}); "
            "score the run first (`spbench evaluate` or `spbench score`)"
        )
    scores = _read_json_file(scores_dir / SCORES_FILE)
    problems = _scores_problems(scores, str(scores_dir / SCORES_FILE))
    if problems:
        raise InvalidSubmissionError(problems)
    model: dict = {}
    if run_dir is not None:
        if (run_dir / "run.json").is_file():
            model = dict(_read_json_file(run_dir / "run.json").get("model") or {})
        if not model and (run_dir / "model.json").is_file():
            model = dict(_read_json_file(run_dir / "model.json").get("metadata") or {})
    return RunInput(source=path, scores_dir=scores_dir, run_dir=run_dir, scores=scores, model=model)


def seed_name_of(run: RunInput, frozen: dict[str, str]) -> str:
    """``seedN`` of a run: from its frozen split, else from a ``…seedN`` folder name."""
    key = frozen.get(scores_split_hash(run.scores) or "")
    if key is not None:
        return key.rsplit("/", 1)[-1]
    for candidate in (run.run_dir, run.scores_dir, run.scores_dir.parent):
        if candidate is None:
            continue
        match = re.search(r"seed(\d+)$", candidate.resolve().name)
        if match:
            return f"seed{int(match.group(1))}"
    raise InvalidSubmissionError(
        f"{run.source}: cannot tell which split seed it was scored on (no frozen split, no '…seedN' folder "
        "name); name the run folder NAME-seedN"
    )


def _merged_model(runs: Sequence[RunInput]) -> dict:
    merged: dict = {}
    for run in runs:
        for key in _MODEL_FIELDS:
            if key not in run.model:
                continue
            value = run.model[key]
            value = sorted(value) if key == "roles" else value
            if key in merged and merged[key] != value:
                raise InvalidSubmissionError(
                    f"{run.source}: model field {key!r} is {value!r} but an earlier run says {merged[key]!r}; "
                    "a submission holds runs of one model"
                )
            merged[key] = value
    return merged


def make_submission(
    inputs: Sequence[str | Path],
    out_root: str | Path = "submissions",
    *,
    authors: Sequence[str],
    licence: str | None,
    url: str | None = None,
    paper: str | None = None,
    description: str | None = None,
    name: str | None = None,
    overrides: dict | None = None,
    date: _dt.date | None = None,
    custom_split: bool = False,
    max_predictions_mb: float = DEFAULT_MAX_PREDICTIONS_MB,
    force: bool = False,
    splits_dir: str | Path | None = None,
) -> Submission:
    """Make ``out_root/<name>/`` from run or scores folders; return the validated submission.

    The model's declared metadata (run.json / model.json) fills submission.yaml;
    ``overrides`` fill fields a scores-only input lacks and may not contradict
    the run's record (only ``name`` may be changed).  The folder is built in a
    temporary sibling and validated before it replaces anything; an existing
    submission is replaced only with ``force``.
    """
    import shutil
    import tempfile

    from benchmark import __version__
    from benchmark.errors import OutputExistsError
    from benchmark.io import write_json_atomic, write_text_atomic

    if not inputs:
        raise InvalidSubmissionError("no runs given: pass one or more run folders (runs/NAME-seedN)")
    runs = [read_run_input(p) for p in inputs]
    frozen = frozen_split_hashes(splits_dir)
    model = _merged_model(runs)
    problems = []
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        value = sorted(value) if key == "roles" else value
        if key in model and model[key] != value:
            problems.append(
                f"--{key.replace('_', '-')} {value!r} contradicts the run's model metadata "
                f"{model[key]!r}; leave the option out"
            )
        model[key] = value
    if name:
        model["name"] = name
    seeds: dict[str, RunInput] = {}
    for run in runs:
        seed = seed_name_of(run, frozen)
        if seed in seeds:
            problems.append(f"{run.source} and {seeds[seed].source} are both {seed}; give one run per split seed")
        seeds[seed] = run
    if problems:
        raise InvalidSubmissionError(problems)

    seed_records = {}
    for seed, run in seeds.items():
        pred = run.run_dir / PREDICTIONS_FILE if run.run_dir is not None else None
        record = {"split_hash": scores_split_hash(run.scores)}
        if custom_split and scores_split_hash(run.scores) not in frozen:
            record["custom_split"] = True
        if pred is not None and pred.is_file():
            record["predictions_sha256"] = file_sha256(pred)
        seed_records[seed] = record
    raw = {
        "format": SUBMISSION_FORMAT,
        **{k: model[k] for k in ("name", "version") if k in model},
        "authors": list(authors),
        "url": url,
        "paper": paper,
        "description": description if description is not None else model.get("description", ""),
        "model": {k: model[k] for k in MODEL_BLOCK_FIELDS if k in model and model[k] is not None},
        "licence": licence,
        "date": date or _dt.date.today(),
        "toolkit_version": __version__,
        # the scores' vocabulary: a model may declare 'learned' or name its vocabulary by a file
        "vocabulary": runs[0].scores["vocabulary"]["name"],
        "seeds": seed_records,
    }
    raw = {k: v for k, v in raw.items() if v is not None}
    meta, problems = meta_problems(raw, source="submission metadata")
    if meta is None:
        hints = {
            "authors": "--author",
            "licence": "--licence",
            "name": "--name",
            "parameters": "--parameters",
            "roles": "--role",
            "uses_focus_point": "--uses-focus-point/--no-focus-point",
            "uses_depth": "--uses-depth/--no-depth",
            "latency_source": "--latency-source",
            "version": "--model-version",
            "url": "--url",
        }
        raise InvalidSubmissionError(
            [
                p + next((f" (pass {opt})" for f, opt in hints.items() if f"'{f}'" in p or f".{f}'" in p), "")
                for p in problems
            ]
        )

    out_root = Path(out_root)
    target = out_root / meta.name
    if target.exists():
        if not target.is_dir():
            raise OutputExistsError(f"{target}: exists and is not a directory")
        if any(target.iterdir()):
            if not force:
                raise OutputExistsError(f"{target}: submission exists; pass --force to replace it")
            if not (target / SUBMISSION_FILE).is_file():
                raise OutputExistsError(
                    f"{target}: not empty and not a submission (no {SUBMISSION_FILE}); "
                    "refusing to replace it even with --force"
                )
    out_root.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{meta.name}.new-", dir=out_root))
    try:
        folder = work / meta.name
        for seed, run in seeds.items():
            seed_dir = folder / seed
            seed_dir.mkdir(parents=True)
            # the scores as scored, less where they were made on this machine (paths of local files)
            published = {k: v for k, v in run.scores.items() if k != "files"}
            published["predictions"] = PREDICTIONS_FILE
            write_json_atomic(seed_dir / SCORES_FILE, published)
            for fig in sorted(run.scores_dir.iterdir()):
                if fig.is_file() and fig.suffix.lower() in FIGURE_SUFFIXES:
                    (seed_dir / FIGURES_DIR).mkdir(exist_ok=True)
                    shutil.copyfile(fig, seed_dir / FIGURES_DIR / fig.name)
            if run.run_dir is not None:
                for f in RUN_RECORD_FILES:
                    if (run.run_dir / f).is_file():
                        shutil.copyfile(run.run_dir / f, seed_dir / f)
                pred = run.run_dir / PREDICTIONS_FILE
                if pred.is_file() and pred.stat().st_size <= max_predictions_mb * 2**20:
                    shutil.copyfile(pred, seed_dir / PREDICTIONS_FILE)
        write_text_atomic(folder / SUBMISSION_FILE, meta_to_yaml(meta))
        submission, problems = submission_problems(folder, frozen=frozen)
        if problems:
            raise InvalidSubmissionError(problems)
        swap_directory(folder, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    # figure paths are relative to the submission folder, so only the path changes
    return Submission(path=target, meta=submission.meta, seeds=submission.seeds)
