"""The site's overview plots (static SVG, drawn at build time from the tables; no script).

- :func:`sp_vs_conventional`: every entry of a main table at (conventional, SP)
  accuracy with both 95 % intervals, the diagonal (no loss on unseen types) and
  the chance lines (1/K, and the train split's majority class where the scores
  record it);
- :func:`accuracy_latency`: the accuracy–latency plane of the HGN pairs: each
  (pair, calibrator) at its selected θ, with every pair's edge-only and
  cloud-only ends, on the paper's declared latencies.

Each returns the SVG text; the page shows it with alt text and a caption.
"""

from __future__ import annotations

import io
import math

from benchmark.reports.figures import pyplot as _pyplot

PALETTE = ("#1f5fbf", "#c2410c", "#15803d", "#7e22ce", "#b91c1c", "#0e7490", "#a16207", "#4d7c0f")


def _svg(fig) -> str:
    buffer = io.StringIO()
    fig.savefig(buffer, format="svg")
    _pyplot().close(fig)
    return buffer.getvalue()


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def sp_vs_conventional(table, *, majority: float | None = None) -> str:
    """SP (y) against conventional (x) accuracy of a table's entries, in percent."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
    ax.plot([0, 100], [0, 100], color="#9aa5b1", lw=1, ls="--", label="no loss on unseen types")
    chance = 100 * table.chance
    ax.axhline(chance, color="#b45309", lw=1, ls=":", label=f"chance 1/K = {chance:.1f} %")
    ax.axvline(chance, color="#b45309", lw=1, ls=":")
    if majority is not None and _finite(majority):
        ax.axhline(100 * majority, color="#6b7280", lw=1, ls="-.", label=f"train majority class {100 * majority:.1f} %")
    for k, e in enumerate(table.entries):
        sp, conv = e.values["semantic_projection_accuracy"], e.values["conventional_accuracy"]
        if not (_finite(sp.estimate) and _finite(conv.estimate)):
            continue
        colour = PALETTE[k % len(PALETTE)]
        yerr = [[100 * (sp.estimate - sp.low)], [100 * (sp.high - sp.estimate)]] if sp.has_interval else None
        xerr = [[100 * (conv.estimate - conv.low)], [100 * (conv.high - conv.estimate)]] if conv.has_interval else None
        ax.errorbar(100 * conv.estimate, 100 * sp.estimate, xerr=xerr, yerr=yerr, fmt="o", color=colour,
                    ms=6, capsize=3, lw=1.2, label=e.name)
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_xlabel("conventional accuracy, seen types (%)")
    ax.set_ylabel("SP accuracy, unseen types (%)")
    ax.set_title("Seen vs unseen accuracy (95 % intervals)", fontsize=11)
    ax.grid(alpha=0.25)
    ax.legend(fontsize=8, loc="upper left", frameon=False)
    return _svg(fig)


def accuracy_latency(pair_rows: list[dict], ends: dict) -> str:
    """Accuracy on unseen types (y) against mean latency (x, log) of every HGN (pair, calibrator) point.

    ``ends``: pair name -> {"edge_only": (ms, acc), "cloud_only": (ms, acc)} (means over seeds).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    markers = {"raw": "o", "temperature": "s", "dirichlet": "^", "density_aware": "D"}
    pairs = sorted({r["pair"] for r in pair_rows})
    for k, pair in enumerate(pairs):
        colour = PALETTE[k % len(PALETTE)]
        rows = [r for r in pair_rows if r["pair"] == pair]
        end = ends.get(pair) or {}
        xs, ys = [], []
        if end.get("edge_only"):
            xs.append(end["edge_only"][0])
            ys.append(100 * end["edge_only"][1])
        for r in sorted(rows, key=lambda r: r["mean_latency_ms"]):
            if _finite(r["mean_latency_ms"]) and _finite(r["selected_accuracy"]["estimate"]):
                ax.scatter(r["mean_latency_ms"], 100 * r["selected_accuracy"]["estimate"], color=colour,
                           marker=markers.get(r["calibrator"], "o"), s=36, zorder=3)
        if end.get("cloud_only"):
            xs.append(end["cloud_only"][0])
            ys.append(100 * end["cloud_only"][1])
        if len(xs) == 2:
            ax.plot(xs, ys, color=colour, lw=1, ls="--", alpha=0.7)
            ax.scatter(xs[:1], ys[:1], color=colour, marker="<", s=50, zorder=3)
            ax.scatter(xs[1:], ys[1:], color=colour, marker=">", s=50, zorder=3)
        ax.plot([], [], color=colour, lw=2, label=pair)
    for name, marker in markers.items():
        ax.scatter([], [], color="#555", marker=marker, label=f"θ selected, {name}")
    ax.scatter([], [], color="#555", marker="<", label="edge only")
    ax.scatter([], [], color="#555", marker=">", label="cloud only")
    ax.set_xscale("log")
    from matplotlib.ticker import FuncFormatter, LogLocator

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_minor_locator(LogLocator(base=10, subs=()))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.set_xlabel("mean latency per sample (ms, declared devices; log scale)")
    ax.set_ylabel("accuracy on unseen types (%)")
    ax.set_title("HGN routing: accuracy against latency", fontsize=11)
    ax.grid(alpha=0.25, which="both")
    ax.legend(fontsize=7, loc="best", frameon=False)
    return _svg(fig)
