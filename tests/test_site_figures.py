"""The model pages' figures, drawn as SVG text (spbench.leaderboard.plots): what they show is what the scores say."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from spbench.leaderboard import plots
from spbench.scoring.metrics import reliability

SVG = "{http://www.w3.org/2000/svg}"


def _hand_reliability():
    # 10 bins ((b-1)/B, b/B]; 4 samples at confidence 0.9 (3 right) in (0.8, 0.9], 2 at 0.55 (1 right)
    probs = np.array([[0.9, 0.1]] * 4 + [[0.55, 0.45]] * 2)
    labels = np.array([0, 0, 0, 1, 0, 1])
    return reliability(probs, labels, n_bins=10)


def test_reliability_bars_and_counts_match_a_hand_worked_case():
    table = _hand_reliability()
    svg = plots.reliability_svg({"raw": (table, 0.2), "temperature": (table, float("nan"))}, side="unseen")
    root = ET.fromstring(svg)
    bars = [r for r in root.iter(f"{SVG}rect") if r.get("fill") == "#4c72b0" and r.find(f"{SVG}title") is not None]
    assert len(bars) == 4  # two non-empty bins in each of the two panels
    heights = sorted({round(float(b.get("height")) / 260.0, 4) for b in bars})
    assert heights == [0.5, 0.75]  # accuracy 1/2 at 0.55, 3/4 at 0.9
    titles = [b.find(f"{SVG}title").text for b in bars]
    assert "bin (0.80, 0.90]: 4 samples, accuracy 75.0 %, mean confidence 90.0 %" in titles  # (lo, hi] bins
    texts = [t.text for t in root.iter(f"{SVG}text")]
    assert texts.count("4") == 2 and texts.count("2") == 2  # the counts above the bars
    assert "ECE = 20.0 %" in texts and "ECE = n/a" in texts
    assert "temperature (TS) (unseen)" in texts


def test_confusion_cells_hold_the_counts_and_darken_with_the_share():
    matrix = np.array([[3, 1, 0], [0, 0, 0], [2, 2, 4]])
    names = ["a<b", "c&d", 'e"f']  # names from a user's vocabulary are escaped
    svg = plots.confusion_svg(matrix, names, title="t <x>")
    root = ET.fromstring(svg)  # well-formed despite the names
    cells = [r for r in root.iter(f"{SVG}rect") if r.find(f"{SVG}title") is not None]
    assert len(cells) == 9
    by_title = {c.find(f"{SVG}title").text: c.get("fill") for c in cells}
    assert "true a<b, predicted a<b: 3 of 4" in by_title
    assert by_title["true c&d, predicted c&d: 0 of 0"] == "#f3f4f6"  # no support: grey, not a share

    def darkness(fill):
        return -sum(int(fill[i : i + 2], 16) for i in (1, 3, 5))

    row = [by_title[f'true e"f, predicted {n}: {int(v)} of 8'] for n, v in zip(names, matrix[2])]
    assert darkness(row[2]) > darkness(row[0]) == darkness(row[1])  # 4/8 darker than 2/8
    counts = sorted(int(t.text) for t in root.iter(f"{SVG}text") if t.text and t.text.isdigit())
    assert counts == sorted(int(v) for v in matrix.ravel() if v)
    assert "<x>" not in svg and "t &lt;x&gt;" in svg
