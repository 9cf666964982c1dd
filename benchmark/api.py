"""The library API: the four jobs of spbench as functions with typed configs and typed results.

>>> import benchmark as sp
>>> result = sp.score_files("edge.parquet", truth="truth.csv", config=sp.ScoreConfig(n_resamples=200))
>>> result.summary["semantic_projection_accuracy"]["estimate"]

- :func:`score_files`  score a predictions file (optionally with a cloud model: the HGN analysis);
- :func:`evaluate`     run a model plugin on a dataset's frozen split (or a samples table), then score it;
- :func:`analyse_hgn`  the HGN routing / UUI analysis of a scored edge model and a cloud model;
- :func:`build_leaderboard`  the static site from a folder of submissions.

Every option has its default in :mod:`benchmark.config`.  Functions write
files only where asked (``out=``; :func:`evaluate` always needs its run
folder).  The CLI, :mod:`benchmark.pipeline` and ``spbench demo`` are thin
shells over these functions; none of them calls another command.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark import datasets
from benchmark.config import HgnConfig, LeaderboardConfig, RunConfig, ScoreConfig
from benchmark.errors import InvalidInputError
from benchmark.hgn.analysis import align_cloud, prepare_hgn, run_hgn
from benchmark.hgn.latency import LatencyModel
from benchmark.hgn.result import HgnResult
from benchmark.io import prepare_output_dir, recording
from benchmark.predictions import Predictions, read_predictions
from benchmark.reports.scores import previous_outputs, remove_stale, write_score_outputs
from benchmark.run import RunResult
from benchmark.run import evaluate as run_model
from benchmark.scoring import ScoreResult, score
from benchmark.truth import GroundTruth, load_truth
from benchmark.vocabulary import Vocabulary, load_vocabulary
from leaderboard.build import BuildResult, build_site

__all__ = [
    "HgnConfig",
    "HgnResult",
    "LeaderboardConfig",
    "Run",
    "RunConfig",
    "ScoreConfig",
    "ScoreResult",
    "analyse_hgn",
    "build_leaderboard",
    "evaluate",
    "score_files",
    "score_run",
]

PathLike = str | Path
VocabularyLike = str | Path | Vocabulary

#: The dataset ``evaluate`` uses when given neither samples nor a dataset.
DEFAULT_DATASET = "graspsynth-v1"
#: The frozen split used with a dataset when none is named.
DEFAULT_SPLIT = "seed0"


def _vocabulary(vocabulary: VocabularyLike) -> Vocabulary:
    return vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)


def _hgn_config(hgn: HgnConfig | None, config: ScoreConfig) -> HgnConfig:
    """The HGN options: as given, else the defaults with the scoring run's bootstrap."""
    if hgn is not None:
        return hgn
    return HgnConfig(n_resamples=config.n_resamples, seed=config.seed, bootstrap_unit=config.bootstrap_unit)


# ------------------------------------------------------------------------------------------ scoring
def score_files(
    predictions: PathLike,
    *,
    truth: PathLike | None = None,
    dataset: str | None = None,
    split: str | None = None,
    size: str = "small",
    vocabulary: VocabularyLike = "v1",
    config: ScoreConfig = ScoreConfig(),
    cloud: PathLike | None = None,
    latency: PathLike | LatencyModel | None = None,
    hgn: HgnConfig | None = None,
    out: PathLike | None = None,
    force: bool = False,
    figures: bool = True,
) -> ScoreResult:
    """Score a predictions file (CSV/Parquet) against ground truth; what ``spbench score`` does.

    Ground truth: a ``truth`` table (with ``split``: the frozen split file it
    was cut from, checked row by row and hashed), or a ``dataset`` with its
    frozen ``split`` (default ``seed0``) and ``size``.  With ``cloud``, the
    HGN routing analysis runs too (``latency``: a profile YAML, a built-in
    profile name, a :class:`LatencyModel`, or None / ``"measured"``;
    ``hgn``: its options, default: :class:`HgnConfig` with ``config``'s
    bootstrap).  With ``out``, scores.json, tables, calibrators, figures and
    (with ``cloud``) the HGN report are written there (``force``: replace an
    earlier run's files); without, nothing is written.  Every input is
    validated before anything is written.
    """
    vocab = _vocabulary(vocabulary)
    if latency is not None and cloud is None:
        raise InvalidInputError("--latency needs --cloud CLOUD_PREDICTIONS")
    truth_table, split_info = load_truth(
        truth, dataset, split if split is not None else DEFAULT_SPLIT, size, vocab, truth_split=split is not None
    )
    preds = read_predictions(predictions, vocab)
    cloud_preds = read_predictions(cloud, vocab) if cloud is not None else None
    if out is None:
        return _score(
            predictions, preds, truth_table, split_info, cloud, cloud_preds, vocab, config, latency, hgn, None, figures
        )
    created = not Path(out).exists()
    out_dir = prepare_output_dir(out, force=force)  # checked before minutes of scoring, not after
    try:
        return _score(
            predictions,
            preds,
            truth_table,
            split_info,
            cloud,
            cloud_preds,
            vocab,
            config,
            latency,
            hgn,
            out_dir,
            figures,
        )
    except BaseException:
        if created and out_dir.is_dir() and not any(out_dir.iterdir()):
            out_dir.rmdir()  # nothing was written: leave no empty folder behind
        raise


def _score(
    predictions: PathLike,
    preds: Predictions,
    truth: GroundTruth,
    split_info: dict[str, Any] | None,
    cloud: PathLike | None,
    cloud_preds: Predictions | None,
    vocab: Vocabulary,
    config: ScoreConfig,
    latency: PathLike | LatencyModel | None,
    hgn: HgnConfig | None,
    out: Path | None,
    figures: bool,
) -> ScoreResult:
    result = score(preds, truth, vocab, config, source=str(predictions))
    result.summary["predictions"] = str(predictions)
    if split_info:
        result.summary["split"] = split_info
    hgn_config = _hgn_config(hgn, config)
    hgn_inputs = None
    if cloud_preds is not None:
        hgn_inputs = _hgn_inputs(
            result,
            cloud_preds,
            latency,
            hgn_config,
            source=str(cloud),
            edge_path=Path(predictions),
            cloud_path=Path(str(cloud)),
            known_ids=truth.sample_ids,
        )
    if out is None:
        if hgn_inputs is not None:
            result.hgn = run_hgn(None, result, *hgn_inputs, vocab, config=hgn_config)
            result.summary["hgn"] = result.hgn.summary
        return result
    previous = previous_outputs(out)
    with recording(out) as record:
        if hgn_inputs is not None:
            result.hgn = run_hgn(out, result, *hgn_inputs, vocab, config=hgn_config, make_figures=figures)
            result.summary["hgn"] = result.hgn.summary
        write_score_outputs(out, result, vocab, make_figures=figures, record=record)
    removed, kept = remove_stale(out, previous, record.files)
    result.out, result.removed, result.kept = out, tuple(removed), tuple(kept)
    return result


def _hgn_inputs(
    result: ScoreResult,
    cloud: Predictions,
    latency: PathLike | LatencyModel | None,
    config: HgnConfig,
    *,
    source: str,
    edge_path: Path | None = None,
    cloud_path: Path | None = None,
    known_ids: np.ndarray | None = None,
) -> tuple[Predictions, LatencyModel]:
    if isinstance(latency, LatencyModel):
        return align_cloud(cloud, result.truth.sample_ids, source=source, known_ids=known_ids), latency
    aligned, model = prepare_hgn(
        result,
        cloud,
        latency=None if latency is None else str(latency),
        config=config,
        source=source,
        edge_path=edge_path,
        cloud_path=cloud_path,
        known_ids=known_ids,
    )
    return aligned, model


def score_run(
    run_dir: PathLike,
    *,
    truth: PathLike | None = None,
    source: Mapping[str, Any] | None = None,
    vocabulary: VocabularyLike = "v1",
    config: ScoreConfig = ScoreConfig(),
    split: PathLike | None = None,
    figures: bool = True,
) -> ScoreResult | None:
    """Score a finished run folder into ``run_dir/scores`` (replacing earlier scores).

    Ground truth: ``truth``, else the dataset and split named in ``source``
    (run.json's ``dataset`` record), else ``run_dir/truth.csv`` (``split``:
    the frozen split it was cut from).  Returns None when there is no ground
    truth (samples without labels).
    """
    run = Path(run_dir)
    predictions = run / "predictions.parquet"
    info = dict(source or {})
    truth_path = Path(truth) if truth is not None else run / "truth.csv"
    out = run / "scores"
    if truth is None and info.get("dataset"):
        return score_files(
            predictions,
            dataset=info["dataset"],
            split=str(info["split"]),
            size=str(info["size"]),
            vocabulary=vocabulary,
            config=config,
            out=out,
            force=True,
            figures=figures,
        )
    if truth_path.is_file():
        return score_files(
            predictions,
            truth=truth_path,
            split=None if split is None else str(split),
            vocabulary=vocabulary,
            config=config,
            out=out,
            force=True,
            figures=figures,
        )
    return None


# ---------------------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class Run:
    """A finished run: its folder, what the runner did and wrote, and its scores (None: not scored)."""

    out: Path
    run: RunResult
    scores: ScoreResult | None
    #: where the samples came from (recorded in run.json under ``dataset``)
    source: Mapping[str, Any]


@contextmanager
def quiet_model_process(quiet: bool) -> Iterator[None]:
    """With ``quiet``: ``SPBENCH_QUIET=1`` and ``TQDM_DISABLE=1`` in the environment the model
    process inherits (its own and its libraries' progress bars stay silent); restored after."""
    if not quiet:
        yield
        return
    saved = {k: os.environ.get(k) for k in ("SPBENCH_QUIET", "TQDM_DISABLE")}
    os.environ.update({"SPBENCH_QUIET": "1", "TQDM_DISABLE": "1"})
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def load_dataset_samples(
    dataset: str = DEFAULT_DATASET,
    split: str = DEFAULT_SPLIT,
    size: str = "small",
    *,
    generate: bool = True,
    appearance: str = "fixed",
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The samples table of a built-in dataset's frozen split and its provenance record
    (``appearance="random"``: GraspSynth's control variant, recorded in the record)."""
    loaded = datasets.load_split_samples(dataset, split, size, generate=generate, appearance=appearance)
    info = {"dataset": dataset, "split": split, "size": size, "split_hash": loaded.provenance.hash}
    if appearance != "fixed":  # recorded only for the control, so fixed runs keep their fingerprints
        info["appearance"] = appearance
    return loaded.samples, info


def evaluate(
    model: str,
    samples: pd.DataFrame | None = None,
    *,
    out: PathLike,
    dataset: str | None = None,
    split: str = DEFAULT_SPLIT,
    size: str = "small",
    source: Mapping[str, Any] | None = None,
    config: RunConfig = RunConfig(),
    options: Mapping[str, Any] | None = None,
    vocabulary: VocabularyLike = "v1",
    shard: tuple[int, int] | None = None,
    force: bool = False,
    score: ScoreConfig | None = ScoreConfig(),
    truth: PathLike | None = None,
    figures: bool = True,
    generate: bool = True,
    appearance: str = "fixed",
) -> Run:
    """Run the model plugin ``model`` and, unless ``score`` is None, score the run.

    ``model``: a registered name, ``"module:Class"`` or ``"path/file.py:Class"``;
    ``options``: its constructor arguments.  The samples: a ``samples`` table
    (``source``: its provenance for run.json), else ``dataset``'s frozen
    ``split`` of ``size`` (default GraspSynth v1, rendered if missing unless
    ``generate`` is False; ``appearance="random"``: the control variant).
    Writes the run folder ``out`` (resumed when run again; ``force`` starts
    over, removing only the files spbench listed in ``out/.spbench-files.json``:
    ``Run.run.kept`` and ``force_note`` name the others) and, when scored, ``out/scores``.  A shard
    run (``shard=(i, n)``) is not scored.
    """
    vocab = _vocabulary(vocabulary)
    if samples is None:
        samples, info = load_dataset_samples(
            dataset or DEFAULT_DATASET, split, size, generate=generate, appearance=appearance
        )
    elif dataset is not None:
        raise InvalidInputError("pass either samples or a dataset, not both")
    else:
        info = dict(source or {})
    with quiet_model_process(not config.progress):
        result = run_model(
            model,
            samples,
            out,
            vocabulary=vocab,
            splits=config.splits,
            batch_size=config.batch_size,
            timeout=config.timeout,
            load_timeout=config.load_timeout,
            fit_timeout=config.fit_timeout,
            allow_network=config.allow_network,
            shard=shard,
            force=force,
            model_kwargs=dict(options or {}),
            seed=config.seed,
            fit=config.fit,
            latency_samples=config.latency_samples,
            latency_threads=config.latency_threads,
            split_hash=info.get("split_hash"),
            dataset=info,
            progress=config.progress,
            image_cache=config.image_cache,
        )
    scores = None
    if score is not None and shard is None:
        scores = score_run(out, truth=truth, source=info, vocabulary=vocab, config=score, figures=figures)
    return Run(out=Path(out), run=result, scores=scores, source=info)


# ------------------------------------------------------------------------------------------------ HGN
def analyse_hgn(
    edge: ScoreResult,
    cloud: Predictions | PathLike,
    latency: PathLike | LatencyModel | None = None,
    config: HgnConfig = HgnConfig(),
    *,
    out: PathLike | None = None,
    force: bool = False,
    figures: bool = True,
) -> HgnResult:
    """The HGN routing / UUI analysis (PROTOCOL §5-§7) of a scored edge model and a cloud model.

    ``edge``: a :func:`score_files` result (its calibrated probabilities are
    routed); ``cloud``: the cloud model's predictions (or their file), covering
    the same scored samples; ``latency``: a :class:`LatencyModel`, a profile
    YAML or built-in profile name, or None / ``"measured"`` (latency columns,
    else the runs' latency.json).  With ``out``, routing.csv, uui.csv,
    pareto.csv, figures and report.md are written there (``force``: over an
    earlier analysis).
    """
    vocab = edge.vocabulary
    if vocab is None:
        raise InvalidInputError("analyse_hgn: the edge scores carry no vocabulary; score them with score_files")
    cloud_path = None
    if not isinstance(cloud, Predictions):
        cloud_path = Path(cloud)
        cloud = read_predictions(cloud_path, vocab)
    edge_file = edge.summary.get("predictions")
    inputs = _hgn_inputs(
        edge,
        cloud,
        latency,
        config,
        source=str(cloud_path or "cloud predictions"),
        edge_path=Path(edge_file) if edge_file else None,
        cloud_path=cloud_path,
        known_ids=edge.truth.sample_ids if edge.truth_ids is None else edge.truth_ids,
    )
    if out is None:
        return run_hgn(None, edge, *inputs, vocab, config=config)
    return run_hgn(Path(out), edge, *inputs, vocab, config=config, make_figures=figures, force=force)


# ---------------------------------------------------------------------------------------- leaderboard
def build_leaderboard(
    submissions: PathLike, out: PathLike, config: LeaderboardConfig = LeaderboardConfig()
) -> BuildResult:
    """Validate the submissions under ``submissions`` and build the static site into ``out``.

    Refuses a non-empty ``out`` unless ``config.force`` (which replaces only
    a folder an earlier build made); nothing is written if any submission is
    invalid.
    """
    return build_site(submissions, out, force=config.force, splits_dir=config.splits_dir, jobs=config.jobs)
