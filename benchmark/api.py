"""The library API: what each spbench command does, as one function with a typed config and a typed result.

>>> import spbench as sp
>>> result = sp.score_files("edge.parquet", truth="truth.csv", config=sp.ScoreConfig(n_resamples=200))
>>> result.summary["semantic_projection_accuracy"]["estimate"]

- :func:`score_files`  score a predictions file (optionally with a cloud model: the HGN analysis); ``spbench score``;
- :func:`evaluate`     run a model plugin on a dataset's frozen split, a real-data manifest, a samples table
  or an HF export (:class:`DataConfig`), then score it; ``spbench evaluate``;
- :func:`merge_runs`   join shard runs into one run and score it; ``spbench merge``;
- :func:`analyse_hgn`  the HGN routing / UUI analysis of a scored edge model and a cloud model;
- :func:`compare_files`  the paired comparison of two models' predictions on the same samples; ``spbench compare``;
- :func:`aggregate`    one model's scores over split seeds as mean ± std; ``spbench aggregate``;
- :func:`make_submission`, :func:`validate_submissions`, :func:`compute_hgn_pairs`, :func:`build_leaderboard`
  a leaderboard entry from runs, the checks of entries, the HGN pairs, the static site;
  ``spbench submit``, ``spbench leaderboard validate | pairs | build``;
- :func:`load_run`, :func:`load_leaderboard`  a run folder and a built site read back (pandas), as
  :meth:`ScoreResult.to_frame` gives scores.

Every option has its default in :mod:`spbench.config`.  Functions write
files only where asked (``out=``; :func:`evaluate` always needs its run
folder) and replace earlier results only with ``overwrite=True`` (``force``
is its deprecated old name).  The CLI (which only parses and prints), :mod:`spbench.jobs.pipeline` and
``spbench demo`` are thin shells over these functions; none of them calls another command.

Safe in scripts and notebooks: the processes spbench starts (the model
process, GraspSynth's rendering pool, the re-scoring workers) never import
the caller's ``__main__`` again (:mod:`spbench.system.spawn`), so a script needs no
``if __name__ == "__main__":`` guard; and errors raised inside these functions
name their keywords (``overwrite=True``, ``out``), not the command's flags
(:mod:`spbench.wording`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spbench.config import (
    DEFAULT_DATASET,
    DEFAULT_SITE,
    DEFAULT_SIZE,
    DEFAULT_SPLIT,
    DEFAULT_SUBMISSIONS,
    DEFAULT_VOCABULARY,
    DataConfig,
    HgnConfig,
    LeaderboardConfig,
    RunConfig,
    ScoreConfig,
)
from spbench.data import datasets
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.hgn.analysis import align_cloud, prepare_hgn, run_hgn
from spbench.hgn.analysis import parse_penalties as parse_penalties
from spbench.hgn.latency import LatencyModel
from spbench.hgn.result import HgnResult
from spbench.io import prepare_output_dir, recording, write_json_atomic, write_table_atomic
from spbench.leaderboard.build import BuildResult, build_site
from spbench.leaderboard.pairs import DEFAULT_LATENCY as DEFAULT_PAIRS_LATENCY
from spbench.leaderboard.pairs import compute_pairs
from spbench.run import RunResult as RunResult
from spbench.run import evaluate as run_model
from spbench.run import merge_shards
from spbench.run import parse_shard as parse_shard
from spbench.run.check import DEFAULT_CHECK_IMAGES
from spbench.run.files import RunFiles
from spbench.scoring import metrics
from spbench.scoring.aggregate import HEADLINE as HEADLINE
from spbench.scoring.aggregate import aggregate_scores
from spbench.scoring.compare import compare as compare_predictions
from spbench.scoring.report import previous_outputs, remove_stale, write_score_outputs
from spbench.scoring.report import summary_text as summary_text
from spbench.scoring.score import ScoreResult, score, scores_frame
from spbench.submission import ledger as ledgers
from spbench.submission.checks import Progress, Refused, Submission, check_submissions, load_submissions
from spbench.submission.checks import submission_folders as _submission_folders
from spbench.submission.make import DEFAULT_MAX_PREDICTIONS_MB
from spbench.submission.make import make_submission as _make_submission
from spbench.submission.meta import SUBMISSION_FILE
from spbench.tables.predictions import PREDICTIONS_FILE, Predictions, read_predictions
from spbench.tables.run_folder import is_run_folder as is_run_folder
from spbench.tables.run_folder import run_scoring_inputs
from spbench.tables.samples import RunSamples, load_samples, run_vocabulary_argument, write_run_truth
from spbench.tables.truth import GroundTruth, load_truth, truth_caveats
from spbench.vocabulary import Vocabulary, load_vocabulary
from spbench.wording import option, python_wording

__all__ = [
    "Aggregate",
    "Comparison",
    "DataConfig",
    "HgnConfig",
    "HgnResult",
    "LeaderboardConfig",
    "MergedRun",
    "Run",
    "RunConfig",
    "RunFolder",
    "ScoreConfig",
    "ScoreResult",
    "Validation",
    "aggregate",
    "analyse_hgn",
    "build_leaderboard",
    "compare_files",
    "compute_hgn_pairs",
    "evaluate",
    "load_leaderboard",
    "load_run",
    "make_submission",
    "merge_runs",
    "score_files",
    "score_run",
    "score_run_folder",
    "validate_submissions",
    "score_merged_run",
    "check_model",
    "list_models",
    "new_plugin",
    "make_seal",
    "reproduce_submission",
]
# Also imported from here by the command line (``X as X`` above; not in __all__): summary_text (the terminal
# summary of scores), parse_penalties (--penalties), parse_shard (--shard i/n), HEADLINE (aggregate's numbers),
# RunResult (what the runner did).

PathLike = str | Path
VocabularyLike = str | Path | Vocabulary


def _vocabulary(vocabulary: VocabularyLike) -> Vocabulary:
    return vocabulary if isinstance(vocabulary, Vocabulary) else load_vocabulary(vocabulary)


def _overwrite(overwrite: bool, force: bool | None, function: str) -> bool:
    """``overwrite``, or the deprecated ``force`` where a caller still passes it (with a DeprecationWarning)."""
    if force is None:
        return overwrite
    # stacklevel: this helper, the API function, its python_wording wrapper, then the caller's line
    warnings.warn(f"{function}(force=...) is deprecated; use overwrite=...", DeprecationWarning, stacklevel=4)
    return overwrite or force


def _hgn_config(hgn: HgnConfig | None, config: ScoreConfig) -> HgnConfig:
    """The HGN options: as given, else the defaults with the scoring run's bootstrap."""
    if hgn is not None:
        return hgn
    return HgnConfig(n_resamples=config.n_resamples, seed=config.seed, bootstrap_unit=config.bootstrap_unit)


# ------------------------------------------------------------------------------------------ scoring
@python_wording
def score_files(
    predictions: PathLike,
    *,
    truth: PathLike | None = None,
    dataset: str | None = None,
    split: str | None = None,
    size: str = DEFAULT_SIZE,
    vocabulary: VocabularyLike = DEFAULT_VOCABULARY,
    config: ScoreConfig = ScoreConfig(),
    cloud: PathLike | None = None,
    latency: PathLike | LatencyModel | None = None,
    hgn: HgnConfig | None = None,
    out: PathLike | None = None,
    overwrite: bool = False,
    figures: bool = True,
    force: bool | None = None,
) -> ScoreResult:
    """Score a predictions file (CSV/Parquet) against ground truth; what ``spbench score`` does.

    Ground truth: a ``truth`` table (with ``split``: the frozen split file it
    was cut from, checked row by row and hashed), or a ``dataset`` with its
    frozen ``split`` (default ``seed0``) and ``size``.  With ``cloud``, the
    HGN routing analysis runs too (``latency``: a profile YAML, a built-in
    profile name, a :class:`LatencyModel`, or None / ``"measured"``;
    ``hgn``: its options, default: :class:`HgnConfig` with ``config``'s
    bootstrap).  With ``out``, scores.json, tables, calibrators, figures and
    (with ``cloud``) the HGN report are written there (``overwrite``: replace an
    earlier run's files; ``force``: its deprecated old name); without, nothing is written.
    Every input is validated before anything is written.
    """
    overwrite = _overwrite(overwrite, force, "score_files")
    vocab = _vocabulary(vocabulary)
    if latency is not None and cloud is None:
        raise InvalidInputError(f"{option('latency')} needs {option('cloud')}")
    truth_table, split_info = load_truth(
        truth, dataset, split if split is not None else DEFAULT_SPLIT, size, vocab, truth_split=split is not None
    )
    caveats = tuple(truth_caveats(truth_table, split_info)) if truth is not None else ()
    preds = read_predictions(predictions, vocab)
    cloud_preds = read_predictions(cloud, vocab) if cloud is not None else None
    if out is None:
        result = _score(
            predictions, preds, truth_table, split_info, cloud, cloud_preds, vocab, config, latency, hgn, None, figures
        )
        result.caveats = caveats
        return result
    created = not Path(out).exists()
    out_dir = prepare_output_dir(out, force=overwrite)  # checked before minutes of scoring, not after
    try:
        result = _score(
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
        result.caveats = caveats
        return result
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


@python_wording
def score_run(
    run_dir: PathLike,
    *,
    truth: PathLike | None = None,
    source: Mapping[str, Any] | None = None,
    vocabulary: VocabularyLike = DEFAULT_VOCABULARY,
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
            overwrite=True,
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
            overwrite=True,
            figures=figures,
        )
    return None


@python_wording
def score_run_folder(
    run_dir: PathLike,
    *,
    cloud: PathLike | None = None,
    config: ScoreConfig | None = None,
    latency: PathLike | LatencyModel | None = None,
    hgn: HgnConfig | None = None,
    out: PathLike | None = None,
    overwrite: bool = False,
    figures: bool = True,
) -> ScoreResult:
    """Score the run folder ``run_dir`` of :func:`evaluate` again, the way evaluate scored it; ``spbench score RUN``.

    The run carries its ground truth (a manifest run's ``split/truth.csv`` with ``split/split.json``,
    or the dataset and frozen split named in run.json), its vocabulary (``vocabulary.json``, else
    run.json's name) and, where it was scored, the options it was scored with (``scores/scores.json``):
    ``config`` None uses those (else :class:`ScoreConfig`'s defaults), so the scores.json written is
    byte-identical to evaluate's.  ``cloud``: a cloud model's run folder (or predictions file) for the
    HGN analysis, with the runs' measured latencies unless ``latency`` says otherwise.  ``out``:
    default ``run_dir/scores`` (``overwrite=True`` to replace the scores there).
    """
    inputs = run_scoring_inputs(run_dir)
    effective = config or inputs.config or ScoreConfig()
    if hgn is not None and config is None:  # the HGN bootstrap follows the run's recorded one
        hgn = dataclasses.replace(
            hgn, n_resamples=effective.n_resamples, seed=effective.seed, bootstrap_unit=effective.bootstrap_unit
        )
    cloud_predictions: PathLike | None = cloud
    if cloud is not None and Path(cloud).is_dir():
        cloud_predictions = run_scoring_inputs(cloud).predictions
    return score_files(
        inputs.predictions,
        truth=inputs.truth,
        dataset=inputs.dataset,
        split=inputs.split,
        size=inputs.size or DEFAULT_SIZE,
        vocabulary=inputs.vocabulary,
        config=effective,
        cloud=cloud_predictions,
        latency=latency,
        hgn=hgn,
        out=Path(run_dir) / "scores" if out is None else out,
        overwrite=overwrite,
        figures=figures,
    )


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


@python_wording
def load_dataset_samples(
    dataset: str = DEFAULT_DATASET,
    split: str = DEFAULT_SPLIT,
    size: str = DEFAULT_SIZE,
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


@python_wording
def evaluate(
    model: str,
    samples: pd.DataFrame | None = None,
    *,
    out: PathLike,
    data: DataConfig | None = None,
    dataset: str | None = None,
    split: str = DEFAULT_SPLIT,
    size: str = DEFAULT_SIZE,
    source: Mapping[str, Any] | None = None,
    config: RunConfig = RunConfig(),
    options: Mapping[str, Any] | None = None,
    vocabulary: VocabularyLike | None = None,
    shard: tuple[int, int] | None = None,
    overwrite: bool = False,
    score: ScoreConfig | None = ScoreConfig(),
    truth: PathLike | None = None,
    figures: bool = True,
    generate: bool = True,
    appearance: str = "fixed",
    on_predicted: Callable[[RunResult], None] | None = None,
    force: bool | None = None,
) -> Run:
    """Run the model plugin ``model`` and, unless ``score`` is None, score the run.

    ``model``: a registered name, ``"module:Class"`` or ``"path/file.py:Class"``;
    ``options``: its constructor arguments.  The samples: a ``samples`` table
    (``source``: its provenance for run.json), else ``data`` (a :class:`DataConfig`: a built-in
    dataset, a real-data manifest with its mapping and split, a samples file or an HF export;
    what ``spbench evaluate`` passes), else ``dataset``'s frozen ``split`` of ``size`` (default
    GraspSynth v1, rendered if missing unless ``generate`` is False; ``appearance="random"``: the
    control variant).  ``vocabulary``: the run's (None: a manifest mapping file's, else v1).
    Writes the run folder ``out`` (resumed when run again; ``overwrite=True`` starts
    over, removing only the files spbench listed in ``out/.spbench-files.json``:
    ``Run.run.kept`` and ``force_note`` name the others; ``force``: the deprecated old name of
    ``overwrite``) and, when scored, ``out/scores`` (a manifest run also writes its split and
    truth under ``out/split``; a vocabulary that is not built in goes to ``out/vocabulary.json``).
    A shard run (``shard=(i, n)``) is not scored; a run whose samples carry no labels and
    that has no ``truth`` neither (``Run.scores`` None).  ``on_predicted(run_result)`` is called
    between the model run and the scoring.  :func:`load_run` reads the folder back.
    """
    overwrite = _overwrite(overwrite, force, "evaluate")
    if samples is not None:
        if dataset is not None or data is not None:
            raise InvalidInputError("pass either samples or a dataset, not both")
        loaded = RunSamples(samples, dict(source or {}))
    elif data is not None:
        if dataset is not None:
            raise InvalidInputError("pass either data or a dataset, not both")
        loaded = load_samples(data, vocabulary)
    else:
        frame, info = load_dataset_samples(
            dataset or DEFAULT_DATASET, split, size, generate=generate, appearance=appearance
        )
        loaded = RunSamples(frame, info)
    vocab = loaded.vocabulary or _vocabulary(vocabulary if vocabulary is not None else DEFAULT_VOCABULARY)
    info = loaded.source
    with quiet_model_process(not config.progress):
        result = run_model(
            model,
            loaded.samples,
            out,
            vocabulary=vocab,
            shard=shard,
            force=overwrite,
            model_kwargs=dict(options or {}),
            split_hash=info.get("split_hash"),
            dataset=info,
            **dataclasses.asdict(config),  # RunConfig's fields are the runner's keywords
        )
    if on_predicted is not None:
        on_predicted(result)
    scores = None
    if score is not None and shard is None:
        scores = _score_new_run(Path(out), loaded, vocab, truth, score, figures)
    return Run(out=Path(out), run=result, scores=scores, source=info)


def _score_new_run(
    out: Path, loaded: RunSamples, vocab: Vocabulary, truth: PathLike | None, config: ScoreConfig, figures: bool
) -> ScoreResult | None:
    """Score a run :func:`evaluate` just made: a manifest run's split and truth are written first."""
    split_path = None
    if truth is None and loaded.split is not None:
        split_path, truth = write_run_truth(out, loaded.samples, loaded.split)
    vocabulary = run_vocabulary_argument(out, vocab)
    if vocabulary == str(out / "vocabulary.json"):  # written into the run folder
        RunFiles(out).add(["vocabulary.json"])
    return score_run(
        out, truth=truth, source=loaded.source, vocabulary=vocabulary, config=config, split=split_path, figures=figures
    )


@dataclass(frozen=True)
class MergedRun:
    """Shard runs joined into one run folder (:func:`merge_runs`, ``spbench merge``)."""

    out: Path
    #: the merged predictions.parquet
    predictions: Path
    #: the scores (None: not asked for, or no ground truth)
    scores: ScoreResult | None


@python_wording
def merge_runs(
    shards: Sequence[PathLike],
    out: PathLike,
    *,
    vocabulary: VocabularyLike = DEFAULT_VOCABULARY,
    overwrite: bool = False,
    score: ScoreConfig | None = ScoreConfig(),
    truth: PathLike | None = None,
    figures: bool = True,
    on_merged: Callable[[Path], None] | None = None,
) -> MergedRun:
    """Join the shard runs ``shards`` (``evaluate(shard=(i, n))``) into the run folder ``out`` and,
    unless ``score`` is None, score it (``truth``, else the dataset named in the shards' run.json,
    else the merged truth.csv).  Checks that every shard 0..n-1 is present once, that they come from
    the same model and split, and that every sample appears exactly once.  ``on_merged(predictions)``
    is called between the merge and the scoring."""
    vocab = _vocabulary(vocabulary)
    path = merge_shards([Path(p) for p in shards], out, vocabulary=vocab, force=overwrite)
    if on_merged is not None:
        on_merged(path)
    scores = None
    if score is not None:
        scores = score_merged_run(out, score, truth=truth, vocabulary=vocabulary, figures=figures)
    return MergedRun(out=Path(out), predictions=path, scores=scores)


@python_wording
def score_merged_run(
    out: PathLike,
    config: ScoreConfig = ScoreConfig(),
    *,
    truth: PathLike | None = None,
    vocabulary: VocabularyLike = DEFAULT_VOCABULARY,
    figures: bool = True,
) -> ScoreResult | None:
    """Score a run folder that merged shards, with the dataset record of its run.json."""
    run = json.loads((Path(out) / "run.json").read_text())
    return score_run(
        out, truth=truth, source=run.get("dataset") or {}, vocabulary=vocabulary, config=config, figures=figures
    )


# ------------------------------------------------------------------------------------------------ HGN
@python_wording
def analyse_hgn(
    edge: ScoreResult,
    cloud: Predictions | PathLike,
    latency: PathLike | LatencyModel | None = None,
    config: HgnConfig = HgnConfig(),
    *,
    out: PathLike | None = None,
    overwrite: bool = False,
    figures: bool = True,
    force: bool | None = None,
) -> HgnResult:
    """The HGN routing / UUI analysis (docs/protocol.md §5-§7) of a scored edge model and a cloud model.

    ``edge``: a :func:`score_files` result (its calibrated probabilities are
    routed); ``cloud``: the cloud model's predictions (or their file), covering
    the same scored samples; ``latency``: a :class:`LatencyModel`, a profile
    YAML or built-in profile name, or None / ``"measured"`` (latency columns,
    else the runs' latency.json).  With ``out``, routing.csv, uui.csv,
    pareto.csv, figures and report.md are written there (``overwrite``: over an
    earlier analysis; ``force``: its deprecated old name).
    """
    overwrite = _overwrite(overwrite, force, "analyse_hgn")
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
    return run_hgn(Path(out), edge, *inputs, vocab, config=config, make_figures=figures, force=overwrite)


# ---------------------------------------------------------------------------------------- leaderboard
@python_wording
def build_leaderboard(
    submissions: PathLike = DEFAULT_SUBMISSIONS,
    out: PathLike = DEFAULT_SITE,
    config: LeaderboardConfig = LeaderboardConfig(),
    *,
    progress: Progress | None = None,
) -> BuildResult:
    """Validate the submissions under ``submissions`` and build the static site into ``out``.

    Refuses a non-empty ``out`` unless ``config.overwrite`` (which replaces only
    a folder an earlier build made); nothing is written if any submission is
    invalid, unless ``config.exclude_invalid`` (the refused entries are then listed
    on the index).  ``progress(done, total, what)`` as work advances.
    :func:`load_leaderboard` reads the site's table back.
    """
    return build_site(
        submissions,
        out,
        force=config.overwrite,
        splits_dir=config.splits_dir,
        jobs=config.jobs,
        exclude_invalid=config.exclude_invalid,
        ledger=config.ledger,
        progress=progress,
        repository_url=config.repository_url,
    )


@python_wording
def make_submission(
    runs: Sequence[PathLike],
    out_root: PathLike = DEFAULT_SUBMISSIONS,
    *,
    authors: Sequence[str],
    licence: str | None,
    url: str | None = None,
    paper: str | None = None,
    description: str | None = None,
    name: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    date: Any = None,
    custom_split: bool = False,
    max_predictions_mb: float = DEFAULT_MAX_PREDICTIONS_MB,
    overwrite: bool = False,
    publish_truth: bool = False,
) -> Submission:
    """Make the leaderboard entry ``out_root/NAME`` from one run (or scores folder) per split seed;
    what ``spbench submit`` does.

    ``runs``: run folders of :func:`evaluate` (scores/scores.json, run.json, model.json) or scores
    folders of :func:`score_files`; ``overrides``: model metadata (version, parameters, roles,
    uses_focus_point, uses_depth, latency_source) where the runs carry none; ``date``: a
    ``datetime.date`` (None: today); predictions up to ``max_predictions_mb`` are copied (their
    SHA-256 is recorded either way).  Validated before anything is replaced (``overwrite``).
    ``publish_truth`` (with ``custom_split``): publish each run's split truth, for paired ranks and HGN pairs.
    """
    return _make_submission(
        [Path(r) for r in runs],
        out_root,
        authors=authors,
        licence=licence,
        url=url,
        paper=paper,
        description=description,
        name=name,
        overrides=dict(overrides) if overrides is not None else None,
        date=date,
        custom_split=custom_split,
        publish_truth=publish_truth,
        max_predictions_mb=max_predictions_mb,
        force=overwrite,
    )


@dataclass(frozen=True)
class Validation:
    """Submissions checked by :func:`validate_submissions` (``spbench leaderboard validate``)."""

    #: the valid ones, in order
    valid: tuple[Submission, ...]
    #: the refused ones, each with every problem found
    refused: tuple[Refused, ...]
    #: entry name -> "reproduced" or "self-reported" (the maintainer's ledger)
    status: Mapping[str, str]

    @property
    def problems(self) -> list[str]:
        """Every problem of every refused submission."""
        return [p for r in self.refused for p in r.problems]


@python_wording
def validate_submissions(
    paths: Sequence[PathLike] = (),
    *,
    jobs: int | None = None,
    ledger: PathLike | None = None,
    progress: Progress | None = None,
) -> Validation:
    """Check submissions: ``paths`` are submission folders or folders of them (none:
    ``submissions/``).  Every frozen-split entry is re-scored from its predictions and each field
    compared with its tolerance (docs/leaderboard.md); ``jobs`` processes re-score (None:
    $SPBENCH_JOBS, else the CPUs).  Raises nothing for an invalid entry: it is in ``refused``."""
    folders: list[str | Path] = []
    for p in [Path(p) for p in paths] or [DEFAULT_SUBMISSIONS]:
        folders += [p] if (p / SUBMISSION_FILE).is_file() else _submission_folders(p)
    subs, refused = check_submissions(folders, jobs=jobs, progress=progress)
    entries = ledgers.read_ledger(None if ledger is None else Path(ledger))
    status = {sub.name: ledgers.status(sub.path, sub.seeds, entries) for sub in subs}
    return Validation(valid=tuple(subs), refused=tuple(refused), status=status)


@python_wording
def compute_hgn_pairs(
    submissions: PathLike = DEFAULT_SUBMISSIONS,
    *,
    latency: str = DEFAULT_PAIRS_LATENCY,
    echo: Callable[[str], None] = print,
) -> list[Path]:
    """The HGN pairs of the submissions under ``submissions``: every edge entry × every cloud entry on
    the same frozen splits, from their published predictions (no model is run), written to
    ``submissions/.hgn-pairs/EDGE+CLOUD/pair.json``; ``latency``: the profile of the routing analysis.
    Returns the files written."""
    return compute_pairs(load_submissions(submissions), submissions, latency=latency, echo=echo)


#: The columns of :func:`load_leaderboard` whose empty cells are missing integers, not floats.
_INTEGER_COLUMNS = ("rank", "parameters", "total_parameters", "n_seeds")


@python_wording
def load_leaderboard(site: PathLike) -> pd.DataFrame:
    """The table of a built site (:func:`build_leaderboard`, ``spbench leaderboard build``) as a DataFrame.

    ``site``: the site folder (or its ``leaderboard.csv``).  The rows are the site's own,
    exactly as its index page shows them: one per (table, entry), in the site's order, with
    its ``rank`` (the paired-bootstrap ranks of docs/protocol.md §8 where every entry published its
    predictions, ``rank_rule`` says which rule ranked each table), ``difference_to_leader``
    with its interval, the accuracies, ECEs and latencies as fractions and milliseconds.
    Columns: those of leaderboard.csv (:func:`spbench.leaderboard.tables.table_records`).  The
    headline table is ``frame[frame["kind"] == "main"]``, one table: ``frame[frame["table"] == id]``.
    """
    path = Path(site)
    csv = path / "leaderboard.csv" if path.is_dir() else path
    if not csv.is_file():
        raise InvalidInputError(
            f"{path}: not a built leaderboard site (no leaderboard.csv); build one with "
            "sp.build_leaderboard(submissions, out)"
        )
    frame = pd.read_csv(csv, dtype={"seeds": str, "split_hashes": str})
    for column in _INTEGER_COLUMNS:
        if column in frame.columns:
            frame[column] = frame[column].astype("Int64")
    return frame


@dataclass(frozen=True)
class RunFolder:
    """A run folder of :func:`evaluate` (``spbench evaluate --out DIR``) read back by :func:`load_run`."""

    #: the folder
    out: Path
    #: predictions.parquet as written: ``sample_id``, one probability column per grasp type of the
    #: vocabulary (its order), and ``latency_ms``, ``features`` or ``flag_*`` columns where the model gave them
    predictions: pd.DataFrame
    #: run.json: the model's metadata, the dataset and split, settings, timings, isolation, environment
    metadata: Mapping[str, Any]
    #: the grasp vocabulary the run was scored with
    vocabulary: Vocabulary
    #: truth.csv (``sample_id, split, object_type, grasp_type``) where the run wrote one, else None
    truth: pd.DataFrame | None = None
    #: scores/scores.json where the run was scored, else None
    scores: Mapping[str, Any] | None = None
    #: latency.json (the batch-1 latency measurement) where it was measured, else None
    latency: Mapping[str, Any] | None = None

    @property
    def model(self) -> str:
        """The model's name (run.json ``model.name``), else its plugin spec."""
        model = self.metadata.get("model") or {}
        return str(model.get("name") or self.metadata.get("spec", ""))

    def scores_frame(self) -> pd.DataFrame:
        """The run's scores, one row per (calibrator, side): :meth:`ScoreResult.to_frame`'s columns."""
        if self.scores is None:
            raise InvalidInputError(
                f"{self.out}: the run was not scored (no scores/scores.json); score it with sp.score_run(out)"
            )
        return scores_frame(self.scores)

    def to_frame(self) -> pd.DataFrame:
        """One row per sample: the predictions, the truth's ``split, object_type, grasp_type`` where known,
        ``predicted`` (the grasp type of the highest probability; ties: the first, docs/protocol.md §3),
        ``confidence`` (that probability) and ``correct`` (None without truth)."""
        frame = self.predictions.copy()
        probs = frame[list(self.vocabulary.ids)].to_numpy(dtype=np.float64)
        predicted = metrics.predict(probs)
        frame["predicted"] = np.asarray(self.vocabulary.ids, dtype=object)[predicted]
        frame["confidence"] = probs[np.arange(len(probs)), predicted] if len(probs) else np.zeros(0)
        if self.truth is None:
            frame["correct"] = None
            return frame
        truth = self.truth[["sample_id", "split", "object_type", "grasp_type"]].astype({"sample_id": str})
        frame = frame.merge(truth, on="sample_id", how="left", validate="one_to_one")
        frame["correct"] = (frame["predicted"] == frame["grasp_type"]).where(frame["grasp_type"].notna())
        return frame


def _json_file(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"{path}: cannot read it as JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{path}: expected a JSON object")
    return data


@python_wording
def load_run(path: PathLike) -> RunFolder:
    """Read back the run folder ``path`` that :func:`evaluate` wrote: predictions, run.json, and the
    truth, scores and latency where present (:class:`RunFolder`; ``.to_frame()`` per sample,
    ``.scores_frame()`` per calibrator and side)."""
    out = Path(path)
    run_json = _json_file(out / "run.json")
    if run_json is None:
        raise InvalidInputError(
            f"{out}: not a run folder of sp.evaluate / spbench evaluate (no run.json)"
            + ("" if out.is_dir() else "; the folder does not exist")
        )
    predictions_path = out / PREDICTIONS_FILE
    if not predictions_path.is_file():
        raise InvalidInputError(
            f"{out}: the run did not finish (no {PREDICTIONS_FILE}); call evaluate again with the same "
            "arguments to resume it"
        )
    vocabulary_file = out / "vocabulary.json"
    recorded = str(run_json.get("vocabulary", DEFAULT_VOCABULARY))
    vocab = load_vocabulary(vocabulary_file if vocabulary_file.is_file() else recorded)
    predictions = pd.read_parquet(predictions_path)
    predictions["sample_id"] = predictions["sample_id"].astype(str)
    truth_path = out / "truth.csv"
    truth = pd.read_csv(truth_path, dtype={"sample_id": str}) if truth_path.is_file() else None
    return RunFolder(
        out=out,
        predictions=predictions,
        metadata=run_json,
        vocabulary=vocab,
        truth=truth,
        scores=_json_file(out / "scores" / "scores.json"),
        latency=_json_file(out / "latency.json"),
    )


# ---------------------------------------------------------------------------------------- comparison
@dataclass(frozen=True)
class Comparison:
    """The paired comparison of two models on the same samples (:func:`compare_files`, ``spbench compare``)."""

    #: what ``spbench compare --out FILE`` writes: the bootstrap, the models' names, and per scored
    #: split's accuracy both models' intervals and the paired interval of A − B
    summary: Mapping[str, Any]
    #: the two models' names, A first
    names: tuple[str, str]

    def to_frame(self) -> pd.DataFrame:
        """One row per accuracy (``conventional_accuracy``, seen; ``semantic_projection_accuracy``, unseen):
        columns ``metric``, ``side``, ``a``, ``a_low``, ``a_high``, ``b``, ``b_low``, ``b_high``,
        ``difference`` (A − B), ``difference_low``, ``difference_high`` (the paired bootstrap interval)
        and ``verdict`` (``"A better"`` / ``"B better"`` where the interval excludes 0, else
        ``"no clear difference"``)."""
        rows = []
        for metric, side in (("conventional_accuracy", "seen"), ("semantic_projection_accuracy", "unseen")):
            entry = self.summary.get(metric)
            if not entry:
                continue
            a, b, d = entry[self.names[0]], entry[self.names[1]], entry["difference"]
            verdict = "A better" if d["low"] > 0 else "B better" if d["high"] < 0 else "no clear difference"
            rows.append(
                {
                    "metric": metric,
                    "side": side,
                    **{f"a{s}": a[k] for s, k in (("", "estimate"), ("_low", "low"), ("_high", "high"))},
                    **{f"b{s}": b[k] for s, k in (("", "estimate"), ("_low", "low"), ("_high", "high"))},
                    **{f"difference{s}": d[k] for s, k in (("", "estimate"), ("_low", "low"), ("_high", "high"))},
                    "verdict": verdict,
                }
            )
        return pd.DataFrame.from_records(rows)


@python_wording
def compare_files(
    a: PathLike,
    b: PathLike,
    *,
    truth: PathLike | None = None,
    dataset: str | None = None,
    split: str = DEFAULT_SPLIT,
    size: str = DEFAULT_SIZE,
    vocabulary: VocabularyLike = DEFAULT_VOCABULARY,
    config: ScoreConfig = ScoreConfig(),
    names: tuple[str, str] | None = None,
    out: PathLike | None = None,
    overwrite: bool = False,
) -> Comparison:
    """Compare model A with model B on the same samples (docs/protocol.md §8); what ``spbench compare`` does.

    ``a``, ``b``: predictions files, or run folders of :func:`evaluate` (their
    predictions.parquet).  Ground truth: a ``truth`` table, or a ``dataset`` with its frozen
    ``split`` and ``size``.  Both models are resampled with the same draws (``config``'s
    ``n_resamples``, ``seed`` and ``bootstrap_unit``), so the interval of A − B accounts for
    their being scored on identical images.  ``names``: the models' names in the result
    (default: the paths).  With ``out``, the summary is written there as JSON (``overwrite``: over
    an existing file); else nothing is written.
    """
    vocab = _vocabulary(vocabulary)
    paths = [Path(p) / PREDICTIONS_FILE if Path(p).is_dir() else Path(p) for p in (a, b)]
    truth_table, _ = load_truth(truth, dataset, split, size, vocab)
    shown = names if names is not None else (str(a), str(b))
    if shown[0] == shown[1]:
        raise InvalidInputError(f"names: the two models need different names; got {shown[0]!r} twice")
    preds_a, preds_b = read_predictions(paths[0], vocab), read_predictions(paths[1], vocab)
    if out is not None and Path(out).exists() and not overwrite:
        raise OutputExistsError(f"{out}: exists; pass {option('force')} to overwrite")
    summary = compare_predictions(
        preds_a,
        preds_b,
        truth_table,
        n_resamples=config.n_resamples,
        seed=config.seed,
        bootstrap_unit=config.bootstrap_unit,
        names=shown,
    )
    if out is not None:
        write_json_atomic(Path(out), summary)
    return Comparison(summary=summary, names=(shown[0], shown[1]))


# --------------------------------------------------------------------------------------- aggregation
@dataclass(frozen=True)
class Aggregate:
    """One model's scores over split seeds (:func:`aggregate`, ``spbench aggregate``)."""

    #: one row per seed: its name, split hash and headline numbers
    rows: tuple[Mapping[str, Any], ...]
    #: per headline number: mean, std and n_seeds
    summary: Mapping[str, Mapping[str, Any]]

    def to_frame(self) -> pd.DataFrame:
        """The per-seed rows as a DataFrame (what ``--out`` writes as CSV)."""
        return pd.DataFrame([dict(r) for r in self.rows])


def _read_scores(path: Path) -> dict[str, Any]:
    target = path / "scores.json" if path.is_dir() else path
    if not target.is_file():
        raise InvalidInputError(f"{path}: no scores.json (run `spbench score` first)")
    try:
        data: dict[str, Any] = json.loads(target.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{target}: not valid JSON ({exc})") from None
    return data


@python_wording
def aggregate(scores: Sequence[PathLike], *, out: PathLike | None = None, overwrite: bool = False) -> Aggregate:
    """One model's ``scores`` (scores.json files or score folders, one per split seed) as mean ± std.

    Refuses scores of different datasets, sizes or vocabularies, and a split that occurs twice.
    With ``out``, the mean ± std and the per-seed rows are written there as JSON and the rows
    as CSV beside it (``overwrite``: over an existing file).
    """
    paths = [Path(p) for p in scores]
    rows, summary = aggregate_scores([_read_scores(p) for p in paths], [str(p) for p in paths])
    result = Aggregate(rows=tuple(rows), summary=summary)
    if out is not None:
        out = Path(out)
        if out.exists() and not overwrite:
            raise OutputExistsError(f"{out}: exists; pass {option('force')} to overwrite")
        write_table_atomic(out.with_suffix(".csv"), result.to_frame())
        write_json_atomic(out, {"seeds": rows, "mean_std": summary})
    return result


# --- models: listing, writing and checking plugins (their code runs only in a model process) ---------------

#: The entry-point group installed model plugins register under.
MODEL_ENTRY_POINT_GROUP = "spbench.models"


def list_models(*, details: bool = False) -> list[Any]:
    """Every registered model (:class:`spbench.run.check.ModelListing`); with ``details`` each is imported in a
    model process for its metadata (``spbench models list [--details]``)."""
    from spbench.run.check import list_registered  # lazy: listing names imports no model process code

    return list_registered(details)


def plugin_class_name(name: str) -> str:
    """The class name ``spbench models new NAME`` gives its plugin (``my-model`` → ``MyModel``)."""
    from spbench.run.template import class_name  # lazy: (as list_models)

    return class_name(name)


def new_plugin(name: str, path: PathLike | None = None, *, overwrite: bool = False) -> Path:
    """Write the commented minimal plugin ``name`` (``spbench models new``) and return its path."""
    from spbench.run.template import write_plugin  # lazy: (as list_models)

    return write_plugin(name, None if path is None else Path(path), overwrite=overwrite)


def check_model(
    spec: str, *, n: int = DEFAULT_CHECK_IMAGES, options: Mapping[str, Any] | None = None, seed: int = 0
) -> dict[str, Any]:
    """Load the plugin ``spec`` in a model process (its sandbox where the machine has one), run it on ``n``
    synthetic images there, as one batch and one by one, and validate every output here
    (``spbench models check``).  Returns a summary; raises :class:`~spbench.errors.PluginError` or
    :class:`~spbench.errors.InvalidPredictionsError` on a broken plugin."""
    from spbench.run.check import check_model as _check  # lazy: (as list_models)

    return _check(spec, n=n, options=dict(options or {}), seed=seed)


# --- the maintainer's checks: reproduction and the sealed tier ----------------------------------------------


def make_seal(path: PathLike | None = None, *, overwrite: bool = False) -> Any:
    """Make the maintainer's seal, the secret the sealed test scenes are drawn from (``spbench seal``):
    256 random bits in a file only its owner reads, never replaced unless ``overwrite``.  Returns the
    :class:`spbench.submission.seal.Seal`."""
    from spbench.submission.seal import make_seal as _make  # lazy: only the maintainer's command needs it

    return _make(path, force=overwrite)


def reproduce_submission(
    name: str,
    *,
    submissions: PathLike = "submissions",
    ledger: PathLike | None = None,
    sealed: bool = False,
    seal: PathLike | None = None,
    private_catalogue: PathLike | None = None,
    progress: bool = True,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run the plugin of submission ``name`` (the folder ``submissions/name``) again on its frozen splits (and,
    with ``sealed``, on the sealed draw of its
    unseen types) and record the result in the maintainer's ledger (``spbench leaderboard reproduce``).
    Returns the ledger record (``reproduced``, ``reason``, ``content_sha256``, ``ledger``, per-seed numbers)."""
    from spbench.submission.reproduce import reproduce_submission as _reproduce  # lazy: (as make_seal)

    if not sealed and (seal is not None or private_catalogue is not None):
        raise InvalidInputError("--seal and --private-catalogue belong to a sealed run: add --sealed")
    return _reproduce(
        Path(submissions) / name,
        progress=progress,
        echo=echo,
        ledger=ledger,
        sealed=sealed,
        seal=seal,
        private_catalogue=private_catalogue,
    )
