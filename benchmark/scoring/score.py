"""Per-model scores: the numbers of docs/protocol.md §1, §4 and §8 from one predictions table.

``score(predictions, truth, vocabulary)`` is pure: it aligns predictions with
the ground truth, computes conventional accuracy (seen validation split) and
semantic-projection accuracy (unseen test split) with bootstrap intervals,
fits each calibrator on the seen validation split only and reports ECE, MCE,
Brier and NLL before and after calibration on each side separately.  The CLI
(``spbench.cli.score``) and the report writers sit around it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from spbench.config import ScoreConfig
from spbench.errors import InvalidInputError, SpbenchError
from spbench.scoring import metrics, stats
from spbench.scoring.document import SCORES_FORMAT, ScoresDocument
from spbench.splits import SCORED_SPLITS, SPLIT_NAMES, majority_grasps
from spbench.tables.predictions import Predictions
from spbench.tables.truth import GroundTruth, align
from spbench.version import __version__
from spbench.vocabulary import Vocabulary

if TYPE_CHECKING:  # annotation only: the HGN analysis sits downstream of scoring
    from spbench.hgn.result import HgnResult
    from spbench.scoring.calibration.base import Calibrator  # annotation only: calibration is imported lazily

#: A scores.json object (or part of one) as a mapping: what ScoresDocument validates.
JsonDict = dict[str, Any]

#: The protocol's side of each scored split: seen validation (conventional) and unseen test
#: (semantic projection); "side" always means seen / unseen.
SIDE_OF_SPLIT = {"val": "seen", "test": "unseen"}


@dataclass
class ScoreResult:
    """Everything the reports need: the JSON summary and the arrays behind it.

    ``summary`` is the scores.json as a mapping (built from a :class:`ScoresDocument`; callers add
    ``split``, ``predictions`` and ``hgn`` to it); :attr:`document` validates it into the typed form."""

    summary: JsonDict
    truth: GroundTruth
    predictions: Predictions
    #: calibrator name ('raw' first) -> (N, K) probabilities on the aligned rows
    probs: dict[str, NDArray[np.floating[Any]]] = field(default_factory=dict)
    #: (calibrator, split) -> metrics.Reliability
    reliability: dict[tuple[str, str], metrics.Reliability] = field(default_factory=dict)
    #: split -> (K, K) confusion matrix of the raw predictions
    confusion: dict[str, NDArray[np.int64]] = field(default_factory=dict)
    #: calibrator name -> fitted calibrator object (for saving)
    fitted: dict[str, Calibrator] = field(default_factory=dict)
    #: the vocabulary scored against
    vocabulary: Vocabulary | None = None
    #: sample ids of the whole ground-truth table (train included), before alignment
    truth_ids: NDArray[np.str_] | None = None
    #: the HGN routing analysis, where a cloud model was given (spbench.api.score_files)
    hgn: HgnResult | None = None
    #: where the outputs were written (None: nothing was), and the files of an earlier run there
    #: that were removed as stale or kept because they changed since
    out: Path | None = None
    removed: tuple[str, ...] = ()
    kept: tuple[str, ...] = ()
    #: what the ground truth could not tell (a truth table given without its split: no split hash,
    #: no train-majority line, no groups), printed by ``spbench score``; not in scores.json
    caveats: tuple[str, ...] = ()

    @property
    def document(self) -> ScoresDocument:
        """The summary as a validated :class:`ScoresDocument` (what scores.json is written from)."""
        return ScoresDocument.model_validate(self.summary)

    def to_frame(self) -> pd.DataFrame:
        """The scores as a pandas DataFrame: one row per (calibrator, side); see :func:`scores_frame`."""
        return scores_frame(self.summary)


#: The headline accuracies (raw predictions, docs/protocol.md §1) repeated on every row of :func:`scores_frame`.
HEADLINE_ACCURACIES = ("conventional_accuracy", "semantic_projection_accuracy")
#: The calibration metrics of each (calibrator, side) in scores.json, in the columns' order.
SIDE_METRICS = (
    "accuracy",
    "expected_calibration_error",
    "maximum_calibration_error",
    "brier_score",
    "negative_log_likelihood",
)


def scores_frame(summary: Mapping[str, Any]) -> pd.DataFrame:
    """A scores.json (or :attr:`ScoreResult.summary`) as one row per (calibrator, side), fractions as stored.

    Columns: ``calibrator`` (``raw`` first, then as scored), ``side`` (``seen`` / ``unseen``), ``split``
    (``val`` / ``test``), ``n`` (samples of the split), ``available`` (False: the calibrator could not be
    fitted; ``reason`` says why and its metrics are NaN), ``fitted_on_this_split`` (True for a calibrator's
    own fitting split, the seen validation side), ``accuracy`` (of the calibrated argmax),
    ``expected_calibration_error`` with ``expected_calibration_error_low`` / ``_high`` (its bootstrap
    interval), ``maximum_calibration_error``, ``brier_score``, ``negative_log_likelihood``; then on every
    row the headline accuracies of the raw predictions with their intervals: ``conventional_accuracy``
    (seen validation split), ``semantic_projection_accuracy`` (unseen test split), each with ``_low`` and
    ``_high``.
    """
    calibration = summary.get("calibration") or {}
    n = summary.get("n") or {}
    headline: dict[str, float] = {}
    for key in HEADLINE_ACCURACIES:
        interval = summary.get(key) or {}
        for suffix, field_name in (("", "estimate"), ("_low", "low"), ("_high", "high")):
            value = interval.get(field_name)
            headline[key + suffix] = math.nan if value is None else float(value)
    rows: list[dict[str, Any]] = []
    for name, entry in calibration.items():
        sides = entry.get("sides") or {}
        for split, side in SIDE_OF_SPLIT.items():
            metrics_of_side = sides.get(side) or {}
            ece = metrics_of_side.get("expected_calibration_error_interval") or {}
            row: dict[str, Any] = {
                "calibrator": name,
                "side": side,
                "split": split,
                "n": n.get(split),
                "available": bool(entry.get("available", True)) and bool(metrics_of_side),
                "reason": entry.get("reason"),
                "fitted_on_this_split": bool(metrics_of_side.get("fitted_on_this_split", False)),
            }
            for key in SIDE_METRICS:
                value = metrics_of_side.get(key)
                row[key] = math.nan if value is None else float(value)
                if key == "expected_calibration_error":
                    for suffix in ("low", "high"):
                        bound = ece.get(suffix)
                        row[f"{key}_{suffix}"] = math.nan if bound is None else float(bound)
            rows.append({**row, **headline})
    columns = [
        "calibrator",
        "side",
        "split",
        "n",
        "available",
        "reason",
        "fitted_on_this_split",
        "accuracy",
        "expected_calibration_error",
        "expected_calibration_error_low",
        "expected_calibration_error_high",
        *SIDE_METRICS[2:],
        *headline,
    ]
    frame = pd.DataFrame.from_records(rows, columns=columns)
    frame["n"] = frame["n"].astype("Int64")
    return frame


#: Calibrated probabilities this close (relative) to their row's maximum count as tied with it
#: (:func:`snap_top_ties`): rounding-level differences, far below any that a model means.
TOP_TIE_RTOL = 1e-12


def _calibrate(
    name: str, predictions: Predictions, truth: GroundTruth, val: NDArray[np.bool_]
) -> tuple[Calibrator, NDArray[np.float64]] | tuple[None, str]:
    """Fit calibrator ``name`` on the seen validation rows; return (fitted, probs) or (None, reason)."""
    from spbench.scoring.calibration import CALIBRATORS  # lazy: scipy.optimize; `spbench --help` imports scoring

    if name not in CALIBRATORS:
        raise InvalidInputError(f"unknown calibrator {name!r}; available: {', '.join(CALIBRATORS)}")
    cls = CALIBRATORS[name]
    if getattr(cls, "needs_features", False) and predictions.features is None:
        # recorded in scores.json (committed submissions re-score to these exact bytes): the old wording stays
        return None, "needs features: the predictions carry no 'features' (PROTOCOL §4)"
    if not val.any():
        return None, "no seen validation samples to fit on"
    feats = predictions.features
    calibrator = cls()
    try:
        # fit_transform: the fitting rows get the outputs the fit itself saw
        # (density-aware calibration scores them leave-one-out)
        on_val = calibrator.fit_transform(
            predictions.probs[val], truth.labels[val], features=None if feats is None else feats[val]
        )
        # a fresh array from transform: written in place, not copied (10^6 x K float64 = 104 MB)
        calibrated = np.asarray(calibrator.transform(predictions.probs, features=feats), dtype=np.float64)
        calibrated[val] = on_val
    except SpbenchError as err:
        return None, str(err)
    snap_top_ties(calibrated)
    return calibrator, calibrated


def snap_top_ties(probs: NDArray[np.floating[Any]], rtol: float = TOP_TIE_RTOL) -> NDArray[np.floating[Any]]:
    """In place: in each row, probabilities within ``rtol`` (relative) of the row's maximum are
    set to that maximum.  Classes that tie exactly in exact arithmetic (a constant model's
    calibrated outputs, classes with equal counts) then stay tied whatever CPU's BLAS rounded
    the calibrator's fit, so the argmax (lowest index on ties, docs/protocol.md §3) and every score are
    the same on every machine.  The row maximum (the confidence) is not changed."""
    top = probs.max(axis=1, keepdims=True)
    near = probs >= top * (1.0 - rtol)
    near &= probs != top
    if near.any():
        rows = np.flatnonzero(near.any(axis=1))
        block = probs[rows]
        block[near[rows]] = np.broadcast_to(top[rows], block.shape)[near[rows]]
        probs[rows] = block
    return probs


def majority_class_chance(truth: GroundTruth, vocabulary: Vocabulary) -> JsonDict:
    """The second chance line (docs/protocol.md v1.1 §2.5): always answer the train split's most
    frequent grasp type (ties: lowest index).  ``train_share`` is its share of the train
    split; ``accuracy`` its accuracy on the seen (val) and unseen (test) sides.  Without
    train rows in the ground truth every number is None."""
    train = truth.labels[truth.mask("train")]
    if len(train) == 0:
        return {
            "grasp_type": None,
            "train_share": None,
            "accuracy": {"seen": None, "unseen": None},
            "reason": "the ground truth has no train rows",
        }
    counts = np.bincount(train, minlength=vocabulary.n_classes)
    top = int(np.argmax(counts))  # argmax takes the lowest index on ties
    accuracy: dict[str, float | None] = {}
    for split, side in SIDE_OF_SPLIT.items():
        labels = truth.labels[truth.mask(split)]
        accuracy[side] = float(np.mean(labels == top)) if len(labels) else None
    return {"grasp_type": vocabulary.ids[top], "train_share": float(counts[top] / len(train)), "accuracy": accuracy}


#: label_noise_by_split per (truth hash, vocabulary): a function of the truth alone, asked once per entry when
#: a leaderboard build re-scores many entries on one split.
_NOISE: dict[tuple[str, tuple[str, ...], int], JsonDict] = {}


def label_noise_by_split(truth: GroundTruth, vocabulary: Vocabulary) -> JsonDict:
    """Per split: samples, the share whose label differs from their object type's majority
    grasp (over all rows of the type in the ground truth; ties: lowest index) and the
    ceiling ``1 - share`` that this puts on the accuracy of any model that sees only the
    object (docs/protocol.md v1.1 §2.5)."""
    key = (truth.hash, tuple(vocabulary.ids), len(truth.labels))
    if truth.hash and key in _NOISE:
        return copy.deepcopy(_NOISE[key])
    result = _label_noise(truth, vocabulary)
    if truth.hash:
        _NOISE[key] = copy.deepcopy(result)
    return result


def _label_noise(truth: GroundTruth, vocabulary: Vocabulary) -> JsonDict:
    grasps = np.asarray(vocabulary.decode(truth.labels), dtype=object)
    majority = majority_grasps(truth.object_type, grasps, vocabulary.ids)
    off = np.fromiter(
        (majority[o] != g for o, g in zip(truth.object_type, grasps, strict=True)), dtype=bool, count=len(grasps)
    )
    out: JsonDict = {}
    for split in SPLIT_NAMES:
        m = truth.mask(split)
        n = int(m.sum())
        share = float(off[m].mean()) if n else None
        out[split] = {"n": n, "off_majority": share, "ceiling": None if share is None else 1.0 - share}
    return out


def _side_metrics(
    probs: NDArray[np.floating[Any]], labels: NDArray[np.int64], n_bins: int
) -> tuple[JsonDict, metrics.Reliability]:
    """The ``calibration_summary`` numbers plus accuracy, and the reliability
    table (computed once: the MCE is its largest gap)."""
    table = metrics.reliability(probs, labels, n_bins)
    out: JsonDict = {
        "expected_calibration_error": metrics.expected_calibration_error(probs, labels, n_bins),
        "maximum_calibration_error": float(np.nanmax(table.gap)),
        "brier_score": metrics.brier_score(probs, labels),
        "negative_log_likelihood": metrics.negative_log_likelihood(probs, labels),
    }
    out["accuracy"] = metrics.accuracy(probs, labels)
    return out, table


def score(
    predictions: Predictions,
    truth: GroundTruth,
    vocabulary: Vocabulary,
    config: ScoreConfig | None = None,
    *,
    source: str = "predictions",
) -> ScoreResult:
    """Score one model's predictions against ground truth (docs/protocol.md §1, §4, §8)."""
    config = config or ScoreConfig()
    majority_chance = majority_class_chance(truth, vocabulary)  # before align drops the train rows
    noise = label_noise_by_split(truth, vocabulary)
    truth_ids = truth.sample_ids
    preds, truth = align(predictions, truth, required_splits=SCORED_SPLITS, source=source)
    labels = truth.labels
    k = vocabulary.n_classes
    masks = {split: truth.mask(split) for split in SIDE_OF_SPLIT}
    # cluster bootstrap: object types by default, groups where the truth has them (docs/protocol.md §8);
    # coded as integers once (sorting 10^6 strings per use was slow)
    cluster_name = (
        None if config.bootstrap_unit != "object" else ("group" if truth.groups is not None else "object_type")
    )
    object_codes = stats.cluster_codes(truth.object_type)
    clusters = (
        None
        if cluster_name is None
        else (
            stats.cluster_codes(truth.groups) if cluster_name == "group" and truth.groups is not None else object_codes
        )
    )

    result = ScoreResult(summary={}, truth=truth, predictions=preds, vocabulary=vocabulary, truth_ids=truth_ids)
    # kept float32 as read: bin edges and θ are compared in the probabilities' own type
    result.probs["raw"] = preds.probs
    calibration: dict[str, JsonDict] = {}
    for name in config.calibrators:
        fitted, calibrated = _calibrate(name, preds, truth, masks["val"])
        if fitted is None:
            calibration[name] = {"available": False, "reason": calibrated}
            continue
        assert not isinstance(calibrated, str)  # a fitted calibrator comes with its probabilities
        result.fitted[name] = fitted
        result.probs[name] = calibrated
        calibration[name] = {"available": True, "params": _params(fitted)}

    headline: JsonDict = {}
    per_side: dict[str, JsonDict] = {}
    for split, side in SIDE_OF_SPLIT.items():
        m = masks[split]
        n = int(m.sum())
        if n == 0:
            per_side[split] = {"n": 0}
            continue
        plan = stats.make_plan(
            n, clusters=None if clusters is None else clusters[m], n_resamples=config.n_resamples, seed=config.seed
        )
        raw = result.probs["raw"][m]
        correct = (metrics.predict(raw) == labels[m]).astype(np.float64)
        acc = stats.bootstrap_mean(correct, plan=plan, confidence=config.confidence)
        headline["conventional_accuracy" if split == "val" else "semantic_projection_accuracy"] = acc.to_dict()
        pred = metrics.predict(raw)
        result.confusion[split] = metrics.confusion_matrix(labels[m], pred, k)
        per_side[split] = {
            "n": n,
            "n_object_types": int(len(np.unique(object_codes[m]))),
            "per_class_recall": dict(zip(vocabulary.ids, metrics.per_class_recall(labels[m], pred, k))),
        }
        for name, probs in result.probs.items():
            side_probs = probs[m]
            entry, table = _side_metrics(side_probs, labels[m], config.n_bins)
            conf, ok = metrics.confidence_and_correct(side_probs, labels[m])
            ok = ok.astype(np.float64)
            entry["expected_calibration_error_interval"] = stats.bootstrap_ece(
                conf, ok, n_bins=config.n_bins, plan=plan, confidence=config.confidence
            ).to_dict()
            entry["fitted_on_this_split"] = name != "raw" and split == "val"
            calibration.setdefault(name, {"available": True}).setdefault("sides", {})[side] = entry
            result.reliability[(name, split)] = table

    calibration.setdefault("raw", {}).update({"available": True})
    summary: JsonDict = {
        "format": SCORES_FORMAT,
        "toolkit_version": __version__,
        "vocabulary": {"name": vocabulary.name, "grasp_types": list(vocabulary.ids)},
        "truth_hash": truth.hash,
        "n": {
            "val": int(masks["val"].sum()),
            "test": int(masks["test"].sum()),
            "object_types": {s: per_side[sp].get("n_object_types", 0) for sp, s in SIDE_OF_SPLIT.items()},
        },
        "chance": metrics.chance_level(k),
        "chance_lines": {"uniform": metrics.chance_level(k), "majority_class": majority_chance},
        "label_noise": noise,
        "focus": truth.focus,
        **headline,
        "bootstrap": {
            "unit": config.bootstrap_unit,
            "method": "cluster" if clusters is not None else "sample",
            "clusters": cluster_name,
            "n_resamples": config.n_resamples,
            "seed": config.seed,
            "confidence": config.confidence,
        },
        "n_bins": config.n_bins,
        "calibration": {name: calibration[name] for name in ["raw", *config.calibrators]},
        "per_class_recall": {SIDE_OF_SPLIT[s]: per_side[s].get("per_class_recall", {}) for s in SIDE_OF_SPLIT},
    }
    if preds.flags:  # the model's own per-sample flags (ModelOutput.flags), counted per side; never scored
        summary["model_flags"] = {
            name: {
                SIDE_OF_SPLIT[s]: {
                    "count": int(values[masks[s]].sum()),
                    "share": float(values[masks[s]].mean()) if masks[s].any() else None,
                }
                for s in SIDE_OF_SPLIT
            }
            for name, values in sorted(preds.flags.items())
        }
    result.summary = ScoresDocument.model_validate(summary).to_dict()
    return result


def _params(fitted: Calibrator) -> JsonDict:
    """The fitted parameters worth showing in scores.json (small ones only)."""
    out: JsonDict = {}
    for attr in ("temperature_", "lambda_", "mu_", "n_neighbors_", "intercept_", "weights_", "absent_classes_"):
        value = getattr(fitted, attr, None)
        if value is None or (attr == "weights_" and np.size(value) > 16):
            continue  # Dirichlet's K×K matrix lives in calibrators/dirichlet.json
        out[attr.rstrip("_")] = value
    base = getattr(fitted, "base_", None)
    if base is not None and hasattr(base, "temperature_"):
        out["base_temperature"] = base.temperature_
    return out
