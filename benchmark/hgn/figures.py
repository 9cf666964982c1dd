"""The HGN figures: the paper's Figs. 17–22 (routing metrics, accuracy against latency, UUI
scenarios and UUI against θ, on unseen types and on the real-world mix) and a penalty heat map,
drawn from a computed :class:`~spbench.hgn.result.HgnResult` (matplotlib Agg).

They only draw: every number they show is read from the result (its sweeps, its Pareto
table, its summary), none is recomputed here; :mod:`spbench.hgn.report` saves them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from spbench.hgn.result import HgnResult
from spbench.hgn.uui import SCENARIOS
from spbench.io import write_with
from spbench.scoring.figures import CALIBRATOR_TITLES, pyplot

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: (calibrator, data, variant) -> one θ sweep (:attr:`HgnResult.sweeps`).
Sweeps = Mapping[tuple[str, str, str], pd.DataFrame]
#: calibrator -> data -> variant -> its summary entry (``HgnSummary['calibrators']``: a
#: :class:`~spbench.hgn.summary.VariantEntry` each, read here as a mapping).
Curves = Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]]

__all__ = ["DATA_TITLES", "FIGURE_TEXT", "calibrator_title", "hgn_figures", "penalty_heatmap", "save_hgn_figure"]

DATA_TITLES = {
    "test": "unseen types, test split",
    "val": "seen types, validation split",
    "mix": "real-world mix, 80 % seen / 20 % unseen",
}
_SCENARIO_LABELS = ("S1 right", "S2 late", "S3 incorrect", "S4 late + incorrect", "S5 late + wrong override")


def calibrator_title(name: str) -> str:
    """The calibrator's title in figures and reports (:data:`~spbench.scoring.figures.CALIBRATOR_TITLES`)."""
    return CALIBRATOR_TITLES.get(name, name)


_title = calibrator_title


def save_hgn_figure(fig: Figure, out: Path, stem: str) -> list[str]:
    """Save ``fig`` as ``out/stem.png`` and ``.svg`` atomically (130 dpi, tight box), close it; the file names."""
    plt = pyplot()
    names = []
    for fmt in ("png", "svg"):
        target = out / f"{stem}.{fmt}"

        def save(tmp: Path, fmt: str = fmt) -> None:
            with plt.rc_context({"svg.fonttype": "none"}):  # SVG text as text: smaller, searchable
                fig.savefig(tmp, format=fmt, dpi=130, bbox_inches="tight")

        write_with(target, save)
        names.append(target.name)
    plt.close(fig)
    return names


FIGURE_TEXT = {
    "fig17": (
        "Fig. 17: routing precision, recall, F1, specificity and routing accuracy against θ",
        "Five panels of routing metrics against the edge-confidence threshold, one line per calibrator",
    ),
    "fig18": (
        "Fig. 18: accuracy against mean latency as θ moves; the Pareto front, the latency budget and each "
        "calibrator's selected θ (dot) and oracle θ (ring)",
        "Accuracy against mean latency for every threshold and calibrator, with the Pareto front, the "
        "edge-only and cloud-only points, the budget line, and each calibrator's selected and oracle threshold "
        "marked",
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


def hgn_figures(res: HgnResult, calibrators: Iterable[str]) -> list[tuple[str, Figure]]:
    """The paper's Figs. 17-22 (and the mix Pareto plot) of a :func:`~spbench.hgn.result.compute_hgn` result, as
    (stem, matplotlib Figure) pairs; the caller saves and closes them."""
    cals = list(calibrators)
    sweeps, budget = res.sweeps, res.summary["latency_budget_ms"]
    curves = res.summary["calibrators"]  # calibrator -> data -> variant -> {"uui_curve": ..., ...}
    return [
        _fig_routing_metrics(sweeps, cals, "test"),
        _fig_pareto(res.pareto, "test", "no_deadline", budget, curves),
        _fig_stack(sweeps, cals, "test", "fig19_scenarios_test"),
        _fig_uui(sweeps, curves, cals, "test", "fig20_uui_test"),
        _fig_stack(sweeps, cals, "mix", "fig21_scenarios_mix"),
        _fig_uui(sweeps, curves, cals, "mix", "fig22_uui_mix"),
        _fig_pareto(res.pareto, "mix", "no_deadline", budget, curves),
    ]


#: Fig. 17's panels: (column of the routing sweep, title), for the report's figure and the site's.
ROUTING_METRICS = (
    ("precision", "Precision"),
    ("recall", "Recall"),
    ("f1", "F1 score"),
    ("specificity", "Specificity"),
    ("routing_accuracy", "Routing accuracy"),
)


def _fig_routing_metrics(sweeps: Sweeps, cals: Sequence[str], data: str) -> tuple[str, Figure]:
    plt = pyplot()
    metrics = ROUTING_METRICS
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


def _fig_pareto(
    pareto: pd.DataFrame, data: str, var: str, budget: float, curves: Curves | None = None
) -> tuple[str, Figure]:
    """Fig. 18: one line per calibrator as θ moves, the Pareto front (gid ``pareto-front``), the edge-only
    and cloud-only points, the budget, and each calibrator's selected θ (a filled dot, gid
    ``theta-selected-<calibrator>``) and oracle θ (a ring, ``theta-oracle-<calibrator>``), read from the
    result's summary (``curves``: calibrator -> data -> variant -> {"selected", "oracle"}); the key below
    the axes, never over the data."""
    plt = pyplot()
    pts = pareto[(pareto["data"] == data) & (pareto["variant"] == var)]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for cal, grp in pts.groupby("calibrator", sort=False):
        g = grp.sort_values("threshold")
        (line,) = ax.plot(g["mean_latency_ms"], 100 * g["accuracy"], "-", lw=1.0, label=f"HGN with {_title(cal)}")
        choice = ((curves or {}).get(cal) or {}).get(data, {}).get(var, {})
        for kind, face in (("selected", line.get_color()), ("oracle", "none")):
            point = choice.get(kind) or {}
            if np.isfinite(point.get("mean_latency_ms", np.nan)) and np.isfinite(point.get("accuracy", np.nan)):
                (mark,) = ax.plot(
                    [point["mean_latency_ms"]],
                    [100 * point["accuracy"]],
                    ls="none",
                    marker="o",
                    ms=6 if kind == "selected" else 9,
                    mfc=face,
                    mec=line.get_color() if kind == "oracle" else "black",
                    mew=1.3,
                    zorder=6,
                    label=f"{_title(cal)}: {kind} θ = {point['threshold']:.2f}",
                )
                mark.set_gid(f"theta-{kind}-{cal}")
    front = pts[pts["on_front"]].sort_values("mean_latency_ms")
    (step,) = ax.step(
        front["mean_latency_ms"], 100 * front["accuracy"], where="post", color="black", lw=1.5, label="Pareto front"
    )
    step.set_gid("pareto-front")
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
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    return f"fig18_pareto_{data}", fig


def _fig_stack(sweeps: Sweeps, cals: Sequence[str], data: str, stem: str) -> tuple[str, Figure]:
    plt = pyplot()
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


def _fig_uui(sweeps: Sweeps, curves: Curves, cals: Sequence[str], data: str, stem: str) -> tuple[str, Figure]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for cal in cals:
        df = sweeps[(cal, data, "no_deadline")]
        s = curves[cal][data]["no_deadline"]["uui_curve"]  # the result's UUI summary of this curve
        # the minimum goes in the legend: labels beside close minima overprinted each other
        (line,) = ax.plot(
            df["threshold"],
            df["uui"],
            label=f"HGN with {_title(cal)}: min {s['minimum']:.2f} at θ = {s['argmin_threshold']:.2f}",
        )
        ax.scatter([s["argmin_threshold"]], [s["minimum"]], color=line.get_color(), edgecolors="black", zorder=5)
    ax.set_xlabel("threshold θ (edge confidence)")
    ax.set_ylabel("UUI (mean penalty per grasp)")
    ax.set_title(f"User Upsetness Index against θ: {DATA_TITLES[data]}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return stem, fig


def penalty_heatmap(sens: pd.DataFrame) -> tuple[str, Figure]:
    """The arg-min θ (and the calibrator's rank) over the penalty grid, one panel per calibrator."""
    plt = pyplot()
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
