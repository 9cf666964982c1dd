"""Tests for spbench.hgn.uui (docs/protocol.md §6, paper Table 5)."""

import numpy as np
import pandas as pd
import pytest

from spbench.errors import InvalidInputError
from spbench.hgn.routing import sweep
from spbench.hgn.uui import (
    assign_scenarios,
    check_penalties,
    penalties_from,
    penalty_sensitivity,
    summarize_uui,
    uui_curve,
)


def test_every_scenario_by_hand():
    #             S1 kept  S1 off  S2   S3 kept  S3 off-same  S4   S5   late→S3  late→S1
    edge = np.array([0, 0, 1, 1, 1, 1, 0, 1, 0])
    cloud = np.array([2, 0, 0, 2, 1, 2, 1, 0, 1])
    y = np.zeros(9, dtype=int)
    off = np.array([0, 1, 1, 0, 1, 1, 1, 1, 1], dtype=bool)
    late = np.array([0, 0, 0, 0, 0, 0, 0, 1, 1], dtype=bool)
    s = assign_scenarios(edge, cloud, y, off, late)
    assert s.tolist() == [1, 1, 2, 3, 3, 4, 5, 3, 1]
    # without the deadline the last two are S2 and S5
    assert assign_scenarios(edge, cloud, y, off).tolist()[-2:] == [2, 5]


def test_penalties():
    assert penalties_from(1, 5) == (0, 1, 5, 6, 7)
    assert penalties_from(0.5, 10, override=2) == (0, 0.5, 10, 10.5, 12.5)
    with pytest.raises(InvalidInputError, match="five"):
        check_penalties([0, 1, 5])
    with pytest.raises(InvalidInputError, match="five"):
        check_penalties([0, 1, 5, np.nan, 7])
    shares = np.array([[1, 0, 0, 0, 0], [0.2, 0.2, 0.2, 0.2, 0.2]])
    assert uui_curve(shares).tolist() == pytest.approx([0.0, 19 / 5])


def test_summarize_uui_by_hand():
    thr = [0.0, 0.25, 0.5, 0.75, 1.0]
    u = [3.16, 3.14, 3.12, 3.12, 3.35]
    s = summarize_uui(thr, u)
    assert s.minimum == 3.12
    assert s.argmin_threshold == 0.5  # lowest θ among tied minima
    assert s.edge_only == 3.16 and s.cloud_only == 3.35 and s.maximum == 3.35
    assert s.improvement_share == pytest.approx((3.16 - 3.12) / (3.35 - 3.12))
    assert s.relative_drop == pytest.approx(0.04 / 3.16)
    flat = summarize_uui(thr, [1.0] * 5)
    assert np.isnan(flat.improvement_share)
    d = s.to_dict()
    assert set(d) >= {"minimum", "argmin_threshold", "edge_only", "cloud_only", "improvement_share"}


def test_penalty_sensitivity_matches_resweeping(rng):
    n, k = 300, 4
    sweeps, raw = {}, {}
    y = rng.integers(0, k, n)
    c = np.where(rng.random(n) < 0.7, y, rng.integers(0, k, n))
    for name, conc in (("raw", 0.3), ("temperature", 1.0)):
        p = rng.dirichlet(np.ones(k) * conc, size=n)
        raw[name] = p
        sweeps[name] = sweep(p, c, y)
    table = penalty_sensitivity(sweeps, late=(0.5, 2.0), incorrect=(3.0, 10.0))
    assert len(table) == 2 * 2 * 2
    for _, row in table.iterrows():
        pen = penalties_from(row.late_penalty, row.incorrect_penalty)
        direct = sweep(raw[row.calibrator], c, y, penalties=pen)
        i = int(np.argmin(direct.uui.to_numpy()))
        assert row.uui_min == pytest.approx(direct.uui.iloc[i])
        assert row.argmin_threshold == pytest.approx(direct.threshold.iloc[i])
    for _, grp in table.groupby(["late_penalty", "incorrect_penalty"]):
        best = grp.loc[grp.uui_min.idxmin()]
        assert best["rank"] == 1
    assert not table.is_default.any()
    default = penalty_sensitivity(sweeps)
    assert default.is_default.sum() == 2


def test_penalty_sensitivity_ties_share_a_rank():
    df = pd.DataFrame(
        {"threshold": [0.0, 1.0], "s1": [0.5, 1.0], "s2": [0, 0], "s3": [0.5, 0.0], "s4": [0, 0], "s5": [0, 0]}
    )
    t = penalty_sensitivity({"a": df, "b": df.copy()}, late=(1.0,), incorrect=(5.0,))
    assert t["rank"].tolist() == [1, 1]
