"""Threshold choice: *selected* on validation data vs *oracle* on the reported data (docs/protocol.md §7).

The paper picks θ on the same data it reports (here: ``oracle``).  The
benchmark also reports ``selected``: θ chosen on validation data and then
applied to the reported data, which is what a deployed controller could do.
Both are labelled in every report.

Objectives:

* ``"min_uui"``: the θ of lowest UUI (the lowest such θ on ties);
* ``"max_accuracy"``: the θ of highest HGN accuracy whose mean latency is at
  most ``latency_budget_ms`` (ties: lower mean latency, then lower θ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from spbench.config import OBJECTIVES
from spbench.errors import InvalidInputError

__all__ = ["OBJECTIVES", "ThresholdChoice", "choose_threshold", "row_at", "selected_and_oracle"]


@dataclass(frozen=True)
class ThresholdChoice:
    """A chosen θ: ``label`` is ``"selected"`` (chosen on ``chosen_on`` =
    validation, applied to the reported data) or ``"oracle"`` (chosen on the
    reported data itself).  ``threshold`` is NaN when no θ satisfies the
    latency budget."""

    label: str
    objective: str
    threshold: float
    chosen_on: str
    latency_budget_ms: float | None = None

    def to_dict(self) -> dict[str, str | float | None]:
        return dict(self.__dict__)


def _check_objective(objective: str, latency_budget_ms: float | None) -> None:
    if objective not in OBJECTIVES:
        raise InvalidInputError(f"threshold objective: expected one of {OBJECTIVES}, found {objective!r}")
    if objective == "max_accuracy":
        if latency_budget_ms is None or not np.isfinite(latency_budget_ms) or latency_budget_ms < 0:
            raise InvalidInputError(
                "threshold objective 'max_accuracy' needs a non-negative latency_budget_ms "
                f"(e.g. the paper's 150 ms), found {latency_budget_ms!r}"
            )


def choose_threshold(
    sweep: pd.DataFrame, *, objective: str = "min_uui", latency_budget_ms: float | None = None
) -> float:
    """The θ of ``sweep`` that best meets ``objective`` (NaN if none is feasible)."""
    _check_objective(objective, latency_budget_ms)
    df = sweep.sort_values("threshold", kind="stable")
    if objective == "min_uui":
        u = df["uui"].to_numpy(dtype=np.float64)
        if not np.any(np.isfinite(u)):
            return float("nan")
        return float(df["threshold"].iloc[int(np.nanargmin(u))])
    ok = df[df["mean_latency_ms"] <= latency_budget_ms]
    if ok.empty:
        return float("nan")
    best = ok.sort_values(["accuracy", "mean_latency_ms", "threshold"], ascending=[False, True, True])
    return float(best["threshold"].iloc[0])


def row_at(sweep: pd.DataFrame, threshold: float) -> pd.Series | None:
    """The sweep row at ``threshold`` (nearest grid point within 1e-9), or None."""
    if not np.isfinite(threshold):
        return None
    t = sweep["threshold"].to_numpy(dtype=np.float64)
    i = int(np.argmin(np.abs(t - threshold)))
    if abs(t[i] - threshold) > 1e-9:
        return None
    return sweep.iloc[i]


def selected_and_oracle(
    validation_sweep: pd.DataFrame,
    reported_sweep: pd.DataFrame,
    *,
    objective: str = "min_uui",
    latency_budget_ms: float | None = None,
) -> tuple[ThresholdChoice, ThresholdChoice]:
    """``(selected, oracle)``: θ chosen on validation and on the reported data.
    Look the metrics up with :func:`row_at` on the reported sweep (both sweeps
    should share one grid)."""
    sel = choose_threshold(validation_sweep, objective=objective, latency_budget_ms=latency_budget_ms)
    ora = choose_threshold(reported_sweep, objective=objective, latency_budget_ms=latency_budget_ms)
    return (
        ThresholdChoice("selected", objective, sel, "validation", latency_budget_ms),
        ThresholdChoice("oracle", objective, ora, "reported data", latency_budget_ms),
    )
