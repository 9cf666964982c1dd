"""The shape of the HGN analysis's JSON summary: what ``scores.json`` holds under ``"hgn"``.

:func:`spbench.hgn.result.compute_hgn` builds it; the markdown report, the figures, the
pair pages and the leaderboard read it.  Typed dictionaries (not classes): the summary is
written to JSON as it is, and mypy checks every key each side names.  Intervals are
:meth:`spbench.scoring.stats.Interval.to_dict`'s mapping (estimate, low, high, confidence,
method, n_resamples, n_valid); NaN stays NaN here and becomes null in the file.
"""

# No `from __future__ import annotations`: Required / NotRequired must be real objects at run time
# (TypedDict reads them to fill __required_keys__, which tests/test_hgn_result.py checks the data against).
from typing import Any, NotRequired, Required, TypedDict

__all__ = ["ChoiceEntry", "EdgeSide", "EndPoint", "HgnSummary", "Interval", "ParetoSummary", "VariantEntry"]

#: One bootstrap interval, as :meth:`spbench.scoring.stats.Interval.to_dict` writes it.
Interval = dict[str, Any]


class ChoiceEntry(TypedDict, total=False):
    """A selected or oracle θ.  Only the first three keys where θ is not on the grid (no θ meets
    the latency budget); otherwise the sweep's row at θ, the speed-up, the gain and the intervals."""

    threshold: Required[float]
    chosen_on: Required[str]
    objective: Required[str]
    accuracy: float
    uui: float
    mean_latency_ms: float
    p95_latency_ms: float
    offload_rate: float
    deadline_miss_rate: float
    precision: float
    recall: float
    f1: float
    specificity: float
    routing_accuracy: float
    speedup_vs_cloud: float
    edge_only_accuracy: float
    accuracy_gain_vs_edge: float
    accuracy_interval: Interval
    uui_interval: Interval
    accuracy_gain_interval: Interval
    uui_drop_interval: Interval


class VariantEntry(TypedDict):
    """One (calibrator, data, deadline variant): the UUI curve's summary and the two choices of θ."""

    uui_curve: dict[str, float]
    selected: ChoiceEntry
    oracle: ChoiceEntry


class EndPoint(TypedDict):
    """Edge-only or cloud-only: every sample answered at one end."""

    mean_latency_ms: float
    accuracy: float


class ParetoSummary(TypedDict):
    """The accuracy-latency front of one (data, variant)."""

    latency_budget_ms: float
    best_under_budget: dict[str, Any] | None
    n_front_points: int
    edge_only: EndPoint
    cloud_only: EndPoint


class EdgeSide(TypedDict):
    """The edge model alone on one side (seen, unseen, mix)."""

    accuracy: Interval
    expected_calibration_error: Interval


class HgnSummary(TypedDict):
    """The whole summary.  ``calibrators[cal][data][variant]``: data is ``test`` or ``mix``, variant
    ``no_deadline`` or ``deadline``; ``pareto`` is keyed ``"{data}/{variant}"``; ``edge[cal][side]``
    and ``cloud_accuracy[side]``: side is ``seen``, ``unseen`` or ``mix``."""

    latency: dict[str, Any]
    latency_source: str
    deadline_ms: float | None
    latency_budget_ms: float
    penalties: list[float]
    objective: str
    thresholds: dict[str, float]
    bootstrap: dict[str, Any]
    n_samples: dict[str, int]
    mix: dict[str, int | float | str | None]
    edge: dict[str, dict[str, EdgeSide]]
    cloud_accuracy: dict[str, Interval]
    calibrators: dict[str, dict[str, dict[str, VariantEntry]]]
    pareto: dict[str, ParetoSummary]
    variants: dict[str, str]
    #: the report's files, relative to its folder, where :func:`spbench.hgn.report.write_hgn_outputs` wrote one
    files: NotRequired[list[str]]
