"""The site's figures are legible where they are shown (issue 24): SVG text (no glyph paths) of at least
11 px at the width and height each SVG declares (the width the site shows it at, 1 unit = 1 CSS px), the
Pareto fronts and the selected / oracle θ marked, every entry of a scatter named, no two HGN pairs alike."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest

from spbench.config import HgnConfig
from spbench.hgn.latency import LatencyModel
from spbench.hgn.result import compute_hgn
from spbench.leaderboard import plots
from spbench.scoring.metrics import reliability
from spbench.vocabulary import load_vocabulary

SVG = "{http://www.w3.org/2000/svg}"
VOCAB = load_vocabulary("v1")
CALS = ("raw", "temperature", "dirichlet", "density_aware")


def _data(seed=0, n_val=120, n_test=180):
    rng = np.random.default_rng(seed)
    k = VOCAB.n_classes
    split = np.array(["val"] * n_val + ["test"] * n_test)
    obj = np.array([f"seen{i % 8}" for i in range(n_val)] + [f"unseen{i % 6}" for i in range(n_test)])
    y = rng.integers(0, k, split.size)
    logits = rng.normal(size=(split.size, k))
    good = rng.random(split.size) < np.where(split == "val", 0.8, 0.35)
    logits[np.arange(split.size), np.where(good, y, (y + 1) % k)] += 2.5
    probs = {}
    for t, cal in zip((1.0, 2.0, 1.5, 0.8), CALS):
        e = np.exp(logits / t)
        probs[cal] = e / e.sum(axis=1, keepdims=True)
    cloud = np.where(rng.random(split.size) < 0.6, y, rng.integers(0, k, split.size))
    return dict(
        sample_ids=np.array([f"s{i:04d}" for i in range(split.size)]),
        split=split,
        object_type=obj,
        labels=y,
        edge_probs=probs,
        cloud_pred=cloud,
    )


@pytest.fixture(scope="module")
def hgn():
    d = _data()
    lat = LatencyModel.constant(20.0, 50.0, 100.0, name="test profile")
    return compute_hgn(**d, latency=lat, vocabulary=VOCAB, config=HgnConfig(n_resamples=20)), list(CALS)


def legible(svg: str, *, width: float | None = None) -> ET.Element:
    """Parse ``svg`` and check it: width / height in px equal to its viewBox (1 unit = 1 px where it is
    shown at that width), text as <text> elements (no glyph paths), every one at least 11 px."""
    root = ET.fromstring(svg)
    w, h = root.get("width"), root.get("height")
    assert w and h and re.fullmatch(r"[0-9.]+", w) and re.fullmatch(r"[0-9.]+", h), (w, h)
    assert root.get("viewBox") == f"0 0 {w} {h}"
    if width is not None:
        assert float(w) == width
    texts = list(root.iter(f"{SVG}text"))
    assert texts, "no text elements"
    for t in texts:
        size = t.get("font-size")
        assert size is not None and float(size) >= plots.MIN_FONT_PX, (t.text, size)
    assert not any((el.get("id") or "").startswith("DejaVu") for el in root.iter()), "glyph paths"
    return root


def _ids(root) -> set[str]:
    return {el.get("id") for el in root.iter() if el.get("id")}


def test_pair_figures_are_text_at_their_display_width_and_mark_theta(hgn):
    from spbench.hgn.figures import hgn_figures

    res, cals = hgn
    svgs = plots.pair_svgs(res, cals)
    figures = hgn_figures(res, cals)
    assert [s for s, _ in svgs] == [s for s, _ in figures]  # the same stems, in the same order
    import matplotlib.pyplot as plt

    for _, fig in figures:
        plt.close(fig)
    for stem, svg in svgs:
        wide = stem.startswith(("fig17", "fig19", "fig21"))
        legible(svg, width=plots.WIDE_PX if wide else plots.NARROW_PX)
    assert plots.pair_svgs(res, cals) == svgs  # deterministic: the same result, the same bytes
    for stem in ("fig18_pareto_test", "fig18_pareto_mix"):
        root = ET.fromstring(dict(svgs)[stem])
        ids = _ids(root)
        assert "pareto-front" in ids and "edge-only" in ids and "cloud-only" in ids
        data = stem.rsplit("_", 1)[1]
        texts = " ".join(t.text or "" for t in root.iter(f"{SVG}text"))
        for cal in cals:
            choice = res.summary["calibrators"][cal][data]["no_deadline"]
            assert {f"theta-selected-{cal}", f"theta-oracle-{cal}"} <= ids, (stem, cal)
            assert f"selected θ = {choice['selected']['threshold']:.2f}" in texts
            assert f"oracle θ = {choice['oracle']['threshold']:.2f}" in texts
        colours = [el.get("stroke") for el in root.iter(f"{SVG}path") if (el.get("id") or "").startswith("curve-")]
        assert len(colours) == len(cals) == len(set(colours))  # one colour per calibrator
    assert len(plots.CALIBRATOR_COLOURS) == len(set(plots.CALIBRATOR_COLOURS.values()))


def test_report_fig18_marks_the_selected_and_oracle_theta(hgn):
    import matplotlib.pyplot as plt

    from spbench.hgn.figures import hgn_figures

    res, cals = hgn
    figures = dict(hgn_figures(res, cals))
    try:
        for stem in ("fig18_pareto_test", "fig18_pareto_mix"):
            ax = figures[stem].axes[0]
            gids = {line.get_gid() for line in ax.get_lines()}
            assert "pareto-front" in gids
            for cal in cals:
                assert {f"theta-selected-{cal}", f"theta-oracle-{cal}"} <= gids
            legend = ax.get_legend()
            box, axes_box = legend.get_window_extent(), ax.get_window_extent()
            assert box.y1 <= axes_box.y0 + 1  # the key below the axes, not over the data
    finally:
        for fig in figures.values():
            plt.close(fig)


def _rows(n_pairs: int):
    rows, ends = [], {}
    for k in range(n_pairs):
        name = f"edge{k:02d}+cloudy"
        for j, cal in enumerate(("raw", "temperature")):
            rows.append(
                {
                    "pair": name,
                    "edge": f"edge{k:02d}",
                    "cloud": "cloudy",
                    "calibrator": cal,
                    "chosen": j == 1,
                    "mean_latency_ms": 20.0 + 10 * k + 3 * j,
                    "selected_accuracy": {"estimate": 0.3 + 0.02 * k + 0.01 * j, "low": 0.2, "high": 0.5},
                }
            )
        ends[name] = {"edge_only": (15.0, 0.2 + 0.01 * k), "cloud_only": (250.0, 0.6)}
    return rows, ends


def test_hgn_plane_front_labels_and_distinct_series():
    rows, ends = _rows(12)  # past the 9 colours of the palette
    root = legible(plots.accuracy_latency(rows, ends), width=plots.INDEX_PX)
    assert "pareto-front" in _ids(root)
    groups = [g for g in root.iter(f"{SVG}g") if (g.get("id") or "").startswith("pair-")]
    assert len(groups) == 12
    styles = [(g.get("data-colour"), g.get("data-marker")) for g in groups]
    assert len(set(styles)) == 12  # no two pairs drawn alike
    assert len({c for c, _ in styles[:9]}) == 9  # within the palette, no two pairs share a colour
    assert all(c.lower() in {p.lower() for p in plots.PAIR_COLOURS} for c, _ in styles)
    labels = [t.text for t in root.iter(f"{SVG}text") if t.get("class") == "label"]
    assert sorted(labels) == [f"edge{k:02d}" for k in range(12)]  # one cloud: each pair named by its edge
    _no_overlap(root)
    # the front given by the rows (spbench.leaderboard.pairs marks it) is the one drawn
    marked = [dict(r, pareto=r["chosen"] and r["pair"] == "edge11+cloudy") for r in rows]
    front = next(
        el for el in ET.fromstring(plots.accuracy_latency(marked, ends)).iter() if el.get("id") == "pareto-front"
    )
    assert front.get("d").count("L") == 0  # a single point: no step


def _no_overlap(root):
    boxes = []
    for t in root.iter(f"{SVG}text"):
        if t.get("class") != "label":
            continue
        w = plots.text_width(t.text, float(t.get("font-size")))
        x = float(t.get("x")) - (w if t.get("text-anchor") == "end" else 0)
        boxes.append((x, float(t.get("y")), w))
    for i, (x, y, w) in enumerate(boxes):
        for x2, y2, w2 in boxes[i + 1 :]:
            if x < x2 + w2 and x2 < x + w:
                assert abs(y - y2) >= 11, (x, y, x2, y2)


def _interval(est, lo, hi):
    return SimpleNamespace(estimate=est, low=lo, high=hi, has_interval=True)


def test_sp_vs_conventional_names_every_entry_and_spreads_labels():
    entries = [
        SimpleNamespace(
            name=f"entry-{k}",
            values={
                "semantic_projection_accuracy": _interval(0.2 + 0.001 * k, 0.15, 0.25),
                "conventional_accuracy": _interval(0.5 + 0.001 * k, 0.45, 0.55),
            },
        )
        for k in range(6)  # six entries on almost one spot
    ] + [
        SimpleNamespace(
            name="far",
            values={
                "semantic_projection_accuracy": _interval(0.7, 0.6, 0.8),
                "conventional_accuracy": _interval(0.9, 0.85, 0.95),
            },
        )
    ]
    table = SimpleNamespace(chance=1 / 13, entries=entries)
    root = legible(plots.sp_vs_conventional(table, majority=0.1), width=plots.INDEX_PX)
    labels = [t.text for t in root.iter(f"{SVG}text") if t.get("class") == "label"]
    assert sorted(labels) == sorted(e.name for e in entries)  # no unlabelled dot
    _no_overlap(root)
    assert {"diagonal", "chance", "majority"} <= _ids(root)


def test_place_labels_spreads_a_pile_within_its_box():
    anchors = [(100.0, 50.0)] * 6 + [(300.0, 50.0)]
    placed = plots.place_labels(anchors, [f"label {k}" for k in range(7)], (0, 40, 400, 200))
    ys = sorted(y for x, y, _ in placed[:6])
    assert all(b - a >= 11 for a, b in zip(ys, ys[1:])) and ys[0] >= 40 and ys[-1] <= 200
    assert placed[6][1] == pytest.approx(50 + 7 - 4 + 0.5, abs=1.5)  # alone: beside its point, not moved
    assert plots.place_labels(anchors, [f"label {k}" for k in range(7)], (0, 40, 400, 200)) == placed


def test_model_page_figures_at_the_figure_width():
    probs = np.array([[0.9, 0.1]] * 4 + [[0.55, 0.45]] * 2 + [[0.35, 0.65]] * 1500)
    labels = np.array([0, 0, 0, 1, 0, 1] + [1] * 1500)
    table = reliability(probs, labels, n_bins=10)
    legible(
        plots.reliability_svg({"raw": (table, 0.1), "temperature": (table, 0.05)}, side="unseen"), width=plots.NARROW_PX
    )
    matrix = np.arange(VOCAB.n_classes**2).reshape(VOCAB.n_classes, VOCAB.n_classes)
    legible(plots.confusion_svg(matrix, list(VOCAB.ids), title="Unseen types"), width=plots.NARROW_PX)
