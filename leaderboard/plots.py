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


# ------------------------------------------------------------------ the pair pages' figures, drawn as SVG text
# (the paper's Figs. 17-22 of one pair: matplotlib took ~1 s of one core per pair for its 7 figures and wrote
# ~0.9 MB of glyph paths; these are written directly, text as text, in a few milliseconds)

#: The widths (CSS px) the site shows its figures at, which the figures are drawn for (1 SVG unit = 1 px there):
#: a figure of the pair and model pages (``.figures.large figure``: 560 px less padding and border), a
#: full-width one (Figs. 17, 19, 21: the main column at a 1024 px window), an index plot (``figure.plot``).
NARROW_PX, WIDE_PX, INDEX_PX = 544, 944, 640
#: The smallest font size (px at the width above) of any text in the site's figures.
MIN_FONT_PX = 11

#: Colour-blind-safe colours (Okabe & Ito 2008): the calibrators, the scenarios.
CALIBRATOR_COLOURS = {"raw": "#0072B2", "temperature": "#E69F00", "dirichlet": "#009E73", "density_aware": "#CC79A7"}
_EXTRA_COLOURS = ("#56B4E9", "#D55E00", "#F0E442", "#000000")
SCENARIO_COLOURS = ("#009E73", "#56B4E9", "#E69F00", "#D55E00", "#CC79A7")
SCENARIO_LABELS = ("S1 right", "S2 late", "S3 incorrect", "S4 late + incorrect", "S5 late + wrong override")
SCENARIO_KEYS = ("s1", "s2", "s3", "s4", "s5")


def _calibrator_colour(cals: list, cal: str) -> str:
    if cal in CALIBRATOR_COLOURS:
        return CALIBRATOR_COLOURS[cal]
    others = [c for c in cals if c not in CALIBRATOR_COLOURS]
    return _EXTRA_COLOURS[others.index(cal) % len(_EXTRA_COLOURS)]


def text_width(text: str, size: float) -> float:
    """An estimate of a text's width in px (DejaVu Sans: about 0.6 em a character, a little more is safe)."""
    return 0.62 * size * len(str(text))


def _f(v: float) -> str:
    return f"{v:.1f}"


def _nice_ticks(lo: float, hi: float, most: int = 6) -> list[float]:
    span = hi - lo
    if not (math.isfinite(span) and span > 0):
        return [lo]
    raw = span / most
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return [round(first + i * step, 10) for i in range(int((hi - first) / step + 1e-9) + 1)]


def _log_ticks(lo: float, hi: float) -> list[float]:
    out = []
    for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1):
        for m in (1, 2, 5):
            v = m * 10.0**e
            if lo <= v <= hi:
                out.append(v)
    return out


def _num(v: float) -> str:
    return f"{v:g}"


class _Panel:
    """One plotting box of a chart: data -> px, and the SVG of its frame, ticks, grid and labels."""

    def __init__(self, x0, y0, w, h, xlim, ylim, *, xlog=False):
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlim, self.ylim, self.xlog = xlim, ylim, xlog

    def x(self, v) -> float:
        lo, hi = self.xlim
        if self.xlog:
            v, lo, hi = math.log10(max(v, 1e-12)), math.log10(lo), math.log10(hi)
        return self.x0 + self.w * (v - lo) / (hi - lo)

    def y(self, v) -> float:
        lo, hi = self.ylim
        return self.y0 + self.h * (1 - (v - lo) / (hi - lo))

    def frame(self, *, xticks, yticks, xlabel=None, ylabel=None, title=None, yticklabels=True) -> list[str]:
        out = []
        bottom = self.y0 + self.h
        for t in yticks:
            yy = self.y(t)
            out.append(
                f'<line x1="{_f(self.x0)}" x2="{_f(self.x0 + self.w)}" y1="{_f(yy)}" y2="{_f(yy)}" stroke="#e5e7eb"/>'
            )
            if yticklabels:
                out.append(
                    f'<text x="{_f(self.x0 - 4)}" y="{_f(yy + 4)}" font-size="11" text-anchor="end">{_num(t)}</text>'
                )
        for t in xticks:
            xx = self.x(t)
            out.append(f'<line x1="{_f(xx)}" x2="{_f(xx)}" y1="{_f(self.y0)}" y2="{_f(bottom)}" stroke="#e5e7eb"/>')
            out.append(f'<text x="{_f(xx)}" y="{_f(bottom + 14)}" font-size="11" text-anchor="middle">{_num(t)}</text>')
        out.append(
            f'<rect x="{_f(self.x0)}" y="{_f(self.y0)}" width="{_f(self.w)}" height="{_f(self.h)}" fill="none" '
            'stroke="#374151"/>'
        )
        if xlabel:
            out.append(
                f'<text x="{_f(self.x0 + self.w / 2)}" y="{_f(bottom + 30)}" font-size="11" '
                f'text-anchor="middle">{_esc(xlabel)}</text>'
            )
        if ylabel:
            out.append(
                f'<text transform="translate({_f(self.x0 - 36)} {_f(self.y0 + self.h / 2)}) rotate(-90)" '
                f'font-size="11" text-anchor="middle">{_esc(ylabel)}</text>'
            )
        if title:
            out.append(
                f'<text x="{_f(self.x0 + self.w / 2)}" y="{_f(self.y0 - 7)}" font-size="12" '
                f'text-anchor="middle">{_esc(title)}</text>'
            )
        return out

    def path(self, xs, ys) -> str:
        """An SVG path through the finite points (a gap where a point is not finite)."""
        parts, pen = [], "M"
        for a, b in zip(xs, ys):
            if not (_finite(float(a)) and _finite(float(b))):
                pen = "M"
                continue
            parts.append(f"{pen}{_f(self.x(float(a)))} {_f(self.y(float(b)))}")
            pen = "L"
        return "".join(parts)

    def line(self, xs, ys, colour, *, width=1.6, dash=None, gid=None) -> str:
        d = self.path(xs, ys)
        extra = (f' stroke-dasharray="{dash}"' if dash else "") + (f' id="{_esc(gid)}"' if gid else "")
        return f'<path d="{d}" fill="none" stroke="{colour}" stroke-width="{width}"{extra}/>'


def _marker(kind: str, x: float, y: float, colour: str, *, size=5.0, fill=None, gid=None, title=None) -> str:
    fill = colour if fill is None else fill
    ident = f' id="{_esc(gid)}"' if gid else ""
    tip = f"<title>{_esc(title)}</title>" if title else ""
    common = f'fill="{fill}" stroke="{colour if fill != colour else "#111111"}" stroke-width="1.2"{ident}'
    if kind == "square":
        shape = f'<rect x="{_f(x - size)}" y="{_f(y - size)}" width="{_f(2 * size)}" height="{_f(2 * size)}" {common}'
    elif kind == "triangle":
        a, b = size * 1.1, y + size * 0.8
        pts = f"{_f(x)},{_f(y - size * 1.2)} {_f(x - a)},{_f(b)} {_f(x + a)},{_f(b)}"
        shape = f'<polygon points="{pts}" {common}'
    elif kind == "diamond":
        s = size * 1.25
        pts = f"{_f(x)},{_f(y - s)} {_f(x + s)},{_f(y)} {_f(x)},{_f(y + s)} {_f(x - s)},{_f(y)}"
        shape = f'<polygon points="{pts}" {common}'
    else:
        shape = f'<circle cx="{_f(x)}" cy="{_f(y)}" r="{_f(size)}" {common}'
    return shape + (f">{tip}</{shape.split()[0][1:]}>" if tip else "/>")


def _legend(items: list[tuple[str, str, str]], x0: float, y0: float, width: float) -> tuple[list[str], float]:
    """A legend outside the plot: (kind, colour, label) items laid out in rows within ``width`` px from
    (x0, y0); kind: "line", "dash", "area", "square", "triangle", "circle", "ring". (SVG, its height)."""
    out, x, y, row_h = [], x0, y0 + 12, 17.0
    for kind, colour, label in items:
        w = 26 + text_width(label, 11) + 14
        if x > x0 and x + w > x0 + width:
            x, y = x0, y + row_h
        if kind in ("line", "dash"):
            dash = ' stroke-dasharray="5 3"' if kind == "dash" else ""
            out.append(
                f'<line x1="{_f(x)}" x2="{_f(x + 20)}" y1="{_f(y - 4)}" y2="{_f(y - 4)}" stroke="{colour}" '
                f'stroke-width="2"{dash}/>'
            )
        elif kind == "area":
            out.append(f'<rect x="{_f(x + 3)}" y="{_f(y - 10)}" width="14" height="11" fill="{colour}"/>')
        elif kind == "ring":
            out.append(_marker("circle", x + 10, y - 4, colour, size=4.5, fill="#ffffff"))
        else:
            out.append(_marker(kind, x + 10, y - 4, colour, size=4.5, fill="#ffffff" if kind == "square" else None))
        out.append(f'<text x="{_f(x + 26)}" y="{_f(y)}" font-size="11">{_esc(label)}</text>')
        x += w
    return out, y - y0 + 6


def _legend_height(items, width: float) -> float:
    return _legend(items, 0, 0, width)[1]


def _doc(width: float, height: float, body: list[str], label: str) -> str:
    return _svg_doc(width, height, body, label)


def _theta_axis() -> tuple[tuple[float, float], list[float]]:
    return (0.0, 1.0), [0, 0.2, 0.4, 0.6, 0.8, 1.0]


def routing_metrics_svg(sweeps, cals, data: str, *, data_title: str) -> str:
    """Fig. 17: precision, recall, F1, specificity and routing accuracy against θ, one line per calibrator."""
    metrics = (
        ("precision", "Precision"),
        ("recall", "Recall"),
        ("f1", "F1 score"),
        ("specificity", "Specificity"),
        ("routing_accuracy", "Routing accuracy"),
    )
    width, left, right, gap, top, h = WIDE_PX, 48.0, 10.0, 26.0, 58.0, 170.0
    pw = (width - left - right - gap * (len(metrics) - 1)) / len(metrics)
    items = [("line", _calibrator_colour(cals, c), f"HGN with {CALIBRATOR_TITLES.get(c, c)}") for c in cals]
    legend_y = top + h + 40
    height = legend_y + _legend_height(items, width - left - right) + 4
    body = [
        f'<text x="{_f(width / 2)}" y="20" font-size="13" text-anchor="middle">'
        f"{_esc(f'HGN routing metrics against threshold θ: {data_title}')}</text>"
    ]
    xlim, xticks = _theta_axis()
    for k, (col, label) in enumerate(metrics):
        p = _Panel(left + k * (pw + gap), top, pw, h, xlim, (-0.02, 1.02))
        body += p.frame(
            xticks=[0, 0.5, 1.0],
            yticks=[0, 0.25, 0.5, 0.75, 1.0],
            title=label,
            yticklabels=k == 0,
            ylabel="fraction" if k == 0 else None,
            xlabel="threshold θ",
        )
        for cal in cals:
            df = sweeps[(cal, data, "no_deadline")]
            body.append(
                p.line(
                    df["threshold"].to_numpy(), df[col].to_numpy(), _calibrator_colour(cals, cal), gid=f"{col}-{cal}"
                )
            )
    legend, _ = _legend(items, left, legend_y, width - left - right)
    return _doc(width, height, body + legend, f"HGN routing metrics against θ: {data_title}")


def pareto_svg(pareto, summary, cals, data: str, *, data_title: str, variant: str = "no_deadline") -> str:
    """Fig. 18: accuracy against mean latency as θ moves, one line per calibrator, the Pareto front (id
    ``pareto-front``), the edge-only and cloud-only points, the latency budget, and each calibrator's
    selected θ (filled circle, id ``theta-selected-<calibrator>``) and oracle θ (ring, ``theta-oracle-...``)."""
    pts = pareto[(pareto["data"] == data) & (pareto["variant"] == variant)]
    budget = summary["latency_budget_ms"]
    width, left, right, top, h = NARROW_PX, 58.0, 14.0, 34.0, 270.0
    ms = pts["mean_latency_ms"].to_numpy(dtype=float)
    acc = 100 * pts["accuracy"].to_numpy(dtype=float)
    ok = np.isfinite(ms) & np.isfinite(acc)
    xs = list(ms[ok]) + ([budget] if _finite(budget) else [])
    lo, hi = (min(xs), max(xs)) if xs else (0.0, 1.0)
    pad = 0.05 * (hi - lo or 1.0)
    xlim = (max(lo - pad, 0.0), hi + pad)
    ylo, yhi = (float(acc[ok].min()), float(acc[ok].max())) if ok.any() else (0.0, 100.0)
    ypad = 0.08 * (yhi - ylo or 10.0)
    ylim = (max(ylo - ypad, 0.0), min(yhi + ypad, 100.0) if yhi + ypad > ylo - ypad else ylo + 1)
    curves = summary["calibrators"]
    items = []
    for cal in cals:
        choice = curves.get(cal, {}).get(data, {}).get(variant, {})
        sel, ora = (choice.get("selected") or {}).get("threshold"), (choice.get("oracle") or {}).get("threshold")
        words = []
        if _finite(sel):
            words.append(f"selected θ = {sel:.2f} (dot)")
        if _finite(ora):
            words.append(f"oracle θ = {ora:.2f} (ring)")
        items.append(("line", _calibrator_colour(cals, cal), f"{CALIBRATOR_TITLES.get(cal, cal)}: " + ", ".join(words)))
    items += [
        ("line", "#111111", "Pareto front"),
        ("square", "#111111", "edge only"),
        ("triangle", "#111111", "cloud only"),
    ]
    if _finite(budget):
        items.append(("dash", "#6b7280", f"{budget:g} ms budget"))
    legend_y = top + h + 40
    height = legend_y + _legend_height(items, width - 20) + 4
    p = _Panel(left, top, width - left - right, h, xlim, ylim)
    body = [
        f'<text x="{_f(width / 2)}" y="20" font-size="12" text-anchor="middle">'
        f"{_esc(f'Accuracy against latency: {data_title}')}</text>"
    ]
    body += p.frame(
        xticks=_nice_ticks(*xlim, most=6),
        yticks=_nice_ticks(*ylim, most=6),
        xlabel="mean latency (ms)",
        ylabel="HGN accuracy (%)",
    )
    if _finite(budget) and xlim[0] <= budget <= xlim[1]:
        body.append(
            f'<line id="latency-budget" x1="{_f(p.x(budget))}" x2="{_f(p.x(budget))}" y1="{_f(top)}" '
            f'y2="{_f(top + h)}" stroke="#6b7280" stroke-dasharray="5 3"/>'
        )
    for cal in cals:
        g = pts[pts["calibrator"] == cal].sort_values("threshold")
        colour = _calibrator_colour(cals, cal)
        body.append(
            p.line(
                g["mean_latency_ms"].to_numpy(), 100 * g["accuracy"].to_numpy(), colour, width=1.2, gid=f"curve-{cal}"
            )
        )
    front = pts[pts["on_front"].astype(bool)].sort_values("mean_latency_ms")
    fx, fy = [], []
    for a, b in zip(front["mean_latency_ms"], 100 * front["accuracy"]):
        if fx:  # a step: right at the previous accuracy, then up
            fx.append(a)
            fy.append(fy[-1])
        fx.append(a)
        fy.append(b)
    body.append(p.line(fx, fy, "#111111", width=2.0, gid="pareto-front"))
    for cal in cals:
        colour = _calibrator_colour(cals, cal)
        choice = curves.get(cal, {}).get(data, {}).get(variant, {})
        for kind, fill in (("oracle", "#ffffff"), ("selected", None)):
            point = choice.get(kind) or {}
            x, y = point.get("mean_latency_ms"), point.get("accuracy")
            if _finite(x) and _finite(y):
                body.append(
                    _marker(
                        "circle",
                        p.x(x),
                        p.y(100 * y),
                        colour,
                        size=5.5 if kind == "oracle" else 4.5,
                        fill=fill,
                        gid=f"theta-{kind}-{cal}",
                        title=f"{CALIBRATOR_TITLES.get(cal, cal)}: {kind} θ = "
                        f"{point.get('threshold', float('nan')):.2f}, {100 * y:.1f} % at {x:.1f} ms",
                    )
                )
    for flag, kind, gid in (("is_edge_only", "square", "edge-only"), ("is_cloud_only", "triangle", "cloud-only")):
        e = pts[pts[flag].astype(bool)]
        if len(e):
            x, y = float(e["mean_latency_ms"].iloc[0]), 100 * float(e["accuracy"].iloc[0])
            if _finite(x) and _finite(y):
                body.append(
                    _marker(
                        kind, p.x(x), p.y(y), "#111111", size=5.5, fill="#ffffff" if kind == "square" else None, gid=gid
                    )
                )
    legend, _ = _legend(items, 10, legend_y, width - 20)
    return _doc(width, height, body + legend, f"Accuracy against latency: {data_title}")


def scenarios_svg(sweeps, cals, data: str, *, data_title: str) -> str:
    """Figs. 19 and 21: stacked shares of the five UUI scenarios against θ, one panel per calibrator."""
    width, left, right, gap, top, h = WIDE_PX, 50.0, 12.0, 40.0, 56.0, 170.0
    ncol = min(2, len(cals)) or 1
    nrow = max(1, math.ceil(len(cals) / ncol))
    pw = (width - left - right - gap * (ncol - 1)) / ncol
    row_h = h + 64
    items = [("area", c, label) for c, label in zip(SCENARIO_COLOURS, SCENARIO_LABELS)]
    legend_y = top + nrow * row_h - 20
    height = legend_y + _legend_height(items, width - left - right) + 4
    body = [
        f'<text x="{_f(width / 2)}" y="20" font-size="13" text-anchor="middle">'
        f"{_esc(f'UUI scenarios against threshold θ: {data_title}')}</text>"
    ]
    xlim, xticks = _theta_axis()
    for k, cal in enumerate(cals):
        p = _Panel(left + (k % ncol) * (pw + gap), top + (k // ncol) * row_h, pw, h, xlim, (0.0, 100.0))
        df = sweeps[(cal, data, "no_deadline")]
        th = df["threshold"].to_numpy(dtype=float)
        base = np.zeros(len(th))
        for key, colour in zip(SCENARIO_KEYS, SCENARIO_COLOURS):
            share = np.nan_to_num(100 * df[key].to_numpy(dtype=float))
            upper = base + share
            d = p.path(th, upper) + "L" + p.path(th[::-1], base[::-1])[1:] + "Z"
            body.append(f'<path d="{d}" fill="{colour}" fill-opacity="0.9" stroke="none" id="{key}-{_esc(cal)}"/>')
            base = upper
        body += p.frame(
            xticks=xticks,
            yticks=[0, 25, 50, 75, 100],
            title=f"HGN with {CALIBRATOR_TITLES.get(cal, cal)}",
            xlabel="threshold θ (edge confidence)",
            ylabel="share of samples (%)" if k % ncol == 0 else None,
        )
    legend, _ = _legend(items, left, legend_y, width - left - right)
    return _doc(width, height, body + legend, f"UUI scenarios against θ: {data_title}")


def uui_svg(sweeps, summary, cals, data: str, *, data_title: str) -> str:
    """Figs. 20 and 22: the UUI against θ, one line per calibrator, each minimum marked (and in the legend)."""
    width, left, right, top, h = NARROW_PX, 58.0, 14.0, 34.0, 250.0
    curves = summary["calibrators"]
    values = [v for cal in cals for v in sweeps[(cal, data, "no_deadline")]["uui"].to_numpy(dtype=float) if _finite(v)]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    pad = 0.06 * (hi - lo or 1.0)
    ylim = (lo - pad, hi + pad)
    items = []
    for cal in cals:
        s = curves[cal][data]["no_deadline"]["uui_curve"]
        items.append(
            (
                "line",
                _calibrator_colour(cals, cal),
                f"HGN with {CALIBRATOR_TITLES.get(cal, cal)}: min "
                f"{s['minimum']:.2f} at θ = {s['argmin_threshold']:.2f}",
            )
        )
    legend_y = top + h + 40
    height = legend_y + _legend_height(items, width - 20) + 4
    xlim, xticks = _theta_axis()
    p = _Panel(left, top, width - left - right, h, xlim, ylim)
    body = [
        f'<text x="{_f(width / 2)}" y="20" font-size="12" text-anchor="middle">'
        f"{_esc(f'User Upsetness Index against θ: {data_title}')}</text>"
    ]
    body += p.frame(
        xticks=xticks,
        yticks=_nice_ticks(*ylim, most=6),
        xlabel="threshold θ (edge confidence)",
        ylabel="UUI (mean penalty per grasp)",
    )
    for cal in cals:
        df = sweeps[(cal, data, "no_deadline")]
        colour = _calibrator_colour(cals, cal)
        body.append(p.line(df["threshold"].to_numpy(), df["uui"].to_numpy(), colour, gid=f"uui-{cal}"))
        s = curves[cal][data]["no_deadline"]["uui_curve"]
        if _finite(s["argmin_threshold"]) and _finite(s["minimum"]):
            body.append(
                _marker("circle", p.x(s["argmin_threshold"]), p.y(s["minimum"]), colour, size=4.5, gid=f"uui-min-{cal}")
            )
    legend, _ = _legend(items, 10, legend_y, width - 20)
    return _doc(width, height, body + legend, f"User Upsetness Index against θ: {data_title}")


def pair_svgs(res, cals) -> list[tuple[str, str]]:
    """The pair page's figures (the paper's Figs. 17-22 and the mix's Fig. 18) of a computed
    :class:`~benchmark.hgn.result.HgnResult`, as (stem, SVG text), in the order and with the stems of
    :func:`benchmark.reports.hgn_figures.hgn_figures` (which draws them with matplotlib for the reports)."""
    from benchmark.reports.hgn_figures import DATA_TITLES  # lazy: pandas and the HGN modules

    cals = list(cals)
    s, summary = res.sweeps, res.summary
    return [
        ("fig17_routing_metrics_test", routing_metrics_svg(s, cals, "test", data_title=DATA_TITLES["test"])),
        ("fig18_pareto_test", pareto_svg(res.pareto, summary, cals, "test", data_title=DATA_TITLES["test"])),
        ("fig19_scenarios_test", scenarios_svg(s, cals, "test", data_title=DATA_TITLES["test"])),
        ("fig20_uui_test", uui_svg(s, summary, cals, "test", data_title=DATA_TITLES["test"])),
        ("fig21_scenarios_mix", scenarios_svg(s, cals, "mix", data_title=DATA_TITLES["mix"])),
        ("fig22_uui_mix", uui_svg(s, summary, cals, "mix", data_title=DATA_TITLES["mix"])),
        ("fig18_pareto_mix", pareto_svg(res.pareto, summary, cals, "mix", data_title=DATA_TITLES["mix"])),
    ]
