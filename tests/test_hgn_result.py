"""spbench.hgn.result is the home of the HGN analysis; the reports only draw and write what it computed."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

import spbench.hgn.report as report
import spbench.hgn.routing as routing
from spbench.config import HgnConfig
from spbench.errors import InvalidInputError
from spbench.hgn import figures as hgn_figures
from spbench.hgn import inputs, pareto, result
from tests.test_reports_hgn import LAT, VOCAB, _data


def test_the_report_module_exports_only_its_writers():
    # compute_hgn / HgnResult live in spbench.hgn.result, hgn_figures / FIGURE_TEXT in spbench.hgn.figures
    assert report.__all__ == ["write_hgn_outputs", "write_hgn_report"]
    assert "compute_hgn" in result.__all__ and "hgn_figures" in hgn_figures.__all__


@pytest.mark.parametrize(
    "name,home",
    [
        ("check_routing_inputs", inputs),
        ("check_thresholds", inputs),
        ("align_by_sample_id", inputs),
        ("RoutingInputs", inputs),
        ("DEFAULT_THRESHOLDS", inputs),
        ("summarize_sweeps", pareto),
        ("pareto_front", pareto),
        ("best_under_budget", pareto),
        ("TABLE4_COLUMNS", pareto),
    ],
)
def test_each_routing_name_has_one_home(name, home):
    assert name not in routing.__all__  # no second door: import it from its home
    assert hasattr(home, name)


def test_edge_probabilities_are_checked_by_the_one_probability_check():
    d = _data(1)
    raw = d["edge_probs"]["raw"].copy()
    raw[7] *= 1.5  # a row summing to 1.5: docs/protocol.md §3 rejects it, nothing is renormalised
    with pytest.raises(InvalidInputError, match=r"edge_probs\['raw'\].*do not sum to 1"):
        result.compute_hgn(**{**d, "edge_probs": {"raw": raw}}, latency=LAT, vocabulary=VOCAB)


def test_the_uui_figures_read_the_minimum_from_the_result():
    import matplotlib.pyplot as plt

    d = _data(2)
    res = result.compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=20))
    summary = copy.deepcopy(res.summary)
    summary["calibrators"]["raw"]["test"]["no_deadline"]["uui_curve"]["minimum"] = 9.87
    figures = dict(hgn_figures.hgn_figures(replace(res, summary=summary), d["edge_probs"]))
    labels = [t.get_text() for t in figures["fig20_uui_test"].axes[0].get_legend().get_texts()]
    assert any("min 9.87" in label for label in labels), labels
    for fig in figures.values():
        plt.close(fig)


def test_the_summary_uui_curve_is_the_summary_of_the_sweep():
    from spbench.hgn.uui import summarize_uui

    d = _data(2)
    res = result.compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=HgnConfig(n_resamples=20))
    for (cal, data, var), df in res.sweeps.items():
        if data == "val":
            continue
        curve = res.summary["calibrators"][cal][data][var]["uui_curve"]
        np.testing.assert_equal(curve, summarize_uui(df["threshold"], df["uui"]).to_dict())  # NaN == NaN here
        assert np.isfinite(curve["minimum"])


def test_the_summary_has_exactly_the_keys_its_typed_shape_declares():
    """spbench.hgn.summary is the shape of scores.json's "hgn": every key compute_hgn writes is declared
    there and every required one is written, at each typed level (mypy checks the code; this, the data)."""
    from spbench.hgn import summary as shape

    def keys_match(value: dict, typed) -> None:
        assert typed.__required_keys__ <= set(value) <= typed.__required_keys__ | typed.__optional_keys__, (
            typed.__name__,
            sorted(set(value) ^ typed.__required_keys__),
        )

    d = _data(3)
    # the second: no θ meets a budget of 0 ms, so the selected θ has only the short form of a choice
    configs = (HgnConfig(n_resamples=20), HgnConfig(n_resamples=20, objective="max_accuracy", latency_budget_ms=0.0))
    forms = set()
    for config in configs:
        s = result.compute_hgn(**d, latency=LAT, vocabulary=VOCAB, config=config).summary
        keys_match(s, shape.HgnSummary)
        for per_data in s["calibrators"].values():
            for per_variant in per_data.values():
                for entry in per_variant.values():
                    keys_match(entry, shape.VariantEntry)
                    for choice in (entry["selected"], entry["oracle"]):
                        keys_match(choice, shape.ChoiceEntry)
                        forms.add(len(choice))
        for front in s["pareto"].values():
            keys_match(front, shape.ParetoSummary)
            keys_match(front["edge_only"], shape.EndPoint)
            keys_match(front["cloud_only"], shape.EndPoint)
        for sides in s["edge"].values():
            for side in sides.values():
                keys_match(side, shape.EdgeSide)
    every = len(shape.ChoiceEntry.__required_keys__ | shape.ChoiceEntry.__optional_keys__)
    assert forms == {3, every}  # both forms met: θ off the grid, and the whole sweep row at θ
