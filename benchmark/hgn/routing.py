"""HGN edge/cloud routing: one threshold per sample and the vectorised θ sweep, Tables 2–3 (docs/protocol.md §5).

For a threshold θ the controller **keeps the edge prediction iff conf > θ**
(conf = max edge probability), else it offloads to the cloud, whose answer
overrides the edge prediction.  Ideal selection (Table 2): E when the edge is
right or both are wrong, C when only the cloud is right.  Positive class =
keep on edge (Table 3): TP kept & ideal E, FP kept & ideal C, FN offloaded &
ideal E, TN offloaded & ideal C.  The cells describe the controller's
*decision*; a deadline changes what the user gets (accuracy, latency, UUI),
not the decision.

The sweep is vectorised.  Each sample is offloaded for every θ_j ≥ conf_i,
i.e. from grid position b_i = searchsorted(θ_sorted, conf_i, "left") on.  Every
per-θ count is "its value if kept, summed over all samples" plus the
cumulative sum over grid positions of per-position sums of
(value if offloaded − value if kept): one ``searchsorted``, one ``bincount``
and one ``cumsum`` for all thresholds, with no pass per threshold.  The p95
latency is an order statistic of a multiset that changes with θ; it is found
for all thresholds at once by block counting over the globally sorted
latencies (see :func:`_quantile_per_threshold`).

The checks of the inputs are in :mod:`spbench.hgn.inputs`, Table 4 and the Pareto
front in :mod:`spbench.hgn.pareto`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypedDict, Unpack

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from spbench.errors import InvalidInputError
from spbench.hgn.inputs import check_routing_inputs, check_thresholds
from spbench.hgn.latency import LatencyModel, as_latency_array, effective_latency
from spbench.hgn.pareto import nan_ratio
from spbench.hgn.uui import DEFAULT_PENALTIES, SCENARIOS, assign_scenarios, check_penalties

__all__ = ["SWEEP_COLUMNS", "RoutingOutcome", "route", "sweep", "sweep_loop"]

SWEEP_COLUMNS = (
    "threshold",
    "tp",
    "fp",
    "fn",
    "tn",
    "precision",
    "recall",
    "f1",
    "specificity",
    "routing_accuracy",
    "accuracy",
    "offload_rate",
    "mean_latency_ms",
    "p95_latency_ms",
    "deadline_miss_rate",
    "uui",
    "s1",
    "s2",
    "s3",
    "s4",
    "s5",
)


def _latency_arrays(
    n: int,
    edge_latency_ms: ArrayLike,
    cloud_latency_ms: ArrayLike,
    network_ms: ArrayLike,
    latency: LatencyModel | None,
    latency_seed: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    if latency is not None:
        if not isinstance(latency, LatencyModel):
            raise InvalidInputError("latency: expected a spbench.hgn.latency.LatencyModel")
        return latency.per_sample(n, seed=latency_seed)
    return (
        as_latency_array(edge_latency_ms, n, name="edge_latency_ms"),
        as_latency_array(network_ms, n, name="network_ms"),
        as_latency_array(cloud_latency_ms, n, name="cloud_latency_ms"),
    )


# ---------------------------------------------------------------------------------------------
# One threshold, per sample
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RoutingOutcome:
    """What the controller did for every sample at one θ (all (N,))."""

    threshold: float
    offloaded: NDArray[np.bool_]
    late: NDArray[np.bool_]
    final_pred: NDArray[np.int64]
    correct: NDArray[np.bool_]
    latency_ms: NDArray[np.float64]
    scenario: NDArray[np.int8]
    penalty: NDArray[np.float64]
    ideal_edge: NDArray[np.bool_]


class _RouteOptions(TypedDict, total=False):
    """The keyword options of :func:`route`, as :func:`sweep_loop` passes them on."""

    edge_latency_ms: ArrayLike
    cloud_latency_ms: ArrayLike
    network_ms: ArrayLike
    deadline_ms: float | None
    penalties: ArrayLike
    latency: LatencyModel | None
    latency_seed: int


def route(
    edge_probs: ArrayLike,
    cloud_pred: ArrayLike,
    labels: ArrayLike,
    threshold: float,
    *,
    edge_latency_ms: ArrayLike = 0.0,
    cloud_latency_ms: ArrayLike = 0.0,
    network_ms: ArrayLike = 0.0,
    deadline_ms: float | None = None,
    penalties: ArrayLike = DEFAULT_PENALTIES,
    latency: LatencyModel | None = None,
    latency_seed: int = 0,
) -> RoutingOutcome:
    """Route every sample at one threshold (the plain, per-sample definition)."""
    inp = check_routing_inputs(edge_probs, cloud_pred, labels)
    (thr,) = check_thresholds([threshold])
    pen = check_penalties(penalties)
    le, ln, lc = _latency_arrays(inp.n, edge_latency_ms, cloud_latency_ms, network_ms, latency, latency_seed)
    kept_ms, off_ms, late_if_off = effective_latency(le, ln, lc, deadline_ms)
    offloaded = inp.confidence <= inp.comparable(thr)
    late = offloaded & late_if_off
    use_cloud = offloaded & ~late
    final = np.where(use_cloud, inp.cloud_pred, inp.edge_pred)
    scen = assign_scenarios(inp.edge_pred, inp.cloud_pred, inp.labels, offloaded, late)
    e_ok = inp.edge_pred == inp.labels
    c_ok = inp.cloud_pred == inp.labels
    return RoutingOutcome(
        threshold=float(thr),
        offloaded=offloaded,
        late=late,
        final_pred=final,
        correct=final == inp.labels,
        latency_ms=np.where(offloaded, off_ms, kept_ms),
        scenario=scen,
        penalty=pen[scen - 1],
        ideal_edge=e_ok | ~c_ok,
    )


# ---------------------------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------------------------
#: Per-threshold counts (float64 at run time; numpy's stubs type a weighted bincount's cumsum as integer).
_Counts = NDArray[np.floating[Any]] | NDArray[np.integer[Any]]


def _metrics_frame(
    thr: NDArray[np.float64],
    tp: _Counts,
    fp: _Counts,
    fn: _Counts,
    tn: _Counts,
    correct: _Counts,
    lat_sum: NDArray[np.float64],
    p95: NDArray[np.float64],
    late: _Counts,
    scen_counts: _Counts,
    n: int,
    pen: NDArray[np.float64],
) -> pd.DataFrame:
    precision = nan_ratio(tp, tp + fp)
    recall = nan_ratio(tp, tp + fn)
    with np.errstate(invalid="ignore", divide="ignore"):
        # Harmonic mean of P and R: NaN where either is undefined, 0 where both are 0.
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
    f1 = np.where(np.isnan(precision) | np.isnan(recall), np.nan, f1)
    shares = scen_counts / n
    frame = pd.DataFrame(
        {
            "threshold": thr,
            "tp": tp.astype(np.int64),
            "fp": fp.astype(np.int64),
            "fn": fn.astype(np.int64),
            "tn": tn.astype(np.int64),
            "precision": precision,
            "recall": recall,
            "f1": f1,
            "specificity": nan_ratio(tn, tn + fp),
            "routing_accuracy": (tp + tn) / n,
            "accuracy": correct / n,
            "offload_rate": (fn + tn) / n,
            "mean_latency_ms": lat_sum / n,
            "p95_latency_ms": p95,
            "deadline_miss_rate": late / n,
            "uui": shares @ pen,
        }
    )
    for j, s in enumerate(SCENARIOS):
        frame[s] = shares[:, j]
    return frame


def _quantile_per_threshold(
    kept_ms: NDArray[np.float64], off_ms: NDArray[np.float64], pos: NDArray[np.intp], n_thr: int, q: float
) -> NDArray[np.float64]:
    """``np.quantile(latency_j, q)`` (linear interpolation) for every grid
    position j, where sample i costs ``kept_ms[i]`` for j < pos[i] and
    ``off_ms[i]`` for j ≥ pos[i], with no pass over the samples per threshold.

    All 2N candidate values are sorted once; each is *active* on a contiguous
    range of grid positions.  Per block of the sorted values a difference
    array over positions gives the active counts C[j, block]; the block that
    holds the wanted order statistic is found from cumulative counts, and the
    exact element inside it from an active mask over that block only.
    """
    n = kept_ms.size
    values = np.concatenate([kept_ms, off_ms])
    start = np.concatenate([np.zeros(n, dtype=np.int64), pos])
    end = np.concatenate([pos, np.full(n, n_thr, dtype=np.int64)])
    live = start < end  # values never active (kept value of a sample offloaded everywhere, ...)
    values, start, end = values[live], start[live], end[live]
    order = np.argsort(values)  # ties between equal values are interchangeable: no stable sort needed
    values, start, end = values[order], start[order], end[order]
    m = values.size
    bs = max(64, int(np.sqrt(m)))
    n_blocks = (m + bs - 1) // bs
    block = np.arange(m) // bs
    diff = np.bincount(start * n_blocks + block, minlength=(n_thr + 1) * n_blocks)
    diff = diff - np.bincount(end * n_blocks + block, minlength=(n_thr + 1) * n_blocks)
    counts = np.cumsum(diff.reshape(n_thr + 1, n_blocks)[:n_thr], axis=0)  # (G, B) active per block
    cum = np.cumsum(counts, axis=1)
    h = (n - 1) * q
    lo = int(np.floor(h))
    ks = (lo, min(lo + 1, n - 1))
    jj = np.arange(n_thr)
    stats: list[NDArray[np.float64]] = []
    for k in ks:  # two order statistics, each for every threshold at once
        blk = np.argmax(cum > k, axis=1)  # first block whose cumulative count passes k
        before = np.where(blk > 0, cum[jj, blk - 1], 0)
        rank = k - before
        idx = blk[:, None] * bs + np.arange(bs)[None, :]
        valid = idx < m
        idx = np.minimum(idx, m - 1)
        active = valid & (start[idx] <= jj[:, None]) & (jj[:, None] < end[idx])
        c = np.cumsum(active, axis=1)
        inner = np.argmax(c > rank[:, None], axis=1)
        stats.append(values[idx[jj, inner]])
    v_lo, v_hi = stats
    quantiles: NDArray[np.float64] = v_lo + (h - lo) * (v_hi - v_lo)
    return quantiles


def sweep(
    edge_probs: ArrayLike,
    cloud_pred: ArrayLike,
    labels: ArrayLike,
    thresholds: ArrayLike | None = None,
    *,
    edge_latency_ms: ArrayLike = 0.0,
    cloud_latency_ms: ArrayLike = 0.0,
    network_ms: ArrayLike = 0.0,
    deadline_ms: float | None = None,
    penalties: ArrayLike = DEFAULT_PENALTIES,
    latency: LatencyModel | None = None,
    latency_seed: int = 0,
    p95: bool = True,
) -> pd.DataFrame:
    """One row per threshold with the columns of :data:`SWEEP_COLUMNS`.

    ``edge_probs`` (N, K) (raw or calibrated); ``cloud_pred`` (N,) class
    indices or (N, K) probabilities; ``labels`` (N,).  Latencies are
    milliseconds, scalars or (N,) arrays, or a ``latency`` model (drawn once
    with ``latency_seed``).  A cloud answer later than ``deadline_ms`` is
    ignored and the edge prediction stands.  Undefined ratios are NaN.
    """
    inp = check_routing_inputs(edge_probs, cloud_pred, labels)
    thr = check_thresholds(thresholds)
    pen = check_penalties(penalties)
    n = inp.n
    if n == 0:
        raise InvalidInputError("sweep: needs at least one sample")
    le, ln, lc = _latency_arrays(n, edge_latency_ms, cloud_latency_ms, network_ms, latency, latency_seed)
    kept_ms, off_ms, late_off = effective_latency(le, ln, lc, deadline_ms)

    e_ok = inp.edge_pred == inp.labels
    c_ok = inp.cloud_pred == inp.labels
    ideal_c = ~e_ok & c_ok
    scen_kept = assign_scenarios(inp.edge_pred, inp.cloud_pred, inp.labels, np.zeros(n, bool))
    scen_off = assign_scenarios(inp.edge_pred, inp.cloud_pred, inp.labels, np.ones(n, bool), late_off)
    correct_off = np.where(late_off, e_ok, c_ok)

    order = np.argsort(thr, kind="stable")
    t_sorted = thr[order]
    g = thr.size
    # offloaded for sorted θ index ≥ pos; θ compared in the probabilities' float type
    pos = np.searchsorted(inp.comparable(t_sorted), inp.confidence, side="left")

    def accumulate(if_kept: NDArray[np.float64], if_off: NDArray[np.float64]) -> NDArray[np.float64]:
        # total if everything were kept + cumulative per-position change from offloading
        change = np.bincount(pos, weights=if_off - if_kept, minlength=g + 1)[:g]
        total: NDArray[np.float64] = if_kept.sum() + np.cumsum(change)
        return total

    n_off = np.cumsum(np.bincount(pos, minlength=g + 1)[:g])
    correct = accumulate(e_ok.astype(np.float64), correct_off.astype(np.float64))
    lat_sum = accumulate(kept_ms, off_ms)
    late = np.cumsum(np.bincount(pos, weights=late_off.astype(np.float64), minlength=g + 1)[:g])
    # Scenario counts: S(kept) everywhere, then per position move offloaded samples from
    # their kept scenario to their offloaded one (one 2-D bincount).
    base = np.bincount(scen_kept - 1, minlength=5).astype(np.float64)
    moved = (
        np.bincount(pos * 5 + (scen_off - 1), minlength=(g + 1) * 5)
        - np.bincount(pos * 5 + (scen_kept - 1), minlength=(g + 1) * 5)
    ).reshape(g + 1, 5)[:g]
    scen_counts = base + np.cumsum(moved, axis=0)

    # Table 3: ideal C among the offloaded samples gives TN; the rest follow.
    n_ideal_c = ideal_c.sum()
    n_off_ideal_c = np.cumsum(np.bincount(pos, weights=ideal_c.astype(np.float64), minlength=g + 1)[:g])
    tn = n_off_ideal_c
    fn = n_off - tn
    fp = n_ideal_c - tn
    tp = (n - n_off) - fp
    if p95:
        p95_sorted = _quantile_per_threshold(kept_ms, off_ms, pos, g, 0.95)
    else:
        p95_sorted = np.full(g, np.nan)
    frame = _metrics_frame(
        t_sorted,
        tp,
        fp,
        fn,
        tn,
        correct,
        lat_sum,
        p95_sorted,
        late,
        scen_counts,
        n,
        pen,
    )
    # back to the caller's threshold order
    inv = np.empty_like(order)
    inv[order] = np.arange(g)
    return frame.iloc[inv].reset_index(drop=True)


def sweep_loop(
    edge_probs: ArrayLike,
    cloud_pred: ArrayLike,
    labels: ArrayLike,
    thresholds: ArrayLike | None = None,
    **kw: Unpack[_RouteOptions],
) -> pd.DataFrame:
    """Reference implementation: one :func:`route` pass per threshold (for
    tests and the performance comparison; use :func:`sweep`)."""
    thr = check_thresholds(thresholds)
    inp = check_routing_inputs(edge_probs, cloud_pred, labels)
    pen = check_penalties(kw.get("penalties", DEFAULT_PENALTIES))
    n = inp.n
    rows: list[tuple[object, ...]] = []
    for t in thr:
        o = route(edge_probs, cloud_pred, labels, float(t), **kw)
        kept = ~o.offloaded
        tp = np.sum(kept & o.ideal_edge)
        fp = np.sum(kept & ~o.ideal_edge)
        fn = np.sum(o.offloaded & o.ideal_edge)
        tn = np.sum(o.offloaded & ~o.ideal_edge)
        counts = np.array([np.sum(o.scenario == s) for s in range(1, 6)], dtype=float)
        rows.append(
            (
                t,
                tp,
                fp,
                fn,
                tn,
                o.correct.sum(),
                o.latency_ms.sum(),
                float(np.quantile(o.latency_ms, 0.95)),
                o.late.sum(),
                counts,
            )
        )
    cols = list(zip(*rows))
    tp_, fp_, fn_, tn_, correct, lat_sum, p95, late = (np.array(c, dtype=float) for c in cols[1:9])
    return _metrics_frame(np.array(cols[0]), tp_, fp_, fn_, tn_, correct, lat_sum, p95, late, np.array(cols[9]), n, pen)
