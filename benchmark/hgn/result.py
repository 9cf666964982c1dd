"""The HGN analysis of one edge / cloud pair: :func:`compute_hgn` and its :class:`HgnResult` (docs/protocol.md §5–7).

Pure: arrays in, tables and a JSON-ready summary out, no I/O.  The options are a
:class:`spbench.config.HgnConfig`.  :mod:`spbench.hgn.report` draws the figures
and writes the markdown of a computed result.

Deadline variants: the paper reports HGN without a hard deadline (its 150 ms
is a budget on the *mean* latency, §6.5); docs/protocol.md §5 adds the hard-deadline
rule (a cloud answer later than D is ignored).  Both are computed:
``variant = "no_deadline"`` (as in the paper; figures and headline) and
``variant = "deadline"`` (hard deadline ``deadline_ms``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from spbench.config import HgnConfig
from spbench.errors import InvalidInputError
from spbench.hgn.inputs import DEFAULT_THRESHOLDS
from spbench.hgn.latency import LatencyModel, effective_latency
from spbench.hgn.mix import real_world_mix
from spbench.hgn.pareto import best_under_budget, pareto_front, summarize_sweeps
from spbench.hgn.routing import route, sweep
from spbench.hgn.summary import ChoiceEntry, EdgeSide, HgnSummary, ParetoSummary, VariantEntry
from spbench.hgn.thresholds import ThresholdChoice, row_at, selected_and_oracle
from spbench.hgn.uui import penalty_sensitivity, summarize_uui
from spbench.scoring import stats
from spbench.validation import check_labels, check_probs, class_predictions
from spbench.vocabulary import Vocabulary

__all__ = ["HgnResult", "compute_hgn"]


@dataclass(frozen=True)
class HgnResult:
    """The HGN analysis: its tables (DataFrames), the sweeps behind them and the JSON-ready summary.

    ``sweeps``: (calibrator, data, variant) -> one θ sweep; ``variants``:
    variant -> deadline in ms (None: no deadline); ``summary``: what
    ``scores.json`` holds under ``"hgn"`` (its ``calibrators[cal][data][variant]
    ["uui_curve"]`` is the UUI summary the figures mark); ``files``: what
    :func:`spbench.hgn.report.write_hgn_outputs` wrote (relative to ``out``;
    empty when nothing was).
    """

    sweeps: dict[tuple[str, str, str], pd.DataFrame]
    routing: pd.DataFrame
    table4: pd.DataFrame
    uui: pd.DataFrame
    pareto: pd.DataFrame
    penalty_sensitivity: pd.DataFrame
    summary: HgnSummary
    variants: dict[str, float | None]
    out: Path | None = None
    files: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Inputs:
    """Checked inputs: split per row, cloud predictions and labels as int64 class indices, object types."""

    split: np.ndarray
    cloud: np.ndarray
    labels: np.ndarray
    object_type: np.ndarray


def _validate(
    sample_ids: ArrayLike,
    split: ArrayLike,
    object_type: ArrayLike,
    labels: ArrayLike,
    edge_probs: Mapping[str, ArrayLike],
    cloud_probs: ArrayLike | None,
    cloud_pred: ArrayLike | None,
    vocabulary: Vocabulary,
) -> _Inputs:
    """The row-alignment checks of the analysis; the probability and label checks are
    :mod:`spbench.validation`'s."""
    y_arr = np.asarray(labels)
    n, k = len(y_arr), vocabulary.n_classes
    problems = []
    for name, arr in (("sample_ids", sample_ids), ("split", split), ("object_type", object_type)):
        if len(np.asarray(arr)) != n:
            problems.append(f"hgn report: {name} has {len(np.asarray(arr))} rows, labels have {n}")
    if not edge_probs:
        problems.append("hgn report: edge_probs is empty; pass at least {'raw': probabilities}")
    for name, p in edge_probs.items():
        shape = np.shape(p)
        if shape != (n, k):
            problems.append(
                f"hgn report: edge_probs[{name!r}] has shape {shape}; expected ({n}, "
                f"{k}) for vocabulary {vocabulary.name!r}"
            )
    if (cloud_probs is None) == (cloud_pred is None):
        problems.append("hgn report: pass exactly one of cloud_probs (N, K) or cloud_pred (N,)")
    if problems:
        raise InvalidInputError(problems)
    s = np.asarray(split).astype(str)
    unknown = sorted(set(np.unique(s)) - {"val", "test", "train"})
    if unknown:
        raise InvalidInputError(f"hgn report: split values {unknown}; expected 'val' or 'test' per row")
    if not np.any(s == "test") or not np.any(s == "val"):
        raise InvalidInputError("hgn report: needs rows of both the seen 'val' and the unseen 'test' split")
    ids = np.asarray(sample_ids).astype(str)
    if np.unique(ids).size != ids.size:
        raise InvalidInputError("hgn report: duplicate sample ids")
    for name, p in edge_probs.items():
        check_probs(p, name=f"hgn report: edge_probs[{name!r}]", keep_dtype=True)
    cloud = cloud_probs if cloud_probs is not None else cloud_pred
    return _Inputs(
        split=s,
        cloud=class_predictions(np.asarray(cloud), k, "hgn report: cloud predictions", n),
        labels=check_labels(y_arr, n, k, name="hgn report: labels"),
        object_type=np.asarray(object_type).astype(str),
    )


def _routing_table(
    sweeps: Mapping[tuple[str, str, str], pd.DataFrame], variants: Mapping[str, float | None]
) -> pd.DataFrame:
    """routing.csv: every sweep, keyed by calibrator, data, variant and its deadline."""
    routing_rows = []
    for (cal, data, var), df in sweeps.items():
        f = df.copy()
        f.insert(0, "deadline_ms", variants[var] if variants[var] is not None else np.nan)
        f.insert(0, "variant", var)
        f.insert(0, "data", data)
        f.insert(0, "calibrator", cal)
        routing_rows.append(f)
    return pd.concat(routing_rows, ignore_index=True)


def _table4(sweeps: Mapping[tuple[str, str, str], pd.DataFrame], calibrators: list[str]) -> pd.DataFrame:
    """Table 4 (metrics averaged over the θ grid) per calibrator, on unseen test and the mix."""
    table4 = []
    for data in ("test", "mix"):
        t = summarize_sweeps({cal: sweeps[(cal, data, "no_deadline")] for cal in calibrators})
        t.insert(1, "data", data)
        table4.append(t)
    return pd.concat(table4, ignore_index=True)


def _choice(
    choice: ThresholdChoice,
    rep: pd.DataFrame,
    cloud_only_ms: float,
    outcome: dict[str, np.ndarray] | None,
    plan: stats.BootstrapPlan,
) -> ChoiceEntry:
    """One selected / oracle entry of the summary: the sweep row at its θ, speed-up, gain and intervals.

    ``outcome``: the per-sample ``correct`` / ``penalty`` at θ and the edge-only ``edge_correct`` /
    ``edge_penalty`` (None when θ is not on the grid, e.g. no θ meets the latency budget)."""
    row = row_at(rep, choice.threshold)
    item: ChoiceEntry = {"threshold": choice.threshold, "chosen_on": choice.chosen_on, "objective": choice.objective}
    if row is None or outcome is None:
        return item
    mean_ms = float(row["mean_latency_ms"])
    # Gain against this calibrator's own edge-only row (θ = 0 keeps everything);
    # the Pareto table compares against the uncalibrated edge model instead.
    own_edge = rep.loc[rep["threshold"].idxmin()]
    correct, penalty = outcome["correct"], outcome["penalty"]
    item.update(
        {
            "accuracy": float(row["accuracy"]),
            "uui": float(row["uui"]),
            "mean_latency_ms": mean_ms,
            "p95_latency_ms": float(row["p95_latency_ms"]),
            "offload_rate": float(row["offload_rate"]),
            "deadline_miss_rate": float(row["deadline_miss_rate"]),
            "precision": float(row["precision"]),
            "recall": float(row["recall"]),
            "f1": float(row["f1"]),
            "specificity": float(row["specificity"]),
            "routing_accuracy": float(row["routing_accuracy"]),
            "speedup_vs_cloud": cloud_only_ms / mean_ms if mean_ms > 0 else float("nan"),
            "edge_only_accuracy": float(own_edge["accuracy"]),
            "accuracy_gain_vs_edge": float(row["accuracy"]) - float(own_edge["accuracy"]),
            "accuracy_interval": stats.bootstrap_mean(correct, plan=plan).to_dict(),
            "uui_interval": stats.bootstrap_mean(penalty, plan=plan).to_dict(),
            "accuracy_gain_interval": stats.paired_bootstrap_difference(
                "mean", correct, outcome["edge_correct"], plan=plan
            ).to_dict(),
            "uui_drop_interval": stats.paired_bootstrap_difference(
                "mean", outcome["edge_penalty"], penalty, plan=plan
            ).to_dict(),
        }
    )
    return item


def compute_hgn(
    *,
    sample_ids: ArrayLike,
    split: ArrayLike,
    object_type: ArrayLike,
    labels: ArrayLike,
    edge_probs: Mapping[str, np.ndarray],
    cloud_probs: ArrayLike | None = None,
    cloud_pred: ArrayLike | None = None,
    latency: LatencyModel,
    vocabulary: Vocabulary,
    config: HgnConfig = HgnConfig(),
    groups: ArrayLike | None = None,
) -> HgnResult:
    """Everything the report shows, as tables and a JSON-ready summary (no I/O).

    ``split``: 'val' / 'test' per row; ``edge_probs``: calibrator name -> (N, K)
    probabilities of the same rows; ``cloud_probs`` (N, K) or ``cloud_pred``
    (N,); ``latency``: a :class:`~spbench.hgn.latency.LatencyModel`; ``groups``:
    (N,) group per row, resampled by the cluster bootstrap instead of object
    types (docs/protocol.md §8); ``config``: every other option (:class:`HgnConfig`).
    """
    if not isinstance(latency, LatencyModel):
        raise InvalidInputError(
            "hgn report: latency must be a spbench.hgn.latency.LatencyModel "
            "(load_profile(path) or LatencyModel.measured(...))"
        )
    deadline_ms, penalties, objective = config.deadline_ms, config.penalties, config.objective
    n_resamples, seed, bootstrap_unit = config.n_resamples, config.seed, config.bootstrap_unit
    inp = _validate(sample_ids, split, object_type, labels, edge_probs, cloud_probs, cloud_pred, vocabulary)
    split_arr, cloud, y, obj = inp.split, inp.cloud, inp.labels, inp.object_type
    calibrators = list(edge_probs)
    n = y.size
    budget = config.budget_ms
    # Latencies drawn once for every row and reused for every calibrator, data set and θ.
    le, ln, lc = latency.per_sample(n, seed=seed)
    mix = real_world_mix(split_arr, seen_share=config.mix_seen_share, seed=seed, object_type=obj)
    subsets = {
        "test": np.flatnonzero(split_arr == "test"),
        "val": np.flatnonzero(split_arr == "val"),
        "mix": mix.indices,
    }
    variants: dict[str, float | None] = {"no_deadline": None}
    if deadline_ms is not None:
        variants["deadline"] = float(deadline_ms)

    sweeps: dict[tuple[str, str, str], pd.DataFrame] = {}
    for cal, probs in edge_probs.items():
        probs = np.asarray(probs)
        for data, idx in subsets.items():
            for var, d in variants.items():
                sweeps[(cal, data, var)] = sweep(
                    probs[idx],
                    cloud[idx],
                    y[idx],
                    DEFAULT_THRESHOLDS,
                    edge_latency_ms=le[idx],
                    network_ms=ln[idx],
                    cloud_latency_ms=lc[idx],
                    deadline_ms=d,
                    penalties=penalties,
                )

    # Bootstrap plans: one per reported data set, shared by every metric.
    # cluster bootstrap: object types, or groups where given (docs/protocol.md §8)
    units = obj if groups is None else np.asarray(groups).astype(str)
    plans = {
        data: stats.make_plan(
            idx.size, clusters=units[idx] if bootstrap_unit == "object" else None, n_resamples=n_resamples, seed=seed
        )
        for data, idx in subsets.items()
    }
    method = plans["test"].method

    uui_rows: list[dict[str, Any]] = []
    summary_cal: dict[str, dict[str, dict[str, VariantEntry]]] = {}
    pareto_frames: list[pd.DataFrame] = []
    pareto_summary: dict[str, ParetoSummary] = {}
    for data in ("test", "mix"):
        idx = subsets[data]
        plan = plans[data]
        edge_only_lat = float(np.mean(le[idx]))
        for var, d in variants.items():
            kept_ms, off_ms, _ = effective_latency(le[idx], ln[idx], lc[idx], d)
            cloud_only_lat = float(np.mean(off_ms))
            raw_pred = np.argmax(np.asarray(edge_probs[calibrators[0]])[idx], axis=1)
            edge_acc = float(np.mean(raw_pred == y[idx]))
            cloud_acc_here = float(np.mean(cloud[idx] == y[idx]))
            pts = pareto_front(
                {cal: sweeps[(cal, data, var)] for cal in calibrators},
                edge_only={"mean_latency_ms": edge_only_lat, "accuracy": edge_acc},
                cloud_only={"mean_latency_ms": cloud_only_lat, "accuracy": cloud_acc_here},
            )
            pts.insert(0, "variant", var)
            pts.insert(0, "data", data)
            pareto_frames.append(pts)
            pareto_summary[f"{data}/{var}"] = {
                "latency_budget_ms": budget,
                "best_under_budget": best_under_budget(pts, budget),
                "n_front_points": int(pts["on_front"].sum()),
                "edge_only": {"mean_latency_ms": edge_only_lat, "accuracy": edge_acc},
                "cloud_only": {"mean_latency_ms": cloud_only_lat, "accuracy": cloud_acc_here},
            }
        for cal, probs in edge_probs.items():
            probs = np.asarray(probs)
            for var, d in variants.items():
                rep = sweeps[(cal, data, var)]
                val = sweeps[(cal, "val", var)]
                s = summarize_uui(rep["threshold"], rep["uui"])
                sel, ora = selected_and_oracle(val, rep, objective=objective, latency_budget_ms=budget)
                chosen: dict[str, ChoiceEntry] = {}
                for choice in (sel, ora):
                    outcome = None
                    if row_at(rep, choice.threshold) is not None:
                        o = route(
                            probs[idx],
                            cloud[idx],
                            y[idx],
                            choice.threshold,
                            edge_latency_ms=le[idx],
                            network_ms=ln[idx],
                            cloud_latency_ms=lc[idx],
                            deadline_ms=d,
                            penalties=penalties,
                        )
                        edge_correct = (np.argmax(probs[idx], axis=1) == y[idx]).astype(float)
                        outcome = {
                            "correct": o.correct.astype(float),
                            "penalty": o.penalty,
                            "edge_correct": edge_correct,
                            "edge_penalty": np.where(edge_correct > 0, penalties[0], penalties[2]).astype(float),
                        }
                    cloud_only_ms = pareto_summary[f"{data}/{var}"]["cloud_only"]["mean_latency_ms"]
                    chosen[choice.label] = _choice(choice, rep, cloud_only_ms, outcome, plan)
                entry: VariantEntry = {
                    "uui_curve": s.to_dict(),
                    "selected": chosen["selected"],
                    "oracle": chosen["oracle"],
                }
                summary_cal.setdefault(cal, {}).setdefault(data, {})[var] = entry
                uui_rows.append(
                    {
                        "calibrator": cal,
                        "data": data,
                        "variant": var,
                        "uui_min": s.minimum,
                        "argmin_threshold": s.argmin_threshold,
                        "edge_only_uui": s.edge_only,
                        "cloud_only_uui": s.cloud_only,
                        "uui_max": s.maximum,
                        "improvement_share": s.improvement_share,
                        "relative_drop": s.relative_drop,
                        "selected_threshold": sel.threshold,
                        "selected_uui": entry["selected"].get("uui", np.nan),
                        "selected_accuracy": entry["selected"].get("accuracy", np.nan),
                        "oracle_threshold": ora.threshold,
                        "oracle_uui": entry["oracle"].get("uui", np.nan),
                        "oracle_accuracy": entry["oracle"].get("accuracy", np.nan),
                        "objective": objective,
                    }
                )

    summary: HgnSummary = {
        "latency": latency.describe(),
        "latency_source": latency.source,
        "deadline_ms": deadline_ms,
        "latency_budget_ms": budget,
        "penalties": [float(p) for p in penalties],
        "objective": objective,
        "thresholds": {"min": 0.0, "max": 1.0, "n": int(DEFAULT_THRESHOLDS.size)},
        "bootstrap": {
            "method": method,
            # what the cluster bootstrap resamples: groups where the truth gives them, else object types
            "unit": ("object type" if groups is None else "group") if method == "cluster" else "sample",
            "n_resamples": int(n_resamples),
            "seed": int(seed),
            "confidence": 0.95,
        },
        "n_samples": {d: int(i.size) for d, i in subsets.items()},
        "mix": mix.to_dict(),
        "edge": _edge_summary(edge_probs, y, subsets, plans, config.n_bins),
        "cloud_accuracy": {
            side: stats.bootstrap_mean((cloud[subsets[d]] == y[subsets[d]]).astype(float), plan=plans[d]).to_dict()
            for d, side in (("val", "seen"), ("test", "unseen"), ("mix", "mix"))
        },
        "calibrators": summary_cal,
        "pareto": pareto_summary,
        # recorded in scores.json: the wording stays as the committed outputs have it
        "variants": {
            "no_deadline": "no hard deadline (as the paper reports)",
            "deadline": f"hard deadline {deadline_ms} ms: later cloud answers ignored (PROTOCOL §5)",
        },
    }
    return HgnResult(
        sweeps=sweeps,
        routing=_routing_table(sweeps, variants),
        table4=_table4(sweeps, calibrators),
        uui=pd.DataFrame(uui_rows),
        pareto=pd.concat(pareto_frames, ignore_index=True),
        penalty_sensitivity=penalty_sensitivity({cal: sweeps[(cal, "test", "no_deadline")] for cal in calibrators}),
        summary=summary,
        variants=variants,
    )


def _edge_summary(
    edge_probs: Mapping[str, np.ndarray],
    y: np.ndarray,
    subsets: Mapping[str, np.ndarray],
    plans: Mapping[str, stats.BootstrapPlan],
    n_bins: int,
) -> dict[str, dict[str, EdgeSide]]:
    """Edge-only accuracy and calibration error per calibrator, seen and unseen separately."""
    edge: dict[str, dict[str, EdgeSide]] = {}
    for cal, probs in edge_probs.items():
        probs = np.asarray(probs)  # own float type: ECE bin edges are compared in it
        entry: dict[str, EdgeSide] = {}
        for data, side in (("val", "seen"), ("test", "unseen"), ("mix", "mix")):
            idx = subsets[data]
            conf = probs[idx].max(axis=1)
            correct = (np.argmax(probs[idx], axis=1) == y[idx]).astype(float)
            entry[side] = {
                "accuracy": stats.bootstrap_mean(correct, plan=plans[data]).to_dict(),
                "expected_calibration_error": stats.bootstrap_ece(
                    conf, correct, n_bins=n_bins, plan=plans[data]
                ).to_dict(),
            }
        edge[cal] = entry
    return edge
