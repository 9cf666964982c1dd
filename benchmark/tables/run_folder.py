"""What a run folder of ``spbench evaluate --out RUN`` carries to be scored again (issue 25, point 3).

A run folder holds ``predictions.parquet``, ``run.json`` (the model, the dataset record, the
vocabulary's name), ``vocabulary.json`` where the vocabulary is not built in, ``split/split.json`` and
``split/truth.csv`` for a manifest run (every split, train included, with ``group`` and ``focus``), and
``scores/scores.json`` with the options it was scored with.  :func:`run_scoring_inputs` reads them
back, so that scoring the folder again is the same route as ``evaluate``'s own scoring, with the same
answer.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spbench.config import ScoreConfig
from spbench.errors import InvalidInputError
from spbench.tables.predictions import PREDICTIONS_FILE

RUN_FILE = "run.json"


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder that ``spbench evaluate`` wrote (it holds run.json)."""
    return Path(path).is_dir() and (Path(path) / RUN_FILE).is_file()


@dataclass(frozen=True)
class RunScoringInputs:
    """How a run folder is scored: its predictions and vocabulary, and its ground truth as one of
    ``truth`` + ``split`` (a manifest run), ``dataset`` + ``split`` + ``size`` (a built-in dataset), or
    ``truth`` alone (samples with labels but no split file: scored with what that table carries)."""

    predictions: Path
    vocabulary: str
    truth: Path | None = None
    split: str | None = None
    dataset: str | None = None
    size: str | None = None
    #: the options the run was scored with (scores/scores.json), None where it was not scored
    config: ScoreConfig | None = None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"{path}: cannot read it as JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{path}: expected a JSON object")
    return data


def recorded_score_config(scores: dict[str, Any]) -> ScoreConfig | None:
    """The :class:`ScoreConfig` a scores.json was written with (None where it does not record one)."""
    boot = scores.get("bootstrap")
    calibration = scores.get("calibration")
    if not isinstance(boot, dict) or not isinstance(calibration, dict) or "n_bins" not in scores:
        return None
    try:
        return ScoreConfig(
            n_bins=int(scores["n_bins"]),
            calibrators=tuple(str(c) for c in calibration if c != "raw"),
            n_resamples=int(boot["n_resamples"]),
            seed=int(boot["seed"]),
            bootstrap_unit=str(boot["unit"]),
            confidence=float(boot.get("confidence", 0.95)),
        )
    except (KeyError, TypeError, ValueError, InvalidInputError):
        return None


def run_scoring_inputs(run_dir: str | Path) -> RunScoringInputs:
    """The predictions, vocabulary, ground truth and scoring options of the run folder ``run_dir``."""
    run = Path(run_dir)
    if not is_run_folder(run):
        raise InvalidInputError(
            f"{run}: not a run folder of spbench evaluate (no {RUN_FILE}); pass a predictions file "
            "with --truth or --dataset instead"
        )
    record = _read_json(run / RUN_FILE)
    predictions = run / PREDICTIONS_FILE
    if not predictions.is_file():
        raise InvalidInputError(
            f"{run}: the run did not finish (no {PREDICTIONS_FILE}); run the same evaluate command again to resume it"
        )
    vocabulary_file = run / "vocabulary.json"
    vocabulary = str(vocabulary_file) if vocabulary_file.is_file() else str(record.get("vocabulary") or "v1")
    scores_file = run / "scores" / "scores.json"
    config = recorded_score_config(_read_json(scores_file)) if scores_file.is_file() else None
    source = record.get("dataset") or {}
    split_file, split_truth = run / "split" / "split.json", run / "split" / "truth.csv"
    if split_file.is_file() and split_truth.is_file():
        return RunScoringInputs(predictions, vocabulary, truth=split_truth, split=str(split_file), config=config)
    if isinstance(source, dict) and source.get("dataset") and source.get("split") and source.get("size"):
        return RunScoringInputs(
            predictions,
            vocabulary,
            dataset=str(source["dataset"]),
            split=str(source["split"]),
            size=str(source["size"]),
            config=config,
        )
    if (run / "truth.csv").is_file():
        return RunScoringInputs(predictions, vocabulary, truth=run / "truth.csv", config=config)
    raise InvalidInputError(
        f"{run}: the run carries no ground truth (no split/truth.csv, no dataset in {RUN_FILE}, no truth.csv); "
        "score its predictions with --truth FILE"
    )
