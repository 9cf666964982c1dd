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
from html import escape

import numpy as np

from benchmark.reports.figures import CALIBRATOR_TITLES
from benchmark.reports.figures import pyplot as _pyplot

#: How many entries (the best ranked) the SP-vs-conventional plot names in its legend; the rest are grey.
LABELLED = 8

PALETTE = ("#1f5fbf", "#c2410c", "#15803d", "#7e22ce", "#b91c1c", "#0e7490", "#a16207", "#4d7c0f")


def figure_svg(fig) -> str:
    """A matplotlib figure as SVG text (the figure is closed).  Deterministic: no date, and the
    element ids hashed with a fixed salt (matplotlib's default salt is a random UUID), so the same
    figure gives the same bytes in any process and the site can be compared file by file."""
    plt = _pyplot()
    buffer = io.StringIO()
    with plt.rc_context({"svg.hashsalt": "spbench-site"}):
        fig.savefig(buffer, format="svg", metadata={"Date": None})
    plt.close(fig)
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
    others = []
    for k, e in enumerate(table.entries):
        sp, conv = e.values["semantic_projection_accuracy"], e.values["conventional_accuracy"]
        if not (_finite(sp.estimate) and _finite(conv.estimate)):
            continue
        if k >= LABELLED:  # beyond the first (best-ranked) few: grey points, no legend line each
            others.append((100 * conv.estimate, 100 * sp.estimate))
            continue
        colour = PALETTE[k % len(PALETTE)]
        yerr = [[100 * (sp.estimate - sp.low)], [100 * (sp.high - sp.estimate)]] if sp.has_interval else None
        xerr = [[100 * (conv.estimate - conv.low)], [100 * (conv.high - conv.estimate)]] if conv.has_interval else None
        ax.errorbar(
            100 * conv.estimate,
            100 * sp.estimate,
            xerr=xerr,
            yerr=yerr,
            fmt="o",
            color=colour,
            ms=6,
            capsize=3,
            lw=1.2,
            label=e.name,
        )
    if others:
        xs, ys = zip(*others)
        ax.scatter(xs, ys, s=12, color="#9ca3af", zorder=1, label=f"{len(others)} more entries (see the table)")
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_xlabel("conventional accuracy, seen types (%)")
    ax.set_ylabel("SP accuracy, unseen types (%)")
    ax.set_title("Seen vs unseen accuracy (95 % intervals)", fontsize=11)
    ax.grid(alpha=0.25)
    ax.legend(fontsize=8, loc="upper left", frameon=False)
    return figure_svg(fig)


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
                ax.scatter(
                    r["mean_latency_ms"],
                    100 * r["selected_accuracy"]["estimate"],
                    color=colour,
                    marker=markers.get(r["calibrator"], "o"),
                    s=36,
                    zorder=3,
                )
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
    from matplotlib.ticker import FuncFormatter, LogLocator  # lazy: matplotlib, the figures extra

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_minor_locator(LogLocator(base=10, subs=()))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.set_xlabel("mean latency per sample (ms, declared devices; log scale)")
    ax.set_ylabel("accuracy on unseen types (%)")
    ax.set_title("HGN routing: accuracy against latency", fontsize=11)
    ax.grid(alpha=0.25, which="both")
    ax.legend(fontsize=7, loc="best", frameon=False)
    return figure_svg(fig)


# ------------------------------------------------------------------ model-page figures, drawn as SVG text
# (matplotlib took ~1 s per figure: 3 figures per seed made it most of a build's time; these take ~1 ms)


def _esc(text) -> str:
    return escape(str(text), quote=True)


def _svg_doc(width: float, height: float, body: list[str], label: str) -> str:
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{height:.0f}" '
        f'viewBox="0 0 {width:.0f} {height:.0f}" role="img" aria-label="{_esc(label)}" '
        'font-family="DejaVu Sans, Arial, sans-serif">\n<rect width="100%" height="100%" fill="#ffffff"/>\n'
        + "\n".join(body)
        + "\n</svg>\n"
    )


def reliability_svg(tables: dict, *, side: str) -> str:
    """Reliability diagrams (paper Fig. 16), one panel per calibrator: accuracy per confidence bin as bars,
    the gap to the bin's mean confidence hatched, the diagonal, each bin's sample count above its bar.
    ``tables``: calibrator -> (:class:`benchmark.metrics.Reliability`, ECE)."""
    size, left, top, gap = 260.0, 52.0, 44.0, 76.0
    width = left + len(tables) * (size + gap) + 10
    height = top + size + 58
    body = [
        '<defs><pattern id="hatch" width="5" height="5" patternUnits="userSpaceOnUse" '
        'patternTransform="rotate(45)"><line x1="0" y1="0" x2="0" y2="5" stroke="#dd8452" stroke-width="2"/>'
        "</pattern></defs>"
    ]
    for k, (name, (table, ece)) in enumerate(tables.items()):
        x0 = left + k * (size + gap)

        def x(v, x0=x0):
            return x0 + size * float(v)

        def y(v):
            return top + size * (1 - float(v))

        title = f"{CALIBRATOR_TITLES.get(name, name)} ({side})"
        ece_text = f"{100 * ece:.1f} %" if _finite(ece) else "n/a"
        body.append(
            f'<text x="{x0 + size / 2:.1f}" y="{top - 24:.1f}" font-size="12" text-anchor="middle">{_esc(title)}</text>'
        )
        body.append(
            f'<text x="{x0 + size / 2:.1f}" y="{top - 9:.1f}" font-size="11" text-anchor="middle" '
            f'fill="#444">ECE = {ece_text}</text>'
        )
        for t in (0, 0.25, 0.5, 0.75, 1):
            body.append(f'<line x1="{x0:.1f}" x2="{x0 + size:.1f}" y1="{y(t):.1f}" y2="{y(t):.1f}" stroke="#e5e7eb"/>')
            body.append(f'<text x="{x0 - 5:.1f}" y="{y(t) + 4:.1f}" font-size="10" text-anchor="end">{t:g}</text>')
            body.append(
                f'<text x="{x(t):.1f}" y="{top + size + 15:.1f}" font-size="10" text-anchor="middle">{t:g}</text>'
            )
        for lo, hi, n, conf, acc in zip(table.lower, table.upper, table.count, table.mean_confidence, table.accuracy):
            if not n:
                continue
            bx, bw = x(lo) + 1, max(x(hi) - x(lo) - 2, 1)
            body.append(
                f'<rect x="{bx:.1f}" y="{y(acc):.1f}" width="{bw:.1f}" height="{size * acc:.1f}" '
                f'fill="#4c72b0" stroke="#1f2937" stroke-width="0.6"><title>bin ({lo:.2f}, {hi:.2f}]: '
                f"{int(n)} samples, accuracy {100 * acc:.1f} %, mean confidence {100 * conf:.1f} %"
                "</title></rect>"
            )
            low, high = sorted((float(acc), float(conf)))
            if high - low > 1e-9:
                body.append(
                    f'<rect x="{bx:.1f}" y="{y(high):.1f}" width="{bw:.1f}" '
                    f'height="{size * (high - low):.1f}" fill="url(#hatch)" fill-opacity="0.8" '
                    'stroke="#dd8452" stroke-width="0.6"/>'
                )
            body.append(
                f'<text x="{bx + bw / 2:.1f}" y="{max(y(max(acc, conf)) - 3, top + 8):.1f}" font-size="8" '
                f'text-anchor="middle" fill="#374151">{int(n)}</text>'
            )
        body.append(
            f'<line x1="{x(0):.1f}" y1="{y(0):.1f}" x2="{x(1):.1f}" y2="{y(1):.1f}" stroke="#111" '
            'stroke-dasharray="5 3"/>'
        )
        body.append(
            f'<rect x="{x0:.1f}" y="{top:.1f}" width="{size:.1f}" height="{size:.1f}" fill="none" stroke="#111"/>'
        )
        body.append(
            f'<text x="{x0 + size / 2:.1f}" y="{top + size + 32:.1f}" font-size="11" '
            'text-anchor="middle">confidence S(x) (max probability)</text>'
        )
        body.append(
            f'<text transform="translate({x0 - 36:.1f} {top + size / 2:.1f}) rotate(-90)" font-size="11" '
            'text-anchor="middle">accuracy (fraction correct)</text>'
        )
    ly = top + size + 48
    body.append(
        f'<rect x="{left:.1f}" y="{ly - 9:.1f}" width="12" height="9" fill="#4c72b0"/>'
        f'<text x="{left + 16:.1f}" y="{ly:.1f}" font-size="10">accuracy per bin (count above)</text>'
        f'<rect x="{left + 190:.1f}" y="{ly - 9:.1f}" width="12" height="9" fill="url(#hatch)" '
        f'stroke="#dd8452"/><text x="{left + 206:.1f}" y="{ly:.1f}" font-size="10">gap to confidence'
        f'</text><line x1="{left + 320:.1f}" x2="{left + 340:.1f}" y1="{ly - 4:.1f}" y2="{ly - 4:.1f}" '
        f'stroke="#111" stroke-dasharray="5 3"/><text x="{left + 344:.1f}" y="{ly:.1f}" font-size="10">'
        "perfect calibration</text>"
    )
    return _svg_doc(width, height + 6, body, f"Reliability diagrams on {side} types")


def _blue(share: float) -> str:
    """White (0) to dark blue (1)."""
    if not _finite(share):
        return "#f3f4f6"
    lo, hi = (255, 255, 255), (8, 48, 107)
    return "#" + "".join(f"{round(a + (b - a) * share):02x}" for a, b in zip(lo, hi))


def confusion_svg(matrix, names, *, title: str) -> str:
    """Row-normalised confusion matrix (rows: true grasp type, columns: predicted), counts in the cells."""
    matrix = np.asarray(matrix)
    k = len(names)
    cell, left, top = 30.0, 150.0, 40.0
    support = matrix.sum(axis=1)
    size = k * cell
    width, height = left + size + 20, top + size + 150
    body = [f'<text x="{left + size / 2:.1f}" y="20" font-size="12" text-anchor="middle">{_esc(title)}</text>']
    for i in range(k):
        for j in range(k):
            share = matrix[i, j] / support[i] if support[i] else float("nan")
            x, y = left + j * cell, top + i * cell
            body.append(
                f'<rect x="{x:.1f}" y="{y:.1f}" width="{cell:.1f}" height="{cell:.1f}" '
                f'fill="{_blue(share)}" stroke="#ffffff"><title>true {_esc(names[i])}, predicted '
                f"{_esc(names[j])}: {int(matrix[i, j])} of {int(support[i])}</title></rect>"
            )
            if matrix[i, j]:
                colour = "#ffffff" if share > 0.6 else "#111111"
                body.append(
                    f'<text x="{x + cell / 2:.1f}" y="{y + cell / 2 + 3.5:.1f}" font-size="9" '
                    f'text-anchor="middle" fill="{colour}">{int(matrix[i, j])}</text>'
                )
        body.append(
            f'<text x="{left - 6:.1f}" y="{top + i * cell + cell / 2 + 4:.1f}" font-size="10" '
            f'text-anchor="end">{_esc(names[i])}</text>'
        )
        cx = left + i * cell + cell / 2
        body.append(
            f'<text transform="translate({cx + 3:.1f} {top + size + 8:.1f}) rotate(-60)" font-size="10" '
            f'text-anchor="end">{_esc(names[i])}</text>'
        )
    body.append(
        f'<text x="{left + size / 2:.1f}" y="{height - 6:.1f}" font-size="11" text-anchor="middle">'
        "predicted grasp type (cells: counts; colour: share of the true class)</text>"
    )
    body.append(
        f'<text transform="translate(14 {top + size / 2:.1f}) rotate(-90)" font-size="11" '
        'text-anchor="middle">true grasp type</text>'
    )
    return _svg_doc(width, height, body, title)
