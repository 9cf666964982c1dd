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
import re
from collections.abc import Iterable, Mapping, Sequence
from html import escape
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from spbench.hgn.figures import ROUTING_METRICS
from spbench.scoring.figures import CALIBRATOR_TITLES
from spbench.scoring.figures import pyplot as _pyplot

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from spbench.hgn.result import HgnResult
    from spbench.hgn.summary import HgnSummary
    from spbench.leaderboard.tables import Table
    from spbench.scoring.metrics import Reliability


def figure_svg(fig: Figure) -> str:
    """A matplotlib figure as SVG (the figure is closed): text as ``<text>``, width and height in px (the
    figure's size in inches x 72, the size it is drawn for).  Deterministic: no date, and the
    element ids hashed with a fixed salt (matplotlib's default salt is a random UUID), so the same
    figure gives the same bytes in any process and the site can be compared file by file."""
    plt = _pyplot()
    buffer = io.StringIO()
    # text as <text> (not glyph paths); at 72 dpi 1 pt of the figure is 1 px of its declared width
    with plt.rc_context({"svg.hashsalt": "spbench-site", "svg.fonttype": "none"}):
        fig.savefig(buffer, format="svg", metadata={"Date": None}, dpi=72)
    plt.close(fig)
    head, _, rest = buffer.getvalue().partition("<svg ")
    opening, _, body = rest.partition(">")
    opening = re.sub(r'(width|height)="([0-9.]+)pt"', r'\1="\2"', opening)
    return f"{head}<svg {opening}>{body}"


def _finite(x: object) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _spread(targets: list[float], gap: float, lo: float, hi: float) -> list[float]:
    """Positions as close as they can be (least squares) to ``targets`` (ascending) with at least ``gap``
    between neighbours, within [lo, hi]: isotonic regression (pool adjacent violators) of the targets less
    k * gap, clipped to the bounds."""
    n = len(targets)
    shifted = [t - k * gap for k, t in enumerate(targets)]
    blocks: list[list[float]] = []  # [mean, count]
    for v in shifted:
        blocks.append([v, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            (m2, c2), (m1, c1) = blocks.pop(), blocks.pop()
            blocks.append([(m1 * c1 + m2 * c2) / (c1 + c2), c1 + c2])
    z = [m for m, c in blocks for _ in range(int(c))]
    top, bottom = lo, max(lo, hi - (n - 1) * gap)
    return [min(max(v, top), bottom) + k * gap for k, v in enumerate(z)]


def place_labels(
    anchors: Sequence[tuple[float, float]],
    texts: Sequence[str],
    bounds: tuple[float, float, float, float],
    *,
    size: float = 11.0,
) -> list[tuple[float, float, str]]:
    """Direct labels beside points, nudged apart: ``anchors`` the points (px), ``texts`` their labels,
    ``bounds`` (x0, y0, x1, y1) the box the labels stay in.  Each label starts to the right of its point
    (to the left where it would leave the box); labels whose horizontal extents overlap (transitively) form
    a column, spread vertically as little as they can so that none overlaps another (:func:`_spread`).
    (x, baseline y, anchor: "start" or "end") each; deterministic (plain arithmetic in a fixed order)."""
    x0, y0, x1, y1 = bounds
    h = size + 3
    boxes = []
    for k, ((px, py), text) in enumerate(zip(anchors, texts)):
        w = text_width(text, size)
        left = px + 7 + w > x1
        bx = max(px - 7 - w if left else px + 7, x0)
        boxes.append({"k": k, "x": bx, "w": w, "left": left, "target": py - h / 2})
    groups: list[list[dict[str, Any]]] = [[b] for b in boxes]  # merged only where two labels collide
    for _ in range(len(boxes)):
        for group in groups:
            group.sort(key=lambda b: (b["target"], b["k"]))
            for b, y in zip(group, _spread([b["target"] for b in group], h, y0, y1 - h)):
                b["y"] = y
        hit = next(
            (
                (g, o)
                for g, group in enumerate(groups)
                for o in range(g + 1, len(groups))
                for a in group
                for b in groups[o]
                if a["x"] < b["x"] + b["w"] and b["x"] < a["x"] + a["w"] and abs(a["y"] - b["y"]) < h - 1e-9
            ),
            None,
        )
        if hit is None:
            break
        g, o = hit
        groups[g] += groups.pop(o)
    return [
        (b["x"] + (b["w"] if b["left"] else 0), b["y"] + h - 4, "end" if b["left"] else "start")
        for b in sorted(boxes, key=lambda b: b["k"])
    ]


def _labels_svg(
    anchors: Sequence[tuple[float, float]],
    texts: Sequence[str],
    placed: Sequence[tuple[float, float, str]],
    *,
    size: float = 11.0,
    colours: Mapping[int, str] | None = None,
) -> list[str]:
    """The labels of :func:`place_labels`, each with a thin leader line to its point when it was moved away."""
    out = []
    for k, ((px, py), text, (lx, ly, anchor)) in enumerate(zip(anchors, texts, placed)):
        cy = ly - size / 2 + 2
        colour = (colours or {}).get(k, "#6b7280")
        if abs(cy - py) > 6:
            ex = lx - 2 if anchor == "start" else lx + 2
            out.append(
                f'<line x1="{_f(px)}" y1="{_f(py)}" x2="{_f(ex)}" y2="{_f(cy)}" stroke="{colour}" stroke-width="1"/>'
            )
        out.append(
            f'<text x="{_f(lx)}" y="{_f(ly)}" font-size="{size:g}" text-anchor="{anchor}" fill="#111111" '
            f'class="label">{_esc(text)}</text>'
        )
    return out


XML_HEAD = '<?xml version="1.0" encoding="utf-8" standalone="no"?>\n'


def _range(values: Iterable[float], *, step: float = 10.0, lo: float = 0.0, hi: float = 100.0) -> tuple[float, float]:
    vals = [v for v in values if _finite(v)]
    if not vals:
        return lo, hi
    a, b = math.floor(min(vals) / step) * step, math.ceil(max(vals) / step) * step
    return max(a, lo), min(b if b > a else a + step, hi)


def sp_vs_conventional(table: Table, *, majority: float | None = None) -> str:
    """SP (y) against conventional (x) accuracy of a table's entries, in percent, 95 % intervals as error
    bars, every entry named beside its point (labels nudged apart, a leader line where one moved), the
    diagonal (no loss on unseen types), the chance lines (1/K and the train majority class; ``majority``,
    else the table's) and, where the labels are noisy, the label-noise ceiling on unseen types (the
    table's ``noise_ceiling``); drawn for :data:`INDEX_PX` px."""
    chance = 100 * table.chance
    if majority is None:
        majority = getattr(table, "majority", None)
    ceiling = getattr(table, "noise_ceiling", None)
    ceiling = 100 * ceiling if ceiling is not None and _finite(ceiling) and ceiling < 1 else None
    points = []
    for e in table.entries:
        sp, conv = e.values["semantic_projection_accuracy"], e.values["conventional_accuracy"]
        if _finite(sp.estimate) and _finite(conv.estimate):
            points.append((e.name, conv, sp))
    spread = [chance] + ([100 * majority] if majority is not None and _finite(majority) else [])
    spread += [ceiling] if ceiling is not None else []
    for _, conv, sp in points:
        for v in (conv, sp):
            spread += [100 * v.estimate] + ([100 * v.low, 100 * v.high] if v.has_interval else [])
    lo, hi = _range(spread)
    width, height, left, right, top = INDEX_PX, 500.0, 56.0, 16.0, 34.0
    items = [
        ("dash", "#9aa5b1", "no loss on unseen types (diagonal)"),
        ("dash", "#b45309", f"chance 1/K = {chance:.1f} %"),
    ]
    if majority is not None and _finite(majority):
        items.append(("dash", "#6b7280", f"train majority class {100 * majority:.1f} %"))
    if ceiling is not None:
        items.append(("dash", "#7c3aed", f"label-noise ceiling (unseen) {ceiling:.1f} %"))
    legend_h = _legend_height(items, width - 20)
    h = height - top - 44 - legend_h - 4
    p = _Panel(left, top, width - left - right, h, (lo, hi), (lo, hi))
    body = [
        f'<text x="{_f(width / 2)}" y="20" font-size="13" text-anchor="middle">'
        "Seen vs unseen accuracy (95 % intervals)</text>"
    ]
    ticks = _nice_ticks(lo, hi, most=6)
    body += p.frame(
        xticks=ticks,
        yticks=ticks,
        xlabel="conventional accuracy, seen types (%)",
        ylabel="SP accuracy, unseen types (%)",
    )
    body.append(
        f'<line id="diagonal" x1="{_f(p.x(lo))}" y1="{_f(p.y(lo))}" x2="{_f(p.x(hi))}" y2="{_f(p.y(hi))}" '
        'stroke="#9aa5b1" stroke-dasharray="5 3"/>'
    )
    if lo <= chance <= hi:
        body.append(
            f'<line id="chance" x1="{_f(p.x(lo))}" x2="{_f(p.x(hi))}" y1="{_f(p.y(chance))}" y2="{_f(p.y(chance))}" '
            f'stroke="#b45309" stroke-dasharray="2 3"/><line x1="{_f(p.x(chance))}" x2="{_f(p.x(chance))}" '
            f'y1="{_f(p.y(lo))}" y2="{_f(p.y(hi))}" stroke="#b45309" stroke-dasharray="2 3"/>'
        )
    if majority is not None and _finite(majority) and lo <= 100 * majority <= hi:
        m = p.y(100 * majority)
        body.append(
            f'<line id="majority" x1="{_f(p.x(lo))}" x2="{_f(p.x(hi))}" y1="{_f(m)}" y2="{_f(m)}" stroke="#6b7280" '
            'stroke-dasharray="6 2 1 2"/>'
        )
    if ceiling is not None and lo <= ceiling <= hi:
        c = p.y(ceiling)
        body.append(
            f'<line id="noise-ceiling" x1="{_f(p.x(lo))}" x2="{_f(p.x(hi))}" y1="{_f(c)}" y2="{_f(c)}" '
            'stroke="#7c3aed" stroke-dasharray="8 3"/>'
        )
    anchors, names = [], []
    for name, conv, sp in points:
        cx, cy = p.x(100 * conv.estimate), p.y(100 * sp.estimate)
        bars = []
        if conv.has_interval:
            bars.append((p.x(100 * conv.low), cy, p.x(100 * conv.high), cy))
        if sp.has_interval:
            bars.append((cx, p.y(100 * sp.low), cx, p.y(100 * sp.high)))
        for a, b, c, d in bars:
            body.append(
                f'<line x1="{_f(a)}" y1="{_f(b)}" x2="{_f(c)}" y2="{_f(d)}" stroke="#56B4E9" stroke-width="1.2"/>'
            )
        body.append(
            _marker(
                "circle",
                cx,
                cy,
                "#0072B2",
                size=4.0,
                title=f"{name}: SP {100 * sp.estimate:.1f} %, conventional {100 * conv.estimate:.1f} %",
            )
        )
        anchors.append((cx, cy))
        names.append(name)
    placed = place_labels(anchors, names, (p.x0 + 2, p.y0 + 2, p.x0 + p.w - 2, p.y0 + p.h - 2))
    body += _labels_svg(anchors, names, placed)
    legend, _ = _legend(items, 10, top + h + 40, width - 20)
    return XML_HEAD + _svg_doc(width, height, body + legend, "SP against conventional accuracy of every entry")


#: Colour-blind-safe colours of the HGN pairs (Paul Tol's "muted" scheme); beyond its 9 colours, a pair
#: takes the next marker shape with the colours again, so no two pairs share (colour, shape).
PAIR_COLOURS = ("#332288", "#88CCEE", "#44AA99", "#117733", "#999933", "#DDCC77", "#CC6677", "#882255", "#AA4499")
PAIR_MARKERS = ("circle", "square", "triangle", "diamond")


def pair_style(k: int) -> tuple[str, str]:
    """(colour, marker shape) of the k-th pair of the HGN plot."""
    return PAIR_COLOURS[k % len(PAIR_COLOURS)], PAIR_MARKERS[(k // len(PAIR_COLOURS)) % len(PAIR_MARKERS)]


def _front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The (latency, accuracy) points no other point beats (as fast and as accurate, better in one), by latency."""
    keep = [(m, a) for m, a in points if not any(b >= a and n <= m and (b > a or n < m) for n, b in points)]
    return sorted(set(keep))


def accuracy_latency(pair_rows: list[dict[str, Any]], ends: dict[str, Any]) -> str:
    """Accuracy on unseen types (y) against mean latency (x, log) of the HGN pairs at their selected θ: one
    colour (and, past the palette, shape) per pair, its chosen calibrator (``row["chosen"]``) large and named
    beside it, the other calibrators small; the Pareto front of the pairs (``row["pareto"]`` where the rows
    carry it, else the front of the chosen points) as a step line (id ``pareto-front``); the entries'
    edge-only and cloud-only points in grey; drawn for :data:`INDEX_PX` px, every key outside the axes.

    ``ends``: pair name -> {"edge_only": (ms, acc), "cloud_only": (ms, acc)} (means over seeds).
    """
    rows = [r for r in pair_rows if _finite(r["mean_latency_ms"]) and _finite(r["selected_accuracy"]["estimate"])]
    pairs = sorted({r["pair"] for r in pair_rows})
    by_pair = {name: [r for r in rows if r["pair"] == name] for name in pairs}
    lead: dict[str, dict[str, Any]] = {}
    for name, pair_items in by_pair.items():
        if pair_items:
            chosen = [r for r in pair_items if r.get("chosen")]
            lead[name] = chosen[0] if chosen else max(pair_items, key=lambda r: r["selected_accuracy"]["estimate"])
    clouds = sorted({(r.get("cloud") or r["pair"].split("+", 1)[-1]) for r in pair_rows})
    one_cloud = len(clouds) == 1

    def short(name: str) -> str:
        row = by_pair[name][0] if by_pair.get(name) else None
        return (row.get("edge") or name.split("+", 1)[0]) if one_cloud and row else name.replace("+", " + ")

    end_points: dict[tuple[str, str], Any] = {}
    for name in pairs:
        for kind, entry in (("edge_only", name.split("+", 1)[0]), ("cloud_only", name.split("+", 1)[-1])):
            point = (ends.get(name) or {}).get(kind)
            if point and _finite(point[0]) and _finite(point[1]):
                end_points.setdefault((kind, entry), point)
    xs = [r["mean_latency_ms"] for r in rows] + [pt[0] for pt in end_points.values()]
    ys = [100 * r["selected_accuracy"]["estimate"] for r in rows] + [100 * pt[1] for pt in end_points.values()]
    xs = [x for x in xs if x > 0]
    xlim = (10 ** math.floor(math.log10(min(xs))), 10 ** math.ceil(math.log10(max(xs)))) if xs else (1.0, 1000.0)
    if xs and math.log10(xlim[1] / xlim[0]) > 1.5:  # trim empty decades' ends to the 1-2-5 steps
        xlim = (
            max(v for v in (xlim[0], 2 * xlim[0], 5 * xlim[0]) if v <= min(xs)),
            min(v for v in (xlim[1] / 5, xlim[1] / 2, xlim[1]) if v >= max(xs)),
        )
    ylim = _range(ys, step=5.0)
    width, height, left, right, top = INDEX_PX, 460.0, 56.0, 16.0, 34.0
    title = "HGN routing: accuracy against latency" + (f" (cloud: {clouds[0]})" if one_cloud else "")
    items = [
        ("circle", "#374151", "a pair, its chosen calibrator at the selected θ (small: the other calibrators)"),
        ("line", "#111111", "Pareto front of the pairs"),
        ("square", "#9ca3af", "edge only"),
        ("triangle", "#9ca3af", "cloud only"),
    ]
    legend_h = _legend_height(items, width - 20)
    h = height - top - 44 - legend_h - 4
    p = _Panel(left, top, width - left - right, h, xlim, ylim, xlog=True)
    body = [f'<text x="{_f(width / 2)}" y="20" font-size="13" text-anchor="middle">{_esc(title)}</text>']
    body += p.frame(
        xticks=_log_ticks(*xlim),
        yticks=_nice_ticks(*ylim, most=6),
        xlabel="mean latency per sample (ms, declared devices; log scale)",
        ylabel="accuracy on unseen types (%)",
    )
    for (kind, entry), (ms, acc) in sorted(end_points.items()):
        body.append(
            _marker(
                "square" if kind == "edge_only" else "triangle",
                p.x(ms),
                p.y(100 * acc),
                "#9ca3af",
                size=4.0,
                fill="#ffffff" if kind == "edge_only" else None,
                gid=f"{kind.replace('_', '-')}-{entry}",
                title=f"{entry} {kind.replace('_', ' ')}: {100 * acc:.1f} % at {ms:.1f} ms",
            )
        )
    if any("pareto" in r for r in rows):
        front = sorted(
            (r["mean_latency_ms"], 100 * r["selected_accuracy"]["estimate"]) for r in rows if r.get("pareto")
        )
    else:
        front = _front([(r["mean_latency_ms"], 100 * r["selected_accuracy"]["estimate"]) for r in lead.values()])
    fx: list[float] = []
    fy: list[float] = []
    for a, b in front:
        if fx:
            fx.append(a)
            fy.append(fy[-1])
        fx.append(a)
        fy.append(b)
    if fx:
        body.append(p.line(fx, fy, "#111111", width=1.6, gid="pareto-front"))
    anchors: list[tuple[float, float]] = []
    names: list[str] = []
    colours: dict[int, str] = {}
    r: dict[str, Any] | None  # a pair's rows, then its lead row (or None)
    for k, name in enumerate(pairs):
        colour, shape = pair_style(k)
        body.append(f'<g id="pair-{_esc(name)}" data-colour="{colour}" data-marker="{shape}">')
        for r in sorted(by_pair[name], key=lambda r: r["calibrator"]):
            if r is lead.get(name):
                continue
            body.append(
                _marker(
                    shape,
                    p.x(r["mean_latency_ms"]),
                    p.y(100 * r["selected_accuracy"]["estimate"]),
                    colour,
                    size=2.6,
                    fill="#ffffff",
                    title=f"{name}, {r['calibrator']}: {100 * r['selected_accuracy']['estimate']:.1f} % at "
                    f"{r['mean_latency_ms']:.1f} ms",
                )
            )
        r = lead.get(name)
        if r is not None:
            cx, cy = p.x(r["mean_latency_ms"]), p.y(100 * r["selected_accuracy"]["estimate"])
            body.append(
                _marker(
                    shape,
                    cx,
                    cy,
                    colour,
                    size=5.0,
                    title=f"{name}, {r['calibrator']} (chosen): {100 * r['selected_accuracy']['estimate']:.1f} % "
                    f"at {r['mean_latency_ms']:.1f} ms",
                )
            )
            colours[len(anchors)] = colour
            anchors.append((cx, cy))
            names.append(short(name))
        body.append("</g>")
    placed = place_labels(anchors, names, (p.x0 + 2, p.y0 + 2, p.x0 + p.w - 2, p.y0 + p.h - 2))
    body += _labels_svg(anchors, names, placed, colours=colours)
    legend, _ = _legend(items, 10, top + h + 40, width - 20)
    return XML_HEAD + _svg_doc(width, height, body + legend, title)


# ------------------------------------------------------------------ model-page figures, drawn as SVG text
# (matplotlib took ~1 s per figure: 3 figures per seed made it most of a build's time; these take ~1 ms)


def _esc(text: object) -> str:
    return escape(str(text), quote=True)


def _svg_doc(width: float, height: float, body: list[str], label: str) -> str:
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{height:.0f}" '
        f'viewBox="0 0 {width:.0f} {height:.0f}" role="img" aria-label="{_esc(label)}" '
        'font-family="DejaVu Sans, Arial, sans-serif">\n<rect width="100%" height="100%" fill="#ffffff"/>\n'
        + "\n".join(body)
        + "\n</svg>\n"
    )


def reliability_svg(tables: dict[str, tuple[Reliability, float]], *, side: str) -> str:
    """Reliability diagrams (paper Fig. 16), one panel per calibrator, one above the other (drawn for
    :data:`NARROW_PX` px, the model page's figure width): accuracy per confidence bin as bars, the gap
    to the bin's mean confidence hatched, the diagonal, each bin's sample count above its bar; the
    panel's title, ECE and the key beside it, outside the axes.
    ``tables``: calibrator -> (:class:`spbench.scoring.metrics.Reliability`, ECE)."""
    size, left, top, row = 260.0, 52.0, 14.0, 318.0
    width = float(NARROW_PX)
    height = top + len(tables) * row + 4
    side_x = left + size + 16
    body = [
        '<defs><pattern id="hatch" width="5" height="5" patternUnits="userSpaceOnUse" '
        'patternTransform="rotate(45)"><line x1="0" y1="0" x2="0" y2="5" stroke="#dd8452" stroke-width="2"/>'
        "</pattern></defs>"
    ]
    for k, (name, (table, ece)) in enumerate(tables.items()):
        x0, y0 = left, top + k * row

        def x(v: float, x0: float = x0) -> float:
            return x0 + size * float(v)

        def y(v: float, y0: float = y0) -> float:
            return y0 + size * (1 - float(v))

        title = f"{CALIBRATOR_TITLES.get(name, name)} ({side})"
        ece_text = f"{100 * ece:.1f} %" if _finite(ece) else "n/a"
        body.append(f'<text x="{side_x:.1f}" y="{y0 + 14:.1f}" font-size="12" font-weight="bold">{_esc(title)}</text>')
        body.append(f'<text x="{side_x:.1f}" y="{y0 + 32:.1f}" font-size="11" fill="#374151">ECE = {ece_text}</text>')
        for t in (0, 0.25, 0.5, 0.75, 1):
            body.append(f'<line x1="{x0:.1f}" x2="{x0 + size:.1f}" y1="{y(t):.1f}" y2="{y(t):.1f}" stroke="#e5e7eb"/>')
            body.append(f'<text x="{x0 - 5:.1f}" y="{y(t) + 4:.1f}" font-size="11" text-anchor="end">{t:g}</text>')
            body.append(
                f'<text x="{x(t):.1f}" y="{y0 + size + 15:.1f}" font-size="11" text-anchor="middle">{t:g}</text>'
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
            label, cx, cy = str(int(n)), bx + bw / 2, max(y(max(acc, conf)) - 3, y0 + 10)
            if text_width(label, 11) > bw + 2:  # wider than its bar: upright, reading upwards
                body.append(
                    f'<text transform="translate({cx + 4:.1f} {cy:.1f}) rotate(-90)" font-size="11" '
                    f'fill="#374151">{label}</text>'
                )
            else:
                body.append(
                    f'<text x="{cx:.1f}" y="{cy:.1f}" font-size="11" text-anchor="middle" fill="#374151">{label}</text>'
                )
        body.append(
            f'<line x1="{x(0):.1f}" y1="{y(0):.1f}" x2="{x(1):.1f}" y2="{y(1):.1f}" stroke="#111" '
            'stroke-dasharray="5 3"/>'
        )
        body.append(
            f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{size:.1f}" height="{size:.1f}" fill="none" stroke="#111"/>'
        )
        body.append(
            f'<text x="{x0 + size / 2:.1f}" y="{y0 + size + 31:.1f}" font-size="11" '
            'text-anchor="middle">confidence S(x) (max probability)</text>'
        )
        body.append(
            f'<text transform="translate({x0 - 36:.1f} {y0 + size / 2:.1f}) rotate(-90)" font-size="11" '
            'text-anchor="middle">accuracy (fraction correct)</text>'
        )
    ky = top + 58
    body.append(
        f'<rect x="{side_x:.1f}" y="{ky - 9:.1f}" width="12" height="9" fill="#4c72b0"/>'
        f'<text x="{side_x + 16:.1f}" y="{ky:.1f}" font-size="11">accuracy per bin</text>'
        f'<text x="{side_x + 16:.1f}" y="{ky + 14:.1f}" font-size="11">(its count above)</text>'
        f'<rect x="{side_x:.1f}" y="{ky + 28 - 9:.1f}" width="12" height="9" fill="url(#hatch)" '
        f'stroke="#dd8452"/><text x="{side_x + 16:.1f}" y="{ky + 28:.1f}" font-size="11">gap to confidence</text>'
        f'<line x1="{side_x:.1f}" x2="{side_x + 12:.1f}" y1="{ky + 52:.1f}" y2="{ky + 52:.1f}" stroke="#111" '
        f'stroke-dasharray="4 2"/><text x="{side_x + 16:.1f}" y="{ky + 56:.1f}" font-size="11">'
        "perfect calibration</text>"
    )
    return _svg_doc(width, height, body, f"Reliability diagrams on {side} types")


def _blue(share: float) -> str:
    """White (0) to dark blue (1)."""
    if not _finite(share):
        return "#f3f4f6"
    lo, hi = (255, 255, 255), (8, 48, 107)
    return "#" + "".join(f"{round(a + (b - a) * share):02x}" for a, b in zip(lo, hi))


def confusion_svg(matrix: Any, names: Sequence[str], *, title: str) -> str:
    """Row-normalised confusion matrix (rows: true grasp type, columns: predicted), counts in the cells."""
    matrix = np.asarray(matrix)
    k = len(names)
    left, top = 28.0 + max([text_width(n, 11) for n in names] + [40.0]), 40.0
    cell = max(min(30.0, (NARROW_PX - left - 12) / max(k, 1)), 12.0)
    support = matrix.sum(axis=1)
    size = k * cell
    width = max(float(NARROW_PX), left + size + 12)
    height = top + size + 12 + max([text_width(n, 11) for n in names] + [40.0]) * 0.87 + 30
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
                    f'<text x="{x + cell / 2:.1f}" y="{y + cell / 2 + 4:.1f}" font-size="11" '
                    f'text-anchor="middle" fill="{colour}">{int(matrix[i, j])}</text>'
                )
        body.append(
            f'<text x="{left - 6:.1f}" y="{top + i * cell + cell / 2 + 4:.1f}" font-size="11" '
            f'text-anchor="end">{_esc(names[i])}</text>'
        )
        cx = left + i * cell + cell / 2
        body.append(
            f'<text transform="translate({cx + 3:.1f} {top + size + 8:.1f}) rotate(-60)" font-size="11" '
            f'text-anchor="end">{_esc(names[i])}</text>'
        )
    body.append(
        f'<text x="{width / 2:.1f}" y="{height - 6:.1f}" font-size="11" text-anchor="middle">'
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


def _calibrator_colour(cals: list[str], cal: str) -> str:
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

    def __init__(
        self,
        x0: float,
        y0: float,
        w: float,
        h: float,
        xlim: tuple[float, float],
        ylim: tuple[float, float],
        *,
        xlog: bool = False,
    ) -> None:
        self.x0, self.y0, self.w, self.h = x0, y0, w, h
        self.xlim, self.ylim, self.xlog = xlim, ylim, xlog

    def x(self, v: float) -> float:
        lo, hi = self.xlim
        if self.xlog:
            v, lo, hi = math.log10(max(v, 1e-12)), math.log10(lo), math.log10(hi)
        return self.x0 + self.w * (v - lo) / (hi - lo)

    def y(self, v: float) -> float:
        lo, hi = self.ylim
        return self.y0 + self.h * (1 - (v - lo) / (hi - lo))

    def frame(
        self,
        *,
        xticks: Sequence[float],
        yticks: Sequence[float],
        xlabel: str | None = None,
        ylabel: str | None = None,
        title: str | None = None,
        yticklabels: bool = True,
    ) -> list[str]:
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

    def path(self, xs: Sequence[float] | np.ndarray, ys: Sequence[float] | np.ndarray) -> str:
        """An SVG path through the finite points (a gap where a point is not finite)."""
        parts, pen = [], "M"
        for a, b in zip(xs, ys):
            if not (_finite(float(a)) and _finite(float(b))):
                pen = "M"
                continue
            parts.append(f"{pen}{_f(self.x(float(a)))} {_f(self.y(float(b)))}")
            pen = "L"
        return "".join(parts)

    def line(
        self,
        xs: Sequence[float],
        ys: Sequence[float],
        colour: str,
        *,
        width: float = 1.6,
        dash: str | None = None,
        gid: str | None = None,
    ) -> str:
        d = self.path(xs, ys)
        extra = (f' stroke-dasharray="{dash}"' if dash else "") + (f' id="{_esc(gid)}"' if gid else "")
        return f'<path d="{d}" fill="none" stroke="{colour}" stroke-width="{width}"{extra}/>'


def _marker(
    kind: str,
    x: float,
    y: float,
    colour: str,
    *,
    size: float = 5.0,
    fill: str | None = None,
    gid: str | None = None,
    title: str | None = None,
) -> str:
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


def _legend_height(items: list[tuple[str, str, str]], width: float) -> float:
    return _legend(items, 0, 0, width)[1]


def _doc(width: float, height: float, body: list[str], label: str) -> str:
    return _svg_doc(width, height, body, label)


def _theta_axis() -> tuple[tuple[float, float], list[float]]:
    return (0.0, 1.0), [0, 0.2, 0.4, 0.6, 0.8, 1.0]


def routing_metrics_svg(
    sweeps: Mapping[tuple[str, str, str], pd.DataFrame], cals: list[str], data: str, *, data_title: str
) -> str:
    """Fig. 17: precision, recall, F1, specificity and routing accuracy against θ, one line per calibrator."""
    metrics = ROUTING_METRICS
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


def pareto_svg(
    pareto: pd.DataFrame,
    summary: HgnSummary,
    cals: list[str],
    data: str,
    *,
    data_title: str,
    variant: str = "no_deadline",
) -> str:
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
        choice = cast(dict[str, Any], curves.get(cal, {}).get(data, {}).get(variant, {}))  # summary.py's shape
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
    fx: list[float] = []
    fy: list[float] = []
    for a, b in zip(front["mean_latency_ms"], 100 * front["accuracy"]):
        if fx:  # a step: right at the previous accuracy, then up
            fx.append(a)
            fy.append(fy[-1])
        fx.append(a)
        fy.append(b)
    body.append(p.line(fx, fy, "#111111", width=2.0, gid="pareto-front"))
    # the end points first, the θ marks over them (a selected θ often sits on an end)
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
    for cal in cals:
        colour = _calibrator_colour(cals, cal)
        choice = cast(dict[str, Any], curves.get(cal, {}).get(data, {}).get(variant, {}))  # summary.py's shape
        for kind, fill in (("oracle", "#ffffff"), ("selected", None)):
            point = choice.get(kind) or {}
            # either may be missing (None): _finite checks them before they are drawn
            x, y = cast(float, point.get("mean_latency_ms")), cast(float, point.get("accuracy"))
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
    legend, _ = _legend(items, 10, legend_y, width - 20)
    return _doc(width, height, body + legend, f"Accuracy against latency: {data_title}")


def scenarios_svg(
    sweeps: Mapping[tuple[str, str, str], pd.DataFrame], cals: list[str], data: str, *, data_title: str
) -> str:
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


def uui_svg(
    sweeps: Mapping[tuple[str, str, str], pd.DataFrame],
    summary: HgnSummary,
    cals: list[str],
    data: str,
    *,
    data_title: str,
) -> str:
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


def pair_svgs(res: HgnResult, cals: Iterable[str]) -> list[tuple[str, str]]:
    """The pair page's figures (the paper's Figs. 17-22 and the mix's Fig. 18) of a computed
    :class:`~spbench.hgn.result.HgnResult`, as (stem, SVG text), in the order and with the stems of
    :func:`spbench.hgn.figures.hgn_figures` (which draws them with matplotlib for the reports)."""
    from spbench.hgn.figures import DATA_TITLES  # lazy: pandas and the HGN modules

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
