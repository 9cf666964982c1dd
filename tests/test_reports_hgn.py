"""Tests for the HGN analysis (spbench.hgn.result) and its report writer (spbench.hgn.report)."""

import json

import numpy as np
import pandas as pd
import pytest

from spbench.config import HgnConfig
from spbench.errors import InvalidInputError, OutputExistsError
from spbench.hgn.latency import LatencyModel
from spbench.hgn.report import write_hgn_report
from spbench.hgn.result import compute_hgn
from spbench.hgn.routing import sweep
from spbench.vocabulary import load_vocabulary

VOCAB = load_vocabulary("v1")
K = VOCAB.n_classes


def _data(seed=0, n_val=120, n_test=180):
    rng = np.random.default_rng(seed)
    split = np.array(["val"] * n_val + ["test"] * n_test)
    obj = np.array([f"seen{i % 8}" for i in range(n_val)] + [f"unseen{i % 6}" for i in range(n_test)])
    y = rng.integers(0, K, split.size)
    logits = rng.normal(size=(split.size, K))
    good = rng.random(split.size) < np.where(split == "val", 0.8, 0.35)
    logits[np.arange(split.size), np.where(good, y, (y + 1) % K)] += 2.5
    raw = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    soft = np.exp(logits / 2) / np.exp(logits / 2).sum(axis=1, keepdims=True)
    cloud = np.where(rng.random(split.size) < 0.6, y, rng.integers(0, K, split.size))
    ids = np.array([f"s{i:04d}" for i in range(split.size)])
    return dict(
        sample_ids=ids,
        split=split,
        object_type=obj,
        labels=y,
        edge_probs={"raw": raw, "temperature": soft},
        cloud_pred=cloud,
    )


LAT = LatencyModel.constant(20.0, 50.0, 100.0, name="test profile")


def test_compute_matches_direct_sweeps_and_selection():
    d = _data()
    res = compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(deadline_ms=150.0, n_resamples=50))
    test = d["split"] == "test"
    direct = sweep(
        d["edge_probs"]["temperature"][test],
        d["cloud_pred"][test],
        d["labels"][test],
        edge_latency_ms=20,
        network_ms=50,
        cloud_latency_ms=100,
    )
    got = res.routing.query("calibrator == 'temperature' and data == 'test' and variant == 'no_deadline'")
    pd.testing.assert_frame_equal(got[direct.columns].reset_index(drop=True), direct, check_dtype=False)
    # selected θ is the validation arg-min; oracle the test arg-min
    val = sweep(
        d["edge_probs"]["temperature"][~test],
        d["cloud_pred"][~test],
        d["labels"][~test],
        edge_latency_ms=20,
        network_ms=50,
        cloud_latency_ms=100,
    )
    s = res.summary["calibrators"]["temperature"]["test"]["no_deadline"]
    assert s["selected"]["threshold"] == val.threshold.iloc[int(np.argmin(val.uui.to_numpy()))]
    assert s["oracle"]["threshold"] == direct.threshold.iloc[int(np.argmin(direct.uui.to_numpy()))]
    assert s["oracle"]["uui"] == pytest.approx(direct.uui.min())
    assert s["selected"]["uui"] >= s["oracle"]["uui"] - 1e-12
    iv = s["selected"]["uui_interval"]
    assert iv["method"] == "cluster" and iv["low"] <= iv["estimate"] <= iv["high"]
    # with this profile every offload (170 ms) misses a 150 ms deadline: HGN = edge only
    dl = res.routing.query("calibrator == 'raw' and data == 'test' and variant == 'deadline'")
    edge_acc = np.mean(d["edge_probs"]["raw"][test].argmax(1) == d["labels"][test])
    assert np.allclose(dl.accuracy, edge_acc)
    mix = res.summary["mix"]
    assert mix["n_seen_validation"] == 120 and mix["n_unseen_test"] == 30
    ece = res.summary["edge"]["raw"]
    assert set(ece) == {"seen", "unseen", "mix"}


def test_write_report_files_and_json(tmp_path):
    d = _data(1)
    out = tmp_path / "hgn"
    summary = write_hgn_report(out, **d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=30)).summary
    for name in (
        "routing.csv",
        "uui.csv",
        "pareto.csv",
        "mix.json",
        "penalty_sensitivity.csv",
        "table4.csv",
        "report.md",
        "fig17_routing_metrics_test.png",
        "fig18_pareto_test.svg",
        "fig19_scenarios_test.png",
        "fig20_uui_test.png",
        "fig21_scenarios_mix.png",
        "fig22_uui_mix.svg",
        "penalty_sensitivity.png",
    ):
        assert (out / name).is_file(), name
    routing = pd.read_csv(out / "routing.csv")
    assert len(routing) == 2 * 3 * 2 * 101
    assert {"threshold", "uui", "s5", "p95_latency_ms", "calibrator", "data", "variant"} <= set(routing.columns)
    mix = json.loads((out / "mix.json").read_text())
    assert mix["composition"]["n_unseen_test"] == 30
    md = (out / "report.md").read_text()
    assert "selected" in md and "oracle" in md and "ECE unseen" in md and "object type" in md
    json.dumps(__import__("spbench.io", fromlist=["to_jsonable"]).to_jsonable(summary), allow_nan=False)
    with pytest.raises(OutputExistsError):
        write_hgn_report(out, **d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=10), figures=False)
    write_hgn_report(
        out, **d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=10), figures=False, force=True
    )


def test_sample_level_bootstrap_is_labelled():
    d = _data(2)
    res = compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=20, bootstrap_unit="sample"))
    assert res.summary["bootstrap"]["method"] == "sample"


def test_bad_inputs():
    d = _data(3)
    with pytest.raises(InvalidInputError, match="exactly one of cloud_probs"):
        compute_hgn(**{**d, "cloud_pred": None}, latency=LAT, vocabulary=VOCAB)
    with pytest.raises(InvalidInputError, match="shape"):
        compute_hgn(**{**d, "edge_probs": {"raw": d["edge_probs"]["raw"][:, :5]}}, latency=LAT, vocabulary=VOCAB)
    bad = d["labels"].copy()
    bad[4] = K
    with pytest.raises(InvalidInputError, match="class indices outside"):
        compute_hgn(**{**d, "labels": bad}, latency=LAT, vocabulary=VOCAB)
    with pytest.raises(InvalidInputError, match="split values"):
        compute_hgn(**{**d, "split": np.where(d["split"] == "val", "valid", "test")}, latency=LAT, vocabulary=VOCAB)
    with pytest.raises(InvalidInputError, match="LatencyModel"):
        compute_hgn(**d, latency={"edge": 1}, vocabulary=VOCAB)


def test_groups_are_the_bootstrap_unit_where_given():
    d = _data()
    res = compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=50))
    same = compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=50), groups=d["object_type"])
    key = ("calibrators", "temperature", "test", "no_deadline", "selected", "uui_interval")

    def get(r):
        node = r.summary
        for k in key:
            node = node[k]
        return node

    assert get(same) == get(res)  # each object type its own group: the same draws
    # one group for all of test: every resample draws all of it, the interval is a point
    one = compute_hgn(
        **d,
        latency=LAT,
        vocabulary=VOCAB,
        config=HgnConfig(n_resamples=50),
        groups=np.where(d["split"] == "test", "all-unseen", d["object_type"]),
    )
    iv = get(one)
    assert iv["low"] == pytest.approx(iv["high"]) and iv["low"] == pytest.approx(iv["estimate"])
    assert get(res)["low"] < get(res)["high"]


def test_figures_are_legible_and_keep_their_own_colours():
    """The defects the site showed: overprinted UUI minima, fig17's title on a panel title, nested
    parentheses in titles, the edge-only marker in a calibrator's colour."""
    import matplotlib.colors as mcolors

    from spbench.hgn.figures import FIGURE_TEXT, hgn_figures

    d = _data(2)
    res = compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=20))
    figures = dict(hgn_figures(res, d["edge_probs"]))
    assert list(figures) == [
        "fig17_routing_metrics_test",
        "fig18_pareto_test",
        "fig19_scenarios_test",
        "fig20_uui_test",
        "fig21_scenarios_mix",
        "fig22_uui_mix",
        "fig18_pareto_mix",
    ]
    assert {stem.split("_")[0] for stem in figures} <= set(FIGURE_TEXT)
    for stem, fig in figures.items():
        titles = [ax.get_title() for ax in fig.axes] + ([fig._suptitle.get_text()] if fig._suptitle else [])
        assert not any(t.count("(") > 1 for t in titles), (stem, titles)
    # UUI minima: in the legend (one per calibrator), no free text that could overprint
    for stem in ("fig20_uui_test", "fig22_uui_mix"):
        ax = figures[stem].axes[0]
        assert not ax.texts
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        for cal in d["edge_probs"]:
            curve = res.summary["calibrators"][cal]["test" if stem.endswith("test") else "mix"]["no_deadline"]
            minimum = curve["uui_curve"]["minimum"]
            assert any(f"min {minimum:.2f}" in label for label in labels), (cal, labels)
    # fig17: the figure title lies wholly above every panel title
    fig = figures["fig17_routing_metrics_test"]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    top = fig._suptitle.get_window_extent(renderer)
    for ax in fig.axes:
        assert top.y0 >= ax.title.get_window_extent(renderer).y1 - 0.5
    # fig18: edge-only / cloud-only markers are not drawn in any calibrator line's colour
    ax = figures["fig18_pareto_test"].axes[0]
    line_colours = {mcolors.to_hex(line.get_color()) for line in ax.get_lines()}
    for collection in ax.collections:
        for face in collection.get_facecolors():
            if face[3] > 0 and mcolors.to_hex(face) not in ("#000000", "#ffffff"):
                assert mcolors.to_hex(face) not in line_colours
    import matplotlib.pyplot as plt

    for fig in figures.values():
        plt.close(fig)


def test_report_uses_percent_and_one_edge_reference(tmp_path):
    import re

    d = _data(3)
    out = tmp_path / "hgn"
    summary = write_hgn_report(
        out,
        **d,
        latency=LAT,
        vocabulary=VOCAB,
        figures=False,
        config=HgnConfig(n_resamples=20, latency_budget_ms=100.0),
    ).summary
    md = (out / "report.md").read_text()
    edge_rows = [line for line in md.splitlines() if line.startswith("| raw") or line.startswith("| temperature")]
    assert edge_rows and all(
        cell.strip().endswith("]") and "%" in cell for row in edge_rows[:2] for cell in row.strip("|").split("|")[1:]
    )
    assert "temperature (TS)" in md and "raw, no calibration" in md
    best = re.search(r"HGN with (.+?), θ = ([0-9.]+), accuracy ([0-9.]+) % \(([+-][0-9.]+) points over its", md)
    assert best, md
    cal = {"temperature (TS)": "temperature", "raw, no calibration": "raw"}[best.group(1)]
    own = summary["calibrators"][cal]["test"]["no_deadline"]["selected"]["edge_only_accuracy"]
    assert float(best.group(4)) == pytest.approx(float(best.group(3)) - 100 * own, abs=0.11)
