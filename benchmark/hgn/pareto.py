"""Table 4, the accuracy–latency Pareto front and the best point under a latency budget (docs/protocol.md §5).

Table 4 averages the routing metrics over the θ grid; the front is paper Fig. 18's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError

__all__ = ["TABLE4_COLUMNS", "best_under_budget", "nan_ratio", "pareto_front", "summarize_sweeps"]

TABLE4_COLUMNS = (
    "precision",
    "recall",
    "f1",
    "specificity",
    "routing_accuracy",
    "accuracy",
    "offload_rate",
    "mean_latency_ms",
    "uui",
)


def nan_ratio(num: ArrayLike, den: ArrayLike) -> NDArray[np.float64]:
    """num / den elementwise (float64); NaN where den is 0: an undefined ratio is NaN, never 0."""
    numerator = np.asarray(num, dtype=np.float64)
    denominator = np.asarray(den, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio: NDArray[np.float64] = np.where(
            denominator > 0, numerator / np.where(denominator > 0, denominator, 1.0), np.nan
        )
        return ratio


def summarize_sweeps(sweeps: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Table 4: each metric averaged over the threshold grid, per calibrator.

    Thresholds where a ratio is undefined (e.g. precision when nothing is
    kept) are left out of its average; ``n_thresholds`` is the grid size.
    """
    rows = []
    for name, df in sweeps.items():
        row = {"calibrator": name, "n_thresholds": int(len(df))}
        for col in TABLE4_COLUMNS:
            vals = df[col].to_numpy(dtype=np.float64)
            row[col] = float(np.nanmean(vals)) if np.any(np.isfinite(vals)) else float("nan")
        row["n_thresholds_precision_defined"] = int(np.isfinite(df["precision"]).sum())
        rows.append(row)
    return pd.DataFrame(rows)


def pareto_front(
    sweeps: Mapping[str, pd.DataFrame],
    *,
    edge_only: Mapping[str, float] | None = None,
    cloud_only: Mapping[str, float] | None = None,
) -> pd.DataFrame:
    """All (calibrator, θ) points with ``on_front`` marking the accuracy–latency
    Pareto front (no other point has lower-or-equal mean latency and
    higher-or-equal accuracy with one strictly better).

    ``edge_only`` / ``cloud_only``: ``{"mean_latency_ms": .., "accuracy": ..}``
    of the baselines; by default the first calibrator's lowest-θ row (keeps
    everything) and highest-θ row (offloads everything).  Adds
    ``speedup_vs_cloud`` (cloud-only mean latency / point mean latency) and
    ``accuracy_gain_vs_edge`` (accuracy − edge-only accuracy).
    """
    frames = []
    for name, df in sweeps.items():
        f = df[["threshold", "mean_latency_ms", "accuracy", "uui", "offload_rate"]].copy()
        f.insert(0, "calibrator", name)
        frames.append(f)
    if not frames:
        raise InvalidInputError("pareto_front: no sweeps given")
    pts = pd.concat(frames, ignore_index=True)
    first = next(iter(sweeps.values()))
    lo_row = first.loc[first["threshold"].idxmin()]
    hi_row = first.loc[first["threshold"].idxmax()]
    edge_only = edge_only or {"mean_latency_ms": lo_row["mean_latency_ms"], "accuracy": lo_row["accuracy"]}
    cloud_only = cloud_only or {"mean_latency_ms": hi_row["mean_latency_ms"], "accuracy": hi_row["accuracy"]}
    lat = pts["mean_latency_ms"].to_numpy(dtype=np.float64)
    acc = pts["accuracy"].to_numpy(dtype=np.float64)
    # Sort by latency; a point is on the front if it has the best accuracy of its
    # latency and beats every point of strictly lower latency.
    order = np.lexsort((-acc, lat))
    lat_s, acc_s = lat[order], acc[order]
    uniq, first_idx = np.unique(lat_s, return_index=True)
    group = np.searchsorted(uniq, lat_s)
    gmax = np.maximum.reduceat(acc_s, first_idx)
    prev_best = np.concatenate([[-np.inf], np.maximum.accumulate(gmax)[:-1]])
    on_sorted = (acc_s == gmax[group]) & (acc_s > prev_best[group])
    on = np.empty_like(on_sorted)
    on[order] = on_sorted
    pts["on_front"] = on
    pts["speedup_vs_cloud"] = nan_ratio(np.full(lat.size, cloud_only["mean_latency_ms"]), lat)
    pts["accuracy_gain_vs_edge"] = acc - float(edge_only["accuracy"])
    pts["is_edge_only"] = (
        np.isclose(lat, edge_only["mean_latency_ms"])
        & np.isclose(acc, edge_only["accuracy"])
        & (pts["offload_rate"].to_numpy() == 0)
    )
    pts["is_cloud_only"] = pts["offload_rate"].to_numpy() == 1
    return pts


def best_under_budget(points: pd.DataFrame, budget_ms: float) -> dict[str, Any] | None:
    """The (calibrator, θ) point of highest accuracy whose mean latency is at
    most ``budget_ms`` (ties: lower latency, then lower θ); None if none fits."""
    if not np.isfinite(budget_ms) or budget_ms < 0:
        raise InvalidInputError(f"latency budget must be a non-negative number of ms, found {budget_ms}")
    ok = points[points["mean_latency_ms"] <= budget_ms]
    if ok.empty:
        return None
    best = ok.sort_values(["accuracy", "mean_latency_ms", "threshold"], ascending=[False, True, True]).iloc[0]
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in best.to_dict().items()}
