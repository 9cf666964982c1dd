"""HGN report: routing, latency, Pareto front, UUI, real-world mix (paper §6.4–6.7).

:func:`compute_hgn` computes the analysis (an :class:`HgnResult`; options in
:class:`benchmark.config.HgnConfig`) with the pure functions of
benchmark.hgn.routing / uui / thresholds / mix / stats; :func:`write_hgn_outputs`
writes it and :func:`write_hgn_report` does both (``benchmark.api.score_files``
with a cloud model, i.e. ``spbench score --cloud CLOUD --latency PROFILE``,
and ``benchmark.api.analyse_hgn`` call them).  Written atomically:

* ``routing.csv``   every sweep: calibrator × data (unseen test, seen
  validation, real-world mix) × deadline variant × θ;
* ``table4.csv``    Table 4 (metrics averaged over the θ grid) per calibrator;
* ``uui.csv``       UUI summary (min, arg-min, edge-/cloud-only, improvement
  share) plus the selected and oracle θ, per calibrator × data × variant;
* ``pareto.csv``    every (calibrator, θ) point with the Pareto front marked;
* ``penalty_sensitivity.csv`` arg-min θ and ranking over a penalty grid;
* ``mix.json``      the real-world mix's composition and headline numbers;
* figures (PNG + SVG) reproducing Figs. 17–22 and a penalty heat map;
* ``report.md``     headline numbers with bootstrap intervals.

Deadline variants: the paper reports HGN without a hard deadline (its 150 ms
is a budget on the *mean* latency, §6.5); PROTOCOL §5 adds the hard-deadline
rule (a cloud answer later than D is ignored).  Both are computed:
``variant = "no_deadline"`` (as in the paper; figures and headline) and
``variant = "deadline"`` (hard deadline ``deadline_ms``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark import stats
from benchmark.config import HgnConfig
from benchmark.errors import InvalidInputError
from benchmark.hgn.latency import LatencyModel, effective_latency
from benchmark.hgn.mix import real_world_mix
from benchmark.hgn.routing import (
    DEFAULT_THRESHOLDS,
    best_under_budget,
    check_routing_inputs,
    pareto_front,
    route,
    summarize_sweeps,
    sweep,
)
from benchmark.hgn.thresholds import row_at, selected_and_oracle
from benchmark.hgn.uui import SCENARIOS, penalty_sensitivity, summarize_uui
from benchmark.io import prepare_output_dir, write_json_atomic, write_table_atomic, write_text_atomic
from benchmark.reports.figures import CALIBRATOR_TITLES

__all__ = ["write_hgn_report", "compute_hgn"]

DATA_TITLES = {
    "test": "unseen types, test split",
    "val": "seen types, validation split",
    "mix": "real-world mix, 80 % seen / 20 % unseen",
}
_SCENARIO_LABELS = ("S1 right", "S2 late", "S3 incorrect", "S4 late + incorrect", "S5 late + wrong override")


def _title(name: str) -> str:
    return CALIBRATOR_TITLES.get(name, name)


def _fmt(x, digits=3, pct=False) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{100 * x:.1f} %" if pct else f"{x:.{digits}f}"


def _iv(interval: stats.Interval, pct=False, digits=3) -> str:
    if pct:
        return f"{_fmt(interval.estimate, pct=True)} [{_fmt(interval.low, pct=True)}, {_fmt(interval.high, pct=True)}]"
    return interval.format(digits)


# ---------------------------------------------------------------------------------------------
# The computation (pure: arrays in, tables and dicts out)
# ---------------------------------------------------------------------------------------------
def _validate(sample_ids, split, object_type, labels, edge_probs, cloud_probs, cloud_pred, vocabulary):
    n = len(labels)
    problems = []
    for name, arr in (("sample_ids", sample_ids), ("split", split), ("object_type", object_type)):
        if len(arr) != n:
            problems.append(f"hgn report: {name} has {len(arr)} rows, labels have {n}")
    if not edge_probs:
        problems.append("hgn report: edge_probs is empty; pass at least {'raw': probabilities}")
    for name, p in edge_probs.items():
        shape = np.shape(p)
        if shape != (n, vocabulary.n_classes):
            problems.append(
                f"hgn report: edge_probs[{name!r}] has shape {shape}; expected ({n}, "
                f"{vocabulary.n_classes}) for vocabulary {vocabulary.name!r}"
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
    cloud = cloud_probs if cloud_probs is not None else cloud_pred
    # Range and vocabulary checks of labels and cloud predictions (one calibrator suffices).
    first = next(iter(edge_probs.values()))
    inp = check_routing_inputs(first, cloud, labels)
    return s, inp.cloud_pred, inp.labels


@dataclass(frozen=True)
class HgnResult:
    """The HGN analysis: its tables (DataFrames), the sweeps behind them and the JSON-ready summary.

    ``sweeps``: (calibrator, data, variant) -> one θ sweep; ``variants``:
    variant -> deadline in ms (None: no deadline); ``summary``: what
    ``scores.json`` holds under ``"hgn"``; ``files``: what
    :func:`write_hgn_report` wrote (relative to ``out``; empty when nothing was).
    """

    sweeps: dict[tuple[str, str, str], pd.DataFrame]
    routing: pd.DataFrame
    table4: pd.DataFrame
    uui: pd.DataFrame
    pareto: pd.DataFrame
    penalty_sensitivity: pd.DataFrame
    summary: dict
    variants: dict[str, float | None]
    out: Path | None = None
    files: tuple[str, ...] = ()


def compute_hgn(
    *,
    sample_ids,
    split,
    object_type,
    labels,
    edge_probs: Mapping[str, np.ndarray],
    cloud_probs=None,
    cloud_pred=None,
    latency: LatencyModel,
    vocabulary,
    config: HgnConfig = HgnConfig(),
    groups=None,
) -> HgnResult:
    """Everything the report shows, as tables and a JSON-ready summary (no I/O).

    ``split``: 'val' / 'test' per row; ``edge_probs``: calibrator name -> (N, K)
    probabilities of the same rows; ``cloud_probs`` (N, K) or ``cloud_pred``
    (N,); ``latency``: a :class:`~benchmark.hgn.latency.LatencyModel`; ``groups``:
    (N,) group per row, resampled by the cluster bootstrap instead of object
    types (PROTOCOL §8); ``config``: every other option (:class:`HgnConfig`).
    """
    if not isinstance(latency, LatencyModel):
        raise InvalidInputError(
            "hgn report: latency must be a benchmark.hgn.latency.LatencyModel "
            "(load_profile(path) or LatencyModel.measured(...))"
        )
    deadline_ms, penalties, objective = config.deadline_ms, config.penalties, config.objective
    n_resamples, seed, bootstrap_unit = config.n_resamples, config.seed, config.bootstrap_unit
    split_arr, cloud, y = _validate(
        sample_ids, split, object_type, labels, edge_probs, cloud_probs, cloud_pred, vocabulary
    )
    obj = np.asarray(object_type).astype(str)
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

    routing_rows = []
    for (cal, data, var), df in sweeps.items():
        f = df.copy()
        f.insert(0, "deadline_ms", variants[var] if variants[var] is not None else np.nan)
        f.insert(0, "variant", var)
        f.insert(0, "data", data)
        f.insert(0, "calibrator", cal)
        routing_rows.append(f)
    routing = pd.concat(routing_rows, ignore_index=True)

    table4 = []
    for data in ("test", "mix"):
        t = summarize_sweeps({cal: sweeps[(cal, data, "no_deadline")] for cal in edge_probs})
        t.insert(1, "data", data)
        table4.append(t)
    table4 = pd.concat(table4, ignore_index=True)

    # Bootstrap plans: one per reported data set, shared by every metric.
    # cluster bootstrap: object types, or groups where given (PROTOCOL §8)
    units = obj if groups is None else np.asarray(groups).astype(str)
    plans = {
        data: stats.make_plan(
            idx.size, clusters=units[idx] if bootstrap_unit == "object" else None, n_resamples=n_resamples, seed=seed
        )
        for data, idx in subsets.items()
    }
    method = plans["test"].method

    uui_rows, summary_cal, pareto_frames, pareto_summary = [], {}, [], {}
    for data in ("test", "mix"):
        idx = subsets[data]
        plan = plans[data]
        edge_only_lat = float(np.mean(le[idx]))
        for var, d in variants.items():
            kept_ms, off_ms, _ = effective_latency(le[idx], ln[idx], lc[idx], d)
            cloud_only_lat = float(np.mean(off_ms))
            raw_name = next(iter(edge_probs))
            raw_pred = np.argmax(np.asarray(edge_probs[raw_name])[idx], axis=1)
            edge_acc = float(np.mean(raw_pred == y[idx]))
            pts = pareto_front(
                {cal: sweeps[(cal, data, var)] for cal in edge_probs},
                edge_only={"mean_latency_ms": edge_only_lat, "accuracy": edge_acc},
                cloud_only={"mean_latency_ms": cloud_only_lat, "accuracy": float(np.mean(cloud[idx] == y[idx]))},
            )
            pts.insert(0, "variant", var)
            pts.insert(0, "data", data)
            pareto_frames.append(pts)
            best = best_under_budget(pts, budget)
            pareto_summary[f"{data}/{var}"] = {
                "latency_budget_ms": budget,
                "best_under_budget": best,
                "n_front_points": int(pts["on_front"].sum()),
                "edge_only": {"mean_latency_ms": edge_only_lat, "accuracy": edge_acc},
                "cloud_only": {"mean_latency_ms": cloud_only_lat, "accuracy": float(np.mean(cloud[idx] == y[idx]))},
            }
        for cal, probs in edge_probs.items():
            probs = np.asarray(probs)
            for var, d in variants.items():
                rep = sweeps[(cal, data, var)]
                val = sweeps[(cal, "val", var)]
                s = summarize_uui(rep["threshold"], rep["uui"])
                sel, ora = selected_and_oracle(val, rep, objective=objective, latency_budget_ms=budget)
                entry = {"uui_curve": s.to_dict()}
                for choice in (sel, ora):
                    row = row_at(rep, choice.threshold)
                    item = {"threshold": choice.threshold, "chosen_on": choice.chosen_on, "objective": choice.objective}
                    if row is not None:
                        for col in (
                            "accuracy",
                            "uui",
                            "mean_latency_ms",
                            "p95_latency_ms",
                            "offload_rate",
                            "deadline_miss_rate",
                            "precision",
                            "recall",
                            "f1",
                            "specificity",
                            "routing_accuracy",
                        ):
                            item[col] = float(row[col])
                        cloud_only_ms = pareto_summary[f"{data}/{var}"]["cloud_only"]["mean_latency_ms"]
                        item["speedup_vs_cloud"] = (
                            cloud_only_ms / item["mean_latency_ms"] if item["mean_latency_ms"] > 0 else float("nan")
                        )
                        # Gain against this calibrator's own edge-only row (θ = 0 keeps everything);
                        # the Pareto table compares against the uncalibrated edge model instead.
                        own_edge = rep.loc[rep["threshold"].idxmin()]
                        item["edge_only_accuracy"] = float(own_edge["accuracy"])
                        item["accuracy_gain_vs_edge"] = item["accuracy"] - float(own_edge["accuracy"])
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
                        edge_pen = np.where(edge_correct > 0, penalties[0], penalties[2]).astype(float)
                        item["accuracy_interval"] = stats.bootstrap_mean(o.correct.astype(float), plan=plan).to_dict()
                        item["uui_interval"] = stats.bootstrap_mean(o.penalty, plan=plan).to_dict()
                        item["accuracy_gain_interval"] = stats.paired_bootstrap_difference(
                            "mean", o.correct.astype(float), edge_correct, plan=plan
                        ).to_dict()
                        item["uui_drop_interval"] = stats.paired_bootstrap_difference(
                            "mean", edge_pen, o.penalty, plan=plan
                        ).to_dict()
                    entry[choice.label] = item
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
    uui_table = pd.DataFrame(uui_rows)
    pareto = pd.concat(pareto_frames, ignore_index=True)
    sens = penalty_sensitivity({cal: sweeps[(cal, "test", "no_deadline")] for cal in edge_probs})

    # Edge-only accuracy and calibration error, seen and unseen separately.
    edge = {}
    for cal, probs in edge_probs.items():
        probs = np.asarray(probs)  # own float type: ECE bin edges are compared in it
        entry = {}
        for data, side in (("val", "seen"), ("test", "unseen"), ("mix", "mix")):
            idx = subsets[data]
            conf = probs[idx].max(axis=1)
            correct = (np.argmax(probs[idx], axis=1) == y[idx]).astype(float)
            entry[side] = {
                "accuracy": stats.bootstrap_mean(correct, plan=plans[data]).to_dict(),
                "expected_calibration_error": stats.bootstrap_ece(
                    conf, correct, n_bins=config.n_bins, plan=plans[data]
                ).to_dict(),
            }
        edge[cal] = entry
    cloud_acc = {
        side: stats.bootstrap_mean((cloud[subsets[d]] == y[subsets[d]]).astype(float), plan=plans[d]).to_dict()
        for d, side in (("val", "seen"), ("test", "unseen"), ("mix", "mix"))
    }

    summary = {
        "latency": latency.describe(),
        "latency_source": latency.source,
        "deadline_ms": deadline_ms,
        "latency_budget_ms": budget,
        "penalties": [float(p) for p in penalties],
        "objective": objective,
        "thresholds": {"min": 0.0, "max": 1.0, "n": int(DEFAULT_THRESHOLDS.size)},
        "bootstrap": {
            "method": method,
            "unit": "object type" if method == "cluster" else "sample",
            "n_resamples": int(n_resamples),
            "seed": int(seed),
            "confidence": 0.95,
        },
        "n_samples": {d: int(i.size) for d, i in subsets.items()},
        "mix": mix.to_dict(),
        "edge": edge,
        "cloud_accuracy": cloud_acc,
        "calibrators": summary_cal,
        "pareto": pareto_summary,
        "variants": {
            "no_deadline": "no hard deadline (as the paper reports)",
            "deadline": f"hard deadline {deadline_ms} ms: later cloud answers ignored (PROTOCOL §5)",
        },
    }
    return HgnResult(
        sweeps=sweeps,
        routing=routing,
        table4=table4,
        uui=uui_table,
        pareto=pareto,
        penalty_sensitivity=sens,
        summary=summary,
        variants=variants,
    )


# ---------------------------------------------------------------------------------------------
# Figures (matplotlib Agg)
# ---------------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, stem: str) -> list[str]:
    from benchmark.io import write_with

    plt = _plt()
    names = []
    for fmt in ("png", "svg"):
        target = out / f"{stem}.{fmt}"
        write_with(target, lambda tmp, fmt=fmt: fig.savefig(tmp, format=fmt, dpi=130, bbox_inches="tight"))
        names.append(target.name)
    plt.close(fig)
    return names


#: What each figure of :func:`hgn_figures` shows: stem prefix -> (caption, alt text); the paper's numbering.
FIGURE_TEXT = {
    "fig17": (
        "Fig. 17: routing precision, recall, F1, specificity and routing accuracy against θ",
        "Five panels of routing metrics against the edge-confidence threshold, one line per calibrator",
    ),
    "fig18": (
        "Fig. 18: accuracy against mean latency as θ moves; the Pareto front and the latency budget",
        "Accuracy against mean latency for every threshold and calibrator, with the Pareto front, the "
        "edge-only and cloud-only points and the budget line",
    ),
    "fig19": (
        "Fig. 19: the five UUI scenarios (S1-S5) against θ on unseen types",
        "Stacked shares of the five outcome scenarios against the threshold, one panel per calibrator",
    ),
    "fig20": (
        "Fig. 20: the User Upsetness Index against θ on unseen types, minimum marked",
        "UUI against the threshold, one line per calibrator, each minimum marked",
    ),
    "fig21": (
        "Fig. 21: the five UUI scenarios against θ on the 80/20 real-world mix",
        "Stacked shares of the five outcome scenarios on the mix, one panel per calibrator",
    ),
    "fig22": (
        "Fig. 22: the User Upsetness Index against θ on the 80/20 real-world mix",
        "UUI against the threshold on the mix, one line per calibrator, each minimum marked",
    ),
}


def hgn_figures(res: HgnResult, calibrators) -> list[tuple[str, object]]:
    """The paper's Figs. 17-22 (and the mix Pareto plot) of a :func:`compute_hgn` result, as
    (stem, matplotlib Figure) pairs; the caller saves and closes them."""
    cals = list(calibrators)
    sweeps, budget = res.sweeps, res.summary["latency_budget_ms"]
    return [
        _fig_routing_metrics(sweeps, cals, "test"),
        _fig_pareto(res.pareto, "test", "no_deadline", budget),
        _fig_stack(sweeps, cals, "test", "fig19_scenarios_test"),
        _fig_uui(sweeps, cals, "test", "fig20_uui_test"),
        _fig_stack(sweeps, cals, "mix", "fig21_scenarios_mix"),
        _fig_uui(sweeps, cals, "mix", "fig22_uui_mix"),
        _fig_pareto(res.pareto, "mix", "no_deadline", budget),
    ]


def _fig_routing_metrics(sweeps, cals, data):
    plt = _plt()
    metrics = (
        ("precision", "Precision"),
        ("recall", "Recall"),
        ("f1", "F1 score"),
        ("specificity", "Specificity"),
        ("routing_accuracy", "Routing accuracy"),
    )
    fig, axes = plt.subplots(1, 5, figsize=(18, 3.6), sharex=True)
    for ax, (col, label) in zip(axes, metrics):
        for cal in cals:
            df = sweeps[(cal, data, "no_deadline")]
            ax.plot(df["threshold"], df[col], label=_title(cal))
        ax.set_xlabel("threshold θ (edge confidence)")
        ax.set_ylabel(f"{label} (fraction)")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"HGN routing metrics against threshold θ: {DATA_TITLES[data]}", y=1.0)
    fig.tight_layout(rect=(0, 0, 1, 0.93))  # the suptitle sits above the panel titles, never on them
    return f"fig17_routing_metrics_{data}", fig


def _fig_pareto(pareto, data, var, budget):
    plt = _plt()
    pts = pareto[(pareto["data"] == data) & (pareto["variant"] == var)]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for cal, grp in pts.groupby("calibrator", sort=False):
        g = grp.sort_values("threshold")
        ax.plot(g["mean_latency_ms"], 100 * g["accuracy"], ".-", ms=3, lw=0.8, label=f"HGN with {_title(cal)}")
    front = pts[pts["on_front"]].sort_values("mean_latency_ms")
    ax.step(
        front["mean_latency_ms"], 100 * front["accuracy"], where="post", color="black", lw=1.5, label="Pareto front"
    )
    e = pts[pts["is_edge_only"]]
    c = pts[pts["is_cloud_only"]]
    if len(e):
        ax.scatter(
            e["mean_latency_ms"].iloc[:1],
            100 * e["accuracy"].iloc[:1],
            marker="s",
            s=60,
            color="white",
            edgecolors="black",
            linewidths=1.5,
            zorder=5,
            label="edge only",
        )
    if len(c):
        ax.scatter(
            c["mean_latency_ms"].iloc[:1],
            100 * c["accuracy"].iloc[:1],
            marker="^",
            s=70,
            color="black",
            zorder=5,
            label="cloud only",
        )
    ax.axvline(budget, color="grey", ls="--", lw=1, label=f"{budget:g} ms budget")
    ax.set_xlabel("mean latency (ms)")
    ax.set_ylabel("HGN accuracy (%)")
    ax.set_title(f"Accuracy against latency: {DATA_TITLES[data]}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return f"fig18_pareto_{data}", fig


def _fig_stack(sweeps, cals, data, stem):
    plt = _plt()
    ncol = min(2, len(cals))
    nrow = int(np.ceil(len(cals) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(6 * ncol, 3.6 * nrow), squeeze=False)
    for ax, cal in zip(axes.ravel(), cals):
        df = sweeps[(cal, data, "no_deadline")]
        ax.stackplot(df["threshold"], *(100 * df[s] for s in SCENARIOS), labels=_SCENARIO_LABELS, alpha=0.85)
        ax.set_xlabel("threshold θ (edge confidence)")
        ax.set_ylabel("share of samples (%)")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 100)
        ax.set_title(f"HGN with {_title(cal)}")
    for ax in axes.ravel()[len(cals) :]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"UUI scenarios against threshold θ: {DATA_TITLES[data]}")
    fig.tight_layout()
    return stem, fig


def _fig_uui(sweeps, cals, data, stem):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for cal in cals:
        df = sweeps[(cal, data, "no_deadline")]
        s = summarize_uui(df["threshold"], df["uui"])
        # the minimum goes in the legend: labels beside close minima overprinted each other
        (line,) = ax.plot(
            df["threshold"],
            df["uui"],
            label=f"HGN with {_title(cal)}: min {s.minimum:.2f} at θ = {s.argmin_threshold:.2f}",
        )
        ax.scatter([s.argmin_threshold], [s.minimum], color=line.get_color(), edgecolors="black", zorder=5)
    ax.set_xlabel("threshold θ (edge confidence)")
    ax.set_ylabel("UUI (mean penalty per grasp)")
    ax.set_title(f"User Upsetness Index against θ: {DATA_TITLES[data]}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return stem, fig


def _fig_penalty_heatmap(sens):
    plt = _plt()
    cals = list(dict.fromkeys(sens["calibrator"]))
    lates = sorted(sens["late_penalty"].unique())
    incs = sorted(sens["incorrect_penalty"].unique())
    fig, axes = plt.subplots(1, len(cals), figsize=(3.6 * len(cals), 3.4), squeeze=False)
    for ax, cal in zip(axes.ravel(), cals):
        g = sens[sens["calibrator"] == cal]
        grid = np.full((len(lates), len(incs)), np.nan)
        ranks = np.zeros_like(grid)
        for _, r in g.iterrows():
            grid[lates.index(r.late_penalty), incs.index(r.incorrect_penalty)] = r.argmin_threshold
            ranks[lates.index(r.late_penalty), incs.index(r.incorrect_penalty)] = r["rank"]
        im = ax.imshow(grid, vmin=0, vmax=1, cmap="viridis", origin="lower")
        for i in range(len(lates)):
            for j in range(len(incs)):
                ax.text(
                    j,
                    i,
                    f"θ={grid[i, j]:.2f}\nrank {int(ranks[i, j])}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if grid[i, j] < 0.6 else "black",
                )
        ax.set_xticks(range(len(incs)), [f"{v:g}" for v in incs])
        ax.set_yticks(range(len(lates)), [f"{v:g}" for v in lates])
        ax.set_xlabel("incorrect penalty (UUI points)")
        if ax is axes.ravel()[0]:
            ax.set_ylabel("late penalty (UUI points)")
        ax.set_title(f"arg-min θ, {_title(cal)}", fontsize=9)
    fig.colorbar(im, ax=axes.ravel().tolist(), label="arg-min threshold θ")
    return "penalty_sensitivity", fig


# ---------------------------------------------------------------------------------------------
# report.md
# ---------------------------------------------------------------------------------------------
def _context_md(summary: Mapping | None) -> str:
    """The data's own limits, stated before the routing numbers: the two chance lines, the
    label-noise ceiling per split, and whether the data had gaze."""
    if not summary:
        return ""
    from benchmark.reports.scores import chance_and_noise_lines

    lines = ["## The data", "", f"- chance (1/K): {_fmt(summary.get('chance', float('nan')), pct=True)}"]
    lines += [
        f"- {line.split(':', 1)[0].strip()}: {line.split(':', 1)[1].strip()}"
        for line in chance_and_noise_lines(dict(summary), percent=True)
    ]
    if summary.get("focus") == "none":
        lines.append("- **no gaze**: the dataset has no gaze; the focus point was the image centre")
    return "\n".join(lines) + "\n\n"


def _report_md(res: HgnResult, figures: list[str]) -> str:
    s = res.summary
    iv = stats.Interval
    b = s["bootstrap"]
    lines = ["# HGN: edge/cloud routing and user upsetness", ""]
    lat = s["latency"]
    lines += [
        f"Latency: **{lat['name']}** ({s['latency_source']}; "
        + (
            "figures declared in a device profile, not measured here"
            if s["latency_source"] == "declared"
            else "per-sample latency_ms measured by the models"
            if s["latency_source"] == "measured"
            else "measured and declared components"
        )
        + f"). Edge {lat['edge']['mean_ms']:.1f} ms, network {lat['network']['mean_ms']:.1f} ms, "
        f"cloud {lat['cloud']['mean_ms']:.1f} ms (means); kept sample ≈ {lat['mean_kept_ms']:.1f} ms, "
        f"offloaded ≈ {lat['mean_offloaded_ms']:.1f} ms."
        + (f" Devices: edge {lat['edge_device']}, cloud {lat['cloud_device']}." if lat.get("edge_device") else ""),
        "",
        f"Intervals: 95 % percentile bootstrap, {b['n_resamples']} resamples, seed {b['seed']}, resampling "
        f"**{b['unit']}s** ({b['method']} bootstrap).  θ grid 0.00…1.00 (101 points); keep on edge iff conf > θ.",
        f"Penalties S1…S5: {', '.join(f'{p:g}' for p in s['penalties'])}.  Threshold objective: "
        f"`{s['objective']}`; **selected** = θ chosen on seen validation and applied to the reported data, "
        "**oracle** = best θ on the reported data itself (as the paper does).",
        f"Without a hard deadline as in the paper (the {s['latency_budget_ms']:g} ms figure is a budget on the "
        "mean latency), unless marked *deadline*.",
        "",
        "## Edge model: accuracy and calibration error, seen and unseen separately",
        "",
        "Calibrators are fitted on seen validation data, so *ECE seen* after calibration is in-sample; "
        "their error on unseen types is usually larger.  ECE is biased upwards under resampling, so its "
        "percentile interval can lie above the point estimate.",
        "",
        "| calibrator | accuracy seen (val) | accuracy unseen (test) | ECE seen | ECE unseen |",
        "|---|---|---|---|---|",
    ]
    for cal, e in s["edge"].items():
        lines.append(
            f"| {_title(cal)} | {_iv(iv(**e['seen']['accuracy']), pct=True)} | "
            f"{_iv(iv(**e['unseen']['accuracy']), pct=True)} | "
            f"{_iv(iv(**e['seen']['expected_calibration_error']), pct=True)} | "
            f"{_iv(iv(**e['unseen']['expected_calibration_error']), pct=True)} |"
        )
    ca = s["cloud_accuracy"]
    lines += [
        "",
        f"Cloud model accuracy: seen {_iv(iv(**ca['seen']), pct=True)}, unseen "
        f"{_iv(iv(**ca['unseen']), pct=True)}, real-world mix {_iv(iv(**ca['mix']), pct=True)}.",
        "",
    ]
    for data, heading in (
        ("test", "Semantic projection (unseen test), §6.4–6.6"),
        ("mix", "Expected real-world performance (mix), §6.7"),
    ):
        lines += [f"## {heading}", ""]
        if data == "mix":
            m = s["mix"]
            lines += [
                f"Mix: all {m['n_seen_validation']} seen-validation samples + {m['n_unseen_test']} of "
                f"{m['n_unseen_available']} unseen-test samples (seen share {m['achieved_seen_share']:.1%}, "
                f"requested {m['requested_seen_share']:.0%}, seed {m['seed']}; "
                f"{m['n_seen_object_types']} seen and {m['n_unseen_object_types']} unseen object types). "
                + (m["note"] or ""),
                "",
                "The mix contains every seen-validation sample, so here the *selected* θ (chosen on seen "
                "validation) is in-sample for the seen part of the mix; only its unseen part is held out.",
                "",
            ]
        pz = s["pareto"][f"{data}/no_deadline"]
        lines += [
            f"Edge only: accuracy {_fmt(pz['edge_only']['accuracy'], pct=True)}, "
            f"{pz['edge_only']['mean_latency_ms']:.1f} ms; cloud only: accuracy "
            f"{_fmt(pz['cloud_only']['accuracy'], pct=True)}, {pz['cloud_only']['mean_latency_ms']:.1f} ms.",
            "",
        ]
        best = pz["best_under_budget"]
        if best:
            # one edge reference in the whole report: the calibrator's own edge-only accuracy (θ = 0), as in
            # the table below (the Pareto file compares against the uncalibrated edge model instead)
            own = (
                s["calibrators"]
                .get(best["calibrator"], {})
                .get(data, {})
                .get("no_deadline", {})
                .get("selected", {})
                .get("edge_only_accuracy")
            )
            gain = best["accuracy"] - own if own is not None else best["accuracy_gain_vs_edge"]
            lines += [
                f"Best point within a mean latency of {pz['latency_budget_ms']:g} ms: HGN "
                f"with {_title(best['calibrator'])}, θ = {best['threshold']:.2f}, accuracy "
                f"{_fmt(best['accuracy'], pct=True)} ({100 * gain:+.1f} points over its edge-only "
                f"accuracy), {best['mean_latency_ms']:.1f} ms ({best['speedup_vs_cloud']:.1f}× faster than "
                "cloud only) — an oracle choice on this data.",
                "",
            ]
        lines += [
            "Gains are percentage points against the same calibrator's edge-only accuracy (θ = 0: every "
            "sample kept at the edge).",
            "",
            "| calibrator | θ | choice | HGN accuracy | gain vs edge | mean latency | speedup vs cloud | UUI | "
            "UUI drop vs edge | share of possible improvement |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for cal, per in s["calibrators"].items():
            e = per[data]["no_deadline"]
            curve = e["uui_curve"]
            for label in ("selected", "oracle"):
                it = e[label]
                if "accuracy" not in it:
                    lines.append(f"| {_title(cal)} | n/a | {label} | n/a | n/a | n/a | n/a | n/a | n/a | n/a |")
                    continue
                acc_iv = iv(**it["accuracy_interval"])
                gain_iv = iv(**it["accuracy_gain_interval"])
                uui_iv = iv(**it["uui_interval"])
                drop_iv = iv(**it["uui_drop_interval"])
                share = (
                    curve["improvement_share"]
                    if label == "oracle"
                    else (
                        (curve["edge_only"] - it["uui"]) / (curve["maximum"] - curve["minimum"])
                        if curve["maximum"] > curve["minimum"]
                        else float("nan")
                    )
                )
                lines.append(
                    f"| {_title(cal)} | {it['threshold']:.2f} | {label} | {_iv(acc_iv, pct=True)} | "
                    f"{100 * gain_iv.estimate:+.1f} [{100 * gain_iv.low:+.1f}, {100 * gain_iv.high:+.1f}] points | "
                    f"{it['mean_latency_ms']:.1f} ms | {_fmt(it['speedup_vs_cloud'], 2)}× | {_iv(uui_iv)} | "
                    f"{_iv(drop_iv)} | {_fmt(share, pct=True)} |"
                )
        lines.append("")
        for cal, per in s["calibrators"].items():
            e = per[data]["no_deadline"]
            it, curve = e["selected"], e["uui_curve"]
            if "accuracy" not in it:
                continue
            lines.append(
                f"- HGN with {_title(cal)}, selected θ = {it['threshold']:.2f}: accuracy "
                f"{_fmt(it['accuracy'], pct=True)} ({100 * it['accuracy_gain_vs_edge']:+.1f} points over edge only), "
                f"mean latency {it['mean_latency_ms']:.1f} ms ({_fmt(it['speedup_vs_cloud'], 2)}× faster than cloud "
                f"only); UUI {curve['edge_only']:.2f} (edge only) → {it['uui']:.2f}; the oracle minimum is "
                f"{curve['minimum']:.2f} at θ = {curve['argmin_threshold']:.2f} (grid range "
                f"{curve['minimum']:.2f}–{curve['maximum']:.2f})."
            )
        if "deadline" in res.variants:
            lines += ["", f"With a hard {s['deadline_ms']:g} ms deadline (late cloud answers ignored):", ""]
            for cal, per in s["calibrators"].items():
                it = per[data]["deadline"]["selected"]
                if "accuracy" in it:
                    lines.append(
                        f"- HGN with {_title(cal)}, selected θ = {it['threshold']:.2f}: accuracy "
                        f"{_fmt(it['accuracy'], pct=True)}, UUI {it['uui']:.2f}, deadline misses "
                        f"{_fmt(it['deadline_miss_rate'], pct=True)}, mean latency "
                        f"{it['mean_latency_ms']:.1f} ms."
                    )
        lines.append("")
    lines += [
        "## Files",
        "",
        "routing.csv, table4.csv, uui.csv, pareto.csv, penalty_sensitivity.csv, mix.json; "
        "figures: " + ", ".join(f for f in figures if f.endswith(".png")),
        "",
    ]
    return "\n".join(lines)


def write_hgn_report(
    out_dir,
    *,
    sample_ids,
    split,
    object_type,
    labels,
    edge_probs: Mapping[str, np.ndarray],
    cloud_probs=None,
    cloud_pred=None,
    latency: LatencyModel,
    vocabulary,
    config: HgnConfig = HgnConfig(),
    groups=None,
    force: bool = False,
    figures: bool = True,
    context: Mapping | None = None,
) -> HgnResult:
    """Compute the HGN analysis (:func:`compute_hgn`, same arguments) and write its tables,
    figures and report.md into ``out_dir``.

    ``context``: the edge model's score summary; its chance lines, label-noise
    ceilings and focus ("no gaze") are stated at the top of report.md.
    Returns the result; its ``summary`` (with ``"files"``) is what
    ``scores.json`` holds under ``"hgn"``.
    """
    res = compute_hgn(
        sample_ids=sample_ids,
        split=split,
        object_type=object_type,
        labels=labels,
        edge_probs=edge_probs,
        cloud_probs=cloud_probs,
        cloud_pred=cloud_pred,
        latency=latency,
        vocabulary=vocabulary,
        config=config,
        groups=groups,
    )
    return write_hgn_outputs(out_dir, res, list(edge_probs), force=force, figures=figures, context=context)


def write_hgn_outputs(
    out_dir,
    res: HgnResult,
    calibrators: list[str],
    *,
    force: bool = False,
    figures: bool = True,
    context: Mapping | None = None,
) -> HgnResult:
    """Write a computed analysis into ``out_dir`` (tables, mix.json, figures, report.md)."""
    out = Path(out_dir)
    if force or not out.exists():
        prepare_output_dir(out, force=force)
    elif (out / "routing.csv").exists():
        prepare_output_dir(out, force=False)  # raises: earlier HGN results are never overwritten silently
    write_table_atomic(out / "routing.csv", res.routing)
    write_table_atomic(out / "table4.csv", res.table4)
    write_table_atomic(out / "uui.csv", res.uui)
    write_table_atomic(out / "pareto.csv", res.pareto)
    write_table_atomic(out / "penalty_sensitivity.csv", res.penalty_sensitivity)
    s = res.summary
    write_json_atomic(
        out / "mix.json",
        {
            "composition": s["mix"],
            "calibrators": {c: v["mix"] for c, v in s["calibrators"].items()},
            "edge": {c: v["mix"] for c, v in s["edge"].items()},
            "cloud_accuracy": s["cloud_accuracy"]["mix"],
            "pareto": s["pareto"].get("mix/no_deadline"),
        },
    )
    figs: list[str] = []
    if figures:
        for stem, fig in [*hgn_figures(res, calibrators), _fig_penalty_heatmap(res.penalty_sensitivity)]:
            figs += _save(fig, out, stem)
    title, rest = _report_md(res, figs).split("\n", 1)
    write_text_atomic(out / "report.md", f"{title}\n\n{_context_md(context)}{rest.lstrip()}")
    files = [
        "routing.csv",
        "table4.csv",
        "uui.csv",
        "pareto.csv",
        "penalty_sensitivity.csv",
        "mix.json",
        "report.md",
        *figs,
    ]
    summary = dict(s)
    summary["files"] = files
    return replace(res, summary=summary, out=out, files=tuple(files))
