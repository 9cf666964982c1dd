"""Reading and checking submission folders: :func:`load_submission`, :func:`load_submissions`.

Every problem of a folder (metadata, scores, splits, seeds, figures, predictions) is
collected into one :class:`~spbench.errors.InvalidSubmissionError` naming the file and
the field.  The folder layout and the checks: :mod:`spbench.submission`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spbench.errors import InvalidInputError, InvalidSubmissionError, SpbenchError
from spbench.io import file_sha256
from spbench.scoring.document import read_scores, scores_problems
from spbench.scoring.tolerance import leaves, within_note
from spbench.scoring.tolerance import problems as tolerance_problems
from spbench.splits import MANIFEST_NAME, default_splits_dir, read_manifest
from spbench.submission.meta import (
    _SEED_PATTERN,
    SUBMISSION_FILE,
    SeedRecord,
    SubmissionMeta,
    meta_problems,
    read_yaml_strict,
)
from spbench.submission.verify import (
    PROTOCOL_CONFIDENCE,
    cached_rescore,
    prefetch_rescores,
    score_comparison,
    tree_problems,
)
from spbench.tables.predictions import PREDICTIONS_FILE
from spbench.tables.truth import read_truth
from spbench.vocabulary import BUILTIN_VOCABULARIES, Vocabulary, load_vocabulary

SCORES_FILE = "scores.json"
#: A seed's figures folder: never read (the site draws every figure itself from the re-scored results).
FIGURES_DIR = "figures"
#: Optional per-seed files copied from a run folder.
RUN_RECORD_FILES = ("run.json", "model.json", "latency.json", "vocabulary.json")
#: A custom split's published truth (the run's split/truth.csv; ``spbench submit --publish-truth``).
TRUTH_FILE = "truth.csv"
#: Largest published truth.csv read.
MAX_TRUTH_BYTES = 64 * 1024 * 1024
#: Largest scores.json and record file read (the committed ones are under 10 kB).
MAX_RECORD_BYTES = 1024 * 1024
#: File name endings an entry name may not have: its page is ``<name>.html`` beside its folder ``<name>/``,
#: so ``x`` and ``x.html`` would be one file.
RESERVED_NAME_SUFFIXES = (".html", ".htm", ".json", ".csv", ".svg", ".png", ".css", ".js", ".txt")


@dataclass(frozen=True)
class SeedScores:
    """One seed folder of a submission, read and checked."""

    name: str  # "seed0"
    index: int  # 0
    scores: dict[str, Any]  # the parsed scores.json
    split_hash: str
    custom_split: bool
    #: the manifest key of a frozen split ("graspsynth-v1/small/seed0"), None for a custom split
    frozen_split: str | None
    files: tuple[str, ...] = ()  # the optional record files present (run.json, ...)
    #: parsed optional record files: "run.json" -> dict[str, Any], ...
    records: dict[str, Any] = field(default_factory=dict)
    predictions_sha256: str | None = None
    predictions_included: bool = False
    #: True when ``scores`` were recomputed here from the predictions and the frozen split
    rescored: bool = False
    #: what validation noticed without refusing (numerical differences within tolerance, ignored files)
    notes: tuple[str, ...] = ()
    #: a custom split's published truth (checked against the scores' truth hash), else None
    truth_file: Path | None = None

    @property
    def split(self) -> dict[str, Any]:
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


# ------------------------------------------------------------------ loading


def frozen_split_hashes(splits_dir: str | Path | None = None) -> dict[str, str]:
    """SHA-256 → manifest key ("graspsynth-v1/small/seed0") of every frozen split."""
    root = Path(splits_dir) if splits_dir else default_splits_dir()
    manifest = root / MANIFEST_NAME
    if not manifest.is_file():
        return {}
    return {digest: key.removesuffix(".json") for key, digest in read_manifest(manifest).items()}


def scores_split_hash(scores: dict[str, Any]) -> str | None:
    """The split hash a scores.json was computed on: the frozen split's, else the truth table's."""
    split = scores.get("split") or {}
    return split.get("split_hash") or scores.get("truth_hash")


def _scores_problems(scores: object, source: str) -> list[str]:
    """A scores.json read through :class:`~spbench.scoring.document.ScoresDocument`: one line per problem."""
    return scores_problems(scores, source)


def _seed_problems(
    folder: Path, name: str, record: SeedRecord, frozen: dict[str, str], vocabulary: str, *, rescore: bool = True
) -> tuple[SeedScores | None, list[str]]:
    seed_dir = folder / name
    scores_path = seed_dir / SCORES_FILE
    where = f"{scores_path}"
    if not scores_path.is_file():
        return None, [f"{seed_dir}: no {SCORES_FILE}; every seed folder needs the scores of `spbench score`"]
    if scores_path.stat().st_size > MAX_RECORD_BYTES:
        return None, [f"{where}: {scores_path.stat().st_size} bytes; a scores.json holds at most {MAX_RECORD_BYTES}"]
    try:
        scores = json.loads(scores_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, [f"{where}: not valid JSON ({exc})"]
    document, problems = read_scores(scores, where)
    if document is None:
        return None, problems
    scores = document.to_dict()  # a legacy document (schema_version) reads as its format from here on

    split_hash = document.split_hash
    assert split_hash is not None  # a ScoresDocument records one (its validator refuses a document without)
    split = scores.get("split") or {}
    seed_match = _SEED_PATTERN.match(name)
    assert seed_match is not None  # the caller passes seed folder names (SubmissionMeta checks them)
    index = int(seed_match.group(1))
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

    problems += _interval_problems(scores, where)
    notes = []
    if (seed_dir / FIGURES_DIR).is_dir():
        notes.append(
            f"{seed_dir / FIGURES_DIR}: ignored; the site draws every figure itself from the re-scored results"
        )
    files = tuple(f for f in RUN_RECORD_FILES if (seed_dir / f).is_file())
    records = {}
    for f in files:
        size = (seed_dir / f).stat().st_size
        if size > MAX_RECORD_BYTES:
            problems.append(f"{seed_dir / f}: {size} bytes; a record file holds at most {MAX_RECORD_BYTES}")
            continue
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
    truth_file, truth_problems = _truth_problems(folder, name, record, scores, records, frozen_key)
    problems += truth_problems
    if problems:
        return None, problems
    rescored = False
    if rescore and frozen_key is not None:
        if not included:
            return None, [
                f"{seed_dir}: no {PREDICTIONS_FILE}; an entry on a frozen split includes its predictions "
                "so that the leaderboard can re-score it (`spbench submit` copies them from the run)"
            ]
        try:
            recomputed = cached_rescore(pred_path, record.predictions_sha256, scores, vocab["name"])
        except SpbenchError as err:
            return None, [f"{pred_path}: cannot be re-scored: {p}" for p in err.problems]
        comparison = score_comparison(scores, recomputed)
        differences = tolerance_problems(comparison)
        if differences:
            return None, [
                f"{where}: differs from re-scoring {PREDICTIONS_FILE} on frozen split {frozen_key}: {d}"
                for d in differences
            ]
        note = within_note(comparison)
        if note:
            notes.append(f"{where}: {note}")
        scores = {**recomputed, **{k: scores[k] for k in ("predictions",) if k in scores}}
        rescored = True
    return SeedScores(
        name=name,
        index=index,
        scores=scores,
        split_hash=split_hash,
        custom_split=record.custom_split,
        frozen_split=frozen_key,
        files=files,
        records=records,
        predictions_sha256=record.predictions_sha256,
        predictions_included=included,
        rescored=rescored,
        notes=tuple(notes),
        truth_file=truth_file,
    ), []


def seed_vocabulary(scores: dict[str, Any], records: dict[str, Any]) -> Vocabulary | None:
    """The vocabulary a seed was scored in: a built-in one by name, else the seed's vocabulary.json (the
    run's, copied by ``spbench submit``) when its grasp ids are the scores'; None when neither is there."""
    vocab = scores["vocabulary"]
    if vocab["name"] in BUILTIN_VOCABULARIES:
        return load_vocabulary(vocab["name"])
    try:
        found = Vocabulary.from_dict(records.get("vocabulary.json"), source="vocabulary.json")
    except (SpbenchError, ValueError, TypeError, KeyError, AttributeError):
        return None
    return found if tuple(found.ids) == tuple(vocab["grasp_types"]) else None


def _truth_problems(
    folder: Path, name: str, record: SeedRecord, scores: dict[str, Any], records: dict[str, Any], frozen_key: str | None
) -> tuple[Path | None, list[str]]:
    """A published truth.csv: only on a custom split, its SHA-256 the one submission.yaml records, and the
    very truth the scores were computed on (the same truth hash)."""
    path = folder / name / TRUTH_FILE
    where = f"{folder / SUBMISSION_FILE}: field 'seeds.{name}.truth_sha256'"
    if not path.is_file():
        return None, [f"{where} is set but {path} is missing; submit again"] if record.truth_sha256 else []
    if frozen_key is not None:
        return None, [f"{path}: the truth of the frozen split {frozen_key} is public already; remove the file"]
    if path.stat().st_size > MAX_TRUTH_BYTES:
        return None, [f"{path}: {path.stat().st_size} bytes; a published truth holds at most {MAX_TRUTH_BYTES}"]
    digest = file_sha256(path)
    if record.truth_sha256 != digest:
        return None, [f"{where} is {record.truth_sha256!r} but {path} has SHA-256 {digest}; submit again"]
    vocab = seed_vocabulary(scores, records)
    if vocab is None:
        return None, [
            f"{path}: cannot be read without its vocabulary {scores['vocabulary']['name']!r}: include the run's "
            "vocabulary.json in the seed folder (`spbench submit` copies it)"
        ]
    try:
        truth = read_truth(path, vocab)
    except SpbenchError as err:
        return None, [f"{path}: {p}" for p in err.problems]
    if truth.hash != scores.get("truth_hash"):
        return None, [
            f"{path}: not the truth {SCORES_FILE} was computed on (truth hash {truth.hash[:12]}…, the scores "
            f"say {str(scores.get('truth_hash'))[:12]}…); publish the run's split/truth.csv"
        ]
    return path, []


def _interval_problems(scores: dict[str, Any], where: str) -> list[str]:
    """Every interval level in a scores.json must be the protocol's (95 %): the site labels them so."""
    found = sorted(
        {
            repr(value)
            for path, value in leaves(scores)
            if path.rsplit(".", 1)[-1] == "confidence" and value != PROTOCOL_CONFIDENCE
        }
    )
    if not found:
        return []
    return [
        f"{where}: interval level {', '.join(found)}; the protocol fixes {PROTOCOL_CONFIDENCE:g} "
        "(95 % intervals, docs/protocol.md §8): score again without changing the confidence"
    ]


def name_problems(name: str, where: str) -> list[str]:
    """An entry name that would collide with another entry's files or URLs on the site."""
    lowered = name.lower()
    out = []
    if lowered.endswith(RESERVED_NAME_SUFFIXES):
        out.append(
            f"{where}: field 'name' {name!r} ends in a file extension; the site writes <name>.html beside <name>/, "
            "so pick a name without it"
        )
    if name.endswith((".", "-", "_")) or ".." in name:
        out.append(f"{where}: field 'name' {name!r} ends in '.', '-' or '_' or holds '..'; not a portable file name")
    return out


def _dataset_key(seed: SeedScores) -> tuple[Any, ...]:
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
    re-scored from its predictions (:mod:`spbench.submission.verify`).
    """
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
    problems += name_problems(meta.name, str(meta_path))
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
    designs = {name: r.split_design for name, r in meta.seeds.items() if r.custom_split}
    if len(set(designs.values())) > 1:
        problems.append(
            f"{meta_path}: the custom splits of the seeds have different designs ("
            + "; ".join(f"{n}: {d.describe() if d else 'no split_design'}" for n, d in sorted(designs.items()))
            + "); the seeds of one entry are seeds of one split design (one manifest, one unseen share or one "
            "split column): make one submission per design"
        )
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
    if problems or submission is None:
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


def _rescore_tasks(folders: list[Path], frozen: dict[str, str]) -> list[tuple[Path, dict[str, Any], str]]:
    """What validation will re-score, read without trusting anything (a folder with a link or a
    special file is skipped; its validation reports it): every seed's predictions and scores.json
    on a frozen split."""
    tasks = []
    hashes = set(frozen)  # the frozen splits' SHA-256s (the keys; the values are their manifest names)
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


@dataclass(frozen=True)
class Refused:
    """A submission folder validation refused, with every problem found."""

    path: Path
    problems: tuple[str, ...]


#: ``progress(done, total, what)``: called as re-scoring ("re-scoring") and validation ("validating") advance.
Progress = Callable[[int, int, str], None]


def check_submissions(
    paths: list[str | Path] | str | Path,
    *,
    splits_dir: str | Path | None = None,
    jobs: int | None = None,
    progress: Progress | None = None,
) -> tuple[list[Submission], list[Refused]]:
    """Validate a folder of submissions (or a list of submission folders): (valid ones, refused ones).

    Frozen-split entries are re-scored on ``jobs`` processes (default :func:`default_jobs`)
    before the validation, which then compares; re-scores are cached across runs
    (:func:`spbench.submission.verify.rescore_cache_dir`).  Two entries whose names collide (letter
    case aside) are both refused.
    """
    if isinstance(paths, (str, Path)):
        folders = submission_folders(paths)
    else:
        folders = [Path(p) for p in paths]
    frozen = frozen_split_hashes(splits_dir)
    tasks = _rescore_tasks(folders, frozen)
    prefetch_rescores(
        tasks,
        default_jobs() if jobs is None else int(jobs),
        progress=None if progress is None else (lambda done, total: progress(done, total, "re-scoring")),
    )
    refused: list[Refused] = []
    loaded: list[Submission] = []
    for done, folder in enumerate(folders, 1):
        sub, sub_problems = submission_problems(folder, frozen=frozen)
        if sub_problems or sub is None:
            refused.append(Refused(folder, tuple(sub_problems)))
        else:
            loaded.append(sub)
        if progress is not None:
            progress(done, len(folders), "validating")
    names: dict[str, Submission] = {}
    clashes: dict[str, list[Submission]] = {}
    for sub in loaded:
        key = sub.name.casefold()  # one file on a case-insensitive file system (macOS, Windows)
        if key in names:
            clashes.setdefault(key, [names[key]]).append(sub)
        names.setdefault(key, sub)
    for group in clashes.values():
        for sub in group:
            others = ", ".join(str(o.path) for o in group if o is not sub)
            refused.append(
                Refused(sub.path, (f"{sub.path}: name {sub.name!r} is also used (letter case aside) by {others}",))
            )
    bad = {r.path for r in refused}
    return [s for s in loaded if s.path not in bad], sorted(refused, key=lambda r: str(r.path))


def load_submissions(
    paths: list[str | Path] | str | Path,
    *,
    splits_dir: str | Path | None = None,
    jobs: int | None = None,
    progress: Progress | None = None,
) -> list[Submission]:
    """Load and validate submissions (:func:`check_submissions`); every problem of every refused one is
    reported in one InvalidSubmissionError."""
    loaded, refused = check_submissions(paths, splits_dir=splits_dir, jobs=jobs, progress=progress)
    if refused:
        raise InvalidSubmissionError([p for r in refused for p in r.problems])
    return loaded
