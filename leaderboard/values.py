"""The numbers a leaderboard shows: where each lives in scores.json (:data:`METRICS`) and a seed's or
the seeds' :class:`Value` (mean, std, mean interval bounds).  Pure: no I/O.
:mod:`spbench.leaderboard.tables` builds the tables from them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spbench.scoring.document import path_resolves
from spbench.scoring.stats import aggregate_seeds
from spbench.scoring.tolerance import FITTED


@dataclass(frozen=True)
class MetricSpec:
    """One leaderboard column: where it lives in scores.json and which way is better."""

    key: str
    label: str
    path: tuple[str, ...]  # to the point estimate
    interval_path: tuple[str, ...] | None  # to a {estimate, low, high} dict, if any
    higher_is_better: bool


METRICS: tuple[MetricSpec, ...] = (
    MetricSpec(
        "semantic_projection_accuracy",
        "SP accuracy (unseen)",
        ("semantic_projection_accuracy", "estimate"),
        ("semantic_projection_accuracy",),
        True,
    ),
    MetricSpec(
        "conventional_accuracy",
        "conventional accuracy (seen)",
        ("conventional_accuracy", "estimate"),
        ("conventional_accuracy",),
        True,
    ),
    MetricSpec(
        "ece_seen_raw",
        "ECE seen (raw)",
        ("calibration", "raw", "sides", "seen", "expected_calibration_error"),
        ("calibration", "raw", "sides", "seen", "expected_calibration_error_interval"),
        False,
    ),
    MetricSpec(
        "ece_unseen_raw",
        "ECE unseen (raw)",
        ("calibration", "raw", "sides", "unseen", "expected_calibration_error"),
        ("calibration", "raw", "sides", "unseen", "expected_calibration_error_interval"),
        False,
    ),
    MetricSpec(
        "ece_unseen_temperature",
        "ECE unseen (temperature)",
        ("calibration", "temperature", "sides", "unseen", "expected_calibration_error"),
        ("calibration", "temperature", "sides", "unseen", "expected_calibration_error_interval"),
        False,
    ),
    MetricSpec(
        "nll_unseen_raw",
        "NLL unseen (raw)",
        ("calibration", "raw", "sides", "unseen", "negative_log_likelihood"),
        None,
        False,
    ),
    MetricSpec(
        "brier_unseen_raw", "Brier unseen (raw)", ("calibration", "raw", "sides", "unseen", "brier_score"), None, False
    ),
)
METRIC_BY_KEY = {m.key: m for m in METRICS}
#: A misspelt path would read NaN for every entry, silently: check each against the scores.json contract.
_UNKNOWN_PATHS = [p for m in METRICS for p in (m.path, m.interval_path) if p and not path_resolves(p)]
if _UNKNOWN_PATHS:
    raise ImportError(f"spbench.leaderboard.values.METRICS: not fields of a ScoresDocument: {_UNKNOWN_PATHS}")


@dataclass(frozen=True)
class Value:
    """A number over one or more seeds: mean, std (ddof=1; NaN for one seed) and
    the mean of the per-seed interval bounds (NaN when no interval)."""

    estimate: float
    std: float = float("nan")
    low: float = float("nan")
    high: float = float("nan")
    n_seeds: int = 1

    @property
    def has_interval(self) -> bool:
        return math.isfinite(self.low) and math.isfinite(self.high)

    def to_dict(self) -> dict[str, float | int]:
        return {"estimate": self.estimate, "std": self.std, "low": self.low, "high": self.high, "n_seeds": self.n_seeds}


def _get(node: object, path: Iterable[str]) -> object:
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _num(value: object) -> float:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else float("nan")


def seed_values(scores: Mapping[str, Any]) -> dict[str, Value]:
    """The leaderboard numbers of one scores.json (one seed): metric key -> Value."""
    out = {}
    for spec in METRICS:
        estimate = _num(_get(scores, spec.path))
        low = high = float("nan")
        if spec.interval_path is not None:
            interval = _get(scores, spec.interval_path)
            if isinstance(interval, dict):
                low, high = _num(interval.get("low")), _num(interval.get("high"))
        out[spec.key] = Value(estimate=estimate, low=low, high=high)
    conv, sp = out["conventional_accuracy"].estimate, out["semantic_projection_accuracy"].estimate
    out["gap"] = Value(estimate=conv - sp)  # percentage points of accuracy lost on unseen types
    for name, entry in (scores.get("calibration") or {}).items():
        if name == "raw" or not isinstance(entry, dict) or not entry.get("available"):
            continue
        ece = _num(_get(entry, ("sides", "unseen", "expected_calibration_error")))
        found = _get(entry, ("sides", "unseen", "expected_calibration_error_interval"))
        interval = found if isinstance(found, dict) else {}
        out[f"calibrator:{name}"] = Value(estimate=ece, low=_num(interval.get("low")), high=_num(interval.get("high")))
    return out


def mean_values(per_seed: Sequence[dict[str, Value]]) -> dict[str, Value]:
    """Mean ± std over seeds of every key present in all seeds; interval = mean of the bounds."""
    if not per_seed:
        return {}
    keys = [k for k in per_seed[0] if all(k in v for v in per_seed)]
    out = {}
    for key in keys:
        est = [v[key].estimate for v in per_seed]
        mean, std = aggregate_seeds(est)
        lows = np.array([v[key].low for v in per_seed], dtype=np.float64)
        highs = np.array([v[key].high for v in per_seed], dtype=np.float64)
        bounded = bool(np.isfinite(lows).all() and np.isfinite(highs).all())
        out[key] = Value(
            estimate=mean,
            std=std,
            low=float(lows.mean()) if bounded else float("nan"),
            high=float(highs.mean()) if bounded else float("nan"),
            n_seeds=int(np.isfinite(est).sum()),
        )
    return out


def best_calibrator(values: dict[str, Value]) -> tuple[str | None, Value | None]:
    """The calibrator (not raw) with the lowest unseen ECE; (None, None) when there is none.
    Calibrators within the fitted tolerance of the lowest tie (:func:`pick_lowest`)."""
    options = {
        k.split(":", 1)[1]: v for k, v in values.items() if k.startswith("calibrator:") and math.isfinite(v.estimate)
    }
    name = pick_lowest({k: v.estimate for k, v in options.items()})
    return (name, options[name]) if name is not None else (None, None)


#: Which calibrator a tie goes to: the simplest first (one parameter, then a matrix, then features).
CALIBRATOR_ORDER = ("temperature", "dirichlet", "density_aware")


def pick_lowest(values: dict[str, float]) -> str | None:
    """The calibrator with the lowest value, where values within the fitted tolerance
    (:data:`spbench.scoring.tolerance.FITTED`) of the lowest count as tied and the tie goes to the first in
    :data:`CALIBRATOR_ORDER` (then by name): a rounding-level difference between two calibrators that
    fit the same optimum (density-aware with zero weights is temperature scaling) never flips the
    label from one machine to another."""
    finite = {k: v for k, v in values.items() if math.isfinite(v)}
    if not finite:
        return None
    low = min(finite.values())
    tied = [k for k, v in finite.items() if FITTED.allows(v, low)]
    order = {name: k for k, name in enumerate(CALIBRATOR_ORDER)}
    return min(tied, key=lambda k: (order.get(k, len(order)), k))
