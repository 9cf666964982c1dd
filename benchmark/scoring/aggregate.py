"""Aggregate one model's scores over frozen split seeds (docs/protocol.md §8).

Unseen-type accuracy moves with the choice of unseen types, so a model is
reported per split seed and as mean ± std over the seeds.  Each seed's score
keeps its own split hash; scores of different datasets, sizes or
vocabularies are never mixed, and the same split may appear only once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np

from spbench.errors import SplitMismatchError
from spbench.scoring.stats import aggregate_seeds

#: (column, path into scores.json) of the aggregated headline numbers.
HEADLINE = (
    ("conventional_accuracy", ("conventional_accuracy", "estimate")),
    ("semantic_projection_accuracy", ("semantic_projection_accuracy", "estimate")),
    ("ece_seen_raw", ("calibration", "raw", "sides", "seen", "expected_calibration_error")),
    ("ece_unseen_raw", ("calibration", "raw", "sides", "unseen", "expected_calibration_error")),
    ("ece_unseen_temperature", ("calibration", "temperature", "sides", "unseen", "expected_calibration_error")),
)


def _get(summary: Mapping[str, Any], path: Sequence[str]) -> float:
    node: object = summary
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return float("nan")
        node = node[key]
    return float("nan") if node is None else float(cast(float, node))  # a number at every headline path


def _group_key(summary: Mapping[str, Any]) -> tuple[object, ...]:
    split = summary.get("split") or {}
    return (
        split.get("dataset"),
        split.get("size"),
        split.get("dataset_version"),
        summary.get("vocabulary", {}).get("name"),
    )


def aggregate_scores(
    summaries: Sequence[Mapping[str, Any]], names: Sequence[str]
) -> tuple[list[dict[str, Any]], dict[str, dict[str, float | int]]]:
    """Rows per seed and the mean ± std of each headline number.

    Raises :class:`SplitMismatchError` when the scores come from different
    datasets, sizes or vocabularies, or when one split occurs twice.
    """
    keys = {_group_key(s) for s in summaries}
    if len(keys) > 1:
        raise SplitMismatchError(
            "cannot aggregate scores of different datasets, sizes or vocabularies: "
            + "; ".join(
                f"{n}: dataset={k[0]} size={k[1]} version={k[2]} vocabulary={k[3]}"
                for n, k in zip(names, map(_group_key, summaries))
            )
        )
    hashes = [(s.get("split") or {}).get("split_hash") or s.get("truth_hash") for s in summaries]
    seen: dict[str | None, str] = {}
    for name, h in zip(names, hashes):
        if h in seen:
            raise SplitMismatchError(
                f"{name} and {seen[h]} were scored on the same split (hash {str(h)[:12]}…); "
                "aggregate one score per split seed"
            )
        seen[h] = name
    rows: list[dict[str, Any]] = []
    for name, s, h in zip(names, summaries, hashes):
        row = {
            "score": name,
            "split": (s.get("split") or {}).get("split_name") or (s.get("split") or {}).get("split"),
            "split_hash": h,
        }
        row.update({col: _get(s, path) for col, path in HEADLINE})
        rows.append(row)
    summary: dict[str, dict[str, float | int]] = {}
    for col, _ in HEADLINE:
        mean, std = aggregate_seeds([r[col] for r in rows])
        summary[col] = {"mean": mean, "std": std, "n_seeds": int(np.isfinite([r[col] for r in rows]).sum())}
    return rows, summary
