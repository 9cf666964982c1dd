"""User Upsetness Index (docs/protocol.md §6, paper §6.6, Table 5).

Per sample, with y the label and ŷ_E, ŷ_C the edge and cloud predictions:

=====  ==========================================================  =======
S1     ŷ_E = y and (kept, or offloaded and ŷ_C = y)                0
S2     ŷ_E ≠ y, offloaded, ŷ_C = y                 (late)          1
S3     ŷ_E ≠ y and (kept, or offloaded and ŷ_C = ŷ_E) (incorrect)  5
S4     ŷ_E ≠ y, offloaded, ŷ_C ≠ y, ŷ_C ≠ ŷ_E  (late, incorrect)   6
S5     ŷ_E = y, offloaded, ŷ_C ≠ y      (late, incorrect override) 7
=====  ==========================================================  =======

The paper's Table 5 writes "conf > θ" for S2; docs/protocol.md §6 reads it as
offloaded.  A cloud answer that misses the deadline is ignored: the user got
the edge prediction, so the sample counts as kept (S1 or S3).

UUI(θ) = mean penalty = shares(θ) · penalties, so every penalty set is one
matrix product over the per-θ scenario shares (see :func:`penalty_sensitivity`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from spbench.config import DEFAULT_PENALTIES, check_penalties

__all__ = [
    "SCENARIOS",
    "DEFAULT_PENALTIES",
    "assign_scenarios",
    "check_penalties",
    "penalties_from",
    "uui_curve",
    "UUISummary",
    "summarize_uui",
    "penalty_sensitivity",
]

SCENARIOS = ("s1", "s2", "s3", "s4", "s5")


def penalties_from(late: float, incorrect: float, override: float = 1.0) -> tuple[float, ...]:
    """Penalties built from their parts: S1 0, S2 late, S3 incorrect, S4 incorrect + late,
    S5 incorrect + late + override.  The paper's (0, 1, 5, 6, 7) is late=1, incorrect=5, override=1."""
    return (0.0, float(late), float(incorrect), float(incorrect + late), float(incorrect + late + override))


def assign_scenarios(
    edge_pred: ArrayLike, cloud_pred: ArrayLike, labels: ArrayLike, offloaded: ArrayLike, late: ArrayLike | None = None
) -> NDArray[np.int8]:
    """Scenario number 1..5 of every sample (int8 (N,)).

    ``offloaded``: the controller sent the sample to the cloud (conf ≤ θ);
    ``late``: its cloud answer missed the deadline and was ignored.
    """
    e = np.asarray(edge_pred)
    c = np.asarray(cloud_pred)
    y = np.asarray(labels)
    off = np.asarray(offloaded, dtype=bool)
    if late is not None:
        off = off & ~np.asarray(late, dtype=bool)
    e_ok = e == y
    c_ok = c == y
    # Kept (or late): S1 if the edge is right, S3 if not.
    out = np.where(e_ok, 1, 3).astype(np.int8)
    out = np.where(off & e_ok & ~c_ok, 5, out)
    out = np.where(off & ~e_ok & c_ok, 2, out)
    out = np.where(off & ~e_ok & ~c_ok & (c != e), 4, out)
    # off & ~e_ok & c == e stays S3 (the same misprediction); off & e_ok & c_ok stays S1.
    return out.astype(np.int8)


def uui_curve(shares: ArrayLike, penalties: ArrayLike = DEFAULT_PENALTIES) -> NDArray[np.float64]:
    """UUI per row of scenario ``shares`` ((G, 5) → (G,))."""
    curve: NDArray[np.float64] = np.asarray(shares, dtype=np.float64) @ check_penalties(penalties)
    return curve


@dataclass(frozen=True)
class UUISummary:
    """UUI over a threshold grid: minimum, its arg-min θ (the lowest θ among
    ties), edge-only (θ keeps everything) and cloud-only (θ offloads
    everything) UUI, the grid maximum, and the share of the possible
    improvement reached, (UUI_edge − UUI_min) / (UUI_max − UUI_min) (NaN when
    the curve is flat)."""

    minimum: float
    argmin_threshold: float
    edge_only: float
    cloud_only: float
    maximum: float
    improvement_share: float
    relative_drop: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


def summarize_uui(
    thresholds: ArrayLike, uui: ArrayLike, *, edge_only: float | None = None, cloud_only: float | None = None
) -> UUISummary:
    """Summarise a UUI curve.  Without ``edge_only`` / ``cloud_only`` the values
    at the lowest and highest θ of the grid are taken (θ = 0 keeps every sample,
    θ = 1 offloads every one)."""
    t = np.asarray(thresholds, dtype=np.float64)
    u = np.asarray(uui, dtype=np.float64)
    order = np.argsort(t, kind="stable")
    t, u = t[order], u[order]
    if t.size == 0 or not np.any(np.isfinite(u)):
        nan = float("nan")
        return UUISummary(nan, nan, nan, nan, nan, nan, nan)
    i = int(np.nanargmin(u))  # first (lowest θ) minimum
    umin, umax = float(u[i]), float(np.nanmax(u))
    e = float(u[0]) if edge_only is None else float(edge_only)
    c = float(u[-1]) if cloud_only is None else float(cloud_only)
    share = (e - umin) / (umax - umin) if umax > umin else float("nan")
    rel = (e - umin) / e if e > 0 else float("nan")
    return UUISummary(umin, float(t[i]), e, c, umax, float(share), float(rel))


def penalty_sensitivity(
    sweeps: Mapping[str, pd.DataFrame],
    *,
    late: Sequence[float] = (0.5, 1.0, 2.0),
    incorrect: Sequence[float] = (3.0, 5.0, 10.0),
    override: float = 1.0,
) -> pd.DataFrame:
    """How the arg-min θ and the calibrators' UUI ranking move with the penalties.

    ``sweeps`` maps calibrator name → sweep table (with ``threshold`` and
    ``s1..s5``).  One row per (late, incorrect, calibrator): the penalties
    used, min UUI, arg-min θ, rank (1 = lowest minimum UUI; equal minima share
    a rank) and whether the (late, incorrect) cell is the paper's default.
    """
    rows = []
    grid = [(lt, inc) for lt in late for inc in incorrect]
    pen = np.array([penalties_from(lt, inc, override) for lt, inc in grid]).T  # (5, P)
    per_cal = {}
    for name, df in sweeps.items():
        shares = df[list(SCENARIOS)].to_numpy(dtype=np.float64)
        thr = df["threshold"].to_numpy(dtype=np.float64)
        curves = shares @ pen  # (G, P): every penalty set at once
        per_cal[name] = (thr, curves)
    for p, (lt, inc) in enumerate(grid):
        mins = {}
        for name, (thr, curves) in per_cal.items():
            s = summarize_uui(thr, curves[:, p])
            mins[name] = s
        values = np.array([mins[n].minimum for n in mins])
        ranks = pd.Series(values).rank(method="min").to_numpy()
        for (name, s), rank in zip(mins.items(), ranks):
            rows.append(
                {
                    "late_penalty": lt,
                    "incorrect_penalty": inc,
                    "override_penalty": override,
                    "penalties": " ".join(f"{x:g}" for x in pen[:, p]),
                    "calibrator": name,
                    "uui_min": s.minimum,
                    "argmin_threshold": s.argmin_threshold,
                    "edge_only_uui": s.edge_only,
                    "rank": int(rank) if np.isfinite(rank) else -1,
                    "is_default": bool(np.isclose(lt, 1.0) and np.isclose(inc, 5.0) and np.isclose(override, 1.0)),
                }
            )
    return pd.DataFrame(rows)
