"""Tests for spbench.hgn.mix (real-world mix) and spbench.hgn.thresholds (selected vs oracle θ), docs/protocol.md §7."""

import numpy as np
import pandas as pd
import pytest

from spbench.errors import InvalidInputError
from spbench.hgn.mix import real_world_mix
from spbench.hgn.thresholds import choose_threshold, row_at, selected_and_oracle


def test_mix_80_20_paper_sizes():
    split = np.array(["val"] * 2000 + ["test"] * 1500 + ["train"] * 100)
    rng = np.random.default_rng(0)
    rng.shuffle(split)
    obj = np.where(split == "val", "seen_obj", "unseen_obj")
    m = real_world_mix(split, seed=4, object_type=obj)
    assert m.n_seen_validation == 2000 and m.n_unseen_test == 500 and m.n == 2500
    assert m.achieved_seen_share == pytest.approx(0.8)
    sel = split[m.indices]
    assert (sel == "val").sum() == 2000 and (sel == "test").sum() == 500
    assert np.unique(m.indices).size == m.n  # no test sample drawn twice
    assert set(np.flatnonzero(split == "val")) <= set(m.indices.tolist())  # all validation samples
    assert m.n_seen_object_types == 1 and m.n_unseen_object_types == 1
    again = real_world_mix(split, seed=4)
    other = real_world_mix(split, seed=5)
    assert np.array_equal(m.indices, again.indices)
    assert not np.array_equal(m.indices, other.indices)
    d = m.to_dict()
    assert d["n_unseen_test"] == 500 and d["seed"] == 4 and "indices" not in d


def test_mix_too_few_test_samples_uses_all_and_says_so():
    split = np.array(["val"] * 100 + ["test"] * 10)
    m = real_world_mix(split, seen_share=0.5)
    assert m.n_unseen_test == 10 and "all were used" in m.note
    assert m.achieved_seen_share == pytest.approx(100 / 110)


def test_mix_errors():
    with pytest.raises(InvalidInputError, match="seen_share"):
        real_world_mix(np.array(["val", "test"]), seen_share=0)
    with pytest.raises(InvalidInputError, match="no rows with split"):
        real_world_mix(np.array(["test", "test"]))


def _sweep(thr, uui, acc, lat):
    return pd.DataFrame({"threshold": thr, "uui": uui, "accuracy": acc, "mean_latency_ms": lat})


def test_choose_threshold_objectives():
    df = _sweep([0.0, 0.3, 0.6, 1.0], [3.0, 2.5, 2.5, 3.5], [0.3, 0.4, 0.5, 0.6], [20, 90, 150, 250])
    assert choose_threshold(df) == 0.3  # lowest θ among tied minima
    assert choose_threshold(df, objective="max_accuracy", latency_budget_ms=150) == 0.6
    assert choose_threshold(df, objective="max_accuracy", latency_budget_ms=100) == 0.3
    assert np.isnan(choose_threshold(df, objective="max_accuracy", latency_budget_ms=10))
    with pytest.raises(InvalidInputError, match="latency_budget_ms"):
        choose_threshold(df, objective="max_accuracy")
    with pytest.raises(InvalidInputError, match="objective"):
        choose_threshold(df, objective="best")


def test_selected_vs_oracle():
    val = _sweep([0.0, 0.5, 1.0], [2.0, 1.0, 3.0], [0.5, 0.7, 0.9], [10, 50, 100])
    test = _sweep([0.0, 0.5, 1.0], [3.0, 3.2, 2.9], [0.3, 0.4, 0.6], [10, 60, 100])
    sel, ora = selected_and_oracle(val, test)
    assert (sel.label, sel.threshold, sel.chosen_on) == ("selected", 0.5, "validation")
    assert (ora.label, ora.threshold) == ("oracle", 1.0)
    assert row_at(test, sel.threshold)["uui"] == 3.2  # selected θ applied to the reported data
    assert row_at(test, 0.25) is None and row_at(test, float("nan")) is None
    assert sel.to_dict()["objective"] == "min_uui"
