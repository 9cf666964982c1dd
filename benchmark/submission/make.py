"""Making a submission folder from run or scores folders (``spbench submit``): the I/O shell.

:func:`make_submission` fills submission.yaml from the runs' declared model metadata,
copies the scores, figures, records and (small) predictions, validates the folder and only
then swaps it in.
"""

from __future__ import annotations

import datetime as _dt
import json
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spbench.errors import InvalidSubmissionError, OutputExistsError
from spbench.io import file_sha256, swap_directory, write_json_atomic, write_text_atomic
from spbench.submission.checks import (
    RUN_RECORD_FILES,
    SCORES_FILE,
    TRUTH_FILE,
    Submission,
    _scores_problems,
    frozen_split_hashes,
    scores_split_hash,
    submission_problems,
)
from spbench.submission.meta import (
    MODEL_BLOCK_FIELDS,
    SUBMISSION_FILE,
    SUBMISSION_FORMAT,
    SplitDesign,
    meta_problems,
    meta_to_yaml,
)
from spbench.tables.predictions import PREDICTIONS_FILE
from spbench.version import __version__

# ------------------------------------------------------------------ making a submission (I/O shell)

#: ModelMetadata fields copied into submission.yaml.
_MODEL_FIELDS = (
    "name",
    "version",
    "parameters",
    "total_parameters",
    "backbone",
    "pretraining",
    "training_budget",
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
    scores: dict[str, Any]
    model: dict[str, Any]  # the model's declared metadata from run.json / model.json ({} if none)


def _read_json_file(path: Path) -> dict[str, Any]:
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
    model: dict[str, Any] = {}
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


def split_design_of(run: RunInput) -> dict[str, Any] | None:
    """The design of the custom split a run was scored on (:class:`~spbench.submission.meta.SplitDesign`
    fields), from the run's ``split/split.json`` and its manifest; None when the run folder holds no split."""
    if run.run_dir is None or not (run.run_dir / "split" / "split.json").is_file():
        return None
    split = _read_json_file(run.run_dir / "split" / "split.json")
    raw_params = split.get("params")
    params: dict[str, Any] = raw_params if isinstance(raw_params, dict) else {}
    dataset: dict[str, Any] = {}
    if (run.run_dir / "run.json").is_file():
        dataset = _read_json_file(run.run_dir / "run.json").get("dataset") or {}
    manifest = dataset.get("manifest") if isinstance(dataset, dict) else None
    user = params.get("assigned_by") == "user"
    design = {
        "manifest_sha256": file_sha256(manifest) if isinstance(manifest, str) and Path(manifest).is_file() else None,
        "assigned_by": "user" if user else "splitter",
        "unseen_share": None if user else params.get("unseen_share"),
        "val_share": params.get("val_share"),
        "unit": params.get("unit"),
        "column": params.get("column") if user else None,
    }
    return {k: v for k, v in design.items() if v is not None}


def _run_truth(run: RunInput) -> Path | None:
    """The truth of the split a run was scored on (``RUN/split/truth.csv``, what ``evaluate`` scored), if kept."""
    path = run.run_dir / "split" / TRUTH_FILE if run.run_dir is not None else None
    return path if path is not None and path.is_file() else None


def _design_problems(seeds: dict[str, RunInput], designs: dict[str, dict[str, Any] | None]) -> list[str]:
    """Seeds of one entry must be seeds of one split design: the same manifest, the same way of choosing
    the unseen side (splitter with one unseen share, or the same split column)."""
    if len({json.dumps(d, sort_keys=True) for d in designs.values()}) <= 1:
        return []
    lines = "; ".join(
        f"{seed} ({seeds[seed].source}): {SplitDesign(**d).describe() if d else 'no split design recorded'}"
        for seed, d in sorted(designs.items())
    )
    return [
        f"the runs were scored on custom splits of different designs ({lines}); the seeds of one entry are "
        "seeds of one design (one manifest, one unseen share or one split column): submit each design "
        "as its own entry (--name)"
    ]


def _merged_model(runs: Sequence[RunInput]) -> dict[str, Any]:
    merged: dict[str, Any] = {}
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
    overrides: dict[str, Any] | None = None,
    date: _dt.date | None = None,
    custom_split: bool = False,
    publish_truth: bool = False,
    max_predictions_mb: float = DEFAULT_MAX_PREDICTIONS_MB,
    force: bool = False,
    splits_dir: str | Path | None = None,
) -> Submission:
    """Make ``out_root/<name>/`` from run or scores folders; return the validated submission.

    The model's declared metadata (run.json / model.json) fills submission.yaml;
    ``overrides`` fill fields a scores-only input lacks and may not contradict
    the run's record (only ``name`` may be changed).  The folder is built in a
    temporary sibling and validated before it replaces anything; an existing
    submission is replaced only with ``force``.  ``custom_split``: accept runs on splits that are not
    frozen (their seeds must share one split design); ``publish_truth``: copy each such run's
    ``split/truth.csv`` into its seed folder, so the site can rank the entry by the paired bootstrap and
    pair it for HGN.
    """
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
    custom = {seed: run for seed, run in seeds.items() if scores_split_hash(run.scores) not in frozen}
    #: reported with the metadata's problems (both are what `spbench submit` needs to be told)
    flag_problems = []
    if custom and not custom_split:
        flag_problems.append(
            "not scored on a frozen split of splits/MANIFEST.json: "
            + ", ".join(f"{run.source} ({(scores_split_hash(run.scores) or '?')[:12]}…)" for run in custom.values())
            + "; pass --custom-split to submit them as an entry on your own split (marked 'custom split' "
            "on the site), or score on a frozen split (--dataset … --split seedN)"
        )
    designs = {seed: split_design_of(run) for seed, run in custom.items()}
    problems += _design_problems(custom, designs)
    truths = {seed: _run_truth(run) for seed, run in custom.items()} if publish_truth else {}
    problems += [
        f"{custom[seed].source}: no split/truth.csv to publish (--publish-truth needs the run folder of "
        "`spbench evaluate`, which keeps the split's truth there)"
        for seed, truth in truths.items()
        if truth is None
    ]
    if publish_truth and not custom:
        problems.append("--publish-truth: every run is on a frozen split, whose truth is public already; leave it out")
    if problems:
        raise InvalidSubmissionError(problems)

    seed_records = {}
    for seed, run in seeds.items():
        pred = run.run_dir / PREDICTIONS_FILE if run.run_dir is not None else None
        record: dict[str, str | bool | dict[str, Any] | None] = {"split_hash": scores_split_hash(run.scores)}
        if seed in custom:
            record["custom_split"] = True
            if designs[seed]:
                record["split_design"] = designs[seed]
            truth = truths.get(seed)
            if truth is not None:
                record["truth_sha256"] = file_sha256(truth)
        if pred is not None and pred.is_file():
            record["predictions_sha256"] = file_sha256(pred)
        seed_records[seed] = record
    raw: dict[str, Any] = {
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
            + flag_problems
        )
    if flag_problems:
        raise InvalidSubmissionError(flag_problems)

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
            # figures are not copied: the site draws every figure itself from the re-scored results
            if run.run_dir is not None:
                for f in RUN_RECORD_FILES:
                    if (run.run_dir / f).is_file():
                        shutil.copyfile(run.run_dir / f, seed_dir / f)
                pred = run.run_dir / PREDICTIONS_FILE
                if pred.is_file() and pred.stat().st_size <= max_predictions_mb * 2**20:
                    shutil.copyfile(pred, seed_dir / PREDICTIONS_FILE)
            truth = truths.get(seed)
            if truth is not None:
                shutil.copyfile(truth, seed_dir / TRUTH_FILE)
        write_text_atomic(folder / SUBMISSION_FILE, meta_to_yaml(meta))
        submission, problems = submission_problems(folder, frozen=frozen)
        if problems or submission is None:
            raise InvalidSubmissionError(problems)
        swap_directory(folder, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return Submission(path=target, meta=submission.meta, seeds=submission.seeds)
