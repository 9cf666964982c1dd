"""Tests for spbench.hgn.latency (docs/protocol.md §5 latency model, device profiles)."""

from pathlib import Path

import numpy as np
import pytest

from spbench.errors import InvalidInputError
from spbench.hgn.latency import (
    LatencyComponent,
    LatencyModel,
    as_latency_array,
    effective_latency,
    load_profile,
    profile_from_dict,
)

PAPER_PROFILE = Path(__file__).resolve().parents[1] / "benchmark" / "profiles" / "paper.yaml"


def test_scalar_and_arrays():
    assert as_latency_array(5, 3, name="x").tolist() == [5, 5, 5]
    with pytest.raises(InvalidInputError, match="non-negative"):
        as_latency_array([1, -2, 3], 3, name="edge")
    with pytest.raises(InvalidInputError, match="shape"):
        as_latency_array([1, 2], 3, name="edge")
    with pytest.raises(InvalidInputError, match="non-negative"):
        as_latency_array([1, np.nan, 3], 3, name="edge")


def test_lognormal_has_declared_mean_and_std():
    c = LatencyComponent.from_spec({"mean": 80.0, "std": 20.0})
    x = c.sample(200_000, np.random.default_rng(0))
    assert x.min() >= 0
    assert x.mean() == pytest.approx(80, rel=0.01)
    assert x.std() == pytest.approx(20, rel=0.03)
    assert c.mean() == 80


def test_percentiles_distribution():
    c = LatencyComponent.from_spec({"percentiles": {0: 10, 50: 20, 100: 60}})
    x = c.sample(100_000, np.random.default_rng(1))
    assert np.median(x) == pytest.approx(20, rel=0.02)
    assert x.min() >= 10 and x.max() <= 60
    assert c.mean() == pytest.approx((15 + 40) / 2, rel=1e-3)
    with pytest.raises(InvalidInputError, match="increasing"):
        LatencyComponent.from_spec({"percentiles": {50: 10, 150: 20}})
    with pytest.raises(InvalidInputError, match="non-decreasing"):
        LatencyComponent.from_spec({"percentiles": {50: 30, 95: 20}})


def test_spec_errors():
    with pytest.raises(InvalidInputError, match="mean > 0"):
        LatencyComponent.from_spec({"mean": -1, "std": 2})
    with pytest.raises(InvalidInputError, match="unknown latency keys"):
        LatencyComponent.from_spec({"mean": 5, "sd": 2})
    with pytest.raises(InvalidInputError):
        LatencyComponent.from_spec("fast")
    with pytest.raises(InvalidInputError, match="non-negative"):
        LatencyComponent.from_spec(-3)


def test_effective_latency_deadline():
    kept, off, late = effective_latency(
        np.array([10.0, 10, 200]), np.array([50.0, 50, 50]), np.array([80.0, 100, 10]), 150
    )
    assert kept.tolist() == [10, 10, 200]
    assert late.tolist() == [False, True, True]
    assert off.tolist() == [140, 150, 200]  # a late answer is waited for until D (or the edge's own time)
    k2, o2, l2 = effective_latency(np.array([10.0]), np.array([50.0]), np.array([80.0]), None)
    assert o2.tolist() == [140] and not l2.any()


def test_measured_model_and_per_sample():
    m = LatencyModel.measured([10, 12, 14], [100, 110, 120], 50)
    assert m.source == "mixed"  # network declared, compute measured
    e, n, c = m.per_sample(3)
    assert e.tolist() == [10, 12, 14] and n.tolist() == [50, 50, 50] and c.tolist() == [100, 110, 120]
    with pytest.raises(InvalidInputError, match="one latency per sample"):
        m.per_sample(4)
    m2 = LatencyModel.measured([10, 12], [100, 110], [40, 60])
    assert m2.source == "measured"


def test_profile_from_dict_and_errors():
    prof = profile_from_dict(
        {
            "name": "t",
            "deadline_ms": 150,
            "edge": {"device": "Jetson", "latency_ms": {"mean": 20, "std": 2}},
            "network": {"latency_ms": 50},
            "cloud": {"device": "A100", "latency_ms": 180},
        }
    )
    assert prof.deadline_ms == 150 and prof.edge.kind == "lognormal" and prof.network.kind == "scalar"
    assert prof.describe()["mean_offloaded_ms"] == pytest.approx(250)
    assert prof.edge_device == "Jetson"
    e1, _, _ = prof.per_sample(10, seed=3)
    e2, _, _ = prof.per_sample(10, seed=3)
    assert np.array_equal(e1, e2)
    with pytest.raises(InvalidInputError, match="missing 'cloud'"):
        profile_from_dict({"edge": 1, "network": 2})
    with pytest.raises(InvalidInputError, match="unknown keys"):
        profile_from_dict({"edge": 1, "network": 2, "cloud": 3, "egde": 4})
    with pytest.raises(InvalidInputError, match="lacks latency_ms"):
        profile_from_dict({"edge": {"device": "x"}, "network": 2, "cloud": 3})


def test_load_profile(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("edge: 10\nnetwork: 50\ncloud: {latency_ms: {mean: 100, std: 10}}\n")
    m = load_profile(path)
    assert m.edge.mean() == 10 and m.cloud.kind == "lognormal"
    with pytest.raises(InvalidInputError, match="not found"):
        load_profile(tmp_path / "nope.yaml")
    (tmp_path / "bad.yaml").write_text("edge: [1, 2\n")
    with pytest.raises(InvalidInputError, match="cannot parse"):
        load_profile(tmp_path / "bad.yaml")


def test_paper_profile_loads_and_is_declared():
    m = load_profile(PAPER_PROFILE)
    assert m.source == "declared"
    assert m.network.mean() == 50
    assert "Orin NX" in m.edge_device and "A100" in m.cloud_device
    # cloud-only mean latency ≈ 73 ms × 3.5 ≈ 256 ms (paper §6.6)
    total = m.edge.mean() + m.network.mean() + m.cloud.mean()
    assert 240 <= total <= 270


def test_builtin_paper_profile_by_name():
    from spbench.hgn.latency import load_profile

    model = load_profile("paper")
    assert model.source == "declared" and model.deadline_ms == 150
    # cloud-only end to end is about 256 ms in the paper's setting (§6.6–6.7)
    assert model.describe()["mean_offloaded_ms"] == pytest.approx(256.0)
